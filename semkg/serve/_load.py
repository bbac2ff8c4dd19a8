"""Load a KB file once into both views the server needs.

A *snapshot* is one reading of the KB file: its bytes are copied to a
private directory, bulk-loaded into an on-disk Oxigraph store (which the
SPARQL worker processes open read-only) and read as a
:class:`~semkg.kb.KnowledgeBase` (for the JSON endpoints). Both views come
from the same bytes, even when the file is rewritten while it is being read.
"""

from __future__ import annotations

import logging
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pyoxigraph

from semkg.errors import RDFFormatError
from semkg.kb import KnowledgeBase
from semkg.rdf import guess_format, oxigraph_format, read_kb

__all__ = ["Snapshot", "load_snapshot"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Snapshot:
    """One reading of the KB file.

    Attributes
    ----------
    kb
        The knowledge base, for the JSON endpoints.
    store_dir
        The Oxigraph store directory the SPARQL workers open read-only.
    triples
        Number of triples in the store.
    stamp
        ``(mtime_ns, size)`` of the file when it was read.
    """

    kb: KnowledgeBase
    store_dir: Path
    triples: int
    stamp: tuple[int, int]

    def discard(self) -> None:
        """Delete the private copy and store (once no worker uses them)."""
        shutil.rmtree(self.store_dir.parent, ignore_errors=True)


def file_stamp(path: Path) -> tuple[int, int]:
    """``(mtime_ns, size)`` of *path*: what the reloader watches."""
    stat = path.stat()
    return (stat.st_mtime_ns, stat.st_size)


def load_snapshot(path: str | os.PathLike[str], *, trust: bool = False) -> Snapshot:
    """Read the KB file at *path* into a :class:`Snapshot` (checked unless *trust*).

    Raises
    ------
    RDFFormatError
        For a missing file, a syntax error, or RDF that is not a semkg KB.
    """
    source = Path(path)
    work = Path(tempfile.mkdtemp(prefix="semkg-serve-"))
    try:
        try:
            stamp = file_stamp(source)
            data = source.read_bytes()
        except OSError as err:
            raise RDFFormatError(f"{source}: cannot read ({err.strerror})") from err
        copy = work / f"kb{source.suffix}"
        copy.write_bytes(data)
        try:
            kb = read_kb(copy, format=guess_format(source), trust=trust)
        except RDFFormatError as err:  # name the user's file, not the private copy
            raise type(err)(str(err).replace(str(copy), str(source))) from err
        store_dir = work / "store"
        store = pyoxigraph.Store(str(store_dir))
        store.bulk_load(path=str(copy), format=oxigraph_format(source))
        triples = len(store)
        store.flush()
        del store
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    logger.info(
        "loaded %s: %d triples, %d actions x %d objects",
        source,
        triples,
        len(kb.actions),
        len(kb.objects),
    )
    return Snapshot(kb=kb, store_dir=store_dir, triples=triples, stamp=stamp)
