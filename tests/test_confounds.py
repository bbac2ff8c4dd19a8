"""Tests of semkg.confounds: heterogeneity across setups and participants."""

from __future__ import annotations

import itertools
import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from semkg.confounds import (
    Factor,
    adjust_p_values,
    detection_limit,
    find_confounds,
    heterogeneity_p_value,
    min_detectable,
    power,
)
from semkg.data import thesis_episodes
from semkg.errors import ParameterError
from semkg.kb import KnowledgeBase

from .crafted import setup_artifact_study


@pytest.fixture(scope="module")
def thesis_tests():
    return find_confounds(KnowledgeBase(prior="uniform").fit(thesis_episodes()))


def _test(tests, action, obj, by):
    return next(c for c in tests if (c.action, c.object, c.by.value) == (action, obj, by))


def test_thesis_flags_the_jar_in_light_the_candle(thesis_tests) -> None:
    jar = _test(thesis_tests, "light the candle", "jar", "scene")
    assert jar.flagged
    assert (jar.group, jar.group_involved, jar.group_episodes) == ("setup3", 9, 10)
    assert (jar.rest_involved, jar.rest_episodes) == (0, 20)
    assert jar.p_raw == pytest.approx(3 * 10 / 14307150)
    assert jar.p_value == pytest.approx(jar.p_raw * len(thesis_tests))
    assert jar.label.value == "optional"
    assert jar.label_without.value == "not_required"
    assert thesis_tests[0] == jar


def test_thesis_pen_is_not_flagged_and_why(thesis_tests) -> None:
    pen = _test(thesis_tests, "cut the apple", "pen", "scene")
    assert not pen.flagged
    # 3 involvements all in one setup of 10 is what chance gives 1 time in 11
    assert pen.p_raw == pytest.approx(3 * 120 / 4060)
    assert pen.label_without.value == "not_required"
    # a corrected test at 10 episodes per setup needs 6 of 10 in one setup
    assert min_detectable([10, 10, 10], alpha=0.05, tests=len(thesis_tests)) == 6
    assert min_detectable([10, 10, 10], alpha=0.05, tests=1) == 4


def test_planted_setup_artifact() -> None:
    tests = find_confounds(KnowledgeBase().fit(setup_artifact_study()))
    flagged = [c for c in tests if c.flagged]
    assert [(c.object, c.by, c.group) for c in flagged] == [("jar", Factor.SCENE, "s3")]
    assert flagged[0].label_without.value == "not_required"
    # the participants are balanced across setups: no participant effect
    assert all(not c.flagged for c in tests if c.by is Factor.PARTICIPANT)


@pytest.mark.parametrize("rule", ["bayes", "thesis"])
def test_label_without_equals_a_refit_without_the_group(rule: str) -> None:
    episodes = thesis_episodes()
    kb = KnowledgeBase(rule=rule, prior="uniform").fit(episodes)
    tests = find_confounds(kb)
    compared = 0
    for test in tests:
        groups = episodes.scenes if test.by is Factor.SCENE else episodes.participants
        top = set(test.group.split("+"))
        rest = episodes.select([g not in top for g in groups])
        refit = KnowledgeBase(rule=rule, prior="uniform").fit(rest)
        if test.action not in refit.actions or test.object not in refit.objects:
            continue
        pair = refit.pair(test.action, test.object)
        assert (pair.episodes, pair.involved) == (test.rest_episodes, test.rest_involved)
        assert test.label_without == pair.label
        assert test.confidence_without == pytest.approx(pair.confidence, rel=1e-12)
        compared += 1
    assert compared >= 10


def test_exact_test_matches_fisher_on_2x2() -> None:
    for k, n in (([2, 7], [10, 10]), ([0, 5], [8, 12]), ([3, 3], [6, 9])):
        table = [[k[0], n[0] - k[0]], [k[1], n[1] - k[1]]]
        assert heterogeneity_p_value(k, n) == pytest.approx(stats.fisher_exact(table)[1], rel=1e-9)


@pytest.mark.parametrize(
    ("k", "n"),
    [([4, 1, 0, 2], [6, 6, 6, 6]), ([5, 0, 0, 1], [6, 6, 6, 6]), ([6, 0, 0, 0], [6] * 4)],
)
def test_sampled_p_value_agrees_with_exact(monkeypatch: pytest.MonkeyPatch, k, n) -> None:
    exact = heterogeneity_p_value(k, n)
    monkeypatch.setattr("semkg.confounds.EXACT_LIMIT", 1)
    monkeypatch.setattr("semkg.confounds.NETWORK_BUDGET", 0)
    sampled = heterogeneity_p_value(k, n, n_resamples=40_000, rng=3)
    # sequential sampling stops at 50 hits: about 15 % relative error, and never
    # below the resolution 1 / (1 + n_resamples)
    assert sampled == pytest.approx(exact, rel=0.45, abs=1 / 40_001)
    assert sampled == heterogeneity_p_value(k, n, n_resamples=40_000, rng=3)


def _brute_force_p_value(k: list[int], n: list[int]) -> float:
    """Reference: every table in integers, summed as exact fractions."""
    pairs = [(a, b) for a, b in zip(k, n, strict=False) if b > 0]
    total, size = sum(a for a, _ in pairs), sum(b for _, b in pairs)
    if len(pairs) < 2 or total in (0, size):
        return 1.0
    observed = math.log(math.prod(math.comb(b, a) for a, b in pairs))
    bound = observed + 1e-7 * max(1.0, abs(observed))
    mass = Fraction(0)
    for table in itertools.product(*(range(b + 1) for _, b in pairs)):
        if sum(table) == total:
            weight = math.prod(math.comb(b, t) for t, (_, b) in zip(table, pairs, strict=False))
            if math.log(weight) <= bound:
                mass += weight
    return float(mass / math.comb(size, total))


@settings(max_examples=150, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, 7), st.integers(0, 7)), min_size=2, max_size=5).map(
        lambda groups: ([min(a, b) for a, b in groups], [b for _, b in groups])
    )
)
def test_network_algorithm_equals_brute_force(table: tuple[list[int], list[int]]) -> None:
    k, n = table
    reference = _brute_force_p_value(k, n)
    assert heterogeneity_p_value(k, n) == pytest.approx(reference, rel=1e-9, abs=1e-15)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr("semkg.confounds.EXACT_LIMIT", 0)  # the network, not the enumeration
        assert heterogeneity_p_value(k, n) == pytest.approx(reference, rel=1e-9, abs=1e-15)


def test_network_algorithm_equals_fisher_and_enumeration(monkeypatch: pytest.MonkeyPatch) -> None:
    wide = ([5, 0, 1, 7, 2, 0, 3], [9, 8, 10, 12, 7, 9, 6])  # about 1.5 million tables
    enumerated = heterogeneity_p_value(*wide)
    monkeypatch.setattr("semkg.confounds.EXACT_LIMIT", 0)
    assert heterogeneity_p_value(*wide) == pytest.approx(enumerated, rel=1e-9)
    for k, n in (([2, 7], [10, 10]), ([0, 5], [8, 12]), ([1, 30], [40, 35])):
        table = [[k[0], n[0] - k[0]], [k[1], n[1] - k[1]]]
        assert heterogeneity_p_value(k, n) == pytest.approx(stats.fisher_exact(table)[1], rel=1e-9)


def test_network_answers_beyond_enumeration_and_sampling_beyond_its_budget(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # 14 groups of 3..8 episodes: about 7 x 10^10 tables, too many to enumerate
    n = [3 + g % 6 for g in range(14)]
    k = [min(n[g], 7 * g % 4) for g in range(14)]

    def no_sampling(*args: object, **kwargs: object) -> float:
        raise AssertionError("the null was sampled")

    with monkeypatch.context() as patch:
        patch.setattr("semkg.confounds._sampled_p_value", no_sampling)
        patch.setattr("semkg.confounds.NETWORK_BUDGET", 100_000)
        exact = heterogeneity_p_value(k, n)
    monkeypatch.setattr("semkg.confounds.NETWORK_BUDGET", 2)
    sampled = heterogeneity_p_value(k, n, n_resamples=20_000, rng=1)
    assert sampled != exact
    assert sampled == pytest.approx(exact, rel=0.45)


def test_degenerate_tables_are_not_evidence() -> None:
    assert heterogeneity_p_value([0, 0], [5, 5]) == 1.0
    assert heterogeneity_p_value([5, 5], [5, 5]) == 1.0
    assert heterogeneity_p_value([3, 0], [5, 0]) == 1.0


def test_corrections() -> None:
    p = np.array([0.01, 0.04, 0.03, 0.5])
    assert adjust_p_values(p, "holm").tolist() == pytest.approx([0.04, 0.09, 0.09, 0.5])
    assert adjust_p_values(p, "bh").tolist() == pytest.approx([0.04, 0.0533333, 0.0533333, 0.5])
    assert adjust_p_values(p, "none").tolist() == p.tolist()
    assert adjust_p_values([], "holm").size == 0


def test_power_grows_with_the_artifact_rate() -> None:
    powers = [power(r, [10, 10, 10], tests=20) for r in (0.1, 0.3, 0.5, 0.7, 0.9)]
    assert powers == sorted(powers)
    assert powers[1] < 0.1 and powers[-1] > 0.99
    with pytest.raises(ParameterError):
        power(1.5, [10, 10])


def test_detection_limit_of_the_thesis_design() -> None:
    limit = detection_limit(thesis_episodes(), by="scene", tests=20)
    assert limit is not None
    assert (limit.groups, limit.group_size, limit.min_detectable) == (3, 10, 6)
    # one person's 3 of 3 against 0 of 27 is just significant (p = 10/4060 < 0.05/20),
    # so only an artifact present in every one of a person's episodes is caught
    by_person = detection_limit(thesis_episodes(), by="participant", tests=20)
    assert by_person is not None and by_person.min_detectable == 3
    assert dict(by_person.power)[0.9] == pytest.approx(0.9**3)


def test_needs_episodes() -> None:
    kb = KnowledgeBase().fit(thesis_episodes().counts())
    with pytest.raises(ParameterError, match="per-episode"):
        find_confounds(kb)
    with pytest.raises(ParameterError, match="alpha"):
        find_confounds(KnowledgeBase().fit(thesis_episodes()), alpha=1.0)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.integers(1, 6), min_size=2, max_size=4).flatmap(
        lambda sizes: st.tuples(st.just(sizes), st.tuples(*(st.integers(0, s) for s in sizes)))
    ),
    st.randoms(use_true_random=False),
)
def test_p_value_is_a_probability_and_ignores_group_order(table, random) -> None:
    sizes, involved = table
    p = heterogeneity_p_value(list(involved), sizes)
    assert 0.0 < p <= 1.0
    order = list(range(len(sizes)))
    random.shuffle(order)
    shuffled = heterogeneity_p_value([involved[i] for i in order], [sizes[i] for i in order])
    assert shuffled == pytest.approx(p)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=30), st.sampled_from(["holm", "bh"]))
def test_adjusted_p_values_are_larger_and_keep_the_order(p, method) -> None:
    raw = np.array(p)
    adjusted = adjust_p_values(raw, method)
    assert np.all(adjusted >= raw - 1e-12) and np.all(adjusted <= 1.0)
    order = np.argsort(raw, kind="stable")
    assert np.all(np.diff(adjusted[order]) >= -1e-12)
