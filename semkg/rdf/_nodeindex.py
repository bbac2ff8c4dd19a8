"""The node index of a sparse KB's N-Triples file: its stored nodes as arrays, beside it.

Reading a sparse KB back means reading its stored nodes' counts, and in
N-Triples they are a few lines among about thirty per node: at 10^7 stored
pairs some 40 GB of text, minutes to read however it is parsed. So
:func:`semkg.rdf.write_kb` also writes ``NAME.nt.semkg-nodes.npz``: the
nodes' action and object, counts, pseudo-counts and type counts as arrays
(exactly what :func:`semkg.rdf._blocks.read_blocks` takes from the text),
the byte offset where the file's nodes begin, and the file's size,
modification time, inode and device and :func:`semkg._digest.content_digest`.

A trusted read (``read_kb(path, trust=True)``) of the file then parses its
first part only (classes, build record, prior) and takes the nodes from the
index, when the index still describes the file:

* it is the same file, untouched: the inode, device, size and modification
  time recorded when it was written (as a compiled Python module is trusted
  by its source's size and time; an editor or ``sed -i`` that saves by
  rename gives another inode), or else
* its content digest is the recorded one (a copy of the file, read in full
  once to hash it: still faster than parsing).

Otherwise, or when the index is unreadable or inconsistent, the index is
ignored and the file is read as text. So the index changes what a read
returns only for an edit in place that keeps the file's size and restores
its modification time to the nanosecond. A checked read never uses it: the check exists for files
one did not write, and an index beside such a file is no more trustworthy
than the file. The index holds numbers and IRIs only (``numpy.load`` with
``allow_pickle=False``), so reading one runs no code from it.
"""

from __future__ import annotations

import json
import logging
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from semkg._atomic import atomic_write
from semkg._digest import file_digest
from semkg.rdf._blocks import N_COUNTS, NodeTable

__all__ = ["INDEX_SUFFIX", "index_path", "read_node_index", "remove_node_index", "write_node_index"]

logger = logging.getLogger(__name__)

#: Appended to the KB file's name (``kb.nt`` -> ``kb.nt.semkg-nodes.npz``).
INDEX_SUFFIX = ".semkg-nodes.npz"
#: The layout of the index; an index of another version is ignored.
_VERSION = 1
_TYPE_CELLS = 8


def index_path(file: Path) -> Path:
    """Where the node index of *file* is kept."""
    return file.with_name(file.name + INDEX_SUFFIX)


def write_node_index(
    file: Path,
    nodes: NodeTable,
    written: os.stat_result,
    *,
    head_bytes: int,
    digest: str,
) -> Path:
    """Write the node index of *file*, atomically: its nodes start at byte
    *head_bytes*, *written* is the file's status as it was written (size,
    modification time, inode, device) and *digest* its content digest."""
    action, obj, counts = nodes.arrays()
    iris = sorted(nodes.iris, key=nodes.iris.__getitem__)
    pseudo_at = np.fromiter(nodes.pseudo.keys(), np.int64, len(nodes.pseudo))
    types_at = np.fromiter(nodes.types.keys(), np.int64, len(nodes.types))
    meta = {
        "version": _VERSION,
        "file_size": written.st_size,
        "file_mtime_ns": written.st_mtime_ns,
        "file_inode": written.st_ino,
        "file_device": written.st_dev,
        "file_digest": digest,
        "head_bytes": head_bytes,
        "nodes": nodes.size,
    }
    target = index_path(file)
    with atomic_write(target, binary=True) as handle:
        np.savez(
            handle,
            meta=np.array(json.dumps(meta)),
            iris=np.array(iris, dtype=np.str_),
            action=action,
            object=obj,
            counts=counts,
            pseudo_at=pseudo_at,
            pseudo=np.array(list(nodes.pseudo.values()), np.float64).reshape(-1, 2),
            types_at=types_at,
            types=np.array(list(nodes.types.values()), np.int64).reshape(-1, _TYPE_CELLS),
        )
    return target


def remove_node_index(file: Path) -> None:
    """Remove the node index of *file*, if any. One that cannot be removed is
    left with a warning: it describes another file, so no read uses it."""
    path = index_path(file)
    try:
        path.unlink(missing_ok=True)
    except OSError as err:
        logger.warning("%s: an old node index cannot be removed (%s)", path, err.strerror)


def read_node_index(
    file: Path, *, index: Path | None = None, digest: str | None = None
) -> tuple[NodeTable, int] | None:
    """The stored nodes of *file* and the byte offset where they begin, from
    its node index; None when there is no index, or it does not describe
    the file's current bytes, or it is unreadable or inconsistent.

    *index* is where the index is, when not beside *file* (the file is a
    copy of the one it was written for), and *digest* the file's content
    digest when the caller has it already (computed while copying): then
    the file is not read again to hash it.
    """
    path = index_path(file) if index is None else index
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as stored:
            # The small entry first: a stale index is refused before its arrays are read.
            meta = json.loads(str(stored["meta"]))
            if not isinstance(meta, dict) or meta.get("version") != _VERSION:
                _ignored(path, "another layout")
                return None
            if not _describes(file, meta, digest):
                _ignored(path, f"{file.name} changed since it was written")
                return None
            table = _table({name: stored[name] for name in stored.files}, meta)
    except (OSError, EOFError, ValueError, KeyError, TypeError, zipfile.BadZipFile) as err:
        _ignored(path, f"unreadable: {err}")
        return None
    return table, int(meta["head_bytes"])


def _ignored(path: Path, why: str) -> None:
    logger.info("%s: node index not used (%s); the file is read as text", path, why)


def _describes(file: Path, meta: dict[str, Any], digest: str | None = None) -> bool:
    """True when the file's bytes are those the index was written for: the
    same file, untouched (same inode, device, size and modification time),
    or else the same bytes (content digest: *digest*, or else hashed now)."""
    info = file.stat()
    if info.st_size != meta["file_size"]:
        return False
    same_file = (info.st_ino, info.st_dev, info.st_mtime_ns) == (
        meta["file_inode"],
        meta["file_device"],
        meta["file_mtime_ns"],
    )
    if same_file:
        return True
    return bool((file_digest(file) if digest is None else digest) == meta["file_digest"])


def _table(arrays: dict[str, NDArray[Any]], meta: dict[str, Any]) -> NodeTable:
    """The node table the arrays hold, checked for shape, type and range.

    Raises
    ------
    ValueError
        For arrays that do not form a node table of ``meta["nodes"]`` nodes.
    """
    m = meta["nodes"]
    if not isinstance(m, int) or not isinstance(meta["head_bytes"], int):
        raise ValueError("node and byte counts must be integers")
    if not 0 <= meta["head_bytes"] <= meta["file_size"]:
        raise ValueError("the nodes' offset lies outside the file")
    iris = arrays["iris"]
    if iris.ndim != 1 or iris.dtype.kind != "U":
        raise ValueError("IRIs must be a list of strings")
    action, obj, counts = arrays["action"], arrays["object"], arrays["counts"]
    pseudo_at, pseudo = arrays["pseudo_at"], arrays["pseudo"]
    types_at, types = arrays["types_at"], arrays["types"]
    shapes = {
        "action": (action, (m,), "i"),
        "object": (obj, (m,), "i"),
        "counts": (counts, (m, N_COUNTS), "i"),
        "pseudo_at": (pseudo_at, (len(pseudo_at),), "i"),
        "pseudo": (pseudo, (len(pseudo_at), 2), "f"),
        "types_at": (types_at, (len(types_at),), "i"),
        "types": (types, (len(types_at), _TYPE_CELLS), "i"),
    }
    for name, (values, shape, kind) in shapes.items():
        if values.shape != shape or values.dtype.kind != kind:
            raise ValueError(f"{name} has shape {values.shape} and type {values.dtype}")
    for name, values, upper in (
        ("action", action, len(iris)),
        ("object", obj, len(iris)),
        ("pseudo_at", pseudo_at, m),
        ("types_at", types_at, m),
    ):
        if values.size and (values.min() < 0 or values.max() >= upper):
            raise ValueError(f"{name} numbers lie outside 0..{upper - 1}")
    if counts.size and counts.min() < 0:
        raise ValueError("counts must not be negative")
    return NodeTable.of(
        [str(iri) for iri in iris.tolist()],
        action.astype(np.int64, copy=False),
        obj.astype(np.int64, copy=False),
        counts.astype(np.int64, copy=False),
        {
            int(n): (float(a), float(b))
            for n, (a, b) in zip(pseudo_at.tolist(), pseudo.tolist(), strict=True)
        },
        {
            int(n): [int(c) for c in cell]
            for n, cell in zip(types_at.tolist(), types.tolist(), strict=True)
        },
    )
