"""``semkg validate``: check a KB against the SHACL shapes (pySHACL)."""

from __future__ import annotations

import argparse
import sys

from semkg.cli._common import OutputFormat, add_format_option, emit_json, emit_rows
from semkg.validate import validate_file

__all__ = ["register", "run"]

_EPILOG = """\
examples:
  semkg validate kb.ttl
  semkg validate kb.jsonld --format json

Exit code 0 when the KB conforms to ontology/shapes.ttl, 1 with one line per
violation (the offending node, property, value and rule) when it does not.
"""


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``validate`` sub-command."""
    parser = subparsers.add_parser(
        "validate",
        help="check a KB against the SHACL shapes",
        description="Validate a KB file (any RDF serialisation) with the SHACL shapes of "
        "ontology/shapes.ttl and report every violation with its focus node.",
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
        sys.stderr.write(f"{report.source}: conforms to the semkg SHACL shapes\n")
    else:
        sys.stdout.write("\n".join(report.lines()) + "\n")
        sys.stderr.write(f"{report.source}: {len(report.violations)} violation(s)\n")
    return 0 if report.conforms else 1
