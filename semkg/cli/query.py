"""``semkg query``: the questions a robot asks the knowledge base."""

from __future__ import annotations

import argparse
import itertools
from typing import Any

from semkg.answers import ActionsForObjects, ObjectInvolvement, ObjectsForAction, ThesisActionMatch
from semkg.cli._common import (
    DEFAULT_STYLES,
    OutputFormat,
    add_format_option,
    add_kb_option,
    at_least,
    emit_json,
    emit_rows,
)
from semkg.cli._relation import register_relation
from semkg.involvement_types import parse_observed
from semkg.kb import KnowledgeBase
from semkg.rdf import read_kb
from semkg.stats import LABELS, Label

__all__ = [
    "LABEL_STYLES",
    "TABLE_OBJECTS",
    "print_actions",
    "print_objects",
    "register",
    "relevant_objects",
    "remaining_summary",
]

#: Rich styles of the label cells in tables (the ones every table gets).
LABEL_STYLES = {"label": DEFAULT_STYLES["label"]}

#: A table of objects-for lists every object when the KB has at most this
#: many; with more (a large vocabulary is mostly objects an action never
#: needs) it lists the required, optional and undecided ones, at most this
#: many, and sums up the rest in one line.
TABLE_OBJECTS = 100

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
  semkg query objects-for "cut the apple" --kb big.nt --limit 50 --offset 50
  semkg query objects-for "cut the apple" --kb big.nt --all   # every object in the table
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
            "95% credible interval: required first, then optional, then not required. "
            f"On a KB of more than {TABLE_OBJECTS} objects the table lists the required, "
            "optional and undecided ones and sums up the rest in one line (--all lists every "
            "object); --limit and --offset choose a page (JSON then adds total, offset and "
            "label_counts)."
        ),
        epilog=_OBJECTS_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    objects_for.add_argument("action", metavar="ACTION")
    add_kb_option(objects_for)
    page = objects_for.add_mutually_exclusive_group()
    page.add_argument(
        "--limit",
        type=at_least(1),
        metavar="N",
        help="a page of N objects (from --offset), in the order of the whole answer",
    )
    page.add_argument(
        "--all",
        action="store_true",
        help=f"list every object in the table, also on a KB of more than {TABLE_OBJECTS} objects",
    )
    objects_for.add_argument(
        "--offset",
        type=at_least(0),
        default=0,
        metavar="K",
        help="where the page starts, 0 for the first object (default: 0)",
    )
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
    actions_for.add_argument(
        "--limit",
        type=at_least(1),
        metavar="N",
        help=f"the N most probable actions only (JSON then adds total); a table lists at most "
        f"{TABLE_OBJECTS} and sums up the rest in one line",
    )
    add_format_option(actions_for)
    actions_for.set_defaults(func=_run_actions_for)

    register_relation(questions)


def print_objects(
    answer: ObjectsForAction,
    fmt: OutputFormat,
    *,
    shown: tuple[ObjectInvolvement, ...] | None = None,
) -> None:
    """Print the answer to objects-for in *fmt*.

    Parameters
    ----------
    answer
        The answer, a page of it (``limit``/``offset``) or the whole.
    fmt
        The output format.
    shown
        The objects of *answer* the table lists (default: all of them); a
        table that lists fewer than the KB's objects ends with one line
        counting the others by label.
    """
    if fmt is OutputFormat.JSON:
        emit_json(answer.to_dict())
        return
    listed = answer.objects if shown is None else shown
    title = f"objects for {answer.action!r} (rule {answer.rule})"
    if answer.total is not None and listed:
        title += f", objects {answer.offset + 1:,}-{answer.offset + len(listed):,}"
        title += f" of {answer.total:,}"
    emit_rows(
        [o.to_dict() for o in listed],
        ("object", "label", "confidence", "mean", "interval", "episodes", "involved", "undecided"),
        fmt,
        title=title,
        styles=LABEL_STYLES,
        drop=("involved", "episodes", "interval", "mean"),
    )
    if fmt is OutputFormat.TABLE:
        rest = remaining_summary(answer, listed)
        if rest:
            print(rest)


def remaining_summary(answer: ObjectsForAction, listed: tuple[ObjectInvolvement, ...]) -> str:
    """One line counting, by label, the objects of the action not in *listed*
    (empty when there are none), e.g. ``"99,950 more objects: 12 optional,
    99,938 not required"``.

    *answer* is the whole answer, or a page of it carrying its label counts.
    """
    if answer.label_counts is not None:
        counts = dict(answer.label_counts)
    else:
        counts = {label.value: 0 for label in LABELS}
        for o in answer.objects:
            counts[o.label.value] += 1
    for o in listed:
        counts[o.label.value] -= 1
    rest = sum(counts.values())
    if rest <= 0:
        return ""
    parts = [
        f"{counts[label.value]:,} {label.value.replace('_', ' ')}"
        for label in LABELS
        if counts[label.value]
    ]
    noun = "object" if rest == 1 else "objects"
    return f"{rest:,} more {noun}: {', '.join(parts)}"


def relevant_objects(answer: ObjectsForAction) -> tuple[ObjectInvolvement, ...]:
    """The objects a table lists by default: every one on a KB of at most
    :data:`TABLE_OBJECTS` objects, else the required, optional and
    undecided ones (the first :data:`TABLE_OBJECTS` of them, in the
    answer's order)."""
    if len(answer.objects) <= TABLE_OBJECTS:
        return answer.objects
    relevant = (o for o in answer.objects if o.label is not Label.NOT_REQUIRED or o.undecided)
    return tuple(itertools.islice(relevant, TABLE_OBJECTS))


def print_actions(
    answer: ActionsForObjects, fmt: OutputFormat, *, rest: tuple[int, float] | None = None
) -> None:
    """Print the answer to actions-for in *fmt*; *rest* is the number and the
    summed probability of the actions a table leaves out."""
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
    if fmt is OutputFormat.TABLE and rest is not None and rest[0] > 0:
        noun = "action" if rest[0] == 1 else "actions"
        print(f"{rest[0]:,} more {noun}, together probability {rest[1]:.3g}")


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
    kb = _load(args)
    fmt = OutputFormat(args.format)
    if args.limit is not None or args.offset > 0:
        print_objects(kb.objects_for(args.action, limit=args.limit, offset=args.offset), fmt)
        return 0
    answer = kb.objects_for(args.action)
    # Only a table is cut short: JSON and CSV are data, and hold every object.
    table = fmt is OutputFormat.TABLE and not args.all
    print_objects(answer, fmt, shown=relevant_objects(answer) if table else None)
    return 0


def _run_actions_for(args: argparse.Namespace) -> int:
    kb = _load(args)
    fmt = OutputFormat(args.format)
    if args.thesis:
        matches = kb.thesis_actions_for(args.objects)
        _print_thesis_actions([kb.objects[kb.object_index(o)] for o in args.objects], matches, fmt)
        return 0
    observed = parse_observed(args.objects)
    limit = args.limit
    table = fmt is OutputFormat.TABLE
    if table and len(kb.actions) > TABLE_OBJECTS:
        limit = min(limit or TABLE_OBJECTS, TABLE_OBJECTS)
    answer = kb.actions_for(observed, closed_world=args.closed_world, limit=limit)
    rest = None
    if table and answer.total is not None:
        shown = sum(a.probability for a in answer.actions)
        rest = (answer.total - len(answer.actions), max(0.0, 1.0 - shown))
    print_actions(answer, fmt, rest=rest)
    return 0
