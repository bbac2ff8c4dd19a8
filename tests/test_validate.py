"""SHACL validation: every KB semkg writes conforms; broken ones are named."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from rdflib import BNode, Graph, Literal, URIRef
from rdflib.namespace import RDF, XSD

from semkg.cli import main
from semkg.consistency import ConsistencyReport, Problem
from semkg.errors import RDFFormatError, ValidationError
from semkg.kb import KnowledgeBase
from semkg.namespace import DEFAULT_KB_BASE, SEMKG
from semkg.rdf import kb_to_graph, write_kb
from semkg.validate import ValidationReport, Violation, validate_file, validate_graph

NODE = URIRef(DEFAULT_KB_BASE + "Involvement_CutTheApple_Knife")


@pytest.fixture()
def graph(thesis_kb: KnowledgeBase) -> Graph:
    return kb_to_graph(thesis_kb)


@pytest.mark.parametrize("suffix", [".ttl", ".nt", ".jsonld", ".rdf"])
def test_written_kbs_conform(thesis_kb: KnowledgeBase, tmp_path: Path, suffix: str) -> None:
    report = validate_file(write_kb(thesis_kb, tmp_path / f"kb{suffix}"))
    assert report.conforms, report.lines()
    report.raise_for_violations()


@pytest.mark.parametrize(
    "settings",
    [
        {"rule": "thesis"},
        {"prior": "jeffreys", "action_prior": "episodes"},
        {"pseudo_counts": {("cut the apple", "board"): (3.0, 1.0)}},
    ],
)
def test_other_settings_conform(settings: dict, tmp_path: Path) -> None:
    from semkg.data import thesis_episodes

    kb = KnowledgeBase(**settings).fit(thesis_episodes())
    assert validate_graph(kb_to_graph(kb)).conforms


def _replace(graph: Graph, predicate: URIRef, value: Literal) -> Graph:
    graph.remove((NODE, predicate, None))
    graph.add((NODE, predicate, value))
    return graph


@pytest.mark.parametrize(
    ("predicate", "value", "words"),
    [
        (SEMKG.alpha, Literal(-1.0, datatype=XSD.double), "alpha"),
        (SEMKG.beta, Literal(0.0, datatype=XSD.double), "beta"),
        (SEMKG.credibleUpper, Literal(0.5, datatype=XSD.double), "lower <= upper"),
        (SEMKG.credibleLower, Literal(-0.1, datatype=XSD.double), "0 <= lower"),
        (
            SEMKG.involvedEpisodes,
            Literal(99, datatype=XSD.nonNegativeInteger),
            "involved <= episodes",
        ),
        (SEMKG.confidence, Literal("high"), "confidence"),
        (SEMKG.level, SEMKG.Action, "level"),
    ],
)
def test_hand_broken_node_is_named(
    graph: Graph, predicate: URIRef, value: Literal, words: str
) -> None:
    report = validate_graph(_replace(graph, predicate, value), source="kb.ttl")
    assert not report.conforms
    assert any(v.focus_node == "kb:Involvement_CutTheApple_Knife" for v in report.violations)
    assert any(words in v.message for v in report.violations)
    with pytest.raises(ValidationError, match="Involvement_CutTheApple_Knife"):
        report.raise_for_violations()


def test_missing_and_duplicate_values(graph: Graph) -> None:
    graph.remove((NODE, SEMKG.level, None))
    graph.add((NODE, SEMKG.undecided, Literal(True)))
    lines = validate_graph(graph).lines()
    assert any("semkg:level" in line and "exactly one level" in line for line in lines)
    assert any("semkg:undecided" in line for line in lines)


def test_second_node_for_the_same_pair_is_refused(graph: Graph) -> None:
    twin = URIRef(DEFAULT_KB_BASE + "Twin")
    for p, o in graph.predicate_objects(NODE):
        graph.add((twin, p, o))
    report = validate_graph(graph)
    assert any("same action and object" in v.message for v in report.violations)


def test_action_class_must_be_declared(graph: Graph) -> None:
    stray = URIRef(DEFAULT_KB_BASE + "Stray")
    graph.remove((NODE, SEMKG.action, None))
    graph.add((NODE, SEMKG.action, stray))
    graph.add((BNode(), RDF.type, SEMKG.Involvement))
    report = validate_graph(graph)
    assert not report.conforms
    assert any("action class" in v.message for v in report.violations)


def test_build_thresholds_are_checked(graph: Graph) -> None:
    (build,) = graph.subjects(RDF.type, SEMKG.KnowledgeBaseBuild)
    graph.set((build, SEMKG.notRequiredThreshold, Literal(0.95, datatype=XSD.double)))
    report = validate_graph(graph)
    assert any(v.focus_node == "kb:build" for v in report.violations)


def test_cli_exit_codes_and_report(
    thesis_kb: KnowledgeBase, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    good = write_kb(thesis_kb, tmp_path / "kb.ttl")
    assert main(["validate", str(good)]) == 0
    text = good.read_text(encoding="utf-8").replace('semkg:alpha "31.0"', 'semkg:alpha "-31.0"', 1)
    bad = tmp_path / "bad.ttl"
    bad.write_text(text, encoding="utf-8")
    capsys.readouterr()
    assert main(["validate", str(bad)]) == 1
    out = capsys.readouterr().out
    assert "kb:Involvement_" in out and "semkg:alpha" in out and "-31.0" in out
    assert main(["validate", str(bad), "--format", "json"]) == 1
    payload = json.loads(capsys.readouterr().out)
    assert payload["conforms"] is False and payload["violations"][0]["path"] == "semkg:alpha"


def test_unreadable_file_is_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    broken = tmp_path / "broken.ttl"
    broken.write_text("this is not turtle .", encoding="utf-8")
    with pytest.raises(RDFFormatError, match="broken.ttl"):
        validate_file(broken)
    assert main(["validate", str(broken)]) == 1
    assert "broken.ttl" in capsys.readouterr().err


def test_both_reports_list_their_findings_up_to_a_limit_then_count_the_rest() -> None:
    problems = tuple(Problem(f"kb:n{i}", "count is negative") for i in range(4))
    consistency = ConsistencyReport("kb.ttl", problems)
    assert consistency.lines(limit=2) == [
        "kb.ttl: kb:n0: count is negative",
        "kb.ttl: kb:n1: count is negative",
        "kb.ttl: and 2 more",
    ]
    assert len(consistency.lines(limit=None)) == 4
    violation = Violation("kb:n0", "semkg:episodes", "-1", "below 0", "Violation")
    shacl = ValidationReport("kb.ttl", False, (violation,) * 3)
    assert shacl.lines(limit=1) == [
        "kb.ttl: Violation: kb:n0 semkg:episodes: below 0 (value -1)",
        "kb.ttl: and 2 more",
    ]
    assert shacl.lines() == ["kb.ttl: Violation: kb:n0 semkg:episodes: below 0 (value -1)"] * 3
