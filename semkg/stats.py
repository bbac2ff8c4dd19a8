"""Beta posteriors and the two decision rules, vectorised over all pairs.

Every rate (involvement, in hand, moved, state changed) of an action x
object pair has the conjugate posterior ``Beta(a0 + k, b0 + n - k)``. The
arrays hold many pairs but few *distinct* ``(alpha, beta)`` parameters (a
study with 30 episodes per action has at most 31 of them per prior), so
special functions are evaluated once per distinct pair and gathered back.

Decision rules
--------------
``thesis``
    exact integer test on point estimates: required if some criterion has
    ``k_c / n >= required``; not required if ``k_any / n <= not_required``
    (the thesis's "neither criterion in at least 70 % of episodes");
    otherwise optional.
``bayes``
    the posterior mass of the involvement rate in each region
    (``theta >= required``, between, ``theta <= not_required``); the label
    is the region with the largest mass and that mass is its confidence.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from fractions import Fraction
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import special

from semkg.errors import ParameterError

__all__ = [
    "BetaPosterior",
    "Decision",
    "DecisionRule",
    "Label",
    "PosteriorSummary",
    "Thresholds",
    "bayes_decision",
    "complete_decision",
    "decide",
    "decided_probability",
    "episodes_needed",
    "episodes_to_decide",
    "region_masses",
    "summarise",
    "thesis_decision",
]

FloatArray = NDArray[np.floating[Any]]


class Label(str, Enum):
    """How much an action needs an object. The integer codes used in arrays
    are the positions in :data:`LABELS`."""

    REQUIRED = "required"
    OPTIONAL = "optional"
    NOT_REQUIRED = "not_required"

    @property
    def code(self) -> int:
        """The integer code of this label in label arrays."""
        return LABELS.index(self)


#: Labels in code order (and in the order of the region-mass axis).
LABELS: tuple[Label, ...] = (Label.REQUIRED, Label.OPTIONAL, Label.NOT_REQUIRED)


class DecisionRule(str, Enum):
    """Which rule turns evidence into labels."""

    BAYES = "bayes"
    THESIS = "thesis"


@dataclass(frozen=True)
class Thresholds:
    """The bounds of the three regions of a rate, and the decisiveness level.

    Parameters
    ----------
    required
        A rate at or above this makes an object required (default 0.9).
    not_required
        A rate at or below this makes it not required (default 0.3, the
        thesis's "not involved in at least 70 % of episodes").
    decisive
        A bayes label whose confidence is below this is *undecided*
        (default 0.8).
    credible
        Level of the reported equal-tailed credible interval (default 0.95).

    Raises
    ------
    ParameterError
        Unless ``0 < not_required < required <= 1``, and ``decisive`` and
        ``credible`` lie in (0, 1).
    """

    required: float = 0.9
    not_required: float = 0.3
    decisive: float = 0.8
    credible: float = 0.95

    def __post_init__(self) -> None:
        if not (0.0 < self.not_required < self.required <= 1.0):
            raise ParameterError(
                "thresholds must satisfy 0 < not_required < required <= 1, found "
                f"not_required={self.not_required!r}, required={self.required!r}"
            )
        for name in ("decisive", "credible"):
            value = getattr(self, name)
            if not 0.0 < value < 1.0:
                raise ParameterError(f"{name} must lie strictly between 0 and 1, found {value!r}")


class BetaPosterior:
    """An array of Beta distributions speaking :mod:`scipy.stats` words.

    Parameters
    ----------
    alpha, beta
        Broadcastable arrays of positive parameters.

    Examples
    --------
    >>> post = BetaPosterior([31.0], [1.0])
    >>> round(float(post.mean()[0]), 4)
    0.9688
    >>> lo, hi = post.interval(0.95)
    >>> bool(lo[0] < 0.9 < hi[0])
    True
    """

    def __init__(self, alpha: ArrayLike, beta: ArrayLike) -> None:
        a, b = np.broadcast_arrays(np.asarray(alpha, np.float64), np.asarray(beta, np.float64))
        self.alpha: FloatArray = a
        self.beta: FloatArray = b
        self._unique: tuple[FloatArray, FloatArray, NDArray[np.intp]] | None = None

    @classmethod
    def from_counts(
        cls,
        prior_alpha: float,
        prior_beta: float,
        successes: NDArray[np.int64],
        trials: NDArray[np.int64],
    ) -> BetaPosterior:
        """``Beta(prior_alpha + k, prior_beta + n - k)`` for integer counts.

        The distinct parameter pairs are keyed from the integers directly,
        which is the fast path of building large KBs.
        """
        k = np.asarray(successes, np.int64)
        failures = np.asarray(trials, np.int64) - k
        post = cls(prior_alpha + k, prior_beta + failures)
        flat_k, flat_f = k.ravel(), failures.ravel()
        if flat_k.size:
            span = int(flat_f.max()) + 1
            cells = (int(flat_k.max()) + 1) * span
            if cells <= 4 * flat_k.size + 1024:
                key = flat_k * span + flat_f
                used = np.zeros(cells, dtype=bool)
                used[key] = True
                distinct = np.flatnonzero(used)
                inverse = (np.cumsum(used, dtype=np.intp) - 1)[key]
                post._unique = (
                    prior_alpha + (distinct // span).astype(np.float64),
                    prior_beta + (distinct % span).astype(np.float64),
                    inverse,
                )
        return post

    @property
    def shape(self) -> tuple[int, ...]:
        """Shape of the parameter arrays."""
        return tuple(self.alpha.shape)

    def unique(self) -> tuple[FloatArray, FloatArray, NDArray[np.intp]]:
        """Distinct ``(alpha, beta)`` and the inverse index (flat) into them."""
        if self._unique is None:
            self._unique = _unique_pairs(self.alpha.ravel(), self.beta.ravel())
        return self._unique

    def _on_unique(self, func: Callable[[FloatArray, FloatArray], FloatArray]) -> FloatArray:
        ua, ub, inverse = self.unique()
        return func(ua, ub)[inverse].reshape(self.shape)

    def mean(self) -> FloatArray:
        """Posterior mean ``alpha / (alpha + beta)``: also the predictive
        probability that the next episode involves the object."""
        return self.alpha / (self.alpha + self.beta)

    def var(self) -> FloatArray:
        """Posterior variance."""
        total = self.alpha + self.beta
        return self.alpha * self.beta / (total * total * (total + 1.0))

    def std(self) -> FloatArray:
        """Posterior standard deviation."""
        return np.sqrt(self.var())

    def cdf(self, x: float) -> FloatArray:
        """``P(theta <= x)``."""
        return self._on_unique(lambda a, b: special.betainc(a, b, x))

    def sf(self, x: float) -> FloatArray:
        """``P(theta > x)`` (equal to ``P(theta >= x)``: the law is continuous)."""
        # betainc(b, a, 1 - x) is the upper tail without cancellation.
        return self._on_unique(lambda a, b: special.betainc(b, a, 1.0 - x))

    def ppf(self, q: float) -> FloatArray:
        """The *q*-quantile."""
        return self._on_unique(lambda a, b: special.betaincinv(a, b, q))

    def pdf(self, x: ArrayLike) -> FloatArray:
        """Density at *x* (broadcast against the parameters)."""
        xs = np.asarray(x, np.float64)
        log_pdf = (
            special.xlogy(self.alpha - 1.0, xs)
            + special.xlog1py(self.beta - 1.0, -xs)
            - special.betaln(self.alpha, self.beta)
        )
        return np.asarray(np.exp(log_pdf))

    def interval(self, confidence: float = 0.95) -> tuple[FloatArray, FloatArray]:
        """Equal-tailed credible interval holding *confidence* of the mass."""
        tail = (1.0 - confidence) / 2.0
        return self.ppf(tail), self.ppf(1.0 - tail)


def _unique_pairs(
    alpha: FloatArray, beta: FloatArray
) -> tuple[FloatArray, FloatArray, NDArray[np.intp]]:
    """Distinct ``(alpha, beta)`` pairs of two flat arrays and the inverse.

    When both parameters are small multiples of 1/2 above a common offset
    (integer counts plus a uniform or Jeffreys prior: the usual case), the
    pairs are keyed into a dense table in O(N); otherwise ``np.unique``
    sorts them, unless half the ``alpha`` values are distinct already (a
    hierarchical prior gives each pair its own): sorting the pairs would
    then cost more than the evaluations it saves, so each pair stands for
    itself.
    """
    if alpha.size == 0:
        return alpha, beta, np.zeros(0, np.intp)
    a0, b0 = float(alpha.min()), float(beta.min())
    da, db = (alpha - a0) * 2.0, (beta - b0) * 2.0
    ia, ib = np.rint(da), np.rint(db)
    span_a, span_b = float(ia.max()) + 1.0, float(ib.max()) + 1.0
    if (
        span_a * span_b <= 4 * alpha.size + 1024
        and np.array_equal(ia, da)
        and np.array_equal(ib, db)
    ):
        key = (ia * span_b + ib).astype(np.intp)
        used = np.zeros(int(span_a * span_b), dtype=bool)
        used[key] = True
        distinct = np.flatnonzero(used)
        slot = np.cumsum(used, dtype=np.intp) - 1
        inverse = slot[key]
        ua = a0 + (distinct // int(span_b)) / 2.0
        ub = b0 + (distinct % int(span_b)) / 2.0
        return ua.astype(np.float64), ub.astype(np.float64), inverse
    if 2 * np.unique(alpha).size > alpha.size:
        return alpha, beta, np.arange(alpha.size, dtype=np.intp)
    stacked = np.stack([alpha, beta], axis=1)
    pairs, inverse = np.unique(stacked, axis=0, return_inverse=True)
    return pairs[:, 0].copy(), pairs[:, 1].copy(), inverse.ravel().astype(np.intp)


def _masses_flat(a: FloatArray, b: FloatArray, thresholds: Thresholds) -> FloatArray:
    """``(N, 3)`` masses of (required, optional, not required) for flat parameters."""
    upper = special.betainc(b, a, 1.0 - thresholds.required)
    lower = special.betainc(a, b, thresholds.not_required)
    middle = np.clip(1.0 - upper - lower, 0.0, 1.0)
    return np.stack([upper, middle, lower], axis=-1)


def region_masses(posterior: BetaPosterior, thresholds: Thresholds) -> FloatArray:
    """Posterior mass of each region, shape ``posterior.shape + (3,)``.

    The last axis is in :data:`LABELS` order: required, optional, not
    required.
    """
    ua, ub, inverse = posterior.unique()
    masses = _masses_flat(ua, ub, thresholds)
    return masses[inverse].reshape(posterior.shape + (3,))


def bayes_decision(
    posterior: BetaPosterior, thresholds: Thresholds
) -> tuple[NDArray[np.int8], FloatArray, FloatArray]:
    """Labels, confidences and region masses under the bayes rule.

    Returns
    -------
    labels
        Label codes (see :data:`LABELS`): the region of largest mass.
    confidence
        That largest mass.
    masses
        All three masses, last axis in :data:`LABELS` order.
    """
    masses = region_masses(posterior, thresholds)
    labels = np.argmax(masses, axis=-1).astype(np.int8)
    confidence = np.take_along_axis(masses, labels[..., None].astype(np.intp), axis=-1)[..., 0]
    return labels, confidence, masses


def _exact_fraction(value: float) -> Fraction:
    """The decimal a user meant by a float threshold (0.9 -> 9/10)."""
    return Fraction(repr(value))


def thesis_decision(
    episodes: NDArray[np.int64],
    criteria: NDArray[np.int64],
    involved: NDArray[np.int64],
    thresholds: Thresholds,
) -> NDArray[np.int8]:
    """Label codes under the thesis's exact rule.

    Parameters
    ----------
    episodes
        ``(...)`` number of episodes ``n`` per pair.
    criteria
        ``(..., 3)`` count per criterion ``k_c``.
    involved
        ``(...)`` episodes with any criterion ``k_any``.
    thresholds
        ``required`` and ``not_required`` are read as exact decimals, so
        27/30 meets 0.9 and 9/30 meets 0.3.

    Notes
    -----
    A pair with no episodes (the object never in the action's scenes) is
    *not required*, as an empty cell of the thesis's table.

    Examples
    --------
    >>> import numpy as np
    >>> n = np.array([30, 30, 30]); k = np.array([[27, 0, 0], [9, 9, 0], [10, 0, 0]])
    >>> [int(c) for c in thesis_decision(n, k, k.max(axis=1), Thresholds())]
    [0, 2, 1]
    """
    req = _exact_fraction(thresholds.required)
    not_req = _exact_fraction(thresholds.not_required)
    n = np.asarray(episodes, np.int64)
    # k / n >= p / q  <=>  k * q >= p * n, in integers (no rounding at 27/30).
    required = (
        np.asarray(criteria, np.int64) * req.denominator >= req.numerator * n[..., None]
    ).any(axis=-1)
    not_required = np.asarray(involved, np.int64) * not_req.denominator <= not_req.numerator * n
    labels = np.full(n.shape, Label.OPTIONAL.code, dtype=np.int8)
    labels[not_required] = Label.NOT_REQUIRED.code
    labels[required & (n > 0)] = Label.REQUIRED.code
    labels[n == 0] = Label.NOT_REQUIRED.code
    return labels


@dataclass(frozen=True, eq=False)
class PosteriorSummary:
    """Per-pair decision quantities of a :class:`BetaPosterior` under the bayes rule.

    Every array has the posterior's shape (``masses`` one more axis of 3, in
    :data:`LABELS` order). ``episodes_needed`` is 0 where the label is
    decided; see :func:`episodes_needed`.
    """

    labels: NDArray[np.int8]
    confidence: FloatArray
    masses: FloatArray
    lower: FloatArray
    upper: FloatArray
    episodes_needed: FloatArray


def summarise(posterior: BetaPosterior, thresholds: Thresholds) -> PosteriorSummary:
    """Labels, confidence, region masses, credible interval and episodes to
    decide, each computed once per distinct ``(alpha, beta)`` and gathered
    back to every pair in one indexing pass."""
    ua, ub, inverse = posterior.unique()
    masses = _masses_flat(ua, ub, thresholds)
    labels = np.argmax(masses, axis=1).astype(np.int8)
    confidence = masses[np.arange(len(ua)), labels]
    tail = (1.0 - thresholds.credible) / 2.0
    needed = np.zeros(ua.shape, np.float64)
    todo = np.flatnonzero(confidence < thresholds.decisive)
    if todo.size:
        needed[todo] = _search_episodes(ua[todo], ub[todo], thresholds, 0.5, 1024)
    shape = posterior.shape

    def spread(values: NDArray[Any]) -> NDArray[Any]:
        return values[inverse].reshape(shape + values.shape[1:])

    return PosteriorSummary(
        labels=spread(labels),
        confidence=spread(confidence),
        masses=spread(masses),
        lower=spread(special.betaincinv(ua, ub, tail)),
        upper=spread(special.betaincinv(ua, ub, 1.0 - tail)),
        episodes_needed=spread(needed),
    )


@dataclass(frozen=True, eq=False)
class Decision:
    """Everything a decision rule says about a set of pairs (see :func:`decide`).

    ``posterior`` is the involvement rate's; the other arrays have its shape
    (``masses`` one more axis of 3). ``episodes_needed`` is 0 where the pair
    is decided (all 0 when not asked for).
    """

    posterior: BetaPosterior
    labels: NDArray[np.int8]
    confidence: FloatArray
    masses: FloatArray
    lower: FloatArray
    upper: FloatArray
    undecided: NDArray[np.bool_]
    episodes_needed: FloatArray


def decide(
    involved: NDArray[np.integer],
    episodes: NDArray[np.integer],
    criteria: NDArray[np.integer],
    prior: tuple[FloatArray, FloatArray],
    rule: DecisionRule,
    thresholds: Thresholds,
    *,
    criterion_prior: tuple[FloatArray, FloatArray] | None = None,
    episodes_needed: bool = True,
    interval: bool = True,
) -> Decision:
    """The one decision path: counts, prior, rule and thresholds to labels and confidence.

    Parameters
    ----------
    involved, episodes
        ``(...)`` counts ``k_any`` and ``n`` per pair.
    criteria
        ``(..., 3)`` count per criterion ``k_c``.
    prior
        ``(alpha0, beta0)`` of each pair's involvement rate (global or
        hierarchical prior plus pseudo-counts).
    criterion_prior
        The prior of the criterion rates, which the thesis rule's confidence
        reads (default: *prior*; pseudo-counts concern involvement only).
    episodes_needed
        Whether to search how many more episodes would decide each pair.
    interval
        Whether to compute the credible interval (NaN when not; only
        without *episodes_needed*). Both can be completed later by
        :func:`complete_decision`, which gives exactly the same numbers.

    Notes
    -----
    bayes: the label is the region of largest posterior mass, that mass is
    the confidence. thesis: the exact integer rule
    (:func:`thesis_decision`); as it has no confidence of its own, the
    confidence is the posterior mass of the region its label names, for
    *required* the mass above the threshold of the criterion that made the
    pair required. Either way a pair below ``thresholds.decisive`` is
    undecided; under the thesis rule an undecided pair needs at least one
    more episode even where the bayes posterior is already decided.

    Examples
    --------
    >>> import numpy as np
    >>> n, k = np.array([30]), np.array([9])
    >>> d = decide(k, n, np.array([[9, 9, 0]]), (np.ones(1), np.ones(1)),
    ...            DecisionRule.THESIS, Thresholds())
    >>> LABELS[int(d.labels[0])].value, bool(d.undecided[0])
    ('not_required', True)
    """
    k = np.asarray(involved, np.float64)
    n = np.asarray(episodes, np.float64)
    a0, b0 = np.asarray(prior[0], np.float64), np.asarray(prior[1], np.float64)
    if a0.size and (a0 == a0.flat[0]).all() and (b0 == b0.flat[0]).all():
        # One prior for every pair: key the distinct (alpha, beta) from the integers.
        posterior = BetaPosterior.from_counts(
            float(a0.flat[0]), float(b0.flat[0]), np.asarray(involved), np.asarray(episodes)
        )
    else:
        # n - k first: exact in integers, as from_counts has it (b0 may be tiny).
        posterior = BetaPosterior(a0 + k, b0 + (n - k))
    if episodes_needed:
        summary = summarise(posterior, thresholds)
        labels, confidence, masses = summary.labels, summary.confidence, summary.masses
        lower, upper, needed = summary.lower, summary.upper, summary.episodes_needed
    else:
        labels, confidence, masses = bayes_decision(posterior, thresholds)
        if interval:
            lower, upper = posterior.interval(thresholds.credible)
        else:
            lower = upper = np.full(posterior.shape, np.nan)
        needed = np.zeros(posterior.shape)
    if rule is DecisionRule.THESIS:
        counts = np.asarray(criteria, np.int64)
        labels = thesis_decision(
            np.asarray(episodes, np.int64), counts, np.asarray(involved, np.int64), thresholds
        )
        base = criterion_prior if criterion_prior is not None else prior
        best_criterion = np.max(
            [
                BetaPosterior(base[0] + counts[..., c], base[1] + n - counts[..., c]).sf(
                    thresholds.required
                )
                for c in range(counts.shape[-1])
            ],
            axis=0,
        )
        confidence = np.choose(
            labels.astype(np.intp), [best_criterion, masses[..., 1], masses[..., 2]]
        )
    undecided = confidence < thresholds.decisive
    if episodes_needed:
        needed = np.where(undecided, np.maximum(needed, 1.0), 0.0)
    return Decision(
        posterior=posterior,
        labels=labels,
        confidence=np.asarray(confidence, np.float64),
        masses=masses,
        lower=lower,
        upper=upper,
        undecided=undecided,
        episodes_needed=needed,
    )


#: Pairs completed at a time by :func:`complete_decision`: the search for
#: episodes to decide sums a predictive over up to a thousand outcomes per
#: pair, which over millions of pairs at once would hold gigabytes.
COMPLETE_BLOCK = 1 << 17


def complete_decision(
    alpha: FloatArray,
    beta: FloatArray,
    masses: FloatArray,
    undecided: NDArray[np.bool_],
    thresholds: Thresholds,
    *,
    episodes_needed: bool,
) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """The credible interval and (if asked) episodes to decide of pairs that
    :func:`decide` labelled without them: the same numbers it would have given.

    The pairs are completed :data:`COMPLETE_BLOCK` at a time (each pair's
    numbers depend on that pair alone).

    Parameters
    ----------
    alpha, beta
        ``(N,)`` the posteriors.
    masses, undecided
        ``(N, 3)`` region masses and ``(N,)`` undecided flags from :func:`decide`.

    Returns
    -------
    tuple
        ``lower``, ``upper`` and ``episodes_needed`` (``None`` when not asked).
    """
    a = np.asarray(alpha, np.float64)
    b = np.asarray(beta, np.float64)
    lower, upper = np.empty(a.shape), np.empty(a.shape)
    needed = np.empty(a.shape) if episodes_needed else None
    for start in range(0, a.shape[0], COMPLETE_BLOCK):
        rows = slice(start, start + COMPLETE_BLOCK)
        lower[rows], upper[rows], block_needed = _complete_block(
            a[rows], b[rows], masses[rows], undecided[rows], thresholds, episodes_needed
        )
        if needed is not None and block_needed is not None:
            needed[rows] = block_needed
    return lower, upper, needed


def _complete_block(
    a: FloatArray,
    b: FloatArray,
    masses: FloatArray,
    undecided: NDArray[np.bool_],
    thresholds: Thresholds,
    episodes_needed: bool,
) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    tail = (1.0 - thresholds.credible) / 2.0
    lower = np.asarray(special.betaincinv(a, b, tail), np.float64)
    upper = np.asarray(special.betaincinv(a, b, 1.0 - tail), np.float64)
    if not episodes_needed:
        return lower, upper, None
    # As summarise(): searched where the bayes confidence (largest mass) is low.
    needed = np.zeros(a.shape, np.float64)
    todo = np.flatnonzero(masses.max(axis=-1) < thresholds.decisive)
    if todo.size:
        needed[todo] = _search_episodes(a[todo], b[todo], thresholds, 0.5, 1024)
    return lower, upper, np.where(undecided, np.maximum(needed, 1.0), 0.0)


def episodes_needed(
    posterior: BetaPosterior,
    thresholds: Thresholds,
    *,
    likely: float = 0.5,
    horizon: int = 1024,
) -> FloatArray:
    """How many more episodes would likely decide each pair.

    For *m* further episodes the number of involvements follows the
    beta-binomial posterior predictive ``BetaBin(m, alpha, beta)``; each
    outcome gives an updated posterior whose largest region mass either
    reaches ``thresholds.decisive`` or not. The answer is the smallest *m*
    for which that happens with probability at least *likely*: 0 for a pair
    already decided, ``inf`` when even *horizon* episodes would not (a rate
    sitting on a region boundary).

    The search doubles *m* and then bisects, each step vectorised over all
    undecided distinct parameter pairs.
    """
    ua, ub, inverse = posterior.unique()
    need = np.zeros(ua.shape, np.float64)
    undecided = _masses_flat(ua, ub, thresholds).max(axis=1) < thresholds.decisive
    todo = np.flatnonzero(undecided)
    if todo.size:
        need[todo] = _search_episodes(ua[todo], ub[todo], thresholds, likely, horizon)
    return need[inverse].reshape(posterior.shape)


def episodes_to_decide(
    posterior: BetaPosterior,
    thresholds: Thresholds,
    *,
    likely: float = 0.5,
    horizon: int = 1024,
) -> FloatArray:
    """Deprecated alias of :func:`episodes_needed` (removed in semkg 0.3)."""
    warnings.warn(
        "semkg.stats.episodes_to_decide is deprecated and will be removed in semkg 0.3; "
        "use semkg.stats.episodes_needed (the name of KnowledgeBase.episodes_needed_)",
        DeprecationWarning,
        stacklevel=2,
    )
    return episodes_needed(posterior, thresholds, likely=likely, horizon=horizon)


def decided_probability(
    alpha: FloatArray,
    beta: FloatArray,
    predictive_alpha: FloatArray,
    predictive_beta: FloatArray,
    m: NDArray[np.int64],
    thresholds: Thresholds,
) -> FloatArray:
    """P(decided after ``m[i]`` more episodes) for each pair *i*.

    ``x ~ BetaBin(m, predictive_alpha, predictive_beta)`` new involvements
    turn the posterior ``Beta(alpha, beta)`` into ``Beta(alpha + x,
    beta + m - x)``; the pair is decided when its largest region mass
    reaches ``thresholds.decisive``. The predictive is the posterior itself
    for pooled episodes (:func:`episodes_needed`), or the posterior of one
    scene when recording there (:func:`semkg.planning.recording_plan`).

    Parameters
    ----------
    alpha, beta
        ``(N,)`` the pairs' posteriors.
    predictive_alpha, predictive_beta
        ``(N,)`` the Beta-binomial predictive of the new episodes.
    m
        ``(N,)`` number of further episodes per pair (0 allowed).
    thresholds
        The region bounds and the decisiveness level.

    Returns
    -------
    ndarray
        ``(N,)`` probabilities.

    Examples
    --------
    >>> import numpy as np
    >>> one = np.array([1.0])
    >>> p = decided_probability(one, one, one, one, np.array([0]), Thresholds())
    >>> float(p[0])  # Beta(1, 1) with no more episodes stays undecided
    0.0
    """
    m = np.asarray(m, np.int64)
    top = int(m.max()) if m.size else 0
    x = np.arange(top + 1, dtype=np.float64)[None, :]
    mm = m.astype(np.float64)[:, None]
    valid = x <= mm
    xx = np.where(valid, x, 0.0)
    pa = np.asarray(predictive_alpha, np.float64)[:, None]
    pb = np.asarray(predictive_beta, np.float64)[:, None]
    log_pmf = (
        special.gammaln(mm + 1.0)
        - special.gammaln(xx + 1.0)
        - special.gammaln(mm - xx + 1.0)
        + special.betaln(pa + xx, pb + mm - xx)
        - special.betaln(pa, pb)
    )
    pmf = np.where(valid, np.exp(log_pmf), 0.0)
    new_a = np.asarray(alpha, np.float64)[:, None] + xx
    new_b = np.asarray(beta, np.float64)[:, None] + mm - xx
    masses = _masses_flat(new_a.ravel(), new_b.ravel(), thresholds).reshape(new_a.shape + (3,))
    decided = masses.max(axis=-1) >= thresholds.decisive
    return np.asarray((pmf * decided).sum(axis=1))


def _search_episodes(
    a: FloatArray, b: FloatArray, thresholds: Thresholds, likely: float, horizon: int
) -> FloatArray:
    high = np.ones(a.shape, np.int64)
    found = np.zeros(a.shape, bool)
    while True:
        active = ~found & (high <= horizon)
        if not active.any():
            break
        pa, pb = a[active], b[active]
        ok = decided_probability(pa, pb, pa, pb, high[active], thresholds) >= likely
        idx = np.flatnonzero(active)
        found[idx[ok]] = True
        high[idx[~ok]] *= 2
    result = np.full(a.shape, np.inf)
    hit = np.flatnonzero(found)
    if hit.size:
        low = np.maximum(high[hit] // 2, 0)  # known not enough (or 0)
        hi = high[hit].copy()
        while True:
            gap = hi - low > 1
            if not gap.any():
                break
            sel = np.flatnonzero(gap)
            mid = (low[sel] + hi[sel]) // 2
            pa, pb = a[hit[sel]], b[hit[sel]]
            ok = decided_probability(pa, pb, pa, pb, mid, thresholds) >= likely
            hi[sel[ok]] = mid[ok]
            low[sel[~ok]] = mid[~ok]
        result[hit] = hi
    return result
