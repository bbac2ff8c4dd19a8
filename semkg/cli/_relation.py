"""``semkg query relation``: how two objects are related (registered by :mod:`semkg.cli.query`)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from semkg.cli._common import (
    OutputFormat,
    add_format_option,
    add_kb_option,
    emit_json,
    emit_rows,
)
from semkg.errors import ParameterError

if TYPE_CHECKING:
    from semkg.graph import Relation

__all__ = ["print_relation", "register_relation"]

_EXAMPLES = """\
examples:
  semkg query relation pen paper --kb kb.ttl
  semkg query relation glass jar --kb kb.ttl --format json
  semkg query relation glass jar --kb kb.ttl --episodes episodes.csv   # counted per episode

A KB file holds counts only: the co-involvement probability is then the product of
the two posterior means ("method": "product_of_means"). With --episodes the KB is
refitted (same settings) on those episodes and co-involvement is counted per episode.
"""


def register_relation(questions: Any) -> None:
    """Add the ``relation`` question to the ``semkg query`` sub-parsers."""
    parser = questions.add_parser(
        "relation",
        help="the actions that link two objects, and an explanation path",
        description=(
            "List the actions in which both objects were involved, with the posterior of "
            "their co-involvement, and the shortest object-action path between them."
        ),
        epilog=_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("objects", nargs=2, metavar="OBJECT")
    add_kb_option(parser)
    parser.add_argument(
        "--episodes",
        nargs="+",
        metavar="INPUT",
        help="per-episode data to count co-involvement from",
    )
    add_format_option(parser)
    parser.set_defaults(func=_run_relation)


def print_relation(answer: Relation, fmt: OutputFormat) -> None:
    """Print the answer to ``query relation`` in *fmt*."""
    if fmt is OutputFormat.JSON:
        emit_json(answer.to_dict())
        return
    a, b = answer.objects
    path = " - ".join(answer.path) if answer.path else "no path"
    emit_rows(
        [link.to_dict() for link in answer.actions],
        ("action", "probability", "interval", "episodes", "co_involved"),
        fmt,
        title=f"{a} and {b} ({answer.method.value}; path: {path})",
        drop=("co_involved", "episodes", "interval"),
    )


def _run_relation(args: argparse.Namespace) -> int:
    # Imported here: the other questions of ``semkg query`` need no networkx.
    from semkg.datasets import load_dataset
    from semkg.episodes import EpisodeSet
    from semkg.graph import relation
    from semkg.kb import KnowledgeBase
    from semkg.rdf import read_kb

    kb: KnowledgeBase = read_kb(args.kb, trust=args.trust)
    if args.episodes:
        episodes = load_dataset(args.episodes)
        if not isinstance(episodes, EpisodeSet):
            raise ParameterError("--episodes needs per-episode data, not a count table")
        kb = KnowledgeBase(**kb.get_params()).fit(episodes)
    print_relation(relation(kb, *args.objects), OutputFormat(args.format))
    return 0
