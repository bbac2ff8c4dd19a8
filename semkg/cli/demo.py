"""``semkg demo``: the whole pipeline, from simulated ROS bags to answers."""

from __future__ import annotations

import argparse
import os
import shlex
import tempfile
from pathlib import Path
from typing import Any

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from semkg._extras import require
from semkg.cli._common import OutputFormat, emit_rows, note, stderr_console
from semkg.cli.query import LABEL_STYLES, print_actions
from semkg.data import thesis_episodes
from semkg.ingest import ingest, write_episodes
from semkg.kb import KnowledgeBase
from semkg.rdf import read_kb, write_kb
from semkg.simulate import simulate_study
from semkg.stats import Label
from semkg.tables import load_episodes

__all__ = ["register", "run"]

#: Where the demo's KB is kept unless --output says otherwise.
DEFAULT_OUTPUT = "semkg-demo.ttl"

#: The object sets the demo asks about: the thesis's two examples.
DEMO_QUESTIONS: tuple[tuple[str, ...], ...] = (("pen", "paper"), ("glass", "jar"))


def register(subparsers: Any) -> None:
    """Add ``semkg demo``."""
    parser = subparsers.add_parser(
        "demo",
        help="run the whole pipeline: simulate bags, ingest, build, query",
        description=(
            "In a temporary folder: simulate the thesis's study as 150 ROS bags "
            "(5 actions x 3 setups x 10 participants, with TV and candle state topics) "
            "and ingest them to an episodes table. Then build the knowledge base, write it "
            "as Turtle to --output (kept: query it afterwards), read it back, and answer: "
            "the objects of every action, and the actions for {pen, paper} and {glass, jar}."
        ),
        epilog=(
            "examples:\n  semkg demo\n  semkg demo --seed 3 -o demo.ttl\n"
            "  semkg demo --annotations\n"
            '  semkg query objects-for "cut the apple" --kb semkg-demo.ttl   # afterwards'
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of the simulated study (default 0)"
    )
    parser.add_argument(
        "-o",
        "--output",
        type=Path,
        default=Path(DEFAULT_OUTPUT),
        metavar="FILE",
        help=f"where the KB is written and kept (default: {DEFAULT_OUTPUT} in the current folder)",
    )
    parser.add_argument(
        "--annotations",
        action="store_true",
        help="skip the simulation: build from the embedded per-episode annotation table of the "
        "thesis study (sums equal thesis Fig. 4.6)",
    )
    parser.set_defaults(func=run)


def _simulated_episodes(folder: Path, seed: int) -> Path:
    """Simulate the study into *folder* and ingest it; return the episodes table."""
    require("rosbags", "semkg demo", "ros")
    columns = (
        TextColumn("{task.description:<8}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
    )  # fmt: skip
    with Progress(*columns, console=stderr_console(), transient=True) as bar:
        simulating = bar.add_task("simulate", total=150)
        manifest = simulate_study(
            folder / "study",
            seed=seed,
            progress=lambda done, total: bar.update(simulating, completed=done, total=total),
        )
        ingesting = bar.add_task("ingest", total=150)
        result = ingest(
            manifest,
            workers=min(2, os.cpu_count() or 1),
            progress=lambda done, total: bar.update(ingesting, completed=done, total=total),
        )
    note(f"simulated and ingested {result.recordings} bags ({result.messages} messages)")
    return write_episodes(folder / "episodes.csv", result.rows)


def run(args: argparse.Namespace) -> int:
    """Build, write, read back and query the demo KB."""
    with tempfile.TemporaryDirectory(prefix="semkg-demo-") as folder:
        if args.annotations:
            episodes, kind = thesis_episodes(), "annotated"
        else:
            episodes, kind = (
                load_episodes(_simulated_episodes(Path(folder), args.seed)),
                "simulated",
            )
        kb = KnowledgeBase().fit(episodes)
    # The bags and the episodes table go with the temporary folder; the KB stays.
    path = write_kb(kb, args.output).resolve()
    note(f"built the KB from {len(episodes)} {kind} episodes -> {path}")
    kb = read_kb(path)
    rows = [
        {"action": answer.action, **o.to_dict()}
        for answer in (kb.objects_for(action) for action in kb.actions)
        for o in answer.objects
        if o.label is not Label.NOT_REQUIRED
    ]
    emit_rows(
        rows,
        ("action", "object", "label", "confidence", "mean", "interval", "undecided"),
        OutputFormat.TABLE,
        title="objects for every action (all others: not required)",
        styles=LABEL_STYLES,
        drop=("interval", "mean"),
    )
    for objects in DEMO_QUESTIONS:
        print_actions(kb.actions_for(list(objects)), OutputFormat.TABLE)
    note(f'ask it more: semkg query objects-for "cut the apple" --kb {shlex.quote(str(path))}')
    return 0
