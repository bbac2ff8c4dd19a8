"""``semkg analyze`` and ``semkg evaluate`` through the command line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from semkg.cli import main
from semkg.confounds import find_confounds
from semkg.data import thesis_study_path
from semkg.kb import KnowledgeBase
from semkg.planning import recording_plan, undecided_pairs

from .conftest import DATA


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_analyze_json_contract(capsys: pytest.CaptureFixture[str]) -> None:
    # The thesis's flat prior: the jar is optional only with setup 3's episodes.
    code, out, _ = _run(
        capsys, "analyze", str(thesis_study_path()), "--prior", "uniform", "--format", "json"
    )
    assert code == 0
    payload = json.loads(out)
    assert set(payload) == {"confounds", "undecided", "plan"}
    jar = payload["confounds"][0]
    assert {k: jar[k] for k in ("action", "object", "by", "label", "label_without")} == {
        "action": "light the candle",
        "object": "jar",
        "by": "scene",
        "label": "optional",
        "label_without": "not_required",
    }
    assert jar["p_value"] < 0.001
    assert all(c["by"] in ("scene", "participant") for c in payload["confounds"])
    assert {u["object"] for u in payload["undecided"]} == {"jar", "paper"}
    assert set(payload["undecided"][0]) >= {
        "action",
        "object",
        "label",
        "confidence",
        "episodes_needed",
    }
    step = payload["plan"][0]
    assert set(step) >= {"action", "scene", "episodes", "expected_gain"}
    # the numbers are the library's, for the KB the command builds
    kb = KnowledgeBase(prior="uniform").fit(thesis_study_path())
    confounds = find_confounds(kb)
    assert payload["confounds"] == [c.to_dict() for c in confounds if c.flagged]
    assert payload["undecided"] == [u.to_dict() for u in undecided_pairs(kb)]
    exclude = [
        (c.action, c.object, c.group) for c in confounds if c.flagged and c.by.value == "scene"
    ]
    assert exclude == [("light the candle", "jar", "setup3")]
    assert payload["plan"] == [p.to_dict() for p in recording_plan(kb, exclude=exclude)]
    # the confounded setup is not proposed for deciding the jar
    assert ("light the candle", "setup3") not in {
        (s["action"], s["scene"]) for s in payload["plan"]
    }


def test_analyze_table_csv_and_options(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "analyze", str(thesis_study_path()))
    assert code == 0 and "confounds" in out and "what the corrected test can detect" in out
    code, out, _ = _run(
        capsys,
        "analyze",
        str(thesis_study_path()),
        "--format",
        "csv",
        "--by",
        "scene",
        "--all-tests",
        "--no-scenes",
    )
    assert code == 0 and out.startswith("action,object,by,group")
    assert "participant" not in out.split("\n\n")[0]


def test_analyze_with_taxonomy(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(
        capsys,
        "analyze",
        str(thesis_study_path()),
        "--taxonomy",
        str(DATA / "taxonomy.csv"),
        "--format",
        "json",
    )
    assert code == 0 and json.loads(out)["confounds"]


def test_analyze_refuses_counts(capsys: pytest.CaptureFixture[str], fig4_6: Path) -> None:
    code, _, err = _run(capsys, "analyze", str(fig4_6))
    assert code == 1 and "per-episode" in err and err[-1] == "\n" and err.count("\n") == 1


def test_evaluate_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "evaluate", str(thesis_study_path()), "--format", "json")
    assert code == 0
    payload = json.loads(out)
    assert payload["folds"] == 10 and payload["episodes"] == 150
    methods = {m["method"]: m for m in payload["action_recognition"]}
    assert set(methods) == {
        "names_open",
        "names_closed",
        "types_open",
        "types_closed",
        "algorithm3",
        "majority",
    }
    assert methods["names_open"]["top1"] > methods["majority"]["top1"]
    assert payload["reliability"] and "ece" in payload and "brier" in payload


def test_evaluate_table_and_datasets(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "evaluate", str(DATA / "alfred_traj"), "--groups", "scene")
    assert code == 0 and "action recognition" in out and "reliability" in out
    code, _, err = _run(capsys, "evaluate", str(DATA / "alfred_traj"))
    assert code == 1 and "two groups" in err
