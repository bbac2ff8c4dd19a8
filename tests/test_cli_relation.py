"""``semkg query relation`` through the command line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from semkg.cli import main
from semkg.data import thesis_study_path


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def kb_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from semkg.data import thesis_episodes
    from semkg.kb import KnowledgeBase
    from semkg.rdf import write_kb

    return write_kb(
        KnowledgeBase(prior="uniform").fit(thesis_episodes()),
        tmp_path_factory.mktemp("kb") / "kb.ttl",
    )


def test_relation_json_from_the_kb_file(capsys: pytest.CaptureFixture[str], kb_file: Path) -> None:
    code, out, _ = _run(
        capsys, "query", "relation", "glass", "jar", "--kb", str(kb_file), "--format", "json"
    )
    assert code == 0
    payload = json.loads(out)
    assert payload["objects"] == ["glass", "jar"]
    assert payload["method"] == "product_of_means"
    (link,) = payload["actions"]
    assert link["action"] == "refill the glass"
    assert link["probability"] == pytest.approx(22 / 32 * 31 / 32)
    assert set(link) >= {"action", "probability", "interval", "episodes"}
    assert payload["path"] == ["glass", "refill the glass", "jar"]


def test_relation_counted_per_episode(capsys: pytest.CaptureFixture[str], kb_file: Path) -> None:
    code, out, _ = _run(
        capsys,
        "query",
        "relation",
        "glass",
        "jar",
        "--kb",
        str(kb_file),
        "--episodes",
        str(thesis_study_path()),
        "--format",
        "json",
    )
    payload = json.loads(out)
    assert code == 0 and payload["method"] == "co_involvement"
    assert payload["actions"][0]["co_involved"] == 21
    assert payload["actions"][0]["probability"] == pytest.approx(22 / 32)


def test_relation_table_and_errors(capsys: pytest.CaptureFixture[str], kb_file: Path) -> None:
    code, out, _ = _run(capsys, "query", "relation", "pen", "paper", "--kb", str(kb_file))
    assert code == 0 and "write something down" in out and "path" in out
    code, _, err = _run(capsys, "query", "relation", "pen", "kinfe", "--kb", str(kb_file))
    assert code == 1 and "knife" in err
