"""HTML display and DataFrames of the KB and the query results."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from semkg.answers import ActionsForObjects, ObjectsForAction
from semkg.display import LABEL_COLOURS, kb_html
from semkg.episodes import CountTable
from semkg.errors import MissingExtraError
from semkg.kb import KnowledgeBase


def test_kb_html_colours_every_pair(thesis_kb: KnowledgeBase) -> None:
    page = thesis_kb._repr_html_()
    cells = page.count("<td ")
    assert cells == len(thesis_kb.actions) * len(thesis_kb.objects)
    assert page.count('<td class="semkg-required') == int((thesis_kb.labels_ == 0).sum())
    for bg, _ in LABEL_COLOURS.values():
        assert bg in page
    assert "write something down" in page and "TV" in page


def test_kb_html_escapes_names_and_truncates() -> None:
    shape = (3, 50)
    zeros = np.zeros(shape, np.int64)
    counts = CountTable(
        actions=("<b>bold</b>", "a & b", "c"),
        objects=tuple(f"o{j}" for j in range(50)),
        episodes=np.full(shape, 10),
        in_hand=zeros,
        moved=zeros,
        state_changed=zeros,
        involved=zeros,
    )
    page = kb_html(KnowledgeBase().fit(counts), max_objects=10)
    assert "<b>bold</b>" not in page and "&lt;b&gt;bold&lt;/b&gt;" in page
    assert "a &amp; b" in page
    assert "40 more objects" in page
    assert page.count("<td ") == 30


def test_unfitted_kb_html() -> None:
    assert "not fitted" in KnowledgeBase()._repr_html_()


def test_result_html(thesis_kb: KnowledgeBase) -> None:
    objects = thesis_kb.objects_for("cut the apple")
    page = objects._repr_html_()
    assert page.count("<tr class=") == len(thesis_kb.objects)
    assert page.index("knife") < page.index("remote")
    actions = thesis_kb.actions_for(["pen", "paper"])
    assert "write something down" in actions._repr_html_()


def test_to_frame(thesis_kb: KnowledgeBase) -> None:
    pytest.importorskip("pandas")
    frame = thesis_kb.objects_for("cut the apple").to_frame()
    assert list(frame.index[:2]) == ["knife", "apple"]
    assert frame.loc["knife", "label"] == "required"
    # every row holds the answer's own numbers
    for o in thesis_kb.objects_for("cut the apple").objects:
        row = frame.loc[o.object]
        assert (row["label"], row["confidence"], row["mean"]) == (
            o.label.value,
            o.confidence,
            o.mean,
        )
        assert (row["lower"], row["upper"]) == o.interval
        assert (row["episodes"], row["involved"], row["undecided"]) == (
            o.episodes,
            o.involved,
            o.undecided,
        )
    answer = thesis_kb.actions_for(["pen", "paper"])
    actions = answer.to_frame()
    assert list(actions.index) == [a.action for a in answer.actions]
    assert actions["probability"].tolist() == [a.probability for a in answer.actions]


def test_kb_frame(thesis_kb: KnowledgeBase) -> None:
    pytest.importorskip("pandas")
    from semkg.display import kb_frame

    frame = kb_frame(thesis_kb)
    assert len(frame) == 55
    assert frame.loc[("cut the apple", "knife"), "label"] == "required"
    # one row per pair, holding the KB's arrays
    for i, action in enumerate(thesis_kb.actions):
        for j, obj in enumerate(thesis_kb.objects):
            row = frame.loc[(action, obj)]
            assert row["label"] == thesis_kb.label(action, obj).value
            assert row["confidence"] == thesis_kb.confidence_[i, j]
            assert row["mean"] == thesis_kb.mean_[i, j]
            assert (row["lower"], row["upper"]) == (thesis_kb.lower_[i, j], thesis_kb.upper_[i, j])
            assert row["p_required"] == thesis_kb.masses_[i, j, 0]
            assert row["episodes"] == thesis_kb.counts_.episodes[i, j]


@pytest.mark.parametrize("answer", ["objects", "actions"])
def test_to_frame_without_pandas(
    thesis_kb: KnowledgeBase, monkeypatch: pytest.MonkeyPatch, answer: str
) -> None:
    monkeypatch.setitem(sys.modules, "pandas", None)
    result: ObjectsForAction | ActionsForObjects = (
        thesis_kb.objects_for("cut the apple")
        if answer == "objects"
        else thesis_kb.actions_for(["pen"])
    )
    with pytest.raises(
        MissingExtraError, match=r"^to_frame\(\) needs the 'pandas' extra: .*'semkg\[pandas\]'$"
    ):
        result.to_frame()
