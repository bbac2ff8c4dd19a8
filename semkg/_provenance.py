"""How a KB records the files it was built from, without their paths.

A source is recorded as an RFC 6920 *named information* IRI: the SHA-256 of
the file's bytes (base64url, no padding) and the file's name, never its
folder::

    ni:///sha-256;f4OxZX_x_FO5LcGBSKHWXfwtSx-j1ncoSt3SABJtkGk?name=episodes.csv

So a served or shared KB tells which data it came from (and whether a file
at hand is that data) but not where that data lay on the builder's disk.
"""

from __future__ import annotations

import base64
import hashlib
import os
from pathlib import Path
from urllib.parse import parse_qs, quote, unquote, urlparse

__all__ = ["file_record", "source_iri", "source_parts"]

_NI = "ni:///sha-256;"
_CHUNK = 1 << 20


def file_record(name: str, data: bytes) -> str:
    """The source IRI of a file called *name* (a base name) holding *data*.

    Examples
    --------
    >>> file_record("e.csv", b"")
    'ni:///sha-256;47DEQpj8HBSa-_TImW-5JCeuQeRkm5NMpJWZG3hSuFU?name=e.csv'
    """
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode("ascii")
    return f"{_NI}{digest}?name={quote(name, safe='')}"


def source_iri(source: str | os.PathLike[str]) -> str:
    """The IRI the KB records for *source*.

    A source that is already a record is kept; a readable file is hashed
    now; anything else (a folder, a file gone since) keeps only its name.
    """
    text = os.fspath(source)
    if text.startswith(_NI):
        return text
    path = Path(text)
    try:
        if path.is_file():
            digest = hashlib.sha256()
            with path.open("rb") as handle:
                while chunk := handle.read(_CHUNK):
                    digest.update(chunk)
            encoded = base64.urlsafe_b64encode(digest.digest()).rstrip(b"=").decode("ascii")
            return f"{_NI}{encoded}?name={quote(path.name, safe='')}"
    except OSError:
        pass
    return f"urn:semkg:source:{quote(path.name or text, safe='')}"


def source_parts(iri: str) -> tuple[str, str | None]:
    """``(file name, SHA-256 as hex or None)`` of a recorded source IRI.

    Examples
    --------
    >>> source_parts(file_record("e.csv", b""))[0]
    'e.csv'
    """
    if iri.startswith(_NI):
        parsed = urlparse(iri)
        encoded = parsed.path.split(";", 1)[1]
        digest = base64.urlsafe_b64decode(encoded + "=" * (-len(encoded) % 4)).hex()
        names = parse_qs(parsed.query).get("name", [""])
        return names[0], digest
    if iri.startswith("urn:semkg:source:"):
        return unquote(iri[len("urn:semkg:source:") :]), None
    return Path(urlparse(iri).path).name, None
