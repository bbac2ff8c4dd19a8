"""Walk the command line's parsers, for the tests that check every command."""

from __future__ import annotations

import argparse
from collections.abc import Iterator


def walk_parsers(
    parser: argparse.ArgumentParser, name: str = "semkg"
) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    """(full command, parser) of *parser* and of every sub-command below it, by every name."""
    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub, child in action.choices.items():
                yield from walk_parsers(child, f"{name} {sub}")


def command_help(parser: argparse.ArgumentParser) -> dict[str, str | None]:
    """Each sub-command of *parser* and the one-line help it was registered with."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return {choice.dest: choice.help for choice in action._choices_actions}
    raise AssertionError("no sub-commands")
