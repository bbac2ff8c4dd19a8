"""Start-up time of the command line: ``semkg --help`` and a small query.

Runs each command ``--repeat`` times in a fresh interpreter and prints the
fastest and the median wall time, the goal, and the ratio to the lower
bound (``python -c pass``: the interpreter alone). The fastest run is the
one least disturbed by other processes; the ratios are what compare across
machines. The commands run with their bytecode cached, as an installed
package has it (``pip install`` compiles it): an untimed first run writes it
under a temporary ``PYTHONPYCACHEPREFIX``, even where ``PYTHONDONTWRITEBYTECODE``
is set (``--no-cache`` times them as the environment has it).

Run: ``python benchmarks/bench_startup.py [--repeat 15]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

from commands import command_env

COUNTS = Path(__file__).resolve().parents[1] / "tests" / "data" / "fig4_6_counts.csv"


def wall_times(command: list[str], repeat: int, env: dict[str, str]) -> list[float]:
    """Wall times of *repeat* runs of *command*, after one untimed run (which
    writes the bytecode, where it is cached)."""
    times = []
    for run in range(repeat + 1):
        start = time.perf_counter()
        subprocess.run(
            command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env
        )
        if run:
            times.append(time.perf_counter() - start)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15)
    parser.add_argument(
        "--no-cache", action="store_true", help="no bytecode cache of the benchmark's own"
    )
    args = parser.parse_args()
    print(
        f"# {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, {platform.machine()}, "
        f"{os.cpu_count()} cores, Python {platform.python_version()}, "
        f"load average {os.getloadavg()[0]:.1f}, "
        + ("the environment's bytecode settings" if args.no_cache else "bytecode cached")
    )
    with tempfile.TemporaryDirectory() as folder:
        env = command_env(None if args.no_cache else Path(folder) / "pycache")
        kb = Path(folder) / "thesis.ttl"
        build = [sys.executable, "-m", "semkg", "build", str(COUNTS), "-o", str(kb)]
        subprocess.run([*build, "--rule", "thesis"], check=True, stderr=subprocess.DEVNULL)
        cases = [
            ("python -c pass (lower bound)", [sys.executable, "-c", "pass"], None),
            ("semkg --help", [sys.executable, "-m", "semkg", "--help"], 0.3),
            (
                "semkg query objects-for (thesis KB)",
                [sys.executable, "-m", "semkg", "query", "objects-for", "cut the apple"]
                + ["--kb", str(kb)],
                0.6,
            ),
        ]
        print(f"{'command':<38} {'fastest s':>9} {'median s':>9} {'goal s':>7} {'x bound':>8}")
        bound = None
        for name, command, goal in cases:
            times = wall_times(command, args.repeat, env)
            fastest = min(times)
            bound = bound or fastest
            verdict = "" if goal is None else f"{goal:7.1f}"
            print(
                f"{name:<38} {fastest:9.3f} {statistics.median(times):9.3f} {verdict:>7} "
                f"{fastest / bound:8.1f}"
            )


if __name__ == "__main__":
    main()
