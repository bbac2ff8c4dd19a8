"""The involvement nodes of a sparse KB file, and reading semkg's own N-Triples fast.

A general RDF parser hands over every triple as Python objects, and a
sparse KB of 10^6 stored pairs has some 3 * 10^7 of them, most of them
derived numbers a reader recomputes. semkg writes each stored node as one
block of lines, the ones a reader needs first (type, action, object, the
five counts, type counts, pseudo-counts), then the derived numbers, then the
class axiom of a required pair. :func:`read_blocks` matches those blocks with
one regular expression over large pieces of the file, keeps the needed
values as arrays, and hands every other line (classes, build record, size
terms, anything it does not recognise) to the general parser: a file of
another layout is read all the same, only slower.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from semkg._rdfterms import RDF, RDFS, XSD
from semkg.namespace import SEMKG_IRI

__all__ = ["NodeTable", "read_blocks"]

#: The counts a node table holds per node, in this order (that of semkg.episodes.CountTable).
COUNT_ORDER = (
    "episodes",
    "graspedEpisodes",
    "movedEpisodes",
    "stateChangedEpisodes",
    "involvedEpisodes",
)
N_COUNTS = len(COUNT_ORDER)
IntArray = NDArray[np.int64]


class NodeTable:
    """Involvement nodes gathered as arrays: action and object IRIs (as
    numbers into :attr:`iris`), counts, and the few pseudo-counts and
    involvement type counts; never a dictionary per node.

    Attributes
    ----------
    iris
        ``{class IRI: number}`` of the actions and objects the nodes name.
    names
        ``{node number: IRI}`` of the nodes read one by one (for messages).
    pseudo, types
        ``{node number: value}`` of the nodes with pseudo-counts or type counts.
    """

    def __init__(self) -> None:
        self.iris: dict[str, int] = {}
        self._by_bytes: dict[bytes, int] = {}  # the same numbers, by UTF-8 bytes
        self.names: dict[int, str] = {}
        self.pseudo: dict[int, tuple[float, float]] = {}
        self.types: dict[int, list[int]] = {}
        self._action: list[IntArray] = []
        self._object: list[IntArray] = []
        self._counts: list[IntArray] = []
        self._one: list[tuple[int, int, list[int]]] = []
        self.size = 0

    @classmethod
    def of(
        cls,
        iris: list[str],
        action: IntArray,
        obj: IntArray,
        counts: IntArray,
        pseudo: dict[int, tuple[float, float]],
        types: dict[int, list[int]],
    ) -> NodeTable:
        """A table of nodes given as arrays: *action* and *obj* number into
        *iris*, *counts* is ``(m, 5)`` in :data:`COUNT_ORDER`, *pseudo* and
        *types* are keyed by node number."""
        table = cls()
        table.iris = {iri: number for number, iri in enumerate(iris)}
        table._action, table._object = [np.asarray(action, np.int64)], [np.asarray(obj, np.int64)]
        table._counts = [np.asarray(counts, np.int64).reshape(-1, N_COUNTS)]
        table.pseudo, table.types = dict(pseudo), dict(types)
        table.size = len(table._action[0])
        return table

    def _iri(self, iri: str) -> int:
        number = self.iris.get(iri)
        if number is None:
            number = self.iris[iri] = len(self.iris)
        return number

    def add(
        self,
        name: str,
        action: str,
        obj: str,
        counts: list[int],
        pseudo: tuple[float, float] | None,
        types: list[int] | None,
    ) -> None:
        """Record one node (action and object as IRIs)."""
        if len(self._one) >= 65536:
            self._flush_one()
        number = self.size
        self.names[number] = name
        self._one.append((self._iri(action), self._iri(obj), counts))
        self._store_extras(number, pseudo, types)
        self.size += 1

    def _store_extras(
        self, number: int, pseudo: tuple[float, float] | None, types: list[int] | None
    ) -> None:
        if pseudo is not None:
            self.pseudo[number] = pseudo
        if types is not None:
            self.types[number] = types

    def _flush_one(self) -> None:
        if self._one:
            self._action.append(np.array([a for a, _, _ in self._one], np.int64))
            self._object.append(np.array([o for _, o, _ in self._one], np.int64))
            self._counts.append(np.array([c for _, _, c in self._one], np.int64))
            self._one = []

    def extend(
        self,
        actions: list[bytes],
        objects: list[bytes],
        counts: IntArray,
        pseudo: dict[int, tuple[float, float]],
        types: dict[int, list[int]],
    ) -> None:
        """Record a block of nodes (IRIs as UTF-8 bytes, *counts* ``(k, 5)``;
        *pseudo* and *types* keyed by position in the block)."""
        self._flush_one()
        first = self.size
        self._action.append(self._numbers(actions))
        self._object.append(self._numbers(objects))
        self._counts.append(np.asarray(counts, np.int64).reshape(-1, N_COUNTS))
        for position, value in pseudo.items():
            self.pseudo[first + position] = value
        for position, cell in types.items():
            self.types[first + position] = cell
        self.size += len(actions)

    def _numbers(self, iris: list[bytes]) -> IntArray:
        # IRIs repeat (a node per pair): each distinct one is decoded and looked up once.
        if not iris:
            return np.zeros(0, np.int64)
        distinct, inverse = np.unique(np.array(iris, dtype=np.bytes_), return_inverse=True)
        known = self._by_bytes
        numbers = np.array(
            [
                known[iri] if iri in known else known.setdefault(iri, self._iri(iri.decode()))
                for iri in distinct.tolist()
            ],
            np.int64,
        )
        return np.asarray(numbers[inverse.ravel()], np.int64)

    def arrays(self) -> tuple[IntArray, IntArray, IntArray]:
        """``(action IRI numbers, object IRI numbers, (m, 5) counts)`` in node order."""
        self._flush_one()
        if len(self._action) > 1:  # joined once, and kept joined
            self._action = [np.concatenate(self._action)]
            self._object = [np.concatenate(self._object)]
            self._counts = [np.concatenate(self._counts)]
        if not self._action:
            return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, N_COUNTS), np.int64)
        return self._action[0], self._object[0], self._counts[0]


def _e(text: str) -> bytes:
    return re.escape(text).encode("ascii")


_S = _e(SEMKG_IRI)
_NNI = _e(XSD + "nonNegativeInteger")
_DOUBLE = _e(XSD + "double")
#: The literal every stored node's first line ends with: the search for it
#: skips the derived numbers at the speed of a plain text search.
TYPE_TAIL = f"> <{RDF}type> <{SEMKG_IRI}Involvement> .\n".encode("ascii")
_COUNT_NAMES = (
    "episodes",
    "involvedEpisodes",
    "graspedEpisodes",
    "movedEpisodes",
    "stateChangedEpisodes",
)
#: The predicates read from a node: a line of one of them that the block did
#: not take (a form it does not expect) ends the block, and the file is then
#: read by the general parser, rather than the line being skipped.
_READ = b"|".join(
    name.encode()
    for name in (
        "action", "object", *_COUNT_NAMES, "involvementTypeCounts", "pseudoAlpha", "pseudoBeta"
    )
)  # fmt: skip
# Groups: node, action, object, five counts, type counts, pseudo alpha, pseudo beta.
_BLOCK = re.compile(
    re.escape(TYPE_TAIL)
    + rb"<(?P<n>[^>\s]+)> <" + _S + rb"action> <([^>\s]+)> \.\n"
    + rb"<(?P=n)> <" + _S + rb"object> <([^>\s]+)> \.\n"
    + b"".join(
        rb"<(?P=n)> <" + _S + name.encode() + rb'> "(\d{1,15})"\^\^<' + _NNI + rb"> \.\n"
        for name in _COUNT_NAMES
    )
    + rb"(?:<(?P=n)> <" + _S + rb'involvementTypeCounts> "([0-9= ]*)" \.\n)?'
    + rb"(?:<(?P=n)> <" + _S + rb'pseudoAlpha> "([-+0-9.eE]+)"\^\^<' + _DOUBLE + rb"> \.\n"
    + rb"<(?P=n)> <" + _S + rb'pseudoBeta> "([-+0-9.eE]+)"\^\^<' + _DOUBLE + rb"> \.\n)?"
    # The node's other lines (derived numbers, role hint), then its class axiom.
    + rb"(?:<(?P=n)> (?!<" + _S + rb"(?:" + _READ + rb")>)[^\n]*\n)*"
    + rb"(?:<[^>\s]+> <" + _e(RDFS) + rb"subClassOf> _:r\d+ \.\n(?:_:r\d+ [^\n]*\n){3})?"
)  # fmt: skip
_GROUPS = _BLOCK.groups + 1  # re.split: the text before a match, then its groups
#: Bytes read at a time (a few hundred MB of the file in memory at most).
PIECE = 1 << 27


def read_blocks(
    file: Path,
    feed: Callable[[bytes], None],
    parse_types: Callable[[str], list[int]],
    piece: int | None = None,
) -> NodeTable | None:
    """The stored nodes of a semkg N-Triples file as a :class:`NodeTable`;
    every other line is passed to *feed*, in order, as N-Triples text.

    Returns None when a node's first line does not have the subject its
    block has (the file is not semkg's layout): the caller reads the file
    with the general parser instead.

    Parameters
    ----------
    parse_types
        Turns involvement type counts text into the eight counts.
    piece
        Bytes read at a time (default :data:`PIECE`); a piece is cut before
        its last node's first line.
    """
    table = NodeTable()
    with file.open("rb") as handle:
        # One buffer, refilled in place: a piece is matched where it lies, and
        # only the unfinished node at its end is moved to the front. A small
        # file gets a buffer of its size (allocating the largest costs more
        # than reading a small KB).
        size = min(PIECE if piece is None else piece, os.fstat(handle.fileno()).st_size + 1)
        buffer = bytearray(size)
        view = memoryview(buffer)
        try:
            filled, ended = 0, False
            while True:
                while not ended and filled < size:
                    got = handle.readinto(view[filled:])
                    ended = not got
                    filled += got or 0
                if not filled:
                    return table
                end = filled if ended else _cut(buffer, filled)
                if not _piece(view[:end], table, feed, parse_types):
                    return None
                left = filled - end
                buffer[:left] = buffer[end:filled]
                filled = left
                if ended and not filled:
                    return table
        finally:
            view.release()


def _cut(buffer: bytearray, filled: int) -> int:
    """Where the piece in ``buffer[:filled]`` ends: before the line holding its
    last node's first line, or after its last full line (all of it if neither)."""
    at = buffer.rfind(TYPE_TAIL, 0, filled)
    cut = buffer.rfind(b"\n", 0, at) + 1 if at > 0 else 0
    if cut == 0:
        cut = buffer.rfind(b"\n", 0, filled) + 1
    return cut or filled


def _piece(
    text: memoryview,
    table: NodeTable,
    feed: Callable[[bytes], None],
    parse_types: Callable[[str], list[int]],
) -> bool:
    parts = re.split(_BLOCK, text) if text else [b""]
    rest: list[bytes] = parts[0::_GROUPS]
    names: list[bytes] = parts[1::_GROUPS]
    # Each block starts inside its first line: the text before it ends with
    # "<" + the node's IRI, which is checked and given back to that line.
    kept: list[bytes] = []
    previous = b"\x00"  # no node before the first: no text starts with it
    for before, name in zip(rest, names, strict=False):
        subject = b"<" + name
        if before == subject:
            previous = subject + b"> "
            continue
        if not before.endswith(b"\n" + subject) or before.startswith(previous):
            return False  # another layout, or lines of a node left over
        kept.append(before[: -len(subject)])
        previous = subject + b"> "
    if rest[-1].startswith(previous):
        return False
    kept.append(rest[-1])
    other = b"".join(kept)
    if other.strip():
        feed(other)
    if not names:
        return True
    # The lines come as _COUNT_NAMES; the table keeps COUNT_ORDER.
    lines = [parts[4 + _COUNT_NAMES.index(name) :: _GROUPS] for name in COUNT_ORDER]
    counts = np.array(lines, dtype=np.bytes_).astype(np.int64)
    pseudo = {
        position: (float(alpha), float(beta))
        for position, (alpha, beta) in enumerate(
            zip(parts[10::_GROUPS], parts[11::_GROUPS], strict=True)
        )
        if alpha is not None
    }
    types = {
        position: parse_types(cell.decode("ascii"))
        for position, cell in enumerate(parts[9::_GROUPS])
        if cell is not None
    }
    table.extend(parts[2::_GROUPS], parts[3::_GROUPS], counts.T, pseudo, types)
    return True
