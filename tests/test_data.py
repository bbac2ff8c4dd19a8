"""The embedded thesis study: its sums are Fig. 4.6, its structure the thesis's story."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from semkg.data import THESIS_ACTIONS, THESIS_OBJECTS, thesis_episodes
from semkg.tables import load_counts


def test_counts_equal_fig4_6_exactly(fig4_6: Path) -> None:
    episodes = thesis_episodes()
    counts = episodes.counts()
    published = load_counts(fig4_6)
    assert counts.equals(published.reindex(counts.actions, counts.objects))
    # Fig. 4.6 has no "involved" column; here it is observed per episode and
    # equals the largest criterion (grasped objects were always moved too).
    np.testing.assert_array_equal(counts.involved, np.maximum(counts.in_hand, counts.moved))


def test_design_of_the_study() -> None:
    episodes = thesis_episodes()
    assert len(episodes) == 150
    assert episodes.actions == THESIS_ACTIONS and episodes.objects == THESIS_OBJECTS
    assert episodes.present.all()
    cells = Counter(zip(episodes.participants, episodes.scenes, strict=False))
    assert len(cells) == 30 and set(cells.values()) == {5}


def _involved_by_scene(action: str, obj: str) -> Counter[str]:
    episodes = thesis_episodes()
    a, o = episodes.actions.index(action), episodes.objects.index(obj)
    rows = np.flatnonzero((episodes.action_index == a) & episodes.involved[:, o])
    return Counter(episodes.scenes[i] for i in rows)


def test_setup_artifacts_the_thesis_reports() -> None:
    # The jar hides the lighter in one setup: moved there, nowhere else.
    assert _involved_by_scene("light the candle", "jar") == Counter({"setup3": 9})
    # Pen and knife side by side in one setup: the mistaken grasps happen there.
    assert _involved_by_scene("cut the apple", "pen") == Counter({"setup2": 3})
    assert _involved_by_scene("write something down", "knife") == Counter({"setup2": 1})
