"""Tests of semkg.roles: role hints from the per-criterion posteriors."""

from __future__ import annotations

from pathlib import Path

import pytest

from semkg.kb import KnowledgeBase
from semkg.roles import ROLES, Role, role_hints

from .crafted import make_episodes


@pytest.fixture(scope="module")
def hints():
    used = {"knife": "110", "apple": "111", "jar": "010", "tv": "001"}
    rows = [("act", "", "", used) for _ in range(20)]
    rows += [("act", "", "", {"knife": "110"}) for _ in range(2)]
    return role_hints(
        KnowledgeBase().fit(make_episodes(rows, ["knife", "apple", "jar", "tv", "pen"]))
    )


@pytest.mark.parametrize(
    ("obj", "role"),
    [
        ("knife", Role.INSTRUMENT),
        ("apple", Role.PATIENT),
        ("jar", Role.INCIDENTAL),
        ("tv", Role.DEVICE),
        ("pen", Role.NONE),
    ],
)
def test_planted_roles(hints, obj: str, role: Role) -> None:
    assert hints.role("act", obj) is role


def test_confidence_and_records(hints) -> None:
    assert 0.99 < float(hints.confidence[0, 0]) <= 1.0
    records = hints.records()
    assert {r["object"] for r in records} == {"knife", "apple", "jar", "tv"}
    assert len(hints.records(include_none=True)) == 5
    assert [r.code for r in ROLES] == list(range(5))


def test_thesis_roles(thesis_kb: KnowledgeBase) -> None:
    hints = role_hints(thesis_kb)
    assert hints.role("cut the apple", "knife") is Role.INSTRUMENT
    # not required pairs get no role, even when grasped by mistake
    assert hints.role("cut the apple", "pen") is Role.NONE
    # the thesis recorded no state changes: no patients or devices
    assert Role.PATIENT.code not in hints.codes and Role.DEVICE.code not in hints.codes


def test_role_hints_in_rdf(thesis_kb: KnowledgeBase, tmp_path: Path) -> None:
    from rdflib import Graph, URIRef

    from semkg.namespace import DEFAULT_KB_BASE, SEMKG
    from semkg.rdf import read_kb, write_kb

    path = write_kb(thesis_kb, tmp_path / "kb.ttl")
    graph = Graph().parse(path)
    knife = URIRef(DEFAULT_KB_BASE + "Involvement_CutTheApple_Knife")
    assert graph.value(knife, SEMKG.roleHint) == SEMKG.Instrument
    assert 0.99 < float(graph.value(knife, SEMKG.roleConfidence)) <= 1.0
    pen = URIRef(DEFAULT_KB_BASE + "Involvement_CutTheApple_Pen")
    assert graph.value(pen, SEMKG.roleHint) is None
    assert read_kb(path).equals(thesis_kb)
