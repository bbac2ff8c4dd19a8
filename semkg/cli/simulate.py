"""``semkg simulate``: write a synthetic study as ROS bags with ground truth."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

from semkg._extras import require
from semkg.cli._common import at_least, stderr_console
from semkg.ingest import BagFormat
from semkg.simulate import simulate_study
from semkg.simulate.hard import HARD_CASES, simulate_hard_cases

__all__ = ["register", "run"]

_EPILOG = """\
examples:
  semkg simulate -o study                 # 150 ROS1 bags, seed 0
  semkg simulate -o study2 --format mcap --seed 3
  semkg simulate -o small --participants 2
  semkg ingest study -o episodes.csv
  semkg simulate -o hard --hard-cases --per-case 10   # the hard cases of detection

Writes <participant>_<scene>_<action>.bag (ROS2: bag folders) for 10 participants
x 5 actions x 3 setups, manifest.csv (path,action,participant,scene) and
ground_truth.csv (the true episodes table) beside them; prints the manifest path.
--hard-cases writes instead short 236 Hz TF recordings of the cases detection
finds hard (the scene column of the ground truth names the case): {cases}.
"""


def register(subparsers: Any) -> None:
    """Add the ``simulate`` sub-command."""
    parser = subparsers.add_parser(
        "simulate",
        help="write a synthetic VR study like the thesis's as ROS bags",
        description=(
            "Simulate the thesis's study (11 objects, 5 actions, 10 participants, "
            "3 setups) with hands and objects at 90 Hz, mocap-like noise, occlusion "
            "gaps and TV/candle state topics; write the bags, a manifest and the "
            "ground-truth episodes table."
        ),
        epilog=_EPILOG.format(cases=", ".join(HARD_CASES)),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("-o", "--output", required=True, type=Path, help="folder to write")
    parser.add_argument(
        "--format", choices=[f.value for f in BagFormat], default=BagFormat.ROS1.value,
        help="ros1 (.bag), ros2 (sqlite3 bag folders) or mcap (mcap bag folders); default ros1",
    )  # fmt: skip
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--participants", type=at_least(1), default=10, help="number of participants (default 10)"
    )
    parser.add_argument(
        "--hard-cases", action="store_true",
        help="write the hard cases of detection instead of the thesis study",
    )  # fmt: skip
    parser.add_argument(
        "--per-case", type=at_least(1), default=10, help="recordings per hard case (default 10)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``semkg simulate``; return the exit code."""
    require("rosbags", "semkg simulate", "ros")  # before any bag or folder is made
    if args.hard_cases:
        manifest = simulate_hard_cases(
            args.output, fmt=BagFormat(args.format), seed=args.seed, per_case=args.per_case
        )
        sys.stdout.write(f"{manifest}\n")
        return 0
    console = stderr_console()
    columns = (TextColumn("simulate"), BarColumn(), MofNCompleteColumn())
    with Progress(*columns, console=console, disable=args.no_progress, transient=True) as bar:
        task = bar.add_task("simulate", total=None)
        manifest = simulate_study(
            args.output,
            fmt=BagFormat(args.format),
            seed=args.seed,
            participants=args.participants,
            progress=lambda done, total: bar.update(task, completed=done, total=total),
        )
    sys.stdout.write(f"{manifest}\n")
    return 0
