"""The hierarchical prior fit on sparse counts: time, iterations, old vs new.

Draws counts from the hierarchical model itself (seeded): ``N`` distinct
pairs with evidence on an ``A x O`` vocabulary of 1 % density (10^4 actions
x 10^5 objects at 10^7 pairs, fewer names at smaller sizes, 10 objects per
action), popular actions and objects holding more pairs; episodes per pair
``1 + floor(lognormal(0.3, 1.3))`` (mostly 1-5, a few in the thousands);
``logit mu = c + u_a + v_o`` with ``c = -2``, ``u, v ~ N(0, 1)`` and
``k ~ BetaBinomial(n, kappa mu, kappa (1 - mu))``, ``kappa = 4``.

For each size prints the time of :func:`semkg.hierarchy.fit_hierarchical_prior_pairs`,
its L-BFGS iterations and objective evaluations, the time of the previous
implementation (:func:`old_fit`, a verbatim copy kept here only for this
ratio; skipped above ``--old-max``), and the ratio to one numpy pass of
``scipy.special.betainc`` over the same pairs (the two region-mass tails of
each pair's posterior, what deciding a label costs); then the largest
difference between the old and new hyper-parameters (log kappa for kappa)
and how much higher the new fit's penalised log likelihood per pair is (the
previous objective at both; both searches stop at a relative change of
1e-11, and the hyper-parameters of rare actions and objects are loosely
determined, so a stop leaves them 1e-4-1e-3 apart).

Run: ``python benchmarks/bench_hierarchy.py [--large] [--old-max 1000000]``
(``--large`` adds 10^7 pairs: about 1.5 GB of memory, minutes).
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Callable
from datetime import datetime, timezone
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import optimize, special
from threadpoolctl import threadpool_limits

from semkg.hierarchy import HierarchicalPrior, fit_hierarchical_prior_pairs

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def vocabulary(pairs: int) -> tuple[int, int]:
    """``(A, O)`` holding ``pairs`` at 1 % density, 10 objects per action."""
    actions = min(10_000, max(10, round(np.sqrt(10 * pairs))))
    return actions, 10 * actions


def synthetic_pairs(
    pairs: int, *, seed: int = 0
) -> tuple[IntArray, IntArray, IntArray, IntArray, tuple[int, int]]:
    """``(action, object, k, n, shape)`` of ``pairs`` distinct pairs drawn
    from the hierarchical model (see the module docstring)."""
    rng = np.random.default_rng(seed)
    shape = vocabulary(pairs)
    n_actions, n_objects = shape
    cells = np.empty(0, np.int64)
    while cells.size < pairs:
        # Skewed popularity: low positions hold more pairs.
        rows = (n_actions * rng.random(2 * pairs) ** 1.5).astype(np.int64)
        cols = (n_objects * rng.random(2 * pairs) ** 1.5).astype(np.int64)
        cells = np.unique(np.concatenate([cells, rows * n_objects + cols]))
    cells = rng.permutation(cells)[:pairs]
    action, object_ = cells // n_objects, cells % n_objects
    n = 1 + np.floor(rng.lognormal(0.3, 1.3, pairs)).astype(np.int64)
    u, v = rng.normal(0.0, 1.0, n_actions), rng.normal(0.0, 1.0, n_objects)
    kappa = 4.0
    mu = special.expit(-2.0 + u[action] + v[object_])
    theta = rng.beta(kappa * mu, kappa * (1.0 - mu))
    k = rng.binomial(n, theta)
    return action, object_, k, n, shape


# ---------------------------------------------------------------------------
# The previous implementation (semkg.hierarchy before the sparse fit), kept
# verbatim apart from taking the pairs instead of dense arrays and the
# objective being its own function: betaln and digamma per pair per
# evaluation, L-BFGS-B on the raw hyper-parameters from a flat start. Only
# for the old-vs-new ratio.
# ---------------------------------------------------------------------------

_LOG_KAPPA_BOUNDS = (np.log(0.05), np.log(1e4))


Objective = Callable[[FloatArray], tuple[float, FloatArray]]


def old_objective(
    rows: IntArray,
    cols: IntArray,
    k: FloatArray,
    n: FloatArray,
    shape: tuple[int, int],
    effect_scale: float = 2.0,
) -> Objective:
    """The previous objective: minus the penalised log likelihood per pair, and its gradient."""
    n_actions, n_objects = shape
    inv_var = 1.0 / effect_scale**2

    def unpack(x: FloatArray) -> tuple[float, FloatArray, FloatArray, float]:
        return float(x[0]), x[1 : 1 + n_actions], x[1 + n_actions : -1], float(x[-1])

    def objective(x: FloatArray) -> tuple[float, FloatArray]:
        c, u, v, log_kappa = unpack(x)
        kappa = np.exp(log_kappa)
        mu = special.expit(c + u[rows] + v[cols])
        mu = np.clip(mu, 1e-12, 1.0 - 1e-12)
        a, b = kappa * mu, kappa * (1.0 - mu)
        loglik = special.betaln(k + a, n - k + b) - special.betaln(a, b)
        total = special.digamma(n + kappa) - special.digamma(kappa)
        d_a = special.digamma(k + a) - special.digamma(a) - total
        d_b = special.digamma(n - k + b) - special.digamma(b) - total
        d_eta = kappa * mu * (1.0 - mu) * (d_a - d_b)
        d_log_kappa = a * d_a + b * d_b
        value = loglik.sum() - 0.5 * inv_var * (u @ u + v @ v)
        grad = np.empty_like(x)
        grad[0] = d_eta.sum()
        grad[1 : 1 + n_actions] = np.bincount(rows, d_eta, n_actions) - inv_var * u
        grad[1 + n_actions : -1] = np.bincount(cols, d_eta, n_objects) - inv_var * v
        grad[-1] = d_log_kappa.sum()
        return -value / rows.size, -grad / rows.size

    return objective


def old_fit(
    rows: IntArray,
    cols: IntArray,
    k: FloatArray,
    n: FloatArray,
    shape: tuple[int, int],
    *,
    effect_scale: float = 2.0,
    tolerance: float = 1e-11,
) -> tuple[HierarchicalPrior, int]:
    """The previous fit on the pairs with ``n > 0``; also its iterations."""
    n_actions, n_objects = shape
    objective = old_objective(rows, cols, k, n, shape, effect_scale)
    rate = (k.sum() + 0.5) / (n.sum() + 1.0)
    x0 = np.zeros(n_actions + n_objects + 2)
    x0[0] = special.logit(rate)
    x0[-1] = np.log(2.0)
    bounds = [(None, None)] * (n_actions + n_objects + 1) + [_LOG_KAPPA_BOUNDS]
    with threadpool_limits(limits=1, user_api="blas"):
        result = optimize.minimize(
            objective,
            x0,
            jac=True,
            method="L-BFGS-B",
            bounds=bounds,
            options={"maxiter": 1000, "ftol": tolerance, "gtol": 1e-7},
        )
    x = np.asarray(result.x, np.float64)
    prior = HierarchicalPrior(
        float(x[0]), x[1 : 1 + n_actions].copy(), x[1 + n_actions : -1].copy(), float(np.exp(x[-1]))
    )
    return prior, int(result.nit)


# ---------------------------------------------------------------------------


class _Counting:
    """Counts the new fit's L-BFGS iterations and evaluations (wraps scipy's minimize)."""

    def __init__(self) -> None:
        self.iterations = 0
        self.evaluations = 0
        self._minimize = optimize.minimize

    def __enter__(self) -> _Counting:
        minimize = self._minimize

        def counted(*args: Any, **kwargs: Any) -> Any:
            result = minimize(*args, **kwargs)
            self.iterations += int(result.nit)
            self.evaluations += int(result.nfev)
            return result

        setattr(optimize, "minimize", counted)  # noqa: B010 - typed as scipy's overloads
        return self

    def __exit__(self, *exc: object) -> None:
        setattr(optimize, "minimize", self._minimize)  # noqa: B010


def betainc_pass(
    prior: HierarchicalPrior, action: IntArray, object_: IntArray, k: IntArray, n: IntArray
) -> float:
    """Seconds of one numpy pass of the posterior's two region tails per pair."""
    start = time.perf_counter()
    a = prior.pair_alpha(action, object_) + k
    b = prior.pair_beta(action, object_) + (n - k)
    upper = special.betainc(b, a, 1.0 - 0.9)
    lower = special.betainc(a, b, 0.1)
    middle = 1.0 - upper - lower
    elapsed = time.perf_counter() - start
    assert np.all(np.isfinite(middle))
    return elapsed


def parameters(prior: HierarchicalPrior) -> FloatArray:
    """``(c, u, v, log kappa)``, the vector both fits search over."""
    return np.concatenate(
        [
            [prior.intercept],
            prior.action_effects,
            prior.object_effects,
            [np.log(prior.concentration)],
        ]
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--large", action="store_true", help="also 10^7 pairs")
    parser.add_argument(
        "--old-max", type=int, default=1_000_000, help="largest size the old fit runs at"
    )
    parser.add_argument("--sizes", type=int, nargs="*", help="sizes instead of 10^4..10^6")
    args = parser.parse_args()
    sizes = args.sizes or [10_000, 100_000, 1_000_000]
    if args.large:
        sizes.append(10_000_000)
    print(
        f"# hierarchical prior fit, {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, "
        f"{platform.processor() or platform.machine()}, numpy {np.__version__}"
    )
    print(
        "| pairs | A x O | fit s | iterations | evaluations | old s | old iterations "
        "| old / new | betainc pass s | fit / betainc | max diff old-new | gain per pair |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for size in sizes:
        action, object_, k, n, shape = synthetic_pairs(size)
        with _Counting() as counting:
            start = time.perf_counter()
            prior = fit_hierarchical_prior_pairs(action, object_, k, n, shape)
            fit = time.perf_counter() - start
        tail = betainc_pass(prior, action, object_, k, n)
        old_cells = ["-", "-", "-", "-", "-"]
        if size <= args.old_max:
            start = time.perf_counter()
            old, old_iterations = old_fit(
                action, object_, k.astype(np.float64), n.astype(np.float64), shape
            )
            old_time = time.perf_counter() - start
            # The previous objective (per pair, minimised) at both maxima:
            # positive when the new fit found the higher likelihood.
            objective = old_objective(
                action, object_, k.astype(np.float64), n.astype(np.float64), shape
            )
            gain = objective(parameters(old))[0] - objective(parameters(prior))[0]
            old_cells = [
                f"{old_time:.2f}",
                str(old_iterations),
                f"{old_time / fit:.1f}",
                f"{np.max(np.abs(parameters(prior) - parameters(old))):.1e}",
                f"{gain:.1e}",
            ]
        print(
            f"| {size:,} | {shape[0]:,} x {shape[1]:,} | {fit:.2f} | {counting.iterations} "
            f"| {counting.evaluations} | {old_cells[0]} | {old_cells[1]} | {old_cells[2]} "
            f"| {tail:.2f} | {fit / tail:.1f} | {old_cells[3]} | {old_cells[4]} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
