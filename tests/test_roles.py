"""Tests of semkg.roles: role hints from the per-criterion posteriors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import stats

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


def test_codes_are_the_stored_positions(hints) -> None:
    # The integer codes of role arrays, written out: reordering ROLES would
    # silently change what stored arrays mean.
    assert {role: role.code for role in Role} == {
        Role.INSTRUMENT: 0,
        Role.PATIENT: 1,
        Role.INCIDENTAL: 2,
        Role.DEVICE: 3,
        Role.NONE: 4,
    }
    assert ROLES[0] is Role.INSTRUMENT and ROLES[4] is Role.NONE
    # knife, apple, jar, tv, pen were planted as instrument .. none
    assert hints.codes[0].tolist() == [0, 1, 2, 3, 4]


def test_confidence_and_records_match_scipy(hints) -> None:
    # knife: involved in 22 episodes, in hand and moved in all, state never changed
    in_hand, state = stats.beta(1 + 22, 1 + 0), stats.beta(1 + 0, 1 + 22)
    expected = in_hand.sf(0.5) * (1.0 - state.sf(0.5))
    assert float(hints.confidence[0, 0]) == pytest.approx(expected, rel=1e-12)
    records = {r["object"]: r for r in hints.records()}
    assert set(records) == {"knife", "apple", "jar", "tv"}
    knife = records["knife"]
    assert knife["role"] == "instrument"
    assert knife["in_hand"] == pytest.approx(in_hand.mean(), rel=1e-12)
    assert knife["state_changed"] == pytest.approx(state.mean(), rel=1e-12)
    # tv: 20 involvements, never in hand nor moved, state changed every time
    tv = records["tv"]
    assert (tv["role"], tv["in_hand"], tv["state_changed"]) == ("device", 1 / 22, 21 / 22)
    everything = hints.records(include_none=True)
    assert [(r["object"], r["role"]) for r in everything if r["role"] == "none"] == [
        ("pen", "none")
    ]
    assert float(hints.confidence[0, 4]) == 1.0


def test_grasped_is_a_deprecated_alias_of_in_hand(hints) -> None:
    with pytest.warns(DeprecationWarning, match="in_hand"):
        old = hints.grasped
    np.testing.assert_array_equal(old, hints.in_hand)


def test_thesis_roles(thesis_kb: KnowledgeBase) -> None:
    hints = role_hints(thesis_kb)
    assert hints.role("cut the apple", "knife") is Role.INSTRUMENT
    # not required pairs get no role, even when taken in hand by mistake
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
