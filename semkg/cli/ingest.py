"""``semkg ingest``: raw recordings -> episodes table."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from semkg.cli._common import note, stderr_console
from semkg.errors import IngestError
from semkg.ingest import ingest, load_config, write_episodes

__all__ = ["register", "run"]

_EPILOG = """\
examples:
  semkg ingest study/manifest.csv -o episodes.csv
  semkg ingest study/ -o episodes.csv --workers 2
  semkg ingest study/ -o episodes.csv --config topics.toml --keep-going
  semkg ingest study/ -o episodes.csv --scheduler tcp://127.0.0.1:8786
  semkg build episodes.csv -o kb.ttl

A folder is read through its manifest.csv (path,action[,participant,scene],
paths relative to the manifest) or, without one, by file names
<participant>_<scene>_<action_with_underscores>.bag (or .mcap, .csv, or a
ROS2 bag folder of that name), e.g. p01_s2_cut_the_apple.bag.
"""


def register(subparsers: Any) -> None:
    """Add the ``ingest`` sub-command."""
    parser = subparsers.add_parser(
        "ingest",
        help="detect in_hand / moved / state_changed from ROS bags or pose tables",
        description=(
            "Read raw recordings (ROS1 .bag, ROS2 bag folders with sqlite3 or mcap "
            "storage, .mcap, CSV pose tables), detect for every object whether it was "
            "in a hand, moved or changed state, and write the episodes table that "
            "'semkg build' reads."
        ),
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "source", metavar="MANIFEST_OR_DIR", type=Path, help="manifest CSV or folder"
    )
    parser.add_argument("-o", "--output", required=True, type=Path, help="episodes CSV to write")
    parser.add_argument("--config", type=Path, help="TOML topic/frame/threshold configuration")
    parser.add_argument("--workers", type=int, default=1, help="local worker processes (default 1)")
    parser.add_argument(
        "--scheduler", metavar="ADDR", help="dask.distributed scheduler, tcp://HOST:PORT"
    )
    parser.add_argument(
        "--keep-going", action="store_true", help="skip unreadable recordings with a warning"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``semkg ingest``; return the exit code."""
    config = load_config(args.config)
    console = stderr_console()
    columns = (
        TextColumn("ingest"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
    )  # fmt: skip
    with Progress(*columns, console=console, disable=args.no_progress, transient=True) as bar:
        task = bar.add_task("ingest", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        result = ingest(
            args.source,
            config=config,
            workers=args.workers,
            scheduler=args.scheduler,
            keep_going=args.keep_going,
            progress=progress,
        )
    if not result.rows:
        raise IngestError(f"{args.source}: no recording could be ingested")
    write_episodes(args.output, result.rows)
    skipped = f", {len(result.failures)} skipped" if result.failures else ""
    note(
        f"{result.recordings} recordings, {result.messages} messages -> {args.output} "
        f"({len(result.rows)} rows{skipped})"
    )
    return 0
