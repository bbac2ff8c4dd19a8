"""``semkg query``: the questions a robot asks the knowledge base."""

from __future__ import annotations

import argparse
from typing import Any

from semkg.answers import ActionsForObjects, ObjectsForAction, ThesisActionMatch
from semkg.cli._common import (
    DEFAULT_STYLES,
    OutputFormat,
    add_format_option,
    add_kb_option,
    emit_json,
    emit_rows,
)
from semkg.cli._relation import register_relation
from semkg.involvement_types import parse_observed
from semkg.kb import KnowledgeBase
from semkg.rdf import read_kb

__all__ = ["LABEL_STYLES", "print_actions", "print_objects", "register"]

#: Rich styles of the label cells in tables (the ones every table gets).
LABEL_STYLES = {"label": DEFAULT_STYLES["label"]}

_QUERY_EXAMPLES = """\
examples:
  semkg query objects-for "cut the apple" --kb kb.ttl
  semkg query actions-for pen paper --kb kb.ttl --format json
Run 'semkg query QUESTION --help' for the options of each question.
"""
_OBJECTS_EXAMPLES = """\
examples:
  semkg query objects-for "cut the apple" --kb kb.ttl
  semkg query objects-for cut_the_apple --kb kb.ttl --format json
"""
_ACTIONS_EXAMPLES = """\
examples:
  semkg query actions-for pen paper --kb kb.ttl
  semkg query actions-for glass jar --kb kb.ttl --closed-world --format json
  semkg query actions-for knife:110 apple:001 --kb kb.ttl   # with involvement types
  semkg query actions-for glass jar --kb kb.ttl --thesis   # the thesis's Algorithm 3
"""


def register(subparsers: Any) -> None:
    """Add ``semkg query`` and its questions."""
    parser = subparsers.add_parser(
        "query",
        help="ask the knowledge base: objects for an action, actions for objects",
        description="Ask the knowledge base one of its questions.",
        epilog=_QUERY_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    questions = parser.add_subparsers(dest="question", metavar="QUESTION", required=True)

    objects_for = questions.add_parser(
        "objects-for",
        help="objects an action requires, may use, or does not need",
        description=(
            "List every object for ACTION with its label, confidence, posterior mean and "
            "95% credible interval: required first, then optional, then not required."
        ),
        epilog=_OBJECTS_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    objects_for.add_argument("action", metavar="ACTION")
    add_kb_option(objects_for)
    add_format_option(objects_for)
    objects_for.set_defaults(func=_run_objects_for)

    actions_for = questions.add_parser(
        "actions-for",
        help="the posterior over actions given the objects in view",
        description=(
            "Rank the actions by P(action | objects). Open world (default): only the given "
            "objects are known to be involved. --closed-world: they are all that was involved."
        ),
        epilog=_ACTIONS_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    actions_for.add_argument(
        "objects",
        nargs="+",
        metavar="OBJECT[:TYPE]",
        help="an object, optionally with its involvement type: three digits for in hand, "
        "moved, state changed (knife:110)",
    )
    add_kb_option(actions_for)
    actions_for.add_argument(
        "--closed-world", action="store_true", help="the given objects are all the objects involved"
    )
    actions_for.add_argument(
        "--thesis",
        action="store_true",
        help="rank with the thesis's deterministic Algorithm 3 instead",
    )
    add_format_option(actions_for)
    actions_for.set_defaults(func=_run_actions_for)

    register_relation(questions)


def print_objects(answer: ObjectsForAction, fmt: OutputFormat) -> None:
    """Print the answer to objects-for in *fmt*."""
    if fmt is OutputFormat.JSON:
        emit_json(answer.to_dict())
        return
    rows = [o.to_dict() for o in answer.objects]
    emit_rows(
        rows,
        ("object", "label", "confidence", "mean", "interval", "episodes", "involved", "undecided"),
        fmt,
        title=f"objects for {answer.action!r} (rule {answer.rule})",
        styles=LABEL_STYLES,
        drop=("involved", "episodes", "interval", "mean"),
    )


def print_actions(answer: ActionsForObjects, fmt: OutputFormat) -> None:
    """Print the answer to actions-for in *fmt*."""
    if fmt is OutputFormat.JSON:
        emit_json(answer.to_dict())
        return
    world = "closed" if answer.closed_world else "open"
    emit_rows(
        [a.to_dict() for a in answer.actions],
        ("action", "probability", "required_missing"),
        fmt,
        title=f"actions for {', '.join(answer.objects)} ({world} world)",
    )


def _print_thesis_actions(
    objects: list[str], matches: tuple[ThesisActionMatch, ...], fmt: OutputFormat
) -> None:
    if fmt is OutputFormat.JSON:
        emit_json(
            {"objects": objects, "algorithm": "thesis", "actions": [m.to_dict() for m in matches]}
        )
        return
    emit_rows(
        [m.to_dict() for m in matches],
        ("action", "matched", "required", "optional"),
        fmt,
        title=f"actions for {', '.join(objects)} (thesis Algorithm 3)",
    )


def _load(args: argparse.Namespace) -> KnowledgeBase:
    return read_kb(args.kb, trust=args.trust)


def _run_objects_for(args: argparse.Namespace) -> int:
    print_objects(_load(args).objects_for(args.action), OutputFormat(args.format))
    return 0


def _run_actions_for(args: argparse.Namespace) -> int:
    kb = _load(args)
    fmt = OutputFormat(args.format)
    if args.thesis:
        matches = kb.thesis_actions_for(args.objects)
        _print_thesis_actions([kb.objects[kb.object_index(o)] for o in args.objects], matches, fmt)
        return 0
    observed = parse_observed(args.objects)
    print_actions(kb.actions_for(observed, closed_world=args.closed_world), fmt)
    return 0
