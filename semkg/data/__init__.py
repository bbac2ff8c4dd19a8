"""Data shipped with semkg: the thesis study as per-episode annotations.

:func:`thesis_episodes` is the embedded default behind ``semkg demo``: 150
episodes (5 actions x 3 setups x 10 participants, the 11 objects present in
every scene) whose sums equal thesis Fig. 4.6. See
``tools/make_thesis_study.py`` for how the per-episode layout was chosen.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from semkg.episodes import EpisodeSet
from semkg.tables import load_episodes

__all__ = ["THESIS_ACTIONS", "THESIS_OBJECTS", "thesis_episodes", "thesis_study_path"]

THESIS_OBJECTS: tuple[str, ...] = (
    "knife",
    "apple",
    "board",
    "lighter",
    "candle",
    "glass",
    "jar",
    "remote",
    "TV",
    "pen",
    "paper",
)
THESIS_ACTIONS: tuple[str, ...] = (
    "cut the apple",
    "light the candle",
    "refill the glass",
    "turn on the TV",
    "write something down",
)


def thesis_study_path() -> Path:
    """Path of the embedded per-episode table (CSV, ``involvement_type`` form)."""
    return Path(str(resources.files(__name__).joinpath("thesis_study.csv")))


def thesis_episodes() -> EpisodeSet:
    """The embedded thesis study as an :class:`~semkg.episodes.EpisodeSet`.

    Examples
    --------
    >>> episodes = thesis_episodes()
    >>> len(episodes), len(episodes.actions), len(episodes.objects)
    (150, 5, 11)
    """
    return load_episodes(thesis_study_path())
