"""Persisted stores: a KB file's Oxigraph store and KB, reused on the next start.

Bulk-loading millions of triples and reading them as a KB takes far longer
than serving needs to wait, and the result depends only on the file's bytes
and the code reading them. So a loaded KB is kept in a cache directory under
the SHA-256 of those bytes (with the semkg version, a stamp of its modules,
the Oxigraph version and whether the KB was checked): a
restart on the same bytes hashes the file and opens the kept store, while an
edited file has another hash, finds no entry and is loaded afresh. An entry
is written in a private temporary directory and renamed into place when it
is complete, so a reader never sees half an entry.

Entries hold a pickle of the KB, so the cache directory must be as trusted
as the user's own files: it is created with mode 0700, and a directory that
is a symbolic link, belongs to another user or is open to group or others is
not used at all (the KB is then loaded afresh, with a warning). A server
holds a shared lock on the entry it serves, and pruning removes only
entries nobody holds, whose names are cache keys.
"""

from __future__ import annotations

import fcntl
import functools
import hashlib
import json
import logging
import os
import pickle
import re
import shutil
import stat
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pyoxigraph

from semkg import __version__
from semkg._digest import content_digest, copy_with_digest, file_digest
from semkg.kb import KnowledgeBase

__all__ = [
    "CachedStore",
    "StoreCache",
    "content_digest",
    "copy_with_digest",
    "default_cache_dir",
    "file_digest",
]

logger = logging.getLogger(__name__)

#: Entries kept in one cache directory (the least recently used go first).
DEFAULT_MAX_ENTRIES = 4
#: A temporary build directory older than this is an interrupted build.
_STALE_BUILD_SECONDS = 24 * 3600
#: An entry opened more recently than this is never removed, even unlocked.
_IN_USE_SECONDS = 3600
#: The names :meth:`StoreCache.key` gives: nothing else in the directory is pruned.
_ENTRY_NAME = re.compile(r"[0-9a-f]{64}-[a-z0-9-]+-(checked|trusted)-semkg.+-oxigraph.+")


def default_cache_dir() -> Path:
    """Where stores are kept by default.

    ``$SEMKG_CACHE_DIR``, else ``$XDG_CACHE_HOME/semkg/stores``, else
    ``~/.cache/semkg/stores``.
    """
    explicit = os.environ.get("SEMKG_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "semkg" / "stores"


@functools.cache
def code_stamp() -> str:
    """A short hash of the size and modification time of semkg's own modules.

    The version number alone does not change while semkg is being edited; a
    KB read by other code must not be reused, so the code is part of the key.
    """
    package = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    # Modules and the shipped data (ontology, shapes, queries) alike.
    for file in sorted(p for p in package.rglob("*") if p.is_file() and p.suffix != ".pyc"):
        info = file.stat()
        digest.update(f"{file.relative_to(package)}:{info.st_size}:{info.st_mtime_ns};".encode())
    return digest.hexdigest()[:12]


def _is_private(directory: Path) -> bool:
    """True when *directory* is a real directory of this user closed to others."""
    info = os.lstat(directory)
    return (
        stat.S_ISDIR(info.st_mode)
        and info.st_uid == os.getuid()
        and info.st_mode & (stat.S_IRWXG | stat.S_IRWXO) == 0
    )


class _Lease:
    """A shared lock on an entry, held while a server uses its store."""

    def __init__(self, directory: Path) -> None:
        self._fd: int | None = os.open(directory / "lock", os.O_RDWR | os.O_CREAT, 0o600)
        fcntl.flock(self._fd, fcntl.LOCK_SH)

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # releases the lock
            self._fd = None

    def __del__(self) -> None:
        self.close()


@dataclass(frozen=True)
class CachedStore:
    """A complete cache entry: the store directory, its KB and size."""

    directory: Path
    kb: KnowledgeBase
    triples: int
    #: Keeps pruning away while this object lives (the serving generation holds it).
    lease: _Lease | None = field(default=None, compare=False, repr=False)

    @property
    def store_dir(self) -> Path:
        """The Oxigraph store (opened read-only by the SPARQL workers)."""
        return self.directory / "store"


def _dump_kb(kb: KnowledgeBase, path: Path) -> None:
    with path.open("wb") as handle:
        pickle.dump(kb, handle, protocol=pickle.HIGHEST_PROTOCOL)


@dataclass
class StoreCache:
    """A directory of persisted stores, one per KB content.

    Parameters
    ----------
    root
        The cache directory (created with mode 0700).
    max_entries
        Entries kept; adding one removes the least recently used beyond it.
    """

    root: Path
    max_entries: int = DEFAULT_MAX_ENTRIES

    def usable(self) -> bool:
        """Create the directory (mode 0700) if needed; False, with a warning, when
        it is a link, another user's, or open to others: its pickles are not run."""
        try:
            self.root.mkdir(parents=True, exist_ok=True, mode=0o700)
            if _is_private(self.root):
                return True
        except OSError as err:
            logger.warning("not using the store cache %s: %s", self.root, err)
            return False
        logger.warning(
            "not using the store cache %s: it must be a directory of yours closed to "
            "group and others (chmod 700)",
            self.root,
        )
        return False

    @staticmethod
    def key(digest: str, fmt: str, checked: bool) -> str:
        """The entry name for a KB content read in *fmt*, checked or not, by this
        semkg (its version and :func:`code_stamp`) and this Oxigraph."""
        state = "checked" if checked else "trusted"
        return (
            f"{digest}-{fmt}-{state}-semkg{__version__}.{code_stamp()}"
            f"-oxigraph{pyoxigraph.__version__}"
        )

    def find(self, digest: str, fmt: str, *, trust: bool) -> CachedStore | None:
        """The complete entry for this content, or None.

        A checked entry serves any request; one read with ``trust`` only
        serves ``trust`` requests. An entry that does not load is ignored.
        """
        if not self.root.is_dir():
            return None
        for checked in (True, False) if trust else (True,):
            directory = self.root / self.key(digest, fmt, checked)
            entry = self._open(directory, digest)
            if entry is not None:
                return entry
        return None

    def _open(self, directory: Path, digest: str) -> CachedStore | None:
        meta_file = directory / "meta.json"
        try:
            if not directory.is_dir():
                return None
            lease = _Lease(directory)
            # read after the lock: an entry pruned meanwhile is gone by now
            meta = json.loads(meta_file.read_text(encoding="utf-8"))
            if meta.get("digest") != digest or not (directory / "store").is_dir():
                return None
            triples = int(meta["triples"])
            if not _is_private(self.root):
                return None
            with (directory / "kb.pickle").open("rb") as handle:
                kb = pickle.load(handle)
            if not isinstance(kb, KnowledgeBase):
                return None
            os.utime(meta_file)  # most recently used
        except (  # an entry of another layout, truncated or unreadable: load afresh
            OSError,
            ValueError,
            KeyError,
            TypeError,
            AttributeError,
            ImportError,
            EOFError,
            pickle.UnpicklingError,
        ) as err:
            if directory.exists():
                logger.warning("ignoring the unreadable store cache entry %s: %s", directory, err)
            return None
        return CachedStore(directory, kb, triples, lease)

    def add(
        self,
        digest: str,
        fmt: str,
        *,
        trust: bool,
        kb: KnowledgeBase,
        build: Callable[[Path], int],
    ) -> CachedStore:
        """Build an entry (``build(store_dir)`` fills the store and returns its
        size) and move it into place in one rename; an entry another process
        completed meanwhile is used instead."""
        self.root.mkdir(parents=True, exist_ok=True, mode=0o700)
        target = self.root / self.key(digest, fmt, not trust)
        work = Path(tempfile.mkdtemp(prefix=".build-", dir=self.root))
        try:
            triples = build(work / "store")
            _dump_kb(kb, work / "kb.pickle")
            meta = {"digest": digest, "format": fmt, "triples": triples, "semkg": __version__}
            (work / "meta.json").write_text(json.dumps(meta), encoding="utf-8")
            try:
                work.rename(target)
            except OSError:
                if self._open(target, digest) is not None:  # completed by another process
                    shutil.rmtree(work, ignore_errors=True)
                else:  # a broken entry is in the way: move it aside, then ours in
                    trash = Path(tempfile.mkdtemp(prefix=".build-", dir=self.root))
                    try:
                        target.rename(trash / "broken")
                        work.rename(target)
                    except OSError:  # another process repaired it first
                        if self._open(target, digest) is None:
                            raise
                        shutil.rmtree(work, ignore_errors=True)
                    finally:
                        shutil.rmtree(trash, ignore_errors=True)
        except BaseException:
            shutil.rmtree(work, ignore_errors=True)
            raise
        self.prune(keep=target)
        entry = self._open(target, digest)
        if entry is None:
            raise OSError(f"{target}: the store cache entry cannot be read back")
        return entry

    def prune(self, *, keep: Path | None = None) -> None:
        """Remove the least recently used entries beyond ``max_entries`` and
        interrupted builds; never an entry a server holds, one opened within
        the last hour, or anything whose name is not a cache key."""
        entries: list[tuple[float, Path]] = []
        now = time.time()
        for child in self.root.iterdir():
            try:
                if child.name.startswith(".build-"):
                    if now - child.stat().st_mtime > _STALE_BUILD_SECONDS:
                        shutil.rmtree(child, ignore_errors=True)
                    continue
                if _ENTRY_NAME.fullmatch(child.name) and not child.is_symlink():
                    entries.append(((child / "meta.json").stat().st_mtime, child))
            except OSError:
                continue
        entries.sort(reverse=True)
        for used, child in entries[self.max_entries :]:
            if child != keep and now - used > _IN_USE_SECONDS:
                _remove_unheld(child)


def _remove_unheld(entry: Path) -> None:
    """Remove *entry* unless a server holds its lease."""
    try:
        fd = os.open(entry / "lock", os.O_RDWR | os.O_CREAT, 0o600)
    except OSError:
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:  # held: in use
        os.close(fd)
        return
    try:
        shutil.rmtree(entry, ignore_errors=True)
    finally:
        os.close(fd)
