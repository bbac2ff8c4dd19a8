"""Partitioned builds: files counted on dask workers equal the single-process build.

A ``LocalCluster`` (threads, 127.0.0.1) is started once for the module; the
inputs are the thesis study cut into files of the three formats.
"""

from __future__ import annotations

import csv
import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from semkg.cli import main
from semkg.data import thesis_episodes
from semkg.episodes import write_episodes_csv
from semkg.errors import EpisodeFormatError, MissingExtraError
from semkg.kb import KnowledgeBase
from semkg.rdf import write_kb
from semkg.tables import expand_inputs, load_episodes, load_tables

from .conftest import DATA

distributed = pytest.importorskip("distributed")
pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

from semkg.partitioned import fit_partitioned  # noqa: E402  (after the skips)

Rows = list[dict[str, str]]


@pytest.fixture(scope="module")
def rows(tmp_path_factory: pytest.TempPathFactory) -> Rows:
    path = tmp_path_factory.mktemp("thesis") / "all.csv"
    write_episodes_csv(thesis_episodes(), path)
    with path.open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def write_table(path: Path, rows: Rows) -> Path:
    """*rows* as CSV, JSON Lines or Parquet, by the suffix of *path*."""
    columns = list(rows[0])
    if path.suffix == ".csv":
        with path.open("w", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, fieldnames=columns, lineterminator="\n")
            writer.writeheader()
            writer.writerows(rows)
    elif path.suffix == ".jsonl":
        path.write_text("".join(json.dumps(r) + "\n" for r in rows), encoding="utf-8")
    else:
        pq.write_table(pa.table({c: [r[c] for r in rows] for c in columns}), path)
    return path


def split_by_episode(rows: Rows, parts: int) -> list[Rows]:
    """*rows* in *parts* runs of whole episodes (an episode stays in one file)."""
    episodes = list(dict.fromkeys(r["episode"] for r in rows))
    cuts = np.array_split(np.arange(len(episodes)), parts)
    chunks = []
    for cut in cuts:
        wanted = {episodes[i] for i in cut}
        chunks.append([r for r in rows if r["episode"] in wanted])
    return chunks


@pytest.fixture()
def files(rows: Rows, tmp_path: Path) -> list[Path]:
    suffixes = [".csv", ".jsonl", ".parquet", ".parquet", ".csv"]
    return [
        write_table(tmp_path / f"part{i}{suffix}", chunk)
        for i, (suffix, chunk) in enumerate(zip(suffixes, split_by_episode(rows, 5), strict=True))
    ]


def without_times(path: Path) -> str:
    return re.sub(r'"\d{4}-\d\d-\d\dT[^"]*"', '"TIME"', path.read_text(encoding="utf-8"))


@pytest.mark.parametrize(
    "params",
    [
        {},
        {"prior": "uniform", "action_prior": "uniform"},
        {"taxonomy": DATA / "taxonomy.csv", "pseudo_counts": {("cut the apple", "knife"): (2, 1)}},
    ],
    ids=["defaults", "flat-prior", "taxonomy-pseudo-counts"],
)
def test_partitioned_equals_single_process(
    dask_client: object, files: list[Path], tmp_path: Path, params: dict[str, object]
) -> None:
    single = KnowledgeBase(**params).fit(files)
    parted = fit_partitioned(KnowledgeBase(**params), files, client=dask_client)
    assert single.temperatures_.source == "cross-validation"
    assert parted.equals(single)
    assert parted.temperatures_ == single.temperatures_
    assert parted.objects == single.objects and parted.actions == single.actions
    assert np.array_equal(parted.type_counts_, single.type_counts_)
    write_kb(single, tmp_path / "single.ttl")
    write_kb(parted, tmp_path / "parted.ttl")
    assert without_times(tmp_path / "parted.ttl") == without_times(tmp_path / "single.ttl")


def test_partitioned_unchanged_by_file_order_of_rows(
    dask_client: object, rows: Rows, tmp_path: Path
) -> None:
    # Rows shuffled inside the files: same KB as the single process on the same files.
    chunks = split_by_episode(rows, 3)
    rng = np.random.default_rng(1)
    files = [
        write_table(tmp_path / f"s{i}.parquet", [chunk[j] for j in rng.permutation(len(chunk))])
        for i, chunk in enumerate(chunks)
    ]
    assert fit_partitioned(KnowledgeBase(), files, client=dask_client).equals(
        KnowledgeBase().fit(files)
    )


def test_count_tables_are_pooled_like_the_single_process(
    dask_client: object, files: list[Path]
) -> None:
    inputs = [*files[:2], DATA / "fig4_6_counts.csv"]
    single = KnowledgeBase().fit(inputs)
    parted = fit_partitioned(KnowledgeBase(), inputs, client=dask_client)
    assert parted.equals(single) and parted.episodes_ is None


def test_errors_are_the_single_process_errors(
    dask_client: object, rows: Rows, files: list[Path], tmp_path: Path
) -> None:
    shared = write_table(tmp_path / "again.parquet", rows[:3])
    with pytest.raises(EpisodeFormatError) as single:
        load_tables([*files, shared])
    with pytest.raises(EpisodeFormatError) as parted:
        fit_partitioned(KnowledgeBase(), [*files, shared], client=dask_client)
    assert str(parted.value) == str(single.value)
    assert "occurs in more than one input" in str(single.value)

    bad = [dict(r) for r in rows[:20]]
    bad[4]["moved"] = "yes"
    broken = write_table(tmp_path / "broken.csv", bad)
    with pytest.raises(EpisodeFormatError, match=r"broken\.csv:6: column 'moved'") as err:
        fit_partitioned(KnowledgeBase(), [files[0], broken, shared], client=dask_client)
    assert "found 'yes'" in str(err.value)


def test_cli_scheduler_writes_the_single_process_kb(
    dask_client: object, files: list[Path], tmp_path: Path
) -> None:
    folder = files[0].parent
    single, parted = tmp_path / "single.ttl", tmp_path / "parted.ttl"
    assert main(["build", str(folder), "-o", str(single)]) == 0
    address = dask_client.scheduler.address  # type: ignore[attr-defined]
    assert main(["build", str(folder / "part*"), "-o", str(parted), "--scheduler", address]) == 0
    assert without_times(parted) == without_times(single)


@pytest.mark.slow
def test_cli_local_worker_processes_write_the_single_process_kb(
    files: list[Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # --workers N starts its own cluster of worker processes on 127.0.0.1 and
    # stops it; relative inputs reach the workers as absolute paths.
    folder = files[0].parent
    monkeypatch.chdir(folder.parent)
    single, parted = tmp_path / "single.ttl", tmp_path / "parted.ttl"
    assert main(["build", folder.name, "-o", str(single)]) == 0
    assert main(["build", folder.name, "-o", str(parted), "--workers", "2"]) == 0
    assert without_times(parted) == without_times(single)


def test_cli_refuses_an_unreachable_scheduler(files: list[Path], tmp_path: Path) -> None:
    out = tmp_path / "kb.ttl"
    code = main(["build", str(files[0]), "-o", str(out), "--scheduler", "tcp://127.0.0.1:9"])
    assert code == 1 and not out.exists()


# -- the readers the partitions use ------------------------------------------


def test_parquet_reads_as_csv(rows: Rows, tmp_path: Path) -> None:
    a = load_episodes(write_table(tmp_path / "a.csv", rows))
    b = load_episodes(write_table(tmp_path / "a.parquet", rows))
    for name in ("episode_ids", "actions", "objects", "participants", "scenes"):
        assert getattr(a, name) == getattr(b, name)
    assert np.array_equal(a.action_index, b.action_index)
    assert np.array_equal(a.present, b.present) and np.array_equal(a.flags, b.flags)


def test_parquet_typed_columns(tmp_path: Path) -> None:
    table = pa.table(
        {
            "episode": ["e1", "e1", "e2"],
            "action": ["cut", "cut", "cut"],
            "object": ["knife", "apple", "knife"],
            "in_hand": pa.array([True, False, None], pa.bool_()),
            "moved": pa.array([1, 0, 1], pa.int8()),
            "state_changed": pa.array(["0", "1", "false"]).dictionary_encode(),
        }
    )
    pq.write_table(table, tmp_path / "t.parquet")
    with pytest.raises(EpisodeFormatError, match=r"t\.parquet:3: column 'in_hand' must be 0, 1"):
        load_episodes(tmp_path / "t.parquet")
    table = table.set_column(3, "in_hand", pa.array([True, False, False]))
    pq.write_table(table, tmp_path / "t.parquet")
    episodes = load_episodes(tmp_path / "t.parquet")
    assert episodes.counts().involved.tolist() == [[2, 1]]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda r: r[6].update(in_hand="2"), "column 'in_hand' must be 0, 1, true or false"),
        (lambda r: r[8].update(action="other"), "has action 'other' here but"),
        (lambda r: r.insert(9, dict(r[8])), "duplicate row for episode"),
        (lambda r: r[4].update(object="a\x00b"), "control character U+0000"),
        (lambda r: r[4].update(episode=""), "column 'episode' is empty"),
        (lambda r: r[3].update(unmeasured="in_hand", in_hand="1"), "in_hand is 1 but the row"),
    ],
    ids=["flag", "two-actions", "duplicate", "control", "empty", "unmeasured"],
)
def test_parquet_errors_name_the_row_as_csv_does(
    rows: Rows, tmp_path: Path, change: object, message: str
) -> None:
    changed = [dict(r, unmeasured="") for r in rows[:30]]
    change(changed)  # type: ignore[operator]
    errors = []
    for suffix in (".csv", ".parquet"):
        with pytest.raises(EpisodeFormatError) as err:
            load_episodes(write_table(tmp_path / f"bad{suffix}", changed))
        errors.append(str(err.value))
    assert message in errors[0]
    # The same message; the CSV line counts the header, the Parquet row does not.
    expected = re.sub(
        r"(bad)\.csv:(\d+):|on line (\d+)",
        lambda m: f"bad.parquet:{int(m[2]) - 1}:" if m[1] else f"on row {int(m[3]) - 1}",
        errors[0],
    )
    assert errors[1] == expected


def test_not_parquet_and_missing_pyarrow(
    rows: Rows, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    good = write_table(tmp_path / "a.parquet", rows[:5])
    broken = tmp_path / "b.parquet"
    data = good.read_bytes()
    broken.write_bytes(data[:4] + b"\0" * 64 + data[-4:])
    with pytest.raises(EpisodeFormatError, match=r"b\.parquet: not a readable Parquet file"):
        load_episodes(broken)
    twice = pa.Table.from_arrays(
        [pa.array(["pen"]), pa.array(["paper"]), pa.array(["1"]), pa.array(["1"])],
        names=["action", "object", "episodes", "episodes"],
    )
    pq.write_table(twice, tmp_path / "twice.parquet")
    with pytest.raises(EpisodeFormatError, match="twice.parquet:1: column 'episodes' appears"):
        load_tables([tmp_path / "twice.parquet"])
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    with pytest.raises(MissingExtraError) as err:
        load_episodes(good)
    assert str(err.value).endswith(
        "reading Parquet needs the 'parquet' extra: python -m pip install 'semkg[parquet]'"
    )


def test_folders_and_patterns(files: list[Path], tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("not a table", encoding="utf-8")
    assert expand_inputs([tmp_path]) == sorted(files)
    assert expand_inputs([str(tmp_path / "*.parquet")]) == sorted(
        f for f in files if f.suffix == ".parquet"
    )
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(EpisodeFormatError, match="the folder holds no .csv, .jsonl, .parquet"):
        expand_inputs([empty])
    with pytest.raises(EpisodeFormatError, match=r"day\*\.csv: no file matches this pattern"):
        expand_inputs([str(tmp_path / "day*.csv")])
    assert KnowledgeBase().fit([tmp_path]).equals(KnowledgeBase().fit(files))


@pytest.mark.parametrize("blank", [("participant",), ("participant", "scene")])
def test_other_calibration_groups(
    dask_client: object, rows: Rows, tmp_path: Path, blank: tuple[str, ...]
) -> None:
    # Without participants the folds go by scene, without both by episode.
    changed = [dict(r, **dict.fromkeys(blank, "")) for r in rows]
    files = [
        write_table(tmp_path / f"g{i}.parquet", chunk)
        for i, chunk in enumerate(split_by_episode(changed, 3))
    ]
    single = KnowledgeBase().fit(files)
    assert single.temperatures_.source == "cross-validation"
    assert fit_partitioned(KnowledgeBase(), files, client=dask_client).equals(single)
