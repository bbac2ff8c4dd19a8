"""Ingested rows become one EpisodeSet, written by the one episodes writer."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from semkg.episodes import EPISODE_COLUMNS, UNMEASURED_COLUMN
from semkg.errors import IngestError
from semkg.ingest import EpisodeRow, IngestResult, write_episodes
from semkg.ingest.pipeline import episodes_from_rows
from semkg.tables import load_episodes

ROWS = (
    EpisodeRow("p1_s1_cut", "cut", "knife", True, True, False, "p1", "s1"),
    EpisodeRow("p1_s1_cut", "cut", "apple", False, True, True, "p1", "s1"),
    EpisodeRow("p2_s1_write", "write", "pen", True, True, False, "p2", "s1"),
)


def test_rows_become_episodes() -> None:
    episodes = episodes_from_rows(ROWS)
    assert episodes.episode_ids == ("p1_s1_cut", "p2_s1_write")
    assert episodes.objects == ("apple", "knife", "pen")
    assert episodes.participants == ("p1", "p2")
    assert episodes.present.tolist() == [[True, True, False], [False, False, True]]
    assert episodes.flags[0].tolist() == [[False, True, True], [True, True, False], [False] * 3]
    counts = episodes.counts()
    assert counts.episodes.tolist() == [[1, 1, 0], [0, 0, 1]]


def test_written_table_reads_back_the_same_episodes(tmp_path: Path) -> None:
    # Without hand streams in_hand is 0 in every row, and the table says it was not measured.
    rows = tuple(replace(row, in_hand=False) for row in ROWS)
    result = IngestResult(rows, (), 2, 10, unmeasured=("in_hand",))
    path = write_episodes(tmp_path / "episodes.csv", result.rows, unmeasured=result.unmeasured)
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(EPISODE_COLUMNS + (UNMEASURED_COLUMN,))
    # Objects of an episode in name order, flags as 0/1, as ingest always wrote them.
    assert lines[1:3] == [
        "p1_s1_cut,cut,apple,0,1,1,p1,s1,in_hand",
        "p1_s1_cut,cut,knife,0,1,0,p1,s1,in_hand",
    ]
    back = load_episodes(path)
    assert back.unmeasured == result.episodes.unmeasured == ("in_hand",)
    assert back.counts().equals(result.episodes.counts())
    np.testing.assert_array_equal(back.flags, result.episodes.flags)


def test_rows_that_disagree_on_an_episode_are_refused() -> None:
    clash = ROWS + (EpisodeRow("p1_s1_cut", "slice", "board", False, True, False, "p1", "s1"),)
    with pytest.raises(IngestError, match="p1_s1_cut"):
        episodes_from_rows(clash)
