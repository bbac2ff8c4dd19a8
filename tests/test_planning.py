"""Tests of semkg.planning: what to record next."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from semkg.data import thesis_episodes
from semkg.kb import KnowledgeBase
from semkg.planning import decided_probability, recording_plan, undecided_pairs
from semkg.stats import BetaPosterior, Thresholds, region_masses

from .crafted import make_episodes


def test_decided_probability_matches_brute_force() -> None:
    thresholds = Thresholds()
    a, b, pa, pb, m = 5.0, 4.0, 2.0, 7.0, 12
    expected = 0.0
    for x in range(m + 1):
        pmf = stats.betabinom.pmf(x, m, pa, pb)
        masses = region_masses(BetaPosterior([a + x], [b + m - x]), thresholds)[0]
        expected += pmf * (masses.max() >= thresholds.decisive)
    got = decided_probability(
        np.array([a]), np.array([b]), np.array([pa]), np.array([pb]), np.array([m]), thresholds
    )
    assert got[0] == pytest.approx(expected)


def test_thesis_undecided_and_plan(thesis_kb: KnowledgeBase) -> None:
    pairs = {(u.action, u.object) for u in undecided_pairs(thesis_kb)}
    assert pairs == {("write something down", "paper"), ("light the candle", "jar")}
    plan = recording_plan(thesis_kb)
    assert plan and all(step.expected_gain > 0 for step in plan)
    assert all(step.episodes >= 1 for step in plan)
    # the plan is ranked by gain per episode
    rates = [s.gain_per_episode for s in plan]
    assert rates == sorted(rates, reverse=True)
    assert {s.scene for s in plan} <= {"setup1", "setup2", "setup3"}


def test_excluding_a_confounded_setup(thesis_kb: KnowledgeBase) -> None:
    steps = recording_plan(thesis_kb, exclude=[("light the candle", "jar", "setup3")])
    assert ("light the candle", "setup3") not in {(s.action, s.scene) for s in steps}
    assert ("light the candle", "setup1") in {(s.action, s.scene) for s in steps}


def test_scene_predictive_is_the_scene_s_own() -> None:
    # involved in all 10 episodes of scene a, in 1 of 2 of scene b: 11/12 pooled, undecided
    rows = [("act", "", "a", {"x": "110"}) for _ in range(10)]
    rows += [("act", "", "b", {"x": "110"}), ("act", "", "b", {})]
    kb = KnowledgeBase(prior="uniform").fit(make_episodes(rows, ["x"]))  # Beta(1, 1)
    assert kb.undecided_[0, 0]
    steps = recording_plan(kb, max_episodes=40)
    # one more episode in b is not involved with b's predictive 1/2 (Beta(2, 2)),
    # and that alone decides the pair (optional)
    assert (steps[0].scene, steps[0].episodes) == ("b", 1)
    assert steps[0].expected_gain == pytest.approx(0.5)
    # with the pooled predictive the same outcome has probability 2/14
    pooled = recording_plan(kb, by_scene=False, max_episodes=1)
    assert [s.scene for s in pooled] == [""]
    assert pooled[0].expected_gain == pytest.approx(2 / 14)


def test_nothing_to_plan_when_all_decided() -> None:
    rows = [("act", "", "", {"x": "110"}) for _ in range(40)]
    kb = KnowledgeBase().fit(make_episodes(rows, ["x", "y"]))
    assert undecided_pairs(kb) == ()
    assert recording_plan(kb) == ()


def test_counts_only_plans_per_action(thesis_kb: KnowledgeBase) -> None:
    kb = KnowledgeBase().fit(thesis_kb.counts_)
    plan = recording_plan(kb)
    assert plan and {s.scene for s in plan} == {""}
    assert plan[0].to_dict().keys() >= {"action", "scene", "episodes", "expected_gain"}


def test_one_decided_probability() -> None:
    from semkg import stats as semkg_stats

    assert decided_probability is semkg_stats.decided_probability


def test_thesis_rule_plans_for_the_pairs_it_leaves_undecided() -> None:
    kb = KnowledgeBase(rule="thesis", prior="uniform").fit(thesis_episodes())
    undecided = {(u.action, u.object) for u in undecided_pairs(kb)}
    expected = {
        (kb.actions[i], kb.objects[j]) for i, j in zip(*np.nonzero(kb.undecided_), strict=True)
    }
    assert undecided == expected and undecided
    # The plan's actions are those with undecided pairs under this rule.
    plan = recording_plan(kb)
    assert {s.action for s in plan} == {a for a, _ in undecided}


def test_thesis_undecided_but_decisive_posterior_needs_one_episode() -> None:
    # In hand in 27 of 30 episodes, moved in 27, involved in all 30: required by
    # the thesis rule with confidence P(rate >= 0.9 | 27 of 30) < 0.8, so
    # undecided; the involvement posterior Beta(31, 1) is decisive already.
    rows = [("act", "", "", {"x": "110"}) for _ in range(24)]
    rows += [("act", "", "", {"x": "100"}) for _ in range(3)]
    rows += [("act", "", "", {"x": "010"}) for _ in range(3)]
    kb = KnowledgeBase(rule="thesis", prior="uniform").fit(make_episodes(rows, ["x"]))
    pair = kb.pair("act", "x")
    assert pair.label.value == "required" and pair.undecided
    assert max(pair.masses) >= 0.8 and pair.episodes_needed == 1
    (step,) = recording_plan(kb, max_episodes=5)
    # one more episode, and the KB's own rule for "decided" after it
    assert (step.episodes, step.undecided) == (1, 1)
    assert step.expected_gain == pytest.approx(1.0)
