"""Manifest / folder -> episodes: the map-reduce, its scale-out and its refusals."""

from __future__ import annotations

import csv
import logging
import shutil
from pathlib import Path

import numpy as np
import pytest

from semkg.cli import main
from semkg.errors import IngestError
from semkg.ingest import (
    EPISODE_COLUMNS,
    BagFormat,
    IngestConfig,
    PoseStream,
    discover_recordings,
    ingest,
    load_config,
    load_manifest,
    write_episodes,
    write_recording,
)
from semkg.ingest.accuracy import read_episodes, score_flags
from semkg.simulate import simulate_study


@pytest.fixture(scope="session")
def small_study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two participants, all actions and setups (30 bags), seed 1 (thresholds were tuned on 0)."""
    return simulate_study(tmp_path_factory.mktemp("study"), seed=1, participants=2)


@pytest.fixture(scope="session")
def small_result(small_study: Path) -> list[tuple[str, ...]]:
    return [row.as_csv() for row in ingest(small_study).rows]


def _copy(study: Path, tmp_path: Path) -> Path:
    target = tmp_path / "copy"
    shutil.copytree(study.parent, target)
    return target


def test_accuracy_on_unseen_seed(small_study: Path) -> None:
    detected = ingest(small_study).rows
    scores = score_flags(detected, read_episodes(small_study.parent / "ground_truth.csv"))
    assert scores["moved"].recall >= 0.9 and scores["moved"].precision >= 0.9
    assert scores["in_hand"].recall >= 0.85 and scores["in_hand"].precision >= 0.9
    assert scores["state_changed"].recall >= 0.9 and scores["state_changed"].precision >= 0.9


def test_output_is_the_episodes_table(small_study: Path, tmp_path: Path) -> None:
    out = tmp_path / "episodes.csv"
    assert main(["ingest", str(small_study), "-o", str(out), "--no-progress"]) == 0
    with out.open() as handle:
        rows = list(csv.reader(handle))
    assert tuple(rows[0]) == EPISODE_COLUMNS
    assert len(rows) == 1 + 30 * 11
    assert {r[3] for r in rows[1:]} == {"0", "1"}
    assert rows[1][:3] == ["p01_s1_cut_the_apple", "cut the apple", "TV"]
    assert not list(tmp_path.glob(".*.tmp"))


def test_folder_without_manifest_uses_file_names(
    small_study: Path, tmp_path: Path, small_result: list[tuple[str, ...]]
) -> None:
    folder = _copy(small_study, tmp_path)
    (folder / "manifest.csv").unlink()
    jobs = discover_recordings(folder)
    assert len(jobs) == 30 and jobs[0].participant == "p01" and jobs[0].scene == "s1"
    assert [row.as_csv() for row in ingest(folder).rows] == small_result


def test_local_workers_equal_single_process(
    small_study: Path, small_result: list[tuple[str, ...]]
) -> None:
    assert [row.as_csv() for row in ingest(small_study, workers=2).rows] == small_result


def test_dask_cluster_equals_single_process(
    small_study: Path, small_result: list[tuple[str, ...]]
) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1, processes=False, host="127.0.0.1", protocol="tcp", dashboard_address=None
    ) as cluster:
        rows = ingest(small_study, scheduler=cluster.scheduler_address).rows
    assert [row.as_csv() for row in rows] == small_result


def test_missing_recording(
    small_study: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    folder = _copy(small_study, tmp_path)
    (folder / "p02_s3_turn_on_the_TV.bag").unlink()
    with pytest.raises(
        IngestError,
        match=r"manifest.csv: line \d+: recording .*p02_s3_turn_on_the_TV.bag not found",
    ):
        ingest(folder)
    out = tmp_path / "episodes.csv"
    assert main(["ingest", str(folder), "-o", str(out), "--no-progress"]) == 1
    assert not out.exists()
    with caplog.at_level(logging.WARNING):
        result = ingest(folder, keep_going=True)
    assert result.recordings == 29 and len(result.failures) == 1
    assert "p02_s3_turn_on_the_TV.bag" in caplog.text


def test_corrupt_bag_keep_going(
    small_study: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = _copy(small_study, tmp_path)
    victim = folder / "p01_s2_refill_the_glass.bag"
    victim.write_bytes(victim.read_bytes()[:5000])
    out = tmp_path / "episodes.csv"
    assert main(["ingest", str(folder), "-o", str(out), "--no-progress"]) == 1
    assert "p01_s2_refill_the_glass.bag" in capsys.readouterr().err and not out.exists()
    assert main(["ingest", str(folder), "-o", str(out), "--no-progress", "--keep-going"]) == 0
    assert len(read_episodes(out)) == 29 * 11


def test_configured_object_missing_is_reported(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    t = 1.7e9 + np.arange(0.0, 2.0, 1 / 90)
    still = PoseStream(t, np.zeros((t.size, 3)))
    write_recording(tmp_path / "p1_s1_cut_the_apple.bag", {"knife": still, "hand_right": still})
    write_recording(
        tmp_path / "p2_s1_cut_the_apple.bag", {"knife": still, "apple": still, "hand_right": still}
    )
    config = IngestConfig(objects=("knife", "apple"))
    with caplog.at_level(logging.WARNING):
        rows = ingest(tmp_path, config=config).rows
    assert [r.object for r in rows] == ["knife", "apple", "knife"]
    assert "p1_s1_cut_the_apple.bag: configured objects missing: apple" in caplog.text


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("path,action,room\nx.bag,cut the apple,k\n", "line 1: unknown column 'room'"),
        ("path,participant\nx.bag,p1\n", "line 1: missing column 'action'"),
        ("path,action\n,cut the apple\n", "line 2: empty path"),
        ("path,action\nx.bag\n", "line 2: expected 2 fields"),
        ("", "empty manifest"),
    ],
)
def test_bad_manifest(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "manifest.csv"
    path.write_text(text)
    with pytest.raises(IngestError, match=message):
        load_manifest(path)


def test_missing_manifest(tmp_path: Path) -> None:
    with pytest.raises(IngestError, match="manifest.csv: manifest not found"):
        load_manifest(tmp_path / "manifest.csv")


def test_unknown_action_in_file_name(tmp_path: Path) -> None:
    t = 1.7e9 + np.arange(0.0, 1.0, 1 / 90)
    write_recording(
        tmp_path / "p1_s1_juggle_the_apple.bag", {"apple": PoseStream(t, np.zeros((t.size, 3)))}
    )
    with pytest.raises(
        IngestError, match="p1_s1_juggle_the_apple.bag: unknown action 'juggle_the_apple'"
    ):
        ingest(tmp_path)
    (tmp_path / "p1_s1_juggle_the_apple.bag").rename(tmp_path / "apple.bag")
    with pytest.raises(IngestError, match="apple.bag: file name does not follow"):
        ingest(tmp_path)


def test_duplicate_episode(tmp_path: Path) -> None:
    (tmp_path / "a.bag").write_bytes(b"")
    (tmp_path / "manifest.csv").write_text("path,action\na.bag,cut\na.bag,cut\n")
    with pytest.raises(IngestError, match="line 3: episode 'a' listed twice"):
        ingest(tmp_path / "manifest.csv")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("objects = [\n", "not valid TOML"),
        ("colour = 'red'\n", "unknown key 'colour'"),
        ("objects = 'knife'\n", "'objects' must be a list"),
        ("[detection]\ngrasp_radius = 0.1\n", "unknown \\[detection\\] key 'grasp_radius'"),
        (
            "[detection]\nmoved_floor = -1.0\n",
            "\\[detection\\] moved_floor must be a finite number",
        ),
        ("[topics]\nknife = 3\n", "\\[topics\\] must map names"),
    ],
)
def test_bad_toml(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "topics.toml"
    path.write_text(text)
    with pytest.raises(IngestError, match=f"topics.toml: {message}"):
        load_config(path)


def test_toml_config(tmp_path: Path) -> None:
    path = tmp_path / "topics.toml"
    path.write_text(
        'objects = ["knife"]\ntf_topics = ["/tf", "/mocap/tf"]\n[topics]\nknife = "/vicon/knife"\n'
        "[detection]\ngrasp_distance = 0.5\n"
    )
    config = load_config(path)
    assert (
        config.pose_topic("knife") == "/vicon/knife"
        and config.name_of_topic("/vicon/knife") == "knife"
    )
    assert config.detection.grasp_distance == 0.5 and config.tf_topics == ("/tf", "/mocap/tf")
    assert load_config(None) == IngestConfig()


def test_unreachable_scheduler(small_study: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("distributed")
    monkeypatch.setattr("semkg.ingest.pipeline._CONNECT_TIMEOUT", "1s")
    with pytest.raises(IngestError, match="cannot connect to the dask scheduler"):
        ingest(small_study, scheduler="tcp://127.0.0.1:9")


def test_write_episodes_is_atomic(tmp_path: Path) -> None:
    out = tmp_path / "e.csv"
    write_episodes(out, [])
    assert out.read_text() == ",".join(EPISODE_COLUMNS) + "\n"


def test_formats_give_the_same_flags(tmp_path: Path) -> None:
    tables = []
    for fmt in BagFormat:
        manifest = simulate_study(
            tmp_path / fmt.value,
            fmt=fmt,
            seed=5,
            participants=[1],
            actions=["turn on the TV"],
            scenes=[1, 2],
        )
        tables.append([row.as_csv() for row in ingest(manifest).rows])
    assert tables[0] == tables[1] == tables[2]


def test_progress_callback(small_study: Path) -> None:
    calls: list[tuple[int, int]] = []
    ingest(small_study, progress=lambda done, total: calls.append((done, total)))
    assert calls == [(i, 30) for i in range(1, 31)]
