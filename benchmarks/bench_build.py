"""Build speed and memory: KnowledgeBase.fit on counts vs a plain numpy pass,
and the peak memory of building a KB and writing it as RDF.

Builds KBs of growing size, under the flat uniform prior and under the
hierarchical default (which fits its hyper-parameters and gives every pair its
own Beta parameters), from the synthetic count tables of
``benchmarks/synthetic.py`` (20-40 episodes per pair) and prints, for each size, the build time,
the time of a numpy lower bound over the same arrays (posterior mean and a
threshold test: the least any build must do), their ratio, and nanoseconds
per pair (flat when the build scales linearly).

Then, for 10^5, 10^6 and 10^7 pairs, each in a fresh child process: fit and
``write_kb`` to Turtle and to N-Triples, reporting the process's peak
resident memory (``VmHWM``: Python, numpy and Oxigraph alike) against the
goals (10^6 pairs to Turtle under 1.5 GB, 10^7 pairs to N-Triples under 4 GB)
and its ratio to a numpy lower bound, the bytes of the five count arrays
every KB holds. 10^7 pairs are fitted under the flat uniform prior (the
hierarchical fit of that size takes minutes) and written to N-Triples only;
the file is removed at once, and the size is skipped when the disk lacks room.

Run: ``python benchmarks/bench_build.py [--max-pairs 10000000] [--memory-max-pairs 10000000]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np
from synthetic import synthetic_counts

from semkg.episodes import CountTable
from semkg.kb import KnowledgeBase
from semkg.rdf import write_kb

#: Peak-memory goals in bytes, by (pairs, file suffix).
MEMORY_GOALS = {(1_000_000, ".ttl"): 1.5e9, (10_000_000, ".nt"): 4e9}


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


def count_bytes(counts: CountTable) -> int:
    """The numpy lower bound of a KB's memory: its five count arrays."""
    arrays = (counts.episodes, counts.in_hand, counts.moved, counts.state_changed, counts.involved)
    return sum(a.nbytes for a in arrays)


def peak_bytes() -> int:
    """This process's peak resident memory.

    Linux's ``VmHWM`` where there is one: ``ru_maxrss`` survives ``exec`` and
    would report the parent's peak when that is larger.
    """
    status = Path("/proc/self/status")
    if status.exists():
        for line in status.read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # kilobytes on Linux


def measure_child(n_actions: int, n_objects: int, suffix: str, prior: str, folder: str) -> None:
    """Fit and write one KB in this (fresh) process; print the figures as JSON."""
    counts = synthetic_counts(n_actions, n_objects)
    start = time.perf_counter()
    kb = KnowledgeBase(prior=prior).fit(counts)
    fitted = time.perf_counter()
    after_fit = peak_bytes()
    path = write_kb(kb, Path(folder) / f"kb{suffix}")
    written = time.perf_counter()
    size = path.stat().st_size
    path.unlink()
    figures = {
        "fit_s": fitted - start,
        "write_s": written - fitted,
        "after_fit": after_fit,
        "peak": peak_bytes(),
        "file": size,
        "counts": count_bytes(counts),
    }
    print(json.dumps(figures))


def memory_table(max_pairs: int) -> None:
    """Peak memory of fit + write_kb, each case in a child process of its own."""
    cases = [
        (100, 1_000, ".ttl", "hierarchical"),
        (100, 1_000, ".nt", "hierarchical"),
        (1_000, 1_000, ".ttl", "hierarchical"),
        (1_000, 1_000, ".nt", "hierarchical"),
        (1_000, 10_000, ".nt", "uniform"),
    ]
    print(
        f"\n{'pairs':>11} {'file':>5} {'prior':>12} {'fit s':>7} {'write s':>8} {'file MB':>8} "
        f"{'after fit MB':>13} {'peak MB':>8} {'goal MB':>8} {'counts MB':>10} {'peak/counts':>12}"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    per_pair: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="semkg-bench-") as folder:
        for n_actions, n_objects, suffix, prior in cases:
            pairs = n_actions * n_objects
            if pairs > max_pairs:
                continue
            needed = per_pair.get(suffix, 5_000.0) * pairs * 1.2
            free = shutil.disk_usage(folder).free
            if needed > free:
                print(
                    f"{pairs:>11,} {suffix:>5} {prior:>12}  skipped: the file needs about "
                    f"{needed / 1e9:.0f} GB, {free / 1e9:.0f} GB free"
                )
                continue
            command = [sys.executable, __file__, "--child"]
            command += [str(n_actions), str(n_objects), suffix, prior, folder]
            done = subprocess.run(command, env=env, capture_output=True, text=True, check=True)
            f = json.loads(done.stdout.strip().splitlines()[-1])
            per_pair[suffix] = f["file"] / pairs
            goal = MEMORY_GOALS.get((pairs, suffix))
            goal_text = f"{goal / 1e6:8,.0f}" if goal else f"{'-':>8}"
            print(
                f"{pairs:>11,} {suffix:>5} {prior:>12} {f['fit_s']:7.1f} {f['write_s']:8.1f} "
                f"{f['file'] / 1e6:8,.0f} {f['after_fit'] / 1e6:13,.0f} {f['peak'] / 1e6:8,.0f} "
                f"{goal_text} {f['counts'] / 1e6:10,.0f} {f['peak'] / f['counts']:12.1f}"
            )


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        a, o, suffix, prior, folder = sys.argv[2:7]
        measure_child(int(a), int(o), suffix, prior, folder)
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-pairs", type=int, default=10_000_000)
    parser.add_argument(
        "--memory-max-pairs",
        type=int,
        default=10_000_000,
        help="largest KB whose peak memory of fit + write is measured (0: none)",
    )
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
    if args.memory_max_pairs > 0:
        memory_table(args.memory_max_pairs)


if __name__ == "__main__":
    main()
