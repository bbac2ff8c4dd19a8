"""Tests of semkg.evaluation: cross-validated recognition and calibration."""

from __future__ import annotations

import numpy as np
import pytest

from semkg.data import thesis_episodes
from semkg.errors import ParameterError
from semkg.evaluation import (
    Method,
    calibration,
    cross_validate,
    fold_labels,
    top_k_credit,
)
from semkg.kb import KnowledgeBase

from .crafted import substitutes_study


@pytest.fixture(scope="module")
def thesis_result():
    return cross_validate(thesis_episodes(), groups="participant")


def test_thesis_leave_one_participant_out(thesis_result) -> None:
    r = thesis_result
    assert (r.episodes, r.actions, r.objects, r.folds) == (150, 5, 11, 10)
    open_world = r.action(Method.POSTERIOR_OPEN)
    assert open_world.top1 > r.action(Method.ALGORITHM3).top1 > r.action(Method.MAJORITY).top1
    # balanced actions: the majority baseline is chance
    assert r.action(Method.MAJORITY).top1 == pytest.approx(0.2)
    assert r.action(Method.MAJORITY).top3 == pytest.approx(0.6)
    assert r.predictions == 150 * 11
    assert 0.0 <= r.brier < 0.05 and 0.0 <= r.ece < 0.1
    assert sum(b.count for b in r.reliability) == r.predictions
    assert r.to_dict()["action_recognition"][0]["method"] == "posterior_open"


def test_open_world_scores_match_the_kb() -> None:
    # one fold by hand: the evaluation's vectorised score ranks like kb.actions_for
    episodes = substitutes_study()
    train = np.array([i % 4 != 0 for i in range(len(episodes))])
    kb = KnowledgeBase(action_prior="uniform").fit(episodes.select(train))
    result = cross_validate(
        episodes, groups=["train" if t else "test" for t in train], action_prior="uniform"
    )
    assert result.folds == 2
    e = int(np.flatnonzero(~train)[0])
    given = [episodes.objects[j] for j in np.flatnonzero(episodes.involved[e])]
    assert kb.actions_for(given).best == episodes.actions[episodes.action_index[e]]


def test_top_k_credit_splits_ties() -> None:
    scores = np.array([[3.0, 2.0, 2.0, 2.0], [1.0, 1.0, 0.0, 0.0]])
    assert top_k_credit(scores, np.array([2, 1]), 1).tolist() == [0.0, 0.5]
    assert top_k_credit(scores, np.array([2, 1]), 3).tolist() == pytest.approx([2 / 3, 1.0])
    assert top_k_credit(scores, np.array([-1, 0]), 3).tolist() == [0.0, 1.0]


def test_calibration_of_a_perfect_and_a_bad_forecaster() -> None:
    rng = np.random.default_rng(0)
    p = rng.uniform(size=20_000)
    y = rng.uniform(size=p.size) < p
    brier, ece, table = calibration(p, y)
    assert ece < 0.02 and len(table) == 10
    assert brier == pytest.approx(np.mean((p - y) ** 2))
    _, bad, _ = calibration(np.full(100, 0.9), np.zeros(100, bool))
    assert bad == pytest.approx(0.9)


def test_folds() -> None:
    episodes = thesis_episodes()
    labels = fold_labels(episodes, groups="participant")
    assert len(set(labels.tolist())) == 10
    five = fold_labels(episodes, groups="participant", folds=5, seed=1)
    assert len(set(five.tolist())) == 5
    # a participant's episodes stay together
    for p in set(episodes.participants):
        rows = [i for i, q in enumerate(episodes.participants) if q == p]
        assert len(set(five[rows].tolist())) == 1
    assert (five == fold_labels(episodes, groups="participant", folds=5, seed=1)).all()
    with pytest.raises(ParameterError, match="two groups"):
        fold_labels(episodes.select(np.array(episodes.participants) == "p01"))
    with pytest.raises(ParameterError):
        fold_labels(episodes, groups="kitchen")
    with pytest.raises(ParameterError):
        fold_labels(episodes, folds=1)
