"""CLI polish: every command's --help shows examples; tables are coloured and safe."""

from __future__ import annotations

import argparse
import io
from collections.abc import Iterator

import pytest
from rich.console import Console

from semkg.cli import _common, build_parser
from semkg.cli._common import OutputFormat, emit_rows


def _commands(
    parser: argparse.ArgumentParser, name: str = "semkg"
) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub, child in action.choices.items():
                yield from _commands(child, f"{name} {sub}")


COMMANDS = dict(_commands(build_parser()))


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_help_has_examples(name: str) -> None:
    parser = COMMANDS[name]
    text = parser.format_help()
    assert "example" in text.lower(), f"'{name} --help' shows no example"
    assert parser.formatter_class is argparse.RawDescriptionHelpFormatter, name


def test_serve_and_plot_are_commands() -> None:
    assert {"semkg serve", "semkg plot"} <= set(COMMANDS)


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
