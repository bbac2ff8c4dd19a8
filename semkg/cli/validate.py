"""``semkg validate``: check a KB's consistency and its SHACL shapes (pySHACL)."""

from __future__ import annotations

import argparse
import sys

from semkg.cli._common import OutputFormat, add_format_option, emit_json, emit_rows
from semkg.validate import validate_file

__all__ = ["register", "run"]

#: Violation lines printed in table format (JSON and CSV carry all).
_LIMIT = 20

_EPILOG = """\
examples:
  semkg validate kb.ttl
  semkg validate kb.jsonld --format json

Checks that the file is a semkg KB, that every stored node and number
follows from its own counts and recorded parameters (what reading a KB
checks too), and the SHACL shapes of ontology/shapes.ttl. Exit code 0 when
all hold; 1 with one line per violation (node, property, value and why; the
first 20, then how many more) when they do not.
"""


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``validate`` sub-command."""
    parser = subparsers.add_parser(
        "validate",
        help="check a KB's consistency and SHACL shapes",
        description="Validate a KB file (any RDF serialisation): its stored values must "
        "follow from its counts and parameters, and it must satisfy the SHACL shapes of "
        "ontology/shapes.ttl; every violation is reported with its node.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("kb", metavar="KB", help="KB file in any RDF serialisation")
    add_format_option(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the ``validate`` command."""
    report = validate_file(args.kb)
    fmt = OutputFormat(args.format)
    if fmt is OutputFormat.JSON:
        emit_json(
            {
                "source": report.source,
                "conforms": report.conforms,
                "violations": [v.to_dict() for v in report.violations],
            }
        )
    elif fmt is OutputFormat.CSV:
        emit_rows(
            [v.to_dict() for v in report.violations],
            ["focus_node", "path", "value", "message", "severity"],
            fmt,
        )
    elif report.conforms:
        sys.stderr.write(f"{report.source}: a consistent semkg KB, conforms to the SHACL shapes\n")
    else:
        sys.stdout.write("\n".join(report.lines(limit=_LIMIT)) + "\n")
        sys.stderr.write(f"{report.source}: {len(report.violations)} violation(s)\n")
    return 0 if report.conforms else 1
