"""How well the KB answers on episodes it has not seen: cross-validation.

Episodes are split by group (participant, scene, or any labels): every
fold's KB is fitted on the other groups' episodes and asked about the
held-out ones.

Action recognition
    From the objects a held-out episode involved, rank the actions:
    ``posterior_open`` and ``posterior_closed`` (the KB's posterior over
    actions, see :meth:`semkg.kb.KnowledgeBase.actions_for`; closed world
    multiplies ``1 - p(o | a)`` for the objects *present* in the episode but
    not involved, as absent objects are unobserved), ``algorithm3`` (the
    thesis's deterministic Algorithm 3 on thesis-rule labels: most given
    objects required or optional, then most required) and ``majority`` (the
    most frequent training action). Top-k accuracy counts ties fairly: an
    action tied with *t* others for the last places gets the expected credit
    of a random tie-break. Episodes whose action has no training episode
    count as misses for every method.
Object prediction
    For each held-out episode and each object present, the predictive
    probability ``p(o | a)`` (posterior mean of the involvement rate) that
    it is involved: Brier score, expected calibration error (equal-width
    bins, weighted by count) and the reliability table; and the precision
    and recall of the *required* objects (bayes and thesis rules) against
    the objects actually involved.

Examples
--------
>>> from semkg import thesis_episodes
>>> result = cross_validate(thesis_episodes(), groups="participant")
>>> result.folds, result.action("posterior_open").top1 > result.action("majority").top1
(10, True)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from semkg.episodes import CRITERIA, EpisodeSet
from semkg.errors import ParameterError
from semkg.kb import KnowledgeBase
from semkg.stats import Label, thesis_decision

__all__ = [
    "GROUPINGS",
    "ActionScores",
    "Evaluation",
    "Method",
    "ReliabilityBin",
    "RequiredScores",
    "calibration",
    "cross_validate",
    "fold_labels",
    "top_k_credit",
]

FloatArray = NDArray[np.float64]


class Method(str, Enum):
    """Action recognition methods compared by :func:`cross_validate`."""

    POSTERIOR_OPEN = "posterior_open"
    POSTERIOR_CLOSED = "posterior_closed"
    ALGORITHM3 = "algorithm3"
    MAJORITY = "majority"


@dataclass(frozen=True)
class ActionScores:
    """Top-1 and top-3 accuracy of one action recognition method."""

    method: Method
    top1: float
    top3: float

    def to_dict(self) -> dict[str, Any]:
        return {"method": self.method.value, "top1": self.top1, "top3": self.top3}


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
    """The result of :func:`cross_validate`."""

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
            zip(GROUPINGS, (episodes.participants, episodes.scenes, episodes.episode_ids))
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
    rows = np.arange(len(truth))
    safe = np.maximum(truth, 0)
    mine = scores[rows, safe][:, None]
    greater = (scores > mine).sum(axis=1)
    tied = (scores == mine).sum(axis=1)
    credit = np.clip((k - greater) / np.maximum(tied, 1), 0.0, 1.0)
    return np.where(truth >= 0, credit, 0.0)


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
    y = np.asarray(observed, bool).astype(np.float64)
    if p.size == 0:
        return float("nan"), float("nan"), ()
    brier = float(np.mean((p - y) ** 2))
    edges = np.linspace(0.0, 1.0, bins + 1)
    which = np.clip(np.digitize(p, edges[1:-1], right=True), 0, bins - 1)
    count = np.bincount(which, minlength=bins)
    sum_p = np.bincount(which, weights=p, minlength=bins)
    sum_y = np.bincount(which, weights=y, minlength=bins)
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


def cross_validate(
    episodes: EpisodeSet,
    *,
    groups: str | Sequence[str] = "participant",
    folds: int | None = None,
    seed: int = 0,
    prior: str = "uniform",
    action_prior: str = "episodes",
    required: float = 0.9,
    not_required: float = 0.3,
    bins: int = 10,
) -> Evaluation:
    """Cross-validate the KB's answers by group (see the module docstring).

    Parameters
    ----------
    episodes
        Per-episode data.
    groups, folds, seed
        How episodes are split (see :func:`fold_labels`).
    prior, required, not_required
        Settings of every fold's KB.
    action_prior
        ``"episodes"`` (default): the posterior over actions starts from
        the training share of each action; ``"uniform"``: equal.
    bins
        Bins of the reliability table.
    """
    if action_prior not in ("episodes", "uniform"):
        raise ParameterError(
            f"action_prior must be 'episodes' or 'uniform', found {action_prior!r}"
        )
    fold = fold_labels(episodes, groups=groups, folds=folds, seed=seed)
    n_folds = int(fold.max()) + 1
    involved = episodes.involved
    n_a = len(episodes.actions)
    credits = {m: np.zeros((len(episodes), 2)) for m in Method}
    hits = {"bayes": np.zeros(3), "thesis": np.zeros(3)}  # true pos, predicted, actual
    probabilities: list[FloatArray] = []
    outcomes: list[NDArray[np.bool_]] = []
    unseen = 0
    for f in range(n_folds):
        test = fold == f
        if not test.any():
            continue
        counts = episodes.select(~test).counts()
        kb = KnowledgeBase(prior=prior, required=required, not_required=not_required).fit(counts)
        criteria = np.stack([counts.criterion(c) for c in CRITERIA], axis=-1)
        thesis_labels = thesis_decision(counts.episodes, criteria, counts.involved, kb.thresholds_)
        trained = counts.episodes_per_action() > 0
        per_action = np.bincount(episodes.action_index[~test], minlength=n_a).astype(np.float64)
        truth = episodes.action_index[test].astype(np.intp)
        truth = np.where(trained[truth], truth, -1)
        unseen += int((truth < 0).sum())
        inv = involved[test].astype(np.float64)
        absent_inv = (episodes.present[test] & ~involved[test]).astype(np.float64)
        log_p, log_q = np.log(kb.mean_), np.log1p(-kb.mean_)
        base = np.zeros(n_a)
        if action_prior == "episodes":
            base[trained] = np.log(per_action[trained] / per_action.sum())
        open_score = inv @ log_p.T + base
        scores = {
            Method.POSTERIOR_OPEN: open_score,
            Method.POSTERIOR_CLOSED: open_score + absent_inv @ log_q.T,
            Method.ALGORITHM3: _algorithm3_scores(inv, thesis_labels),
            Method.MAJORITY: np.broadcast_to(per_action, (len(truth), n_a)).copy(),
        }
        for method, score in scores.items():
            score = np.where(trained[None, :], score, -np.inf)
            credits[method][test, 0] = top_k_credit(score, truth, 1)
            credits[method][test, 1] = top_k_credit(score, truth, 3)
        known = truth >= 0
        rows = truth[known]
        present = episodes.present[test][known]
        actual = involved[test][known]
        probabilities.append(kb.mean_[rows][present])
        outcomes.append(actual[present])
        for rule, labels in (("bayes", kb.labels_), ("thesis", thesis_labels)):
            predicted = (labels[rows] == Label.REQUIRED.code) & present
            hits[rule] += [(predicted & actual).sum(), predicted.sum(), actual.sum()]
    brier, ece, table = calibration(
        np.concatenate(probabilities), np.concatenate(outcomes), bins=bins
    )
    return Evaluation(
        episodes=len(episodes),
        actions=n_a,
        objects=len(episodes.objects),
        folds=n_folds,
        groups=groups if isinstance(groups, str) else "labels",
        unseen_action_episodes=unseen,
        action_scores=tuple(
            ActionScores(m, float(credits[m][:, 0].mean()), float(credits[m][:, 1].mean()))
            for m in Method
        ),
        required=tuple(
            RequiredScores(rule, _ratio(h[0], h[1]), _ratio(h[0], h[2])) for rule, h in hits.items()
        ),
        predictions=int(sum(p.size for p in probabilities)),
        brier=brier,
        ece=ece,
        reliability=table,
    )


def _ratio(a: float, b: float) -> float:
    return float(a / b) if b else float("nan")


def _algorithm3_scores(involved: FloatArray, labels: NDArray[np.int8]) -> FloatArray:
    """Thesis Algorithm 3 as a score: matched objects first, then required ones;
    actions matching none tie at the bottom."""
    req = (labels == Label.REQUIRED.code).astype(np.float64)
    usable = req + (labels == Label.OPTIONAL.code)
    matched = involved @ usable.T
    n_required = involved @ req.T
    score = matched * (labels.shape[1] + 1) + n_required
    return np.where(matched > 0, score, -1.0)
