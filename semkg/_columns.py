"""Tables read column by column: each column as codes into its distinct values.

The row readers of :mod:`semkg.tables` hand every record to Python as a
dict, which costs microseconds a row. A count table of ten million rows is
read here instead as columns: a CSV file without quotes is split with a few
``str.split`` calls over the whole text, and each column becomes a
:class:`Coded` column (its distinct stripped values in order of first
appearance, and one ``int64`` code per row), so the checks of a column run
once per distinct value and the rest are array operations.

A file with quotes, a line longer than :data:`~semkg.tables.MAX_FIELD`
or JSON Lines goes through the row reader (the one authority on quoting,
records spanning lines and their errors), and its rows are then coded the
same way: whatever the path, the values, the line numbers and the first
error are those of the row reader.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator, Sequence
from dataclasses import dataclass
from itertools import repeat

import numpy as np
from numpy.typing import NDArray

from semkg.errors import EpisodeFormatError

__all__ = ["Coded", "ColumnTable", "code_values", "collect_rows", "plain_counts", "split_csv"]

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
        One :class:`Coded` column per name of *header*, or for a count
        column whose every value is a count as written (1 to 16 ASCII
        digits, at most :data:`~semkg.tables.MAX_COUNT`) the ``(R,)`` counts.
    lines
        ``(R,)`` the line each row starts on (for Parquet its position, from 1).
    pending
        The error that stopped the reading after these rows (a malformed
        record), raised once the rows before it are checked; or ``None``.
    """

    header: list[str]
    columns: dict[str, Coded | IntArray]
    lines: IntArray
    pending: EpisodeFormatError | None = None

    def __len__(self) -> int:
        return int(self.lines.size)


class Coder:
    """Codes for the values of one column, read a chunk of rows at a time.

    A value is coded by its stripped text (two that strip alike share a
    code), numbered in order of first appearance over all chunks; each
    distinct raw value is stripped once, when first seen.
    """

    def __init__(self, *, strip: bool = True) -> None:
        self.strip = strip
        self._raw: dict[str, int] = {}
        self._values: dict[str, int] = {}

    def codes(self, values: Sequence[str]) -> IntArray:
        """The codes of *values* (a chunk's rows, in order)."""
        raw = self._raw
        new = [value for value in dict.fromkeys(values) if value not in raw]
        known = self._values
        for value in new:
            raw[value] = known.setdefault(value.strip() if self.strip else value, len(known))
        return np.fromiter(map(raw.__getitem__, values), np.int64, len(values))

    @property
    def values(self) -> list[str]:
        """The distinct (stripped) values, in order of first appearance."""
        return list(self._values)


def code_values(values: Sequence[str], *, strip: bool = False) -> Coded:
    """*values* as a :class:`Coded` column; with *strip* the values are
    stripped first (two that strip alike become one)."""
    coder = Coder(strip=strip)
    codes = coder.codes(values)
    return Coded(coder.values, codes)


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


def split_csv(
    file: str, text: str, max_field: int, numeric: Collection[str] = ()
) -> ColumnTable | None:
    """A CSV text as columns, or ``None`` when it needs the csv module.

    The text is split here when no value can be quoted (no ``"`` in it) and
    no value is longer than *max_field* characters (the core path declines
    a longer line, pyarrow a longer value): then a record is a line
    (lines end at ``\\n``, ``\\r\\n`` or ``\\r``, as the csv module has them)
    and its values are what lies between its commas, so splitting the
    whole text at once gives exactly what the csv module reads record by
    record. The header is the first record with a non-blank value, blank
    records are skipped, and a record of the wrong length is the pending
    error, as in :func:`semkg.tables.read_rows`. The columns named in
    *numeric* are returned as counts when all their values are plain counts.

    Raises
    ------
    EpisodeFormatError
        When the text holds no non-blank record.
    """
    if '"' in text:
        return None
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    start, offset = 0, 0  # the header's line (from 0) and where it begins
    while True:
        stop = text.find("\n", offset)
        line = text[offset:] if stop < 0 else text[offset:stop]
        if not _blank(line):
            break
        if stop < 0:
            raise EpisodeFormatError(f"{file}: the file is empty")
        start, offset = start + 1, stop + 1
    header = [h.strip() for h in line.split(",")]
    body = "" if stop < 0 else text[stop + 1 :]
    records = body.count("\n") + (0 if body.endswith("\n") or not body else 1)
    arrow = _arrow_columns(header, body, records, max_field, numeric)
    if arrow is not None:
        columns, lines_of, pending = arrow, np.arange(records) + start + 2, None
    else:
        split = _split_body(file, header, body, start, max_field, numeric)
        if split is None:
            return None
        columns, lines_of, pending = split
    return _without_blank_rows(header, columns, lines_of, pending)


def _arrow_columns(
    header: list[str], body: str, records: int, max_field: int, numeric: Collection[str]
) -> list[Coded | IntArray] | None:
    """The columns of a large *body* of *records* lines, each a record, split
    by pyarrow when installed (:mod:`semkg._arrowcsv`); else ``None``."""
    from semkg._arrowcsv import MIN_ROWS, split_with_arrow

    if records < MIN_ROWS:
        return None
    return split_with_arrow(header, body, records, max_field, numeric)


#: Characters of CSV text split at a time by the core path (about half a
#: million lines of a count table): the strings of one chunk are dropped
#: before the next is split, so memory follows the coded columns, not the text.
CHUNK_CHARACTERS = 1 << 24


def _split_body(
    file: str, header: list[str], body: str, start: int, max_field: int, numeric: Collection[str]
) -> tuple[list[Coded | IntArray], IntArray, EpisodeFormatError | None] | None:
    """The records of *body* split at commas, their lines and the pending
    error; ``None`` when a line is too long for this (the csv module decides)."""
    width = len(header)
    coders = [Coder() for _ in header]
    # Per column, each chunk's plain counts (numbers) or codes (coded).
    parts: list[list[tuple[bool, IntArray]]] = [[] for _ in header]
    lines: list[IntArray] = []
    pending: EpisodeFormatError | None = None
    first, line = 0, start + 2  # where the chunk begins, and its first line's number
    while pending is None and first <= len(body):
        stop = body.find("\n", first + CHUNK_CHARACTERS)
        stop = len(body) if stop < 0 else stop
        data = body[first:stop].split("\n")
        first = stop + 1
        if max(map(len, data)) > max_field:
            return None
        commas = np.fromiter(map(str.count, data, repeat(",")), np.int64, len(data))
        fits = commas == width - 1
        end = len(data)
        for index in np.flatnonzero(~fits).tolist():
            if _blank(data[index]):
                continue
            found = int(commas[index]) + 1
            pending = EpisodeFormatError(
                f"{file}:{line + index}: expected {width} values, found {found}"
            )
            end = index
            break
        rows = np.flatnonzero(fits[:end])
        kept = [data[i] for i in rows.tolist()] if rows.size != len(data) else data
        del data
        values = ",".join(kept).split(",") if kept else []
        del kept
        for c, name in enumerate(header):
            column = values[c::width]
            counts = plain_counts(column) if name in numeric else None
            parts[c].append((False, coders[c].codes(column)) if counts is None else (True, counts))
        lines.append(rows + line)
        line += int(commas.size)
    columns = [_joined(part, coder) for part, coder in zip(parts, coders, strict=True)]
    return columns, np.concatenate(lines), pending


def _joined(chunks: list[tuple[bool, IntArray]], coder: Coder) -> Coded | IntArray:
    """One column of consecutive chunks: counts if every chunk is, else coded."""
    if all(numbers for numbers, _ in chunks):
        return np.concatenate([array for _, array in chunks])
    codes = []
    for numbers, array in chunks:
        if numbers:
            # Plain counts are written as their numbers are: str() gives the text
            # back (these codes are numbered in order of value, not appearance,
            # which no rule on counts depends on).
            distinct, inverse = np.unique(array, return_inverse=True)
            array = coder.codes([str(v) for v in distinct.tolist()])[inverse.ravel()]
        codes.append(array)
    return Coded(coder.values, np.concatenate(codes))


def _without_blank_rows(
    header: list[str],
    columns: list[Coded | IntArray],
    lines_of: IntArray,
    pending: EpisodeFormatError | None,
) -> ColumnTable:
    """The table less its records of commas and blanks only, which the row
    reader skips: every value of them is the empty string (so there are
    none when a column is counts)."""
    blank = np.ones(lines_of.size, bool)
    for column in columns:
        if not isinstance(column, Coded):
            blank[:] = False
            break
        empty = column.values.index("") if "" in column.values else -1
        blank &= column.codes == empty
        if not blank.any():
            break
    if blank.any():
        keep = ~blank
        columns = [
            column.select(keep) if isinstance(column, Coded) else column[keep] for column in columns
        ]
        lines_of = lines_of[keep]
    return ColumnTable(
        header,
        dict(zip(header, columns, strict=True)),
        lines_of.astype(np.int64),
        pending,
    )


#: Largest count a table may hold (:data:`semkg.tables.MAX_COUNT`).
_MAX_COUNT = 2**53
_DIGITS_AND_BREAKS = b"0123456789\n"
_POWERS = 10 ** np.arange(17, dtype=np.int64)


def plain_counts(values: Sequence[str]) -> IntArray | None:
    """*values* as counts when each is 1 to 16 ASCII digits and at most 2^53
    (what :func:`semkg.tables.load_counts` accepts unchanged), else ``None``.

    One pass over the joined text instead of a check per value: the text
    must hold digits and line breaks only, no empty value, and then NumPy
    parses it at once.
    """
    if not values:
        return np.zeros(0, np.int64)
    text = "\n".join(values)
    if (
        not text.isascii()
        or text.encode("ascii").translate(None, _DIGITS_AND_BREAKS)
        or "\n\n" in text
        or text.startswith("\n")
        or text.endswith("\n")
    ):
        return None
    numbers = np.fromstring(text, dtype=np.int64, sep="\n")
    if numbers.size != len(values) or int(numbers.max()) > _MAX_COUNT:
        return None
    # Each value is as long as its number's digits only without leading
    # zeros; then none is over 16 digits either (2^53 has 16).
    digits = np.maximum(np.searchsorted(_POWERS, numbers, side="right"), 1)
    if int(digits.sum()) + len(values) - 1 != len(text):
        return None
    return numbers


def _blank(line: str) -> bool:
    """True when every value of the record *line* is blank."""
    return not line.replace(",", "").strip()
