"""Tables at 80 columns, p-values in scientific notation, progress on a terminal only."""

from __future__ import annotations

import io
import json
import re
from pathlib import Path
from typing import Any

import pytest
from rich.console import Console

from semkg.cli import _common, main
from semkg.cli._common import OutputFormat, emit_rows
from semkg.data import thesis_study_path

COUNTS = Path(__file__).parent / "data" / "fig4_6_counts.csv"
#: rich's box-drawing border characters, which start and end every table line.
BORDERS = "┃│┏┗┡└┌"


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _cells(out: str) -> list[list[str]]:
    """The body rows of every table in *out*, cell texts stripped."""
    return [
        [cell.strip() for cell in line.strip("│").split("│")]
        for line in out.splitlines()
        if line.startswith("│")
    ]


class _Terminal(Console):
    """stdout as a terminal without colours, as wide as COLUMNS says."""

    def __init__(self, **kwargs: Any) -> None:
        kwargs.pop("width", None)
        super().__init__(**kwargs, force_terminal=True, color_system=None)


def _terminal_of(monkeypatch: pytest.MonkeyPatch, columns: int) -> None:
    monkeypatch.setattr(_common, "Console", _Terminal)
    monkeypatch.setenv("COLUMNS", str(columns))


@pytest.fixture
def narrow(monkeypatch: pytest.MonkeyPatch) -> None:
    _terminal_of(monkeypatch, 80)


@pytest.fixture(scope="module")
def kb(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("kb") / "kb.ttl"
    assert main(["build", str(thesis_study_path()), "-o", str(path)]) == 0
    return path


def _fits(out: str, width: int = 80) -> None:
    long = [line for line in out.splitlines() if len(line.rstrip()) > width]
    assert not long, "\n".join(long)


@pytest.mark.usefixtures("narrow")
def test_analyze_fits_80_columns_with_names_whole(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "analyze", str(thesis_study_path()))
    assert code == 0
    _fits(out)
    # a name may wrap at its spaces, never inside a word
    words = {w for line in _cells(out) for cell in line for w in cell.split()}
    assert {"candle", "required", "not_required", "setup3"} <= words
    assert "not shown at this width: p_raw" in out
    # the flagged confound keeps its counts and its p-value
    assert "9/10" in out and re.search(r"\d\.\d\de-0\d", out)


@pytest.mark.usefixtures("narrow")
@pytest.mark.parametrize(
    "argv",
    [
        ["demo", "--annotations"],
        ["evaluate", str(thesis_study_path())],
        ["query", "objects-for", "write something down"],
        ["query", "actions-for", "pen", "paper"],
        ["query", "relation", "knife", "apple"],
    ],
)
def test_tables_fit_80_columns(
    argv: list[str], kb: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    if argv[0] == "query":
        argv = [*argv, "--kb", str(kb)]
    if argv[0] == "demo":
        argv = [*argv, "-o", str(tmp_path / "demo.ttl")]
    code, out, _ = _run(capsys, *argv)
    assert code == 0
    _fits(out)
    assert _cells(out)


def test_wide_terminal_shows_every_column(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, kb: Path
) -> None:
    _terminal_of(monkeypatch, 200)
    code, out, _ = _run(capsys, "query", "objects-for", "write something down", "--kb", str(kb))
    assert code == 0 and "not shown" not in out
    header = next(line for line in out.splitlines() if line.startswith("┃"))
    assert {"interval", "episodes", "involved", "undecided"} <= set(header.split())


def test_columns_are_dropped_in_the_given_order(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    rows = [{"name": "a long name of several words", "x": 0.5, "y": 0.25, "z": 1}]
    _terminal_of(monkeypatch, 44)
    emit_rows(rows, ("name", "x", "y", "z"), OutputFormat.TABLE, drop=("y", "x"))
    out = capsys.readouterr().out
    _fits(out, 44)
    assert "not shown at this width: y " in out
    assert _cells(out) == [[rows[0]["name"], "0.500", "1"]]
    # narrower still: x goes too, then the name wraps at its spaces, numbers never
    _terminal_of(monkeypatch, 30)
    emit_rows(rows, ("name", "x", "y", "z"), OutputFormat.TABLE, drop=("y", "x"))
    out = capsys.readouterr().out
    _fits(out, 30)
    assert "not shown at this width: y, x" in out
    cells = _cells(out)
    assert len(cells) > 1 and cells[0][1] == "1"
    assert " ".join(row[0] for row in cells).split() == rows[0]["name"].split()


def test_p_values_are_never_zero_point_zero(capsys: pytest.CaptureFixture[str]) -> None:
    rows = [
        {
            "p_value": 3.2e-7,
            "p_raw": 0.5,
            "mean": 1.5e-9,
            "confidence": 0.0,
            "interval": (1e-6, 0.2),
        }
    ]
    emit_rows(rows, list(rows[0]), OutputFormat.TABLE)
    cells = _cells(capsys.readouterr().out)[0]
    assert cells == ["3.20e-07", "5.00e-01", "1.5e-09", "0.000", "1.0e-06-0.200"]
    # CSV keeps the full numbers
    emit_rows(rows, ["p_value"], OutputFormat.CSV)
    assert capsys.readouterr().out == "p_value\n3.2e-07\n"


def test_analyze_p_values_in_scientific_notation(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    _terminal_of(monkeypatch, 400)  # every column, headers whole
    code, out, _ = _run(capsys, "analyze", str(thesis_study_path()), "--all-tests")
    assert code == 0
    header = next(line for line in out.splitlines() if line.startswith("┃"))
    names = [c.strip() for c in header.strip("┃").split("┃")]
    column = names.index("p_value")
    values = [row[column] for row in _cells(out) if len(row) == len(names)]
    assert values and all(re.fullmatch(r"\d\.\d\de[-+]\d\d", v) for v in values), values
    assert "0.000" not in values


def _terminal(monkeypatch: pytest.MonkeyPatch) -> io.StringIO:
    """Make the commands' stderr console a terminal writing into a buffer."""
    buffer = io.StringIO()
    monkeypatch.setattr(
        _common,
        "stderr_console",
        lambda: Console(file=buffer, force_terminal=True, width=80),
    )
    return buffer


@pytest.mark.parametrize(
    ("argv", "label"),
    [
        (["analyze", str(thesis_study_path())], "confound tests"),
        (["evaluate", str(thesis_study_path())], "cross-validation folds"),
    ],
)
def test_progress_on_a_terminal(
    argv: list[str], label: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    terminal = _terminal(monkeypatch)
    code, out, err = _run(capsys, *argv)
    assert code == 0 and err == ""
    drawn = terminal.getvalue()
    assert label in drawn
    assert "10/10" in drawn  # 10 participants' folds; 2 factors x 5 actions
    assert label not in out


@pytest.mark.parametrize("command", ["analyze", "evaluate"])
def test_no_progress_in_pipes_or_json(
    command: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # stderr captured by pytest is not a terminal: nothing but data is written
    code, out, err = _run(capsys, command, str(thesis_study_path()))
    assert code == 0 and err == ""
    # on a terminal, --format json draws no bar either
    terminal = _terminal(monkeypatch)
    code, out, err = _run(capsys, command, str(thesis_study_path()), "--format", "json")
    assert code == 0 and err == "" and terminal.getvalue() == ""
    json.loads(out)


def test_piped_tables_are_not_cut(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, kb: Path
) -> None:
    # not a terminal: the table is data, COLUMNS or not
    monkeypatch.setenv("COLUMNS", "80")
    code, out, _ = _run(capsys, "query", "objects-for", "write something down", "--kb", str(kb))
    assert code == 0 and "not shown" not in out
    assert max(len(line) for line in out.splitlines()) > 80
