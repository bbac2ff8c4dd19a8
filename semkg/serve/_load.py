"""Load a KB file once into both views the server needs.

A *snapshot* is one reading of the KB file: its bytes are copied to a
private directory, bulk-loaded into an on-disk Oxigraph store (which the
SPARQL worker processes open read-only) and read as a
:class:`~semkg.kb.KnowledgeBase` (for the JSON endpoints). Both views come
from the same bytes, even when the file is rewritten while it is being read.
With a :class:`~semkg.serve._store_cache.StoreCache`, both views are kept
under the hash of those bytes and a later reading of the same bytes opens
them instead of loading again.

:func:`load_dataset` is the other way in (``semkg serve --any-rdf``): any
RDF file, named graphs included, goes into the store as it is, with no KB
reading and no KB checks, for SPARQL only.
"""

from __future__ import annotations

import logging
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import pyoxigraph

from semkg.errors import RDFFormatError
from semkg.kb import KnowledgeBase
from semkg.rdf import RDF_FORMATS, guess_format, oxigraph_format
from semkg.rdf._reader import read_copy
from semkg.serve._store_cache import CachedStore, StoreCache, copy_with_digest, file_digest

__all__ = ["Snapshot", "load_dataset", "load_snapshot"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Snapshot:
    """One reading of the KB file.

    Attributes
    ----------
    kb
        The knowledge base, for the JSON endpoints (None for a dataset
        served with :func:`load_dataset`).
    store_dir
        The Oxigraph store directory the SPARQL workers open read-only.
    triples
        Number of triples (quads, in every graph) in the store.
    stamp
        ``(mtime_ns, size)`` of the file when it was read.
    named_graphs
        Number of named graphs in the store.
    cached
        True when the store and KB live in a store cache (which outlives
        the snapshot) rather than in a private directory.
    reused
        True when they were found in the cache, not loaded now.
    entry
        The cache entry served, if any: while the snapshot holds it, the
        entry's shared lock keeps other processes from pruning it.
    """

    kb: KnowledgeBase | None
    store_dir: Path
    triples: int
    stamp: tuple[int, int]
    named_graphs: int = 0
    cached: bool = False
    reused: bool = False
    #: The cache entry served, whose lease keeps it from being pruned meanwhile.
    entry: CachedStore | None = field(default=None, compare=False, repr=False)

    def discard(self) -> None:
        """Delete the private copy and store (once no worker uses them); a
        cached store stays for the next start."""
        if not self.cached:
            shutil.rmtree(self.store_dir.parent, ignore_errors=True)


def file_stamp(path: Path) -> tuple[int, int]:
    """``(mtime_ns, size)`` of *path*: what the reloader watches."""
    stat = path.stat()
    return (stat.st_mtime_ns, stat.st_size)


def load_snapshot(
    path: str | os.PathLike[str], *, trust: bool = False, cache: StoreCache | None = None
) -> Snapshot:
    """Read the KB file at *path* into a :class:`Snapshot` (checked unless *trust*).

    With *cache*, the file's bytes are hashed first: an entry for that hash
    is opened as it is; otherwise the KB is loaded and kept there.

    Raises
    ------
    RDFFormatError
        For a missing file, a syntax error, or RDF that is not a semkg KB.
    """
    source = Path(path)
    suffix = source.suffix.lower()
    if suffix and suffix not in RDF_FORMATS:
        raise RDFFormatError(
            f"{source}: a semkg KB is Turtle, N-Triples, JSON-LD or RDF/XML "
            f"({', '.join(sorted(RDF_FORMATS))}), not {suffix!r}; "
            "serve another RDF file for SPARQL only with --any-rdf"
        )
    fmt = guess_format(source)
    if cache is not None and not cache.usable():
        cache = None  # said why in a warning; the KB is loaded afresh
    if cache is not None:
        try:
            stamp, digest = file_stamp(source), file_digest(source)
        except OSError as err:
            raise RDFFormatError(f"{source}: cannot read ({err.strerror or err})") from err
        entry = cache.find(digest, fmt, trust=trust)
        if entry is not None:
            logger.info("opened the kept store of %s (%d triples)", source, entry.triples)
            return Snapshot(
                kb=entry.kb,
                store_dir=entry.store_dir,
                triples=entry.triples,
                stamp=stamp,
                cached=True,
                reused=True,
                entry=entry,
            )
    work = Path(tempfile.mkdtemp(prefix="semkg-serve-"))
    try:
        # A private copy, made chunk by chunk (a large KB is never held in
        # memory whole); the entry is named by the bytes copied just now.
        copy = work / f"kb{source.suffix}"
        stamp, digest = _copy(source, copy)
        try:
            kb = read_copy(copy, source, digest, format=fmt, trust=trust)
        except RDFFormatError as err:  # name the user's file, not the private copy
            message = str(err).replace(str(copy), str(source))
            if "no semkg KB found" in message:
                message += "; serve other RDF for SPARQL only with --any-rdf"
            raise type(err)(message) from err

        def build(store_dir: Path) -> int:
            store = pyoxigraph.Store(str(store_dir))
            store.bulk_load(path=str(copy), format=oxigraph_format(source))
            triples = len(store)
            # A bulk load leaves many overlapping files; compacting them once
            # made each lookup of a read-only worker about 4x cheaper (an
            # objects_for_action on 200 x 1,000: 200 ms of CPU before, 55 after).
            store.optimize()
            store.flush()
            del store
            return triples

        entry = None
        if cache is not None:
            entry = cache.add(digest, fmt, trust=trust, kb=kb, build=build)
            store_dir, triples = entry.store_dir, entry.triples
        else:
            store_dir = work / "store"
            triples = build(store_dir)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    if cache is not None:
        shutil.rmtree(work, ignore_errors=True)
    logger.info(
        "loaded %s: %d triples, %d actions x %d objects",
        source,
        triples,
        len(kb.actions),
        len(kb.objects),
    )
    return Snapshot(
        kb=kb,
        store_dir=store_dir,
        triples=triples,
        stamp=stamp,
        cached=cache is not None,
        entry=entry,
    )


def _copy(source: Path, target: Path) -> tuple[tuple[int, int], str]:
    """The stamp of *source* and the digest of its bytes, copied to *target*;
    RDFFormatError naming it otherwise."""
    try:
        return file_stamp(source), copy_with_digest(source, target)
    except OSError as err:
        raise RDFFormatError(f"{source}: cannot read ({err.strerror or err})") from err


def dataset_format(path: Path) -> pyoxigraph.RdfFormat:
    """Oxigraph's format for an RDF file by suffix; RDFFormatError when unknown.

    Examples
    --------
    >>> dataset_format(Path("data.trig")).name, dataset_format(Path("kb.owl")).name
    ('TriG', 'RDF/XML')
    """
    suffix = path.suffix.lower().lstrip(".")
    fmt = pyoxigraph.RdfFormat.from_extension("rdf" if suffix == "owl" else suffix)
    if fmt is None or fmt == pyoxigraph.RdfFormat.N3:
        raise RDFFormatError(
            f"{path}: cannot tell the RDF format from the suffix {path.suffix!r}; expected "
            ".nq, .trig, .nt, .ttl, .rdf, .owl, .xml or .jsonld"
        )
    return fmt


def load_dataset(path: str | os.PathLike[str]) -> Snapshot:
    """Bulk-load any RDF file at *path* into a :class:`Snapshot` with no KB.

    N-Quads and TriG keep their named graphs; the triple formats fill the
    default graph. Relative IRIs in the file resolve against the file's
    ``file:`` IRI.

    Raises
    ------
    RDFFormatError
        For a missing file, an unknown suffix or a syntax error (naming the
        file and the line).
    """
    source = Path(path)
    fmt = dataset_format(source)
    work = Path(tempfile.mkdtemp(prefix="semkg-serve-"))
    try:
        copy = work / f"data{source.suffix}"
        stamp, _ = _copy(source, copy)
        store_dir = work / "store"
        store = pyoxigraph.Store(str(store_dir))
        try:
            store.bulk_load(path=str(copy), format=fmt, base_iri=source.resolve().as_uri())
        except (SyntaxError, ValueError) as err:
            detail = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise RDFFormatError(f"{source}: cannot parse as {fmt.name} ({detail})") from err
        triples = len(store)
        graphs = sum(1 for _ in store.named_graphs())
        store.optimize()  # compacted once, read by every worker (see load_snapshot)
        store.flush()
        del store
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    logger.info("loaded %s: %d quads in %d named graphs", source, triples, graphs)
    return Snapshot(kb=None, store_dir=store_dir, triples=triples, stamp=stamp, named_graphs=graphs)
