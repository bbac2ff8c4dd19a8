"""Tables read column by column: each column as codes into its distinct values.

The row readers of :mod:`semkg.tables` hand every record to Python as a
dict, which costs microseconds a row. A count table of ten million rows is
read here instead as columns: a CSV file without quotes is split with a few
``str.split`` calls over the whole text, and each column becomes a
:class:`Coded` column (its distinct stripped values in order of first
appearance, and one ``int64`` code per row), so the checks of a column run
once per distinct value and the rest are array operations.

A file with quotes, a value longer than :data:`~semkg.tables.MAX_FIELD`
or JSON Lines goes through the row reader (the one authority on quoting,
records spanning lines and their errors), and its rows are then coded the
same way: whatever the path, the values, the line numbers and the first
error are those of the row reader.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from itertools import repeat

import numpy as np
from numpy.typing import NDArray

from semkg.errors import EpisodeFormatError

__all__ = ["Coded", "ColumnTable", "code_values", "collect_rows", "split_csv"]

IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Coded:
    """One column: ``values[codes[r]]`` is row *r*'s stripped value.

    Attributes
    ----------
    values
        The distinct values, in order of first appearance.
    codes
        ``(R,)`` each row's position in *values*.
    """

    values: list[str]
    codes: IntArray

    def select(self, keep: NDArray[np.bool_]) -> Coded:
        """The rows where *keep* is True, values renumbered by first appearance among them."""
        kept = self.codes[keep]
        if kept.size == 0:
            return Coded([], kept)
        used, first = np.unique(kept, return_index=True)
        order = used[np.argsort(first, kind="stable")]
        remap = np.full(len(self.values), -1, np.int64)
        remap[order] = np.arange(order.size, dtype=np.int64)
        return Coded([self.values[int(c)] for c in order], remap[kept])


@dataclass(frozen=True)
class ColumnTable:
    """The rows of a table as coded columns.

    Attributes
    ----------
    header
        The column names, in file order.
    columns
        One :class:`Coded` column per name of *header*.
    lines
        ``(R,)`` the line each row starts on (for Parquet its position, from 1).
    pending
        The error that stopped the reading after these rows (a malformed
        record), raised once the rows before it are checked; or ``None``.
    """

    header: list[str]
    columns: dict[str, Coded]
    lines: IntArray
    pending: EpisodeFormatError | None = None

    def __len__(self) -> int:
        return int(self.lines.size)


def code_values(values: Sequence[str], *, strip: bool = False) -> Coded:
    """*values* as a :class:`Coded` column; with *strip* the values are
    stripped first (the distinct ones only: two that strip alike become one)."""
    distinct = dict.fromkeys(values)
    position = dict(zip(distinct, range(len(distinct)), strict=True))
    codes = np.fromiter(map(position.__getitem__, values), np.int64, len(values))
    if not strip:
        return Coded(list(distinct), codes)
    stripped: dict[str, int] = {}
    remap = np.fromiter(
        (stripped.setdefault(value.strip(), len(stripped)) for value in distinct),
        np.int64,
        len(distinct),
    )
    if len(stripped) == len(distinct):  # stripping merged nothing: codes stay
        return Coded(list(stripped), codes)
    return Coded(list(stripped), remap[codes])


def collect_rows(header: list[str], rows: Iterator[tuple[int, dict[str, str]]]) -> ColumnTable:
    """The rows of a row reader as columns; an error the reader raises becomes *pending*."""
    values: list[list[str]] = [[] for _ in header]
    lines: list[int] = []
    pending: EpisodeFormatError | None = None
    try:
        for line_no, row in rows:
            lines.append(line_no)
            for column, name in zip(values, header, strict=True):
                column.append(row[name])
    except EpisodeFormatError as err:
        pending = err
    return ColumnTable(
        header,
        {name: code_values(column) for name, column in zip(header, values, strict=True)},
        np.asarray(lines, np.int64),
        pending,
    )


def split_csv(file: str, text: str, max_field: int) -> ColumnTable | None:
    """A CSV text as columns, or ``None`` when it needs the csv module.

    The text is split here when no value can be quoted (no ``"`` in it) and
    no line is longer than *max_field* characters: then a record is a line
    (lines end at ``\\n``, ``\\r\\n`` or ``\\r``, as the csv module has them)
    and its values are what lies between its commas, so splitting the
    whole text at once gives exactly what the csv module reads record by
    record. The header is the first record with a non-blank value, blank
    records are skipped, and a record of the wrong length is the pending
    error, as in :func:`semkg.tables.read_rows`.

    Raises
    ------
    EpisodeFormatError
        When the text holds no non-blank record.
    """
    if '"' in text:
        return None
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    lines = text.split("\n")
    if max(map(len, lines)) > max_field:
        return None
    start = 0
    while start < len(lines) and _blank(lines[start]):
        start += 1
    if start == len(lines):
        raise EpisodeFormatError(f"{file}: the file is empty")
    header = [h.strip() for h in lines[start].split(",")]
    width = len(header)
    data = lines[start + 1 :]
    commas = np.fromiter(map(str.count, data, repeat(",")), np.int64, len(data))
    fits = commas == width - 1
    pending: EpisodeFormatError | None = None
    end = len(data)
    for index in np.flatnonzero(~fits).tolist():
        if _blank(data[index]):
            continue
        found = int(commas[index]) + 1
        pending = EpisodeFormatError(
            f"{file}:{start + index + 2}: expected {width} values, found {found}"
        )
        end = index
        break
    rows = np.flatnonzero(fits[:end])
    kept = [data[i] for i in rows.tolist()] if rows.size != len(data) else data
    values = ",".join(kept).split(",") if kept else []
    columns = [code_values(values[c::width], strip=True) for c in range(width)]
    lines_of = rows + start + 2
    # A record of commas and blanks only is skipped, as the row reader skips it:
    # every value of it is the empty string.
    blank = np.ones(rows.size, bool)
    for column in columns:
        empty = column.values.index("") if "" in column.values else -1
        blank &= column.codes == empty
        if not blank.any():
            break
    if blank.any():
        keep = ~blank
        columns = [column.select(keep) for column in columns]
        lines_of = lines_of[keep]
    return ColumnTable(
        header,
        dict(zip(header, columns, strict=True)),
        lines_of.astype(np.int64),
        pending,
    )


def _blank(line: str) -> bool:
    """True when every value of the record *line* is blank."""
    return not line.replace(",", "").strip()
