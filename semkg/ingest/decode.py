"""Bulk decoding of serialised pose, TF and state messages with numpy.

rosbags hands out raw message bytes (CDR for ROS2, the ROS1 wire format for
ROS1). Deserialising each into Python objects costs more than reading the
bag; the layouts needed here are simple enough to read straight out of the
bytes, for all messages of a topic at once:

* ``geometry_msgs/PoseStamped`` ends with its fixed-size ``Pose`` (7 float64),
  whatever the length of the ``frame_id`` before it, and its stamp sits at
  bytes 4..12 in both formats (after the CDR encapsulation header, or after
  the ROS1 ``seq``);
* ``tf2_msgs/TFMessage`` varies in layout with its frame names, but a rig
  publishes the same few layouts over and over: the layout of one message is
  parsed in Python, every message with identical length fields and child
  frame names is then read with numpy at the same offsets.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "concat_payloads",
    "decode_pose_stamped",
    "decode_pose_stamped_at",
    "decode_states",
    "decode_tf",
    "decode_tf_indexed",
]

_POSE_BYTES = 56  # Pose = Point (3 float64) + Quaternion (4 float64)
_CDR_HEADER = 4  # encapsulation header before every CDR payload
# Beyond this many distinct TF layouts in one topic, parse message by message.
_MAX_TEMPLATES = 64

Stamped = tuple[NDArray[np.float64], NDArray[np.float64]]


def concat_payloads(
    raws: Sequence[bytes | memoryview],
) -> tuple[NDArray[np.uint8], NDArray[np.int64]]:
    """All messages in one byte array, and the start offset of each."""
    lengths = np.fromiter((len(r) for r in raws), dtype=np.int64, count=len(raws))
    starts = np.concatenate(([0], np.cumsum(lengths)[:-1])).astype(np.int64)
    return np.frombuffer(b"".join(raws), dtype=np.uint8), starts


def _gather(buf: NDArray[np.uint8], offsets: NDArray[np.int64], width: int) -> NDArray[np.uint8]:
    gathered: NDArray[np.uint8] = buf[offsets[:, None] + np.arange(width)]
    return gathered


def _little_endian(
    buf: NDArray[np.uint8], starts: NDArray[np.int64], cdr: bool
) -> NDArray[np.bool_]:
    # CDR encapsulation byte 1 is 1 for little-endian payloads; ROS1 always is.
    if not cdr:
        return np.ones(starts.shape[0], dtype=bool)
    little: NDArray[np.bool_] = buf[starts + 1] == 1
    return little


def _floats(raw: NDArray[np.uint8], little: NDArray[np.bool_], count: int) -> NDArray[np.float64]:
    out = np.ascontiguousarray(raw).view("<f8").reshape(-1, count).astype(np.float64)
    if not little.all():
        out[~little] = np.ascontiguousarray(raw[~little]).view(">f8").reshape(-1, count)
    return out


def _stamps(raw: NDArray[np.uint8], little: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Seconds from 8 bytes ``sec, nanosec`` (uint32 each; ROS2 sec is int32)."""
    raw = np.ascontiguousarray(raw)
    le = raw.view("<u4").reshape(-1, 2).astype(np.float64)
    if not little.all():
        le[~little] = np.ascontiguousarray(raw[~little]).view(">u4").reshape(-1, 2)
    return le[:, 0] + 1e-9 * le[:, 1]


def decode_pose_stamped(raws: Sequence[bytes | memoryview], *, cdr: bool) -> Stamped:
    """Header stamps (s) and positions ``(n, 3)`` of serialised PoseStamped messages.

    Raises
    ------
    ValueError
        If a message is too short to be a PoseStamped.
    """
    if not raws:
        return np.empty(0), np.empty((0, 3))
    buf, starts = concat_payloads(raws)
    ends = np.concatenate((starts[1:], [buf.shape[0]]))
    return decode_pose_stamped_at(buf, starts, ends, cdr=cdr)


def decode_pose_stamped_at(
    buf: NDArray[np.uint8], starts: NDArray[np.int64], ends: NDArray[np.int64], *, cdr: bool
) -> Stamped:
    """Like :func:`decode_pose_stamped`, for messages at ``buf[starts[i]:ends[i]]``."""
    if starts.size == 0:
        return np.empty(0), np.empty((0, 3))
    if np.any(ends - starts < 16 + _POSE_BYTES):
        raise ValueError("message too short for geometry_msgs/PoseStamped")
    little = _little_endian(buf, starts, cdr)
    t = _stamps(_gather(buf, starts + 4, 8), little)
    xyz = _floats(_gather(buf, ends - _POSE_BYTES, 24), little, 3)
    return t, xyz


@dataclass(frozen=True)
class _Slot:
    """Where one transform of a TFMessage lies in the message."""

    child: str
    stamp: int
    translation: int


def _tf_layout(msg: bytes, cdr: bool) -> tuple[list[_Slot], list[int]]:
    """Parse one TFMessage: its transforms and the byte positions defining its layout."""
    big = cdr and msg[1] == 0
    u32 = struct.Struct(">I" if big else "<I")
    base = _CDR_HEADER if cdr else 0

    def align(pos: int, size: int) -> int:
        if not cdr:
            return pos
        return base + (pos - base + size - 1) // size * size

    signature = list(range(base, base + 4))
    (count,) = u32.unpack_from(msg, base)
    pos = base + 4
    slots: list[_Slot] = []
    for _ in range(count):
        pos = align(pos, 4)
        stamp = pos + (4 if not cdr else 0)  # ROS1 Header starts with seq
        pos = stamp + 8
        (n_frame,) = u32.unpack_from(msg, pos)
        signature.extend(range(pos, pos + 4))
        pos += 4 + n_frame
        pos = align(pos, 4)
        (n_child,) = u32.unpack_from(msg, pos)
        signature.extend(range(pos, pos + 4 + n_child))
        child = msg[pos + 4 : pos + 4 + n_child].rstrip(b"\0").decode("utf-8")
        pos = align(pos + 4 + n_child, 8)
        slots.append(_Slot(child, stamp, pos))
        pos += _POSE_BYTES
    if pos > len(msg):
        raise ValueError("TFMessage shorter than its transforms")
    return slots, signature


def decode_tf(raws: Sequence[bytes | memoryview], *, cdr: bool) -> dict[str, Stamped]:
    """Stamps and translations per child frame of serialised TFMessage messages.

    Raises
    ------
    ValueError
        If a message is truncated or malformed.
    """
    return {child: (t, xyz) for child, (t, xyz, _) in decode_tf_indexed(raws, cdr=cdr).items()}


def decode_tf_indexed(
    raws: Sequence[bytes | memoryview], *, cdr: bool
) -> dict[str, tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]]:
    """Like :func:`decode_tf`, with the index in *raws* of each transform's message.

    The index lets a caller replace unusable header stamps by the messages'
    log times.
    """
    parts: dict[str, list[tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]]] = {}
    if not raws:
        return {}
    raw_list = [bytes(r) for r in raws]
    lengths = np.fromiter((len(r) for r in raw_list), dtype=np.int64, count=len(raw_list))
    for length in np.unique(lengths):
        group = np.flatnonzero(lengths == length)
        table = np.frombuffer(b"".join(raw_list[i] for i in group), dtype=np.uint8)
        table = table.reshape(group.size, int(length))
        remaining = np.arange(group.size)
        templates = 0
        while remaining.size:
            first = raw_list[group[remaining[0]]]
            try:
                slots, signature = _tf_layout(first, cdr)
            except (struct.error, UnicodeDecodeError) as err:
                raise ValueError(f"malformed TFMessage: {err}") from err
            if templates < _MAX_TEMPLATES:
                sig = np.asarray(signature)
                same = np.all(table[remaining][:, sig] == table[remaining[0], sig], axis=1)
            else:
                same = np.zeros(remaining.size, dtype=bool)
                same[0] = True
            rows = table[remaining[same]]
            message = group[remaining[same]].astype(np.int64)
            little = np.full(rows.shape[0], not (cdr and first[1] == 0))
            for slot in slots:
                t = _stamps(rows[:, slot.stamp : slot.stamp + 8], little)
                xyz = _floats(rows[:, slot.translation : slot.translation + 24], little, 3)
                parts.setdefault(slot.child, []).append((t, xyz, message))
            remaining = remaining[~same]
            templates += 1
    out: dict[str, tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]] = {}
    for child, pieces in parts.items():
        t = np.concatenate([p[0] for p in pieces])
        xyz = np.concatenate([p[1] for p in pieces])
        index = np.concatenate([p[2] for p in pieces])
        # Message order breaks ties, so equal (e.g. all-zero) stamps keep the bag's order.
        order = np.lexsort((index, t))
        out[child] = (t[order], xyz[order], index[order])
    return out


def decode_states(
    raws: Sequence[bytes | memoryview], msgtype: str, *, cdr: bool
) -> NDArray[np.generic]:
    """Values of serialised ``std_msgs/Bool`` or ``std_msgs/String`` messages.

    Raises
    ------
    ValueError
        For another message type or a truncated message.
    """
    base = _CDR_HEADER if cdr else 0
    if msgtype.endswith("/Bool"):
        if any(len(r) <= base for r in raws):
            raise ValueError("truncated std_msgs/Bool")
        return np.array([bytes(r)[base] != 0 for r in raws], dtype=bool)
    if msgtype.endswith("/String"):
        values = []
        for raw in raws:
            data = bytes(raw)
            big = cdr and data[1] == 0
            (size,) = struct.unpack_from(">I" if big else "<I", data, base)
            if base + 4 + size > len(data):
                raise ValueError("truncated std_msgs/String")
            values.append(data[base + 4 : base + 4 + size].rstrip(b"\0").decode("utf-8"))
        return np.array(values, dtype=str)
    raise ValueError(f"unsupported state message type {msgtype}")
