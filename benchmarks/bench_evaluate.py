"""Time of ``semkg evaluate`` on EPIC-KITCHENS-100 (leave one participant out, 32 folds).

Runs the command as a user does, in a fresh interpreter (its folds in as many
processes as the machine has cores, or ``--jobs``), and prints its wall time,
its CPU time (user + system of the command and its worker processes, from the
children's resource usage), the cores' worth it used and the load average,
against the goal of 3 s of wall time. The command runs with its bytecode
cached, as an installed package has it: an untimed first run writes it under a
temporary ``PYTHONPYCACHEPREFIX`` (``--no-cache``: the environment's settings,
one run). With ``--profile``, it then runs the same
cross-validation in this process, one fold after the other, under cProfile and
prints the functions that took the most time, cumulatively.

Run: ``python benchmarks/bench_evaluate.py [--data ../shared/data] [--jobs N] [--profile]``.
"""

from __future__ import annotations

import argparse
import cProfile
import os
import platform
import pstats
import resource
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

from commands import command_env

GOAL_SECONDS = 3.0


def timed(command: list[str], env: dict[str, str]) -> tuple[float, float]:
    """Wall and CPU seconds of *command* (its output discarded)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(
        command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env
    )
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def profile(segments: Path, lines: int) -> None:
    """cProfile of the cross-validation the command runs, top *lines* by cumulative time."""
    from semkg import KnowledgeBase
    from semkg.datasets import load_dataset
    from semkg.episodes import EpisodeSet
    from semkg.evaluation import cross_validate

    episodes = load_dataset([segments], kind="auto")
    assert isinstance(episodes, EpisodeSet)
    profiler = cProfile.Profile()
    profiler.enable()
    # Worker processes would hide their time from the profiler: one process here.
    cross_validate(KnowledgeBase(), episodes, groups="participant", jobs=1)
    profiler.disable()
    pstats.Stats(profiler).sort_stats("cumulative").print_stats(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("../shared/data"))
    parser.add_argument("--profile", action="store_true", help="also print a cProfile table")
    parser.add_argument("--lines", type=int, default=30, help="rows of the cProfile table")
    parser.add_argument(
        "--jobs", type=int, default=None, help="semkg evaluate --jobs (default: its default)"
    )
    parser.add_argument(
        "--no-cache", action="store_true", help="no bytecode cache of the benchmark's own"
    )
    args = parser.parse_args()
    segments = args.data / "epic100" / "segments.csv"
    if not segments.is_file():
        sys.exit(f"{segments}: no EPIC-KITCHENS-100 segments (see --data)")
    load = os.getloadavg()[0]
    command = [sys.executable, "-m", "semkg", "evaluate", str(segments)]
    if args.jobs is not None:
        command += ["--jobs", str(args.jobs)]
    with tempfile.TemporaryDirectory() as cache:
        env = command_env(None if args.no_cache else Path(cache))
        if not args.no_cache:
            timed(command, env)  # writes the bytecode an installed package has
        wall, cpu = timed(command, env)
    print(
        f"# {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, {platform.machine()}, "
        f"{os.cpu_count()} cores, Python {platform.python_version()}, "
        f"load average {load:.1f} before, {os.getloadavg()[0]:.1f} after, "
        + ("the environment's bytecode settings" if args.no_cache else "bytecode cached")
    )
    name = "semkg evaluate segments.csv" + (f" --jobs {args.jobs}" if args.jobs else "")
    print(f"{'command':<40} {'wall s':>7} {'CPU s':>7} {'cores':>5} {'goal s':>7}")
    print(f"{name:<40} {wall:>7.2f} {cpu:>7.2f} {cpu / wall:>5.2f} {GOAL_SECONDS:>7.1f}")
    if args.profile:
        profile(segments, args.lines)


if __name__ == "__main__":
    main()
