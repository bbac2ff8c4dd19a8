"""mkdocs hook: the CLI reference page, written from the parsers' own help.

``docs/cli.md`` holds the marker ``<!-- semkg-cli-reference -->``; at build
time it is replaced by ``semkg --help`` and the ``--help`` of every
sub-command (and of ``semkg query``'s questions), so the reference cannot
drift from the command line. Nothing is run but argparse's formatting.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Iterator
from typing import Any

MARKER = "<!-- semkg-cli-reference -->"
#: Help is wrapped at this width, whatever terminal runs the build.
WIDTH = 88


def _subcommands(parser: argparse.ArgumentParser) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    """(name, parser) of each sub-command of *parser*, in ``--help`` order."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            seen: set[int] = set()
            for name, sub in action.choices.items():
                if id(sub) not in seen:  # aliases map several names to one parser
                    seen.add(id(sub))
                    yield name, sub


def _help(parser: argparse.ArgumentParser) -> str:
    previous = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(WIDTH)  # argparse reads the width from here
    try:
        return parser.format_help().rstrip()
    finally:
        if previous is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = previous


def _block(text: str) -> str:
    return f"```text\n{text}\n```\n"


def cli_reference() -> str:
    """The Markdown of every command's help, one section per command."""
    from semkg.cli import build_parser

    root = build_parser()
    parts = ["## semkg\n", _block(_help(root))]
    for name, sub in _subcommands(root):
        parts += [f"\n## semkg {name}\n", _block(_help(sub))]
        for question, leaf in _subcommands(sub):
            parts += [f"\n### semkg {name} {question}\n", _block(_help(leaf))]
    return "\n".join(parts)


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """Fill the CLI reference page's marker (other pages pass through)."""
    if MARKER not in markdown:
        return markdown
    return markdown.replace(MARKER, cli_reference())
