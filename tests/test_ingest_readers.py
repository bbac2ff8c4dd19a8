"""Readers: bags written here with rosbags' writers, in every container and layout."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from semkg.errors import IngestError
from semkg.ingest import (
    BagFormat,
    IngestConfig,
    PoseLayout,
    PoseStream,
    StateStream,
    read_recording,
    write_recording,
)
from semkg.ingest.decode import decode_pose_stamped, decode_tf

T0 = 1.7e9


def _streams() -> tuple[dict[str, PoseStream], dict[str, StateStream]]:
    t = T0 + np.arange(0.0, 2.0, 1 / 90)
    slow = T0 + np.arange(0.0, 2.0, 1 / 30)
    knife = np.column_stack([0.1 * (t - T0), np.full(t.size, 0.2), np.full(t.size, 0.75)])
    hand = np.column_stack([np.full(slow.size, 0.3), 0.5 * (slow - T0), np.full(slow.size, 0.9)])
    poses = {"knife": PoseStream(t, knife), "hand_right": PoseStream(slow, hand)}
    state_t = T0 + np.arange(0.0, 2.0, 0.1)
    states = {
        "TV": StateStream(state_t, state_t > T0 + 1.0),
        "candle": StateStream(state_t, np.where(state_t > T0 + 1.0, "lit", "unlit")),
    }
    return poses, states


def _write(tmp_path: Path, fmt: BagFormat, layout: PoseLayout) -> Path:
    poses, states = _streams()
    path = tmp_path / f"rec_{fmt.value}_{layout.value}"
    if fmt is BagFormat.ROS1:
        path = path.with_suffix(".bag")
    write_recording(path, poses, states, fmt=fmt, layout=layout)
    return path


def _check(path: Path) -> None:
    poses, _ = _streams()
    rec = read_recording(path)
    assert sorted(rec.objects) == ["knife"]
    assert sorted(rec.hands) == ["hand_right"]
    assert sorted(rec.states) == ["TV", "candle"]
    for got, want in (
        (rec.objects["knife"], poses["knife"]),
        (rec.hands["hand_right"], poses["hand_right"]),
    ):
        np.testing.assert_allclose(got.t, want.t, atol=1e-6)
        np.testing.assert_array_equal(got.xyz, want.xyz)
    assert rec.states["TV"].values.dtype == np.bool_
    assert rec.states["TV"].values[0] is np.False_ and rec.states["TV"].values[-1]
    assert list(rec.states["candle"].values[[0, -1]]) == ["unlit", "lit"]


@pytest.mark.parametrize("layout", list(PoseLayout))
@pytest.mark.parametrize("fmt", list(BagFormat))
def test_bag_formats_and_layouts(tmp_path: Path, fmt: BagFormat, layout: PoseLayout) -> None:
    _check(_write(tmp_path, fmt, layout))


@pytest.mark.parametrize("layout", list(PoseLayout))
def test_plain_mcap_file(tmp_path: Path, layout: PoseLayout) -> None:
    folder = _write(tmp_path, BagFormat.MCAP, layout)
    plain = tmp_path / "plain.mcap"
    shutil.copy(next(folder.glob("*.mcap")), plain)
    _check(plain)


def test_csv_pose_table(tmp_path: Path) -> None:
    path = tmp_path / "rig.csv"
    path.write_text(
        "time,frame,x,y,z,qx,qy,qz,qw\n"
        "0.0,knife,0,0,0,0,0,0,1\n0.0,hand_left,1,1,1,0,0,0,1\n"
        "0.1,knife,0.1,0,0,0,0,0,1\n0.2,knife,nan,0,0,0,0,0,1\n0.1,hand_left,1,1,1,0,0,0,1\n"
    )
    rec = read_recording(path)
    assert sorted(rec.objects) == ["knife"] and sorted(rec.hands) == ["hand_left"]
    np.testing.assert_array_equal(rec.objects["knife"].t, [0.0, 0.1])  # the NaN frame is a gap
    assert rec.messages == 5


def test_config_renames_topics_and_frames(tmp_path: Path) -> None:
    tf_bag = _write(tmp_path, BagFormat.ROS1, PoseLayout.TF)
    config = IngestConfig(
        frames={"messer": "knife"}, hands=("hand_right",), objects=("messer", "fork")
    )
    rec = read_recording(tf_bag, config)
    assert sorted(rec.objects) == ["messer"] and sorted(rec.states) == []
    topic_bag = _write(tmp_path, BagFormat.ROS2, PoseLayout.TOPICS)
    config = IngestConfig(topics={"blade": "/knife"}, states={"screen": "/TV/state"})
    rec = read_recording(topic_bag, config)
    assert sorted(rec.objects) == ["blade"] and sorted(rec.states) == ["candle", "screen"]


def test_bulk_decoders_match_typestore() -> None:
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = store.types
    stamp = types["builtin_interfaces/msg/Time"](sec=12, nanosec=500_000_000)
    header = types["std_msgs/msg/Header"](stamp=stamp, frame_id="a_longer_frame")
    point = types["geometry_msgs/msg/Point"](x=1.5, y=-2.0, z=3.25)
    quat = types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
    pose = types["geometry_msgs/msg/PoseStamped"](
        header=header, pose=types["geometry_msgs/msg/Pose"](position=point, orientation=quat)
    )
    raw = bytes(store.serialize_cdr(pose, "geometry_msgs/msg/PoseStamped"))
    t, xyz = decode_pose_stamped([raw, raw], cdr=True)
    np.testing.assert_allclose(t, [12.5, 12.5])
    np.testing.assert_array_equal(xyz, [[1.5, -2.0, 3.25]] * 2)
    vec = types["geometry_msgs/msg/Vector3"](x=1.5, y=-2.0, z=3.25)
    tf = types["geometry_msgs/msg/TransformStamped"](
        header=header, child_frame_id="apple",
        transform=types["geometry_msgs/msg/Transform"](translation=vec, rotation=quat),
    )  # fmt: skip
    msg = types["tf2_msgs/msg/TFMessage"](transforms=[tf, tf])
    decoded = decode_tf([bytes(store.serialize_cdr(msg, "tf2_msgs/msg/TFMessage"))], cdr=True)
    np.testing.assert_array_equal(decoded["apple"][1], [[1.5, -2.0, 3.25]] * 2)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(IngestError, match="nope.bag: recording not found"):
        read_recording(tmp_path / "nope.bag")


@pytest.mark.parametrize("fmt", [BagFormat.ROS1, BagFormat.MCAP])
def test_truncated_bag(tmp_path: Path, fmt: BagFormat) -> None:
    path = _write(tmp_path, fmt, PoseLayout.TOPICS)
    target = path if fmt is BagFormat.ROS1 else next(path.glob("*.mcap"))
    data = target.read_bytes()
    target.write_bytes(data[: len(data) // 2])
    with pytest.raises(IngestError, match=target.name if fmt is BagFormat.ROS1 else path.name):
        read_recording(target if fmt is BagFormat.ROS1 else path)


def test_garbage_bag(tmp_path: Path) -> None:
    path = tmp_path / "junk.bag"
    path.write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 4)
    with pytest.raises(IngestError, match="junk.bag: cannot read bag"):
        read_recording(path)


def test_bag_without_configured_topic(tmp_path: Path) -> None:
    _, states = _streams()
    path = tmp_path / "other.bag"
    write_recording(path, {}, {"camera/info": states["TV"]})
    with pytest.raises(
        IngestError,
        match=r"other.bag: no pose, TF or state topic to read \(topics: /camera/info/state\)",
    ):
        read_recording(path)


def test_deeper_pose_topic_is_a_stream_named_by_its_path(tmp_path: Path) -> None:
    poses, _ = _streams()
    path = tmp_path / "deep.bag"
    write_recording(path, {"camera/pose": poses["knife"], "hand/right/pose": poses["hand_right"]})
    rec = read_recording(path)
    assert sorted(rec.objects) == ["camera/pose"] and sorted(rec.hands) == ["hand/right/pose"]


def test_backwards_timestamps(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    types = store.types
    path = tmp_path / "back.bag"
    # Log times in order, header stamps (which ingest uses) not.
    with Writer(path) as writer:
        conn = writer.add_connection("/knife", "geometry_msgs/msg/PoseStamped", typestore=store)
        for i, sec in enumerate((1, 2, 1, 3)):
            msg = types["geometry_msgs/msg/PoseStamped"](
                header=types["std_msgs/msg/Header"](
                    seq=i,
                    stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=0),
                    frame_id="w",
                ),
                pose=types["geometry_msgs/msg/Pose"](
                    position=types["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                    orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                ),
            )
            writer.write(
                conn, (i + 1) * 10**9, store.serialize_ros1(msg, "geometry_msgs/msg/PoseStamped")
            )
    with pytest.raises(IngestError, match="back.bag: topic /knife: timestamps go backwards"):
        read_recording(path)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("time,frame,x,y\n", "line 1: header"),
        ("time,frame,x,y,z\nnan,knife,0,0,0\n", "line 2: non-finite time"),
        ("time,frame,x,y,z\n0,knife,a,0,0\n", "line 2: not a number"),
        ("time,frame,x,y,z\n1,knife,0,0,0\n0,knife,0,0,0\n", "line 3: time goes backwards"),
        ("", "empty pose table"),
    ],
)
def test_bad_csv(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(IngestError, match=message):
        read_recording(path)


@pytest.mark.parametrize("compression", ["BZ2", "LZ4"])
def test_compressed_ros1_chunks(tmp_path: Path, compression: str) -> None:
    from rosbags.rosbag1 import Reader, Writer

    plain = _write(tmp_path, BagFormat.ROS1, PoseLayout.TOPICS)
    squeezed = tmp_path / "squeezed.bag"
    writer = Writer(squeezed)
    writer.set_compression(getattr(Writer.CompressionFormat, compression))
    with Reader(plain) as reader, writer:
        conns = {
            c.id: writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, md5sum=c.digest)
            for c in reader.connections
        }
        for conn, stamp, raw in reader.messages():
            writer.write(conns[conn.id], stamp, raw)
    _check(squeezed)


def test_ros1_index_payloads_equal_iterated_messages(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Reader

    from semkg.ingest.rosbag1 import payload_tables

    path = _write(tmp_path, BagFormat.ROS1, PoseLayout.TF)
    with Reader(path) as reader:
        ids = [c.id for c in reader.connections]
        tables = payload_tables(reader, ids)
        assert tables is not None
        for conn in reader.connections:
            buf, starts, ends, times = tables[conn.id]
            expected = [(t, raw) for c, t, raw in reader.messages([conn])]
            assert [t for t, _ in expected] == times.tolist()
            assert [raw for _, raw in expected] == [
                buf[s:e].tobytes() for s, e in zip(starts, ends, strict=False)
            ]


def test_configured_topic_without_messages(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    path = tmp_path / "silent.bag"
    with Writer(path) as writer:
        store = get_typestore(Stores.ROS1_NOETIC)
        writer.add_connection("/knife", "geometry_msgs/msg/PoseStamped", typestore=store)
    with pytest.raises(IngestError, match="silent.bag: no message on any configured topic"):
        read_recording(path)


@pytest.mark.parametrize("layout", list(PoseLayout))
def test_bulk_ros1_writer_reads_back_with_anyreader(tmp_path: Path, layout: PoseLayout) -> None:
    from rosbags.highlevel import AnyReader

    poses, states = _streams()
    path = _write(tmp_path, BagFormat.ROS1, layout)
    with AnyReader([path]) as reader:
        topics = {c.topic: c.msgcount for c in reader.connections}
        messages = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()]
    assert topics["/TV/state"] == topics["/candle/state"] == len(states["TV"])
    assert len(messages) == sum(topics.values())
    if layout is PoseLayout.TOPICS:
        assert topics["/knife"] == len(poses["knife"])
