"""Role hints from the involvement flags: instrument, patient, incidental, device.

How an object takes part in an action shows in *which* criteria it meets
when it is involved at all:

============================================  =================
when involved, the object was mostly ...      role hint
============================================  =================
in hand, its state unchanged                  ``instrument``
in hand (or moved) and its state changed      ``patient``
moved but not in hand, state unchanged        ``incidental``
neither in hand nor moved, state changed      ``device``
============================================  =================

"Mostly" compares the posterior mean of each criterion's rate *among the
involved episodes*, ``Beta(1 + k_c, 1 + k_any - k_c)``, with 1/2; the hint's
confidence is the posterior probability that the deciding rates lie on the
side of 1/2 that the hint assumes (product over the deciding criteria).
Pairs labelled *not required*, or never involved, get ``none``.

These are hints, not facts: a jar taken in hand only to be put out of the way
looks like an instrument in the flags (see :mod:`semkg.confounds`).

Examples
--------
>>> from semkg import KnowledgeBase, thesis_episodes
>>> hints = role_hints(KnowledgeBase().fit(thesis_episodes()))
>>> hints.role("cut the apple", "knife").value
'instrument'
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from semkg.episodes import CRITERIA, CountTable
from semkg.errors import ParameterError
from semkg.kb import KnowledgeBase, check_is_fitted
from semkg.pairs import PairCounts
from semkg.stats import BetaPosterior, Label

__all__ = ["ROLES", "Role", "RoleHints", "role_hints", "stored_role_hints"]


class Role(str, Enum):
    """How an object takes part in an action (a hint from the flags)."""

    INSTRUMENT = "instrument"
    PATIENT = "patient"
    INCIDENTAL = "incidental"
    DEVICE = "device"
    NONE = "none"

    @property
    def code(self) -> int:
        """Position in :data:`ROLES` (the code in role arrays)."""
        return ROLES.index(self)


#: Roles in code order.
ROLES: tuple[Role, ...] = (Role.INSTRUMENT, Role.PATIENT, Role.INCIDENTAL, Role.DEVICE, Role.NONE)


@dataclass(frozen=True, eq=False)
class RoleHints:
    """A role hint and its confidence for every action x object pair.

    Attributes
    ----------
    actions, objects
        The KB's names.
    codes
        ``(A, O)`` role codes (positions in :data:`ROLES`).
    confidence
        ``(A, O)`` posterior probability of the hint (1.0 for ``none``).
    in_hand, moved, state_changed
        ``(A, O)`` posterior mean of each criterion's rate among the
        episodes that involved the object (the criteria's names, as in
        :data:`semkg.episodes.CRITERIA`).
    """

    actions: tuple[str, ...]
    objects: tuple[str, ...]
    codes: NDArray[np.int8]
    confidence: NDArray[np.float64]
    in_hand: NDArray[np.float64]
    moved: NDArray[np.float64]
    state_changed: NDArray[np.float64]

    @property
    def grasped(self) -> NDArray[np.float64]:
        """Deprecated alias of :attr:`in_hand` (removed in semkg 0.3)."""
        warnings.warn(
            "RoleHints.grasped is deprecated and will be removed in semkg 0.3; use "
            "RoleHints.in_hand (the criterion's name everywhere else)",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.in_hand

    def role(self, action: str, obj: str) -> Role:
        """The hint of one pair (names as the KB spells them)."""
        return ROLES[int(self.codes[self.actions.index(action), self.objects.index(obj)])]

    def records(self, *, include_none: bool = False) -> list[dict[str, Any]]:
        """One JSON-ready dict per pair with a hint (all pairs with *include_none*)."""
        rows = []
        for i, a in enumerate(self.actions):
            for j, o in enumerate(self.objects):
                role = ROLES[int(self.codes[i, j])]
                if role is Role.NONE and not include_none:
                    continue
                rows.append(
                    {
                        "action": a,
                        "object": o,
                        "role": role.value,
                        "confidence": float(self.confidence[i, j]),
                        "in_hand": float(self.in_hand[i, j]),
                        "moved": float(self.moved[i, j]),
                        "state_changed": float(self.state_changed[i, j]),
                    }
                )
        return rows


#: Pairs whose hints are computed at once: bounds the temporaries of a large KB.
_BLOCK_PAIRS = 1 << 20


def role_hints(kb: KnowledgeBase) -> RoleHints:
    """Role hints of every pair of a fitted KB (see the module docstring)."""
    check_is_fitted(kb)
    counts = kb.counts_
    shape = counts.shape
    codes = np.full(shape, Role.NONE.code, dtype=np.int8)
    confidence = np.ones(shape)
    means = [np.empty(shape) for _ in CRITERIA]
    # Element by element, so blocks of actions give the same values as the
    # whole table, with temporaries of one block only.
    step = max(1, _BLOCK_PAIRS // max(1, shape[1]))
    for first in range(0, shape[0], step):
        rows = slice(first, first + step)
        _block_hints(counts, kb.labels_[rows], rows, codes[rows], confidence[rows], means)
    hand, move, state = means
    return RoleHints(
        actions=counts.actions,
        objects=counts.objects,
        codes=codes,
        confidence=confidence,
        in_hand=hand,
        moved=move,
        state_changed=state,
    )


def stored_role_hints(kb: KnowledgeBase) -> tuple[NDArray[np.int8], NDArray[np.float64]]:
    """Role codes and confidences of a sparse KB's stored pairs, aligned with
    :attr:`~semkg.kb.KnowledgeBase.pair_counts_`.

    Every other pair has no episodes, so it was never involved and its hint
    is ``none``; the stored pairs' hints are those :func:`role_hints` gives
    them, computed without any ``(A, O)`` array.

    Raises
    ------
    ParameterError
        For a dense KB (use :func:`role_hints`).
    """
    check_is_fitted(kb)
    if kb.layout_ != "sparse" or kb.pairs_ is None:
        raise ParameterError("stored_role_hints is for sparse KBs; use role_hints")
    pairs, labels = kb.pair_counts_, kb.pairs_.labels
    size = len(pairs)
    codes = np.full(size, Role.NONE.code, dtype=np.int8)
    confidence = np.ones(size)
    means = [np.empty(size) for _ in CRITERIA]
    for first in range(0, size, _BLOCK_PAIRS):
        rows = slice(first, first + _BLOCK_PAIRS)
        _block_hints(pairs, labels[rows], rows, codes[rows], confidence[rows], means)
    return codes, confidence


def _block_hints(
    counts: CountTable | PairCounts,
    labels: NDArray[np.int8],
    rows: slice,
    codes: NDArray[np.int8],
    confidence: NDArray[np.float64],
    means: list[NDArray[np.float64]],
) -> None:
    """Fill the hints of the actions *rows* (*codes*, *confidence* are those rows' views);
    for a :class:`PairCounts`, *rows* are positions of its pairs (element-wise alike)."""
    involved = counts.involved[rows]
    k_any = involved.astype(np.float64)
    conditional = [
        BetaPosterior(1.0 + counts.criterion(c)[rows], 1.0 + k_any - counts.criterion(c)[rows])
        for c in CRITERIA
    ]
    for out, posterior in zip(means, conditional, strict=True):
        out[rows] = np.asarray(posterior.mean(), np.float64)
    hand, move, state = (out[rows] for out in means)
    p_hand, p_move, p_state = (p.sf(0.5) for p in conditional)
    touched = (hand > 0.5) | (move > 0.5)
    p_touched = np.maximum(p_hand, p_move)
    changed = state > 0.5
    rules = (
        (touched & changed, Role.PATIENT, p_touched * p_state),
        (~touched & changed, Role.DEVICE, (1.0 - p_hand) * (1.0 - p_move) * p_state),
        ((hand > 0.5) & ~changed, Role.INSTRUMENT, p_hand * (1.0 - p_state)),
        (
            (hand <= 0.5) & (move > 0.5) & ~changed,
            Role.INCIDENTAL,
            (1.0 - p_hand) * p_move * (1.0 - p_state),
        ),
    )
    for mask, role, conf in rules:
        codes[mask] = role.code
        confidence[mask] = conf[mask]
    none = (involved == 0) | (labels == Label.NOT_REQUIRED.code)
    codes[none] = Role.NONE.code
    confidence[none] = 1.0
