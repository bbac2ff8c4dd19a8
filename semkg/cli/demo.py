"""``semkg demo``: the whole pipeline on the embedded thesis study."""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path
from typing import Any

from semkg.cli._common import OutputFormat, emit_rows, note
from semkg.cli.query import LABEL_STYLES, print_actions
from semkg.data import thesis_episodes
from semkg.kb import KnowledgeBase
from semkg.rdf import read_kb, write_kb
from semkg.stats import Label

__all__ = ["register", "run"]

#: The object sets the demo asks about: the thesis's two examples.
DEMO_QUESTIONS: tuple[tuple[str, ...], ...] = (("pen", "paper"), ("glass", "jar"))


def register(subparsers: Any) -> None:
    """Add ``semkg demo``."""
    parser = subparsers.add_parser(
        "demo",
        help="run the whole pipeline on the embedded thesis study",
        description=(
            "Build the knowledge base from the embedded thesis study (150 episodes: "
            "5 actions x 3 setups x 10 participants) in a temporary folder, write it as "
            "Turtle, read it back, and answer: the objects of every action, and the "
            "actions for {pen, paper} and {glass, jar}."
        ),
        epilog="example:\n  semkg demo",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Build, write, read back and query the demo KB."""
    with tempfile.TemporaryDirectory(prefix="semkg-demo-") as folder:
        episodes = thesis_episodes()
        path = write_kb(KnowledgeBase().fit(episodes), Path(folder) / "kb.ttl")
        note(f"built the KB from {len(episodes)} embedded episodes -> {path.name}")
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
        )
        for objects in DEMO_QUESTIONS:
            print_actions(kb.actions_for(list(objects)), OutputFormat.TABLE)
    return 0
