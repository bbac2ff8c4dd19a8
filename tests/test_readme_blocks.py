"""The code blocks of the README, CONTRIBUTING and the docs work as pasted.

Conventions for writing them (CONTRIBUTING.md repeats these):

* A ```` ```python ```` block runs as a script in a fresh interpreter, in an
  empty temporary directory that holds only ``kb.ttl`` as the quick start's
  first command builds it (``semkg build semkg/data/thesis_study.csv -o
  kb.ttl``). A block must therefore import what it uses and may not lean on
  names from an earlier block.
* A comment after an expression statement that begins with a Python literal
  states the value: ``kb.actions_for(["pen", "paper"]).best  # 'write
  something down'`` asserts it. A number written with trailing dots
  (``-2.897...``) matches a float whose repr starts with those digits; text
  after the literal (``'cut the apple' (in hand)``) is a remark. Comments that
  do not begin with a literal are prose and are not checked.
* Every ``semkg ...`` command of a ```` ```bash ```` block (also after ``&&``
  or ``|``, and the ``$ semkg`` lines of transcripts in plain blocks) must
  parse: the sub-command, its flags and their choices exist and the required
  arguments are given. Commands are not run.
* An HTML comment ``<!-- readme-test: skip REASON -->`` on the line before a
  block skips it with that reason: blocks that talk to a server or need data
  or ontologies that are not shipped.
"""

from __future__ import annotations

import ast
import io
import re
import shlex
import subprocess
import sys
import tokenize
from dataclasses import dataclass
from pathlib import Path

import pytest

from semkg.cli import build_parser, main

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", *sorted((ROOT / "docs").glob("*.md"))]

_FENCE = re.compile(r"^```([\w-]*)[^\n]*\n(.*?)^```[ \t]*$", re.DOTALL | re.MULTILINE)
_SKIP = re.compile(r"<!--\s*readme-test:\s*skip\b\s*(.*?)\s*-->")
#: A number written with trailing dots: compared by the digits shown.
_APPROX = re.compile(r"(-?\d+\.\d+)\.\.\.")
_APPROX_TAG = "\x00approx:"


@dataclass(frozen=True)
class Block:
    """One fenced code block of a page."""

    page: Path
    line: int  #: line of the first line of code (after the fence)
    language: str
    code: str
    skip: str | None  #: the reason given by a skip marker, if any

    @property
    def id(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def _blocks(page: Path) -> list[Block]:
    text = page.read_text(encoding="utf-8")
    found = []
    for match in _FENCE.finditer(text):
        line = text.count("\n", 0, match.start()) + 2
        before = text[: match.start()].rstrip("\n").rsplit("\n", 1)[-1]
        marker = _SKIP.search(before)
        reason = (marker.group(1) or "marked skip") if marker else None
        found.append(Block(page, line, match.group(1), match.group(2), reason))
    return found


BLOCKS = [block for page in PAGES for block in _blocks(page)]
PYTHON = [b for b in BLOCKS if b.language == "python"]


def _param(block: Block) -> object:
    marks = [pytest.mark.skip(reason=block.skip)] if block.skip else []
    return pytest.param(block, id=block.id, marks=marks)


# -- expected values in comments ---------------------------------------------


def _expected(comment: str) -> str | None:
    """The source of the literal a comment begins with, or ``None``.

    The longest prefix ending at a word boundary that is a Python literal
    wins, so ``'cut the apple' (in hand)`` gives ``'cut the apple'``.
    """
    text = _APPROX.sub(lambda m: repr(_APPROX_TAG + m.group(1)), comment.strip())
    for end in range(len(text), 0, -1):
        if end < len(text) and not text[end].isspace():
            continue
        try:
            ast.literal_eval(text[:end])
        except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
            continue
        return text[:end]
    return None


def _comments(code: str) -> dict[int, str]:
    """Line -> the comment ending that line."""
    found = {}
    for token in tokenize.generate_tokens(io.StringIO(code).readline):
        if token.type == tokenize.COMMENT:
            found[token.start[0]] = token.string[1:]
    return found


_PRELUDE = f"""
def _readme_matches(value, expected):
    if isinstance(expected, str) and expected.startswith({_APPROX_TAG!r}):
        digits = expected[len({_APPROX_TAG!r}):]
        return isinstance(value, float) and repr(value).startswith(digits)
    if isinstance(expected, (tuple, list)):
        return (
            isinstance(value, (tuple, list))
            and len(value) == len(expected)
            and all(map(_readme_matches, value, expected))
        )
    return value == expected


def _readme_check(value, expected, where):
    if not _readme_matches(value, expected):
        raise AssertionError(
            f"{{where}}: the comment says {{expected!r}}, the code gives {{value!r}}"
        )
    return value
"""


def checked_source(block: Block) -> str:
    """The block's code with every value its comments state turned into a
    check, preceded by the checking helper."""
    tree = ast.parse(block.code)
    comments = _comments(block.code)
    # Of several statements on one line (a; b  # c), the comment is the last one's.
    last_on_line: dict[int, ast.stmt] = {}
    for stmt in tree.body:
        end = stmt.end_lineno or stmt.lineno
        if end not in last_on_line or (stmt.col_offset > last_on_line[end].col_offset):
            last_on_line[end] = stmt
    for end, stmt in last_on_line.items():
        if not isinstance(stmt, ast.Expr) or end not in comments:
            continue
        expected = _expected(comments[end])
        if expected is None:
            continue
        where = f"{block.page.name} line {block.line + end - 1}"
        stmt.value = ast.Call(
            func=ast.Name("_readme_check", ast.Load()),
            args=[stmt.value, ast.parse(expected, mode="eval").body, ast.Constant(where)],
            keywords=[],
        )
    return _PRELUDE + "\n" + ast.unparse(ast.fix_missing_locations(tree)) + "\n"


@pytest.fixture(scope="module")
def quick_start_kb(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``kb.ttl`` as the quick start's first command builds it."""
    kb = tmp_path_factory.mktemp("quick-start") / "kb.ttl"
    assert main(["build", str(ROOT / "semkg" / "data" / "thesis_study.csv"), "-o", str(kb)]) == 0
    return kb


@pytest.mark.parametrize("block", [_param(b) for b in PYTHON])
def test_python_block_runs(block: Block, quick_start_kb: Path, tmp_path: Path) -> None:
    (tmp_path / "kb.ttl").write_bytes(quick_start_kb.read_bytes())
    script = tmp_path / "readme_block.py"
    script.write_text(checked_source(block), encoding="utf-8")
    done = subprocess.run(
        [sys.executable, script.name],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, f"{block.id} failed:\n{done.stderr[-3000:]}"


# -- bash blocks: every semkg command parses ---------------------------------


def _commands(block: Block) -> list[list[str]]:
    """The ``semkg`` commands of a block, as argument lists."""
    if block.language in ("bash", "sh", "shell", "console"):
        lines = block.code
    elif block.language == "":
        # transcripts: only the lines typed at a prompt
        lines = "\n".join(
            line[2:] for line in block.code.splitlines() if line.startswith("$ semkg ")
        )
    else:
        return []
    commands = []
    pending = ""
    for line in lines.replace("\\\n", " ").splitlines():
        pending += line.removeprefix("$ ") if not pending else "\n" + line
        try:
            words = _words(pending)
        except ValueError:  # a quoted value spans lines: read on
            continue
        pending = ""
        # cut at the shell's operators: &&, ||, |, ;, &
        command: list[str] = []
        for word in [*words, ";"]:
            if word and set(word) <= set("&|;()<>"):
                if command[:1] == ["semkg"]:
                    commands.append(command[1:])
                command = []
            else:
                command.append(word)
    assert not pending, f"{block.id}: unclosed quote"
    return commands


def _words(line: str) -> list[str]:
    """Shell words of *line*, the operators as words of their own."""
    lexer = shlex.shlex(line, posix=True, punctuation_chars=True)
    lexer.whitespace_split = True
    return list(lexer)


SHELL = [b for b in BLOCKS if _commands(b)]


@pytest.mark.parametrize("block", [_param(b) for b in SHELL])
def test_semkg_commands_parse(block: Block, capsys: pytest.CaptureFixture[str]) -> None:
    for argv in _commands(block):
        try:
            build_parser().parse_args(argv)
        except SystemExit as exit_:
            err = capsys.readouterr().err.strip().splitlines()[-1:]
            assert exit_.code == 0, f"{block.id}: 'semkg {shlex.join(argv)}': {err}"


# -- the conventions themselves ----------------------------------------------


def test_comment_values_are_checked() -> None:
    block = Block(
        ROOT / "README.md", 1, "python", "x = 3; x + 1  # 4\n\"a b\"  # 'a b' (a remark)\n", None
    )
    source = checked_source(block)
    assert source.count("_readme_check(") == 3  # the helper's definition and two checks
    ok = subprocess.run([sys.executable, "-c", source], capture_output=True, text=True, check=False)
    assert ok.returncode == 0, ok.stderr
    wrong = Block(block.page, 10, "python", "3 * 0.1  # 0.31...\nlen('ab')  # 3\n", None)
    failed = subprocess.run(
        [sys.executable, "-c", checked_source(wrong)], capture_output=True, text=True, check=False
    )
    assert "README.md line 10: the comment says" in failed.stderr


def test_prose_comments_are_not_values() -> None:
    assert _expected(" every number of one pair") is None
    assert _expected(" 'cut the apple' (in hand+moved)") == "'cut the apple'"
    assert _expected(" ('write something down', -2.897...)") is not None


def test_shell_commands_are_found_and_wrong_ones_fail(capsys: pytest.CaptureFixture[str]) -> None:
    block = Block(
        ROOT / "README.md", 1, "bash",
        'python -m pip install . && semkg demo\nsemkg query objects-for "cut the apple" \\\n'
        "    --kb kb.ttl   # a comment\ncurl x | semkg sparql --list\n",
        None,
    )  # fmt: skip
    assert _commands(block) == [
        ["demo"], ["query", "objects-for", "cut the apple", "--kb", "kb.ttl"], ["sparql", "--list"]
    ]  # fmt: skip
    with pytest.raises(AssertionError, match="invalid choice"):
        test_semkg_commands_parse(Block(block.page, 1, "bash", "semkg biuld x\n", None), capsys)


def test_skip_markers_give_a_reason() -> None:
    for block in BLOCKS:
        if block.skip is not None:
            assert block.skip != "marked skip", f"{block.id}: say why the block is skipped"
