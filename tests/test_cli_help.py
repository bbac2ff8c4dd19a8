"""CLI polish: every command's --help shows examples; tables are coloured and safe."""

from __future__ import annotations

import argparse
import contextlib
import io
import re
import shlex

import pytest
from rich.console import Console

from semkg.cli import _common, build_parser, main
from semkg.cli._common import OutputFormat, emit_rows

from .cli_tree import command_help, walk_parsers

COMMANDS = dict(walk_parsers(build_parser()))


def _examples(parser: argparse.ArgumentParser) -> list[list[str]]:
    """The ``semkg ...`` command lines of a help's examples, continuation
    lines joined and trailing comments dropped, as argument lists."""
    lines: list[str] = []
    current = ""
    for raw in (parser.epilog or "").splitlines():
        text = raw.strip()
        if not current and not text.startswith("semkg "):
            continue
        current = f"{current} {text}" if current else text
        if current.endswith("\\"):
            current = current[:-1]
            continue
        lines.append(current)
        current = ""
    return [shlex.split(line, comments=True) for line in lines]


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_help_examples_are_commands_that_parse(name: str) -> None:
    parser = COMMANDS[name]
    assert parser.formatter_class is argparse.RawDescriptionHelpFormatter, name
    examples = _examples(parser)
    assert examples, f"'{name} --help' shows no example"
    words = name.split()
    # at least one example runs the command itself (others may show the next step)
    assert any(argv[: len(words)] == words for argv in examples), (name, examples)
    for argv in examples:
        with contextlib.redirect_stderr(io.StringIO()) as err:
            try:
                build_parser().parse_args(argv[1:])
            except SystemExit:
                pytest.fail(f"example of '{name} --help' does not parse: {argv}: {err.getvalue()}")
    text = parser.format_help()
    assert "examples:" in text and f"usage: {name}" in text


def test_top_level_help_lists_every_command_with_its_summary(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with pytest.raises(SystemExit) as stopped:
        main(["--help"])
    assert stopped.value.code == 0
    text = capsys.readouterr().out
    top = [n.split()[1] for n in COMMANDS if len(n.split()) == 2]
    assert {"demo", "build", "query", "serve", "plot"} <= set(top)
    for command, registered in command_help(build_parser()).items():
        summary = registered or ""
        # one line per command: its name, then the start of its summary
        assert re.search(rf"^\s+{re.escape(command)}\s+{re.escape(summary[:20])}", text, re.M), (
            command,
            summary,
        )


@pytest.mark.parametrize("command", ["build", "query objects-for", "serve"])
def test_sub_command_help_goes_to_stdout_and_exits_0(
    command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as stopped:
        main([*command.split(), "--help"])
    assert stopped.value.code == 0
    captured = capsys.readouterr()
    assert captured.out.startswith(f"usage: semkg {command}") and captured.err == ""


def test_tables_colour_labels_and_escape_markup(monkeypatch: pytest.MonkeyPatch) -> None:
    out = io.StringIO()

    class Recording(Console):
        def __init__(self, **kwargs: object) -> None:
            super().__init__(file=out, force_terminal=True, color_system="standard", width=120)

    monkeypatch.setattr(_common, "Console", Recording)
    rows = [
        {"object": "knife [steel]", "label": "required", "undecided": True},
        {"object": "pen", "label": "not_required", "undecided": False},
    ]
    emit_rows(rows, ("object", "label", "undecided"), OutputFormat.TABLE)
    text = out.getvalue()
    assert "knife [steel]" in text  # brackets are text, not rich markup
    assert "\x1b[1;32mrequired" in text  # bold green
    assert "\x1b[1;31myes" in text  # undecided in bold red
