"""Pair tables: the counts and learned values of a set of action x object pairs.

A dense knowledge base holds every action x object pair as a cell of an
``(A, O)`` array. Real vocabularies are large and sparse (thousands of
actions, tens of thousands of objects, almost every pair never seen
together), so a *sparse* knowledge base holds only the pairs with evidence
as index arrays, sorted by action then object, and computes every other
pair from the fitted prior when asked (see :class:`semkg.KnowledgeBase`,
``layout="sparse"``).

:class:`PairCounts` is the sparse form of :class:`semkg.episodes.CountTable`;
:class:`PairValues` holds what a fit learns about a set of pairs (posterior,
label, confidence, interval), one entry per pair.

Examples
--------
>>> from semkg.data import thesis_episodes
>>> table = thesis_episodes().counts()
>>> pairs = PairCounts.from_table(table)
>>> pairs.shape, len(pairs)
((5, 11), 55)
>>> bool(pairs.to_table().equals(table))
True
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from semkg.episodes import CountTable, Criterion

__all__ = ["PairCounts", "PairValues"]

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.floating[Any]]

#: The count columns of a pair table, in the order of :class:`CountTable`.
COUNT_NAMES: tuple[str, ...] = ("episodes", "in_hand", "moved", "state_changed", "involved")


@dataclass(frozen=True, eq=False)
class PairCounts:
    """Counts of the pairs of a set, as parallel index arrays.

    Attributes
    ----------
    actions, objects
        The names; ``action`` and ``object`` index into them.
    action, object
        ``(m,)`` the pairs, sorted by action then object, each at most once.
    episodes, in_hand, moved, state_changed, involved
        ``(m,)`` counts as in :class:`CountTable` (``n``, ``k_c``, ``k_any``).
    involved_estimated, sources, unmeasured
        As in :class:`CountTable`.

    Every pair not listed has zero counts.
    """

    actions: tuple[str, ...]
    objects: tuple[str, ...]
    action: IntArray
    object: IntArray
    episodes: IntArray
    in_hand: IntArray
    moved: IntArray
    state_changed: IntArray
    involved: IntArray
    involved_estimated: bool = False
    sources: tuple[str, ...] = ()
    unmeasured: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        # Lookups (find, row, column) rely on these; from_arrays sorts any input.
        size = np.shape(self.action)[0] if np.ndim(self.action) == 1 else -1
        for name in ("action", "object", *COUNT_NAMES):
            values = np.asarray(getattr(self, name))
            if values.ndim != 1 or values.shape[0] != size:
                raise ValueError(
                    f"PairCounts.{name} must be 1-D with one entry per pair ({size}), "
                    f"found shape {values.shape}"
                )
            if values.dtype != np.int64 or values is not getattr(self, name):
                object.__setattr__(self, name, values.astype(np.int64, copy=False))
        n_actions, n_objects = len(self.actions), len(self.objects)
        if size and (
            self.action.min() < 0
            or self.action.max() >= n_actions
            or self.object.min() < 0
            or self.object.max() >= n_objects
        ):
            raise ValueError("PairCounts holds an action or object index outside its names")
        keys = self.action * n_objects + self.object
        if size > 1 and not (keys[1:] > keys[:-1]).all():
            raise ValueError(
                "PairCounts pairs must be sorted by action then object, each once: "
                "build them with PairCounts.from_arrays, which sorts and sums"
            )

    # -- construction --------------------------------------------------------

    @classmethod
    def from_arrays(
        cls,
        actions: Sequence[str],
        objects: Sequence[str],
        action: NDArray[np.integer],
        obj: NDArray[np.integer],
        counts: Mapping[str, NDArray[np.integer]],
        *,
        involved_estimated: bool = False,
        sources: tuple[str, ...] = (),
        unmeasured: tuple[str, ...] = (),
    ) -> PairCounts:
        """Pairs given in any order; counts of a pair listed twice are summed.

        *counts* maps each of ``episodes, in_hand, moved, state_changed,
        involved`` to a ``(m,)`` array aligned with *action* and *obj*.
        """
        n_objects = len(objects)
        keys = np.asarray(action, np.int64) * n_objects + np.asarray(obj, np.int64)
        order = np.argsort(keys, kind="stable")
        keys = keys[order]
        first = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]]) if keys.size else keys
        unique = keys[first]
        # Sums of each pair's rows in int64 (exact), in key order.
        summed = {
            name: np.add.reduceat(np.asarray(counts[name], np.int64)[order], first)
            if keys.size
            else np.zeros(0, np.int64)
            for name in COUNT_NAMES
        }
        return cls(
            actions=tuple(actions),
            objects=tuple(objects),
            action=unique // max(n_objects, 1),
            object=unique % max(n_objects, 1),
            involved_estimated=involved_estimated,
            sources=sources,
            unmeasured=unmeasured,
            **summed,
        )

    @classmethod
    def from_table(cls, table: CountTable, *, keep: NDArray[np.bool_] | None = None) -> PairCounts:
        """The pairs of a dense table with at least one episode (or where *keep* is True)."""
        held = table.episodes > 0 if keep is None else (table.episodes > 0) | keep
        rows, cols = np.nonzero(held)
        return cls(
            actions=table.actions,
            objects=table.objects,
            action=rows.astype(np.int64),
            object=cols.astype(np.int64),
            involved_estimated=table.involved_estimated,
            sources=table.sources,
            unmeasured=table.unmeasured,
            **{
                name: np.asarray(getattr(table, name)[rows, cols], np.int64) for name in COUNT_NAMES
            },
        )

    def to_table(self) -> CountTable:
        """The dense :class:`CountTable` of the same counts."""
        arrays = {}
        for name in COUNT_NAMES:
            dense = np.zeros(self.shape, np.int64)
            dense[self.action, self.object] = getattr(self, name)
            arrays[name] = dense
        return CountTable(
            actions=self.actions,
            objects=self.objects,
            involved_estimated=self.involved_estimated,
            sources=self.sources,
            unmeasured=self.unmeasured,
            **arrays,
        )

    def take(self, index: NDArray[np.integer]) -> PairCounts:
        """The pairs at *index* (kept in order: pass sorted positions)."""
        return replace(
            self,
            action=self.action[index],
            object=self.object[index],
            **{name: getattr(self, name)[index] for name in COUNT_NAMES},
        )

    def with_pairs(self, action: NDArray[np.integer], obj: NDArray[np.integer]) -> PairCounts:
        """These counts with *action* x *obj* pairs added (zero counts where new)."""
        extra = {name: np.zeros(len(action), np.int64) for name in COUNT_NAMES}
        return PairCounts.from_arrays(
            self.actions,
            self.objects,
            np.concatenate([self.action, np.asarray(action, np.int64)]),
            np.concatenate([self.object, np.asarray(obj, np.int64)]),
            {n: np.concatenate([getattr(self, n), extra[n]]) for n in COUNT_NAMES},
            involved_estimated=self.involved_estimated,
            sources=self.sources,
            unmeasured=self.unmeasured,
        )

    def __add__(self, other: PairCounts) -> PairCounts:
        """Pool two tables: the union of names, counts summed per pair."""
        actions = tuple(dict.fromkeys(self.actions + other.actions))
        objects = tuple(dict.fromkeys(self.objects + other.objects))
        a_position = {name: i for i, name in enumerate(actions)}
        o_position = {name: j for j, name in enumerate(objects)}

        def mapped(table: PairCounts) -> tuple[IntArray, IntArray]:
            a_map = np.array([a_position[a] for a in table.actions], np.int64)
            o_map = np.array([o_position[o] for o in table.objects], np.int64)
            if not len(table):
                return table.action, table.object
            return a_map[table.action], o_map[table.object]

        (a1, o1), (a2, o2) = mapped(self), mapped(other)
        return PairCounts.from_arrays(
            actions,
            objects,
            np.concatenate([a1, a2]),
            np.concatenate([o1, o2]),
            {n: np.concatenate([getattr(self, n), getattr(other, n)]) for n in COUNT_NAMES},
            involved_estimated=self.involved_estimated or other.involved_estimated,
            sources=tuple(dict.fromkeys(self.sources + other.sources)),
            unmeasured=tuple(sorted(set(self.unmeasured) | set(other.unmeasured))),
        )

    # -- reading -------------------------------------------------------------

    def __len__(self) -> int:
        return int(self.action.size)

    @property
    def shape(self) -> tuple[int, int]:
        """``(number of actions, number of objects)``."""
        return (len(self.actions), len(self.objects))

    @cached_property
    def keys(self) -> IntArray:
        """``(m,)`` sorted pair keys ``action * O + object``."""
        return np.asarray(self.action * len(self.objects) + self.object, np.int64)

    @cached_property
    def row_starts(self) -> IntArray:
        """``(A + 1,)`` where each action's pairs start (CSR row pointers)."""
        return np.searchsorted(self.action, np.arange(len(self.actions) + 1)).astype(np.int64)

    def row(self, i: int) -> slice:
        """The positions of action *i*'s pairs."""
        return slice(int(self.row_starts[i]), int(self.row_starts[i + 1]))

    @cached_property
    def column_order(self) -> tuple[IntArray, IntArray]:
        """Positions sorted by object then action, and ``(O + 1,)`` column starts (CSC)."""
        order = np.lexsort((self.action, self.object)).astype(np.int64)
        starts = np.searchsorted(self.object[order], np.arange(len(self.objects) + 1))
        return order, starts.astype(np.int64)

    def column(self, j: int) -> IntArray:
        """The positions of object *j*'s pairs, by action."""
        order, starts = self.column_order
        return order[starts[j] : starts[j + 1]]

    def find(self, action: NDArray[np.integer], obj: NDArray[np.integer]) -> IntArray:
        """Position of each given pair, ``-1`` where it is not listed."""
        wanted = np.asarray(action, np.int64) * len(self.objects) + np.asarray(obj, np.int64)
        where = np.searchsorted(self.keys, wanted)
        inside = where < self.keys.size
        found = np.zeros(wanted.shape, bool)
        found[inside] = self.keys[where[inside]] == wanted[inside]
        return np.where(found, where, -1).astype(np.int64)

    def criterion(self, criterion: Criterion) -> IntArray:
        """The ``(m,)`` counts of one criterion."""
        return {
            Criterion.IN_HAND: self.in_hand,
            Criterion.MOVED: self.moved,
            Criterion.STATE_CHANGED: self.state_changed,
        }[Criterion(criterion)]

    def episodes_per_action(self) -> IntArray:
        """Largest pair episode count per action (as :meth:`CountTable.episodes_per_action`)."""
        out = np.zeros(len(self.actions), np.int64)
        np.maximum.at(out, self.action, self.episodes)
        return out

    def equals(self, other: PairCounts) -> bool:
        """True when both hold the same counts for the same names (names in any order;
        sources are not compared)."""
        if set(self.actions) != set(other.actions) or set(self.objects) != set(other.objects):
            return False
        a_position = {name: i for i, name in enumerate(self.actions)}
        a_map = np.array([a_position[a] for a in other.actions], np.int64)
        o_position = {name: j for j, name in enumerate(self.objects)}
        o_map = np.array([o_position[o] for o in other.objects], np.int64)
        theirs = PairCounts.from_arrays(
            self.actions,
            self.objects,
            a_map[other.action] if other.action.size else other.action,
            o_map[other.object] if other.object.size else other.object,
            {n: getattr(other, n) for n in COUNT_NAMES},
        )
        return all(
            np.array_equal(getattr(self, n), getattr(theirs, n))
            for n in ("action", "object", *COUNT_NAMES)
        )


@dataclass(frozen=True, eq=False)
class PairValues:
    """What a fit says about a set of pairs, one entry per pair.

    Attributes
    ----------
    action, object
        ``(m,)`` the pairs (indices into the KB's names).
    episodes, involved, in_hand, moved, state_changed
        ``(m,)`` counts.
    prior_alpha, prior_beta, pseudo_alpha, pseudo_beta
        ``(m,)`` each pair's prior (including pseudo-counts) and its pseudo-counts.
    alpha, beta, mean, lower, upper
        ``(m,)`` the involvement rate's posterior, its mean and credible interval.
    labels, confidence, masses, undecided, episodes_needed
        ``(m,)`` label codes, confidence, ``(m, 3)`` region masses, undecided
        flags and further episodes to decide (0 where not computed).
    """

    action: IntArray
    object: IntArray
    episodes: IntArray
    involved: IntArray
    in_hand: IntArray
    moved: IntArray
    state_changed: IntArray
    prior_alpha: FloatArray
    prior_beta: FloatArray
    pseudo_alpha: FloatArray
    pseudo_beta: FloatArray
    alpha: FloatArray
    beta: FloatArray
    mean: FloatArray
    lower: FloatArray
    upper: FloatArray
    labels: NDArray[np.int8]
    confidence: FloatArray
    masses: FloatArray
    undecided: NDArray[np.bool_]
    episodes_needed: FloatArray

    def __len__(self) -> int:
        return int(self.action.size)

    def take(self, index: NDArray[np.integer] | slice) -> PairValues:
        """The entries at *index*, in that order."""
        return PairValues(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    @staticmethod
    def concat(parts: Sequence[PairValues]) -> PairValues:
        """The entries of every part, one after the other."""
        return PairValues(
            **{
                f.name: np.concatenate([getattr(p, f.name) for p in parts])
                for f in fields(PairValues)
            }
        )
