"""Shared plumbing of the ``semkg`` command: output formats and error exits.

Every sub-command module in :mod:`semkg.cli` exposes two functions:

``register(subparsers) -> None``
    adds its parser(s) to the ``argparse`` sub-parsers object and sets
    ``func`` (a ``Callable[[argparse.Namespace], int]``) as the default.
``run``-style functions
    return the exit code; data goes to ``stdout``, messages to ``stderr``.

Errors derived from :class:`semkg.errors.SemkgError` raised inside a command
become one line on stderr and exit code 1 (see :func:`semkg.cli.main`).
"""

from __future__ import annotations

import csv
import io
import json
import sys
from collections.abc import Iterable, Mapping, Sequence
from enum import Enum
from typing import Any

from rich.console import Console
from rich.markup import escape
from rich.table import Table

__all__ = [
    "DEFAULT_STYLES",
    "OutputFormat",
    "add_format_option",
    "add_trust_option",
    "emit_json",
    "emit_rows",
    "note",
    "stderr_console",
]


class OutputFormat(str, Enum):
    """How a command prints its data on stdout."""

    TABLE = "table"
    JSON = "json"
    CSV = "csv"


def add_format_option(parser: Any) -> None:
    """Add the common ``--format table|json|csv`` option to *parser*."""
    parser.add_argument(
        "--format",
        choices=[f.value for f in OutputFormat],
        default=OutputFormat.TABLE.value,
        help="output format on stdout (default: table)",
    )


def add_trust_option(parser: Any) -> None:
    """Add ``--trust``: read the KB without checking its consistency."""
    parser.add_argument(
        "--trust",
        action="store_true",
        help="read the KB without checking that its stored values follow from its counts "
        "(faster on large KBs you wrote yourself)",
    )


def stderr_console() -> Console:
    """A rich console on stderr, for messages and progress bars."""
    return Console(stderr=True)


def note(message: str) -> None:
    """Print a one-line message for the user on stderr."""
    sys.stderr.write(f"semkg: {message}\n")


def emit_json(payload: Any) -> None:
    """Print *payload* as indented JSON on stdout."""
    sys.stdout.write(json.dumps(payload, indent=2, ensure_ascii=False) + "\n")


_LABEL_COLOURS = {"required": "bold green", "optional": "yellow", "not_required": "dim"}

#: Colours every table gets (a caller's ``styles`` override them per column):
#: labels by level, and the flags a reader must not miss.
DEFAULT_STYLES: Mapping[str, Mapping[str, str]] = {
    "label": _LABEL_COLOURS,
    "label_without": _LABEL_COLOURS,
    "undecided": {"yes": "bold red"},
    "flagged": {"yes": "bold red"},
}


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.3f}"
    if isinstance(value, (list, tuple)):
        if len(value) == 2 and all(isinstance(v, float) for v in value):
            return f"{value[0]:.3f}-{value[1]:.3f}"
        return ", ".join(_cell(v) for v in value)
    if isinstance(value, bool):
        return "yes" if value else "no"
    return "" if value is None else str(value)


def emit_rows(
    rows: Sequence[Mapping[str, Any]],
    columns: Iterable[str],
    fmt: OutputFormat,
    *,
    title: str | None = None,
    styles: Mapping[str, Mapping[str, str]] | None = None,
) -> None:
    """Print *rows* as a rich table or CSV on stdout.

    Parameters
    ----------
    rows
        One mapping per row.
    columns
        The keys to print, in order.
    fmt
        ``TABLE`` or ``CSV`` (``JSON`` is the caller's business: its shape
        is a contract, see :func:`emit_json`).
    title
        Table title (table format only).
    styles
        Optional ``{column: {cell text: rich style}}`` to colour cells, on
        top of :data:`DEFAULT_STYLES`.
    """
    cols = list(columns)
    if fmt is OutputFormat.CSV:
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(cols)
        for row in rows:
            writer.writerow(
                [
                    ";".join(map(str, row[c])) if isinstance(row[c], (list, tuple)) else row[c]
                    for c in cols
                ]
            )
        sys.stdout.write(buffer.getvalue())
        return
    table = Table(title=title, title_justify="left", header_style="bold cyan")
    for col in cols:
        table.add_column(col, no_wrap=True)
    merged = {**DEFAULT_STYLES, **(styles or {})}
    for row in rows:
        cells = []
        for col in cols:
            text = _cell(row[col])
            style = merged.get(col, {}).get(text)
            # Names may hold brackets: escape them so rich prints them as text.
            cells.append(f"[{style}]{escape(text)}[/]" if style else escape(text))
        table.add_row(*cells)
    # Piped output is not cut at 80 columns: a table is data there too.
    console = Console(file=sys.stdout)
    if not console.is_terminal:
        console = Console(file=sys.stdout, width=200)
    console.print(table)
