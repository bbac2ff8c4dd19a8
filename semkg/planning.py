"""What to record next: the expected value of information of more episodes.

The pairs to decide are those the KB marks undecided (``kb.undecided_``,
under either rule). A pair becomes *decided* when the largest posterior
region mass of its involvement rate reaches the decisiveness level
(``decisive``, 0.8; :func:`semkg.stats.decided_probability`). If
``m`` more episodes of action *a* are recorded in scene *s*, the number
``x`` of them that involve object *o* follows the beta-binomial predictive
``BetaBin(m, alpha_s, beta_s)`` of that scene, where ``Beta(alpha_s,
beta_s)`` is the prior updated with the pair's episodes *in that scene*
(so recording in the setup where the jar stands in front of the lighter is
predicted to add jar involvements, and recording elsewhere not); the
pooled posterior then becomes ``Beta(alpha + x, beta + m - x)``. The
expected gain of the recording is the expected number of undecided pairs
of the action that this decides. Pairs already decided are taken to stay
decided (more data rarely undoes a decision at the 0.8 level, and counting
that would reward recording nothing).

:func:`recording_plan` ranks every (action, scene) by the gain per episode
at the number of episodes that maximises it, up to ``max_episodes``.

Examples
--------
>>> from semkg import KnowledgeBase, thesis_episodes
>>> plan = recording_plan(KnowledgeBase().fit(thesis_episodes()))
>>> plan[0].expected_gain > 0
True
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from semkg.answers import episodes_needed_json
from semkg.errors import ParameterError
from semkg.kb import KnowledgeBase, check_is_fitted
from semkg.stats import LABELS, Label, decided_probability

__all__ = [
    "PlanStep",
    "UndecidedPair",
    "decided_probability",
    "recording_plan",
    "undecided_pairs",
]


@dataclass(frozen=True)
class UndecidedPair:
    """A pair whose label is not yet decisive, and the further episodes of its
    action that would likely decide it (``inf`` when none would)."""

    action: str
    object: str
    label: Label
    confidence: float
    episodes_needed: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "action": self.action,
            "object": self.object,
            "label": self.label.value,
            "confidence": self.confidence,
            "episodes_needed": episodes_needed_json(self.episodes_needed),
        }


@dataclass(frozen=True)
class PlanStep:
    """Record ``episodes`` more episodes of ``action`` in ``scene`` (``""``:
    any scene) to decide ``expected_gain`` of its ``undecided`` pairs."""

    action: str
    scene: str
    episodes: int
    expected_gain: float
    gain_per_episode: float
    undecided: int

    def to_dict(self) -> dict[str, Any]:
        return {
            "action": self.action,
            "scene": self.scene,
            "episodes": self.episodes,
            "expected_gain": self.expected_gain,
            "gain_per_episode": self.gain_per_episode,
            "undecided": self.undecided,
        }


def undecided_pairs(kb: KnowledgeBase) -> tuple[UndecidedPair, ...]:
    """The KB's undecided pairs, fewest episodes needed first."""
    check_is_fitted(kb)
    rows = [
        UndecidedPair(
            action=kb.actions[i],
            object=kb.objects[j],
            label=LABELS[int(kb.labels_[i, j])],
            confidence=float(kb.confidence_[i, j]),
            episodes_needed=float(kb.episodes_needed_[i, j]),
        )
        for i, j in zip(*np.nonzero(kb.undecided_), strict=False)
    ]
    rows.sort(key=lambda r: (r.episodes_needed, r.action, r.object))
    return tuple(rows)


def recording_plan(
    kb: KnowledgeBase,
    *,
    by_scene: bool = True,
    max_episodes: int = 30,
    top: int | None = None,
    exclude: Collection[tuple[str, str, str]] = (),
) -> tuple[PlanStep, ...]:
    """Rank (action, scene) recordings by expected gain in decided labels.

    Parameters
    ----------
    kb
        A fitted KB. With per-episode data and scenes, each scene's own
        predictive is used and objects count only in the scenes (and the
        share of episodes) where they were present; otherwise the pooled
        posterior is the predictive and ``scene`` is ``""``.
    by_scene
        Plan per scene (default) or per action only.
    max_episodes
        Largest batch considered per step.
    top
        Keep only the best steps.
    exclude
        ``(action, object, scene)`` triples whose recordings should not
        count: a pair flagged as confounded by a scene would only be
        "decided" by more of the artifact there (see
        :func:`semkg.confounds.find_confounds`).

    Returns
    -------
    tuple of PlanStep
        Steps with a positive expected gain, by decreasing gain per
        episode; ``episodes`` is the batch size that maximises it.
    """
    check_is_fitted(kb)
    if max_episodes < 1:
        raise ParameterError(f"max_episodes must be at least 1, found {max_episodes!r}")
    thresholds = kb.thresholds
    # The pairs the KB itself reports undecided (under either rule): a pair the
    # thesis rule leaves undecided but whose posterior is decisive is counted
    # as decided by one more episode, as kb.episodes_needed_ says.
    steps, rows = _candidate_rows(kb, kb.undecided_, by_scene=by_scene, exclude=set(exclude))
    if not steps:
        return ()
    step_of = np.array([r[0] for r in rows], np.intp)
    pair = np.array([r[1] for r in rows], np.intp).reshape(-1, 2)
    share = np.array([r[2] for r in rows])
    pred_alpha = np.array([r[3] for r in rows])
    pred_beta = np.array([r[4] for r in rows])
    alpha = np.asarray(kb.posterior_.alpha[pair[:, 0], pair[:, 1]], np.float64)
    beta = np.asarray(kb.posterior_.beta[pair[:, 0], pair[:, 1]], np.float64)
    # Many rows share their parameters (same counts in many scenes): compute
    # each distinct row once.
    distinct, inverse = np.unique(
        np.stack([alpha, beta, pred_alpha, pred_beta, share], axis=1), axis=0, return_inverse=True
    )
    inverse = inverse.ravel()
    gains = np.zeros((len(steps), max_episodes))
    for m in range(1, max_episodes + 1):
        batch = np.rint(distinct[:, 4] * m).astype(np.int64)
        p = decided_probability(
            distinct[:, 0], distinct[:, 1], distinct[:, 2], distinct[:, 3], batch, thresholds
        )
        np.add.at(gains[:, m - 1], step_of, np.where(batch > 0, p, 0.0)[inverse])
    per_episode = gains / np.arange(1, max_episodes + 1)
    best = np.argmax(per_episode - 1e-12 * np.arange(max_episodes), axis=1)
    plan = [
        PlanStep(
            action=action,
            scene=scene,
            episodes=int(best[s] + 1),
            expected_gain=float(gains[s, best[s]]),
            gain_per_episode=float(per_episode[s, best[s]]),
            undecided=count,
        )
        for s, (action, scene, count) in enumerate(steps)
        if gains[s, best[s]] > 1e-9
    ]
    plan.sort(key=lambda p: (-p.gain_per_episode, -p.expected_gain, p.action, p.scene))
    return tuple(plan if top is None else plan[:top])


def _candidate_rows(
    kb: KnowledgeBase,
    undecided: NDArray[np.bool_],
    *,
    by_scene: bool,
    exclude: set[tuple[str, str, str]],
) -> tuple[list[tuple[str, str, int]], list[tuple[int, tuple[int, int], float, float, float]]]:
    """Steps (action, scene, undecided count) and one row per affected pair:
    (step, (action, object), presence share, predictive alpha, predictive beta)."""
    episodes = kb.episodes_
    steps: list[tuple[str, str, int]] = []
    rows: list[tuple[int, tuple[int, int], float, float, float]] = []
    use_scenes = by_scene and episodes is not None and any(episodes.scenes)
    if use_scenes and episodes is not None:
        # Computed once: ``involved`` is a fresh (E, O) reduction on each access.
        all_involved = episodes.involved
        scenes = np.asarray(episodes.scenes, dtype=object)
    for i, action in enumerate(kb.actions):
        cols = np.flatnonzero(undecided[i])
        if cols.size == 0:
            continue
        if not use_scenes or episodes is None:
            steps.append((action, "", int(cols.size)))
            for j in cols:
                rows.append(
                    (
                        len(steps) - 1,
                        (i, int(j)),
                        1.0,
                        float(kb.posterior_.alpha[i, j]),
                        float(kb.posterior_.beta[i, j]),
                    )
                )
            continue
        in_action = episodes.action_index == i
        for scene in sorted(set(scenes[in_action].tolist())):
            mask = in_action & (scenes == scene)
            present = episodes.present[mask][:, cols]
            involved = all_involved[mask][:, cols]
            n = present.sum(axis=0)
            k = involved.sum(axis=0)
            share = n / max(int(mask.sum()), 1)
            steps.append((action, str(scene), int((n > 0).sum())))
            for x, j in enumerate(cols):
                if n[x] == 0 or (action, kb.objects[j], str(scene)) in exclude:
                    continue
                rows.append(
                    (
                        len(steps) - 1,
                        (i, int(j)),
                        float(share[x]),
                        float(kb.prior_alpha_[i, j] + k[x]),
                        float(kb.prior_beta_[i, j] + n[x] - k[x]),
                    )
                )
    return steps, rows
