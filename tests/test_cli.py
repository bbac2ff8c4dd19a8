"""The ``semkg`` command: build, query, demo; exit codes and streams."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from semkg.cli import main
from semkg.data import thesis_study_path
from semkg.rdf import read_kb

from .conftest import write


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_thesis_table_through_the_cli(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], fig4_6: Path, fig4_7: Path
) -> None:
    kb = tmp_path / "kb.ttl"
    code, out, err = _run(capsys, "build", str(fig4_6), "-o", str(kb), "--rule", "thesis")
    assert code == 0 and out == "" and "5 actions x 11 objects" in err
    assert "no 'involved' column" in err
    with fig4_7.open(encoding="utf-8") as handle:
        expected = {(r["action"], r["object"]): r["label"] for r in csv.DictReader(handle)}
    got = {}
    for action in {a for a, _ in expected}:
        code, out, _ = _run(
            capsys, "query", "objects-for", action, "--kb", str(kb), "--format", "json"
        )
        payload = json.loads(out)
        assert code == 0 and payload["action"] == action and payload["rule"] == "thesis"
        got.update({(action, o["object"]): o["label"] for o in payload["objects"]})
    assert got == expected


def test_objects_for_json_shape(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    kb = tmp_path / "kb.ttl"
    assert _run(capsys, "build", str(thesis_study_path()), "-o", str(kb))[0] == 0
    code, out, _ = _run(
        capsys, "query", "objects-for", "cut the apple", "--kb", str(kb), "--format", "json"
    )
    payload = json.loads(out)
    first = payload["objects"][0]
    assert set(first) == {
        "object",
        "label",
        "confidence",
        "mean",
        "interval",
        "episodes",
        "involved",
        "undecided",
    }
    assert first["object"] == "knife" and first["label"] == "required" and first["episodes"] == 30
    # every number is the KB's (JSON floats read back as the same doubles)
    built = read_kb(kb)
    assert payload == json.loads(json.dumps(built.objects_for("cut the apple").to_dict()))
    code, out, _ = _run(
        capsys, "query", "actions-for", "pen", "paper", "--kb", str(kb), "--format", "json"
    )
    payload = json.loads(out)
    assert payload["objects"] == ["pen", "paper"]
    assert payload["actions"][0]["action"] == "write something down"
    expected = built.actions_for(["pen", "paper"]).actions
    assert [a["action"] for a in payload["actions"]] == [a.action for a in expected]
    assert [a["probability"] for a in payload["actions"]] == [a.probability for a in expected]
    assert [a["required_missing"] for a in payload["actions"]] == [
        list(a.required_missing) for a in expected
    ]
    code, out, _ = _run(
        capsys,
        "query",
        "actions-for",
        "glass",
        "jar",
        "--kb",
        str(kb),
        "--closed-world",
        "--format",
        "csv",
    )
    rows = list(csv.DictReader(out.splitlines()))
    assert code == 0 and rows[0]["action"] == "refill the glass"
    closed = built.actions_for(["glass", "jar"], closed_world=True).actions
    assert [(r["action"], float(r["probability"])) for r in rows] == [
        (a.action, a.probability) for a in closed
    ]
    code, out, _ = _run(
        capsys,
        "query",
        "actions-for",
        "glass",
        "jar",
        "--kb",
        str(kb),
        "--thesis",
        "--format",
        "json",
    )
    assert json.loads(out)["actions"][0] == {
        "action": "refill the glass",
        "matched": 2,
        "required": ["jar"],
        "optional": ["glass"],
    }
    code, out, _ = _run(capsys, "query", "objects-for", "cut the apple", "--kb", str(kb))
    assert code == 0 and "knife" in out and "required" in out


def test_refused_input_exits_1_with_one_line_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = write(
        tmp_path / "bad.csv", "episode,action,object,in_hand,moved,state_changed\ne1,a,o,2,0,0\n"
    )
    kb = tmp_path / "kb.ttl"
    kb.write_text("an older KB the user keeps")
    code, out, err = _run(capsys, "build", str(bad), "-o", str(kb))
    assert code == 1 and out == ""
    assert err.count("\n") == 1 and f"{bad}:2:" in err and "'2'" in err
    assert kb.read_text() == "an older KB the user keeps"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "kb.ttl"]


def test_unknown_name_exits_1_and_suggests(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    kb = tmp_path / "kb.ttl"
    _run(capsys, "build", str(thesis_study_path()), "-o", str(kb))
    code, out, err = _run(capsys, "query", "actions-for", "kinfe", "--kb", str(kb))
    assert code == 1 and out == "" and "did you mean 'knife'" in err
    code, _, err = _run(capsys, "query", "objects-for", "cut", "--kb", str(tmp_path / "none.ttl"))
    assert code == 1 and "no such file" in err


def test_usage_errors_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    for argv in (
        ["build"],
        ["query", "objects-for"],
        ["frobnicate"],
        ["build", "x.csv", "-o", "k.ttl", "--rule", "vote"],
    ):
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 2
    capsys.readouterr()


def test_bad_parameter_value_exits_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _run(
        capsys, "build", str(thesis_study_path()), "-o", str(tmp_path / "k.ttl"), "--prior", "flat"
    )
    assert code == 1 and "prior must be" in err
    assert not (tmp_path / "k.ttl").exists()


@pytest.mark.parametrize(
    "argv", [pytest.param(["demo"], marks=pytest.mark.slow), ["demo", "--annotations"]]
)
def test_demo_prints_every_action_and_both_questions(
    capsys: pytest.CaptureFixture[str], argv: list[str], tmp_path: Path
) -> None:
    kept = tmp_path / "demo.ttl"
    code, out, err = _run(capsys, *argv, "-o", str(kept))
    assert code == 0
    assert ("annotated" if "--annotations" in argv else "simulated") in err
    for text in (
        "cut the apple",
        "knife",
        "write something down",
        "actions for pen, paper",
        "actions for glass, jar",
        "refill the glass",
    ):
        assert text in out
    # the KB it names is kept, and answers afterwards
    assert f"-> {kept.resolve()}\n" in err
    assert f"--kb {kept.resolve()}" in err
    assert read_kb(kept).label("cut the apple", "knife").value == "required"


def test_demo_keeps_its_kb_in_the_current_folder(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = _run(capsys, "demo", "--annotations")
    assert code == 0
    kept = tmp_path / "semkg-demo.ttl"
    assert kept.is_file() and str(kept.resolve()) in err
    assert [p.name for p in tmp_path.iterdir()] == ["semkg-demo.ttl"]


def test_python_dash_m_semkg_runs() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "semkg", "--help"], capture_output=True, text=True, check=False
    )
    assert done.returncode == 0 and "build" in done.stdout and "query" in done.stdout


def test_build_with_a_taxonomy(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], fig4_6: Path
) -> None:
    taxonomy = write(tmp_path / "tax.csv", "object,parent\nknife,cutting tool\npen,writing tool\n")
    kb = tmp_path / "kb.ttl"
    code, _, _ = _run(
        capsys, "build", str(thesis_study_path()), "-o", str(kb), "--taxonomy", str(taxonomy)
    )
    assert code == 0
    code, out, _ = _run(
        capsys, "query", "objects-for", "cut the apple", "--kb", str(kb), "--format", "json"
    )
    labels = {o["object"]: o["label"] for o in json.loads(out)["objects"]}
    assert labels["cutting tool"] == "required" and labels["writing tool"] == "not_required"
    code, _, err = _run(
        capsys, "build", str(fig4_6), "-o", str(tmp_path / "c.ttl"), "--taxonomy", str(taxonomy)
    )
    assert code == 1 and "per-episode data" in err and not (tmp_path / "c.ttl").exists()
