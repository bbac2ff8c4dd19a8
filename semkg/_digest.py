"""Content digests of large files: SHA-256 over the SHA-256 of each 32 MiB chunk.

Hashing chunk by chunk lets the chunks be hashed in parallel (hashlib
releases the GIL) and a file be hashed as it is written, with at most one
chunk in memory. The serving cache keys its stores by this digest and the
node index of a KB file (:mod:`semkg.rdf._nodeindex`) records it.
"""

from __future__ import annotations

import hashlib
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

__all__ = ["ChunkedDigest", "content_digest", "copy_with_digest", "file_digest"]

#: Bytes hashed per task; the chunk digests are hashed again into one.
_CHUNK = 32 * 1024 * 1024


def _combine(digests: list[bytes]) -> str:
    return hashlib.sha256(b"".join(digests)).hexdigest()


def content_digest(data: bytes | memoryview) -> str:
    """SHA-256 over the SHA-256 of each 32 MiB chunk, chunks hashed in parallel.

    Examples
    --------
    >>> content_digest(b"abc") == content_digest(b"abc") != content_digest(b"abd")
    True
    """
    view = memoryview(data)
    chunks = [view[i : i + _CHUNK] for i in range(0, len(view), _CHUNK)] or [view]
    with ThreadPoolExecutor(max_workers=min(len(chunks), os.cpu_count() or 1)) as pool:
        digests = list(pool.map(lambda chunk: hashlib.sha256(chunk).digest(), chunks))
    return _combine(digests)


class ChunkedDigest:
    """:func:`content_digest` of bytes given piece by piece (as a file is written).

    Examples
    --------
    >>> digest = ChunkedDigest()
    >>> digest.update(b"ab"); digest.update(b"c")
    >>> digest.hexdigest() == content_digest(b"abc")
    True
    """

    def __init__(self) -> None:
        self._digests: list[bytes] = []
        self._chunk = hashlib.sha256()
        self._filled = 0

    def update(self, data: bytes | memoryview) -> None:
        """Hash *data*, the bytes that follow those given so far."""
        view = memoryview(data)
        while len(view):
            take = min(len(view), _CHUNK - self._filled)
            self._chunk.update(view[:take])
            self._filled += take
            view = view[take:]
            if self._filled == _CHUNK:
                self._digests.append(self._chunk.digest())
                self._chunk, self._filled = hashlib.sha256(), 0

    def hexdigest(self) -> str:
        """The digest of every byte given (an empty input hashes as one empty chunk)."""
        tail = [self._chunk.digest()] if self._filled or not self._digests else []
        return _combine(self._digests + tail)


def copy_with_digest(source: Path, target: Path) -> str:
    """Copy *source* to *target* chunk by chunk; the :func:`content_digest` of
    the bytes copied (the copy's, whatever happens to *source* meanwhile).
    At most one chunk is held in memory."""
    digests = []
    with source.open("rb") as reading, target.open("wb") as writing:
        while chunk := reading.read(_CHUNK):
            writing.write(chunk)
            digests.append(hashlib.sha256(chunk).digest())
    if not digests:
        return content_digest(b"")
    return _combine(digests)


def file_digest(path: Path) -> str:
    """:func:`content_digest` of a file's bytes, read chunk by chunk.

    Each chunk is read with ``pread`` (not mapped: a file truncated while it
    is hashed would kill a mapping reader with SIGBUS; here it only gives
    another digest), in parallel, holding one chunk per thread at a time.
    """
    with path.open("rb") as handle:
        fd = handle.fileno()
        size = os.fstat(fd).st_size
        if size == 0:
            return content_digest(b"")

        def chunk_digest(offset: int) -> bytes:
            return hashlib.sha256(os.pread(fd, _CHUNK, offset)).digest()

        offsets = range(0, size, _CHUNK)
        with ThreadPoolExecutor(max_workers=min(len(offsets), os.cpu_count() or 1)) as pool:
            digests = list(pool.map(chunk_digest, offsets))
    return _combine(digests)
