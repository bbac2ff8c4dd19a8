"""``semkg ingest``: raw recordings -> episodes table."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from semkg.cli._common import at_least, note, stderr_console
from semkg.errors import IngestError
from semkg.ingest import IngestConfig, IngestResult, ingest, load_config, write_episodes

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

Without a configuration, streams whose names say hand or wrist (HandLeft,
r_hand, l_wrist, /hand/right/pose) are the hands and every other stream is an
object; the summary line says which were taken as which, and -v prints what
was detected in every recording.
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
    parser.add_argument(
        "--workers", type=at_least(1), default=1, help="local worker processes (default 1)"
    )
    parser.add_argument(
        "--scheduler", metavar="ADDR", help="dask.distributed scheduler, tcp://HOST:PORT"
    )
    parser.add_argument(
        "--keep-going",
        action="store_true",
        help="skip a recording that cannot be ingested (counted as skipped), with a warning",
    )
    parser.add_argument(
        "--no-hands", action="store_true",
        help="the recordings have no hand stream: do not measure in_hand (written as 0)",
    )  # fmt: skip
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "-v", "--verbose", dest="ingest_verbose", action="store_true",
        help="per recording: hands, objects, grasp intervals, gaps bridged",
    )  # fmt: skip
    parser.set_defaults(func=run)


@contextmanager
def _logs_through(stream: object) -> Iterator[None]:
    """Point the stderr log handlers at *stream* (rich's proxy above its live bar)."""
    moved = [
        h for h in logging.getLogger().handlers
        if isinstance(h, logging.StreamHandler) and h.stream in (sys.__stderr__, sys.stderr)
    ]  # fmt: skip
    previous = [h.setStream(stream) for h in moved]
    try:
        yield
    finally:
        for handler, old in zip(moved, previous, strict=False):
            if old is not None:
                handler.setStream(old)


def run(args: argparse.Namespace) -> int:
    """Run ``semkg ingest``; return the exit code."""
    config = load_config(args.config)
    if args.no_hands:
        config = replace(config, measure_hands=False)
    ingest_logger = logging.getLogger("semkg.ingest")
    level = ingest_logger.level
    if args.ingest_verbose or getattr(args, "verbose", False):
        ingest_logger.setLevel(logging.INFO)
    try:
        result = _ingest(args, config)
    finally:
        ingest_logger.setLevel(level)
    if not result.rows:
        raise IngestError(f"{args.source}: no recording could be ingested")
    # Without hand streams in_hand was not observed: the table (and so the KB) says so.
    write_episodes(
        args.output, result.rows, unmeasured=() if config.measure_hands else ("in_hand",)
    )
    skipped = f", {len(result.failures)} skipped" if result.failures else ""
    note(
        f"{result.recordings} recordings ingested{skipped}, {result.messages} messages -> "
        f"{args.output} ({len(result.rows)} rows)"
    )
    hands = ", ".join(result.hands) or ("none (--no-hands)" if args.no_hands else "none")
    note(f"hands: {hands}; objects: {', '.join(result.objects) or 'none'}")
    return 0


def _ingest(args: argparse.Namespace, config: IngestConfig) -> IngestResult:
    console = stderr_console()
    options = {
        "config": config, "workers": args.workers, "scheduler": args.scheduler,
        "keep_going": args.keep_going,
    }  # fmt: skip
    if args.no_progress:
        return ingest(args.source, **options)
    if not console.is_terminal:
        # No bar to redraw: one plain line per finished recording.
        def line(done: int, total: int) -> None:
            sys.stderr.write(f"semkg: ingest {done}/{total}\n")

        return ingest(args.source, progress=line, **options)
    columns = (
        TextColumn("ingest"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
    )  # fmt: skip
    with Progress(*columns, console=console, transient=True) as bar:
        task = bar.add_task("ingest", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        with _logs_through(sys.stderr):
            return ingest(args.source, progress=progress, **options)
