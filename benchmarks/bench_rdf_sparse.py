"""Writing and reading a sparse KB as N-Triples: time and peak memory.

A synthetic KB on a large vocabulary (10^4 actions x 10^5 objects by
default) holds *m* pairs with evidence (:class:`semkg.pairs.PairCounts`),
fitted with ``layout="sparse"``. Each step runs in its own process, so the
peak memory printed (``ru_maxrss``) is that step's::

    python benchmarks/bench_rdf_sparse.py 100000           # m = 10^5
    python benchmarks/bench_rdf_sparse.py 1000000 --keep /tmp/kb.nt
    python benchmarks/bench_rdf_sparse.py --read /tmp/kb.nt [--check]

Prints the pairs, the file's size and triples, and per step the seconds
and the peak resident memory; a trusted read in two phases, the file's
parse (the stored nodes by blocks) and the KB's fit from it.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from semkg import KnowledgeBase
from semkg.pairs import PairCounts
from semkg.rdf import read_kb, write_kb


def synthetic(n_actions: int, n_objects: int, m: int, seed: int = 0) -> PairCounts:
    """*m* distinct random pairs with 1-5 episodes and consistent criterion counts."""
    rng = np.random.default_rng(seed)
    keys = np.unique(rng.integers(0, n_actions * n_objects, int(m * 1.05) + 10))[:m]
    rng.shuffle(keys)
    n = rng.integers(1, 6, keys.size)
    k = rng.integers(0, n + 1)
    counts = {
        "episodes": n,
        "involved": k,
        "in_hand": k,
        "moved": rng.integers(0, k + 1),
        "state_changed": np.zeros_like(k),
    }
    return PairCounts.from_arrays(
        [f"action {i}" for i in range(n_actions)],
        [f"object {j}" for j in range(n_objects)],
        keys // n_objects,
        keys % n_objects,
        counts,
    )


def _peak_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6


def write_step(m: int, actions: int, objects: int, prior: str, target: Path) -> None:
    start = time.perf_counter()
    kb = KnowledgeBase(layout="sparse", prior=prior).fit(synthetic(actions, objects, m))
    fitted = time.perf_counter()
    write_kb(kb, target)
    done = time.perf_counter()
    size = target.stat().st_size
    print(f"pairs {len(kb.pair_counts_):,} on {actions:,} x {objects:,} ({prior} prior)")
    print(f"fit   {fitted - start:7.1f} s")
    print(
        f"write {done - fitted:7.1f} s  {size / 1e9:.2f} GB  peak {_peak_gb():.2f} GB (fit + write)"
    )


def read_step(target: Path, check: bool) -> None:
    start, cpu = time.perf_counter(), time.process_time()
    if check:
        kb = read_kb(target)
    else:
        # read_kb(target, trust=True), in its two phases: the file to an
        # index (the stored nodes by blocks), then the KB fitted from it.
        from semkg.rdf._reader import _index_blocks, _index_to_kb

        index = _index_blocks(target)
        assert index is not None, "not read by blocks"
        parsed = time.perf_counter()
        print(
            f"parse      {parsed - start:7.1f} s  ({time.process_time() - cpu:.1f} s of CPU)  "
            f"peak {_peak_gb():.2f} GB"
        )
        kb = _index_to_kb(index)
    elapsed = time.perf_counter() - start
    label = "read+check" if check else "read"
    print(
        f"{label:10s} {elapsed:7.1f} s  ({time.process_time() - cpu:.1f} s of CPU)  "
        f"peak {_peak_gb():.2f} GB  "
        f"({len(kb.pair_counts_):,} pairs, layout {kb.layout_})"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("pairs", type=int, nargs="?", default=100_000)
    parser.add_argument("--actions", type=int, default=10_000)
    parser.add_argument("--objects", type=int, default=100_000)
    parser.add_argument("--prior", default="uniform")
    parser.add_argument("--keep", type=Path, help="write the file here and keep it")
    parser.add_argument("--read", type=Path, help="only read this file")
    parser.add_argument("--check", action="store_true", help="read with the consistency check")
    parser.add_argument("--write-only", action="store_true")
    args = parser.parse_args()
    if args.read is not None:
        read_step(args.read, args.check)
        return
    with tempfile.TemporaryDirectory() as folder:
        target = args.keep or Path(folder) / "kb.nt"
        write_step(args.pairs, args.actions, args.objects, args.prior, target)
        if args.write_only:
            return
        lines = sum(1 for _ in target.open("rb"))
        print(f"triples {lines:,} ({lines / args.pairs:.1f} a pair)")
        for check in (False, True):
            command = [sys.executable, __file__, "--read", str(target)]
            subprocess.run(command + (["--check"] if check else []), check=True)


if __name__ == "__main__":
    main()
