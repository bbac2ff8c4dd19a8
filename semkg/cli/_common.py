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

import argparse
import contextlib
import csv
import io
import json
import sys
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from enum import Enum
from typing import Any

from rich.console import Console
from rich.markup import escape
from rich.table import Table

__all__ = [
    "DEFAULT_STYLES",
    "OutputFormat",
    "Progress",
    "add_dataset_inputs",
    "add_format_option",
    "add_kb_option",
    "add_rule_option",
    "add_trust_option",
    "at_least",
    "emit_json",
    "emit_rows",
    "note",
    "progress_bar",
    "stderr_console",
]

#: A ``progress(done, total)`` callback, as the library's long loops take.
Progress = Callable[[int, int], None]


class OutputFormat(str, Enum):
    """How a command prints its data on stdout."""

    TABLE = "table"
    JSON = "json"
    CSV = "csv"


def at_least(minimum: int) -> Callable[[str], int]:
    """An argparse ``type`` for an integer of at least *minimum*, so a count
    like ``--workers 0`` is a usage error (exit 2) naming the value.

    Examples
    --------
    >>> at_least(1)("3")
    3
    >>> at_least(1)("0")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: must be an integer of at least 1, not '0'
    """

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = minimum - 1
        if value < minimum:
            raise argparse.ArgumentTypeError(
                f"must be an integer of at least {minimum}, not {text!r}"
            )
        return value

    parse.__name__ = f"integer >= {minimum}"
    return parse


def add_format_option(parser: Any) -> None:
    """Add the common ``--format table|json|csv`` option to *parser*."""
    parser.add_argument(
        "--format",
        choices=[f.value for f in OutputFormat],
        default=OutputFormat.TABLE.value,
        help="output format on stdout (default: table)",
    )


def add_rule_option(parser: Any) -> None:
    """Add ``--rule``, the decision rule of the KB a command fits (see :mod:`semkg.stats`)."""
    parser.add_argument(
        "--rule",
        choices=["bayes", "thesis"],
        default="bayes",
        help="decision rule (default: bayes)",
    )


def add_trust_option(parser: Any) -> None:
    """Add ``--trust``: read the KB without checking its consistency."""
    parser.add_argument(
        "--trust",
        action="store_true",
        help="read the KB without checking that its stored values follow from its counts "
        "(faster on large KBs you wrote yourself)",
    )


def add_kb_option(parser: Any) -> None:
    """Add the required ``--kb FILE`` and ``--trust``, as every ``semkg query`` question takes."""
    parser.add_argument(
        "--kb",
        required=True,
        metavar="FILE",
        help="knowledge base in any RDF serialisation semkg writes",
    )
    add_trust_option(parser)


def stderr_console() -> Console:
    """A rich console on stderr, for messages and progress bars."""
    return Console(stderr=True)


@contextlib.contextmanager
def progress_bar(description: str, *, enabled: bool = True) -> Iterator[Progress | None]:
    """A ``progress(done, total)`` callback drawing a transient bar on stderr,
    or ``None`` when stderr is not a terminal (pipes and logs get nothing) or
    *enabled* is false (``--format json``)."""
    console = stderr_console()
    if not enabled or not console.is_terminal:
        yield None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn
    from rich.progress import Progress as Bar

    columns = (TextColumn(description), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Bar(*columns, console=console, transient=True) as bar:
        task = bar.add_task(description, total=None)

        def update(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        yield update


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


#: Columns holding p-values: always in scientific notation (``0.000`` would
#: read as impossible, and the small ones are the ones that matter).
P_VALUE_COLUMNS = frozenset({"p_raw", "p_value"})


def _number(value: float, scientific: bool = False) -> str:
    if scientific or (value != 0 and abs(value) < 5e-4):
        return f"{value:.2e}" if scientific else f"{value:.1e}"
    return f"{value:.3f}"


def _cell(value: Any, column: str = "") -> str:
    """The table text of one value; p-values and tiny numbers in scientific notation."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return _number(value, column in P_VALUE_COLUMNS)
    if isinstance(value, (list, tuple)):
        if len(value) == 2 and all(isinstance(v, float) for v in value):
            return f"{_number(value[0])}-{_number(value[1])}"
        return ", ".join(_cell(v) for v in value)
    return "" if value is None else str(value)


def _wraps(values: Sequence[Any]) -> bool:
    """A column of names of several words or of lists may wrap (at its spaces);
    numbers, flags, labels and other one-word values never do."""
    return any(
        (isinstance(v, str) and len(v.split()) > 1)
        or (isinstance(v, (list, tuple)) and len(v) > 1 and not _is_interval(v))
        for v in values
    )


def _is_interval(value: Any) -> bool:
    return (
        isinstance(value, (list, tuple))
        and len(value) == 2
        and all(isinstance(v, float) for v in value)
    )


def _table_width(widths: Sequence[int]) -> int:
    """Width of a rich table with the default box: a border and one space each
    side of every cell."""
    return sum(widths) + 3 * len(widths) + 1


def _fit(
    cols: list[str], texts: Mapping[str, list[str]], width: int, drop: Sequence[str]
) -> tuple[list[str], dict[str, str], list[str]]:
    """The columns to show, their headers and the dropped ones, so that the
    table fits *width*: first headers split at underscores, then the columns
    of *drop* left out in order (the least useful first)."""
    headers = {c: c for c in cols}

    def natural() -> int:
        return _table_width(
            [max([*map(len, headers[c].split("\n")), *map(len, texts[c])], default=0) for c in cols]
        )

    if natural() <= width:
        return cols, headers, []
    headers = {c: c.replace("_", "\n") for c in cols}
    dropped: list[str] = []
    for col in drop:
        if natural() <= width:
            break
        if col in cols:
            cols = [c for c in cols if c != col]
            dropped.append(col)
    return cols, headers, dropped


def emit_rows(
    rows: Sequence[Mapping[str, Any]],
    columns: Iterable[str],
    fmt: OutputFormat,
    *,
    title: str | None = None,
    styles: Mapping[str, Mapping[str, str]] | None = None,
    drop: Sequence[str] = (),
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
    drop
        Columns the table may leave out, least useful first, when it is wider
        than the terminal (after its headers are split at underscores); what
        still does not fit wraps its names, never its numbers. A caption names
        the columns left out (``--format csv`` or ``json`` has them all).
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
    # A terminal's width (or COLUMNS) is what the table must fit; piped output
    # is not cut at 80 columns: a table is data there too.
    console = Console(file=sys.stdout)
    if not console.is_terminal:
        console = Console(file=sys.stdout, width=200)
    texts = {col: [_cell(row[col], col) for row in rows] for col in cols}
    shown, headers, dropped = _fit(cols, texts, console.width, drop)
    caption = f"not shown at this width: {', '.join(dropped)}" if dropped else None
    table = Table(
        title=title,
        title_justify="left",
        header_style="bold cyan",
        caption=caption,
        caption_justify="left",
    )
    for col in shown:
        wraps = _wraps([row[col] for row in rows])
        table.add_column(headers[col], no_wrap=not wraps, overflow="fold")
    merged = {**DEFAULT_STYLES, **(styles or {})}
    for index in range(len(rows)):
        cells = []
        for col in shown:
            text = texts[col][index]
            style = merged.get(col, {}).get(text)
            # Names may hold brackets: escape them so rich prints them as text.
            cells.append(f"[{style}]{escape(text)}[/]" if style else escape(text))
        table.add_row(*cells)
    console.print(table)


def add_dataset_inputs(parser: argparse.ArgumentParser) -> None:
    """The ``INPUT...`` and ``--dataset`` arguments of commands that read any dataset."""
    # Imported here: the commands that read no dataset do not load its readers.
    from semkg.datasets import DatasetKind

    parser.add_argument(
        "inputs",
        nargs="+",
        metavar="INPUT",
        help="episodes tables (or folders of them), EPIC segments, ALFRED subgoals, "
        "traj_data.json files or a folder holding them",
    )
    parser.add_argument(
        "--dataset",
        choices=[k.value for k in DatasetKind],
        default="auto",
        help="input kind (default: detected from each file)",
    )
