"""Count tables read column-wise into pairs, and sparse KBs built from them.

The reference for every reader here is the row-by-row reader that came
before (:func:`row_by_row_counts`, kept below): a dict per row, the checks of
each row in order, dense ``(A, O)`` arrays at the end. The column-wise
readers must give the same table, or the same one-line error, on the thesis
table, on hand-made tables and on random ones.
"""

from __future__ import annotations

import json
import random
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from semkg import _arrowcsv, _columns
from semkg.cli import main
from semkg.data import thesis_episodes
from semkg.episodes import CountTable, write_episodes_csv
from semkg.errors import EpisodeFormatError
from semkg.kb import KnowledgeBase
from semkg.pairs import PairCounts
from semkg.rdf import read_kb
from semkg.tables import (  # the rules both readers share
    EPISODE_FLAG_COLUMNS,
    _check_columns,
    _count,
    _name,
    _table_kind,
    load_counts,
    load_pair_counts,
    load_pair_table,
    load_pair_tables,
    load_table,
    load_tables,
    read_rows,
)

from .conftest import write

HEADER = "action,object,episodes,in_hand,moved,state_changed"
INVOLVED = HEADER + ",involved"


# -- the reference: the row-by-row reader ------------------------------------


def row_by_row_counts(path: Path) -> CountTable:
    """A count table read one row at a time (the reader the column-wise one replaced)."""
    header, rows = read_rows(path)
    if _table_kind(path, header) != "counts":
        raise EpisodeFormatError(f"{path}:1: this is an episodes table, not a counts table")
    _check_columns(
        path, header, ("action", "object", "episodes", *EPISODE_FLAG_COLUMNS), ("involved",)
    )
    has_involved = "involved" in header
    numbers: dict[tuple[str, str], tuple[int, int, int, int, int]] = {}
    first_line: dict[str, int] = {}
    for line_no, row in rows:
        action = _name(path, line_no, "action", row["action"])
        obj = _name(path, line_no, "object", row["object"])
        n = _count(path, line_no, "episodes", row["episodes"])
        ks = [_count(path, line_no, c, row[c]) for c in EPISODE_FLAG_COLUMNS]
        for column, k in zip(EPISODE_FLAG_COLUMNS, ks, strict=True):
            if k > n:
                raise EpisodeFormatError(
                    f"{path}:{line_no}: column {column!r} is {k}, above the {n} episodes"
                )
        if has_involved:
            involved = _count(path, line_no, "involved", row["involved"])
            if not max(ks) <= involved <= min(n, sum(ks)):
                raise EpisodeFormatError(
                    f"{path}:{line_no}: column 'involved' is {involved}, but it must lie "
                    f"between the largest criterion count {max(ks)} and min(episodes, sum of "
                    f"counts) {min(n, sum(ks))}"
                )
        else:
            involved = max(ks)
        if (action, obj) in numbers:
            raise EpisodeFormatError(
                f"{path}:{line_no}: duplicate row for action {action!r} and object {obj!r}"
            )
        numbers[(action, obj)] = (n, ks[0], ks[1], ks[2], involved)
        first_line.setdefault(action, line_no)
    if not numbers:
        raise EpisodeFormatError(f"{path}: the table has a header but no rows")
    actions = tuple(dict.fromkeys(a for a, _ in numbers))
    objects = tuple(dict.fromkeys(o for _, o in numbers))
    arrays = np.zeros((5, len(actions), len(objects)), np.int64)
    for (action, obj), values in numbers.items():
        arrays[:, actions.index(action), objects.index(obj)] = values
    for i, action in enumerate(actions):
        if not arrays[0, i].any():
            raise EpisodeFormatError(
                f"{path}:{first_line[action]}: action {action!r} has no episodes "
                "(every row of it says episodes = 0)"
            )
    return CountTable(
        actions,
        objects,
        episodes=arrays[0],
        in_hand=arrays[1],
        moved=arrays[2],
        state_changed=arrays[3],
        involved=arrays[4],
        involved_estimated=not has_involved,
    )


def outcome(read: object, path: Path) -> CountTable | str:
    """The table *read* gives, or its error message."""
    try:
        result = read(path)  # type: ignore[operator]
    except EpisodeFormatError as err:
        return f"error: {err}"
    if isinstance(result, PairCounts):
        return result.to_table()
    assert isinstance(result, CountTable)
    return result


def assert_same(new: CountTable | str, old: CountTable | str) -> None:
    """The same error message, or the same names in the same order and the same counts."""
    if isinstance(old, str) or isinstance(new, str):
        assert new == old
        return
    assert new.actions == old.actions and new.objects == old.objects
    assert new.involved_estimated == old.involved_estimated
    for name in ("episodes", "in_hand", "moved", "state_changed", "involved"):
        np.testing.assert_array_equal(getattr(new, name), getattr(old, name), err_msg=name)


# -- the thesis table and hand-made ones -------------------------------------


def test_the_thesis_table_reads_as_the_row_reader_reads_it(fig4_6: Path) -> None:
    pairs = load_pair_counts(fig4_6)
    reference = row_by_row_counts(fig4_6)
    assert_same(pairs.to_table(), reference)
    assert_same(load_counts(fig4_6), reference)
    assert pairs.equals(PairCounts.from_table(reference, keep=reference.episodes >= 0))
    assert pairs.sources == load_counts(fig4_6).sources and len(pairs.sources) == 1
    # The pairs are sorted by action then object, each once.
    keys = pairs.action * len(pairs.objects) + pairs.object
    assert np.all(np.diff(keys) > 0)
    assert len(pairs) == sum(1 for _ in read_rows(fig4_6)[1])


def test_an_episodes_table_counted_equals_its_count_table(tmp_path: Path) -> None:
    episodes = thesis_episodes()
    counts = episodes.counts()
    rows = [HEADER + ",involved"]
    for i, a in enumerate(counts.actions):
        for j, o in enumerate(counts.objects):
            values = [counts.episodes, counts.in_hand, counts.moved, counts.state_changed]
            involved = counts.involved[i, j]
            rows.append(f"{a},{o}," + ",".join(str(v[i, j]) for v in values) + f",{involved}")
    path = write(tmp_path / "c.csv", "\n".join(rows) + "\n")
    assert load_pair_counts(path).to_table().equals(counts)
    assert_same(load_counts(path), row_by_row_counts(path))


GOOD = f"{HEADER}\ncut,knife,10,9,8,0\ncut,apple,10,2,5,5\nwrite,pen,4,4,4,0\n"

#: Hand-made tables: each must read (or be refused) exactly as row by row.
CASES: dict[str, str] = {
    "good": GOOD,
    "good, CRLF": GOOD.replace("\n", "\r\n"),
    "good, lone CR": GOOD.replace("\n", "\r"),
    "good, no final line end": GOOD.rstrip("\n"),
    "good, byte order mark": "\ufeff" + GOOD,
    "blank lines skipped, lines still counted": (
        f"\n  \n{HEADER}\n\ncut,knife,1,1,0,0\n,,,,,\n , , ,,, \n\t\ncut,fork,x,0,0,0\n"
    ),
    "records of blanks only, no empty line": (
        f"{HEADER}\ncut,knife,1,0,0,0\n,,,,,\n , ,\t, , ,\u3000\ncut,fork,x,0,0,0\n"
    ),
    "values stripped": f"{HEADER}\n cut , knife ,\t3 , 1,0 ,0\ncut,knife\u3000,1,0,0,0\n",
    "names are case sensitive": f"{HEADER}\ncut,Knife,1,0,0,0\ncut,knife,1,0,0,0\n",
    "involved given": f"{INVOLVED}\ncut,knife,10,3,4,0,5\ncut,fork,2,0,0,0,0\n",
    "zero-episode pairs kept": f"{HEADER}\ncut,knife,0,0,0,0\ncut,fork,3,1,0,0\n",
    "duplicate pair": f"{HEADER}\ncut,knife,1,0,0,0\ncut,fork,1,0,0,0\ncut,knife,2,0,0,0\n",
    "duplicate after stripping": f"{HEADER}\ncut,knife,1,0,0,0\n cut , knife ,2,0,0,0\n",
    "negative count": f"{HEADER}\ncut,knife,1,0,0,0\ncut,fork,-1,0,0,0\n",
    "negative zero": f"{HEADER}\ncut,knife,-0,0,0,0\n",
    "underscore digits": f"{HEADER}\ncut,knife,1_0,0,0,0\n",
    "arabic-indic digits": f"{HEADER}\ncut,knife,\u0661\u0660,0,0,0\n",
    "plus sign": f"{HEADER}\ncut,knife,+3,0,0,0\n",
    "decimal count": f"{HEADER}\ncut,knife,3.0,0,0,0\n",
    "empty count": f"{HEADER}\ncut,knife,,0,0,0\n",
    "count above 2^53": f"{HEADER}\ncut,knife,{2**53 + 1},0,0,0\n",
    "count of 2^53": f"{HEADER}\ncut,knife,{2**53},{2**53},0,0\n",
    "seventeen digits": f"{HEADER}\ncut,knife,00000000000000001,0,0,0\n",
    "criterion above episodes": f"{HEADER}\ncut,knife,3,1,4,0\n",
    "two criteria above episodes": f"{HEADER}\ncut,knife,3,5,4,9\n",
    "involved below the largest": f"{INVOLVED}\ncut,knife,10,3,4,0,3\n",
    "involved above the sum": f"{INVOLVED}\ncut,knife,10,3,4,0,8\n",
    "involved above episodes": f"{INVOLVED}\ncut,knife,5,3,4,0,6\n",
    "involved not a number": f"{INVOLVED}\ncut,knife,5,3,4,0,x\n",
    "empty action": f"{HEADER}\ncut,knife,1,0,0,0\n,fork,1,0,0,0\n",
    "empty object": f"{HEADER}\ncut, ,1,0,0,0\n",
    "control character": f"{HEADER}\ncut,kn\x01ife,1,0,0,0\n",
    "NUL": f"{HEADER}\ncut,kn\x00ife,1,0,0,0\n",
    "form feed": f"{HEADER}\ncut,kn\x0cife,1,0,0,0\n",
    "NEL inside": f"{HEADER}\ncut,kn\x85ife,1,0,0,0\n",
    "line separator inside": f"{HEADER}\ncut,kn\u2028ife,1,0,0,0\n",
    "paragraph separator": f"{HEADER}\ncut\u2029,knife,1,0,0,0\n",
    "several rules on one row": f"{HEADER}\n,\x01,-1,x,9,0\n",
    "count rule before the criterion rule": f"{HEADER}\ncut,knife,3,x,9,0\n",
    "earliest row wins over the rule order": (
        f"{HEADER}\ncut,knife,1,0,0,0\ncut,fork,3,0,9,0\ncut,,1,0,0,0\n"
    ),
    "too few values": f"{HEADER}\ncut,knife,1,0,0,0\ncut,fork,1,0,0\n",
    "too many values": f"{HEADER}\ncut,knife,1,0,0,0,\n",
    "a bad value before a bad record": f"{HEADER}\ncut,knife,x,0,0,0\ncut,fork\n",
    "a bad record before a bad value": f"{HEADER}\ncut,fork\ncut,knife,x,0,0,0\n",
    "a bad record before a duplicate": f"{HEADER}\ncut,k,1,0,0,0\ncut\ncut,k,1,0,0,0\n",
    "a bad record after the rows": f"{HEADER}\ncut,knife,0,0,0,0\ncut\n",
    "header only": f"{HEADER}\n",
    "header and blank rows only": f"{HEADER}\n\n,,,,,\n  \n",
    "only blanks": "\n , ,\n\n",
    "action without episodes": f"{HEADER}\ncut,knife,1,0,0,0\nwrite,pen,0,0,0,0\nwrite,x,0,0,0,0\n",
    "two actions without episodes": f"{HEADER}\nb,knife,0,0,0,0\na,pen,0,0,0,0\nc,x,1,0,0,0\n",
    "episodes table": "episode,action,object,in_hand,moved,state_changed\ne1,cut,knife,1,0,0\n",
    "unknown column": f"{HEADER},colour\ncut,knife,1,0,0,0,red\n",
    "missing column": "action,object,episodes,in_hand,moved\ncut,knife,1,0,0\n",
    "repeated column": f"{HEADER},moved\ncut,knife,1,0,0,0,0\n",
    "neither kind": "a,b\n1,2\n",
    "quoted names": f'{HEADER}\n"cut, then serve",knife,2,1,1,0\n"cut",knife,1,1,1,0\n',
    "quoted count": f'{HEADER}\ncut,knife," 3 ",1,1,0\n',
    "quoted value over two lines": f'{HEADER}\ncut,"kni\nfe",1,0,0,0\ncut,fork,x,0,0,0\n',
    "quoted blank record": f'{HEADER}\ncut,knife,1,0,0,0\n"",,,,,\ncut,fork,-2,0,0,0\n',
    "unterminated quote": f'{HEADER}\ncut,knife,1,0,0,0\ncut,"fork,1,0,0,0\n',
    "quote inside a value": f'{HEADER}\ncut,kn"ife,1,0,0,0\ncut,knife,1,0,0,0\n',
    "value too long": f"{HEADER}\ncut,{'k' * 131_073},1,0,0,0\n",
    "value at the length limit": f"{HEADER}\ncut,{'k' * 131_072},1,0,0,0\n",
    "many names": HEADER
    + "\n"
    + "".join(f"a{i % 7},o{i},{i % 5 + 1},{i % 2},0,{i % 3 // 2}\n" for i in range(500)),
}


@pytest.fixture(params=["core", "core in chunks of a few lines", "pyarrow"])
def splitter(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """CSV bodies split by the core path (in one chunk or in chunks of about
    two lines), or by pyarrow however small they are."""
    if request.param == "pyarrow":
        pytest.importorskip("pyarrow")
        monkeypatch.setattr(_arrowcsv, "MIN_ROWS", 0)
    else:
        monkeypatch.setattr(_arrowcsv, "MIN_ROWS", 2**62)
    if request.param.startswith("core in chunks"):
        monkeypatch.setattr(_columns, "CHUNK_CHARACTERS", 30)
    return str(request.param)


@pytest.mark.parametrize("case", sorted(CASES))
def test_hand_made_tables_read_as_row_by_row(tmp_path: Path, case: str, splitter: str) -> None:
    path = tmp_path / "t.csv"
    path.write_bytes(CASES[case].encode("utf-8"))
    old = outcome(row_by_row_counts, path)
    assert_same(outcome(load_pair_counts, path), old)
    assert_same(outcome(load_counts, path), old)
    if not (isinstance(old, str) and "episodes table" in old):
        table = outcome(load_pair_table, path)
        assert_same(table, old)


def test_errors_name_the_line_and_value(tmp_path: Path) -> None:
    # Independent of the reference: the messages users see.
    path = write(tmp_path / "t.csv", CASES["duplicate pair"])
    with pytest.raises(EpisodeFormatError, match=r"t\.csv:4: duplicate row for action 'cut' and"):
        load_pair_counts(path)
    path = write(tmp_path / "t.csv", CASES["blank lines skipped, lines still counted"])
    with pytest.raises(
        EpisodeFormatError, match=r"t\.csv:9: column 'episodes' must be a whole number, found 'x'"
    ):
        load_pair_counts(path)
    path = write(tmp_path / "t.csv", CASES["a bad record before a bad value"])
    with pytest.raises(EpisodeFormatError, match=r"t\.csv:2: expected 6 values, found 2$"):
        load_pair_counts(path)
    path = write(tmp_path / "t.csv", CASES["two actions without episodes"])
    with pytest.raises(EpisodeFormatError, match=r"t\.csv:2: action 'b' has no episodes"):
        load_pair_counts(path)


def _jsonl(rows: list[dict[str, object]]) -> str:
    return "".join(json.dumps(row, ensure_ascii=False) + "\n" for row in rows)


def _row(action: str, obj: object, *counts: object) -> dict[str, object]:
    return dict(zip(HEADER.split(","), (action, obj, *counts), strict=True))


JSONL_CASES: dict[str, str] = {
    "good": _jsonl([_row("cut", "knife", 3, 1, 2, 0), _row("cut", "fork", "2", 0, 1, 0)]),
    "booleans are not counts": _jsonl([_row("cut", "knife", 3, True, 2, 0)]),
    "null count": _jsonl([_row("cut", "knife", None, 0, 0, 0)]),
    "float count": _jsonl([_row("cut", "knife", 3.0, 0, 0, 0)]),
    "a bad value before a missing key": _jsonl(
        [_row("cut", "knife", -3, 0, 0, 0), {"action": "cut", "object": "fork"}]
    ),
    "a missing key before a bad value": _jsonl(
        [{"action": "cut", "object": "fork"}, _row("cut", "knife", -3, 0, 0, 0)]
    ),
    "a list value": _jsonl([_row("cut", "knife", 1, 0, 0, 0), _row("cut", ["x"], 1, 0, 0, 0)]),
    "duplicate": _jsonl([_row("cut", "knife", 1, 0, 0, 0), _row("cut", "knife ", 1, 0, 0, 0)]),
    "bad JSON after a bad value": _jsonl([_row("cut", "knife", -3, 0, 0, 0)]) + "{oops\n",
}


@pytest.mark.parametrize("case", sorted(JSONL_CASES))
def test_json_lines_read_as_row_by_row(tmp_path: Path, case: str) -> None:
    path = write(tmp_path / "t.jsonl", JSONL_CASES[case])
    assert_same(outcome(load_pair_counts, path), outcome(row_by_row_counts, path))


def test_parquet_counts_read_as_csv(tmp_path: Path) -> None:
    pa = pytest.importorskip("pyarrow")
    pq = pytest.importorskip("pyarrow.parquet")
    columns: dict[str, list[Any]] = {
        "action": ["cut", " cut", "write", "cut"],
        "object": ["knife", "apple", "pen", "board"],
        "episodes": [10, 10, 4, 0],
        "in_hand": [9, 2, 4, 0],
        "moved": ["8", "5", "4", "0"],
        "state_changed": [0, 5, 0, 0],
    }
    path = tmp_path / "c.parquet"
    pq.write_table(pa.table(columns), path)
    csv_path = write(
        tmp_path / "c.csv",
        HEADER
        + "\n"
        + "".join(",".join(str(v[r]) for v in columns.values()) + "\n" for r in range(4)),
    )
    assert_same(outcome(load_pair_counts, path), outcome(row_by_row_counts, csv_path))
    assert_same(outcome(load_counts, path), outcome(row_by_row_counts, path))
    columns["episodes"][1] = 1
    pq.write_table(pa.table(columns), path)
    with pytest.raises(EpisodeFormatError, match=r"c\.parquet:2: column 'in_hand' is 2, above"):
        load_pair_counts(path)
    assert outcome(load_pair_counts, path) == outcome(row_by_row_counts, path)


# -- random tables ------------------------------------------------------------

_VALUES = ["0", "1", "2", "3", "7", "12", " 4", "5 "]
_ODD = ["-1", "x", "", "1_0", "9" * 17, "3.5"]
_NAMES = ["cut", "write", " cut", "pen", "knife", "k\x01", "", "board"]


def _random_table(rng: random.Random) -> str:
    involved = rng.random() < 0.4
    lines = [INVOLVED if involved else HEADER]
    width = 7 if involved else 6
    for _ in range(rng.randint(0, 12)):
        roll = rng.random()
        if roll < 0.05:
            lines.append(rng.choice(["", "  ", ",,,,,", "cut,knife"]))
            continue
        names = [rng.choice(_NAMES[:5] if rng.random() < 0.9 else _NAMES) for _ in range(2)]
        pool = _VALUES if rng.random() < 0.85 else _VALUES + _ODD
        values = [rng.choice(pool) for _ in range(width - 2)]
        if rng.random() < 0.7:  # mostly consistent rows, so later rules are reached
            n = rng.randint(0, 12)
            ks = [rng.randint(0, n) for _ in range(3)]
            values = [str(n), *map(str, ks)] + ([str(max(ks))] if involved else [])
        cells = names + values
        if rng.random() < 0.05:
            cells[rng.randrange(len(cells))] = '"' + cells[0] + '"'
        lines.append(",".join(cells))
    end = rng.choice(["\n", "\r\n", "\r"])
    return end.join(lines) + (end if rng.random() < 0.8 else "")


def test_random_tables_read_as_row_by_row(tmp_path: Path, splitter: str) -> None:
    rng = random.Random(20_261_218)
    path = tmp_path / "t.csv"
    kinds: dict[str, int] = {}
    for _ in range(400):
        path.write_bytes(_random_table(rng).encode("utf-8"))
        old = outcome(row_by_row_counts, path)
        assert_same(outcome(load_pair_counts, path), old)
        kind = old.split(":")[2].split()[0] if isinstance(old, str) else "read"
        kinds[kind] = kinds.get(kind, 0) + 1
    # The random tables reach both outcomes often enough to compare something.
    assert kinds.get("read", 0) > 40 and sum(kinds.values()) - kinds.get("read", 0) > 40


# -- pooling ------------------------------------------------------------------


def test_pooling_sums_pairs_as_the_dense_tables_do(tmp_path: Path, fig4_6: Path) -> None:
    first = write(tmp_path / "a.csv", GOOD)
    second = write(tmp_path / "b.csv", f"{INVOLVED}\nwrite,pen,2,1,0,0,1\nserve,plate,3,0,3,0,3\n")
    episodes = tmp_path / "e.csv"
    write_episodes_csv(thesis_episodes(), episodes)
    for paths in ([first, second], [second, first, fig4_6], [episodes, first, second, first]):
        pooled = load_pair_tables(paths)
        assert isinstance(pooled, PairCounts)
        dense = [
            row_by_row_counts(p) if "e.csv" not in str(p) else thesis_episodes().counts()
            for p in paths
        ]
        expected = dense[0]
        for more in dense[1:]:
            expected = expected + more
        assert_same(pooled.to_table(), expected)
        assert_same(outcome(load_tables, paths), expected)  # type: ignore[arg-type]
        assert pooled.involved_estimated == expected.involved_estimated
        assert pooled.sources == tuple(dict.fromkeys(s for p in paths for s in _sources(p)))
    # The same file twice: every count doubles.
    twice = load_pair_tables([first, first])
    assert isinstance(twice, PairCounts)
    np.testing.assert_array_equal(twice.episodes, 2 * load_pair_counts(first).episodes)


def _sources(path: Path) -> tuple[str, ...]:
    table = load_table(path)
    return table.sources


def test_pooled_counts_stay_exact_near_the_largest_count(tmp_path: Path) -> None:
    big = 2**53
    path = write(tmp_path / "a.csv", f"{HEADER}\ncut,knife,{big},{big - 1},1,0\n")
    pooled = load_pair_tables([path, path, path])
    assert isinstance(pooled, PairCounts)
    assert pooled.episodes.tolist() == [3 * big] and pooled.in_hand.tolist() == [3 * big - 3]


def test_episode_tables_alone_stay_episodes(tmp_path: Path) -> None:
    episodes = tmp_path / "e.csv"
    write_episodes_csv(thesis_episodes(), episodes)
    table = load_pair_tables([episodes])
    assert not isinstance(table, PairCounts)
    assert table.counts().equals(thesis_episodes().counts())


# -- sparse KBs from count tables --------------------------------------------


def _big_table(
    path: Path,
    actions: int,
    objects: int,
    rows: int,
    seed: int = 0,
    rates: tuple[float, float, float] = (0.3, 0.5, 0.1),
) -> Path:
    """A count table of *rows* random pairs over ``actions x objects`` names,
    each criterion met at its rate of *rates*."""
    rng = np.random.default_rng(seed)
    keys = rng.choice(actions * objects, size=rows, replace=False)
    a, o = np.divmod(keys, objects)
    n = rng.integers(1, 30, rows)
    k = [rng.binomial(n, p) for p in rates]
    lines = [HEADER] + [
        f"act{x},obj{y},{m},{k1},{k2},{k3}"
        for x, y, m, k1, k2, k3 in zip(*(v.tolist() for v in (a, o, n, *k)), strict=True)
    ]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _every_answer(kb: KnowledgeBase) -> dict[str, object]:
    """Every pair's values and every action's objects, by name (layout-free)."""
    n_actions, n_objects = len(kb.actions), len(kb.objects)
    action, obj = np.divmod(np.arange(n_actions * n_objects), n_objects)
    values = kb.pair_values(action, obj)
    return {
        "names": (kb.actions, kb.objects),
        "labels": values.labels.tolist(),
        "mean": values.mean.tolist(),
        "lower": values.lower.tolist(),
        "upper": values.upper.tolist(),
        "confidence": values.confidence.tolist(),
        "undecided": values.undecided.tolist(),
        "episodes": values.episodes.tolist(),
        "objects_for": [kb.objects_for(a).to_dict() for a in kb.actions],
    }


@pytest.mark.parametrize("rule", ["bayes", "thesis"])
def test_cli_sparse_build_reads_back_as_the_dense_build(
    tmp_path: Path, fig4_6: Path, rule: str, capsys: pytest.CaptureFixture[str]
) -> None:
    # Involvement so common that the prior makes unseen pairs required too.
    big = _big_table(tmp_path / "big.csv", 30, 80, 300, rates=(0.95, 0.5, 0.1))
    for table in (fig4_6, big):
        sparse, dense = tmp_path / "sparse.nt", tmp_path / "dense.ttl"
        assert (
            main(["build", str(table), "-o", str(sparse), "--layout", "sparse", "--rule", rule])
            == 0
        )
        assert "sparse:" in capsys.readouterr().err
        assert (
            main(["build", str(table), "-o", str(dense), "--layout", "dense", "--rule", rule]) == 0
        )
        assert "undecided pairs" in capsys.readouterr().err
        assert "EvidencePairs" in sparse.read_text(encoding="utf-8")
        back, dense_back = read_kb(sparse), read_kb(dense)
        assert back.layout_ == "sparse" and dense_back.layout_ == "dense"
        direct = KnowledgeBase(rule=rule, layout="dense").fit(load_counts(table))
        assert _every_answer(back) == _every_answer(direct)
        assert _every_answer(dense_back) == _every_answer(direct)


def test_cli_auto_layout_goes_sparse_for_a_large_table(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # About 1,450 x 1,450 names seen: 2 million pairs, 5,000 with evidence.
    big = _big_table(tmp_path / "big.csv", 1500, 1500, 5000, seed=1)
    out = tmp_path / "kb.nt"
    assert main(["build", str(big), "-o", str(out)]) == 0
    assert "sparse: 5,000 pairs stored" in capsys.readouterr().err
    kb = read_kb(out, trust=True)
    assert kb.layout_ == "sparse" and len(kb.pair_counts_) == 5000
    fitted = KnowledgeBase().fit(big)
    assert fitted.layout_ == "sparse"
    assert fitted.pair_counts_.equals(load_pair_counts(big))
    n_objects = len(kb.objects)
    assert len(kb.actions) * n_objects > 1_000_000
    a, o = np.divmod(np.arange(0, len(kb.actions) * n_objects, 997), n_objects)
    np.testing.assert_array_equal(kb.pair_values(a, o).mean, fitted.pair_values(a, o).mean)


def test_partitioned_count_tables_are_pooled_pairs(tmp_path: Path, dask_client: object) -> None:
    from semkg.partitioned import fit_partitioned

    files = [_big_table(tmp_path / f"day{i}.csv", 40, 60, 200, seed=i) for i in range(3)]
    kb = fit_partitioned(KnowledgeBase(layout="sparse"), files, client=dask_client)
    single = KnowledgeBase(layout="sparse").fit(files)
    assert kb.equals(single) and kb.layout_ == "sparse"
    expected = (
        row_by_row_counts(files[0]) + row_by_row_counts(files[1]) + row_by_row_counts(files[2])
    )
    assert_same(kb.pair_counts_.to_table(), expected)


def test_layout_is_a_build_option(tmp_path: Path, fig4_6: Path) -> None:
    with pytest.raises(SystemExit):
        main(["build", str(fig4_6), "-o", str(tmp_path / "kb.nt"), "--layout", "packed"])
