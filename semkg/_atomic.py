"""Atomic file writing: a file appears complete or not at all.

The data goes to a temporary file beside the target, named
``.NAME.semkg-tmp-PID-XXXXXXXX``, which is renamed onto the target once it
is complete. So:

* a failed or interrupted write (an error, a full disk, ``kill -9``) never
  leaves a half-written target; the old file, if any, stays as it was;
* the new file gets the mode an ordinary ``open(path, "w")`` would give it
  (``0666`` less the umask), or the mode of the file it replaces;
* writing to a symbolic link replaces the file the link points to, and the
  link stays a link;
* temporary files that a killed run left beside the same target are
  removed by the next write to it (only those whose process is gone).

Every failure is an :class:`~semkg.errors.OutputError` naming the file and
the cause in one line.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path
from typing import IO, Literal, overload

from semkg.errors import OutputError

__all__ = ["TEMP_MARK", "atomic_write", "output_target", "remove_stale"]

#: What every temporary file's name contains (after ``.NAME``).
TEMP_MARK = ".semkg-tmp-"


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

    Raises
    ------
    OutputError
        For an empty path, a missing folder, a directory or special file
        at *path*, a read-only or full file system, or any other failure to
        create, write or rename the file.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "out.txt"
    >>> with atomic_write(target) as handle:
    ...     _ = handle.write("done")
    >>> target.read_text()
    'done'
    """
    target = output_target(path)
    if binary:
        return _atomic(target, "wb", None)
    return _atomic(target, "w", encoding)


def output_target(path: str | os.PathLike[str]) -> Path:
    """The file a write to *path* replaces: *path*, or where its link points.

    Raises
    ------
    OutputError
        For an empty path, a missing folder, a directory or a special file.
    """
    text = os.fspath(path)
    if not str(text).strip():
        raise OutputError("the output path is empty")
    given = Path(path)
    # A link (even a chain of them, or one to a file not yet there) is
    # followed, so the file it names is replaced and the link survives.
    target = Path(os.path.realpath(given)) if given.is_symlink() else given
    if target.is_dir():
        raise OutputError(f"{given}: is a directory, not a file")
    if target.exists() and not target.is_file():
        raise OutputError(f"{given}: is not a regular file")
    folder = target.parent
    if not folder.is_dir():
        what = "does not exist" if not folder.exists() else "is not a folder"
        raise OutputError(f"{given}: the folder {folder} {what}")
    return target


def _umask() -> int:
    # /proc tells the umask without changing it (os.umask would, briefly,
    # for every thread of the process).
    with (
        contextlib.suppress(OSError, ValueError),
        open("/proc/self/status", encoding="ascii") as status,
    ):
        for line in status:
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _mode(target: Path) -> int:
    try:
        return target.stat().st_mode & 0o7777
    except FileNotFoundError:
        return 0o666 & ~_umask()
    except OSError as err:
        raise OutputError(f"{target}: cannot be replaced ({_cause(err)})") from err


def _cause(err: OSError) -> str:
    if err.errno == errno.ENOSPC:
        return "no space left on the device"
    if err.errno == errno.EROFS:
        return "read-only file system"
    return err.strerror or type(err).__name__


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    return True


def remove_stale(target: Path) -> list[Path]:
    """Delete the temporary files of earlier, dead writes to *target*."""
    pattern = re.compile(re.escape(f".{target.name}{TEMP_MARK}") + r"(\d+)-[0-9a-f]{8}$")
    removed: list[Path] = []
    try:
        entries = list(os.scandir(target.parent))
    except OSError:
        return removed
    for entry in entries:
        match = pattern.match(entry.name)
        if match and int(match.group(1)) != os.getpid() and not _alive(int(match.group(1))):
            with contextlib.suppress(OSError):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
    return removed


@contextmanager
def _atomic(target: Path, mode: str, encoding: str | None) -> Iterator[IO[str]]:
    remove_stale(target)
    permissions = _mode(target)
    tmp = target.parent / f".{target.name}{TEMP_MARK}{os.getpid()}-{secrets.token_hex(4)}"
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except OSError as err:
        raise OutputError(f"{target}: cannot be written ({_cause(err)})") from err
    try:
        try:
            os.fchmod(fd, permissions)
            handle = os.fdopen(fd, mode, encoding=encoding, newline="" if encoding else None)
        except BaseException:
            os.close(fd)
            raise
        with handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        if err.filename not in (None, str(tmp), str(target)):
            raise  # not this file's failure (e.g. reading an input inside the block)
        raise OutputError(f"{target}: cannot be written ({_cause(err)})") from err
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
