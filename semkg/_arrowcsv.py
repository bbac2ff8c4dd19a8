"""Splitting a large unquoted CSV body with pyarrow's CSV reader, when installed.

:func:`semkg._columns.split_csv` hands a large body here when its
text holds no quote (so no value can span lines or hide a comma) and line
ends are ``\n`` only. When every line is a record of the header's width
and no value is over the length limit, pyarrow's reader with quoting and
escapes switched off and every column read as text gives the same values as
splitting at commas, several times faster; they are then stripped and coded
as the core path does. Without pyarrow, or when the body holds anything
else (a blank or malformed line, a long value), the core path reads it and
names the fault as the row reader does.
"""

from __future__ import annotations

from collections.abc import Collection
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from semkg._columns import Coded

__all__ = ["MIN_ROWS", "split_with_arrow"]

IntArray = NDArray[np.int64]

#: Bodies of fewer lines are split by the core path (importing pyarrow costs
#: more than it saves on them).
MIN_ROWS = 200_000

#: Largest count a table may hold (:data:`semkg.tables.MAX_COUNT`).
_MAX_COUNT = 2**53


def split_with_arrow(
    header: list[str], body: str, rows: int, max_field: int, numeric: Collection[str]
) -> list[Coded | IntArray] | None:
    """The columns of *body*, or ``None`` unless pyarrow is installed and
    reads *rows* records of ``len(header)`` values, none over *max_field*
    characters (a blank line, a record of another width or a long value is
    left to the core path, which names it as the row reader does)."""
    try:
        import pyarrow as pa
        import pyarrow.compute as pc
        import pyarrow.csv as pcsv
    except ImportError:
        return None
    names = [f"c{i}" for i in range(len(header))]  # the header may repeat a name
    try:
        table = pcsv.read_csv(
            pa.BufferReader(body.encode("utf-8")),
            read_options=pcsv.ReadOptions(column_names=names, autogenerate_column_names=False),
            parse_options=pcsv.ParseOptions(
                delimiter=",",
                quote_char=False,
                double_quote=False,
                escape_char=False,
                newlines_in_values=False,
                ignore_empty_lines=False,
            ),
            convert_options=pcsv.ConvertOptions(
                column_types={name: pa.string() for name in names},
                strings_can_be_null=False,
                quoted_strings_can_be_null=False,
                null_values=[],
            ),
        )
    except (pa.ArrowException, OSError):
        return None
    if table.num_rows != rows or table.num_columns != len(header):
        return None
    columns: list[Coded | IntArray] = []
    for name, key in zip(header, names, strict=True):
        array = table.column(key).combine_chunks()
        if len(array) and pc.max(pc.utf8_length(array)).as_py() > max_field:
            return None
        counts = _plain_counts(pa, pc, array) if name in numeric else None
        columns.append(_coded(pa, pc, array) if counts is None else counts)
    return columns


def _plain_counts(pa: Any, pc: Any, array: Any) -> IntArray | None:
    """The column as counts when each value is 1 to 16 ASCII digits, at most 2^53."""
    if len(array) == 0:
        return np.zeros(0, np.int64)
    if not pc.all(pc.match_substring_regex(array, "^[0-9]{1,16}$")).as_py():
        return None
    numbers = np.asarray(pc.cast(array, pa.int64()).to_numpy(zero_copy_only=False), np.int64)
    return numbers if int(numbers.max()) <= _MAX_COUNT else None


def _coded(pa: Any, pc: Any, array: Any) -> Coded:
    """The column as stripped distinct values and codes, as :mod:`semkg._parquet` codes it."""
    from semkg._parquet import _Column

    column = _Column(Path(), pa.table({"c": array}), "c")
    return Coded(column.values, column.codes)
