"""Beta posteriors against scipy, the two decision rules, episodes to decide."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import special, stats

from semkg.errors import ParameterError
from semkg.stats import (
    LABELS,
    BetaPosterior,
    DecisionRule,
    Label,
    Thresholds,
    _unique_pairs,
    bayes_decision,
    decide,
    decided_probability,
    episodes_needed,
    episodes_to_decide,
    region_masses,
    thesis_decision,
)

RNG = np.random.default_rng(7)


@pytest.mark.parametrize(
    ("alpha", "beta"),
    [
        (np.arange(1.0, 32.0), 32.0 - np.arange(1.0, 32.0)),  # integer counts, uniform prior
        (np.arange(0.5, 31.0), 31.0 - np.arange(0.5, 31.0)),  # Jeffreys prior
        (RNG.uniform(0.1, 50, 200), RNG.uniform(0.1, 50, 200)),  # arbitrary pseudo-counts
    ],
)
def test_posterior_matches_scipy(alpha: np.ndarray, beta: np.ndarray) -> None:
    post = BetaPosterior(alpha, beta)
    ref = stats.beta(alpha, beta)
    np.testing.assert_allclose(post.mean(), ref.mean(), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(post.var(), ref.var(), rtol=1e-12, atol=1e-12)
    lo, hi = post.interval(0.95)
    ref_lo, ref_hi = ref.interval(0.95)
    np.testing.assert_allclose(lo, ref_lo, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(hi, ref_hi, rtol=1e-12, atol=1e-12)
    for x in (0.05, 0.3, 0.9):
        np.testing.assert_allclose(post.cdf(x), ref.cdf(x), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(post.sf(x), ref.sf(x), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(post.pdf(x), ref.pdf(x), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(post.ppf(0.3), ref.ppf(0.3), rtol=1e-12, atol=1e-12)


def test_unique_pairs_dense_and_sorted_paths_agree() -> None:
    a = np.array([3.0, 1.0, 3.0, 2.5, 1.0])
    b = np.array([1.0, 2.0, 1.0, 7.5, 2.0])
    ua, ub, inv = _unique_pairs(a, b)
    np.testing.assert_array_equal(ua[inv], a)
    np.testing.assert_array_equal(ub[inv], b)
    assert len(ua) == 3
    irregular = np.tile(a + np.array([0.0, 0.0, 0.0, 0.1234, 0.0]), 3)
    ua, ub, inv = _unique_pairs(irregular, np.tile(b, 3))
    np.testing.assert_array_equal(ua[inv], irregular)
    assert len(ua) == 3


def test_mostly_distinct_pairs_stand_for_themselves() -> None:
    # A hierarchical prior gives every pair its own parameters: no sorting,
    # each pair evaluated once, the same numbers as element by element.
    rng = np.random.default_rng(3)
    a, b = rng.gamma(2.0, 1.0, 400), rng.gamma(5.0, 1.0, 400)
    a[:100] = a[100:200]  # a quarter repeat: still more than half distinct
    b[:100] = b[100:200]
    ua, ub, inv = _unique_pairs(a, b)
    assert len(ua) == 400
    np.testing.assert_array_equal(ua[inv], a)
    np.testing.assert_array_equal(ub[inv], b)
    post = BetaPosterior(a, b)
    np.testing.assert_array_equal(post.ppf(0.025), special.betaincinv(a, b, 0.025))
    np.testing.assert_array_equal(post.sf(0.9), special.betainc(b, a, 1.0 - 0.9))


def test_region_masses_sum_to_one_and_match_scipy() -> None:
    post = BetaPosterior([22.0, 10.0], [10.0, 22.0])
    masses = region_masses(post, Thresholds())
    np.testing.assert_allclose(masses.sum(axis=-1), 1.0)
    np.testing.assert_allclose(masses[:, 0], stats.beta([22, 10], [10, 22]).sf(0.9), atol=1e-14)
    np.testing.assert_allclose(masses[:, 2], stats.beta([22, 10], [10, 22]).cdf(0.3), atol=1e-14)


@pytest.mark.parametrize(
    ("k", "label"),
    [
        (27, Label.REQUIRED),
        (26, Label.OPTIONAL),
        (10, Label.OPTIONAL),
        (9, Label.NOT_REQUIRED),
        (0, Label.NOT_REQUIRED),
        (30, Label.REQUIRED),
    ],
)
def test_thesis_rule_boundaries_are_exact(k: int, label: Label) -> None:
    criteria = np.array([[k, k, 0]])
    codes = thesis_decision(np.array([30]), criteria, np.array([k]), Thresholds())
    assert codes[0] == label.code


def test_thesis_rule_required_by_one_criterion_not_by_involvement() -> None:
    # 27 moved of 30 is required even when nothing was grasped.
    codes = thesis_decision(np.array([30]), np.array([[0, 27, 0]]), np.array([27]), Thresholds())
    assert codes[0] == Label.REQUIRED.code
    # An object never in the action's scenes is not required (an empty cell).
    codes = thesis_decision(np.array([0]), np.array([[0, 0, 0]]), np.array([0]), Thresholds())
    assert codes[0] == Label.NOT_REQUIRED.code


@pytest.mark.parametrize(
    "kwargs",
    [
        {"required": 0.3, "not_required": 0.3},
        {"required": 1.2},
        {"not_required": 0.0},
        {"decisive": 1.0},
        {"credible": 0.0},
    ],
)
def test_invalid_thresholds_are_refused(kwargs: dict[str, float]) -> None:
    with pytest.raises(ParameterError):
        Thresholds(**kwargs)


RANK = {Label.NOT_REQUIRED.code: 0, Label.OPTIONAL.code: 1, Label.REQUIRED.code: 2}


@settings(max_examples=200, deadline=None)
@given(n=st.integers(1, 200), prior=st.sampled_from([(1.0, 1.0), (0.5, 0.5), (2.0, 5.0)]))
def test_bayes_label_moves_monotonically_with_the_counts(
    n: int, prior: tuple[float, float]
) -> None:
    k = np.arange(n + 1, dtype=float)
    more = bayes_decision(BetaPosterior(prior[0] + k, prior[1] + n - k), Thresholds())[0]
    ranks = np.array([RANK[int(c)] for c in more])
    assert np.all(np.diff(ranks) >= 0), "more involved episodes never lower the label"
    # One more episode without involvement never raises it.
    fewer = bayes_decision(BetaPosterior(prior[0] + k, prior[1] + n + 1 - k), Thresholds())[0]
    assert np.all(np.array([RANK[int(c)] for c in fewer]) <= ranks)


def test_episodes_needed_is_the_smallest_likely_number() -> None:
    th = Thresholds()
    post = BetaPosterior([10.0, 31.0, 1.0], [22.0, 1.0, 1.0])
    need = episodes_needed(post, th)
    assert need[1] == 0  # already decided
    for i in (0, 2):
        m = int(need[i])
        assert m >= 1

        def p_decided(m: int, a: float = post.alpha[i], b: float = post.beta[i]) -> float:
            ks = np.arange(m + 1)
            pmf = stats.betabinom(m, a, b).pmf(ks)
            masses = region_masses(BetaPosterior(a + ks, b + m - ks), th)
            return float(pmf[masses.max(axis=1) >= th.decisive].sum())

        assert p_decided(m) >= 0.5
        # m - 1 is not enough (for m = 1: no more episodes leave it undecided)
        assert p_decided(m - 1) < 0.5


def test_episodes_needed_is_infinite_on_a_boundary_within_the_horizon() -> None:
    # A rate right on the 0.9 bound: hundreds more episodes keep it near 50/50.
    post = BetaPosterior([9000.0], [1000.0])
    assert np.isinf(episodes_needed(post, Thresholds(), horizon=64)[0])


def test_episodes_to_decide_is_a_deprecated_alias_of_episodes_needed() -> None:
    post = BetaPosterior([10.0, 31.0], [22.0, 1.0])
    with pytest.warns(DeprecationWarning, match="episodes_needed"):
        old = episodes_to_decide(post, Thresholds())
    np.testing.assert_array_equal(old, episodes_needed(post, Thresholds()))


def test_decided_probability_with_a_predictive_of_its_own() -> None:
    # Beta(5, 4) updated by m = 12 episodes whose involvements follow BetaBin(12, 2, 7).
    th = Thresholds()
    a, b, pa, pb, m = 5.0, 4.0, 2.0, 7.0, 12
    xs = np.arange(m + 1)
    decided = region_masses(BetaPosterior(a + xs, b + m - xs), th).max(axis=1) >= th.decisive
    expected = float(stats.betabinom(m, pa, pb).pmf(xs)[decided].sum())
    assert 0.0 < expected < 1.0  # the case is not trivial
    got = decided_probability(
        np.array([a, 1.0]), np.array([b, 1.0]), np.array([pa, 1.0]), np.array([pb, 1.0]),
        np.array([m, 0]), th,
    )  # fmt: skip
    assert got[0] == pytest.approx(expected, rel=1e-12)
    assert got[1] == 0.0  # no further episodes: Beta(1, 1) stays undecided


def test_decide_thesis_confidence_of_required_reads_the_criterion() -> None:
    # 27 of 30 in hand makes the pair required under the thesis rule; its
    # confidence is P(in-hand rate >= 0.9) under Beta(1 + 27, 1 + 3), even
    # though the involvement posterior is the same as for 27 involvements.
    th = Thresholds()
    flat = (np.ones(1), np.ones(1))
    counts = (np.array([28]), np.array([30]), np.array([[27, 5, 0]]))
    d = decide(*counts, flat, DecisionRule.THESIS, th)
    assert LABELS[int(d.labels[0])] is Label.REQUIRED
    assert d.confidence[0] == pytest.approx(stats.beta(28, 4).sf(0.9), rel=1e-10)
    ref = stats.beta(29, 3)  # the involvement rate: Beta(1 + 28, 1 + 2)
    regions = [ref.sf(0.9), ref.cdf(0.9) - ref.cdf(0.3), ref.cdf(0.3)]
    bayes = decide(*counts, flat, DecisionRule.BAYES, th)
    assert int(bayes.labels[0]) == int(np.argmax(regions))
    assert bayes.confidence[0] == pytest.approx(max(regions), rel=1e-10)
    assert d.confidence[0] != pytest.approx(bayes.confidence[0])  # a different quantity
