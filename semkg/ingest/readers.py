"""Read recordings into numpy streams: ROS1/ROS2 bags, plain MCAP, CSV pose tables.

:func:`read_recording` picks the reader from the path:

* ``*.bag`` — ROS1 bag;
* a folder with ``metadata.yaml`` — ROS2 bag (sqlite3 or mcap storage);
* ``*.mcap`` or ``*.db3`` — a ROS2 storage file without its folder;
* ``*.csv`` — a pose table ``time,frame,x,y,z[,qx,qy,qz,qw]`` for rigs without
  ROS (``frame`` names an object or hand as TF frames do).

Bags are read with rosbags' storage readers (ROS1 payloads located in bulk
through the bag index, :mod:`semkg.ingest.rosbag1`); payloads are decoded in
bulk by :mod:`semkg.ingest.decode`. Every problem is an :class:`IngestError` that
names the file.
"""

from __future__ import annotations

import csv
import sqlite3
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag1 import Reader as Reader1
from rosbags.rosbag1 import ReaderError as Reader1Error
from rosbags.rosbag2 import Reader as Reader2
from rosbags.rosbag2 import ReaderError as Reader2Error

from semkg.errors import IngestError
from semkg.ingest.config import IngestConfig
from semkg.ingest.decode import concat_payloads, decode_pose_stamped_at, decode_states, decode_tf
from semkg.ingest.rosbag1 import PayloadTable, payload_tables
from semkg.ingest.streams import PoseStream, Recording, StateStream

__all__ = ["is_recording", "read_recording"]

_POSE = "geometry_msgs/msg/PoseStamped"
_TF = "tf2_msgs/msg/TFMessage"
_STATES = ("std_msgs/msg/Bool", "std_msgs/msg/String")
_CSV_COLUMNS = ("time", "frame", "x", "y", "z")
_CSV_OPTIONAL = ("qx", "qy", "qz", "qw")
_BAG_ERRORS = (
    Reader1Error,
    Reader2Error,
    OSError,
    ValueError,
    KeyError,
    IndexError,
    struct.error,
    sqlite3.Error,
    EOFError,
    RuntimeError,  # lz4 reports a corrupt frame so
)


def is_recording(path: Path) -> bool:
    """Whether *path* looks like a recording :func:`read_recording` can open."""
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.suffix in {".bag", ".mcap", ".db3", ".csv"}


def _checked(path: Path, where: str, t: np.ndarray, xyz: np.ndarray) -> PoseStream:
    """Drop NaN positions (some rigs publish NaN when a marker is lost); refuse bad times."""
    if not np.all(np.isfinite(t)):
        raise IngestError(f"{path}: {where}: non-finite timestamp")
    if t.size > 1 and np.any(np.diff(t) < 0):
        bad = int(np.flatnonzero(np.diff(t) < 0)[0]) + 1
        raise IngestError(f"{path}: {where}: timestamps go backwards at message {bad + 1}")
    keep = np.all(np.isfinite(xyz), axis=1)
    return PoseStream(t[keep], xyz[keep])


def _add(
    rec_objects: dict[str, PoseStream],
    rec_hands: dict[str, PoseStream],
    config: IngestConfig,
    name: str,
    stream: PoseStream,
) -> None:
    # A name seen on a pose topic and as a TF frame keeps the first source.
    if name in config.hands:
        rec_hands.setdefault(name, stream)
    elif config.wants(name):
        rec_objects.setdefault(name, stream)


def _iterate(
    reader: Reader1 | Reader2, wanted: dict[int, tuple[str, str, Any]]
) -> dict[int, PayloadTable]:
    """Payload tables built by iterating messages (any storage, any layout)."""
    raws: dict[int, list[bytes]] = {key: [] for key in wanted}
    times: dict[int, list[int]] = {key: [] for key in wanted}
    for conn, timestamp, raw in reader.messages(connections=[w[2] for w in wanted.values()]):
        raws[conn.id].append(raw)
        times[conn.id].append(timestamp)
    tables: dict[int, PayloadTable] = {}
    for key, payloads in raws.items():
        if payloads:
            buf, starts = concat_payloads(payloads)
            ends = np.concatenate((starts[1:], [buf.shape[0]])).astype(np.int64)
            tables[key] = (buf, starts, ends, np.asarray(times[key], dtype=np.int64))
    return tables


def _read_bag(path: Path, config: IngestConfig) -> Recording:
    objects: dict[str, PoseStream] = {}
    hands: dict[str, PoseStream] = {}
    states: dict[str, StateStream] = {}
    # The storage readers, not AnyReader: payloads are decoded here, so the
    # typestore AnyReader builds from the bag's message definitions (a
    # parse per bag) and its multi-bag merge would only cost time.
    cdr = path.suffix != ".bag"
    reader: Reader1 | Reader2 = Reader2(path) if cdr else Reader1(path)
    with reader:
        wanted: dict[int, tuple[str, str, Any]] = {}
        for conn in reader.connections:
            if conn.msgtype == _POSE:
                name = config.name_of_topic(conn.topic)
                if name is not None and (name in config.hands or config.wants(name)):
                    wanted[conn.id] = ("pose", name, conn)
            elif conn.msgtype == _TF and conn.topic in config.tf_topics:
                wanted[conn.id] = ("tf", conn.topic, conn)
            elif conn.msgtype in _STATES:
                name = config.name_of_state_topic(conn.topic)
                if name is not None and config.wants(name) and name not in config.hands:
                    wanted[conn.id] = ("state", name, conn)
        if not wanted:
            topics = ", ".join(sorted({c.topic for c in reader.connections})) or "none"
            raise IngestError(f"{path}: no configured pose, TF or state topic (topics: {topics})")
        tables = payload_tables(reader, list(wanted)) if isinstance(reader, Reader1) else None
        if tables is None:
            tables = _iterate(reader, wanted)
    count = 0
    for key, (kind, name, conn) in sorted(wanted.items(), key=lambda item: item[1][1]):
        where = f"topic {conn.topic}"
        if key not in tables:
            continue
        buf, starts, ends, log_times = tables[key]
        count += int(starts.size)
        try:
            if kind == "pose":
                t, xyz = decode_pose_stamped_at(buf, starts, ends, cdr=cdr)
                _add(objects, hands, config, name, _checked(path, where, t, xyz))
                continue
            raws = [buf[s:e].tobytes() for s, e in zip(starts.tolist(), ends.tolist())]
            if kind == "tf":
                for frame, (t, xyz) in sorted(decode_tf(raws, cdr=cdr).items()):
                    frame_name = config.name_of_frame(frame)
                    if frame_name is not None:
                        stream = _checked(path, f"{where} frame {frame}", t, xyz)
                        _add(objects, hands, config, frame_name, stream)
            else:
                values = decode_states(raws, conn.msgtype, cdr=cdr)
                t = 1e-9 * log_times.astype(np.float64)
                states.setdefault(name, StateStream(t, values))
        except (ValueError, UnicodeDecodeError) as err:
            raise IngestError(f"{path}: {where}: cannot decode message: {err}") from err
    if not (objects or hands or states):
        raise IngestError(f"{path}: no message on any configured topic")
    return Recording(path, objects, hands, states, count)


def _csv_rows(path: Path) -> Iterator[tuple[int, list[str]]]:
    with path.open(newline="", encoding="utf-8") as handle:
        for number, row in enumerate(csv.reader(handle), start=1):
            if row:
                yield number, row


def _read_csv(path: Path, config: IngestConfig) -> Recording:
    rows = _csv_rows(path)
    try:
        _, header = next(rows)
    except StopIteration:
        raise IngestError(f"{path}: empty pose table") from None
    header = [h.strip() for h in header]
    if tuple(header[:5]) != _CSV_COLUMNS or any(h not in _CSV_OPTIONAL for h in header[5:]):
        raise IngestError(
            f"{path}: line 1: header {','.join(header)!r} is not "
            f"'{','.join(_CSV_COLUMNS)}[,{','.join(_CSV_OPTIONAL)}]'"
        )
    numbers: list[tuple[float, float, float, float]] = []
    frames: list[str] = []
    lines: list[int] = []
    for number, row in rows:
        if len(row) != len(header):
            raise IngestError(
                f"{path}: line {number}: expected {len(header)} fields, got {len(row)}"
            )
        try:
            values = (float(row[0]), float(row[2]), float(row[3]), float(row[4]))
        except ValueError:
            raise IngestError(f"{path}: line {number}: not a number in {','.join(row)!r}") from None
        if not np.isfinite(values[0]):
            raise IngestError(f"{path}: line {number}: non-finite time {row[0]!r}")
        numbers.append(values)
        frames.append(row[1].strip())
        lines.append(number)
    if not numbers:
        raise IngestError(f"{path}: pose table has no rows")
    data = np.asarray(numbers, dtype=np.float64)
    names, inverse = np.unique(np.asarray(frames), return_inverse=True)
    line_of = np.asarray(lines)
    objects: dict[str, PoseStream] = {}
    hands: dict[str, PoseStream] = {}
    for index, frame in enumerate(names.tolist()):
        name = config.name_of_frame(frame)
        if name is None:
            continue
        rows_of = np.flatnonzero(inverse == index)
        t = data[rows_of, 0]
        back = np.flatnonzero(np.diff(t) < 0)
        if back.size:
            line = int(line_of[rows_of[back[0] + 1]])
            raise IngestError(f"{path}: line {line}: time goes backwards for frame {frame!r}")
        _add(objects, hands, config, name, _checked(path, f"frame {frame}", t, data[rows_of, 1:]))
    if not objects and not hands:
        raise IngestError(f"{path}: no configured frame in the pose table")
    return Recording(path, objects, hands, {}, len(numbers))


def read_recording(path: str | Path, config: IngestConfig | None = None) -> Recording:
    """Read the pose and state streams of one recording.

    Parameters
    ----------
    path
        A ROS1 ``.bag``, a ROS2 bag folder, a ``.mcap``/``.db3`` file or a
        CSV pose table.
    config
        Topic and frame names (default: :class:`IngestConfig` defaults).

    Raises
    ------
    IngestError
        If the file is missing, corrupt or truncated, holds no configured
        stream, or has non-finite or backwards timestamps.
    """
    path = Path(path)
    config = config or IngestConfig()
    if not path.exists():
        raise IngestError(f"{path}: recording not found")
    if path.suffix == ".csv":
        return _read_csv(path, config)
    if not is_recording(path):
        raise IngestError(f"{path}: not a recording (.bag, ROS2 bag folder, .mcap, .db3, .csv)")
    try:
        return _read_bag(path, config)
    except IngestError:
        raise
    except _BAG_ERRORS as err:
        raise IngestError(f"{path}: cannot read bag: {err}") from err
