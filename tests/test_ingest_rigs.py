"""Recordings made without semkg in mind: hands by name, names checked, nothing silent."""

from __future__ import annotations

import logging
import warnings
from pathlib import Path

import numpy as np
import pytest

from semkg.cli import main
from semkg.errors import IngestError
from semkg.ingest import BagFormat, IngestConfig, PoseLayout, PoseStream, ingest, write_recording
from semkg.ingest.accuracy import read_episodes, score_flags
from semkg.ingest.names import is_hand_name, words
from semkg.rdf import read_kb
from semkg.simulate.hard import HARD_CASES, simulate_hard_case, simulate_hard_cases

HANDS = ["HandLeft", "HandRight", "left_hand", "r_hand", "hand_r", "l_wrist", "RightHand",
         "/hand/right/pose", "LeftHand_1", "lhand", "vrpn_client_node/RightHand/pose",
         "hand_left", "Hand"]  # fmt: skip
NOT_HANDS = ["hand_mixer", "Handle", "handbook", "Whisk", "Bowl", "HandTowel", "shorthand",
             "knife_handle", "left_shelf", "wristwatch"]  # fmt: skip


@pytest.mark.parametrize("name", HANDS)
def test_hand_names(name: str) -> None:
    assert is_hand_name(name), words(name)


@pytest.mark.parametrize("name", NOT_HANDS)
def test_object_names_that_mention_hands(name: str) -> None:
    assert not is_hand_name(name), words(name)


def _rig(seed: int = 0, case: str = "carry") -> tuple[dict[str, PoseStream], dict[str, bool]]:
    """One OptiTrack-like recording (236 Hz, HandLeft / HandRight) and its in_hand truth."""
    rng = np.random.default_rng(seed)
    episode, poses = simulate_hard_case(case, rng)
    renamed = {}
    for name, stream in poses.items():
        if name in episode.hands:
            name = "HandLeft" if name == list(episode.hands)[0] else "HandRight"
        renamed[name] = stream
    return renamed, {o: t[0] for o, t in episode.truth.items()}


def _write(folder: Path, poses: dict[str, PoseStream], fmt: BagFormat = BagFormat.ROS1,
           name: str = "take1", **kwargs: object) -> Path:  # fmt: skip
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / (f"{name}.bag" if fmt is BagFormat.ROS1 else name)
    write_recording(path, poses, fmt=fmt, layout=PoseLayout.TF, **kwargs)  # type: ignore[arg-type]
    manifest = folder / "manifest.csv"
    if not manifest.exists():
        manifest.write_text("path,action\n", encoding="utf-8")
    with manifest.open("a", encoding="utf-8") as handle:
        handle.write(f"{path.name},whisk the eggs\n")
    return manifest


@pytest.mark.parametrize("fmt", list(BagFormat))
def test_hands_found_without_configuration(tmp_path: Path, fmt: BagFormat) -> None:
    poses, truth = _rig(1, "steadied")
    result = ingest(_write(tmp_path, poses, fmt))
    assert result.hands == ("HandLeft", "HandRight")
    assert result.objects == ("Bowl", "Whisk")
    assert {r.object: r.in_hand for r in result.rows} == truth == {"Bowl": True, "Whisk": True}


def test_cli_summary_names_hands_and_objects(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    poses, _ = _rig(2)
    manifest = _write(tmp_path, poses)
    assert main(["ingest", str(manifest), "-o", str(tmp_path / "e.csv")]) == 0
    err = capsys.readouterr().err
    assert "hands: HandLeft, HandRight; objects: Bottle" in err
    # Not a terminal: one plain progress line per recording, no blank line.
    assert "semkg: ingest 1/1" in err
    assert "\n\n" not in err and not err.startswith("\n")


def test_verbose_prints_what_was_detected(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    poses, _ = _rig(3, "steadied")
    manifest = _write(tmp_path, poses)
    assert main(["ingest", str(manifest), "-o", str(tmp_path / "e.csv"), "-v"]) == 0
    assert "take1.bag: hands HandLeft, HandRight; objects Bowl, Whisk" in caplog.text
    assert "Bowl: in_hand (steadied by HandLeft" in caplog.text
    assert "Whisk: in_hand moved (carried by HandRight" in caplog.text
    assert "gaps bridged" in caplog.text
    # The level is restored: a later run without -v logs no summaries.
    caplog.clear()
    assert main(["ingest", str(manifest), "-o", str(tmp_path / "f.csv")]) == 0
    assert "steadied by" not in caplog.text


def test_no_hand_stream_stops_and_lists_frames(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    poses, _ = _rig(4)
    poses["Glove_A"] = poses.pop("HandLeft")
    poses["Glove_B"] = poses.pop("HandRight")
    manifest = _write(tmp_path, poses)
    out = tmp_path / "e.csv"
    assert main(["ingest", str(manifest), "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert "no hand stream" in err and "present: Bottle, Glove_A, Glove_B" in err
    assert "--no-hands" in err and not out.exists()
    assert main(["ingest", str(manifest), "-o", str(out), "--no-hands"]) == 0
    err = capsys.readouterr().err
    assert "in_hand not measured" in caplog.text and "hands: none (--no-hands)" in err
    # Without hands the gloves are objects: nothing says they are hands.
    rows = read_episodes(out)
    assert {r.object for r in rows} == {"Bottle", "Glove_A", "Glove_B"}
    assert not any(r.in_hand for r in rows)
    # ... and the KB built from that table says in_hand was not measured.
    kb_file = tmp_path / "kb.ttl"
    assert main(["build", str(out), "-o", str(kb_file)]) == 0
    kb = read_kb(kb_file)
    assert kb.counts_.unmeasured == ("in_hand",)
    assert 'semkg:unmeasuredCriterion "in_hand"' in kb_file.read_text(encoding="utf-8")


def test_unlisted_hand_is_neither_hand_nor_object(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    poses, _ = _rig(17)
    manifest = _write(tmp_path, poses)
    with caplog.at_level(logging.INFO, logger="semkg.ingest"):
        result = ingest(manifest, config=IngestConfig(hands=("HandRight",)))
    assert result.hands == ("HandRight",) and result.objects == ("Bottle",)
    assert "objects Bottle; not read: HandLeft" in caplog.text


def test_hand_frames_are_never_objects_with_no_hands(tmp_path: Path) -> None:
    poses, _ = _rig(5)
    result = ingest(_write(tmp_path, poses), config=IngestConfig(measure_hands=False))
    assert result.objects == ("Bottle",) and result.hands == ()


def _config(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "rig.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_mistyped_hand_is_an_error_with_did_you_mean(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    poses, _ = _rig(6)
    manifest = _write(tmp_path / "rec", poses)
    config = _config(tmp_path, 'hands = ["Handleft", "HandRight"]\n')
    out = tmp_path / "e.csv"
    assert main(["ingest", str(manifest), "-o", str(out), "--config", str(config)]) == 1
    err = capsys.readouterr().err
    assert "rig.toml: hand 'Handleft' is in no recording; did you mean HandLeft" in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('objects = ["Botle"]\n', "object 'Botle' is in no recording; did you mean Bottle"),
        ('[frames]\nbottle = "Botle"\n', "[frames] bottle = 'Botle' is in no recording"),
        ('[topics]\nbottle = "/bottle/pose"\n', "[topics] bottle = '/bottle/pose' is in no"),
        ('[states]\ntv = "/tv"\n', "[states] tv = '/tv' is in no recording"),
        ('tf_topics = ["/tf", "/tf_mocap"]\n', "tf_topics '/tf_mocap' is in no recording"),
    ],
)
def test_every_configured_name_must_exist(tmp_path: Path, text: str, message: str) -> None:
    poses, _ = _rig(7)
    manifest = _write(tmp_path / "rec", poses)
    from semkg.ingest import load_config

    with pytest.raises(IngestError, match="rig.toml: ") as info:
        ingest(manifest, config=load_config(_config(tmp_path, text)))
    assert message in str(info.value)


def test_hands_take_stream_names_after_renaming(tmp_path: Path) -> None:
    poses, _ = _rig(8)
    manifest = _write(tmp_path / "rec", poses)
    from semkg.ingest import load_config

    text = '[frames]\nleft = "HandLeft"\nright = "HandRight"\n'
    with pytest.raises(IngestError, match="top-level keys must come before the first"):
        load_config(_config(tmp_path, text + 'hands = ["left", "right"]\n'))
    renamed = load_config(_config(tmp_path, 'hands = ["left", "right"]\n' + text))
    assert ingest(manifest, config=renamed).hands == ("left", "right")
    raw = load_config(_config(tmp_path, 'hands = ["HandLeft", "HandRight"]\n' + text))
    with pytest.raises(IngestError, match="no configured hand in this recording .*did you mean"):
        ingest(manifest, config=raw)


def test_max_gap_below_the_sample_interval_is_refused(tmp_path: Path) -> None:
    poses, _ = _rig(9)
    manifest = _write(tmp_path / "rec", poses)
    from semkg.ingest import load_config

    with pytest.raises(IngestError, match=r"max_gap must be above 0"):
        load_config(_config(tmp_path, "[detection]\nmax_gap = 0\n"))
    config = load_config(_config(tmp_path, "[detection]\nmax_gap = 0.002\n"))
    with pytest.raises(IngestError, match=r"max_gap 0.002 s is below the median sample interval "
                                          r"0.004237 s of Bottle"):  # fmt: skip
        ingest(manifest, config=config)


@pytest.mark.parametrize("fmt", list(BagFormat))
def test_zero_header_stamps_use_receive_times(
    tmp_path: Path, fmt: BagFormat, caplog: pytest.LogCaptureFixture
) -> None:
    poses, _ = _rig(10)
    manifest = _write(tmp_path, poses, fmt, zero_stamps=True)
    with caplog.at_level(logging.WARNING):
        rows = ingest(manifest).rows
    assert [(r.object, r.in_hand, r.moved) for r in rows] == [("Bottle", True, True)]
    assert caplog.text.count("header stamps are all 0 on /tf") == 1
    assert "used the bag's receive times" in caplog.text


@pytest.mark.parametrize("fmt", list(BagFormat))
def test_zero_stamps_on_pose_topics(tmp_path: Path, fmt: BagFormat) -> None:
    poses, _ = _rig(11)
    path = tmp_path / ("rec.bag" if fmt is BagFormat.ROS1 else "rec")
    write_recording(path, poses, fmt=fmt, zero_stamps=True)
    (tmp_path / "m.csv").write_text(f"path,action\n{path.name},a\n", encoding="utf-8")
    rows = ingest(tmp_path / "m.csv").rows
    assert [(r.object, r.in_hand, r.moved) for r in rows] == [("Bottle", True, True)]


def test_wrong_message_type_on_a_configured_topic(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    from semkg.ingest import StateStream

    poses, _ = _rig(12)
    good = _write(tmp_path / "rec", poses)
    t = poses["Bottle"].t
    bad = tmp_path / "rec" / "take2.bag"
    write_recording(bad, {"HandLeft": poses["HandLeft"]},
                    {"vicon_bottle": StateStream(t, np.zeros(t.size, bool))})  # fmt: skip
    with good.open("a", encoding="utf-8") as handle:
        handle.write("take2.bag,whisk the eggs\n")
    config = _config(tmp_path, '[topics]\nBottle = "/vicon_bottle/state"\n')
    out = tmp_path / "e.csv"
    args = ["ingest", str(good), "-o", str(out), "--config", str(config)]
    assert main(args) == 1
    err = capsys.readouterr().err
    assert "take2.bag: topic /vicon_bottle/state has type std_msgs/msg/Bool" in err
    assert "pose topic needs geometry_msgs/msg/PoseStamped" in err
    # With --keep-going the recording is skipped and counted so, then the
    # configured topic exists in no ingested recording: still refused.
    assert main([*args, "--keep-going"]) == 1
    err = capsys.readouterr().err
    assert "skipped: " in caplog.text and "'/vicon_bottle/state' is in no recording" in err


def test_keep_going_counts_a_wrong_type_recording_as_skipped(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    from semkg.ingest import StateStream

    poses, _ = _rig(13)
    folder = tmp_path / "rec"
    folder.mkdir()
    # take1 publishes the bottle's pose on /bottle/state; take2 a Bool there.
    good = {"bottle/state": poses["Bottle"], "HandLeft": poses["HandLeft"],
            "HandRight": poses["HandRight"]}  # fmt: skip
    write_recording(folder / "take1.bag", good)
    t = poses["Bottle"].t
    write_recording(folder / "take2.bag", {"HandLeft": poses["HandLeft"]},
                    {"bottle": StateStream(t, np.zeros(t.size, bool))})  # fmt: skip
    manifest = folder / "manifest.csv"
    manifest.write_text("path,action\ntake1.bag,a\ntake2.bag,a\n", encoding="utf-8")
    config = _config(tmp_path, '[topics]\nBottle = "/bottle/state"\n')
    out = tmp_path / "e.csv"
    args = ["ingest", str(manifest), "-o", str(out), "--config", str(config), "--keep-going"]
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "skipped: " in caplog.text
    assert "take2.bag: topic /bottle/state has type std_msgs/msg/Bool" in caplog.text
    assert "1 recordings ingested, 1 skipped" in err
    rows = read_episodes(out)
    assert [(r.episode, r.object, r.in_hand, r.moved) for r in rows] == [
        ("take1", "Bottle", True, True)
    ]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 1e300])
def test_non_finite_and_absurd_positions_are_gaps(
    tmp_path: Path, bad: float, caplog: pytest.LogCaptureFixture
) -> None:
    poses, _ = _rig(14)
    bottle = poses["Bottle"]
    xyz = bottle.xyz.copy()
    xyz[100:110] = bad
    xyz[900, 2] = bad
    poses["Bottle"] = PoseStream(bottle.t, xyz)
    manifest = _write(tmp_path, poses)
    with warnings.catch_warnings(), caplog.at_level(logging.WARNING):
        warnings.simplefilter("error")
        rows = ingest(manifest).rows
    assert [(r.object, r.in_hand, r.moved) for r in rows] == [("Bottle", True, True)]
    assert caplog.text.count("positions NaN, infinite or beyond") == 1
    assert "11 positions" in caplog.text and "frame Bottle (11)" in caplog.text


def test_manifest_and_configuration_with_a_byte_order_mark(tmp_path: Path) -> None:
    poses, _ = _rig(15)
    manifest = _write(tmp_path, poses)
    manifest.write_bytes(b"\xef\xbb\xbf" + manifest.read_bytes())
    config = tmp_path / "c.toml"
    config.write_bytes(b'\xef\xbb\xbfhands = ["HandLeft", "HandRight"]\n')
    from semkg.ingest import load_config

    assert len(ingest(manifest, config=load_config(config)).rows) == 1


def test_csv_pose_table_with_rig_names(tmp_path: Path) -> None:
    poses, _ = _rig(16)
    lines = ["\ufefftime,frame,x,y,z"]
    for name, stream in poses.items():
        samples = zip(stream.t.tolist(), stream.xyz.tolist(), strict=False)
        lines += [f"{t!r},{name},{x!r},{y!r},{z!r}" for t, (x, y, z) in samples]
    (tmp_path / "take.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    (tmp_path / "m.csv").write_text("path,action\ntake.csv,a\n", encoding="utf-8")
    result = ingest(tmp_path / "m.csv")
    assert result.hands == ("HandLeft", "HandRight")
    assert [(r.object, r.in_hand, r.moved) for r in result.rows] == [("Bottle", True, True)]


@pytest.mark.parametrize("fmt", list(BagFormat))
def test_hard_cases_precision_and_recall(tmp_path: Path, fmt: BagFormat) -> None:
    per_case = 3 if fmt is BagFormat.ROS1 else 1
    manifest = simulate_hard_cases(tmp_path, fmt=fmt, seed=21, per_case=per_case)
    detected = ingest(manifest).rows
    truth = read_episodes(tmp_path / "ground_truth.csv")
    assert {r.scene for r in truth} == set(HARD_CASES)
    for case in HARD_CASES:
        scores = score_flags([r for r in detected if r.scene == case],
                             [r for r in truth if r.scene == case])  # fmt: skip
        for flag in ("in_hand", "moved"):
            assert scores[flag].precision == 1.0, (case, flag, scores[flag])
            assert scores[flag].recall == 1.0, (case, flag, scores[flag])


def test_hard_case_refusals(tmp_path: Path) -> None:
    from semkg.errors import ParameterError

    with pytest.raises(ParameterError, match="unknown hard case 'juggle'"):
        simulate_hard_cases(tmp_path, cases=["juggle"])
    with pytest.raises(ParameterError, match="per_case must be at least 1"):
        simulate_hard_cases(tmp_path, per_case=0)
    simulate_hard_cases(tmp_path, per_case=1, cases=["carry"])
    with pytest.raises(IngestError, match="exists already"):
        simulate_hard_cases(tmp_path, per_case=1, cases=["carry"])


def test_simulate_cli_hard_cases(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "hard"
    assert main(["simulate", "-o", str(out), "--hard-cases", "--per-case", "1"]) == 0
    assert capsys.readouterr().out.strip() == str(out / "manifest.csv")
    assert len(list(out.glob("*.bag"))) == len(HARD_CASES)
