"""The ``semkg`` command line: parse, call the library, format.

Each sub-command lives in its own module with a ``register(subparsers)``
function; :data:`_COMMAND_MODULES` lists them in the order ``--help`` shows.
Exit codes: 0 success, 1 a refused input or query (one clear line on stderr,
no traceback), 2 a usage error (argparse's own convention).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from semkg.errors import SemkgError

__all__ = ["build_parser", "main"]

_COMMAND_MODULES = (
    "semkg.cli.demo",
    "semkg.cli.build",
    "semkg.cli.query",
    "semkg.cli.sparql",
    "semkg.cli.ingest",
    "semkg.cli.simulate",
    "semkg.cli.serve",
    "semkg.cli.plot",
    "semkg.cli.push",
    "semkg.cli.export",
    "semkg.cli.validate",
    "semkg.cli.analyze",
    "semkg.cli.evaluate",
)


def build_parser() -> argparse.ArgumentParser:
    """Build the full ``semkg`` argument parser with every sub-command."""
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
    for name in _COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``semkg`` command; return its exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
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
