"""Tests of semkg.datasets: EPIC-KITCHENS and ALFRED readers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from semkg.data import thesis_episodes
from semkg.datasets import DatasetKind, detect_kind, load_dataset, read_alfred, read_epic
from semkg.datasets.alfred import subgoal_flags
from semkg.episodes import EpisodeSet, write_episodes_csv
from semkg.errors import EpisodeFormatError, ParameterError

from .conftest import DATA, SHARED_DATA, write


def _flags(episodes, episode, obj):
    return tuple(episodes.flags[episodes.episode_ids.index(episode), episodes.objects.index(obj)])


@pytest.mark.parametrize(
    "path", [DATA / "epic_official" / "EPIC_100_tiny.csv", DATA / "epic_compact.csv"]
)
def test_epic_layouts_agree(path: Path) -> None:
    episodes = read_epic(path)
    assert episodes.episode_ids == ("P01_01_0", "P01_01_1", "P02_01_0")
    assert episodes.actions == ("cut", "take")
    assert set(episodes.objects) == {"onion", "knife", "plate"}
    assert _flags(episodes, "P01_01_0", "knife") == (True, False, False)
    assert episodes.participants[2] == "P02" and episodes.scenes[2] == "P02_01"
    # kitchen P01 has onion, knife, plate; kitchen P02 only the knife
    present = {o for j, o in enumerate(episodes.objects) if episodes.present[2, j]}
    assert present == {"knife"}
    assert episodes.present[1].all()
    assert detect_kind(path) is DatasetKind.EPIC


def test_epic_universes_and_criterion() -> None:
    path = DATA / "epic_compact.csv"
    assert read_epic(path, universe="all").present.all()
    video = read_epic(path, universe="video")
    assert video.present[0].all()
    moved = read_epic(path, criterion="moved")
    assert _flags(moved, "P01_01_0", "knife") == (False, True, False)
    with pytest.raises(ParameterError):
        read_epic(path, universe="kitchen")


def test_epic_errors(tmp_path: Path) -> None:
    official = (DATA / "epic_official" / "EPIC_100_tiny.csv").read_text()
    alone = write(tmp_path / "EPIC_100_validation.csv", official)
    with pytest.raises(EpisodeFormatError, match="class file"):
        read_epic(alone)
    bad = write(tmp_path / "bad.csv", "participant_id,video_id\nP01,P01_01\n")
    with pytest.raises(EpisodeFormatError, match="not an EPIC"):
        read_epic(bad)


def test_alfred_flags() -> None:
    # Heating as an observer sees it: the microwave opened and filled (state
    # changed), the apple put in and taken out (in hand, moved); the apple's
    # temperature is not seen, and the subgoal's name is not used.
    flags = subgoal_flags(
        "Apple",
        "Apple",
        [
            ("OpenObject", "Microwave", ""),
            ("PutObject", "Apple", "Microwave"),
            ("PickupObject", "Apple", ""),
        ],
    )
    assert flags == {"Apple": (True, True, False), "Microwave": (False, False, True)}
    # Picking up leaves the object in hand at the end: held_after alone marks it.
    assert subgoal_flags("", "Mug", []) == {"Mug": (True, False, False)}


def test_alfred_flags_do_not_read_the_label() -> None:
    """Two subgoals with the same observed interactions get the same flags
    whatever their high-level action and arguments."""
    rows = (
        "split,trial_id,task_type,high_idx,action,args,held_before,held_after,objects_involved,"
        "low_interactions,high_desc\n"
        "train,t1,x,1,HeatObject,apple,Apple,Apple,Apple;Microwave,"
        "OpenObject:Microwave;PutObject:Apple>Microwave;PickupObject:Apple,heat\n"
        "train,t2,x,1,CoolObject,apple,Apple,Apple,Apple;Microwave,"
        "OpenObject:Microwave;PutObject:Apple>Microwave;PickupObject:Apple,cool\n"
    )
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        path = write(Path(folder) / "subgoals.csv", rows)
        episodes = read_alfred(path)
    assert episodes.splits == ("train", "train")
    np.testing.assert_array_equal(episodes.flags[0], episodes.flags[1])


@pytest.mark.parametrize("layout", ["json", "csv"])
def test_alfred_layouts_agree(layout: str) -> None:
    if layout == "json":
        episodes = read_alfred(DATA / "alfred_traj")
    else:
        episodes = read_alfred(
            DATA / "alfred_subgoals.csv", trajectories=DATA / "alfred_trajectories.csv"
        )
    # GotoLocation and NoOp subgoals are dropped
    assert set(episodes.actions) == {"PickupObject", "SliceObject", "HeatObject"}
    assert _flags(episodes, "trial_T1:3", "Knife") == (True, False, False)
    assert _flags(episodes, "trial_T1:3", "Apple") == (False, False, True)
    assert _flags(episodes, "trial_T2:1", "Microwave") == (False, False, True)
    assert _flags(episodes, "trial_T2:1", "Apple") == (True, True, False)
    e = episodes.episode_ids.index("trial_T1:3")
    assert episodes.scenes[e] == "FloorPlan1"
    # the microwave was never used in FloorPlan1: absent there, not "not involved"
    assert not episodes.present[e, episodes.objects.index("Microwave")]


def test_alfred_json_tracks_the_held_object() -> None:
    episodes = read_alfred(DATA / "alfred_traj" / "trial_T2" / "traj_data.json")
    assert episodes.episode_ids == ("trial_T2:0", "trial_T2:1")
    assert _flags(episodes, "trial_T2:0", "Apple") == (True, True, False)


def test_alfred_errors(tmp_path: Path) -> None:
    with pytest.raises(EpisodeFormatError, match="no traj_data.json"):
        read_alfred(tmp_path)
    with pytest.raises(EpisodeFormatError, match="not an ALFRED"):
        read_alfred(write(tmp_path / "traj_data.json", '{"plan": 3}'))
    with pytest.raises(EpisodeFormatError, match="not an ALFRED"):
        read_alfred(write(tmp_path / "x.csv", "a,b\n1,2\n"))
    with pytest.raises(ParameterError):
        read_alfred(DATA / "alfred_traj", universe="house")


def test_load_dataset_detects_and_pools() -> None:
    pooled = load_dataset([DATA / "epic_compact.csv", DATA / "alfred_traj"])
    assert len(pooled) == 3 + 4
    assert detect_kind(DATA / "fig4_6_counts.csv") is DatasetKind.TABLE
    assert detect_kind(DATA / "alfred_traj") is DatasetKind.ALFRED
    with pytest.raises(EpisodeFormatError, match="cannot be pooled"):
        load_dataset([DATA / "fig4_6_counts.csv", DATA / "epic_compact.csv"])


def _shared(name: str) -> Path:
    path = SHARED_DATA / name
    if not path.exists():
        pytest.skip(f"shared data extract {path} is not available (it lives beside the clone)")
    return path


def test_shared_epic100_extract() -> None:
    episodes = read_epic(_shared("epic100/segments.csv"))
    assert (len(episodes), len(episodes.actions), len(episodes.objects)) == (38691, 94, 267)
    assert len(set(episodes.participants)) == 32
    assert episodes.involved.sum(axis=1).min() >= 1


def test_shared_epic55_extract() -> None:
    episodes = read_epic(_shared("epic55/segments.csv"))
    assert (len(episodes), len(episodes.actions)) == (28472, 119)
    assert "Nothing" not in episodes.objects


def test_shared_alfred_extract() -> None:
    episodes = read_alfred(_shared("alfred/subgoals.csv"))
    assert (len(episodes), len(episodes.actions), len(episodes.objects)) == (24492, 7, 85)
    counts = dict(zip(episodes.actions, np.bincount(episodes.action_index).tolist(), strict=False))
    assert counts["PickupObject"] == 10286 and counts["SliceObject"] == 1001
    assert all(episodes.scenes)


def test_shared_alfred_slicing_requires_a_cutting_tool() -> None:
    from semkg.kb import KnowledgeBase

    episodes = read_alfred(_shared("alfred/subgoals.csv"))
    kb = KnowledgeBase(taxonomy=DATA / "alfred_taxonomy.csv").fit(episodes)
    assert kb.label("SliceObject", "Knife").value == "optional"
    assert kb.label("SliceObject", "ButterKnife").value == "optional"
    assert kb.label("SliceObject", "CuttingTool").value == "required"


def test_a_folder_of_episode_tables_is_read_as_tables(tmp_path: Path) -> None:
    # Only a directory holding traj_data.json files is ALFRED; any other is
    # a folder of tables, as semkg build reads it.
    episodes = thesis_episodes()
    days = tmp_path / "days"
    days.mkdir()
    write_episodes_csv(episodes, days / "all.csv")
    assert detect_kind(days) is DatasetKind.TABLE
    loaded = load_dataset(days)
    assert isinstance(loaded, EpisodeSet) and len(loaded) == len(episodes)
