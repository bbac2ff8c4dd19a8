"""Write a ROS1 bag in bulk: all message records of a bag assembled with numpy.

rosbags' ROS1 writer takes one message per call (a header object, several
small writes); for the simulator's 1.6 million messages that is most of its
time. The format is simple enough to lay out whole: the bag header, one
uncompressed chunk with the connection records and every message record in
time order, the index data per connection, then connections and chunk info
(ROS bag format 2.0, as rosbags writes it, so its reader and rosbag tools
read the result).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = ["Ros1Topic", "write_ros1"]

_U32 = struct.Struct("<I")
_OP_MSGDATA, _OP_BAGHEADER, _OP_IDXDATA, _OP_CHUNK, _OP_CHUNK_INFO, _OP_CONNECTION = (
    2,
    3,
    4,
    5,
    6,
    7,
)
_BAG_HEADER_SIZE = 4096
# Message record prefix: header length, op, conn and time fields, data length.
_PREFIX = np.dtype(
    [
        ("hlen", "<u4"), ("op_len", "<u4"), ("op_key", "S3"), ("op", "u1"),
        ("conn_len", "<u4"), ("conn_key", "S5"), ("conn", "<u4"),
        ("time_len", "<u4"), ("time_key", "S5"), ("sec", "<u4"), ("nsec", "<u4"),
        ("dlen", "<u4"),
    ]
)  # fmt: skip


@dataclass(frozen=True)
class Ros1Topic:
    """One connection to write: its messages as one buffer of equal-size payloads or a list."""

    topic: str
    msgtype: str
    times: NDArray[np.int64]
    payloads: bytes | Sequence[bytes]
    size: int = 0
    """Size of each payload when *payloads* is one buffer."""


def _header(fields: Sequence[tuple[str, bytes]]) -> bytes:
    data = b"".join(_U32.pack(len(k) + 1 + len(v)) + k.encode() + b"=" + v for k, v in fields)
    return _U32.pack(len(data)) + data


def _time(ns: int) -> bytes:
    return struct.pack("<II", ns // 1_000_000_000, ns % 1_000_000_000)


def _connection(cid: int, topic: Ros1Topic, typestore: Typestore) -> bytes:
    msgdef, md5sum = typestore.generate_msgdef(topic.msgtype)
    head = _header(
        [("op", bytes([_OP_CONNECTION])), ("conn", _U32.pack(cid)), ("topic", topic.topic.encode())]
    )
    ros1_type = topic.msgtype.replace("/msg/", "/")
    data = _header(
        [("topic", topic.topic.encode()), ("type", ros1_type.encode()), ("md5sum", md5sum.encode()),
         ("message_definition", msgdef.encode())]
    )  # fmt: skip
    return head + data


def write_ros1(path: Path, topics: Sequence[Ros1Topic], typestore: Typestore) -> None:
    """Write *topics* as a new ROS1 bag at *path* (refusing to overwrite).

    Raises
    ------
    FileExistsError
        If *path* exists.
    """
    sizes = []
    for topic in topics:
        if isinstance(topic.payloads, bytes):
            sizes.append(np.full(topic.times.size, topic.size, dtype=np.int64))
        else:
            sizes.append(np.fromiter(map(len, topic.payloads), np.int64, count=len(topic.payloads)))
    conns = b"".join(_connection(cid, topic, typestore) for cid, topic in enumerate(topics))
    times = np.concatenate([t.times for t in topics]) if topics else np.empty(0, np.int64)
    which = np.concatenate([np.full(t.times.size, i) for i, t in enumerate(topics)]).astype(
        np.int64
    )
    record = np.concatenate(sizes) + _PREFIX.itemsize
    order = np.argsort(times, kind="stable")
    starts = np.empty_like(record)
    starts[order] = len(conns) + np.concatenate(([0], np.cumsum(record[order])[:-1]))
    chunk = np.zeros(len(conns) + int(record.sum()), dtype=np.uint8)
    chunk[: len(conns)] = np.frombuffer(conns, np.uint8)
    prefix = np.zeros(times.size, dtype=_PREFIX)
    prefix["hlen"], prefix["op_len"], prefix["op_key"], prefix["op"] = 38, 4, b"op=", _OP_MSGDATA
    prefix["conn_len"], prefix["conn_key"], prefix["conn"] = 9, b"conn=", which
    prefix["time_len"], prefix["time_key"] = 13, b"time="
    prefix["sec"], prefix["nsec"] = times // 1_000_000_000, times % 1_000_000_000
    prefix["dlen"] = record - _PREFIX.itemsize
    chunk[starts[:, None] + np.arange(_PREFIX.itemsize)] = prefix.view(np.uint8).reshape(
        -1, _PREFIX.itemsize
    )
    offset = 0
    for topic in topics:
        mine = slice(offset, offset + topic.times.size)
        offset += topic.times.size
        data_at = starts[mine] + _PREFIX.itemsize
        if isinstance(topic.payloads, bytes):
            matrix = np.frombuffer(topic.payloads, np.uint8).reshape(-1, topic.size)
            chunk[data_at[:, None] + np.arange(topic.size)] = matrix
        else:
            for at, payload in zip(data_at.tolist(), topic.payloads, strict=False):
                chunk[at : at + len(payload)] = np.frombuffer(payload, np.uint8)
    with path.open("xb") as out:
        out.write(b"#ROSBAG V2.0\n")
        out.write(bytes(_BAG_HEADER_SIZE))
        chunk_pos = out.tell()
        out.write(
            _header(
                [
                    ("op", bytes([_OP_CHUNK])),
                    ("compression", b"none"),
                    ("size", _U32.pack(chunk.size)),
                ]
            )
        )
        out.write(_U32.pack(chunk.size))
        out.write(chunk.tobytes())
        counts = []
        offset = 0
        for cid, topic in enumerate(topics):
            mine = slice(offset, offset + topic.times.size)
            offset += topic.times.size
            counts.append(topic.times.size)
            if not topic.times.size:
                continue
            entries = np.zeros(
                topic.times.size, dtype=[("sec", "<u4"), ("nsec", "<u4"), ("offset", "<u4")]
            )
            entries["sec"], entries["nsec"] = (
                topic.times // 1_000_000_000,
                topic.times % 1_000_000_000,
            )
            entries["offset"] = starts[mine]
            out.write(
                _header([("op", bytes([_OP_IDXDATA])), ("ver", _U32.pack(1)),
                         ("conn", _U32.pack(cid)), ("count", _U32.pack(topic.times.size))])
            )  # fmt: skip
            out.write(_U32.pack(entries.nbytes))
            out.write(entries.tobytes())
        index_pos = out.tell()
        out.write(conns)
        present = [(cid, n) for cid, n in enumerate(counts) if n]
        start = int(times.min()) if times.size else 0
        stop = int(times.max()) if times.size else 0
        out.write(
            _header([("op", bytes([_OP_CHUNK_INFO])), ("ver", _U32.pack(1)),
                     ("chunk_pos", struct.pack("<Q", chunk_pos)), ("start_time", _time(start)),
                     ("end_time", _time(stop)), ("count", _U32.pack(len(present)))])
        )  # fmt: skip
        out.write(_U32.pack(8 * len(present)))
        out.write(b"".join(_U32.pack(cid) + _U32.pack(n) for cid, n in present))
        head = _header(
            [("op", bytes([_OP_BAGHEADER])), ("index_pos", struct.pack("<Q", index_pos)),
             ("conn_count", _U32.pack(len(topics))), ("chunk_count", _U32.pack(1))]
        )  # fmt: skip
        out.seek(13)
        out.write(
            head
            + _U32.pack(_BAG_HEADER_SIZE - 4 - len(head))
            + b" " * (_BAG_HEADER_SIZE - 4 - len(head))
        )
