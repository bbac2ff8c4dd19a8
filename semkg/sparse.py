"""The sparse layout of a knowledge base: pairs with evidence stored, the rest from the prior.

A pair no episode showed together (the object never present where the
action was done) has zero counts, so its posterior is its prior: under the
hierarchical prior ``Beta(kappa mu, kappa (1 - mu))`` with
``logit mu = c + u_a + v_o`` (:mod:`semkg.hierarchy`), under a flat prior
the same Beta for every pair. A sparse KB therefore stores the pairs with
evidence (or with pseudo-counts) as :class:`~semkg.pairs.PairValues` and
computes any other pair when asked, through the same decision path
(:func:`semkg.stats.decide`) as a stored one: label, confidence, mean and
interval come out exactly as a dense KB would hold them.

The one quantity that concerns every pair is the closed world's sum of
``log(1 - p)`` per action (:mod:`semkg.recognition`); it is computed once,
a block of actions at a time, so memory stays bounded.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray
from scipy import special

from semkg.episodes import CRITERIA
from semkg.hierarchy import HierarchicalPrior
from semkg.involvement_types import TypeModel, type_probabilities
from semkg.pairs import PairCounts, PairValues
from semkg.priors import Prior
from semkg.stats import DecisionRule, Thresholds, complete_decision, decide

__all__ = [
    "BLOCK_CELLS",
    "PairPrior",
    "SparseColumns",
    "complete_pairs",
    "decide_pairs",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Pairs computed at a time when a pass must visit every pair (bounds memory).
BLOCK_CELLS = 4_000_000


class PairPrior:
    """Each pair's prior ``(alpha0, beta0)`` before pseudo-counts, for any pairs.

    Parameters
    ----------
    flat
        The flat prior, or ``None`` for the hierarchical one.
    hierarchical
        The fitted hierarchical prior (when *flat* is ``None``).
    """

    def __init__(self, flat: Prior | None, hierarchical: HierarchicalPrior | None) -> None:
        if flat is None and hierarchical is None:
            raise ValueError("a pair prior needs a flat or a hierarchical prior")
        self.flat = flat
        self.hierarchical = hierarchical

    def of(self, action: IntArray, obj: IntArray) -> tuple[FloatArray, FloatArray]:
        """``(alpha0, beta0)`` of the given pairs, as the dense ``(A, O)`` prior has them."""
        if self.flat is not None:
            shape = np.shape(action)
            return np.full(shape, self.flat.alpha), np.full(shape, self.flat.beta)
        h = self.hierarchical
        assert h is not None
        mean = h.pair_mean(action, obj)  # the dense prior's numbers, bit for bit
        return h.concentration * mean, h.concentration * (1.0 - mean)

    def block_mean(self, first: int, last: int, n_objects: int) -> FloatArray:
        """``(last - first, O)`` prior mean of actions ``first..last-1`` against every object."""
        if self.flat is not None:
            flat = self.flat.alpha / (self.flat.alpha + self.flat.beta)
            return np.full((last - first, n_objects), flat)
        h = self.hierarchical
        assert h is not None
        # One buffer, updated in place: the closed world's pass visits every pair.
        mean: FloatArray = np.add.outer(
            h.intercept + h.action_effects[first:last], h.object_effects
        )
        special.expit(mean, out=mean)
        return np.asarray(mean, np.float64)


def decide_pairs(
    action: IntArray,
    obj: IntArray,
    counts: dict[str, IntArray] | None,
    base: tuple[FloatArray, FloatArray],
    pseudo: tuple[FloatArray, FloatArray] | None,
    rule: DecisionRule,
    thresholds: Thresholds,
    *,
    episodes_needed: bool = True,
    interval: bool = True,
) -> PairValues:
    """The :class:`PairValues` of the given pairs (counts ``None``: no episodes).

    The same computation as a dense fit's, entry by entry: the prior is
    *base* plus *pseudo*, the criteria's prior *base*. Without *interval*
    (and *episodes_needed*) the interval is NaN, for :func:`complete_pairs`
    to fill in later.
    """
    m = np.shape(action)[0]
    zeros = np.zeros(m, np.int64)
    c = counts or {}
    n = c.get("episodes", zeros)
    k = c.get("involved", zeros)
    criteria = np.stack([c.get(criterion.value, zeros) for criterion in CRITERIA], axis=-1)
    pseudo_alpha = pseudo[0] if pseudo is not None else np.zeros(m)
    pseudo_beta = pseudo[1] if pseudo is not None else np.zeros(m)
    prior_alpha = base[0] + pseudo_alpha
    prior_beta = base[1] + pseudo_beta
    decision = decide(
        k,
        n,
        criteria,
        (prior_alpha, prior_beta),
        rule,
        thresholds,
        criterion_prior=base,
        episodes_needed=episodes_needed,
        interval=interval,
    )
    posterior = decision.posterior
    return PairValues(
        action=np.asarray(action, np.int64),
        object=np.asarray(obj, np.int64),
        episodes=np.asarray(n, np.int64),
        involved=np.asarray(k, np.int64),
        in_hand=np.asarray(criteria[:, 0], np.int64),
        moved=np.asarray(criteria[:, 1], np.int64),
        state_changed=np.asarray(criteria[:, 2], np.int64),
        prior_alpha=prior_alpha,
        prior_beta=prior_beta,
        pseudo_alpha=pseudo_alpha,
        pseudo_beta=pseudo_beta,
        alpha=posterior.alpha,
        beta=posterior.beta,
        mean=np.asarray(posterior.mean(), np.float64),
        lower=decision.lower,
        upper=decision.upper,
        labels=decision.labels,
        confidence=decision.confidence,
        masses=decision.masses,
        undecided=decision.undecided,
        episodes_needed=decision.episodes_needed,
    )


def complete_pairs(
    values: PairValues, thresholds: Thresholds, *, episodes_needed: bool
) -> PairValues:
    """*values* labelled without interval (and episodes to decide), completed:
    exactly the numbers :func:`decide_pairs` would have given with them."""
    lower, upper, needed = complete_decision(
        values.alpha,
        values.beta,
        values.masses,
        values.undecided,
        thresholds,
        episodes_needed=episodes_needed,
    )
    if needed is None:
        return replace(values, lower=lower, upper=upper)
    return replace(values, lower=lower, upper=upper, episodes_needed=needed)


def presence(episodes: NDArray[np.integer], per_action: FloatArray) -> FloatArray:
    """Share of the action's episodes with the object present, ``(n + 1/2) / (N_a + 1)``
    capped at 1 (*per_action* broadcast against *episodes*), as
    :func:`semkg.recognition.involvement_probability` has it."""
    share = (np.asarray(episodes, np.float64) + 0.5) / (per_action + 1.0)
    return np.asarray(np.minimum(share, 1.0), np.float64)


class SparseColumns:
    """The scorer's involvement columns of a sparse KB, computed on demand.

    For the given objects, every action's predictive involvement ``p`` (a
    stored pair's, or the prior's for the others) and its logs; the closed
    world's per-action sum over every object is computed once, here, a
    block of actions at a time.

    Parameters
    ----------
    stored, counts
        The stored pairs' values and counts (aligned).
    prior
        Each pair's prior.
    per_action
        ``(A,)`` episodes of each action ``N_a``.
    type_counts, type_model
        ``(m, 8)`` stored pairs' type counts and the fitted type model
        (per-episode data), or both ``None``.
    totals
        The per-action sums of ``log(1 - p)`` and ``log(1 - mean)`` over every
        object when already known (a trusted KB file records them).
    """

    def __init__(
        self,
        stored: PairValues,
        counts: PairCounts,
        prior: PairPrior,
        per_action: IntArray,
        type_counts: IntArray | None,
        type_model: TypeModel | None,
        *,
        totals: tuple[FloatArray, FloatArray] | None = None,
    ) -> None:
        self.stored = stored
        self.counts = counts
        self.prior = prior
        self.per_action = np.asarray(per_action, np.float64)
        self.type_counts = type_counts
        self.type_model = type_model
        self.n_actions = len(counts.actions)
        self.n_objects = len(counts.objects)
        _ = counts.column_order  # by object: once now, not on the first question
        self.stored_involvement = self.stored.mean * presence(
            self.stored.episodes, self.per_action[self.stored.action]
        )
        # A KB read from a file may bring the totals its writer computed.
        self.total_not_involved, self.total_log_one_minus_mean = (
            self._totals() if totals is None else totals
        )

    # -- columns ---------------------------------------------------------------

    def _unseen_mean(self, action: IntArray, obj: IntArray) -> FloatArray:
        alpha, beta = self.prior.of(action, obj)
        return np.asarray(alpha / (alpha + beta), np.float64)

    def involvement(self, obj: IntArray) -> FloatArray:
        """``(A, len(obj))`` predictive involvement probability of the given objects."""
        obj = np.asarray(obj, np.int64)
        actions = np.arange(self.n_actions, dtype=np.int64)
        grid_a = np.repeat(actions[:, None], obj.size, axis=1)
        grid_o = np.broadcast_to(obj[None, :], grid_a.shape)
        mean = self._unseen_mean(grid_a, grid_o)
        table = mean * presence(np.zeros_like(grid_a), self.per_action[:, None])
        for c, j in enumerate(obj.tolist()):
            positions = self.counts.column(j)
            table[self.counts.action[positions], c] = self.stored_involvement[positions]
        return np.asarray(table, np.float64)

    def log_involved(self, obj: IntArray) -> FloatArray:
        with np.errstate(divide="ignore"):
            return np.asarray(np.log(self.involvement(obj)), np.float64)

    def log_not_involved(self, obj: IntArray) -> FloatArray:
        return np.asarray(np.log1p(-self.involvement(obj)), np.float64)

    def log_type(self, obj: IntArray, kind: IntArray) -> FloatArray:
        """``(A, len(obj))`` log probability of each given object's type."""
        obj = np.asarray(obj, np.int64)
        involvement = self.involvement(obj)
        shape = involvement.shape
        involved = np.zeros(shape, np.int64)
        criteria = np.zeros(shape + (3,), np.int64)
        types = np.zeros(shape + (8,), np.int64) if self.type_counts is not None else None
        for c, j in enumerate(obj.tolist()):
            positions = self.counts.column(j)
            rows = self.counts.action[positions]
            involved[rows, c] = self.stored.involved[positions]
            criteria[rows, c, 0] = self.stored.in_hand[positions]
            criteria[rows, c, 1] = self.stored.moved[positions]
            criteria[rows, c, 2] = self.stored.state_changed[positions]
            if types is not None and self.type_counts is not None:
                types[rows, c] = self.type_counts[positions]
        model = (
            TypeModel(self.type_model.base[:, obj, :], self.type_model.concentration)
            if self.type_model is not None and types is not None
            else None
        )
        table = type_probabilities(involvement, involved, types, model, criteria)
        picked = np.take_along_axis(table, np.asarray(kind)[None, :, None], axis=2)[..., 0]
        with np.errstate(divide="ignore"):
            return np.asarray(np.log(picked), np.float64)

    # -- every pair, block by block ------------------------------------------------

    def _block_totals(self, first: int, last: int) -> tuple[FloatArray, FloatArray]:
        """Sums over every object of ``log(1 - p)`` and ``log(1 - mean)`` for a block of actions."""
        starts = self.counts.row_starts
        inside = slice(int(starts[first]), int(starts[last]))
        rows = self.counts.action[inside] - first
        cols = self.counts.object[inside]
        mean = self.prior.block_mean(first, last, self.n_objects)
        mean[rows, cols] = self.stored.mean[inside]
        work = np.negative(mean)
        np.log1p(work, out=work)
        one_minus_mean = work.sum(axis=1)
        share = presence(np.zeros(1, np.int64), self.per_action[first:last, None])
        np.multiply(mean, share, out=work)
        work[rows, cols] = self.stored_involvement[inside]
        np.negative(work, out=work)
        np.log1p(work, out=work)
        return work.sum(axis=1), one_minus_mean

    def _totals(self) -> tuple[FloatArray, FloatArray]:
        """``(A,)`` sums over every object of ``log(1 - p)`` (the closed world's
        term) and of ``log(1 - mean)``: the one computation of a sparse KB
        that visits every pair, a block of actions at a time on every core
        (NumPy releases the GIL), so its memory stays bounded."""
        not_involved = np.zeros(self.n_actions)
        one_minus_mean = np.zeros(self.n_actions)
        step = max(1, BLOCK_CELLS // max(self.n_objects, 1))
        firsts = range(0, self.n_actions, step)
        workers = min(len(firsts), os.cpu_count() or 1, 8)

        def run(first: int) -> None:
            last = min(self.n_actions, first + step)
            not_involved[first:last], one_minus_mean[first:last] = self._block_totals(first, last)

        if workers <= 1:
            for first in firsts:
                run(first)
        else:
            with ThreadPoolExecutor(max_workers=workers) as pool:
                list(pool.map(run, firsts))
        return not_involved, one_minus_mean
