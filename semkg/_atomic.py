"""Atomic file writing: a file appears complete or not at all."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path
from typing import IO, Literal, overload

__all__ = ["atomic_write"]


@overload
def atomic_write(
    path: str | os.PathLike[str], *, binary: Literal[False] = ..., encoding: str = ...
) -> AbstractContextManager[IO[str]]: ...


@overload
def atomic_write(
    path: str | os.PathLike[str], *, binary: Literal[True], encoding: str = ...
) -> AbstractContextManager[IO[bytes]]: ...


def atomic_write(
    path: str | os.PathLike[str], *, binary: bool = False, encoding: str = "utf-8"
) -> AbstractContextManager[IO[str]] | AbstractContextManager[IO[bytes]]:
    """Open a temporary file beside *path*; rename it onto *path* on success.

    If the ``with`` block raises, the temporary file is removed and *path*
    is left as it was (a failed build never leaves a half-written KB).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "out.txt"
    >>> with atomic_write(target) as handle:
    ...     _ = handle.write("done")
    >>> target.read_text()
    'done'
    """
    if binary:
        return _atomic(Path(path), "wb", None)
    return _atomic(Path(path), "w", encoding)


@contextmanager
def _atomic(target: Path, mode: str, encoding: str | None) -> Iterator[IO[str]]:
    directory = target.parent if str(target.parent) else Path(".")
    fd, tmp_name = tempfile.mkstemp(dir=directory, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, encoding=encoding, newline="" if encoding else None) as handle:
            yield handle
        os.replace(tmp_name, target)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise
