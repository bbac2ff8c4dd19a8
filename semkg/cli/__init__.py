"""The ``semkg`` command line: parse, call the library, format.

Each sub-command lives in its own module with a ``register(subparsers)``
function; :data:`COMMANDS` lists them in the order ``--help`` shows, with the
one-line help of each, so that ``semkg --help`` imports no command module and
``semkg COMMAND`` imports only that command's (and with it only the libraries
it needs). Exit codes: 0 success, 1 a refused input or query (one clear line on stderr,
no traceback), 2 a usage error (argparse's own convention).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from semkg.errors import SemkgError

__all__ = ["COMMANDS", "build_parser", "main"]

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
    parser = argparse.ArgumentParser(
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
    return parser


def _command_of(argv: Sequence[str]) -> str | None:
    """The sub-command named in *argv*: its first word that is not an option
    (the top-level options take no values)."""
    return next((word for word in argv if not word.startswith("-")), None)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``semkg`` command; return its exit code."""
    words = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(only=_command_of(words))
    args = parser.parse_args(words)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="semkg: %(message)s",
        stream=sys.stderr,
    )
    try:
        code: int = args.func(args)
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
