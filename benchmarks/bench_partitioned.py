"""Partitioned builds: rows per second of ``fit_partitioned`` on a local dask cluster.

Writes a synthetic study of ``--rows`` episode x object rows as Parquet
files (``--rows-per-file`` each; episodes of ``--objects-per-episode``
present objects out of ``--objects``, ``--actions`` actions, 40
participants) to a temporary folder, then times over the same files:

* a bare pyarrow read of every file into numpy arrays (the least any
  build must do);
* the single-process build, ``KnowledgeBase().fit(files)``;
* the partitioned build, ``fit_partitioned`` on a ``LocalCluster`` of
  ``--workers`` processes (one partition per file);

and prints rows/s of each, the ratios, and whether both KBs are equal
(``KnowledgeBase.equals``). ``--skip-single`` leaves out the single-process
build (for sizes it cannot hold in memory).

Run: ``python benchmarks/bench_partitioned.py [--rows 100000000] [--workers 2]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import tempfile
import time
from datetime import date
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from semkg.kb import KnowledgeBase
from semkg.partitioned import connect, fit_partitioned


def write_study(
    folder: Path,
    rows: int,
    rows_per_file: int,
    n_actions: int,
    n_objects: int,
    per_episode: int,
    seed: int = 0,
) -> list[Path]:
    """Parquet files of whole episodes, ids unique over the files."""
    rng = np.random.default_rng(seed)
    actions = pa.array([f"action {a}" for a in range(n_actions)])
    objects = pa.array([f"object {o}" for o in range(n_objects)])
    participants = pa.array([f"P{p:02d}" for p in range(40)])
    # Each action has its own involvement rate per object: the KB has something to learn.
    rate = rng.beta(0.5, 0.5, size=(n_actions, n_objects))
    episodes_per_file = max(1, rows_per_file // per_episode)
    files = []
    first = 0
    total = rows // per_episode
    while first < total:
        count = min(episodes_per_file, total - first)
        action = rng.integers(0, n_actions, count)
        present = np.argsort(rng.random((count, n_objects)), axis=1)[:, :per_episode]
        present.sort(axis=1)
        involved = rng.random((count, per_episode)) < rate[action[:, None], present]
        flags = rng.random((count, per_episode, 3)) < 0.7
        flags &= involved[:, :, None]
        flags[:, :, 1] |= involved & ~flags.any(axis=2)
        ids = pa.array([f"e{first + e:09d}" for e in range(count)])
        episode = np.repeat(np.arange(count, dtype=np.int32), per_episode)
        table = pa.table(
            {
                "episode": pa.DictionaryArray.from_arrays(pa.array(episode), ids),
                "action": pa.DictionaryArray.from_arrays(
                    pa.array(np.repeat(action, per_episode).astype(np.int32)), actions
                ),
                "object": pa.DictionaryArray.from_arrays(
                    pa.array(present.ravel().astype(np.int32)), objects
                ),
                "in_hand": pa.array(flags[:, :, 0].ravel().astype(np.int8)),
                "moved": pa.array(flags[:, :, 1].ravel().astype(np.int8)),
                "state_changed": pa.array(flags[:, :, 2].ravel().astype(np.int8)),
                "participant": pa.DictionaryArray.from_arrays(
                    pa.array(np.repeat(rng.integers(0, 40, count), per_episode).astype(np.int32)),
                    participants,
                ),
            }
        )
        path = folder / f"part{len(files):05d}.parquet"
        pq.write_table(table, path)
        files.append(path)
        first += count
    return files


def bare_read(files: list[Path]) -> int:
    """Read every file and its columns into numpy: the floor of any build."""
    rows = 0
    for path in files:
        table = pq.read_table(path)
        for column in table.columns:
            chunk = column.combine_chunks()
            if pa.types.is_dictionary(chunk.type):
                chunk.indices.to_numpy()
            else:
                chunk.to_numpy(zero_copy_only=False)
        rows += table.num_rows
    return rows


def timed(label: str, func):  # type: ignore[no-untyped-def]
    start = time.perf_counter()
    result = func()
    seconds = time.perf_counter() - start
    print(f"  {label:<34} {seconds:9.1f} s", flush=True)
    return result, seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=100_000_000)
    parser.add_argument("--rows-per-file", type=int, default=1_000_000)
    parser.add_argument("--actions", type=int, default=20)
    parser.add_argument("--objects", type=int, default=120)
    parser.add_argument("--objects-per-episode", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--skip-single", action="store_true")
    parser.add_argument("--keep", metavar="DIR", help="write the files here and keep them")
    args = parser.parse_args()

    folder = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="semkg-bench-"))
    folder.mkdir(parents=True, exist_ok=True)
    print(
        f"semkg partitioned build, {date.today()}, {platform.machine()}, "
        f"Python {platform.python_version()}, {os.cpu_count()} cores, {args.workers} workers"
    )
    try:
        files, _ = timed(
            "writing the Parquet files",
            lambda: write_study(
                folder,
                args.rows,
                args.rows_per_file,
                args.actions,
                args.objects,
                args.objects_per_episode,
            ),
        )
        size = sum(f.stat().st_size for f in files)
        rows = (args.rows // args.objects_per_episode) * args.objects_per_episode
        print(
            f"  {rows:,} episode x object rows ({rows // args.objects_per_episode:,} episodes, "
            f"{args.actions} actions x {args.objects} objects) in {len(files)} files, "
            f"{size / 1e6:,.0f} MB"
        )
        read_rows, read_s = timed("bare pyarrow read", lambda: bare_read(files))
        assert read_rows == rows
        single = None
        single_s = float("nan")
        if not args.skip_single:
            single, single_s = timed(
                "single process: fit(files)", lambda: KnowledgeBase().fit(files)
            )

        def partitioned() -> KnowledgeBase:
            with connect(workers=args.workers) as client:
                return fit_partitioned(KnowledgeBase(), files, client=client)

        parted, parted_s = timed(f"partitioned, {args.workers} workers", partitioned)
        print()
        print(f"  {'pass':<34} {'rows/s':>12} {'vs partitioned':>15}")
        for label, seconds in (
            ("bare pyarrow read", read_s),
            ("single process", single_s),
            ("partitioned", parted_s),
        ):
            print(f"  {label:<34} {rows / seconds:12,.0f} {seconds / parted_s:14.2f}x")
        if single is not None:
            print(f"  partitioned KB equals the single-process KB: {parted.equals(single)}")
    finally:
        if not args.keep:
            shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
