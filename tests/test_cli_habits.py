"""The command line's habits: did you mean, no abbreviations, -v anywhere, the
usage of the sub-command a wrong flag was given to."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from semkg.cli import build_parser, main

from .cli_tree import walk_parsers

COUNTS = Path(__file__).parent / "data" / "fig4_6_counts.csv"


def _usage_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Run ``semkg ARGV``, check it is a usage error (exit 2), return stderr."""
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    return capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "meant"),
    [
        (["analyse", "episodes.csv"], "analyze"),
        (["-v", "evalute"], "evaluate"),
        (["query", "objets-for", "cut the apple"], "objects-for"),
        (["sparql", "--list", "--format", "tabel"], "table"),
        (["build", str(COUNTS), "-o", "kb.ttl", "--rule", "thesys"], "thesis"),
    ],
)
def test_near_miss_gets_did_you_mean(
    argv: list[str], meant: str, capsys: pytest.CaptureFixture[str]
) -> None:
    err = _usage_error(argv, capsys)
    assert "invalid choice" in err
    assert f"did you mean {meant!r}?" in err


def test_far_miss_gets_no_guess(capsys: pytest.CaptureFixture[str]) -> None:
    err = _usage_error(["xyzzy"], capsys)
    assert "invalid choice: 'xyzzy'" in err and "did you mean" not in err


def test_every_parser_refuses_abbreviations() -> None:
    parsers = dict(walk_parsers(build_parser()))
    assert len(parsers) > len(("semkg", "query objects-for")) + 13
    assert {name for name, p in parsers.items() if p.allow_abbrev} == set()


def test_abbreviated_flag_is_refused_with_the_subcommand_usage(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    kb = tmp_path / "kb.ttl"
    # '--rul' would be '--rule' to argparse by default
    err = _usage_error(["build", str(COUNTS), "-o", str(kb), "--rul", "thesis"], capsys)
    assert err.startswith("usage: semkg build ")
    assert "semkg build: error: unrecognized arguments: --rul thesis; did you mean '--rule'?" in err
    assert not kb.exists()


def test_unknown_flag_of_a_nested_command_shows_its_usage(
    capsys: pytest.CaptureFixture[str],
) -> None:
    argv = ["query", "objects-for", "cut the apple", "--kb", "kb.ttl", "--formt", "json"]
    err = _usage_error(argv, capsys)
    assert err.startswith("usage: semkg query objects-for ")
    assert "unrecognized arguments: --formt json; did you mean '--format'?" in err
    err = _usage_error(["query", "actions-for", "pen", "--kb", "kb.ttl", "--zzz"], capsys)
    assert err.startswith("usage: semkg query actions-for ")
    assert "unrecognized arguments: --zzz" in err and "did you mean" not in err


@pytest.mark.parametrize(
    "argv",
    [
        ["-v", "build", "counts.csv", "-o", "kb.ttl"],
        ["build", "counts.csv", "-v", "-o", "kb.ttl"],
        ["build", "counts.csv", "-o", "kb.ttl", "--verbose"],
        ["query", "-v", "objects-for", "cut the apple", "--kb", "kb.ttl"],
        ["query", "objects-for", "cut the apple", "--kb", "kb.ttl", "-v"],
        ["--verbose", "serve", "kb.ttl"],
        ["serve", "kb.ttl", "-v"],
    ],
)
def test_verbose_before_or_after_the_command(argv: list[str]) -> None:
    assert build_parser().parse_args(argv).verbose is True


def test_no_verbose_flag_means_quiet() -> None:
    args = build_parser().parse_args(["build", "counts.csv", "-o", "kb.ttl"])
    assert args.verbose is False


def test_ingest_keeps_its_own_verbose() -> None:
    # ingest's -v prints what was detected per recording (its own flag)
    after = build_parser().parse_args(["ingest", "study", "-o", "e.csv", "-v"])
    assert after.ingest_verbose is True and after.verbose is False
    before = build_parser().parse_args(["-v", "ingest", "study", "-o", "e.csv"])
    assert before.verbose is True and before.ingest_verbose is False


@pytest.mark.parametrize("where", ["before", "after"])
def test_verbose_logs_in_either_place(tmp_path: Path, where: str) -> None:
    kb, nt = tmp_path / "kb.ttl", tmp_path / "kb.nt"
    assert main(["build", str(COUNTS), "-o", str(kb), "--rule", "thesis"]) == 0
    command = ["export", str(kb), "--to", "nt", "-o", str(nt)]
    argv = ["-v", *command] if where == "before" else [*command, "-v"]
    # a fresh interpreter: logging is configured once per process
    done = subprocess.run(
        [sys.executable, "-m", "semkg", *argv], capture_output=True, text=True, check=True
    )
    assert f"semkg: wrote {nt}" in done.stderr
    quiet = subprocess.run(
        [sys.executable, "-m", "semkg", *command], capture_output=True, text=True, check=True
    )
    assert "wrote" not in quiet.stderr
