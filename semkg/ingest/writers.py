"""Write pose and state streams as ROS bags (for the simulator and for tests).

The writer is the mirror of :mod:`semkg.ingest.readers`: the same topic and
frame conventions, in ROS1 ``.bag``, ROS2 sqlite3 and ROS2 mcap bags.
PoseStamped payloads are serialised in bulk with numpy (one structured array
per topic), and ROS1 bags are laid out whole
(:mod:`semkg.ingest.rosbag1_writer`), which keeps writing a 150-bag study
within seconds; TF and state messages go through rosbags' typestore, ROS2
bags through rosbags' writer.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from semkg._extras import raise_missing
from semkg.ingest.rosbag1_writer import Ros1Topic, write_ros1
from semkg.ingest.streams import PoseStream, StateStream

if TYPE_CHECKING:  # rosbags is the 'ros' extra: imported when a bag is written
    from rosbags.typesys.store import Typestore

__all__ = ["BagFormat", "PoseLayout", "bag_path", "write_recording"]

_POSE = "geometry_msgs/msg/PoseStamped"
_TF = "tf2_msgs/msg/TFMessage"
_FRAME_ID = "world"


class BagFormat(str, Enum):
    """Container format of a written recording."""

    ROS1 = "ros1"
    """ROS1 ``.bag`` file."""
    ROS2 = "ros2"
    """ROS2 bag folder with sqlite3 storage."""
    MCAP = "mcap"
    """ROS2 bag folder with mcap storage."""


class PoseLayout(str, Enum):
    """How poses are published."""

    TOPICS = "topics"
    """One ``geometry_msgs/PoseStamped`` topic per object and hand (``/knife``)."""
    TF = "tf"
    """TF frames on ``/tf``, all frames of one time stamp in one message."""


def _typestore(ros1: bool) -> Typestore:
    try:
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    except ImportError as err:
        raise_missing(err, "writing ROS bags", "ros")
    if not ros1:
        return get_typestore(Stores.ROS2_HUMBLE)
    typestore = get_typestore(Stores.ROS1_NOETIC)
    # The Noetic store ships without tf2_msgs; its one message is one line.
    typestore.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", _TF))
    return typestore


def bag_path(stem: Path, fmt: BagFormat) -> Path:
    """The path a recording of format *fmt* gets for *stem* (``.bag`` or a folder)."""
    return stem.with_suffix(".bag") if fmt is BagFormat.ROS1 else stem


def _pose_payloads(stream: PoseStream, cdr: bool, zero_stamps: bool) -> tuple[bytes, int]:
    """All PoseStamped messages of *stream* serialised in one buffer, and the message size."""
    frame = _FRAME_ID.encode()
    n = len(stream)
    stamps_ns = np.round(stream.t * 1e9).astype(np.int64) * (not zero_stamps)
    if cdr:
        # Header string carries its NUL; the Pose doubles align to 8 counted
        # from the end of the 4-byte encapsulation header.
        text = len(frame) + 1
        pad = (-(12 + text)) % 8
        dtype = np.dtype(
            [
                ("enc", "u1", 4),
                ("sec", "<i4"),
                ("nsec", "<u4"),
                ("len", "<u4"),
                ("frame", f"S{text}"),
                ("pad", "u1", pad),
                ("pose", "<f8", 7),
            ]
        )
    else:
        text = len(frame)
        dtype = np.dtype(
            [
                ("seq", "<u4"),
                ("sec", "<u4"),
                ("nsec", "<u4"),
                ("len", "<u4"),
                ("frame", f"S{text}"),
                ("pose", "<f8", 7),
            ]
        )
    records = np.zeros(n, dtype=dtype)
    if cdr:
        records["enc"][:, 1] = 1
    else:
        records["seq"] = np.arange(n)
    records["sec"] = stamps_ns // 1_000_000_000
    records["nsec"] = stamps_ns % 1_000_000_000
    records["len"] = text
    records["frame"] = frame
    records["pose"][:, :3] = stream.xyz
    records["pose"][:, 6] = 1.0
    return records.tobytes(), dtype.itemsize


def _tf_messages(
    poses: Mapping[str, PoseStream], typestore: Typestore, ros1: bool, zero_stamps: bool
) -> tuple[NDArray[np.int64], list[bytes]]:
    types = typestore.types
    names = sorted(poses)
    t_all = np.concatenate([poses[n].t for n in names])
    which = np.concatenate([np.full(len(poses[n]), i) for i, n in enumerate(names)])
    index = np.concatenate([np.arange(len(poses[n])) for n in names])
    stamps = np.round(t_all * 1e9).astype(np.int64)
    order = np.lexsort((which, stamps))
    bounds = np.flatnonzero(np.diff(stamps[order])) + 1
    times: list[int] = []
    payloads: list[bytes] = []
    for group in np.split(order, bounds):
        stamp = int(stamps[group[0]])
        header_stamp = 0 if zero_stamps else stamp
        stamp_msg = types["builtin_interfaces/msg/Time"](
            sec=header_stamp // 1_000_000_000, nanosec=header_stamp % 1_000_000_000
        )
        header_kw = {"seq": 0} if ros1 else {}
        transforms = []
        for k in group:
            x, y, z = poses[names[which[k]]].xyz[index[k]]
            transforms.append(
                types["geometry_msgs/msg/TransformStamped"](
                    header=types["std_msgs/msg/Header"](
                        stamp=stamp_msg, frame_id=_FRAME_ID, **header_kw
                    ),
                    child_frame_id=names[which[k]],
                    transform=types["geometry_msgs/msg/Transform"](
                        translation=types["geometry_msgs/msg/Vector3"](x=x, y=y, z=z),
                        rotation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                    ),
                )
            )
        msg = types[_TF](transforms=transforms)
        data = typestore.serialize_ros1(msg, _TF) if ros1 else typestore.serialize_cdr(msg, _TF)
        times.append(stamp)
        payloads.append(bytes(data))
    return np.asarray(times, dtype=np.int64), payloads


def _state_messages(
    state: StateStream, typestore: Typestore, ros1: bool
) -> tuple[str, NDArray[np.int64], list[bytes]]:
    is_bool = state.values.dtype == np.bool_
    msgtype = "std_msgs/msg/Bool" if is_bool else "std_msgs/msg/String"
    cls = typestore.types[msgtype]
    payloads = []
    for value in state.values.tolist():
        msg = cls(data=bool(value)) if is_bool else cls(data=str(value))
        data = (
            typestore.serialize_ros1(msg, msgtype)
            if ros1
            else typestore.serialize_cdr(msg, msgtype)
        )
        payloads.append(bytes(data))
    return msgtype, np.round(state.t * 1e9).astype(np.int64), payloads


def write_recording(
    path: str | Path,
    poses: Mapping[str, PoseStream],
    states: Mapping[str, StateStream] | None = None,
    *,
    fmt: BagFormat = BagFormat.ROS1,
    layout: PoseLayout = PoseLayout.TOPICS,
    zero_stamps: bool = False,
) -> int:
    """Write pose streams (objects and hands alike) and state streams as one bag.

    Poses go to ``/NAME`` (or frame ``NAME`` on ``/tf``), states to
    ``/NAME/state`` as ``std_msgs/Bool`` (boolean values) or
    ``std_msgs/String``. Messages are written in time order, the log time of
    each being its header stamp.

    Parameters
    ----------
    path
        A ``.bag`` file for ``ROS1``, a new folder for ``ROS2`` and ``MCAP``.
    zero_stamps
        Leave every header stamp at 0 (log times stay the true times), as
        some publishers do.

    Returns
    -------
    int
        The number of messages written.
    """
    path = Path(path)
    ros1 = fmt is BagFormat.ROS1
    typestore = _typestore(ros1)
    # (topic, msgtype, log times, payloads, payload size if one buffer) per connection.
    topics: list[tuple[str, str, NDArray[np.int64], bytes | list[bytes], int]] = []
    if layout is PoseLayout.TOPICS:
        for name in sorted(poses):
            buffer, size = _pose_payloads(poses[name], cdr=not ros1, zero_stamps=zero_stamps)
            stamps = np.round(poses[name].t * 1e9).astype(np.int64)
            topics.append((f"/{name}", _POSE, stamps, buffer, size))
    else:
        stamps, tf_payloads = _tf_messages(poses, typestore, ros1, zero_stamps)
        topics.append(("/tf", _TF, stamps, tf_payloads, 0))
    for name in sorted(states or {}):
        msgtype, stamps, payloads = _state_messages((states or {})[name], typestore, ros1)
        topics.append((f"/{name}/state", msgtype, stamps, payloads, 0))
    total = sum(t[2].size for t in topics)
    if ros1:
        write_ros1(path, [Ros1Topic(*t) for t in topics], typestore)
        return total
    log_times = np.concatenate([t[2] for t in topics]) if topics else np.empty(0, np.int64)
    which = np.concatenate([np.full(t[2].size, i) for i, t in enumerate(topics)])
    index = np.concatenate([np.arange(t[2].size) for t in topics])
    order = np.argsort(log_times, kind="stable")
    payload_lists: list[Sequence[bytes | memoryview]] = []
    for topic in topics:
        chunk, size = topic[3], topic[4]
        if isinstance(chunk, bytes):
            view = memoryview(chunk)
            payload_lists.append([view[i : i + size] for i in range(0, len(chunk), size)])
        else:
            payload_lists.append(chunk)
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    plugin = StoragePlugin.MCAP if fmt is BagFormat.MCAP else StoragePlugin.SQLITE3
    with Writer2(path, version=9, storage_plugin=plugin) as writer:
        conns = [writer.add_connection(t[0], t[1], typestore=typestore) for t in topics]
        for k, i, stamp in zip(
            which[order].tolist(), index[order].tolist(), log_times[order].tolist(), strict=False
        ):
            writer.write(conns[k], stamp, payload_lists[k][i])
    return total
