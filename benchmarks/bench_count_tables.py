"""Benchmark: reading a large count table into pairs, and building a sparse KB from it.

Writes a random count table (``action,object,episodes,in_hand,moved,
state_changed``) of ``--rows`` distinct pairs over ``--actions`` x
``--objects`` names, then prints, for the same file in the same run:

* ``load_pair_counts`` through the core path (NumPy and ``str`` only) and,
  when pyarrow is installed, through its CSV reader: seconds (wall and
  CPU) and rows per second; with ``--memory`` also the peak memory of the
  step in a second, traced run (tracemalloc: Python and NumPy allocations,
  not pyarrow's own buffers; tracing slows the step, so it is not timed);
* with ``--row-reader``, iterating the rows with :func:`semkg.tables.read_rows`
  alone (a dict per row, no checks): a floor for any row-by-row reader;
* with ``--build``, ``KnowledgeBase().fit`` on the pairs (layout auto) and
  writing the KB as N-Triples.

Run: ``python benchmarks/bench_count_tables.py [--rows N] [--actions A] [--objects O]
[--row-reader] [--memory] [--build]``; defaults: 10^6 rows over 10^4 x 10^5 names.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from semkg import _arrowcsv
from semkg.kb import KnowledgeBase
from semkg.rdf import write_kb
from semkg.tables import load_pair_counts, read_rows

HEADER = "action,object,episodes,in_hand,moved,state_changed\n"


def write_table(path: Path, rows: int, actions: int, objects: int, seed: int) -> None:
    """*rows* distinct random pairs with binomial criterion counts."""
    rng = np.random.default_rng(seed)
    keys = rng.choice(actions * objects, size=rows, replace=False)
    a, o = np.divmod(keys, objects)
    n = rng.integers(1, 40, rows)
    counts = [rng.binomial(n, p) for p in (0.3, 0.5, 0.1)]
    with path.open("w", encoding="utf-8") as handle:
        handle.write(HEADER)
        step = 1_000_000
        for first in range(0, rows, step):
            part = slice(first, first + step)
            columns = [v[part].tolist() for v in (a, o, n, *counts)]
            handle.writelines(
                f"action {x},object {y},{m},{k1},{k2},{k3}\n"
                for x, y, m, k1, k2, k3 in zip(*columns, strict=True)
            )


def timed(step: Callable[[], Any]) -> tuple[Any, float, float]:
    """The result of *step*, and its wall and CPU seconds."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = step()
    return result, time.perf_counter() - wall, time.process_time() - cpu


def traced_peak(step: Callable[[], Any]) -> float:
    """The peak of the memory *step* allocates through Python (MB)."""
    tracemalloc.start()
    step()
    peak = tracemalloc.get_traced_memory()[1] / 1e6
    tracemalloc.stop()
    return peak


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--rows", type=int, default=1_000_000)
    parser.add_argument("--actions", type=int, default=10_000)
    parser.add_argument("--objects", type=int, default=100_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--row-reader", action="store_true", help="also time read_rows alone")
    parser.add_argument("--memory", action="store_true", help="also trace each read's peak")
    parser.add_argument("--build", action="store_true", help="also fit and write the KB")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="semkg-bench-") as folder:
        path = Path(folder) / "counts.csv"
        write_table(path, args.rows, args.actions, args.objects, args.seed)
        size = path.stat().st_size / 1e6
        print(
            f"table: {args.rows:,} rows, {args.actions:,} x {args.objects:,} names, {size:.0f} MB"
        )
        paths = {"core": 2**62}
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            print("pyarrow: not installed, core path only")
        else:
            paths["pyarrow"] = 0
        pairs = None
        for name, threshold in paths.items():
            _arrowcsv.MIN_ROWS = threshold
            pairs, wall, cpu = timed(lambda: load_pair_counts(path))
            print(
                f"load_pair_counts ({name:7}): {wall:6.2f} s wall, {cpu:6.2f} s CPU, "
                f"{args.rows / wall:>10,.0f} rows/s wall, {args.rows / cpu:>10,.0f} rows/s CPU"
            )
            if args.memory:
                peak = traced_peak(lambda: load_pair_counts(path))
                print(f"  traced peak of the read: {peak:,.0f} MB")
        assert pairs is not None
        print(f"pairs: {len(pairs):,} over {pairs.shape[0]:,} x {pairs.shape[1]:,} names")
        if args.row_reader:
            wall, cpu = time.perf_counter(), time.process_time()
            count = sum(1 for _ in read_rows(path)[1])
            wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
            print(
                f"read_rows alone      : {wall:6.2f} s wall, {cpu:6.2f} s CPU, "
                f"{count / wall:>10,.0f} rows/s wall, {count / cpu:>10,.0f} rows/s CPU"
            )
        if args.build:
            kb, wall, cpu = timed(lambda: KnowledgeBase().fit(pairs))
            print(f"fit ({kb.layout_})         : {wall:6.2f} s wall, {cpu:6.2f} s CPU")
            out = Path(folder) / "kb.nt"
            _, wall, cpu = timed(lambda: write_kb(kb, out))
            print(
                f"write N-Triples      : {wall:6.2f} s wall, {cpu:6.2f} s CPU, "
                f"{out.stat().st_size / 1e6:,.0f} MB"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
