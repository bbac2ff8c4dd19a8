"""Count tables checked column by column into :class:`~semkg.pairs.PairCounts`.

A count table (``action,object,episodes,in_hand,moved,state_changed
[,involved]``) of millions of rows over ten thousand actions and a hundred
thousand objects would need billions of ``(A, O)`` cells; its rows are the
pairs, so they are kept as :class:`~semkg.pairs.PairCounts` index arrays.

Every rule of the row-by-row reader is kept, with its message: a rule is
tested once per distinct value of a column (names, counts) or as one array
operation over the rows (a count above ``episodes``, ``involved`` out of
range, a duplicate pair), and when rules are broken the error raised is the
one the row reader would raise: on the earliest row, and within a row the
rule it checks first.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from semkg._columns import Coded, ColumnTable
from semkg.errors import EpisodeFormatError
from semkg.pairs import COUNT_NAMES, PairCounts

__all__ = ["check_counts", "pool_counts"]

IntArray = NDArray[np.int64]

#: The characters :func:`semkg.tables.bad_character` refuses in a name: the
#: categories Cc (U+0000-001F, U+007F-009F), Zl (U+2028) and Zp (U+2029).
_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029]")

#: Rules broken, as ``(row, rank, error)``: rank orders the rules of one row
#: as the row reader checks them.
Found = list[tuple[int, int, EpisodeFormatError]]


def check_counts(file: Path, table: ColumnTable, source: str) -> PairCounts:
    """The pairs of a count table whose header is already checked.

    Parameters
    ----------
    file
        The file, for messages.
    table
        Its rows as coded columns.
    source
        The provenance record of the file.

    Raises
    ------
    EpisodeFormatError
        As :func:`semkg.tables.load_counts` says.
    """
    from semkg.tables import EPISODE_FLAG_COLUMNS

    lines = table.lines
    columns = table.columns
    found: Found = []
    action = _names(file, lines, "action", _coded(columns["action"]), 0, found)
    obj = _names(file, lines, "object", _coded(columns["object"]), 1, found)
    episodes = _numbers(file, lines, "episodes", columns["episodes"], 2, found)
    ks = [
        _numbers(file, lines, name, columns[name], 3 + c, found)
        for c, name in enumerate(EPISODE_FLAG_COLUMNS)
    ]
    for c, (name, k) in enumerate(zip(EPISODE_FLAG_COLUMNS, ks, strict=True)):
        above = np.flatnonzero(k > episodes)
        if above.size:
            row = int(above[0])
            found.append(
                (
                    row,
                    6 + c,
                    EpisodeFormatError(
                        f"{file}:{lines[row]}: column {name!r} is {int(k[row])}, "
                        f"above the {int(episodes[row])} episodes"
                    ),
                )
            )
    has_involved = "involved" in columns
    largest = np.maximum(np.maximum(ks[0], ks[1]), ks[2])
    if has_involved:
        involved = _numbers(file, lines, "involved", columns["involved"], 9, found)
        ceiling = np.minimum(episodes, ks[0] + ks[1] + ks[2])
        outside = np.flatnonzero((involved < largest) | (involved > ceiling))
        if outside.size:
            row = int(outside[0])
            found.append(
                (
                    row,
                    10,
                    EpisodeFormatError(
                        f"{file}:{lines[row]}: column 'involved' is {int(involved[row])}, but it "
                        f"must lie between the largest criterion count {int(largest[row])} and "
                        f"min(episodes, sum of counts) {int(ceiling[row])}"
                    ),
                )
            )
    else:
        involved = largest
    actions, objects = action.values, obj.values
    keys = action.codes * max(len(objects), 1) + obj.codes
    order = np.argsort(keys)  # the pairs' order; ties only between duplicates
    ordered = keys[order]
    if (ordered[1:] == ordered[:-1]).any():
        # A stable order puts each pair's first row first: the rest repeat it.
        order = np.argsort(keys, kind="stable")
        ordered = keys[order]
        repeat = np.flatnonzero(ordered[1:] == ordered[:-1]) + 1
        row = int(order[repeat].min())
        found.append(
            (
                row,
                11,
                EpisodeFormatError(
                    f"{file}:{lines[row]}: duplicate row for action "
                    f"{actions[int(action.codes[row])]!r} and object "
                    f"{objects[int(obj.codes[row])]!r}"
                ),
            )
        )
    if found:
        raise min(found, key=lambda item: (item[0], item[1]))[2]
    if table.pending is not None:
        raise table.pending
    if not len(table):
        raise EpisodeFormatError(f"{file}: the table has a header but no rows")
    _refuse_actions_without_episodes(file, lines, action, episodes)
    return PairCounts(
        actions=tuple(actions),
        objects=tuple(objects),
        action=action.codes[order],
        object=obj.codes[order],
        episodes=episodes[order],
        in_hand=ks[0][order],
        moved=ks[1][order],
        state_changed=ks[2][order],
        involved=involved[order],
        involved_estimated=not has_involved,
        sources=(source,),
    )


def _coded(column: Coded | IntArray) -> Coded:
    """A name column (never read as counts)."""
    assert isinstance(column, Coded)
    return column


def _first_row(column: Coded, bad: list[int]) -> int | None:
    """The first row holding one of the *bad* value codes."""
    if not bad:
        return None
    if len(bad) == 1:
        hits = np.flatnonzero(column.codes == bad[0])
    else:
        hits = np.flatnonzero(np.isin(column.codes, np.asarray(bad, np.int64)))
    return int(hits[0]) if hits.size else None


def _error(test: Callable[[], object]) -> EpisodeFormatError:
    try:
        test()
    except EpisodeFormatError as err:
        return err
    raise AssertionError("the value was expected to be refused")  # pragma: no cover


def _names(file: Path, lines: IntArray, name: str, column: Coded, rank: int, found: Found) -> Coded:
    """*column* as names; an empty name or one with a control character goes to *found*."""
    from semkg.tables import _name

    bad = [c for c, value in enumerate(column.values) if not value or _CONTROL.search(value)]
    row = _first_row(column, bad)
    if row is not None:
        value = column.values[int(column.codes[row])]
        found.append((row, rank, _error(lambda: _name(file, int(lines[row]), name, value))))
    return column


def _numbers(
    file: Path, lines: IntArray, name: str, column: Coded | IntArray, rank: int, found: Found
) -> IntArray:
    """*column* as counts (0 where refused); the first refused row goes to *found*."""
    from semkg.tables import _count

    if not isinstance(column, Coded):  # read as plain counts already
        return column
    numbers = np.zeros(len(column.values), np.int64)
    bad = []
    for c, value in enumerate(column.values):
        try:
            numbers[c] = _count(file, 1, name, value)
        except EpisodeFormatError:
            bad.append(c)
    row = _first_row(column, bad)
    if row is not None:
        value = column.values[int(column.codes[row])]
        found.append((row, rank, _error(lambda: _count(file, int(lines[row]), name, value))))
    return numbers[column.codes]


def _refuse_actions_without_episodes(
    file: Path, lines: IntArray, action: Coded, episodes: IntArray
) -> None:
    """The first action (in order of appearance) whose every row says episodes = 0."""
    seen = np.zeros(len(action.values), bool)
    seen[action.codes[episodes > 0]] = True
    if seen.all():
        return
    code = int(np.flatnonzero(~seen)[0])
    row = int(np.flatnonzero(action.codes == code)[0])
    raise EpisodeFormatError(
        f"{file}:{lines[row]}: action {action.values[code]!r} has no episodes "
        "(every row of it says episodes = 0)"
    )


def pool_counts(tables: Sequence[PairCounts]) -> PairCounts:
    """Several tables pooled: the union of names (in order of first appearance,
    table after table), counts summed per pair.

    The same as ``tables[0] + tables[1] + ...`` (:meth:`PairCounts.__add__`)
    in one pass, the sums taken in 64-bit integers (exact for any counts the
    readers accept).
    """
    if not tables:
        raise ValueError("no tables to pool")
    if len(tables) == 1:
        return tables[0]
    actions = tuple(dict.fromkeys(a for table in tables for a in table.actions))
    objects = tuple(dict.fromkeys(o for table in tables for o in table.objects))
    a_position = {name: i for i, name in enumerate(actions)}
    o_position = {name: j for j, name in enumerate(objects)}
    a_parts, o_parts = [], []
    for table in tables:
        a_map = np.fromiter(
            map(a_position.__getitem__, table.actions), np.int64, len(table.actions)
        )
        o_map = np.fromiter(
            map(o_position.__getitem__, table.objects), np.int64, len(table.objects)
        )
        a_parts.append(a_map[table.action])
        o_parts.append(o_map[table.object])
    keys = np.concatenate(a_parts) * max(len(objects), 1) + np.concatenate(o_parts)
    order = np.argsort(keys, kind="stable")
    ordered = keys[order]
    starts = np.flatnonzero(np.concatenate([[True], ordered[1:] != ordered[:-1]]))
    unique = ordered[starts]
    summed = {
        name: np.add.reduceat(
            np.concatenate([getattr(table, name) for table in tables])[order], starts
        ).astype(np.int64)
        if starts.size
        else np.zeros(0, np.int64)
        for name in COUNT_NAMES
    }
    return PairCounts(
        actions=actions,
        objects=objects,
        action=unique // max(len(objects), 1),
        object=unique % max(len(objects), 1),
        involved_estimated=any(table.involved_estimated for table in tables),
        sources=tuple(dict.fromkeys(s for table in tables for s in table.sources)),
        unmeasured=tuple(sorted({c for table in tables for c in table.unmeasured})),
        **summed,
    )
