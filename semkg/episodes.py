"""Demonstration data: per-episode flags and per-pair count tables.

Two in-memory shapes carry the observations into the statistics:

:class:`EpisodeSet`
    one row per episode (id, action, participant, scene) and, for every
    object, whether it was present in the scene and which of the three
    criteria it met. This is what recordings and annotation tables give.
:class:`CountTable`
    the sums of an :class:`EpisodeSet` per action x object pair (the
    thesis's Fig. 4.6). Count tables can also be read directly, but then
    per-episode questions (co-involvement, confounds) cannot be answered.

Objects absent from an episode's scene are *missing*, not "not involved":
they add nothing to that pair's number of episodes.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from enum import Enum
from functools import cached_property
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from semkg._atomic import atomic_write

__all__ = [
    "CRITERIA",
    "EPISODE_COLUMNS",
    "UNMEASURED_COLUMN",
    "CountTable",
    "Criterion",
    "EpisodeSet",
    "write_episodes_csv",
]


class Criterion(str, Enum):
    """The three observations that make an object *involved* in an episode."""

    IN_HAND = "in_hand"
    MOVED = "moved"
    STATE_CHANGED = "state_changed"


#: The criteria in the fixed order of the last axis of :attr:`EpisodeSet.flags`.
CRITERIA: tuple[Criterion, ...] = (Criterion.IN_HAND, Criterion.MOVED, Criterion.STATE_CHANGED)

IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True, eq=False)
class CountTable:
    """Counts per action x object pair.

    Attributes
    ----------
    actions, objects
        Names, in the order of the array axes.
    episodes
        ``(A, O)`` episodes of the action with the object present (``n``).
    in_hand, moved, state_changed
        ``(A, O)`` episodes meeting each criterion (``k_c``).
    involved
        ``(A, O)`` episodes meeting at least one criterion (``k_any``).
    involved_estimated
        True where ``involved`` was not observed but taken as the largest of
        the three criterion counts (a count table without an ``involved``
        column); that is a lower bound of the true value.
    sources
        The files the counts came from.
    unmeasured
        The criteria that were not observed in some of the episodes (for
        example ``("in_hand",)`` when recordings had no hand stream): their
        counts are zeros for want of measurement, not evidence.
    """

    actions: tuple[str, ...]
    objects: tuple[str, ...]
    episodes: IntArray
    in_hand: IntArray
    moved: IntArray
    state_changed: IntArray
    involved: IntArray
    involved_estimated: bool = False
    sources: tuple[str, ...] = ()
    unmeasured: tuple[str, ...] = ()

    def criterion(self, criterion: Criterion) -> IntArray:
        """The ``(A, O)`` count array of one criterion."""
        return {
            Criterion.IN_HAND: self.in_hand,
            Criterion.MOVED: self.moved,
            Criterion.STATE_CHANGED: self.state_changed,
        }[Criterion(criterion)]

    @property
    def shape(self) -> tuple[int, int]:
        """``(number of actions, number of objects)``."""
        return (len(self.actions), len(self.objects))

    def episodes_per_action(self) -> IntArray:
        """Largest pair episode count per action: its number of episodes when
        every object is present in every scene."""
        return self.episodes.max(axis=1) if self.episodes.size else np.zeros(0, np.int64)

    def reindex(self, actions: Sequence[str], objects: Sequence[str]) -> CountTable:
        """This table on a superset of names; new pairs get zero counts."""
        a_index = {name: i for i, name in enumerate(actions)}
        o_index = {name: j for j, name in enumerate(objects)}
        rows = np.array([a_index[a] for a in self.actions], dtype=np.intp)
        cols = np.array([o_index[o] for o in self.objects], dtype=np.intp)

        def spread(values: IntArray) -> IntArray:
            out = np.zeros((len(actions), len(objects)), dtype=np.int64)
            out[np.ix_(rows, cols)] = values
            return out

        return CountTable(
            actions=tuple(actions),
            objects=tuple(objects),
            episodes=spread(self.episodes),
            in_hand=spread(self.in_hand),
            moved=spread(self.moved),
            state_changed=spread(self.state_changed),
            involved=spread(self.involved),
            involved_estimated=self.involved_estimated,
            sources=self.sources,
            unmeasured=self.unmeasured,
        )

    def __add__(self, other: CountTable) -> CountTable:
        """Pool two tables: the union of names, counts summed per pair."""
        actions = _union(self.actions, other.actions)
        objects = _union(self.objects, other.objects)
        left = self.reindex(actions, objects)
        right = other.reindex(actions, objects)
        return CountTable(
            actions=actions,
            objects=objects,
            episodes=left.episodes + right.episodes,
            in_hand=left.in_hand + right.in_hand,
            moved=left.moved + right.moved,
            state_changed=left.state_changed + right.state_changed,
            involved=left.involved + right.involved,
            involved_estimated=self.involved_estimated or other.involved_estimated,
            sources=_union(self.sources, other.sources),
            unmeasured=tuple(sorted(set(self.unmeasured) | set(other.unmeasured))),
        )

    def equals(self, other: CountTable) -> bool:
        """True when both tables hold the same counts for the same names
        (sources are not compared)."""
        if set(self.actions) != set(other.actions) or set(self.objects) != set(other.objects):
            return False
        mine = self.reindex(sorted(self.actions), sorted(self.objects))
        theirs = other.reindex(sorted(self.actions), sorted(self.objects))
        return all(
            np.array_equal(getattr(mine, name), getattr(theirs, name))
            for name in ("episodes", "in_hand", "moved", "state_changed", "involved")
        )


@dataclass(frozen=True, eq=False)
class EpisodeSet:
    """Per-episode observations.

    Attributes
    ----------
    episode_ids
        ``(E,)`` episode identifiers, unique.
    actions
        The distinct action names; ``action_index`` points into it.
    objects
        The distinct object names, the second axis of ``present``/``flags``.
    action_index
        ``(E,)`` index of each episode's action.
    participants, scenes
        ``(E,)`` participant and scene (setup) of each episode, ``""`` when
        unknown.
    present
        ``(E, O)`` whether the object was in the episode's scene.
    flags
        ``(E, O, 3)`` the criteria in :data:`CRITERIA` order; always False
        where the object is absent.
    sources
        The files the episodes came from.
    splits
        ``(E,)`` the dataset split of each episode (``"train"``,
        ``"validation"``, ...) where the source names one; empty when none does.
    unmeasured
        The criteria not observed in some episodes (see :class:`CountTable`).
    """

    episode_ids: tuple[str, ...]
    actions: tuple[str, ...]
    objects: tuple[str, ...]
    action_index: NDArray[np.intp]
    participants: tuple[str, ...]
    scenes: tuple[str, ...]
    present: BoolArray
    flags: BoolArray
    sources: tuple[str, ...] = field(default=())
    splits: tuple[str, ...] = field(default=())
    unmeasured: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        if self.splits and len(self.splits) != len(self.episode_ids):
            raise ValueError(
                f"{len(self.splits)} split labels for {len(self.episode_ids)} episodes"
            )

    def split_labels(self) -> tuple[str, ...]:
        """The split of every episode, ``""`` where unknown."""
        return self.splits or ("",) * len(self)

    def __len__(self) -> int:
        return len(self.episode_ids)

    @cached_property
    def involved(self) -> BoolArray:
        """``(E, O)`` whether the object met any criterion in the episode
        (computed once: the arrays of an episode set are not changed)."""
        # One OR per criterion: any() over an axis of three is five times slower.
        flags = self.flags
        involved = np.zeros(flags.shape[:2], dtype=bool)
        for criterion in range(flags.shape[2]):
            involved |= flags[:, :, criterion]
        return involved

    def counts(self) -> CountTable:
        """Sum the episodes per action x object pair.

        Examples
        --------
        >>> import numpy as np
        >>> flags = np.zeros((2, 1, 3), bool); flags[0, 0, 0] = True
        >>> es = EpisodeSet(("e1", "e2"), ("cut",), ("knife",), np.array([0, 0]),
        ...                 ("", ""), ("", ""), np.ones((2, 1), bool), flags)
        >>> table = es.counts()
        >>> int(table.episodes[0, 0]), int(table.in_hand[0, 0]), int(table.involved[0, 0])
        (2, 1, 1)
        """
        n_actions, n_objects = len(self.actions), len(self.objects)

        def per_action(mask: BoolArray) -> IntArray:
            return self._cell_counts(mask).reshape(n_actions, n_objects)

        return CountTable(
            actions=self.actions,
            objects=self.objects,
            episodes=per_action(self.present),
            in_hand=per_action(self.flags[:, :, 0]),
            moved=per_action(self.flags[:, :, 1]),
            state_changed=per_action(self.flags[:, :, 2]),
            involved=per_action(self.involved),
            involved_estimated=False,
            sources=self.sources,
            unmeasured=self.unmeasured,
        )

    def _cell_counts(
        self, mask: BoolArray, kinds: NDArray[np.intp] | None = None, n_kinds: int = 1
    ) -> IntArray:
        """Per action x object cell (x kind), the number of true cells of *mask*.

        Only the true cells are counted (bincount over cell numbers): O(true
        cells), fast on wide sparse tables such as EPIC-KITCHENS, where a
        dense product would be O(A x E x O).
        """
        n_objects = len(self.objects)
        episode, obj = np.nonzero(mask)
        cells = self.action_index[episode] * n_objects + obj
        if kinds is not None:
            cells = cells * n_kinds + kinds[episode, obj]
        size = len(self.actions) * n_objects * n_kinds
        return np.bincount(cells, minlength=size).astype(np.int64)

    def type_counts(self) -> IntArray:
        """``(A, O, 8)`` episodes per pair of each involvement type.

        The type index is ``4 in_hand + 2 moved + state_changed`` (see
        :mod:`semkg.involvement_types`); type 0 counts the episodes in which
        the object was present and not involved.
        """
        n_actions, n_objects = len(self.actions), len(self.objects)
        bits = self.flags.astype(np.intp)
        kinds = bits[:, :, 0] * 4 + bits[:, :, 1] * 2 + bits[:, :, 2]
        counts = self._cell_counts(self.present, kinds, 8).reshape(n_actions, n_objects, 8)
        return counts

    def size_counts(self) -> IntArray:
        """``(A, M + 1)`` episodes of each action by how many objects they involved
        (``M`` the most any episode involved)."""
        sizes = self.involved.sum(axis=1)
        upto = int(sizes.max()) if len(self) else 0
        counts = np.zeros((len(self.actions), upto + 1), np.int64)
        np.add.at(counts, (self.action_index, sizes), 1)
        return counts

    def episodes_per_action(self) -> IntArray:
        """``(A,)`` number of episodes of each action."""
        return np.bincount(self.action_index, minlength=len(self.actions)).astype(np.int64)

    def select(self, mask: BoolArray | Sequence[bool]) -> EpisodeSet:
        """The episodes where *mask* is True (names are kept)."""
        keep = np.flatnonzero(np.asarray(mask, dtype=bool))
        return EpisodeSet(
            episode_ids=tuple(self.episode_ids[i] for i in keep),
            actions=self.actions,
            objects=self.objects,
            action_index=self.action_index[keep],
            participants=tuple(self.participants[i] for i in keep),
            scenes=tuple(self.scenes[i] for i in keep),
            present=self.present[keep],
            flags=self.flags[keep],
            sources=self.sources,
            splits=tuple(self.splits[i] for i in keep) if self.splits else (),
            unmeasured=self.unmeasured,
        )

    def reindex(self, actions: Sequence[str], objects: Sequence[str]) -> EpisodeSet:
        """This set on a superset of names; new objects are absent everywhere."""
        a_index = {name: i for i, name in enumerate(actions)}
        o_index = np.array([list(objects).index(o) for o in self.objects], dtype=np.intp)
        present = np.zeros((len(self), len(objects)), dtype=bool)
        flags = np.zeros((len(self), len(objects), 3), dtype=bool)
        present[:, o_index] = self.present
        flags[:, o_index] = self.flags
        remap = np.array([a_index[a] for a in self.actions], dtype=np.intp)
        return EpisodeSet(
            episode_ids=self.episode_ids,
            actions=tuple(actions),
            objects=tuple(objects),
            action_index=remap[self.action_index] if len(self) else self.action_index,
            participants=self.participants,
            scenes=self.scenes,
            present=present,
            flags=flags,
            sources=self.sources,
            splits=self.splits,
            unmeasured=self.unmeasured,
        )

    def concat(self, other: EpisodeSet) -> EpisodeSet:
        """Both sets' episodes on the union of their names.

        Raises
        ------
        ValueError
            When an episode id occurs in both sets.
        """
        clash = set(self.episode_ids) & set(other.episode_ids)
        if clash:
            first = min(clash)
            raise ValueError(f"episode {first!r} occurs in more than one input")
        actions = _union(self.actions, other.actions)
        objects = _union(self.objects, other.objects)
        left = self.reindex(actions, objects)
        right = other.reindex(actions, objects)
        return EpisodeSet(
            episode_ids=left.episode_ids + right.episode_ids,
            actions=actions,
            objects=objects,
            action_index=np.concatenate([left.action_index, right.action_index]),
            participants=left.participants + right.participants,
            scenes=left.scenes + right.scenes,
            present=np.concatenate([left.present, right.present]),
            flags=np.concatenate([left.flags, right.flags]),
            sources=_union(self.sources, other.sources),
            splits=(
                left.split_labels() + right.split_labels() if left.splits or right.splits else ()
            ),
            unmeasured=tuple(sorted(set(self.unmeasured) | set(other.unmeasured))),
        )

    def rows(self) -> Iterable[dict[str, str | int]]:
        """The long-form table rows, one per episode x present object."""
        for e, episode in enumerate(self.episode_ids):
            action = self.actions[self.action_index[e]]
            for o in np.flatnonzero(self.present[e]):
                flags = self.flags[e, o]
                yield {
                    "episode": episode,
                    "action": action,
                    "object": self.objects[o],
                    "in_hand": int(flags[0]),
                    "moved": int(flags[1]),
                    "state_changed": int(flags[2]),
                    "participant": self.participants[e],
                    "scene": self.scenes[e],
                    UNMEASURED_COLUMN: ";".join(self.unmeasured),
                }


EPISODE_COLUMNS: tuple[str, ...] = (
    "episode",
    "action",
    "object",
    "in_hand",
    "moved",
    "state_changed",
    "participant",
    "scene",
)


#: Optional episodes column: the criteria (``;``-joined) not measured in that episode.
UNMEASURED_COLUMN = "unmeasured"


def write_episodes_csv(episodes: EpisodeSet, path: str | os.PathLike[str]) -> Path:
    """Write *episodes* as a long-form CSV table, atomically.

    The ``unmeasured`` column is written only when some criterion was not
    measured. The file appears complete or not at all (see
    :func:`semkg._atomic.atomic_write`).
    """
    target = Path(path)
    columns = EPISODE_COLUMNS + ((UNMEASURED_COLUMN,) if episodes.unmeasured else ())
    with atomic_write(target) as handle:
        writer = csv.DictWriter(
            handle, fieldnames=columns, lineterminator="\n", extrasaction="ignore"
        )
        writer.writeheader()
        writer.writerows(episodes.rows())
    return target


def _union(first: Sequence[str], second: Sequence[str]) -> tuple[str, ...]:
    """Names of *first* in order, then those of *second* not yet seen."""
    seen = dict.fromkeys(first)
    seen.update(dict.fromkeys(second))
    return tuple(seen)
