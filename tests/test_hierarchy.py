"""The hierarchical prior's fit: the fast likelihood against betaln/digamma,
the fit against a plain optimisation of that reference, dense against pairs."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy import optimize, special

from semkg import hierarchy
from semkg.hierarchy import (
    HierarchicalPrior,
    _Likelihood,
    fit_hierarchical_prior,
    fit_hierarchical_prior_pairs,
)

FloatArray = NDArray[np.float64]
Pairs = tuple[NDArray[np.intp], NDArray[np.intp], FloatArray, FloatArray, tuple[int, int]]


def reference(x: FloatArray, pairs: Pairs, effect_scale: float = 2.0) -> tuple[float, FloatArray]:
    """The penalised log marginal likelihood and its gradient, written
    directly with betaln and digamma per pair."""
    rows, cols, k, n, (n_actions, n_objects) = pairs
    inv_var = 1.0 / effect_scale**2
    c, u, v, kappa = x[0], x[1 : 1 + n_actions], x[1 + n_actions : -1], np.exp(x[-1])
    mu = np.clip(special.expit(c + u[rows] + v[cols]), 1e-12, 1 - 1e-12)
    a, b = kappa * mu, kappa * (1 - mu)
    loglik = special.betaln(k + a, n - k + b) - special.betaln(a, b)
    d_total = special.digamma(n + kappa) - special.digamma(kappa)
    d_a = special.digamma(k + a) - special.digamma(a) - d_total
    d_b = special.digamma(n - k + b) - special.digamma(b) - d_total
    d_eta = kappa * mu * (1 - mu) * (d_a - d_b)
    grad = np.concatenate(
        [
            [d_eta.sum()],
            np.bincount(rows, d_eta, n_actions) - inv_var * u,
            np.bincount(cols, d_eta, n_objects) - inv_var * v,
            [(a * d_a + b * d_b).sum()],
        ]
    )
    return float(loglik.sum() - 0.5 * inv_var * (u @ u + v @ v)), grad


def random_pairs(
    rng: np.random.Generator,
    n_actions: int,
    n_objects: int,
    size: int,
    *,
    rate: float,
    large: float = 0.1,
) -> Pairs:
    """``size`` distinct pairs; a fraction ``large`` with up to 20000
    episodes (beyond every finite sum), the rest up to 30; some ``k = 0``
    and some ``k = n``."""
    cells = rng.choice(n_actions * n_objects, size, replace=False)
    rows, cols = cells // n_objects, cells % n_objects
    n = np.where(
        rng.random(size) < large, rng.integers(1, 20_000, size), rng.integers(1, 31, size)
    ).astype(np.float64)
    drawn = rng.binomial(n.astype(np.int64), rng.beta(4 * rate, 4 * (1 - rate), size))
    k = drawn.astype(np.float64)
    k[: size // 10] = 0.0
    k[size // 10 : size // 5] = n[size // 10 : size // 5]
    return rows.astype(np.intp), cols.astype(np.intp), k, n, (n_actions, n_objects)


def random_point(rng: np.random.Generator, shape: tuple[int, int], spread: float) -> FloatArray:
    x = rng.normal(0.0, spread, 2 + shape[0] + shape[1])
    x[-1] = rng.uniform(np.log(0.05), np.log(1e4))
    return x


def likelihood(pairs: Pairs) -> _Likelihood:
    rows, cols, k, n, shape = pairs
    return _Likelihood(rows, cols, k, n, shape, 2.0)


@pytest.mark.parametrize("rate", [0.05, 0.5, 0.95])
@pytest.mark.parametrize("spread", [1.0, 12.0])
def test_likelihood_equals_the_betaln_digamma_reference(rate: float, spread: float) -> None:
    """Value and gradient agree with the per-pair special functions to
    1e-10 relative, whichever side holds more pairs, with large n, k = 0,
    k = n and means clipped at 0 or 1 (spread 12)."""
    rng = np.random.default_rng(int(rate * 100 + spread))
    pairs = random_pairs(rng, 30, 50, 900, rate=rate)
    fast = likelihood(pairs)
    for _ in range(4):
        x = random_point(rng, pairs[-1], spread)
        value, grad = fast(x)
        expected, expected_grad = reference(x, pairs)
        assert value == pytest.approx(expected, rel=1e-10)
        scale = np.max(np.abs(expected_grad))
        np.testing.assert_allclose(grad, expected_grad, rtol=1e-10, atol=1e-10 * scale)


@pytest.mark.parametrize("block", [1, 7, 64])
def test_likelihood_is_the_same_in_blocks_of_any_size(
    block: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Blocks that split the gammaln pairs and each count's run give the
    reference numbers too."""
    monkeypatch.setattr(hierarchy, "_BLOCK", block)
    rng = np.random.default_rng(block)
    pairs = random_pairs(rng, 9, 11, 90, rate=0.4, large=0.3)
    x = random_point(rng, pairs[-1], 1.0)
    value, grad = likelihood(pairs)(x)
    expected, expected_grad = reference(x, pairs)
    assert value == pytest.approx(expected, rel=1e-10)
    np.testing.assert_allclose(grad, expected_grad, rtol=1e-10, atol=1e-12)


def test_likelihood_takes_counts_that_are_not_whole() -> None:
    """Fractional counts (pooled weights) go through the special functions."""
    rng = np.random.default_rng(3)
    rows, cols, k, n, shape = random_pairs(rng, 10, 20, 150, rate=0.3)
    pairs = (rows, cols, k * 0.75, n * 0.75 + 0.25, shape)
    x = random_point(rng, shape, 1.0)
    value, grad = likelihood(pairs)(x)
    expected, expected_grad = reference(x, pairs)
    assert value == pytest.approx(expected, rel=1e-10)
    np.testing.assert_allclose(grad, expected_grad, rtol=1e-10, atol=1e-12)


def test_gradient_matches_finite_differences() -> None:
    rng = np.random.default_rng(4)
    pairs = random_pairs(rng, 12, 15, 120, rate=0.2)
    fast = likelihood(pairs)
    x = random_point(rng, pairs[-1], 1.0)
    x[-1] = np.log(3.0)
    _, grad = fast(x)
    # Large enough that the values' rounding (they sum to ~1e5) stays below 1e-8.
    step = 1e-4
    for i in [0, 1, 5, 12, 13, 20, x.size - 1]:
        up, down = x.copy(), x.copy()
        up[i] += step
        down[i] -= step
        numeric = (fast(up)[0] - fast(down)[0]) / (2 * step)
        assert grad[i] == pytest.approx(numeric, rel=1e-6, abs=1e-6)


def reference_fit(pairs: Pairs) -> FloatArray:
    """Plain L-BFGS-B on the reference objective from a flat start, run to
    the limits of double precision."""
    n_actions, n_objects = pairs[-1]
    size = pairs[0].size

    def objective(x: FloatArray) -> tuple[float, FloatArray]:
        value, grad = reference(x, pairs)
        return -value / size, -grad / size

    x0 = np.zeros(n_actions + n_objects + 2)
    x0[-1] = np.log(2.0)
    bounds = [(None, None)] * (n_actions + n_objects + 1) + [(np.log(0.05), np.log(1e4))]
    result = optimize.minimize(
        objective,
        x0,
        jac=True,
        method="L-BFGS-B",
        bounds=bounds,
        options={"maxiter": 20_000, "ftol": 1e-15, "gtol": 1e-12, "maxcor": 30},
    )
    return np.asarray(result.x, np.float64)


def parameters(prior: HierarchicalPrior) -> FloatArray:
    return np.concatenate(
        [
            [prior.intercept],
            prior.action_effects,
            prior.object_effects,
            [np.log(prior.concentration)],
        ]
    )


@pytest.mark.parametrize("seed", [0, 1])
def test_fit_finds_the_reference_maximum(seed: int) -> None:
    """The fitted hyper-parameters are those of a plain optimisation of the
    reference objective, to 1e-6 when run as far."""
    rng = np.random.default_rng(seed)
    n_actions, n_objects = 8, 12
    u, v = rng.normal(0, 1, n_actions), rng.normal(0, 1, n_objects)
    rows, cols = (a.ravel() for a in np.indices((n_actions, n_objects)))
    keep = rng.random(rows.size) < 0.8
    rows, cols = rows[keep], cols[keep]
    n = rng.integers(1, 40, rows.size).astype(np.float64)
    mu = special.expit(-1.0 + u[rows] + v[cols])
    k = rng.binomial(n.astype(np.int64), rng.beta(5 * mu, 5 * (1 - mu))).astype(np.float64)
    pairs = (rows, cols, k, n, (n_actions, n_objects))
    expected = reference_fit(pairs)
    prior = fit_hierarchical_prior_pairs(rows, cols, k, n, (n_actions, n_objects))
    # The default stop (relative change of 1e-11) leaves a few 1e-6.
    np.testing.assert_allclose(parameters(prior), expected, rtol=0, atol=1e-5)
    tight = fit_hierarchical_prior_pairs(rows, cols, k, n, (n_actions, n_objects), tolerance=1e-13)
    np.testing.assert_allclose(parameters(tight), expected, rtol=0, atol=1e-6)
    # And it is a maximum of the reference: no coordinate's gradient is left.
    _, grad = reference(parameters(tight), pairs)
    assert np.max(np.abs(grad)) / rows.size < 1e-7


def test_dense_and_pairs_entry_points_agree_exactly() -> None:
    rng = np.random.default_rng(5)
    n = rng.integers(0, 12, (9, 14))
    n[rng.random(n.shape) < 0.4] = 0
    k = rng.binomial(n, 0.3)
    dense = fit_hierarchical_prior(k, n)
    rows, cols = np.nonzero(n)
    pairs = fit_hierarchical_prior_pairs(rows, cols, k[rows, cols], n[rows, cols], n.shape)
    assert dense.equals(pairs)
    # Pairs with n == 0 carry no evidence: passing them changes nothing.
    rows, cols = (a.ravel() for a in np.indices(n.shape))
    every = fit_hierarchical_prior_pairs(rows, cols, k.ravel(), n.ravel(), n.shape)
    assert every.equals(dense)
    # Another order of the pairs sums in another order: the same maximum.
    order = rng.permutation(rows.size)
    shuffled = fit_hierarchical_prior_pairs(
        rows[order], cols[order], k.ravel()[order], n.ravel()[order], n.shape
    )
    np.testing.assert_allclose(parameters(shuffled), parameters(dense), atol=1e-6)


def test_warm_start_reaches_the_same_maximum() -> None:
    rng = np.random.default_rng(6)
    n = rng.integers(1, 30, (10, 16))
    k = rng.binomial(n, special.expit(rng.normal(-1, 1.5, n.shape)))
    cold = fit_hierarchical_prior(k, n)
    # A start from other counts (one action's counts dropped), as in cross-validation.
    other = fit_hierarchical_prior(k[1:].copy(), n[1:].copy())
    start = HierarchicalPrior(
        other.intercept,
        np.concatenate([[0.0], other.action_effects]),
        other.object_effects,
        other.concentration,
    )
    warm = fit_hierarchical_prior(k, n, start=start)
    np.testing.assert_allclose(parameters(warm), parameters(cold), atol=1e-5)


def test_pair_parameters_are_the_dense_ones_at_those_pairs() -> None:
    """Bit for bit: a sparse KB and a dense one give a pair the same prior."""
    rng = np.random.default_rng(7)
    prior = HierarchicalPrior(-0.7, rng.normal(0, 1, 5), rng.normal(0, 1, 7), 3.5)
    rows, cols = rng.integers(0, 5, 40), rng.integers(0, 7, 40)
    np.testing.assert_array_equal(prior.pair_mean(rows, cols), prior.mean()[rows, cols])
    np.testing.assert_array_equal(prior.pair_alpha(rows, cols), prior.alpha()[rows, cols])
    np.testing.assert_array_equal(prior.pair_beta(rows, cols), prior.beta()[rows, cols])
    assert prior.pair_mean(rows, cols).shape == (40,)


def test_no_evidence_gives_the_flat_prior() -> None:
    prior = fit_hierarchical_prior_pairs(
        np.array([0, 1]), np.array([2, 0]), np.zeros(2), np.zeros(2), (2, 3)
    )
    assert prior.equals(HierarchicalPrior(0.0, np.zeros(2), np.zeros(3), 2.0))
    empty = np.array([], np.int64)
    assert fit_hierarchical_prior_pairs(empty, empty, empty, empty, (2, 3)).equals(prior)


@pytest.mark.parametrize(
    ("action", "object_", "k", "n", "message"),
    [
        ([0, 1], [0], [1, 1], [2, 2], "one entry per pair"),
        ([0, 2], [0, 0], [1, 1], [2, 2], "within the shape"),
        ([0, 1], [0, -1], [1, 1], [2, 2], "within the shape"),
        ([0, 1], [0, 0], [3, 1], [2, 2], "involved <= episodes"),
        ([0, 1], [0, 0], [-1, 1], [2, 2], "involved <= episodes"),
    ],
)
def test_bad_pairs_are_refused(
    action: list[int], object_: list[int], k: list[int], n: list[int], message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        fit_hierarchical_prior_pairs(
            np.array(action), np.array(object_), np.array(k), np.array(n), (2, 2)
        )


def test_a_start_of_another_shape_is_refused() -> None:
    start = HierarchicalPrior(0.0, np.zeros(3), np.zeros(2), 2.0)
    with pytest.raises(ValueError, match="start has 3 actions"):
        fit_hierarchical_prior(np.ones((2, 2)), np.full((2, 2), 3.0), start=start)


def test_far_off_means_neither_warn_nor_break_the_likelihood() -> None:
    """Logits beyond the range of exp give the clipped means, without warnings."""
    rng = np.random.default_rng(8)
    pairs = random_pairs(rng, 6, 8, 30, rate=0.5)
    x = random_point(rng, pairs[-1], 1.0)
    x[1:4] = [800.0, -800.0, 1e6]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        value, grad = likelihood(pairs)(x)
        expected, expected_grad = reference(x, pairs)
    assert value == pytest.approx(expected, rel=1e-10)
    np.testing.assert_allclose(grad, expected_grad, rtol=1e-10, atol=1e-6)


def test_trigamma_matches_scipy() -> None:
    """The Hessian's trigamma function, small and large arguments, to 1e-9."""
    z = np.concatenate([np.geomspace(1e-3, 8.0, 200), np.geomspace(8.0, 1e6, 200)])
    np.testing.assert_allclose(hierarchy._trigamma(z), special.polygamma(1, z), rtol=1e-9)


def hessian_at(x: FloatArray, pairs: Pairs, h: float = 1e-5) -> FloatArray:
    """The Hessian of the reference objective, by central differences of its gradient."""
    hessian = np.empty((x.size, x.size))
    for i in range(x.size):
        up, down = x.copy(), x.copy()
        up[i] += h
        down[i] -= h
        hessian[:, i] = (reference(up, pairs)[1] - reference(down, pairs)[1]) / (2 * h)
    return np.asarray(0.5 * (hessian + hessian.T), np.float64)


@pytest.mark.parametrize("rate", [0.1, 0.6])
def test_newton_step_solves_the_finite_difference_hessian(rate: float) -> None:
    """The step is the solution of (minus) the Hessian against the gradient,
    the Hessian taken by central differences of the reference gradient: the
    Schur complement, the per-cell sums and each side's second derivatives
    (finite sums, trigamma functions, fractional counts) are checked at once.
    Where the Hessian is not negative definite, the step is damped."""
    rng = np.random.default_rng(int(rate * 10))
    rows, cols, k, n, shape = random_pairs(rng, 6, 9, 40, rate=rate, large=0.3)
    n[:3] += 0.5  # a few fractional counts: the special functions' side of both
    pairs = (rows, cols, k, n, shape)
    fast = likelihood(pairs)
    # Near the maximum, where the Hessian is negative definite.
    fitted = parameters(fit_hierarchical_prior_pairs(rows, cols, k, n, shape))
    x = fitted + rng.normal(0.0, 0.05, fitted.size)
    firsts = (np.empty(fast.sides[0].size), np.empty(fast.sides[1].size))
    _, grad = fast(x, firsts)
    found = fast.newton_step(x, grad, firsts)
    hessian = hessian_at(x, pairs)
    assert np.all(np.linalg.eigvalsh(-hessian) > 0)
    assert found is not None
    step, rise, damped = found
    assert not damped
    expected = np.linalg.solve(-hessian, grad)
    np.testing.assert_allclose(step, expected, rtol=1e-5, atol=1e-7 * np.abs(expected).max())
    assert rise == pytest.approx(float(grad @ expected), rel=1e-5)
    # Far off, where it is not: a damped step, still uphill.
    far = random_point(rng, shape, 12.0)
    _, grad = fast(far, firsts)
    assert np.any(np.linalg.eigvalsh(-hessian_at(far, pairs)) <= 0)
    found = fast.newton_step(far, grad, firsts)
    if found is not None:
        step, rise, damped = found
        assert damped and rise > 0
        assert fast(far + 1e-6 * step)[0] > fast(far)[0]


@pytest.mark.parametrize("tolerance", [1e-8, 1e-11])
def test_newton_from_a_nearby_start_lands_within_the_tolerance(tolerance: float) -> None:
    """From a fit on other counts (as cross-validation starts), Newton's
    method reaches the maximum that L-BFGS reaches, at least as high: its
    objective is within the tolerance of L-BFGS run to the limits of double
    precision, and so are the hyper-parameters, far closer than the stop."""
    rng = np.random.default_rng(9)
    n = rng.integers(1, 60, (12, 20))
    n[rng.random(n.shape) < 0.2] = 0
    n[:2, :3] = rng.integers(100, 5000, (2, 3))  # counts beyond the finite sums
    k = rng.binomial(n, special.expit(rng.normal(-1.5, 1.5, n.shape)))
    thinned = n - rng.binomial(n, 0.05)
    start = fit_hierarchical_prior(np.minimum(k, thinned), thinned)
    newton = fit_hierarchical_prior(k, n, start=start, tolerance=tolerance)
    rows, cols = np.nonzero(n)
    pairs = (rows, cols, k[rows, cols].astype(float), n[rows, cols].astype(float), n.shape)
    expected = reference_fit(pairs)
    best, _ = reference(expected, pairs)
    reached, grad = reference(parameters(newton), pairs)
    assert reached >= best - tolerance * abs(best)
    np.testing.assert_allclose(parameters(newton), expected, rtol=0, atol=1e-6)
    assert np.max(np.abs(grad)) / rows.size < 1e-7
    # Newton's method did the work: no L-BFGS search after it.
    calls = []
    original = hierarchy._Likelihood.__call__

    def counted(self: _Likelihood, *args: object) -> tuple[float, FloatArray]:
        calls.append(1)
        return original(self, *args)  # type: ignore[arg-type]

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(hierarchy._Likelihood, "__call__", counted)
        again = fit_hierarchical_prior(k, n, start=start, tolerance=tolerance)
    assert again.equals(newton)
    assert len(calls) <= hierarchy._NEWTON_STEPS


def test_newton_gives_way_to_lbfgs_far_from_the_maximum() -> None:
    """A start far off (where the Hessian is not negative definite or steps
    overshoot) still ends at the maximum: L-BFGS searches on."""
    rng = np.random.default_rng(10)
    n = rng.integers(1, 30, (8, 12))
    k = rng.binomial(n, special.expit(rng.normal(-1, 1.5, n.shape)))
    cold = fit_hierarchical_prior(k, n, tolerance=1e-13)
    far = HierarchicalPrior(4.0, rng.normal(0, 6, 8), rng.normal(0, 6, 12), 5000.0)
    warm = fit_hierarchical_prior(k, n, start=far, tolerance=1e-13)
    np.testing.assert_allclose(parameters(warm), parameters(cold), atol=1e-5)


def _watch_newton(monkeypatch: pytest.MonkeyPatch) -> list[bool]:
    """Whether each call of Newton's method got there, in order."""
    calls: list[bool] = []
    original = hierarchy._newton

    def watched(*args: object) -> tuple[FloatArray, bool]:
        found = original(*args)  # type: ignore[arg-type]
        calls.append(found[1])
        return found

    monkeypatch.setattr(hierarchy, "_newton", watched)
    return calls


def test_newton_heading_out_of_the_concentration_bounds_leaves_it_to_lbfgs(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Three pairs, one action: from the empirical start Newton's steps head
    for an unbounded concentration (the flat binomial limit, lower than the
    maximum inside); the search is then L-BFGS's from that start, exactly."""
    from .crafted import setup_artifact_study

    counts = setup_artifact_study().counts()
    k, n = counts.involved, counts.episodes
    attempts = _watch_newton(monkeypatch)
    fitted = fit_hierarchical_prior(k, n)
    assert attempts == [False]
    monkeypatch.setattr(hierarchy, "_NEWTON_CELLS", 0)
    assert fitted.equals(fit_hierarchical_prior(k, n))
    assert 1.0 < fitted.concentration < 100.0


def test_many_actions_leave_the_search_to_lbfgs(monkeypatch: pytest.MonkeyPatch) -> None:
    """Newton's dense solve grows as actions^2 x objects: past its budget the
    fit is L-BFGS's alone, and it finds the same maximum."""
    rng = np.random.default_rng(11)
    n = rng.integers(1, 30, (12, 9))
    k = rng.binomial(n, special.expit(rng.normal(-1, 1.5, n.shape)))
    calls = _watch_newton(monkeypatch)
    by_newton = fit_hierarchical_prior(k, n, tolerance=1e-13)
    assert calls == [True]
    monkeypatch.setattr(hierarchy, "_NEWTON_WORK", 12**2 * 9 - 1)
    by_lbfgs = fit_hierarchical_prior(k, n, tolerance=1e-13)
    assert calls == [True]  # not called again
    np.testing.assert_allclose(parameters(by_lbfgs), parameters(by_newton), atol=1e-5)
