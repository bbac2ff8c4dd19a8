"""How well the KB answers on episodes it has not seen: cross-validation.

Episodes are split by group (participant, scene, or any labels) or by a
train/test split column: every fold's KB is a clone of a template
:class:`~semkg.kb.KnowledgeBase` (same parameters, scikit-learn style),
fitted on the training episodes and asked about the held-out ones.

Action recognition
    From the objects a held-out episode involved, the KB's posterior over
    actions, computed by the very scorer :meth:`KnowledgeBase.actions_for`
    uses (:meth:`KnowledgeBase.action_log_posterior`): by object names or
    with involvement types, open world or closed world (every object not
    involved counts as not involved). Each reports top-1, top-3, log loss,
    Brier score and the expected calibration error (ECE) of the top-1
    probability. Baselines: ``algorithm3`` (the thesis's deterministic
    Algorithm 3 on thesis-rule labels) and ``majority`` (the most frequent
    training action). Top-k accuracy counts ties fairly: an action tied
    with *t* others for the last places gets the expected credit of a
    random tie-break. Episodes whose action has no training episode count
    as misses (probability 0 in the log loss is floored at 1e-15).
Object prediction
    For each held-out episode and each object present, the predictive
    probability ``p(o | a)`` (posterior mean of the involvement rate) that
    it is involved: Brier score, expected calibration error (equal-width
    bins, weighted by count) and the reliability table; and the precision
    and recall of the *required* objects (bayes and thesis rules) against
    the objects actually involved.

Examples
--------
>>> from semkg import KnowledgeBase, thesis_episodes
>>> result = cross_validate(KnowledgeBase(), thesis_episodes(), groups="participant")
>>> result.folds, result.action("names_open").top1 > result.action("majority").top1
(10, True)
"""

from __future__ import annotations

import gc
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from enum import Enum
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from semkg.episodes import CRITERIA, CountTable, EpisodeSet
from semkg.errors import ParameterError
from semkg.hierarchy import HierarchicalPrior, fit_hierarchical_prior
from semkg.involvement_types import fit_type_model
from semkg.kb import KnowledgeBase, RestoredState, refit_pair_prior
from semkg.partitioned import counts_of
from semkg.priors import Prior
from semkg.recognition import (
    ActionScorer,
    FoldPrior,
    FoldStatistics,
    ObservationIndex,
    Temperatures,
    calibration_groups,
    choose_calibration_key,
    fold_scorers,
    held_out_scores,
    observation_indexes,
    temperatures_from_scores,
)
from semkg.stats import DecisionRule, Label, decide, thesis_decision

__all__ = [
    "GROUPINGS",
    "POSTERIOR_METHODS",
    "SPLIT_COLUMNS",
    "ActionScores",
    "Evaluation",
    "FoldFitter",
    "Method",
    "ReliabilityBin",
    "RequiredScores",
    "action_calibration",
    "calibration",
    "cross_validate",
    "default_jobs",
    "fold_labels",
    "split_labels",
    "top_k_credit",
]

FloatArray = NDArray[np.float64]


class Method(str, Enum):
    """Action recognition methods compared by :func:`cross_validate`."""

    NAMES_OPEN = "names_open"
    NAMES_CLOSED = "names_closed"
    TYPES_OPEN = "types_open"
    TYPES_CLOSED = "types_closed"
    ALGORITHM3 = "algorithm3"
    MAJORITY = "majority"


#: The methods that are the KB's posterior: (typed, closed world) of each.
POSTERIOR_METHODS: dict[Method, tuple[bool, bool]] = {
    Method.NAMES_OPEN: (False, False),
    Method.NAMES_CLOSED: (False, True),
    Method.TYPES_OPEN: (True, False),
    Method.TYPES_CLOSED: (True, True),
}


@dataclass(frozen=True)
class ActionScores:
    """Accuracy and calibration of one action recognition method.

    ``log_loss``, ``brier`` and ``ece`` are ``nan`` for the methods that
    give a ranking, not probabilities (Algorithm 3).
    """

    method: Method
    top1: float
    top3: float
    log_loss: float = float("nan")
    brier: float = float("nan")
    ece: float = float("nan")
    reliability: tuple[ReliabilityBin, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": self.method.value,
            "top1": self.top1,
            "top3": self.top3,
            "log_loss": self.log_loss,
            "brier": self.brier,
            "ece": self.ece,
            "reliability": [b.to_dict() for b in self.reliability],
        }


@dataclass(frozen=True)
class RequiredScores:
    """Precision and recall of one rule's *required* objects against the
    objects involved in held-out episodes (micro-averaged)."""

    rule: str
    precision: float
    recall: float

    def to_dict(self) -> dict[str, Any]:
        return {"rule": self.rule, "precision": self.precision, "recall": self.recall}


@dataclass(frozen=True)
class ReliabilityBin:
    """One bin of the reliability table."""

    lower: float
    upper: float
    count: int
    mean_predicted: float
    observed: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "lower": self.lower,
            "upper": self.upper,
            "count": self.count,
            "mean_predicted": self.mean_predicted,
            "observed": self.observed,
        }


@dataclass(frozen=True)
class Evaluation:
    """The result of :func:`cross_validate`.

    ``episodes`` counts the held-out episodes scored (those involving at
    least one object).
    """

    episodes: int
    actions: int
    objects: int
    folds: int
    groups: str
    unseen_action_episodes: int
    action_scores: tuple[ActionScores, ...]
    required: tuple[RequiredScores, ...]
    predictions: int
    brier: float
    ece: float
    reliability: tuple[ReliabilityBin, ...]

    def action(self, method: Method | str) -> ActionScores:
        """The scores of one method."""
        wanted = Method(method)
        return next(s for s in self.action_scores if s.method is wanted)

    def to_dict(self) -> dict[str, Any]:
        return {
            "episodes": self.episodes,
            "actions": self.actions,
            "objects": self.objects,
            "folds": self.folds,
            "groups": self.groups,
            "unseen_action_episodes": self.unseen_action_episodes,
            "action_recognition": [s.to_dict() for s in self.action_scores],
            "required_objects": [r.to_dict() for r in self.required],
            "object_predictions": self.predictions,
            "brier": self.brier,
            "ece": self.ece,
            "reliability": [b.to_dict() for b in self.reliability],
        }


#: The named ways of holding episodes out together (see :func:`fold_labels`).
GROUPINGS: tuple[str, ...] = ("participant", "scene", "episode")


def fold_labels(
    episodes: EpisodeSet,
    *,
    groups: str | Sequence[str] = "participant",
    folds: int | None = None,
    seed: int = 0,
) -> NDArray[np.intp]:
    """The fold of every episode.

    Parameters
    ----------
    groups
        ``"participant"``, ``"scene"``, ``"episode"`` or one label per
        episode; episodes of a group are always in the same fold.
    folds
        ``None``: one fold per group (leave one group out); otherwise the
        groups are shuffled with *seed* and dealt into *folds* folds.

    Raises
    ------
    ParameterError
        For fewer than two groups or folds, or labels of the wrong length.
    """
    if isinstance(groups, str):
        by_name: dict[str, Sequence[str]] = dict(
            zip(
                GROUPINGS,
                (episodes.participants, episodes.scenes, episodes.episode_ids),
                strict=False,
            )
        )
        if groups not in by_name:
            raise ParameterError(
                f"groups must be one of {', '.join(GROUPINGS)} or labels, found {groups!r}"
            )
        labels: Sequence[str] = by_name[groups]
    else:
        labels = groups
    if len(labels) != len(episodes):
        raise ParameterError(f"{len(labels)} group labels for {len(episodes)} episodes")
    names, codes = np.unique(np.asarray(labels, dtype=object).astype(str), return_inverse=True)
    if len(names) < 2:
        raise ParameterError(
            f"cross-validation needs at least two groups, the episodes have {len(names)}"
            + (" (no group labels: choose groups='scene' or 'episode')" if "" in names else "")
        )
    if folds is None:
        return codes.astype(np.intp).ravel()
    if folds < 2:
        raise ParameterError(f"folds must be at least 2, found {folds!r}")
    order = np.random.default_rng(seed).permutation(len(names))
    deal = np.empty(len(names), np.intp)
    deal[order] = np.arange(len(names)) % min(folds, len(names))
    return deal[codes.ravel()]


def top_k_credit(scores: FloatArray, truth: NDArray[np.intp], k: int) -> FloatArray:
    """Expected top-*k* hit of each row under a random tie-break.

    ``truth`` < 0 marks a row whose true action cannot be predicted (credit 0).

    Examples
    --------
    >>> import numpy as np
    >>> scores = np.array([[2.0, 1.0, 1.0], [1.0, 1.0, 1.0]])
    >>> top_k_credit(scores, np.array([1, 0]), 1).tolist()
    [0.0, 0.3333333333333333]
    """
    return _top_k_credits(scores, truth, (k,))[:, 0]


def _top_k_credits(scores: FloatArray, truth: NDArray[np.intp], ks: tuple[int, ...]) -> FloatArray:
    """``(rows, len(ks))``: :func:`top_k_credit` for each *k*, the scores
    above and tied with the truth's counted once for all of them."""
    rows = np.arange(len(truth))
    safe = np.maximum(truth, 0)
    mine = scores[rows, safe][:, None]
    greater = (scores > mine).sum(axis=1)
    tied = np.maximum((scores == mine).sum(axis=1), 1)
    credits = np.empty((len(truth), len(ks)))
    for column, k in enumerate(ks):
        credit = np.clip((k - greater) / tied, 0.0, 1.0)
        credits[:, column] = np.where(truth >= 0, credit, 0.0)
    return credits


def calibration(
    predicted: FloatArray, observed: NDArray[np.bool_], *, bins: int = 10
) -> tuple[float, float, tuple[ReliabilityBin, ...]]:
    """Brier score, expected calibration error and reliability table.

    Examples
    --------
    >>> import numpy as np
    >>> brier, ece, table = calibration(np.array([0.1, 0.1, 0.9, 0.9]),
    ...                                 np.array([False, False, True, True]), bins=2)
    >>> round(brier, 3), round(ece, 3), [b.count for b in table]
    (0.01, 0.1, [2, 2])
    """
    p = np.asarray(predicted, np.float64)
    y = np.asarray(observed, bool)
    if p.size == 0:
        return float("nan"), float("nan"), ()
    return _binned_calibration(p, y, _bin_of(p, bins), bins)


def _bin_of(p: FloatArray, bins: int) -> NDArray[np.integer[Any]]:
    """The equal-width bin of every probability (a probability on an edge
    goes to the lower bin), in a byte where bins allow (folds send them)."""
    edges = np.linspace(0.0, 1.0, bins + 1)
    which = np.clip(np.digitize(p, edges[1:-1], right=True), 0, bins - 1)
    return np.asarray(which, np.uint8 if bins <= 256 else np.intp)


def _binned_calibration(
    p: FloatArray,
    y: NDArray[np.bool_],
    which: NDArray[np.integer[Any]],
    bins: int,
    *,
    owned: bool = False,
) -> tuple[float, float, tuple[ReliabilityBin, ...]]:
    """:func:`calibration` of forecasts whose bins (:func:`_bin_of`) are known.

    With *owned*, *p* is a scratch copy the caller gives up: the squared
    errors are computed in it, so that millions of forecasts (the object
    reliability of a whole cross-validation) need no temporary array.
    """
    if p.size == 0:
        return float("nan"), float("nan"), ()
    edges = np.linspace(0.0, 1.0, bins + 1)
    # In-place sums in the forecasts' order (bincount's numbers): bincount
    # would first copy the byte-sized bins into a machine-word array.
    count = np.zeros(bins, np.int64)
    np.add.at(count, which, 1)
    sum_p = np.zeros(bins)
    np.add.at(sum_p, which, p)
    # The outcomes' sum per bin is a count of True (the same number exactly).
    sum_y = np.bincount(which[y], minlength=bins).astype(np.float64)
    errors = p if owned else p.copy()
    np.subtract(errors, y, out=errors)
    np.multiply(errors, errors, out=errors)
    brier = float(errors.mean())
    table = []
    ece = 0.0
    for b in range(bins):
        if count[b] == 0:
            continue
        mean_p, freq = sum_p[b] / count[b], sum_y[b] / count[b]
        ece += count[b] / p.size * abs(mean_p - freq)
        table.append(
            ReliabilityBin(
                float(edges[b]), float(edges[b + 1]), int(count[b]), float(mean_p), float(freq)
            )
        )
    return brier, float(ece), tuple(table)


#: Episode columns a train/test split can be read from (see :func:`split_labels`).
SPLIT_COLUMNS: tuple[str, ...] = ("split", "participant", "scene")


def split_labels(episodes: EpisodeSet, column: str) -> NDArray[np.intp]:
    """Fold 0 for the episodes whose *column* is ``"train"``, fold 1 for the rest.

    Raises
    ------
    ParameterError
        For an unknown column, or when either side is empty.
    """
    values = {
        "split": episodes.split_labels(),
        "participant": episodes.participants,
        "scene": episodes.scenes,
    }
    if column not in values:
        raise ParameterError(
            f"split column must be one of {', '.join(SPLIT_COLUMNS)}, found {column!r}"
        )
    train = np.asarray(values[column], dtype=object) == "train"
    if train.all() or not train.any():
        found = sorted(set(values[column]))[:5]
        raise ParameterError(
            f"split column {column!r} must mark some episodes 'train' and some not; "
            f"its values are {found}"
        )
    return np.where(train, 0, 1).astype(np.intp)


def action_calibration(
    probabilities: FloatArray, truth: NDArray[np.intp], *, bins: int = 15
) -> tuple[float, float, float, tuple[ReliabilityBin, ...]]:
    """Log loss, Brier score, ECE of the top-1 probability, and its reliability table.

    ``truth`` < 0 marks an episode whose action the KB cannot predict (its
    probability counts as 0).

    Examples
    --------
    >>> import numpy as np
    >>> p = np.array([[0.9, 0.1], [0.6, 0.4]])
    >>> [round(x, 3) for x in action_calibration(p, np.array([0, 1]), bins=2)[:3]]
    [0.511, 0.37, 0.25]
    """
    return _action_figures(_ActionRows.of(probabilities, truth, bins), bins)


@dataclass(frozen=True, eq=False)
class _ActionRows:
    """What :func:`action_calibration` reads of each episode's posterior row:
    the true action's probability, the row's Brier score, the top-1
    probability, whether it is the truth, and its reliability bin. Rows of
    any split of the episodes give the same figures when put back in order."""

    correct: FloatArray
    brier: FloatArray
    top: FloatArray
    hit: NDArray[np.bool_]
    which: NDArray[np.integer[Any]]

    @classmethod
    def of(cls, probabilities: FloatArray, truth: NDArray[np.intp], bins: int) -> _ActionRows:
        rows = np.arange(len(truth))
        correct_p = np.where(truth >= 0, probabilities[rows, np.maximum(truth, 0)], 0.0)
        onehot = np.zeros_like(probabilities)
        onehot[rows[truth >= 0], truth[truth >= 0]] = 1.0
        brier = ((probabilities - onehot) ** 2).sum(axis=1)
        top = probabilities.argmax(axis=1)
        top_p = probabilities[rows, top]
        return cls(correct_p, brier, top_p, top == truth, _bin_of(top_p, bins))

    def take(self, keep: NDArray[np.bool_]) -> _ActionRows:
        return _ActionRows(
            self.correct[keep], self.brier[keep], self.top[keep], self.hit[keep], self.which[keep]
        )


def _action_figures(
    rows: _ActionRows, bins: int
) -> tuple[float, float, float, tuple[ReliabilityBin, ...]]:
    """Log loss, Brier score, ECE and reliability table of the rows (see
    :func:`action_calibration`)."""
    log_loss = float(-np.log(np.maximum(rows.correct, 1e-15)).mean())
    brier = float(rows.brier.mean())
    _, ece, table = _binned_calibration(rows.top, rows.hit, rows.which, bins)
    return log_loss, brier, ece, table


def _thesis_labels(counts: CountTable) -> NDArray[np.int8]:
    """The labels of ``KnowledgeBase(rule="thesis", prior="uniform").fit(counts)``:
    the thesis's integer rule on the counts (no prior, no posterior needed)."""
    thresholds = KnowledgeBase(rule="thesis", prior="uniform").thresholds
    criteria = np.stack([counts.criterion(c) for c in CRITERIA], axis=-1)
    return thesis_decision(
        np.asarray(counts.episodes, np.int64),
        np.asarray(criteria, np.int64),
        np.asarray(counts.involved, np.int64),
        thresholds,
    )


def _bayes_labels(kb: KnowledgeBase) -> NDArray[np.int8]:
    """The bayes rule's labels of *kb*'s posteriors, whichever rule *kb* decides by
    (a thesis-rule estimator's ``labels_`` are the thesis rule's)."""
    if kb.decision_rule is DecisionRule.BAYES:
        return kb.labels_
    counts = kb.counts_
    prior = (
        kb.posterior_.alpha - counts.involved,
        kb.posterior_.beta - (counts.episodes - counts.involved),
    )
    criteria = np.stack([counts.criterion(c) for c in CRITERIA], axis=-1)
    decision = decide(
        counts.involved,
        counts.episodes,
        criteria,
        prior,
        DecisionRule.BAYES,
        kb.thresholds,
        episodes_needed=False,
    )
    return decision.labels


def cross_validate(
    estimator: KnowledgeBase,
    episodes: EpisodeSet,
    *,
    groups: str | Sequence[str] = "participant",
    folds: int | None = None,
    seed: int = 0,
    split: str | None = None,
    bins: int = 10,
    action_bins: int = 15,
    progress: Callable[[int, int], None] | None = None,
    jobs: int | None = None,
) -> Evaluation:
    """Cross-validate a KB's answers (see the module docstring).

    Parameters
    ----------
    estimator
        The template: each fold fits ``KnowledgeBase(**estimator.get_params())``,
        so every parameter (prior, rule, action prior, ...) reaches the folds.
    episodes
        Per-episode data.
    groups, folds, seed
        How episodes are split (see :func:`fold_labels`).
    split
        Instead of groups: train on the episodes whose column *split* is
        ``"train"`` (``"split"``, ``"participant"`` or ``"scene"``), test on
        the rest (see :func:`split_labels`).
    bins, action_bins
        Bins of the object reliability table and of the action posterior's.
    progress
        Called as ``progress(done, total)`` with the folds fitted so far
        (the command line draws its progress bar with it).
    jobs
        Processes fitting folds at the same time (default: the processor
        cores this process may use, see :func:`default_jobs`). Every number
        of jobs gives exactly the same result; 1 fits the folds here, one
        after the other.
    """
    if not isinstance(estimator, KnowledgeBase) or not isinstance(episodes, EpisodeSet):
        raise ParameterError(
            "cross_validate takes a KnowledgeBase template and an EpisodeSet: "
            "cross_validate(KnowledgeBase(), episodes, groups='participant')"
        )
    params = estimator.get_params()
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise ParameterError(f"jobs must be a whole number of at least 1, found {jobs!r}")
    if split is not None:
        fold = split_labels(episodes, split)
        test_folds = [1]
        grouping = f"split:{split}"
    else:
        fold = fold_labels(episodes, groups=groups, folds=folds, seed=seed)
        test_folds = list(range(int(fold.max()) + 1))
        grouping = groups if isinstance(groups, str) else "labels"
    fitter = FoldFitter(params, episodes)
    n_a = len(episodes.actions)
    n_e = len(episodes)
    posterior = {
        m: _ActionRows(
            np.zeros(n_e), np.zeros(n_e), np.zeros(n_e), np.zeros(n_e, bool), np.zeros(n_e, np.intp)
        )
        for m in POSTERIOR_METHODS
    }
    credits = {m: np.zeros((len(episodes), 2)) for m in Method}
    scored = np.zeros(len(episodes), bool)
    truth_all = np.full(len(episodes), -1, np.intp)
    hits = {"bayes": np.zeros(3), "thesis": np.zeros(3)}  # true pos, predicted, actual
    probabilities: list[FloatArray] = []
    outcomes: list[NDArray[np.bool_]] = []
    object_bins: list[NDArray[np.integer[Any]]] = []
    # Folds are independent: they may run in other processes, and their
    # outcomes are assembled here in fold order, as a serial run does.
    for outcome in _fold_outcomes(fitter, fold, test_folds, jobs, progress, (bins, action_bins)):
        if outcome is None:
            continue
        rows = outcome.rows
        truth_all[rows] = outcome.truth
        scored[rows] = outcome.scored
        for method, figures in outcome.posterior.items():
            mine = posterior[method]
            mine.correct[rows] = figures.correct
            mine.brier[rows] = figures.brier
            mine.top[rows] = figures.top
            mine.hit[rows] = figures.hit
            mine.which[rows] = figures.which
        for method, credit in outcome.credits.items():
            credits[method][rows] = credit
        probabilities.append(outcome.probabilities)
        outcomes.append(outcome.outcomes)
        object_bins.append(outcome.bins)
        for rule, counted in outcome.hits.items():
            hits[rule] += counted
    if progress is not None:
        progress(len(test_folds), len(test_folds))
    evaluated = np.isin(fold, test_folds) & scored
    # A fresh concatenation: the calibration may work in it.
    brier, ece, table = _binned_calibration(
        np.concatenate(probabilities),
        np.concatenate(outcomes),
        np.concatenate(object_bins),
        bins,
        owned=True,
    )
    action_scores = []
    for method in Method:
        top1, top3 = credits[method][evaluated].mean(axis=0)
        if method in POSTERIOR_METHODS:
            log_loss, a_brier, a_ece, reliability = _action_figures(
                posterior[method].take(evaluated), action_bins
            )
            action_scores.append(
                ActionScores(
                    method, float(top1), float(top3), log_loss, a_brier, a_ece, reliability
                )
            )
        else:
            action_scores.append(ActionScores(method, float(top1), float(top3)))
    return Evaluation(
        episodes=int(evaluated.sum()),
        actions=n_a,
        objects=len(episodes.objects),
        folds=len(test_folds),
        groups=grouping,
        unseen_action_episodes=int((truth_all[evaluated] < 0).sum()),
        action_scores=tuple(action_scores),
        required=tuple(
            RequiredScores(rule, _ratio(h[0], h[1]), _ratio(h[0], h[2])) for rule, h in hits.items()
        ),
        predictions=int(sum(p.size for p in probabilities)),
        brier=brier,
        ece=ece,
        reliability=table,
    )


@dataclass(frozen=True, eq=False)
class _FoldOutcome:
    """What one held-out fold adds to the evaluation (see :func:`_fold_outcome`).

    ``posterior[method]`` holds what the calibration figures read of each
    held-out episode's posterior row; ``probabilities``, ``outcomes`` and
    ``bins`` the object predictions, whether each object was involved and
    its reliability bin; ``hits[rule]`` the true positives, predicted and
    actual required objects.
    """

    rows: NDArray[np.intp]
    truth: NDArray[np.intp]
    scored: NDArray[np.bool_]
    posterior: dict[Method, _ActionRows]
    credits: dict[Method, FloatArray]
    probabilities: FloatArray
    outcomes: NDArray[np.bool_]
    bins: NDArray[np.integer[Any]]
    hits: dict[str, list[int]]


def _fold_outcome(
    fitter: FoldFitter, test: NDArray[np.bool_], bins: int, action_bins: int
) -> _FoldOutcome | None:
    """Fit the KB without the episodes where *test* is True and score it on them."""
    if not test.any():
        return None
    episodes = fitter.episodes
    n_a = len(episodes.actions)
    kb = fitter.fit(test)
    # Algorithm 3 reads thesis-rule labels, which depend on the counts only.
    thesis_labels = _thesis_labels(kb.counts_)
    trained = kb.action_episodes_ > 0
    truth = episodes.action_index[test].astype(np.intp)
    truth = np.where(trained[truth], truth, -1)
    rows = np.flatnonzero(test)
    posterior: dict[Method, FloatArray] = {}
    scored = np.zeros(rows.size, bool)
    for typed in (False, True):
        # Each distinct observation is scored once (its row depends on it alone).
        observations = fitter._observations()[typed]
        which, inverse = np.unique(observations.codes[rows], return_inverse=True)
        batch = observations.select(which)
        scored = observations.sizes[rows] > 0
        for method, (m_typed, closed) in POSTERIOR_METHODS.items():
            if m_typed is typed:
                log_posterior = kb.action_log_posterior(batch, closed_world=closed)
                posterior[method] = np.exp(log_posterior)[inverse.ravel()]
    held_involved = episodes.involved[rows]
    inv = held_involved.astype(np.float64)
    per_action = kb.action_episodes_.astype(np.float64)
    scores = {
        **posterior,
        Method.ALGORITHM3: _algorithm3_scores(inv, thesis_labels),
        Method.MAJORITY: np.broadcast_to(per_action, (len(truth), n_a)).copy(),
    }
    credits = {}
    for method, score in scores.items():
        score = np.where(trained[None, :], score, -np.inf)
        credits[method] = _top_k_credits(score, truth, (1, 3))
    known = truth >= 0
    action_rows = truth[known]
    present = episodes.present[rows[known]]
    actual = held_involved[known]
    hits = {}
    for rule, labels in (("bayes", _bayes_labels(kb)), ("thesis", thesis_labels)):
        predicted = (labels[action_rows] == Label.REQUIRED.code) & present
        hits[rule] = [int((predicted & actual).sum()), int(predicted.sum()), int(actual.sum())]
    predicted = kb.mean_[action_rows][present]
    return _FoldOutcome(
        rows,
        truth,
        scored,
        {m: _ActionRows.of(p, truth, action_bins) for m, p in posterior.items()},
        credits,
        predicted,
        actual[present],
        _bin_of(predicted, bins),
        hits,
    )


def _can_fork() -> bool:
    """Whether this process can fork workers (not where fork is unknown or
    unsafe, as on macOS, nor inside a daemonic process such as a pool's worker)."""
    import multiprocessing
    import sys

    return (
        "fork" in multiprocessing.get_all_start_methods()
        and sys.platform != "darwin"
        and not multiprocessing.current_process().daemon
    )


def default_jobs() -> int:
    """The processes :func:`cross_validate` fits folds in by default: the
    processor cores this process may use (1 where it cannot fork workers, and
    in a process running other threads, such as a notebook kernel: a forked
    child could wait forever on a lock one of them held; ``jobs=N`` asks for
    the workers all the same)."""
    import threading

    if not _can_fork() or threading.active_count() > 1:
        return 1
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return max(1, cores)


# The fitter and fold labels forked workers read (set before the pool forks them).
_WORKER_STATE: tuple[FoldFitter, NDArray[np.intp], int, int] | None = None


def _worker_start() -> None:
    # One process per core: its numerical libraries keep to one thread.
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)


def _worker_fold_fit(wanted: tuple[str, int]) -> HierarchicalPrior:
    assert _WORKER_STATE is not None
    return _WORKER_STATE[0].fold_fit(*wanted)


def _worker_outcome(
    job: tuple[int, dict[tuple[str, int], HierarchicalPrior]],
) -> tuple[int, _FoldOutcome | None]:
    assert _WORKER_STATE is not None
    fitter, fold, bins, action_bins = _WORKER_STATE
    f, fits = job
    fitter.add_fold_fits(fits)
    return f, _fold_outcome(fitter, fold == f, bins, action_bins)


def _fold_outcomes(
    fitter: FoldFitter,
    fold: NDArray[np.intp],
    test_folds: list[int],
    jobs: int | None,
    progress: Callable[[int, int], None] | None,
    bins: tuple[int, int],
) -> Iterator[_FoldOutcome | None]:
    """The outcome of every test fold, in fold order, fitted in *jobs* processes."""
    workers = min(default_jobs() if jobs is None else jobs, len(test_folds))
    if workers > 1 and not _can_fork():
        workers = 1  # no workers here: the folds run in this process
    total = len(test_folds)
    if workers <= 1:
        for done, f in enumerate(test_folds):
            if progress is not None:
                progress(done, total)
            yield _fold_outcome(fitter, fold == f, *bins)
        return
    import multiprocessing

    global _WORKER_STATE
    # What every fold reads is made once, before the workers inherit it; the
    # priors without one calibration fold are fitted by the workers first.
    wanted = fitter.prepare([fold == f for f in test_folds])
    if progress is not None:
        progress(0, total)
    _WORKER_STATE = (fitter, fold, *bins)
    # The workers' garbage collector leaves the inherited objects alone, so
    # their memory pages stay shared instead of being copied on a first pass.
    gc.freeze()
    try:
        context = multiprocessing.get_context("fork")
        with context.Pool(workers, initializer=_worker_start) as pool:
            fits = dict(zip(wanted, pool.map(_worker_fold_fit, wanted, chunksize=1), strict=True))
            # The largest held-out folds first, so that no worker is left with
            # a large one at the end; outcomes are yielded in fold order.
            sizes = np.bincount(fold[fold >= 0], minlength=max(test_folds) + 1)
            order = sorted(test_folds, key=lambda f: (-int(sizes[f]), f))
            ready: dict[int, _FoldOutcome | None] = {}
            position = 0
            arrived = pool.imap_unordered(_worker_outcome, [(f, fits) for f in order])
            for done, (f, outcome) in enumerate(arrived, start=1):
                ready[f] = outcome
                if progress is not None:
                    progress(done, total)
                while position < total and test_folds[position] in ready:
                    yield ready.pop(test_folds[position])
                    position += 1
    finally:
        gc.unfreeze()
        _WORKER_STATE = None


@dataclass(frozen=True, eq=False)
class _FoldPriors:
    """What a fold KB's calibration folds fit their priors with, before the
    KB itself is built: its flat prior (``None``: hierarchical), pseudo-counts,
    hierarchical prior, action prior and type concentration (where the
    calibration folds' type models start)."""

    flat: Prior | None
    pseudo_alpha: FloatArray
    pseudo_beta: FloatArray
    near: HierarchicalPrior | None
    action_prior: str
    type_concentration: float | None

    def fold_prior(
        self,
        involved: NDArray[np.int64],
        episodes: NDArray[np.int64],
        start: HierarchicalPrior | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """Each pair's prior as the fold KB fits it to other counts (the same
        function as ``KnowledgeBase._fold_prior``)."""
        return refit_pair_prior(
            self.flat,
            start if start is not None else self.near,
            (self.pseudo_alpha, self.pseudo_beta),
            involved,
            episodes,
        )


class FoldFitter:
    """The KB of each cross-validation fold, from counts made once.

    ``fit(test)`` equals ``KnowledgeBase(**params).fit(episodes.select(~test))``
    (the same counts; the same maxima of the hierarchical prior's and the
    type model's fits to their tolerance, see ``tests/test_evaluation.py``,
    as their searches start near them) but counts
    nothing per fold: the per-calibration-fold sufficient statistics of all
    episodes (:class:`~semkg.recognition.FoldStatistics`) are made once per
    grouping, and a fold's are the total minus those of its held-out
    episodes. The calibration folds are a function of each episode's group
    label, so they are the ones a fit on the training episodes alone would
    use.

    Work shared between folds is done once: the distinct observations of
    the episodes (each scored once per scorer), the prior and type model
    fitted to all episodes (where every fold's searches start) and, when the
    held-out episodes lie in one calibration fold, that fold's scorer
    (fitted on all episodes but the fold's, whichever group is held out).

    Parameters
    ----------
    params
        The KnowledgeBase parameters of every fold.
    episodes
        All episodes.
    """

    def __init__(self, params: dict[str, Any], episodes: EpisodeSet) -> None:
        self.params = params
        self.episodes = episodes
        self._totals: dict[str, tuple[NDArray[np.intp], FoldStatistics]] = {}
        self._index: dict[bool, ObservationIndex] | None = None
        self._prior: HierarchicalPrior | None = None
        self._types: float | None = None
        self._shared: dict[tuple[str, int], ActionScorer] = {}
        self._fold_fits: dict[tuple[str, int], HierarchicalPrior] = {}
        self._groups: tuple[tuple[NDArray[Any], NDArray[np.intp]], ...] | None = None

    def prepare(self, tests: Sequence[NDArray[np.bool_]]) -> list[tuple[str, int]]:
        """Make now what the folds holding out *tests* share, so that
        processes forked from here inherit it instead of each making it.

        Returns the priors without one calibration fold that the folds
        will read and that are not made yet (see :meth:`fold_fit`): they
        can be fitted elsewhere and given back with :meth:`add_fold_fits`.
        """
        if self.params.get("taxonomy") is not None:
            return []
        _ = self.episodes.involved
        self._observations()
        hierarchical = KnowledgeBase(**self.params).flat_prior is None
        wanted: list[tuple[str, int]] = []
        for test in tests:
            train = ~np.asarray(test, bool)
            key = choose_calibration_key(*(self._labels_of(train, which) for which in (0, 1)))
            total = self._total(key)[1]
            self._full_types(key)
            if hierarchical:
                self._full_prior(key)
                wanted += [(key, f) for f in total.folds if (key, f) not in self._fold_fits]
        return list(dict.fromkeys(wanted))

    def fold_fit(self, key: str, f: int) -> HierarchicalPrior:
        """The hierarchical prior of all episodes but calibration fold *f*'s (grouped by *key*)."""
        return self._without_fold(key, f)

    def add_fold_fits(self, fits: dict[tuple[str, int], HierarchicalPrior]) -> None:
        """Keep priors :meth:`fold_fit` made elsewhere (the same numbers)."""
        self._fold_fits.update(fits)

    def _labels_of(self, train: NDArray[np.bool_], which: int) -> set[str]:
        """The distinct participants (*which* 0) or scenes (1) of the training episodes."""
        if self._groups is None:
            self._groups = tuple(
                np.unique(np.asarray(labels, dtype=object).astype(str), return_inverse=True)
                for labels in (self.episodes.participants, self.episodes.scenes)
            )
        names, codes = self._groups[which]
        # Which groups have a training episode: a count per group, no sort.
        seen = np.bincount(codes.ravel()[train], minlength=len(names))
        return {str(name) for name in names[np.flatnonzero(seen)]}

    def _scorers(
        self,
        key: str,
        stats: FoldStatistics,
        fold_kb: _FoldPriors,
        held_folds: NDArray[np.intp],
    ) -> dict[int, ActionScorer]:
        """The calibration fold scorers of a KB fitted on *stats*.

        When all held-out episodes lie in one calibration fold, that fold's
        scorer is fitted on all episodes but the fold's, whichever group
        is held out: fitted once and kept. Every fold's prior search starts
        near its maximum (:meth:`_calibration_prior`).
        """
        action_prior = fold_kb.action_prior
        shared = np.unique(held_folds)
        shared_fold = int(shared[0]) if shared.size == 1 else None
        if shared_fold is not None and (key, shared_fold) not in self._shared:
            self._shared[(key, shared_fold)] = fold_scorers(
                self._total(key)[1],
                self._calibration_prior(fold_kb, key, shared_fold, shared=True),
                action_prior,
                folds=[shared_fold],
            )[shared_fold]
        others = [f for f in stats.folds if f != shared_fold]
        # One call for the other folds: the statistics' totals are summed once.
        fitted = fold_scorers(
            stats,
            {f: self._calibration_prior(fold_kb, key, f, shared=False) for f in others},
            action_prior,
            folds=others,
            type_start=fold_kb.type_concentration,
        )
        return {f: self._shared[(key, f)] if f == shared_fold else fitted[f] for f in stats.folds}

    def _calibration_prior(
        self, fold_kb: _FoldPriors, key: str, f: int, *, shared: bool
    ) -> FoldPrior:
        """The fold KB's prior for calibration fold *f*, its search started near the maximum.

        Leaving out the outer fold's group and the calibration fold's moves
        the hyper-parameters about as the two do one at a time: the start
        is the fold KB's prior plus the change from all episodes to all but
        fold *f* (for the shared fold, that fit itself).
        """
        near = fold_kb.near
        if fold_kb.flat is not None or near is None:
            return fold_kb.fold_prior
        full = self._full_prior(key)
        without_fold = self._without_fold(key, f)
        if shared:
            return partial(fold_kb.fold_prior, start=without_fold)
        start = HierarchicalPrior(
            near.intercept + without_fold.intercept - full.intercept,
            near.action_effects + without_fold.action_effects - full.action_effects,
            near.object_effects + without_fold.object_effects - full.object_effects,
            near.concentration * without_fold.concentration / full.concentration,
        )
        return partial(fold_kb.fold_prior, start=start)

    def _without_fold(self, key: str, f: int) -> HierarchicalPrior:
        """The hierarchical prior fitted to all episodes but calibration fold *f*'s."""
        if (key, f) not in self._fold_fits:
            total = self._total(key)[1]
            types = total.total_types() - total.type_counts[f]
            self._fold_fits[(key, f)] = fit_hierarchical_prior(
                types[..., 1:].sum(axis=-1), types.sum(axis=-1), start=self._full_prior(key)
            )
        return self._fold_fits[(key, f)]

    def _full_types(self, key: str) -> float:
        """The type model's concentration fitted to all episodes (every fold's start)."""
        if self._types is None:
            self._types = fit_type_model(self._total(key)[1].total_types()).concentration
        return self._types

    def _full_prior(self, key: str) -> HierarchicalPrior:
        """The hierarchical prior fitted to all episodes (every fold's start)."""
        if self._prior is None:
            counts = counts_of(self._total(key)[1], (self.episodes.actions, self.episodes.objects))
            self._prior = fit_hierarchical_prior(counts.involved, counts.episodes)
        return self._prior

    def _observations(self) -> dict[bool, ObservationIndex]:
        # Every fold scores the same episodes' observations: found once.
        if self._index is None:
            self._index = observation_indexes(self.episodes)
        return self._index

    def _total(self, key: str) -> tuple[NDArray[np.intp], FoldStatistics]:
        if key not in self._totals:
            fold = calibration_groups(self.episodes, key)
            # Counted a block of episodes at a time; each fold makes the cells
            # of its own few held-out episodes (no table of every episode's).
            self._totals[key] = (fold, FoldStatistics.of(self.episodes, fold))
        return self._totals[key]

    def fit(self, test: NDArray[np.bool_]) -> KnowledgeBase:
        """The KB fitted on the episodes where *test* is False."""
        episodes = self.episodes
        train = ~np.asarray(test, bool)
        if self.params.get("taxonomy") is not None:
            # The taxonomy adds objects per episode set: fit the training set itself.
            return KnowledgeBase(**self.params).fit(episodes.select(train))
        key = choose_calibration_key(*(self._labels_of(train, which) for which in (0, 1)))
        inner, total = self._total(key)
        stats = total.without(
            episodes.select(~train),
            inner[~train],
            sizes=self._observations()[False].sizes[~train],
        )
        kb = KnowledgeBase(**self.params)
        # The state uncalibrated_state gives, its type model's search started
        # from the fit on all episodes (the same maximum, to 1e-6 or closer).
        types = stats.total_types()
        state = RestoredState(
            hierarchical_prior=None,
            type_counts=types,
            type_concentration=fit_type_model(types, start=self._full_types(key)).concentration,
            temperatures=Temperatures(),
            action_episodes=stats.total_per_action(),
            size_counts=stats.total_sizes(),
        )
        counts = counts_of(stats, (episodes.actions, episodes.objects))
        if kb.flat_prior is None:
            # Started from the fit on all episodes, a fold's prior reaches the
            # maximum (to the fit's tolerance) in fewer steps.
            fitted = fit_hierarchical_prior(
                counts.involved, counts.episodes, start=self._full_prior(key)
            )
            state = replace(state, hierarchical_prior=fitted)
        if len(stats.folds) >= 2:
            # The temperatures first, so the KB is built once, calibrated.
            fold_kb = _FoldPriors(
                kb.flat_prior,
                *kb._pseudo_arrays(counts),
                state.hierarchical_prior,
                kb.action_prior,
                state.type_concentration,
            )
            scorers = self._scorers(key, stats, fold_kb, inner[~train])
            # Held-out episodes of the outer fold get no calibration fold (-1).
            held = held_out_scores(
                episodes, np.where(train, inner, -1), scorers, index=self._observations()
            )
            state = replace(state, temperatures=temperatures_from_scores([held]))
        kb._fit_restored(counts, state)
        return kb


def _ratio(a: float, b: float) -> float:
    return float(a / b) if b else float("nan")


def _algorithm3_scores(involved: FloatArray, labels: NDArray[np.int8]) -> FloatArray:
    """Thesis Algorithm 3 as a score: matched objects first, then required ones;
    actions matching none tie at the bottom."""
    from scipy import sparse  # on first use: keeps it off the import path

    req = (labels == Label.REQUIRED.code).astype(np.float64)
    usable = req + (labels == Label.OPTIONAL.code)
    # Sums of a few 0/1 terms per episode: exact in any order, sparse is cheapest.
    rows = sparse.csr_matrix(involved)
    matched = np.asarray(rows @ usable.T)
    n_required = np.asarray(rows @ req.T)
    score = matched * (labels.shape[1] + 1) + n_required
    return np.where(matched > 0, score, -1.0)
