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
from typing import TYPE_CHECKING, Any

import numpy as np

from semkg._extras import raise_missing
from semkg.errors import IngestError
from semkg.ingest.config import IngestConfig
from semkg.ingest.decode import (
    concat_payloads,
    decode_pose_stamped_at,
    decode_states,
    decode_tf_indexed,
)
from semkg.ingest.rosbag1 import PayloadTable, payload_tables
from semkg.ingest.streams import PoseStream, Recording, StateStream

if TYPE_CHECKING:  # rosbags is the 'ros' extra: imported when a bag is read
    from rosbags.rosbag1 import Reader as Reader1
    from rosbags.rosbag2 import Reader as Reader2

__all__ = ["MAX_COORDINATE", "RECORDING_SUFFIXES", "is_recording", "read_recording"]

# TransformStamped ends with the same 7 float64 (translation, rotation) as
# PoseStamped does (position, orientation): one decoder reads both.
_POSES = ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/TransformStamped")
# ROS1's tf/tfMessage has the wire layout of tf2_msgs/TFMessage.
_TFS = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
#: Coordinates beyond this many metres are tracking garbage (a 1e300 glitch), not positions.
MAX_COORDINATE = 1.0e6
_STATES = ("std_msgs/msg/Bool", "std_msgs/msg/String")
_CSV_COLUMNS = ("time", "frame", "x", "y", "z")
_CSV_OPTIONAL = ("qx", "qy", "qz", "qw")
_BAG_ERRORS = (  # with rosbags' two ReaderError classes
    OSError,
    ValueError,
    KeyError,
    IndexError,
    struct.error,
    sqlite3.Error,
    EOFError,
    RuntimeError,  # lz4 reports a corrupt frame so
)


#: Suffixes of the recording files :func:`read_recording` opens (ROS2 bags may also be folders).
RECORDING_SUFFIXES = frozenset({".bag", ".mcap", ".db3", ".csv"})


def is_recording(path: Path) -> bool:
    """Whether *path* looks like a recording :func:`read_recording` can open."""
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.suffix in RECORDING_SUFFIXES


class _Collector:
    """Streams of one recording by role, and what the reader had to repair."""

    def __init__(self, path: Path, config: IngestConfig) -> None:
        self.path = path
        self.config = config
        self.objects: dict[str, PoseStream] = {}
        self.hands: dict[str, PoseStream] = {}
        self.states: dict[str, StateStream] = {}
        self.names: set[str] = set()
        self.frames: set[str] = set()
        self.masked: dict[str, int] = {}
        self.unstamped: list[str] = []

    def pose(self, where: str, name: str, t: np.ndarray, xyz: np.ndarray) -> None:
        """Check and keep one pose stream (a name seen twice keeps its first source)."""
        self.names.add(name)
        role = self.config.role(name)
        if role is None:
            return
        if not np.all(np.isfinite(t)):
            raise IngestError(f"{self.path}: {where}: non-finite timestamp")
        if t.size > 1 and np.any(np.diff(t) < 0):
            bad = int(np.flatnonzero(np.diff(t) < 0)[0]) + 1
            raise IngestError(f"{self.path}: {where}: timestamps go backwards at message {bad + 1}")
        # NaN (a lost marker), inf or absurd values are gaps, not positions.
        with np.errstate(invalid="ignore"):
            keep = np.all(np.abs(xyz) <= MAX_COORDINATE, axis=1)
        if not keep.all():
            self.masked[where] = int(keep.size - np.count_nonzero(keep))
        stream = PoseStream(t[keep], xyz[keep])
        (self.hands if role == "hand" else self.objects).setdefault(name, stream)

    def state(self, name: str, stream: StateStream) -> None:
        self.names.add(name)
        if self.config.role(name) == "object":
            self.states.setdefault(name, stream)

    def recording(self, messages: int, topics: tuple[str, ...] = ()) -> Recording:
        warnings = []
        if self.unstamped:
            warnings.append(
                f"{self.path}: header stamps are all 0 on {', '.join(self.unstamped)}: "
                "used the bag's receive times instead"
            )
        if self.masked:
            total = sum(self.masked.values())
            where = ", ".join(f"{w} ({n})" for w, n in sorted(self.masked.items()))
            warnings.append(
                f"{self.path}: {total} positions NaN, infinite or beyond {MAX_COORDINATE:g} m "
                f"treated as gaps: {where}"
            )
        return Recording(
            self.path, self.objects, self.hands, self.states, messages,
            names=tuple(sorted(self.names)), topics=topics,
            frames=tuple(sorted(self.frames)), warnings=tuple(warnings),
        )  # fmt: skip


def _stamped_or_logged(
    t: np.ndarray, log_times: np.ndarray, where: str, found: _Collector
) -> np.ndarray:
    """Header stamps, or the log (receive) times when a publisher left every stamp at 0."""
    if t.size and not np.any(t):
        found.unstamped.append(where)
        return 1e-9 * log_times.astype(np.float64)
    return t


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


def _wanted(
    path: Path, reader: Reader1 | Reader2, config: IngestConfig, found: _Collector
) -> dict[int, tuple[str, str, Any]]:
    """The connections to read, by id; a configured topic of another type is refused."""
    pose_topics = set(config.topics.values())
    state_topics = set(config.states.values())
    wanted: dict[int, tuple[str, str, Any]] = {}
    for conn in reader.connections:
        topic, msgtype = conn.topic, conn.msgtype
        for configured, kind, types in (
            (pose_topics, "pose", _POSES), (state_topics, "state", _STATES),
            (config.tf_topics, "TF", _TFS),
        ):  # fmt: skip
            if topic in configured and msgtype not in types:
                raise IngestError(
                    f"{path}: topic {topic} has type {msgtype}; "
                    f"a {kind} topic needs {' or '.join(types)}"
                )
        if msgtype in _POSES:
            name = config.name_of_topic(topic)
            if name is not None:
                found.names.add(name)
                if config.wants(name):
                    wanted[conn.id] = ("pose", name, conn)
        elif msgtype in _TFS and topic in config.tf_topics:
            wanted[conn.id] = ("tf", topic, conn)
        elif msgtype in _STATES:
            name = config.name_of_state_topic(topic)
            if name is not None:
                found.names.add(name)
                if config.role(name) == "object":
                    wanted[conn.id] = ("state", name, conn)
    return wanted


def _read_bag(path: Path, config: IngestConfig) -> Recording:
    found = _Collector(path, config)
    # The storage readers, not AnyReader: payloads are decoded here, so the
    # typestore AnyReader builds from the bag's message definitions (a
    # parse per bag) and its multi-bag merge would only cost time.
    from rosbags.rosbag1 import Reader as Reader1
    from rosbags.rosbag2 import Reader as Reader2

    cdr = path.suffix != ".bag"
    reader: Reader1 | Reader2 = Reader2(path) if cdr else Reader1(path)
    with reader:
        topics = tuple(sorted({c.topic for c in reader.connections}))
        wanted = _wanted(path, reader, config, found)
        if not wanted:
            listed = ", ".join(topics) or "none"
            raise IngestError(f"{path}: no pose, TF or state topic to read (topics: {listed})")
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
                found.pose(where, name, _stamped_or_logged(t, log_times, conn.topic, found), xyz)
                continue
            raws = [
                buf[s:e].tobytes() for s, e in zip(starts.tolist(), ends.tolist(), strict=False)
            ]
            if kind == "tf":
                frames = decode_tf_indexed(raws, cdr=cdr)
                found.frames.update(f.lstrip("/") for f in frames)
                zero = sorted(f for f, (t, _, _) in frames.items() if t.size and not np.any(t))
                if zero:
                    found.unstamped.append(f"{conn.topic} (frames {', '.join(zero)})")
                for frame, (t, xyz, index) in sorted(frames.items()):
                    frame_name = config.name_of_frame(frame)
                    if frame_name is None:
                        continue
                    if frame in zero:
                        t = 1e-9 * log_times[index].astype(np.float64)
                        order = np.argsort(t, kind="stable")
                        t, xyz = t[order], xyz[order]
                    found.pose(f"{where} frame {frame}", frame_name, t, xyz)
            else:
                values = decode_states(raws, conn.msgtype, cdr=cdr)
                t = 1e-9 * log_times.astype(np.float64)
                found.state(name, StateStream(t, values))
        except (ValueError, UnicodeDecodeError) as err:
            raise IngestError(f"{path}: {where}: cannot decode message: {err}") from err
    if not (found.objects or found.hands or found.states):
        if count and (found.names or found.frames):
            present = ", ".join(sorted(found.names | found.frames))
            raise IngestError(f"{path}: no configured stream among those present: {present}")
        raise IngestError(f"{path}: no message on any configured topic")
    return found.recording(count, topics)


def _csv_rows(path: Path) -> Iterator[tuple[int, list[str]]]:
    number = 0
    try:
        with path.open(newline="", encoding="utf-8-sig") as handle:
            for number, row in enumerate(csv.reader(handle), start=1):
                if row:
                    yield number, row
    except UnicodeDecodeError:  # an IngestError, so --keep-going skips the file
        raise IngestError(f"{path}: {_not_utf8(path.read_bytes())}") from None
    except csv.Error as err:
        raise IngestError(f"{path}: line {number + 1}: not a valid CSV record ({err})") from None


def _not_utf8(data: bytes) -> str:
    """Where *data* stops being UTF-8, as the message of an error."""
    try:
        data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        return f"line {line}: not UTF-8 text (byte {data[err.start]:#04x})"
    return "not UTF-8 text"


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
    found = _Collector(path, config)
    found.frames.update(names.tolist())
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
        found.pose(f"frame {frame}", name, t, data[rows_of, 1:])
    if not found.objects and not found.hands:
        present = ", ".join(names.tolist())
        raise IngestError(f"{path}: no configured frame in the pose table (frames: {present})")
    return found.recording(len(numbers))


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
        from rosbags.rosbag1 import ReaderError as Reader1Error
        from rosbags.rosbag2 import ReaderError as Reader2Error
    except ImportError as err:
        raise_missing(err, "reading ROS bags", "ros")
    try:
        return _read_bag(path, config)
    except IngestError:
        raise
    except (Reader1Error, Reader2Error, *_BAG_ERRORS) as err:
        raise IngestError(f"{path}: cannot read bag: {err}") from err
