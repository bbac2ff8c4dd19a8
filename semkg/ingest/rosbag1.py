"""Bulk access to the payloads of a ROS1 bag through its index.

rosbags' ROS1 reader yields one message at a time (a heap merge over the
index, a seek and a header parse per message), which costs more than all of
detection. The bag's index already says where every message of a connection
lies in its chunk; when the message records of a connection share one
header layout (as every writer produces them), the payload offsets of all its
messages follow with numpy, and PoseStamped payloads are then decoded in
place. Connections whose records do not fit are read the slow, general way
by the caller.
"""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from rosbags.rosbag1 import Reader

__all__ = ["PayloadTable", "payload_tables"]

_MSGDATA = 2  # ROS1 record opcode of message data
_U32 = struct.Struct("<I")

# (chunk bytes, start offsets, end offsets, log times in ns) of every payload
# of one connection, in time order.
PayloadTable = tuple[NDArray[np.uint8], NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]


def _u32_at(buf: NDArray[np.uint8], offsets: NDArray[np.int64]) -> NDArray[np.int64]:
    raw = np.ascontiguousarray(buf[offsets[:, None] + np.arange(4)])
    return raw.view("<u4").reshape(-1).astype(np.int64)


def _header_layout(header: bytes) -> tuple[list[int], int] | None:
    """Byte positions of field lengths and names in a record header, and of the op value."""
    fixed: list[int] = []
    op_at = -1
    pos = 0
    while pos + 4 <= len(header):
        (size,) = _U32.unpack_from(header, pos)
        field = header[pos + 4 : pos + 4 + size]
        name, sep, _ = field.partition(b"=")
        if not sep:
            return None
        fixed.extend(range(pos, pos + 4 + len(name) + 1))
        if name == b"op":
            op_at = pos + 4 + len(name) + 1
        pos += 4 + size
    return (fixed, op_at) if op_at >= 0 and pos == len(header) else None


def payload_tables(reader: Reader, connection_ids: list[int]) -> dict[int, PayloadTable] | None:
    """Payload offsets of every message of the given connections, or ``None``.

    ``None`` means some connection's records are not uniform (or the index
    disagrees with the chunks); the caller then iterates messages instead.
    """
    chunk_data: dict[int, NDArray[np.uint8]] = {}
    tables: dict[int, PayloadTable] = {}
    for conn_id in connection_ids:
        entries = np.asarray(reader.indexes.get(conn_id, []), dtype=np.int64).reshape(-1, 3)
        if entries.shape[0] == 0:
            continue
        positions = np.unique(entries[:, 1])
        for pos in positions.tolist():
            if pos not in chunk_data:
                chunk = reader.chunks[pos]
                bio = reader.bio
                if bio is None:
                    return None
                bio.seek(chunk.datapos)
                chunk_data[pos] = np.frombuffer(
                    chunk.decompressor(bio.read(chunk.datasize)), np.uint8
                )
        parts = [chunk_data[pos] for pos in positions.tolist()]
        bases = np.concatenate(([0], np.cumsum([p.size for p in parts])[:-1])).astype(np.int64)
        buf = np.concatenate(parts) if len(parts) > 1 else parts[0]
        starts = bases[np.searchsorted(positions, entries[:, 1])] + entries[:, 2]
        if np.any(starts + 8 > buf.size):
            return None
        header_len = _u32_at(buf, starts)
        if np.any(header_len != header_len[0]):
            return None
        hlen = int(header_len[0])
        if np.any(starts + 8 + hlen > buf.size):
            return None
        layout = _header_layout(buf[starts[0] + 4 : starts[0] + 4 + hlen].tobytes())
        if layout is None:
            return None
        fixed, op_at = layout
        columns = starts[:, None] + 4 + np.asarray(fixed)
        if np.any(buf[columns] != buf[columns[0]]) or np.any(buf[starts + 4 + op_at] != _MSGDATA):
            return None
        data_starts = starts + 8 + hlen
        data_ends = data_starts + _u32_at(buf, starts + 4 + hlen)
        if np.any(data_ends > buf.size):
            return None
        tables[conn_id] = (buf, data_starts, data_ends, entries[:, 0])
    return tables
