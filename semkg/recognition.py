r"""Which action for these objects: the one scorer of the posterior over actions.

Every consumer of the action posterior (``KnowledgeBase.actions_for``,
cross-validation, ``semkg evaluate``, the HTTP ``/actions`` endpoint) goes
through :class:`ActionScorer`, so what is measured is what users get.

The posterior
-------------
For observed objects ``O`` (each either merely *involved*, or with its
involvement type ``t``, see :mod:`semkg.involvement_types`):

.. math::

    \log P(a \mid O) = \frac{1}{T} \Big[\log P(a) + \sum_{o \in O} \log \ell(a, o)
        + [\text{closed}] \Big(\sum_{o \notin O} \log (1 - p_{ao}) + \text{size term}\Big)\Big]
        + \text{const}

with ``l(a, o) = p_ao`` for a name and ``P(t | a, o)`` for a type, and in
the closed world a *size* term (below). Here
``p_ao`` is the probability that ``o`` is involved in an episode of ``a``
*whatever the scene held*: the share of ``a``'s episodes in which ``o``
was present, ``(n_ao + 1/2) / (N_a + 1)``, times the involvement rate's
posterior mean given presence. A query names what was involved, not what
stood around, so an object rarely found where ``a`` is done is weak
evidence for ``a`` even if it is always used when there. Closed world
treats every other object the KB knows as not involved (absent, or present
and untouched); its sum is precomputed per action, so a query touches only
the given objects. ``P(a)`` is the share of episodes of each action
(``"episodes"``) or equal over the actions with episodes (``"uniform"``).

Independent objects cannot say "exactly one receptacle": putting down always
involves the object and one of many receptacles, yet the product of
``1 - p`` over the receptacles leaves a fair chance of none. The closed
world knows how many objects ``m`` were involved, so its likelihood is the
independent model *conditioned on* ``m``, times the share of episodes of
``a`` that involved ``m`` objects:

.. math::

    P(O \mid a) = P_{\text{indep}}(O \mid a)\,
        \frac{\hat P(m \mid a)}{P_{\text{indep}}(m \mid a)},
    \qquad \hat P(m \mid a) = \frac{c_{am} + s\,P_{\text{indep}}(m \mid a)}{N_a + s}

with ``P_indep(m | a)`` the Poisson-binomial distribution of the number of
involved objects under independence, ``c_am`` the episodes of ``a`` with
``m`` involved objects and ``s`` = :data:`SIZE_SMOOTHING`
(:class:`SizeModel`; without per-episode data there is no such term).

Calibration
-----------
A product of per-object likelihoods treats correlated evidence as
independent, so its probabilities are too sharp or too flat. The log
posterior is divided by a temperature ``T`` (one per query kind: names or
types, open or closed world), which leaves the ranking unchanged and only
calibrates the probabilities. ``T`` is chosen when the KB is fitted, by
minimising the held-out log loss of the true action in a grouped K-fold
cross-validation *on the training episodes only*
(:func:`fit_temperatures`), within [0.25, 20]: separable training data
would otherwise drive ``T`` to 0 and the probabilities to exactly 0 and 1.
Without per-episode data ``T = 1``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import special

from semkg.episodes import EpisodeSet
from semkg.involvement_types import TypeModel, fit_type_model, type_probabilities

__all__ = [
    "ACTION_PRIORS",
    "SIZE_SMOOTHING",
    "ActionScorer",
    "Observations",
    "SizeModel",
    "Temperatures",
    "action_log_prior",
    "fit_size_model",
    "fit_temperatures",
    "involvement_probability",
    "involvement_tables",
    "normalise_log_scores",
    "poisson_binomial_log",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: The priors over actions :meth:`KnowledgeBase.actions_for` can start from.
ACTION_PRIORS: tuple[str, ...] = ("episodes", "uniform")

#: Pseudo-episodes with which the observed number of involved objects per
#: action is smoothed towards the independent model's (see :class:`SizeModel`).
SIZE_SMOOTHING = 1.0

#: Number of folds of the calibration cross-validation.
CALIBRATION_FOLDS = 5

_LOG_TEMPERATURE_BOUNDS = (np.log(0.25), np.log(20.0))


@dataclass(frozen=True)
class Temperatures:
    """The temperatures ``T`` of the four query kinds.

    ``source`` says how they were chosen: ``"cross-validation"`` or
    ``"none"`` (no per-episode data: all 1).
    """

    names_open: float = 1.0
    names_closed: float = 1.0
    types_open: float = 1.0
    types_closed: float = 1.0
    source: str = "none"

    def of(self, *, typed: bool, closed_world: bool) -> float:
        """The temperature of one query kind."""
        if typed:
            return self.types_closed if closed_world else self.types_open
        return self.names_closed if closed_world else self.names_open

    def to_dict(self) -> dict[str, float | str]:
        return {
            "names_open": self.names_open,
            "names_closed": self.names_closed,
            "types_open": self.types_open,
            "types_closed": self.types_closed,
            "source": self.source,
        }


@dataclass(frozen=True)
class Observations:
    """A batch of observations as flat index arrays.

    Entry ``m`` says that in observation ``row[m]`` object ``obj[m]`` was
    involved, with type ``kind[m]`` (1-7) or ``-1`` for "involved, type not
    given". ``typed[r]`` is True when observation ``r`` gives any type.
    """

    count: int
    row: IntArray
    obj: IntArray
    kind: IntArray

    @property
    def typed(self) -> NDArray[np.bool_]:
        out = np.zeros(self.count, bool)
        out[self.row[self.kind >= 0]] = True
        return out

    @classmethod
    def from_episodes(cls, episodes: EpisodeSet, *, with_types: bool) -> Observations:
        """The involved objects of every episode (with their types if asked)."""
        row, obj = np.nonzero(episodes.involved)
        flags = episodes.flags[row, obj].astype(np.intp)
        kind = flags[:, 0] * 4 + flags[:, 1] * 2 + flags[:, 2] if with_types else -np.ones_like(row)
        return cls(len(episodes), row.astype(np.intp), obj.astype(np.intp), kind.astype(np.intp))


def involvement_tables(
    rate: FloatArray,
    episodes: NDArray[np.integer],
    involved: NDArray[np.integer],
    per_action: NDArray[np.integer],
    type_counts: NDArray[np.integer] | None,
    type_model: TypeModel | None,
    criteria: NDArray[np.integer] | None = None,
) -> tuple[FloatArray, FloatArray]:
    """``(A, O)`` involvement and ``(A, O, 8)`` type probabilities per episode of each action.

    Parameters
    ----------
    rate
        ``(A, O)`` posterior mean of the involvement rate given presence.
    episodes, involved
        ``(A, O)`` counts ``n`` and ``k``.
    per_action
        ``(A,)`` episodes of each action ``N_a``.
    type_counts, type_model, criteria
        As :func:`semkg.involvement_types.type_probabilities` takes them.
    """
    marginal = involvement_probability(rate, episodes, per_action)
    return marginal, type_probabilities(marginal, involved, type_counts, type_model, criteria)


def involvement_probability(
    rate: FloatArray, episodes: NDArray[np.integer], per_action: NDArray[np.integer]
) -> FloatArray:
    """``(A, O)`` probability that an episode of each action involves each object:
    the share of the action's episodes with the object present,
    ``(n + 1/2) / (N_a + 1)``, times the involvement *rate* given presence."""
    presence = (np.asarray(episodes, np.float64) + 0.5) / (
        np.asarray(per_action, np.float64)[:, None] + 1.0
    )
    return np.asarray(np.minimum(presence, 1.0) * rate, np.float64)


def action_log_prior(per_action: NDArray[np.integer] | FloatArray, kind: str) -> FloatArray:
    """``(A,)`` log prior over actions: ``-inf`` for actions with no episode.

    Examples
    --------
    >>> action_log_prior(np.array([3, 1, 0]), "episodes").round(3).tolist()
    [-0.288, -1.386, -inf]
    """
    weights = np.asarray(per_action, np.float64)
    if kind == "uniform":
        weights = (weights > 0).astype(np.float64)
    total = weights.sum()
    with np.errstate(divide="ignore"):
        return np.asarray(np.log(weights / total) if total > 0 else np.log(weights), np.float64)


def poisson_binomial_log(probability: FloatArray, upto: int) -> FloatArray:
    """``(A, upto + 1)`` log probability that exactly ``m`` objects are involved,
    each independently with its ``(A, O)`` *probability* (log-space recursion)."""
    n_actions = probability.shape[0]
    log_dist = np.full((n_actions, upto + 1), -np.inf)
    log_dist[:, 0] = 0.0
    with np.errstate(divide="ignore"):
        log_p = np.log(probability)
        log_q = np.log1p(-probability)
    for j in range(probability.shape[1]):
        stay = log_dist + log_q[:, j : j + 1]
        step = np.full_like(log_dist, -np.inf)
        step[:, 1:] = log_dist[:, :-1] + log_p[:, j : j + 1]
        log_dist = np.logaddexp(stay, step)
    return log_dist


@dataclass(frozen=True, eq=False)
class SizeModel:
    """The closed world's correction for the number of involved objects.

    Attributes
    ----------
    correction
        ``(A, M + 1)`` ``log P^(m | a) - log P_indep(m | a)`` for ``m = 0..M``.
    beyond
        ``(A,)`` the same for any ``m`` no episode of the action showed:
        ``log(s / (N_a + s))``.
    """

    correction: FloatArray
    beyond: FloatArray

    def of(self, sizes: IntArray) -> FloatArray:
        """``(N, A)`` correction for observations with *sizes* involved objects."""
        upto = self.correction.shape[1] - 1
        inside = np.minimum(sizes, upto)
        return np.asarray(
            np.where((sizes <= upto)[:, None], self.correction[:, inside].T, self.beyond[None, :]),
            np.float64,
        )


def fit_size_model(
    involvement: FloatArray,
    size_counts: NDArray[np.integer],
    smoothing: float = SIZE_SMOOTHING,
) -> SizeModel:
    """The :class:`SizeModel` of ``(A, M + 1)`` episode counts by involved objects."""
    counts = np.asarray(size_counts, np.float64)
    upto = counts.shape[1] - 1
    log_independent = poisson_binomial_log(involvement, upto)
    episodes = counts.sum(axis=1, keepdims=True)
    with np.errstate(divide="ignore"):
        smoothed = np.logaddexp(np.log(counts), np.log(smoothing) + log_independent) - np.log(
            episodes + smoothing
        )
    # Where seen counts are 0 the correction is exactly log(s / (N + s)), as beyond.
    beyond = np.log(smoothing) - np.log(episodes[:, 0] + smoothing)
    correction = np.where(counts > 0, smoothed - log_independent, beyond[:, None])
    return SizeModel(np.asarray(correction, np.float64), np.asarray(beyond, np.float64))


class ActionScorer:
    """Log tables of one fitted KB, ready to score observations.

    Parameters
    ----------
    involvement
        ``(A, O)`` predictive involvement probability ``p``.
    type_probability
        ``(A, O, 8)`` predictive type probabilities (type 0 = ``1 - p``).
    log_prior
        ``(A,)`` log prior over actions.
    temperatures
        The temperature of each query kind.
    sizes
        The closed world's size correction; ``None`` without per-episode data.
    """

    def __init__(
        self,
        involvement: FloatArray,
        type_probability: FloatArray | Callable[[], FloatArray],
        log_prior: FloatArray,
        temperatures: Temperatures,
        sizes: SizeModel | None = None,
    ) -> None:
        with np.errstate(divide="ignore"):
            self.log_involved = np.log(involvement)
            self.log_not_involved = np.log1p(-involvement)
        self._type_probability = type_probability
        self._log_type: FloatArray | None = None
        self.total_not_involved = self.log_not_involved.sum(axis=1)
        self.log_prior = log_prior
        self.temperatures = temperatures
        self.sizes = sizes

    @property
    def log_type(self) -> FloatArray:
        """``(A, O, 8)`` log type probabilities, computed on the first typed query
        (eight numbers per pair: large KBs asked by names never pay for them)."""
        if self._log_type is None:
            table = self._type_probability
            table = table() if callable(table) else table
            with np.errstate(divide="ignore"):
                self._log_type = np.log(table)
        return self._log_type

    def log_likelihood(self, batch: Observations, *, closed_world: bool) -> FloatArray:
        """``(N, A)`` log-likelihood of every observation (untempered)."""
        n_actions = self.log_involved.shape[0]
        typed = batch.kind >= 0
        # One (A, entries) table of each entry's log term, then a sparse sum per row.
        terms = self.log_involved[:, batch.obj]
        if typed.any():
            terms = np.where(
                typed[None, :],
                self.log_type.reshape(n_actions, -1)[:, batch.obj * 8 + np.maximum(batch.kind, 0)],
                terms,
            )
        if closed_world:
            terms = terms - self.log_not_involved[:, batch.obj]
        from scipy import sparse  # on first use: keeps it off the import path

        summing = sparse.csr_matrix(
            (np.ones(batch.row.size), (batch.row, np.arange(batch.row.size))),
            shape=(batch.count, batch.row.size),
        )
        loglik = np.asarray(summing @ terms.T, np.float64).reshape(batch.count, n_actions)
        if closed_world:
            loglik = loglik + self.total_not_involved[None, :]
            if self.sizes is not None:
                sizes = np.bincount(batch.row, minlength=batch.count).astype(np.intp)
                loglik = loglik + self.sizes.of(sizes)
        return loglik

    def log_score(self, batch: Observations, *, closed_world: bool) -> FloatArray:
        """``(N, A)`` tempered, unnormalised log posterior: ``(log P(a) + log-likelihood) / T``."""
        loglik = self.log_likelihood(batch, closed_world=closed_world)
        temperature = np.where(
            batch.typed,
            self.temperatures.of(typed=True, closed_world=closed_world),
            self.temperatures.of(typed=False, closed_world=closed_world),
        )
        return np.asarray((self.log_prior[None, :] + loglik) / temperature[:, None])

    def log_posterior(self, batch: Observations, *, closed_world: bool) -> FloatArray:
        """``(N, A)`` normalised log posterior over actions."""
        return normalise_log_scores(self.log_score(batch, closed_world=closed_world))


def normalise_log_scores(log_score: FloatArray) -> FloatArray:
    """Rows of log scores as log probabilities (``-inf`` stays ``-inf``)."""
    with np.errstate(invalid="ignore"):
        return np.asarray(log_score - special.logsumexp(log_score, axis=1, keepdims=True))


def calibration_groups(episodes: EpisodeSet) -> NDArray[np.intp]:
    """The calibration fold of every episode.

    Episodes are grouped by participant when at least two are named, else by
    scene, else each episode is its own group; groups are dealt into
    :data:`CALIBRATION_FOLDS` folds in a fixed shuffled order, so refitting
    the same episodes gives the same folds.
    """
    labels: Sequence[str] = episodes.episode_ids
    for candidate in (episodes.participants, episodes.scenes):
        if len({c for c in candidate if c}) >= 2:
            labels = candidate
            break
    names, codes = np.unique(np.asarray(labels, dtype=object).astype(str), return_inverse=True)
    folds = min(CALIBRATION_FOLDS, len(names))
    order = np.random.default_rng(0).permutation(len(names))
    deal = np.empty(len(names), np.intp)
    deal[order] = np.arange(len(names)) % max(folds, 1)
    return deal[codes.ravel()]


#: Fits a fold's per-pair prior ``(alpha0, beta0)`` from its ``(k, n)`` counts.
FoldPrior = Callable[[NDArray[np.int64], NDArray[np.int64]], tuple[FloatArray, FloatArray]]


def fit_temperatures(
    episodes: EpisodeSet,
    fold_prior: FoldPrior,
    action_prior: str,
) -> Temperatures:
    """Choose the four temperatures by grouped cross-validation on *episodes*.

    Each fold is fitted as the KB is, on the other folds only: its per-pair
    prior (*fold_prior*, e.g. the hierarchical prior refitted), type model,
    sizes and action prior. The temperature of each query kind minimises
    the mean held-out negative log probability of the true action. With
    fewer than two folds, all 1.
    """
    fold = calibration_groups(episodes)
    n_folds = int(fold.max()) + 1 if fold.size else 0
    if n_folds < 2:
        return Temperatures()
    # The type counts hold n (all types) and k (types 1-7): no separate count pass.
    total_types = episodes.type_counts()
    total_sizes = episodes.size_counts()
    per_action_total = episodes.episodes_per_action()
    collected: dict[
        tuple[bool, bool], list[tuple[FloatArray, FloatArray, IntArray, NDArray[np.str_]]]
    ] = {(typed, closed): [] for typed in (False, True) for closed in (False, True)}
    for f in range(n_folds):
        test = fold == f
        held = episodes.select(test)
        types = total_types - held.type_counts()
        n = types.sum(axis=-1)
        k = types[..., 1:].sum(axis=-1)
        per_action = per_action_total - held.episodes_per_action()
        held_sizes = held.size_counts()
        sizes = total_sizes.copy()
        sizes[:, : held_sizes.shape[1]] -= held_sizes
        prior_alpha, prior_beta = fold_prior(k, n)
        rate = (prior_alpha + k) / (prior_alpha + prior_beta + n)
        marginal, probability = involvement_tables(
            rate, n, k, per_action, types, fit_type_model(types)
        )
        log_prior = action_log_prior(per_action, action_prior)
        scorer = ActionScorer(
            marginal, probability, log_prior, Temperatures(), fit_size_model(marginal, sizes)
        )
        truth = held.action_index.astype(np.intp)
        known = np.isfinite(log_prior[truth])
        ids = np.asarray(held.episode_ids, dtype=str)
        for typed in (False, True):
            batch = Observations.from_episodes(held, with_types=typed)
            scored = known & np.isin(np.arange(len(held)), batch.row)
            for closed in (False, True):
                loglik = scorer.log_likelihood(batch, closed_world=closed)
                collected[(typed, closed)].append(
                    (
                        loglik[scored],
                        np.broadcast_to(log_prior, loglik.shape)[scored],
                        truth[scored],
                        ids[scored],
                    )
                )
    best = {key: _best_temperature(parts) for key, parts in collected.items()}
    return Temperatures(
        names_open=best[(False, False)],
        names_closed=best[(False, True)],
        types_open=best[(True, False)],
        types_closed=best[(True, True)],
        source="cross-validation",
    )


def _best_temperature(
    parts: list[tuple[FloatArray, FloatArray, IntArray, NDArray[np.str_]]],
) -> float:
    """The temperature minimising the mean negative log probability of the truth.

    Rows are put in episode-id order first, so that the same episodes given
    in another order (``partial_fit``) give exactly the same temperature.
    """
    order = np.argsort(np.concatenate([p[3] for p in parts]), kind="stable")
    loglik = np.concatenate([p[0] for p in parts])[order]
    log_prior = np.concatenate([p[1] for p in parts])[order]
    truth = np.concatenate([p[2] for p in parts])[order]
    if truth.size == 0:
        return 1.0
    rows = np.arange(truth.size)

    # Actions without training episodes have a -inf prior: probability 0 at
    # any temperature (exp(-inf) = 0). Shifting each row by its maximum
    # leaves the posterior unchanged and keeps exp() in range.
    total = log_prior + loglik
    total = total - total.max(axis=1, keepdims=True)
    true_score = total[rows, truth]

    def loss(log_t: float) -> float:
        score = total / np.exp(log_t)
        return float((np.log(np.exp(score).sum(axis=1)) - true_score / np.exp(log_t)).mean())

    from scipy import optimize  # only when fitting: keeps it off the query path

    result = optimize.minimize_scalar(
        loss, bounds=_LOG_TEMPERATURE_BOUNDS, method="bounded", options={"xatol": 1e-5}
    )
    return float(np.exp(result.x))
