"""The ``semkg`` command line: parse, call the library, format.

Each sub-command lives in its own module with a ``register(subparsers)``
function; :data:`COMMANDS` lists them in the order ``--help`` shows, with the
one-line help of each, so that ``semkg --help`` imports no command module and
``semkg COMMAND`` imports only that command's (and with it only the libraries
it needs). Exit codes: 0 success, 1 a refused input or query (one clear line on stderr,
no traceback), 2 a usage error (argparse's own convention).

The parser keeps the command's habits: no silent abbreviations (``allow_abbrev=False`` on
every parser; argparse gives sub-commands the parent's class); a near miss of a command,
choice or flag gets "did you mean"; ``-v/--verbose`` is accepted before or after the
sub-command; an unknown flag is reported with the usage of the sub-command it was given
to. A command whose optional dependencies are missing says which extra to install, in one
line, and exits 2. Only :mod:`argparse` is imported for that (:mod:`difflib` on an error),
so ``semkg --help`` stays fast.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import sys
from collections.abc import Collection, Iterator, Sequence
from typing import Any, NoReturn

from semkg.errors import MissingExtraError, SemkgError

__all__ = ["COMMANDS", "SemkgParser", "build_parser", "main"]

#: A choice list longer than this is not searched for near misses.
_MAX_CHOICES = 1000


def _suggestion(word: str, candidates: Collection[str]) -> str | None:
    """The candidate closest to *word*, if one is close enough."""
    import difflib  # only on an error: keeps the start-up import list short

    close = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return close[0] if close else None


class SemkgParser(argparse.ArgumentParser):
    """An :class:`argparse.ArgumentParser` without abbreviations that
    suggests the closest choice when a value is not one of them."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def _check_value(self, action: argparse.Action, value: Any) -> None:
        try:
            super()._check_value(action, value)
        except argparse.ArgumentError as err:
            choices = action.choices
            if (
                isinstance(value, str)
                and isinstance(choices, Collection)
                and len(choices) <= _MAX_CHOICES
                and all(isinstance(c, str) for c in choices)
            ):
                close = _suggestion(value, choices)
                if close is not None:
                    raise argparse.ArgumentError(
                        action, f"{err.message}; did you mean {close!r}?"
                    ) from None
            raise


def _subparsers(parser: argparse.ArgumentParser) -> argparse._SubParsersAction[Any] | None:
    return next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)


def _all_parsers(parser: argparse.ArgumentParser) -> Iterator[argparse.ArgumentParser]:
    """*parser* and every sub-command parser below it, each once (aliases
    map several names to one parser)."""
    seen: set[int] = set()
    stack = [parser]
    while stack:
        current = stack.pop()
        if id(current) in seen:
            continue
        seen.add(id(current))
        yield current
        sub = _subparsers(current)
        if sub is not None:
            stack.extend(sub.choices.values())


def _add_verbose_everywhere(parser: argparse.ArgumentParser) -> None:
    """Give every sub-command parser below *parser* the top-level
    ``-v/--verbose`` flag.

    The sub-command's flag has no default (``SUPPRESS``), so ``semkg -v
    build ...`` is not undone by the sub-command's parse. A command that
    defines its own ``-v`` (``ingest``: per-recording detail) keeps it.
    """
    for current in _all_parsers(parser):
        if current is parser:
            continue
        # A command with its own -v/--verbose keeps it.
        with contextlib.suppress(argparse.ArgumentError):
            current.add_argument(
                "-v",
                "--verbose",
                action="store_true",
                default=argparse.SUPPRESS,
                help="log progress to stderr (also accepted before the command)",
            )


def _chosen_parser(
    parser: argparse.ArgumentParser, args: argparse.Namespace
) -> argparse.ArgumentParser:
    """The deepest sub-command parser that *args* were parsed by."""
    while True:
        sub = _subparsers(parser)
        name = None if sub is None else getattr(args, sub.dest, None)
        if sub is None or name not in sub.choices:
            return parser
        parser = sub.choices[name]


def _refuse_unrecognized(parser: argparse.ArgumentParser, extras: list[str]) -> NoReturn:
    """Exit with *parser*'s usage and the arguments it did not recognise,
    suggesting the closest flag for a misspelled one."""
    message = f"unrecognized arguments: {' '.join(extras)}"
    flags = [s for action in parser._actions for s in action.option_strings]
    for extra in extras:
        if extra.startswith("--") or (extra.startswith("-") and len(extra) == 2):
            close = _suggestion(extra.split("=", 1)[0], flags)
            if close is not None:
                message += f"; did you mean {close!r}?"
                break
    parser.error(message)


#: Sub-command -> (module, one-line help), in the order ``--help`` lists them.
#: The help is repeated here so the top-level help needs no command module;
#: tests/test_startup.py checks it against each module's own.
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("semkg.cli.demo", "run the whole pipeline: simulate bags, ingest, build, query"),
    "build": ("semkg.cli.build", "build a knowledge base from episodes or count tables"),
    "query": (
        "semkg.cli.query",
        "ask the knowledge base: objects for an action, actions for objects",
    ),
    "sparql": ("semkg.cli.sparql", "run a named SPARQL query (queries/*.rq) or a .rq file"),
    "ingest": (
        "semkg.cli.ingest",
        "detect in_hand / moved / state_changed from ROS bags or pose tables",
    ),
    "simulate": ("semkg.cli.simulate", "write a synthetic VR study like the thesis's as ROS bags"),
    "serve": (
        "semkg.cli.serve",
        "serve the KB over HTTP: read-only SPARQL endpoint and JSON questions",
    ),
    "plot": (
        "semkg.cli.plot",
        "draw the KB: heatmap, posteriors, reliability diagram, object-action graph",
    ),
    "push": (
        "semkg.cli.push",
        "replace a graph of a triple store with a KB (Graph Store Protocol PUT)",
    ),
    "export": (
        "semkg.cli.export",
        "export a KB to OWL (RDF/XML), ProbLog, or another RDF serialisation",
    ),
    "validate": ("semkg.cli.validate", "check a KB's consistency and SHACL shapes"),
    "analyze": ("semkg.cli.analyze", "confounds, undecided pairs and what to record next"),
    "evaluate": ("semkg.cli.evaluate", "cross-validated action recognition and object prediction"),
}


def build_parser(only: str | None = "*") -> argparse.ArgumentParser:
    """Build the ``semkg`` argument parser.

    Parameters
    ----------
    only
        ``"*"`` (default) registers every sub-command in full; a command
        name registers that one in full and the others by name and help
        only; ``None`` registers all of them by name and help only (enough
        for ``semkg --help`` and for argparse's usage errors).
    """
    parser = SemkgParser(
        prog="semkg",
        description=(
            "Learn which objects an action requires from human demonstrations, "
            "and answer objects-for-action and actions-for-objects with confidence."
        ),
        epilog=(
            "examples:\n"
            "  semkg demo\n"
            "  semkg build episodes.csv -o kb.ttl\n"
            '  semkg query objects-for "cut the apple" --kb kb.ttl\n'
            "  semkg serve kb.ttl --port 8000\n"
            "  semkg plot kb.ttl --kind heatmap -o heatmap.png\n\n"
            "Run 'semkg COMMAND --help' for the options and examples of a command."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, (module, summary) in COMMANDS.items():
        if only in ("*", name):
            importlib.import_module(module).register(subparsers)
        else:
            subparsers.add_parser(name, help=summary, add_help=False)
    _add_verbose_everywhere(parser)
    return parser


def _command_of(argv: Sequence[str]) -> str | None:
    """The sub-command named in *argv*: its first word that is not an option
    (the top-level options take no values)."""
    return next((word for word in argv if not word.startswith("-")), None)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``semkg`` command; return its exit code."""
    words = sys.argv[1:] if argv is None else list(argv)
    try:
        return _run(words)
    except MissingExtraError as err:
        # An optional dependency group is not installed: like a usage error,
        # the fix is on the user's side, so exit 2 with one line naming it.
        command = _command_of(words)
        where = f"semkg {command}" if command in COMMANDS else "semkg"
        sys.stderr.write(
            f"{where}: needs the {err.extra!r} extra: python -m pip install 'semkg[{err.extra}]'\n"
        )
        return 2


def _run(words: list[str]) -> int:
    parser = build_parser(only=_command_of(words))
    args, extras = parser.parse_known_args(words)
    if extras:
        _refuse_unrecognized(_chosen_parser(parser, args), extras)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="semkg: %(message)s",
        stream=sys.stderr,
    )
    try:
        code: int = args.func(args)
    except MissingExtraError:
        raise
    except SemkgError as err:
        sys.stderr.write(f"semkg: error: {err}\n")
        return 1
    except BrokenPipeError:
        return 0
    except OSError as err:
        # A file a command could not read or write: one line, not a traceback.
        where = f"{err.filename}: " if err.filename else ""
        sys.stderr.write(f"semkg: error: {where}{err.strerror or err}\n")
        return 1
    return code
