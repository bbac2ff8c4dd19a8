"""Output files (issue 11, points 7 and 8): modes, links, temporary files and
failures that end in one line and leave nothing behind."""

from __future__ import annotations

import errno
import os
import signal
import stat
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from semkg._atomic import TEMP_MARK, atomic_write
from semkg.cli import main
from semkg.data import thesis_study_path
from semkg.errors import OutputError


@pytest.fixture()
def umask() -> Iterator[None]:
    old = os.umask(0o022)
    yield
    os.umask(old)


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if TEMP_MARK in p.name)


@pytest.mark.parametrize(("mask", "expected"), [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_new_files_honour_the_umask(tmp_path: Path, mask: int, expected: int, umask: None) -> None:
    os.umask(mask)
    target = tmp_path / "out.txt"
    with atomic_write(target) as handle:
        handle.write("x")
    assert _mode(target) == expected


def test_a_replaced_file_keeps_its_mode(tmp_path: Path, umask: None) -> None:
    target = tmp_path / "kb.ttl"
    target.write_text("old", encoding="utf-8")
    target.chmod(0o640)
    with atomic_write(target) as handle:
        handle.write("new")
    assert target.read_text(encoding="utf-8") == "new" and _mode(target) == 0o640


def test_writing_through_a_link_writes_its_target(tmp_path: Path) -> None:
    real = tmp_path / "store" / "kb.ttl"
    real.parent.mkdir()
    real.write_text("old", encoding="utf-8")
    link = tmp_path / "kb.ttl"
    link.symlink_to(real)
    with atomic_write(link) as handle:
        handle.write("new")
    assert link.is_symlink() and real.read_text(encoding="utf-8") == "new"
    assert _leftovers(tmp_path) == [] and _leftovers(real.parent) == []


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_a_killed_write_leaves_a_named_temporary_that_the_next_write_removes(
    tmp_path: Path,
) -> None:
    target = tmp_path / "kb.nt"
    script = (
        "import os, signal, sys\n"
        "from semkg._atomic import atomic_write\n"
        "with atomic_write(sys.argv[1]) as handle:\n"
        "    handle.write('half')\n"
        "    handle.flush()\n"
        "    os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    done = subprocess.run([sys.executable, "-c", script, str(target)], check=False)
    assert done.returncode == -signal.SIGKILL
    (left,) = _leftovers(tmp_path)
    assert left.startswith(f".kb.nt{TEMP_MARK}") and not target.exists()
    # A live process's temporary file (a concurrent write) is not touched.
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        live = tmp_path / f".kb.nt{TEMP_MARK}{sleeper.pid}-0123abcd"
        live.write_text("busy", encoding="utf-8")
        other = tmp_path / f".other.nt{TEMP_MARK}{_dead_pid()}-0123abcd"
        other.write_text("someone else's", encoding="utf-8")
        with atomic_write(target) as handle:
            handle.write("whole")
        assert target.read_text(encoding="utf-8") == "whole"
        assert _leftovers(tmp_path) == sorted([live.name, other.name])
    finally:
        sleeper.kill()
        sleeper.wait()


@pytest.mark.parametrize(
    ("where", "words"),
    [
        ("missing/kb.ttl", "the folder"),
        (".", "is a directory"),
        ("", "empty"),
        ("/proc/semkg-kb.ttl", "cannot be written"),
    ],
)
def test_impossible_targets_are_one_line_errors(tmp_path: Path, where: str, words: str) -> None:
    target = where if where in ("", "/proc/semkg-kb.ttl") else str(tmp_path / where)
    with pytest.raises(OutputError, match=words) as caught, atomic_write(target) as handle:
        handle.write("x")
    assert "\n" not in str(caught.value)
    assert _leftovers(tmp_path) == []


@pytest.mark.parametrize(
    ("code", "words"), [(errno.ENOSPC, "no space left"), (errno.EROFS, "read-only file system")]
)
def test_full_or_read_only_disks_keep_the_old_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, code: int, words: str
) -> None:
    target = tmp_path / "kb.ttl"
    target.write_text("old", encoding="utf-8")

    def fail(fd: int) -> None:
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(os, "fsync", fail)
    with (
        pytest.raises(OutputError, match=f"kb.ttl: cannot be written \\({words}"),
        atomic_write(target) as handle,
    ):
        handle.write("new")
    assert target.read_text(encoding="utf-8") == "old" and _leftovers(tmp_path) == []


def test_an_error_of_the_block_is_not_relabelled(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError), atomic_write(tmp_path / "out.txt") as handle:
        handle.write("x")
        open(tmp_path / "absent.txt", encoding="utf-8").close()
    assert _leftovers(tmp_path) == [] and not (tmp_path / "out.txt").exists()


@pytest.mark.parametrize(
    "argv",
    [
        ["build", str(thesis_study_path()), "-o", "{out}"],
        ["export", "{kb}", "--to", "owl", "-o", "{out}"],
        ["export", "{kb}", "--to", "problog", "-o", "{out}"],
        ["plot", "{kb}", "--kind", "heatmap", "-o", "{out}"],
    ],
)
@pytest.mark.parametrize("out", ["missing/file.out", "folder", "/proc/semkg.out"])
def test_commands_refuse_impossible_outputs_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], out: str
) -> None:
    kb = tmp_path / "kb.ttl"
    assert main(["build", str(thesis_study_path()), "-o", str(kb)]) == 0
    (tmp_path / "folder").mkdir()
    target = out if out.startswith("/") else str(tmp_path / out)
    capsys.readouterr()
    code = main([a.format(out=target, kb=kb) for a in argv])
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and err.startswith("semkg: error: ")
    assert target.rsplit("/", 1)[0] in err or target in err
    assert _leftovers(tmp_path) == [] and not (tmp_path / "missing").exists()


def test_simulate_into_an_impossible_folder_is_one_line(
    capsys: pytest.CaptureFixture[str],
) -> None:
    argv = ["simulate", "-o", "/proc/semkg-study", "--participants", "1", "--no-progress"]
    assert main(argv) == 1
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and "/proc/semkg-study" in lines[0]
