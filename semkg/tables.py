"""Reading episodes and count tables from CSV, JSON Lines or Parquet files.

The kind of table is told by its header (the keys of the first JSON line):

* **episodes** (long form, thesis Fig. 3.1):
  ``episode,action,object,in_hand,moved,state_changed[,participant,scene]``,
  flags ``0/1/true/false``; a column ``involvement_type`` with the thesis's
  three digits (``"110"`` = in hand, moved, no state change) may replace the
  three flag columns.
* **counts** (thesis Fig. 4.6):
  ``action,object,episodes,in_hand,moved,state_changed[,involved]``.

Bad input is refused with :class:`~semkg.errors.EpisodeFormatError`, whose
one-line message names the file, the line (the header is line 1) and the
value at fault. Parquet files (:mod:`semkg._parquet`, the ``parquet``
extra) have the same columns and rules; their rows are named by position.

Count tables are read column by column as the pairs they list
(:func:`load_pair_counts`, :func:`load_pair_tables`; :mod:`semkg._counts`),
without an ``(A, O)`` array; :func:`load_counts` and :func:`load_tables`
give the dense :class:`~semkg.episodes.CountTable` of the same counts.
"""

from __future__ import annotations

import csv
import glob
import io
import json
import os
import re
import unicodedata
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from semkg._columns import ColumnTable, collect_rows, split_csv
from semkg._counts import check_counts, pool_counts
from semkg._parquet import (
    is_parquet,
    parquet_column_table,
    parquet_columns,
    read_parquet,
    read_parquet_episodes,
)
from semkg._provenance import file_record
from semkg.episodes import CRITERIA, UNMEASURED_COLUMN, CountTable, EpisodeSet
from semkg.errors import EpisodeFormatError
from semkg.pairs import PairCounts

__all__ = [
    "COUNT_COLUMNS",
    "EPISODE_FLAG_COLUMNS",
    "MAX_COUNT",
    "bad_character",
    "decimal_number",
    "expand_inputs",
    "load_counts",
    "load_episodes",
    "load_pair_counts",
    "load_pair_table",
    "load_pair_tables",
    "load_table",
    "load_tables",
    "read_rows",
]

PathLike = str | os.PathLike[str]

EPISODE_KEY_COLUMNS = ("episode", "action", "object")
EPISODE_FLAG_COLUMNS = tuple(c.value for c in CRITERIA)
EPISODE_OPTIONAL_COLUMNS = ("participant", "scene", UNMEASURED_COLUMN)
INVOLVEMENT_TYPE = "involvement_type"
COUNT_COLUMNS = ("action", "object", "episodes", "in_hand", "moved", "state_changed")
COUNT_OPTIONAL_COLUMNS = ("involved",)

_TRUE = {"1", "true"}
_FALSE = {"0", "false"}


def read_rows(path: PathLike) -> tuple[list[str], Iterator[tuple[int, dict[str, str]]]]:
    """The header and the ``(line number, row)`` pairs of a CSV or JSONL file.

    JSON Lines is recognised by a first non-blank character ``{``. Values
    are returned as stripped strings (JSON ``true``/``false`` become
    ``"true"``/``"false"``), so both formats share one validation path.
    Lines end at ``\n``, ``\r\n`` or ``\r`` only: other Unicode line
    breaks (U+2028, NEL, form feed) are characters of a value, which name
    checks then refuse. A row's line number is the line it starts on, also
    after quoted values that span several lines.

    Raises
    ------
    EpisodeFormatError
        For a missing, unreadable or empty file, a malformed CSV record
        (e.g. a value above :data:`MAX_FIELD` characters), or a line that is
        not a flat JSON object.
    """
    header, rows, _ = _read(Path(path))
    return header, rows


def _bytes(file: Path) -> bytes:
    """The content of *file*; a missing or unreadable file is one line naming it."""
    try:
        return file.read_bytes()
    except FileNotFoundError as err:
        raise EpisodeFormatError(f"{file}: no such file") from err
    except IsADirectoryError as err:
        raise EpisodeFormatError(f"{file}: is a directory, not a table") from err
    except OSError as err:
        raise EpisodeFormatError(f"{file}: cannot be read ({err.strerror})") from err


def _read(
    file: Path, data: bytes | None = None
) -> tuple[list[str], Iterator[tuple[int, dict[str, str]]], str]:
    """:func:`read_rows` and the file's provenance record (name and SHA-256)."""
    if data is None:
        data = _bytes(file)
    if is_parquet(data):
        return (*read_parquet(file, data), file_record(file.name, data))
    text = _text(file, data)
    record = file_record(file.name, data)
    if _is_jsonl(text):
        return (*_read_jsonl(file, text), record)
    return (*_read_csv(file, text), record)


def _text(file: Path, data: bytes) -> str:
    """*data* decoded as UTF-8 (a byte order mark dropped); refused when not
    UTF-8 or holding only blanks."""
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise EpisodeFormatError(
            f"{file}:{text_line(data, err.start)}: not UTF-8 text (byte "
            f"{data[err.start]:#04x}); save the table as UTF-8"
        ) from None
    if not text.strip():
        raise EpisodeFormatError(f"{file}: the file is empty")
    return text


def _is_jsonl(text: str) -> bool:
    """JSON Lines is told by a first non-blank character ``{``."""
    return text.lstrip().startswith("{")


def _count_columns(file: Path, data: bytes) -> ColumnTable:
    """The rows of a count table as coded columns (:mod:`semkg._columns`),
    read without a Python step per row where the format allows; the header
    is checked first, as the row reader checks it before any row."""
    if is_parquet(data):
        table = parquet_column_table(file, data)
        _check_count_header(file, table.header)
        return table
    text = _text(file, data)
    jsonl = _is_jsonl(text)
    header, rows = _read_jsonl(file, text) if jsonl else _read_csv(file, text)
    _check_count_header(file, header)
    if jsonl:
        return collect_rows(header, rows)
    split = split_csv(str(file), text, MAX_FIELD, numeric=(*COUNT_COLUMNS[2:], "involved"))
    return split if split is not None else collect_rows(header, rows)


def _check_count_header(file: Path, header: list[str]) -> None:
    if _table_kind(file, header) != "counts":
        raise EpisodeFormatError(f"{file}:1: this is an episodes table, not a counts table")
    _check_columns(file, header, COUNT_COLUMNS, COUNT_OPTIONAL_COLUMNS)


def text_line(data: bytes, offset: int) -> int:
    """The 1-based line of byte *offset* in *data*."""
    return data.count(b"\n", 0, offset) + 1


#: Longest value a table cell may hold (the csv module's default limit).
MAX_FIELD = 131_072


def _read_csv(file: Path, text: str) -> tuple[list[str], Iterator[tuple[int, dict[str, str]]]]:
    # newline="" keeps the csv module in charge of line ends, so quoted
    # values may span lines and only \n, \r\n and \r end a record.
    reader = csv.reader(io.StringIO(text, newline=""))
    last = 0

    def record() -> tuple[int, list[str]] | None:
        nonlocal last
        start = last + 1
        try:
            values = next(reader)
        except StopIteration:
            return None
        except csv.Error as err:
            raise EpisodeFormatError(
                f"{file}:{reader.line_num}: not a valid CSV record ({err})"
            ) from None
        last = reader.line_num
        return start, values

    first = record()
    while first is not None and not any(v.strip() for v in first[1]):
        first = record()
    if first is None:
        raise EpisodeFormatError(f"{file}: the file is empty")
    header = [h.strip() for h in first[1]]

    def rows() -> Iterator[tuple[int, dict[str, str]]]:
        while (item := record()) is not None:
            line_no, values = item
            if not any(v.strip() for v in values):
                continue
            if len(values) != len(header):
                raise EpisodeFormatError(
                    f"{file}:{line_no}: expected {len(header)} values, found {len(values)}"
                )
            yield line_no, {h: v.strip() for h, v in zip(header, values, strict=False)}

    return header, rows()


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    record: dict[str, Any] = {}
    for key, value in pairs:
        if key in record:
            raise _DuplicateKey(key)
        record[key] = value
    return record


class _DuplicateKey(ValueError):
    """A JSON object names one key twice."""


def _read_jsonl(file: Path, text: str) -> tuple[list[str], Iterator[tuple[int, dict[str, str]]]]:
    # JSON Lines ends lines at \n only: U+2028 and friends are valid inside
    # JSON strings and must not split a record.
    parsed: list[tuple[int, dict[str, Any]]] = []
    for line_no, line in enumerate(text.split("\n"), start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line, object_pairs_hook=_unique_keys)
        except json.JSONDecodeError as err:
            raise EpisodeFormatError(f"{file}:{line_no}: not valid JSON ({err.msg})") from None
        except _DuplicateKey as err:
            raise EpisodeFormatError(f"{file}:{line_no}: key {str(err)!r} appears twice") from None
        except RecursionError:
            raise EpisodeFormatError(f"{file}:{line_no}: JSON nested too deeply") from None
        except ValueError as err:  # e.g. an integer of more than 4,300 digits
            reason = str(err).split(":")[0][:80]
            raise EpisodeFormatError(f"{file}:{line_no}: not acceptable JSON ({reason})") from None
        if not isinstance(record, dict):
            raise EpisodeFormatError(
                f"{file}:{line_no}: expected a JSON object, found {_shown(line)}"
            )
        parsed.append((line_no, record))
    header = list(parsed[0][1])

    def as_text(line_no: int, key: str, value: Any) -> str:
        if isinstance(value, bool):
            return "true" if value else "false"
        if value is None:
            return ""
        if isinstance(value, (dict, list)):
            raise EpisodeFormatError(
                f"{file}:{line_no}: key {key!r} must be a string, number or boolean, "
                f"found {_shown(json.dumps(value))}"
            )
        return str(value).strip()

    def rows() -> Iterator[tuple[int, dict[str, str]]]:
        for line_no, record in parsed:
            if set(record) != set(header):
                extra = sorted(set(record) - set(header))
                missing = sorted(set(header) - set(record))
                what = f"unknown key {extra[0]!r}" if extra else f"missing key {missing[0]!r}"
                raise EpisodeFormatError(f"{file}:{line_no}: {what}")
            yield line_no, {k: as_text(line_no, k, v) for k, v in record.items()}

    return header, rows()


def _shown(value: str, limit: int = 60) -> str:
    """*value* as repr, cut to *limit* characters (messages stay one short line)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 4] + "...'"


def _check_columns(
    file: Path, header: Sequence[str], required: Sequence[str], optional: Sequence[str]
) -> None:
    known = set(required) | set(optional)
    for name in header:
        if name not in known:
            raise EpisodeFormatError(
                f"{file}:1: unknown column {_shown(name)} (expected {', '.join(required)}"
                + (f"[, {', '.join(optional)}]" if optional else "")
                + ")"
            )
    for name in required:
        if name not in header:
            raise EpisodeFormatError(f"{file}:1: missing column {name!r}")
    seen: set[str] = set()
    for name in header:  # one pass: a header of 30,000 columns is refused at once
        if name in seen:
            raise EpisodeFormatError(f"{file}:1: column {name!r} appears twice")
        seen.add(name)


def _flag(file: Path, line_no: int, column: str, value: str) -> bool:
    lowered = value.lower()
    if lowered in _TRUE:
        return True
    if lowered in _FALSE:
        return False
    raise EpisodeFormatError(
        f"{file}:{line_no}: column {column!r} must be 0, 1, true or false, found {value!r}"
    )


#: Largest count a table may hold: 2**53, exact as a double (and far below
#: the 64-bit integers the counts are summed in).
MAX_COUNT = 2**53
_DIGITS = re.compile(r"[0-9]+")


def _count(file: Path, line_no: int, column: str, value: str) -> int:
    # ASCII digits only: int() would also take "1_0" and Arabic-Indic digits.
    if value.startswith("-") and _DIGITS.fullmatch(value[1:]):
        raise EpisodeFormatError(
            f"{file}:{line_no}: column {column!r} must not be negative, found {_shown(value)}"
        )
    if not _DIGITS.fullmatch(value):
        raise EpisodeFormatError(
            f"{file}:{line_no}: column {column!r} must be a whole number, found {_shown(value)}"
        )
    if len(value) > 16 or int(value) > MAX_COUNT:
        raise EpisodeFormatError(
            f"{file}:{line_no}: column {column!r} is too large for a count "
            f"(at most 2^53), found {_shown(value)}"
        )
    return int(value)


_DECIMAL = re.compile(r"[+-]?([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][+-]?[0-9]+)?")


def decimal_number(text: str) -> float | None:
    """*text* as a float if it is a plain ASCII decimal (``3``, ``0.5``,
    ``1e-3``), else ``None`` (so ``1_0``, Arabic-Indic digits, ``nan`` and
    ``inf`` are not numbers here)."""
    return float(text) if _DECIMAL.fullmatch(text) else None


def bad_character(value: str) -> str | None:
    """The first character a name must not hold (control characters, line
    and paragraph separators), or ``None``."""
    for ch in value:
        if unicodedata.category(ch) in ("Cc", "Zl", "Zp"):
            return ch
    return None


def _name(file: Path, line_no: int, column: str, value: str) -> str:
    if not value:
        raise EpisodeFormatError(f"{file}:{line_no}: column {column!r} is empty")
    ch = bad_character(value)
    if ch is not None:
        raise EpisodeFormatError(
            f"{file}:{line_no}: column {column!r} holds the control character "
            f"U+{ord(ch):04X} in {_shown(value)}"
        )
    return value


def _table_kind(file: Path, header: Sequence[str]) -> str:
    if "episode" in header:
        return "episodes"
    if "episodes" in header:
        return "counts"
    raise EpisodeFormatError(
        f"{file}:1: header {','.join(header)!r} is neither an episodes table "
        "(needs 'episode') nor a counts table (needs 'episodes')"
    )


def load_episodes(path: PathLike) -> EpisodeSet:
    """Read a long-form episodes table (CSV or JSON Lines).

    Raises
    ------
    EpisodeFormatError
        For unknown or missing columns, a flag other than 0/1/true/false, a
        malformed ``involvement_type``, an empty name, a duplicate
        episode x object row, an episode given two actions (or participants,
        scenes), or a file without rows.
    """
    file = Path(path)
    data = _bytes(file)
    if is_parquet(data):
        return read_parquet_episodes(file, data)
    header, rows, record = _read(file, data)
    if _table_kind(file, header) != "episodes":
        raise EpisodeFormatError(f"{file}:1: this is a counts table, not an episodes table")
    if INVOLVEMENT_TYPE in header:
        _check_columns(
            file, header, (*EPISODE_KEY_COLUMNS, INVOLVEMENT_TYPE), EPISODE_OPTIONAL_COLUMNS
        )
    else:
        _check_columns(
            file, header, (*EPISODE_KEY_COLUMNS, *EPISODE_FLAG_COLUMNS), EPISODE_OPTIONAL_COLUMNS
        )

    episodes: dict[str, tuple[str, str, str, int]] = {}
    objects: dict[str, None] = {}
    actions: dict[str, None] = {}
    cells: dict[tuple[str, str], tuple[bool, bool, bool]] = {}
    unmeasured: set[str] = set()
    for line_no, row in rows:
        episode = _name(file, line_no, "episode", row["episode"])
        action = _name(file, line_no, "action", row["action"])
        obj = _name(file, line_no, "object", row["object"])
        participant = row.get("participant", "")
        scene = row.get("scene", "")
        for column, value in (("participant", participant), ("scene", scene)):
            if value:
                _name(file, line_no, column, value)
        if INVOLVEMENT_TYPE in row:
            code = row[INVOLVEMENT_TYPE]
            if len(code) != 3 or any(ch not in "01" for ch in code):
                raise EpisodeFormatError(
                    f"{file}:{line_no}: column 'involvement_type' must be three digits 0/1 "
                    f"(in hand, moved, state changed), found {code!r}"
                )
            flags = (code[0] == "1", code[1] == "1", code[2] == "1")
        else:
            flags = (
                _flag(file, line_no, "in_hand", row["in_hand"]),
                _flag(file, line_no, "moved", row["moved"]),
                _flag(file, line_no, "state_changed", row["state_changed"]),
            )
        missing = _unmeasured(file, line_no, row.get(UNMEASURED_COLUMN, ""), flags)
        unmeasured.update(missing)
        known = episodes.get(episode)
        if known is None:
            episodes[episode] = (action, participant, scene, line_no)
        else:
            for column, old, new in (
                ("action", known[0], action),
                ("participant", known[1], participant),
                ("scene", known[2], scene),
            ):
                if old != new:
                    raise EpisodeFormatError(
                        f"{file}:{line_no}: episode {episode!r} has {column} {new!r} here "
                        f"but {old!r} on line {known[3]}"
                    )
        if (episode, obj) in cells:
            raise EpisodeFormatError(
                f"{file}:{line_no}: duplicate row for episode {episode!r} and object {obj!r}"
            )
        cells[(episode, obj)] = flags
        actions.setdefault(action)
        objects.setdefault(obj)
    if not episodes:
        raise EpisodeFormatError(f"{file}: the table has a header but no rows")

    episode_ids = tuple(episodes)
    action_names = tuple(actions)
    object_names = tuple(objects)
    e_index = {e: i for i, e in enumerate(episode_ids)}
    o_index = {o: j for j, o in enumerate(object_names)}
    a_index = {a: i for i, a in enumerate(action_names)}
    present = np.zeros((len(episode_ids), len(object_names)), dtype=bool)
    flag_array = np.zeros((len(episode_ids), len(object_names), 3), dtype=bool)
    for (episode, obj), flags in cells.items():
        i, j = e_index[episode], o_index[obj]
        present[i, j] = True
        flag_array[i, j] = flags
    return EpisodeSet(
        episode_ids=episode_ids,
        actions=action_names,
        objects=object_names,
        action_index=np.array([a_index[episodes[e][0]] for e in episode_ids], dtype=np.intp),
        participants=tuple(episodes[e][1] for e in episode_ids),
        scenes=tuple(episodes[e][2] for e in episode_ids),
        present=present,
        flags=flag_array,
        sources=(record,),
        unmeasured=tuple(c for c in EPISODE_FLAG_COLUMNS if c in unmeasured),
    )


def _unmeasured(file: Path, line_no: int, text: str, flags: tuple[bool, bool, bool]) -> list[str]:
    """The criteria an ``unmeasured`` cell names (``in_hand;moved``); a criterion
    not measured cannot have been observed true."""
    names = [part.strip() for part in text.split(";") if part.strip()]
    for name in names:
        if name not in EPISODE_FLAG_COLUMNS:
            raise EpisodeFormatError(
                f"{file}:{line_no}: column 'unmeasured' names criteria "
                f"({', '.join(EPISODE_FLAG_COLUMNS)}), found {name!r}"
            )
        if flags[EPISODE_FLAG_COLUMNS.index(name)]:
            raise EpisodeFormatError(
                f"{file}:{line_no}: {name} is 1 but the row says it was not measured"
            )
    return names


def load_pair_counts(path: PathLike) -> PairCounts:
    """Read a count table like thesis Fig. 4.6 (CSV, JSON Lines or Parquet)
    as the pairs it lists, without any ``(A, O)`` array.

    The table is read column by column (see :mod:`semkg._columns`): a CSV
    file of ten million rows over ten thousand actions and a hundred
    thousand objects takes seconds and the memory of its rows. Without an
    ``involved`` column the number of episodes with any flag is taken as
    the largest of the three counts (a lower bound), and
    :attr:`PairCounts.involved_estimated` says so.

    Raises
    ------
    EpisodeFormatError
        For unknown or missing columns, a value that is not a whole number,
        a negative number, a count above its ``episodes``, an ``involved``
        below the largest criterion count or above their sum, a duplicate
        action x object row, an action with no episodes, or a file without
        rows; the message names the first offending line, as a reader going
        row by row would.
    """
    file = Path(path)
    data = _bytes(file)
    return check_counts(file, _count_columns(file, data), file_record(file.name, data))


def load_counts(path: PathLike) -> CountTable:
    """Read a count table like thesis Fig. 4.6 (CSV, JSON Lines or Parquet)
    into ``(A, O)`` arrays: :func:`load_pair_counts` as a dense table.

    Without an ``involved`` column the number of episodes with any flag is
    taken as the largest of the three counts (a lower bound), and
    :attr:`CountTable.involved_estimated` says so. For large vocabularies
    use :func:`load_pair_counts`, which keeps only the pairs listed.

    Raises
    ------
    EpisodeFormatError
        As :func:`load_pair_counts`.
    """
    return load_pair_counts(path).to_table()


def load_table(path: PathLike) -> EpisodeSet | CountTable:
    """Read an episodes or a counts table, whichever its header (or Parquet schema) says."""
    table = load_pair_table(path)
    return table.to_table() if isinstance(table, PairCounts) else table


def load_pair_table(path: PathLike) -> EpisodeSet | PairCounts:
    """Read an episodes or a counts table, whichever its header (or Parquet
    schema) says; a count table as its pairs (:func:`load_pair_counts`)."""
    file = Path(path)
    data = _bytes(file)
    if is_parquet(data):
        if _table_kind(file, parquet_columns(file, data)) == "episodes":
            return read_parquet_episodes(file, data)
    else:
        header, _ = read_rows(file)
        if _table_kind(file, header) == "episodes":
            return load_episodes(file)
    return check_counts(file, _count_columns(file, data), file_record(file.name, data))


#: The suffixes of the tables a folder given as input contributes.
TABLE_SUFFIXES: tuple[str, ...] = (".csv", ".jsonl", ".parquet")

_GLOB_CHARACTERS = frozenset("*?[")


def expand_inputs(paths: Sequence[PathLike]) -> list[Path]:
    """The table files *paths* name: files as given, folders as their
    ``.csv``, ``.jsonl`` and ``.parquet`` files (by name, not recursive),
    and patterns such as ``data/day*.parquet`` as the files they match (by name).

    Raises
    ------
    EpisodeFormatError
        For a folder holding no table, or a pattern matching no file.
    """
    files: list[Path] = []
    for path in paths:
        item = Path(path)
        if item.is_dir():
            found = sorted(
                p for p in item.iterdir() if p.is_file() and p.suffix.lower() in TABLE_SUFFIXES
            )
            if not found:
                raise EpisodeFormatError(
                    f"{item}: the folder holds no {', '.join(TABLE_SUFFIXES)} table"
                )
            files.extend(found)
        elif not item.exists() and _GLOB_CHARACTERS & set(str(path)):
            matched = sorted(Path(p) for p in glob.glob(str(path)) if Path(p).is_file())
            if not matched:
                raise EpisodeFormatError(f"{path}: no file matches this pattern")
            files.extend(matched)
        else:
            files.append(item)
    return files


def load_tables(paths: Sequence[PathLike]) -> EpisodeSet | CountTable:
    """Read and pool several tables.

    Episode tables are concatenated (an :class:`EpisodeSet` is kept, so
    per-episode analyses stay possible); as soon as one input is a count
    table, everything is pooled into a :class:`CountTable`. For large
    vocabularies use :func:`load_pair_tables`, which pools counts as pairs.

    *paths* may name folders and patterns (see :func:`expand_inputs`).

    Raises
    ------
    EpisodeFormatError
        For any bad file, or an episode id that occurs in two files.
    """
    table = load_pair_tables(paths)
    return table.to_table() if isinstance(table, PairCounts) else table


def load_pair_tables(paths: Sequence[PathLike]) -> EpisodeSet | PairCounts:
    """Read and pool several tables, counts as pairs (no ``(A, O)`` array).

    As :func:`load_tables`, but as soon as one input is a count table
    everything is pooled into a :class:`~semkg.pairs.PairCounts`: the
    union of the names (in order of first appearance, file after file),
    counts summed per pair. ``KnowledgeBase.fit`` and ``semkg build`` read
    their inputs this way.

    Raises
    ------
    EpisodeFormatError
        For any bad file, or an episode id that occurs in two files.
    """
    if not paths:
        raise EpisodeFormatError("no input table given")
    paths = expand_inputs(paths)
    tables = [load_pair_table(p) for p in paths]
    episode_sets = [t for t in tables if isinstance(t, EpisodeSet)]
    if len(episode_sets) == len(tables):
        return _pool_episodes(paths, episode_sets)
    return pool_counts(
        [PairCounts.from_table(t.counts()) if isinstance(t, EpisodeSet) else t for t in tables]
    )


def _pool_episodes(paths: Sequence[Path], sets: Sequence[EpisodeSet]) -> EpisodeSet:
    """The episode sets one after the other, on the union of their names.

    The result of :meth:`EpisodeSet.concat` file after file, built with one
    allocation instead of one copy per file (a build from a hundred files
    would otherwise copy its arrays a hundred times).
    """
    seen: set[str] = set()
    for path, more in zip(paths, sets, strict=True):
        ids = set(more.episode_ids)
        clash = seen & ids
        if clash:
            first = min(clash)
            raise EpisodeFormatError(f"{path}: episode {first!r} occurs in more than one input")
        seen |= ids
    if len(sets) == 1:
        return sets[0]
    actions = tuple(dict.fromkeys(a for more in sets for a in more.actions))
    objects = tuple(dict.fromkeys(o for more in sets for o in more.objects))
    a_index = {name: i for i, name in enumerate(actions)}
    o_index = {name: j for j, name in enumerate(objects)}
    total = sum(len(more) for more in sets)
    present = np.zeros((total, len(objects)), bool)
    flags = np.zeros((total, len(objects), 3), bool)
    action_index = np.zeros(total, np.intp)
    start = 0
    for more in sets:
        rows = slice(start, start + len(more))
        columns = np.array([o_index[o] for o in more.objects], np.intp)
        present[rows][:, columns] = more.present
        flags[rows][:, columns] = more.flags
        remap = np.array([a_index[a] for a in more.actions], np.intp)
        action_index[rows] = remap[more.action_index]
        start += len(more)
    has_splits = any(more.splits for more in sets)
    return EpisodeSet(
        episode_ids=tuple(e for more in sets for e in more.episode_ids),
        actions=actions,
        objects=objects,
        action_index=action_index,
        participants=tuple(p for more in sets for p in more.participants),
        scenes=tuple(c for more in sets for c in more.scenes),
        present=present,
        flags=flags,
        sources=tuple(dict.fromkeys(r for more in sets for r in more.sources)),
        splits=tuple(x for more in sets for x in more.split_labels()) if has_splits else (),
        unmeasured=tuple(sorted({c for more in sets for c in more.unmeasured})),
    )
