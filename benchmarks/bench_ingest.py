"""Benchmark: ingest of the simulated 150-bag study against a bare rosbags read.

Prints, for the same bags and in the same run:

* the baseline: rosbags ``AnyReader`` iterating every message and
  deserialising it (``reader.deserialize``), single process — what any
  per-message reader pays;
* raw iteration alone (no deserialisation), as a lower reference;
* semkg's ingest (read, bulk decode, detect, reduce) with 1 and 2 workers;

with messages per second and the ratio ingest / baseline (< 1 is faster).

``--hard-cases`` measures instead the recordings of ``semkg simulate
--hard-cases`` (TF on ``/tf`` at 236 Hz, as a motion-capture rig publishes),
``--per-case`` of each case.

Run: ``python benchmarks/bench_ingest.py [--format ros1|ros2|mcap] [--seed N] [--hard-cases]``.
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import time
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from semkg.ingest import ingest, load_manifest
from semkg.simulate import simulate_hard_cases, simulate_study


def _bare(paths: list[Path], *, deserialise: bool) -> tuple[float, int]:
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    start = time.perf_counter()
    count = 0
    for path in paths:
        with AnyReader([path], default_typestore=typestore) as reader:
            for connection, _, raw in reader.messages():
                if deserialise:
                    reader.deserialize(raw, connection.msgtype)
                count += 1
    return time.perf_counter() - start, count


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--format", default="ros1", choices=["ros1", "ros2", "mcap"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--hard-cases", action="store_true", help="236 Hz TF recordings")
    parser.add_argument("--per-case", type=int, default=10)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="semkg-bench-") as folder:
        start = time.perf_counter()
        if args.hard_cases:
            manifest = simulate_hard_cases(
                folder, fmt=args.format, seed=args.seed, per_case=args.per_case
            )
        else:
            manifest = simulate_study(folder, fmt=args.format, seed=args.seed)
        simulate_s = time.perf_counter() - start
        paths = [job.path for job in load_manifest(manifest)]
        # Warm the page cache so that every contender reads from memory.
        _bare(paths, deserialise=False)
        raw_s, count = _bare(paths, deserialise=False)
        base_s, _ = _bare(paths, deserialise=True)
        print(
            f"study: {len(paths)} {args.format} recordings, {count} messages"
            f" (simulated in {simulate_s:.1f} s)"
        )
        print(f"rosbags raw iteration        {raw_s:6.2f} s  {count / raw_s:9.0f} msg/s")
        print(
            f"rosbags read + deserialise   {base_s:6.2f} s  {count / base_s:9.0f} msg/s  (baseline)"
        )
        for workers in (1, 2):
            start = time.perf_counter()
            # The zero-stamp case warns once per recording; not what is timed.
            logging.getLogger("semkg.ingest").setLevel(logging.ERROR)
            result = ingest(manifest, workers=workers)
            took = time.perf_counter() - start
            print(
                f"semkg ingest, {workers} worker{'s' if workers > 1 else ' '}    {took:6.2f} s  "
                f"{result.messages / took:9.0f} msg/s  ratio to baseline {took / base_s:.2f}x"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
