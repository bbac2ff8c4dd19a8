"""Episodes and count tables in Parquet files (the ``parquet`` extra, pyarrow).

A Parquet table has the columns of the CSV table (:mod:`semkg.tables`) and
is checked by the same rules with the same messages; a row is named by its
position, the first data row being 1 (the schema stands for the header,
row "1" of the column errors). Columns may hold strings, integers or
booleans (flags), or dictionary-encoded strings; a null is an empty value.

Episodes tables are checked and counted column-wise: every rule is tested
on the distinct values of a column, or with one vectorised pass over the
rows, so a file of millions of rows is read at the speed of pyarrow; when a
rule is broken, the earliest offending row is named, as the row-by-row CSV
reader would. Count tables are handed over as coded columns
(:func:`parquet_column_table`) and checked as CSV ones are
(:mod:`semkg._counts`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from semkg._columns import Coded, ColumnTable
from semkg._extras import raise_missing
from semkg._provenance import file_record
from semkg.episodes import UNMEASURED_COLUMN, EpisodeSet
from semkg.errors import EpisodeFormatError

__all__ = [
    "PARQUET_MAGIC",
    "is_parquet",
    "parquet_column_table",
    "parquet_columns",
    "read_parquet",
    "read_parquet_episodes",
]

#: The four bytes a Parquet file starts (and ends) with.
PARQUET_MAGIC = b"PAR1"

IntArray = NDArray[np.int64]

#: A check of one value: ``(file, line, column, value)``; raises EpisodeFormatError.
Rule = Callable[[Path, int, str, str], object]


def is_parquet(data: bytes) -> bool:
    """True when *data* is framed as a Parquet file."""
    return len(data) >= 8 and data[:4] == PARQUET_MAGIC and data[-4:] == PARQUET_MAGIC


def _pyarrow(file: Path) -> Any:
    try:
        import pyarrow as pa
        import pyarrow.compute  # noqa: F401  (loads the compute kernels)
        import pyarrow.parquet  # noqa: F401
    except ImportError as err:
        raise_missing(err, f"{file}: reading Parquet", "parquet")
    return pa


def _table(file: Path, data: bytes) -> Any:
    pa = _pyarrow(file)
    try:
        parquet = pa.parquet.ParquetFile(pa.BufferReader(data))
        _refuse_repeated(file, [str(name) for name in parquet.schema_arrow.names])
        return parquet.read()
    except (pa.ArrowException, OSError) as err:
        reason = str(err).splitlines()[0][:120] if str(err) else type(err).__name__
        raise EpisodeFormatError(f"{file}: not a readable Parquet file ({reason})") from None


class _Column:
    """One column as first-appearance codes into its distinct stripped values."""

    def __init__(self, file: Path, table: Any, name: str) -> None:
        pa = _pyarrow(file)
        pc = pa.compute
        array = table.column(name).combine_chunks()
        if pa.types.is_dictionary(array.type):
            array = array.dictionary_decode()
        kind = array.type
        if pa.types.is_nested(kind) or not (
            pa.types.is_string(kind)
            or pa.types.is_large_string(kind)
            or pa.types.is_integer(kind)
            or pa.types.is_boolean(kind)
            or pa.types.is_floating(kind)
            or pa.types.is_null(kind)
        ):
            raise EpisodeFormatError(
                f"{file}:1: column {name!r} must hold strings, numbers or booleans, found {kind}"
            )
        if not (pa.types.is_string(kind) or pa.types.is_large_string(kind)):
            array = pc.cast(array, pa.string())
        array = pc.fill_null(array, "")
        encoded = pc.dictionary_encode(array)
        raw = encoded.dictionary.to_pylist()
        codes = encoded.indices.to_numpy(zero_copy_only=False).astype(np.int64)
        # Values are stripped as the CSV reader strips them; two raw values
        # that strip alike become one (first appearance order is kept).
        stripped: dict[str, int] = {}
        remap = np.empty(len(raw), np.int64)
        for i, value in enumerate(raw):
            remap[i] = stripped.setdefault(value.strip(), len(stripped))
        self.values: list[str] = list(stripped)
        self.codes: IntArray = remap[codes] if len(raw) else codes

    def first_row(self, bad: list[int]) -> int | None:
        """The 0-based first row holding one of the *bad* value codes."""
        if not bad:
            return None
        hits = np.flatnonzero(np.isin(self.codes, np.asarray(bad, np.int64)))
        return int(hits[0]) if hits.size else None


def _columns(file: Path, table: Any) -> list[str]:
    return [str(name) for name in table.column_names]


def _refuse_repeated(file: Path, header: list[str]) -> None:
    """Parquet allows a column name twice; a table does not (as in a CSV header)."""
    seen: set[str] = set()
    for name in header:
        if name in seen:
            raise EpisodeFormatError(f"{file}:1: column {name!r} appears twice")
        seen.add(name)


def parquet_columns(file: Path, data: bytes) -> list[str]:
    """The column names of a Parquet table, from its footer alone."""
    pa = _pyarrow(file)
    try:
        schema = pa.parquet.read_schema(pa.BufferReader(data))
    except (pa.ArrowException, OSError) as err:
        reason = str(err).splitlines()[0][:120] if str(err) else type(err).__name__
        raise EpisodeFormatError(f"{file}: not a readable Parquet file ({reason})") from None
    return [str(name) for name in schema.names]


def read_parquet(file: Path, data: bytes) -> tuple[list[str], Iterator[tuple[int, dict[str, str]]]]:
    """The header and ``(row, values)`` pairs of a Parquet table, values as
    stripped strings (booleans ``"true"``/``"false"``): the shape
    :func:`semkg.tables.read_rows` gives the row-by-row readers."""
    table = _table(file, data)
    header = _columns(file, table)
    columns = {name: _Column(file, table, name) for name in header}

    def rows() -> Iterator[tuple[int, dict[str, str]]]:
        for r in range(table.num_rows):
            yield r + 1, {h: columns[h].values[int(columns[h].codes[r])] for h in header}

    return header, rows()


def parquet_column_table(file: Path, data: bytes) -> ColumnTable:
    """A Parquet table as coded columns (:mod:`semkg._columns`), rows named by
    position: what :func:`semkg.tables.load_pair_counts` checks."""
    table = _table(file, data)
    header = _columns(file, table)
    columns = {name: _Column(file, table, name) for name in header}
    return ColumnTable(
        header,
        {name: Coded(column.values, column.codes) for name, column in columns.items()},
        np.arange(1, table.num_rows + 1, dtype=np.int64),
    )


def read_parquet_episodes(file: Path, data: bytes) -> EpisodeSet:
    """A Parquet episodes table as an :class:`EpisodeSet`, checked as
    :func:`semkg.tables.load_episodes` checks CSV (same rules, same messages)."""
    from semkg import tables as t

    table = _table(file, data)
    header = _columns(file, table)
    if t._table_kind(file, header) != "episodes":
        raise EpisodeFormatError(f"{file}:1: this is a counts table, not an episodes table")
    typed = t.INVOLVEMENT_TYPE in header
    required = (
        (*t.EPISODE_KEY_COLUMNS, t.INVOLVEMENT_TYPE)
        if typed
        else (*t.EPISODE_KEY_COLUMNS, *t.EPISODE_FLAG_COLUMNS)
    )
    t._check_columns(file, header, required, t.EPISODE_OPTIONAL_COLUMNS)
    n_rows = table.num_rows
    if n_rows == 0:
        raise EpisodeFormatError(f"{file}: the table has a header but no rows")
    col = {name: _Column(file, table, name) for name in header}
    empty = _Empty(n_rows)
    participant = col.get("participant", empty)
    scene = col.get("scene", empty)
    # Each broken rule gives (row, rank, error); the earliest row wins, then
    # the rule the CSV reader checks first within a row.
    found: list[tuple[int, int, EpisodeFormatError]] = []

    def check(rank: int, name: str, column: _Column, test: Rule) -> None:
        bad = []
        for code, value in enumerate(column.values):
            try:
                test(file, 1, name, value)
            except EpisodeFormatError:
                bad.append(code)
        row = column.first_row(bad)
        if row is not None:
            try:
                test(file, row + 1, name, column.values[int(column.codes[row])])
            except EpisodeFormatError as err:
                found.append((row, rank, err))

    for name, column in col.items():
        long = [c for c, v in enumerate(column.values) if len(v) > t.MAX_FIELD]
        row = column.first_row(long)
        if row is not None:
            found.append((row, -1, _too_long(file, row, name, column)))
    for rank, name in enumerate(t.EPISODE_KEY_COLUMNS):
        check(rank, name, col[name], t._name)
    for rank, name, column in ((3, "participant", participant), (4, "scene", scene)):
        check(rank, name, column, _optional_name)
    flags = np.zeros((n_rows, 3), bool)
    if typed:
        codes = col[t.INVOLVEMENT_TYPE]
        check(5, t.INVOLVEMENT_TYPE, codes, _involvement_type)
        for c in range(3):
            lookup = np.array([len(v) == 3 and v[c] == "1" for v in codes.values], bool)
            flags[:, c] = lookup[codes.codes]
    else:
        for c, name in enumerate(t.EPISODE_FLAG_COLUMNS):
            column = col[name]
            check(5 + c, name, column, t._flag)
            lookup = np.array([v.lower() in t._TRUE for v in column.values], bool)
            flags[:, c] = lookup[column.codes]
    unmeasured = _unmeasured(file, col.get(UNMEASURED_COLUMN), flags, found)

    episode, action, obj = col["episode"], col["action"], col["object"]
    n_episodes, n_objects = len(episode.values), len(obj.values)
    first = _first_rows(episode.codes, n_episodes)
    owner = first[episode.codes]
    for rank, name, column in (
        (9, "action", action),
        (10, "participant", participant),
        (11, "scene", scene),
    ):
        clash = np.flatnonzero(column.codes != column.codes[owner])
        if clash.size:
            row = int(clash[0])
            old = column.values[int(column.codes[owner[row]])]
            new = column.values[int(column.codes[row])]
            found.append(
                (
                    row,
                    rank,
                    EpisodeFormatError(
                        f"{file}:{row + 1}: episode {episode.values[int(episode.codes[row])]!r} "
                        f"has {name} {new!r} here but {old!r} on row {int(owner[row]) + 1}"
                    ),
                )
            )
    cells = episode.codes * n_objects + obj.codes
    present = np.zeros(n_episodes * n_objects, bool)
    present[cells] = True
    if int(present.sum()) != n_rows:
        row = _first_repeat(cells)
        found.append(
            (
                row,
                12,
                EpisodeFormatError(
                    f"{file}:{row + 1}: duplicate row for episode "
                    f"{episode.values[int(episode.codes[row])]!r} and object "
                    f"{obj.values[int(obj.codes[row])]!r}"
                ),
            )
        )
    if found:
        raise min(found, key=lambda item: (item[0], item[1]))[2]

    flag_array = np.zeros((n_episodes * n_objects, 3), bool)
    flag_array[cells] = flags
    # Codes number names in order of first appearance: the CSV reader's order.
    return EpisodeSet(
        episode_ids=tuple(episode.values),
        actions=tuple(action.values),
        objects=tuple(obj.values),
        action_index=action.codes[first].astype(np.intp),
        participants=tuple(participant.values[int(c)] for c in participant.codes[first]),
        scenes=tuple(scene.values[int(c)] for c in scene.codes[first]),
        present=present.reshape(n_episodes, n_objects),
        flags=flag_array.reshape(n_episodes, n_objects, 3),
        sources=(file_record(file.name, data),),
        unmeasured=tuple(c for c in t.EPISODE_FLAG_COLUMNS if c in unmeasured),
    )


class _Empty(_Column):
    """An absent optional column: every row empty."""

    def __init__(self, n_rows: int) -> None:
        self.values = [""]
        self.codes = np.zeros(n_rows, np.int64)


def _too_long(file: Path, row: int, name: str, column: _Column) -> EpisodeFormatError:
    from semkg.tables import MAX_FIELD

    size = len(column.values[int(column.codes[row])])
    return EpisodeFormatError(
        f"{file}:{row + 1}: column {name!r} holds a value of {size:,} characters "
        f"(at most {MAX_FIELD:,})"
    )


def _optional_name(file: Path, line: int, column: str, value: str) -> object:
    from semkg.tables import _name

    return _name(file, line, column, value) if value else value


def _involvement_type(file: Path, line: int, column: str, code: str) -> None:
    if len(code) != 3 or any(ch not in "01" for ch in code):
        raise EpisodeFormatError(
            f"{file}:{line}: column 'involvement_type' must be three digits 0/1 "
            f"(in hand, moved, state changed), found {code!r}"
        )


def _unmeasured(
    file: Path,
    column: _Column | None,
    flags: NDArray[np.bool_],
    found: list[tuple[int, int, EpisodeFormatError]],
) -> set[str]:
    """The criteria the ``unmeasured`` column names; its broken rules go to *found*."""
    from semkg.tables import _unmeasured as check_cell

    if column is None:
        return set()
    named: set[str] = set()
    rows_by_value = np.argsort(column.codes, kind="stable")
    starts = np.searchsorted(column.codes[rows_by_value], np.arange(len(column.values) + 1))
    for code, text in enumerate(column.values):
        if not text.strip():
            continue
        rows = rows_by_value[starts[code] : starts[code + 1]]
        try:
            names = check_cell(file, 1, text, (False, False, False))
        except EpisodeFormatError:
            row = int(rows.min())
            found.append((row, 8, _error_of(check_cell, file, row, text, flags[row])))
            continue
        named.update(names)
        criteria = [("in_hand", "moved", "state_changed").index(n) for n in names]
        conflict = np.flatnonzero(flags[rows][:, criteria].any(axis=1))
        if conflict.size:
            row = int(rows[conflict].min())
            found.append((row, 8, _error_of(check_cell, file, row, text, flags[row])))
    return named


def _error_of(
    check_cell: Callable[..., object],
    file: Path,
    row: int,
    text: str,
    flags: NDArray[np.bool_],
) -> EpisodeFormatError:
    try:
        check_cell(file, row + 1, text, (bool(flags[0]), bool(flags[1]), bool(flags[2])))
    except EpisodeFormatError as err:
        return err
    raise AssertionError("the unmeasured cell was expected to be refused")  # pragma: no cover


def _first_rows(codes: IntArray, n_values: int) -> IntArray:
    """The first row of each code, for codes numbered in order of first appearance."""
    if codes.size == 0:
        return np.zeros(0, np.int64)
    running = np.maximum.accumulate(codes)
    new = np.flatnonzero(np.concatenate([[True], codes[1:] > running[:-1]]))
    if new.size == n_values and np.array_equal(codes[new], np.arange(n_values)):
        return new.astype(np.int64)
    # Not in first-appearance order (a remapped column): the general way.
    first = np.full(n_values, codes.size, np.int64)
    np.minimum.at(first, codes, np.arange(codes.size, dtype=np.int64))
    return first


def _first_repeat(cells: IntArray) -> int:
    """The earliest row whose cell an earlier row already had."""
    order = np.argsort(cells, kind="stable")
    ordered = cells[order]
    repeat = np.flatnonzero(ordered[1:] == ordered[:-1]) + 1
    return int(order[repeat].min())
