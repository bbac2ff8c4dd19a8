"""Build speed: KnowledgeBase.fit on counts vs a plain numpy pass.

Builds KBs of growing size, under the flat uniform prior and under the
hierarchical default (which fits its hyper-parameters and gives every pair its
own Beta parameters), from the synthetic count tables of
``benchmarks/synthetic.py`` (20-40 episodes per pair) and prints, for each size, the build time,
the time of a numpy lower bound over the same arrays (posterior mean and a
threshold test: the least any build must do), their ratio, and nanoseconds
per pair (flat when the build scales linearly).

Run: ``python benchmarks/bench_build.py [--max-pairs 10000000]``.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from functools import partial

import numpy as np
from synthetic import synthetic_counts

from semkg.episodes import CountTable
from semkg.kb import KnowledgeBase


def numpy_lower_bound(counts: CountTable) -> np.ndarray:
    """Posterior parameters, mean and one threshold test per pair."""
    alpha = 1.0 + counts.involved
    beta = 1.0 + counts.episodes - counts.involved
    mean = alpha / (alpha + beta)
    return mean >= 0.9


def best_of(func: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-pairs", type=int, default=10_000_000)
    parser.add_argument(
        "--hierarchical-max-pairs",
        type=int,
        default=1_000_000,
        help="largest KB to build under the (slower) hierarchical default prior",
    )
    args = parser.parse_args()
    sizes = [
        (a, o) for a, o in ((100, 1_000), (300, 3_000), (1_000, 10_000)) if a * o <= args.max_pairs
    ]
    print(
        f"{'prior':>12} {'actions x objects':>20} {'pairs':>11} {'build s':>9} {'numpy s':>9} "
        f"{'ratio':>7} {'ns/pair':>8}"
    )
    for n_actions, n_objects in sizes:
        counts = synthetic_counts(n_actions, n_objects)
        pairs = n_actions * n_objects
        lower = best_of(partial(numpy_lower_bound, counts), 3)
        for prior in ("uniform", "hierarchical"):
            if prior == "hierarchical" and pairs > args.hierarchical_max_pairs:
                continue
            # The hierarchical prior makes every pair's (alpha, beta) distinct and
            # fits its hyper-parameters first: one run is enough to see its cost.
            repeat = 3 if prior == "uniform" else 1
            build = best_of(partial(KnowledgeBase(prior=prior).fit, counts), repeat)
            print(
                f"{prior:>12} {n_actions:>8} x {n_objects:<9} {pairs:>11,} {build:9.3f} "
                f"{lower:9.3f} {build / lower:7.1f} {build / pairs * 1e9:8.1f}"
            )


if __name__ == "__main__":
    main()
