"""Shared builder: per-episode records to an :class:`~semkg.episodes.EpisodeSet`.

Annotation datasets name only the objects an episode *used*; they never
list the objects that were there and stayed untouched. The builder
therefore needs an **object universe** per episode: the objects considered
present. An object is present in an episode when it is used in *any*
episode that shares the episode's universe key (its kitchen, video or
floor plan): it demonstrably exists there, so not using it is evidence.
Objects never used in that universe are missing data, not "not involved".
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from semkg.episodes import EpisodeSet
from semkg.errors import EpisodeFormatError

__all__ = ["Record", "build_episodes"]


@dataclass(frozen=True)
class Record:
    """One episode as an adapter reads it.

    ``flags`` maps each used object to its (in hand, moved, state changed)
    flags; ``universe`` is the key of the object universe the episode
    belongs to (``""``: one universe for all).
    """

    episode: str
    action: str
    participant: str
    scene: str
    universe: str
    flags: Mapping[str, tuple[bool, bool, bool]]
    split: str = ""


def build_episodes(records: Iterable[Record], *, source: str) -> EpisodeSet:
    """The episodes of *records*, each object present throughout its universe.

    Raises
    ------
    EpisodeFormatError
        When an episode id repeats or there are no records.
    """
    rows = list(records)
    if not rows:
        raise EpisodeFormatError(f"{source}: no episodes found")
    actions: dict[str, int] = {}
    objects: dict[str, int] = {}
    universes: dict[str, int] = {}
    seen: set[str] = set()
    for row in rows:
        if row.episode in seen:
            raise EpisodeFormatError(f"{source}: episode {row.episode!r} occurs twice")
        seen.add(row.episode)
        actions.setdefault(row.action, len(actions))
        universes.setdefault(row.universe, len(universes))
        for obj in row.flags:
            objects.setdefault(obj, len(objects))
    n_e, n_o = len(rows), len(objects)
    universe_of = np.fromiter((universes[row.universe] for row in rows), np.intp, n_e)
    # Every used (episode, object) cell at once: a per-cell numpy write costs
    # a microsecond, about a third of reading a large file.
    episode_of: list[int] = []
    object_of: list[int] = []
    used_flags: list[tuple[bool, bool, bool]] = []
    for e, row in enumerate(rows):
        for obj, f in row.flags.items():
            episode_of.append(e)
            object_of.append(objects[obj])
            used_flags.append(f)
    cells = np.array(episode_of, np.intp), np.array(object_of, np.intp)
    flags = np.zeros((n_e, n_o, 3), dtype=bool)
    flags[cells] = np.array(used_flags, bool).reshape(-1, 3)
    used = np.zeros((len(universes), n_o), dtype=bool)
    used[universe_of[cells[0]], cells[1]] = True
    return EpisodeSet(
        episode_ids=tuple(r.episode for r in rows),
        actions=tuple(actions),
        objects=tuple(objects),
        action_index=np.array([actions[r.action] for r in rows], dtype=np.intp),
        participants=tuple(r.participant for r in rows),
        scenes=tuple(r.scene for r in rows),
        present=used[universe_of],
        flags=flags,
        sources=(source,),
        splits=tuple(r.split for r in rows) if any(r.split for r in rows) else (),
    )
