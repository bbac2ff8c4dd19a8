"""Confounds: pairs whose involvement comes from one setup or one person.

For every action x object pair and each grouping factor (``scene`` or
``participant``), the episodes of the action with the object present form a
2 x G table (involved / not involved per group). Under "the group does not
matter" the involved count of each group, given the table's margins, is
multivariate hypergeometric; the p-value is the Freeman-Halton exact
conditional test (Fisher's exact test generalised to 2 x G): the
probability of all tables at most as likely as the one observed. Small
tables are enumerated; larger ones go through the network algorithm of
Mehta & Patel (also exact), and only those whose network grows past a
budget are sampled from the null (seeded), in batches, until 50 sampled
tables are at most as likely as the
observed one (then ``p = hits / drawn``, Besag & Clifford's sequential
p-value) or ``n_resamples`` were drawn (then ``(1 + hits) / (1 + n_resamples)``,
at least ``1 / (1 + n_resamples)``).

Every test run (all pairs with ``0 < k < n``, both factors) is one family,
corrected by Holm (family-wise error) or Benjamini-Hochberg (false
discovery rate). A flagged pair is reported with the group that carries
the most involvement and the label the pair gets with that group left out.

What such a test can detect is bounded by the design:
:func:`min_detectable` is the smallest number of involvements all in one
group that could reach significance, and :func:`power` the probability of
flagging an artifact that involves the object at a given rate in one group
only.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import special, stats

from semkg.episodes import EpisodeSet
from semkg.errors import ParameterError
from semkg.kb import KnowledgeBase, check_is_fitted
from semkg.stats import LABELS, DecisionRule, Label, decide

__all__ = [
    "Confound",
    "Correction",
    "DetectionLimit",
    "Factor",
    "adjust_p_values",
    "detection_limit",
    "find_confounds",
    "heterogeneity_p_value",
    "min_detectable",
    "power",
]

#: Tables with at most this many configurations are enumerated exactly.
EXACT_LIMIT = 2_000_000
#: Larger tables go through the network algorithm while it keeps at most this
#: many open partial tables (nodes) per stage; beyond it they are sampled.
NETWORK_BUDGET = 500
#: Null tables are sampled in batches of this size ...
_BATCH = 1_000
#: ... until this many are at most as likely as the observed one.
_ENOUGH_HITS = 50


class Factor(str, Enum):
    """What an episode's group is."""

    SCENE = "scene"
    PARTICIPANT = "participant"


class Correction(str, Enum):
    """Multiple-testing correction over all tests run."""

    HOLM = "holm"
    BH = "bh"
    NONE = "none"


def _log_factorials(n: int) -> NDArray[np.float64]:
    """``log(m!)`` for ``m = 0..n``: a lookup replaces gammaln calls per table."""
    return np.asarray(special.gammaln(np.arange(n + 1) + 1.0))


def _log_table_probability(
    k: NDArray[np.int64], n: NDArray[np.int64], log_fact: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Log hypergeometric probability (up to the constant) of each row of *k*."""
    return np.asarray((log_fact[n] - log_fact[k] - log_fact[n - k]).sum(axis=-1))


def _configurations(n: NDArray[np.int64], total: int) -> float:
    return float(np.prod(np.minimum(n, total) + 1.0))


def heterogeneity_p_value(
    involved: ArrayLike,
    episodes: ArrayLike,
    *,
    n_resamples: int = 20_000,
    rng: np.random.Generator | int | None = 0,
) -> float:
    """Freeman-Halton exact test that the involvement rate is equal in all groups.

    Tables with at most :data:`EXACT_LIMIT` configurations are enumerated;
    larger ones go through the network algorithm (exact as well) while it
    stays within :data:`NETWORK_BUDGET` open nodes; only tables beyond both
    are sampled from the null.

    Parameters
    ----------
    involved, episodes
        Per group, the involved episodes ``k_g`` and all episodes ``n_g``.
    n_resamples
        Null tables sampled when the table is too large for both exact
        methods.
    rng
        Generator or seed for that sampling.

    Returns
    -------
    float
        The p-value; 1.0 when fewer than two groups have episodes or nothing
        (or everything) was involved.

    Examples
    --------
    >>> round(heterogeneity_p_value([0, 0, 9], [10, 10, 10]), 8)
    2.1e-06
    >>> round(heterogeneity_p_value([0, 3, 0], [10, 10, 10]), 4)
    0.0887
    """
    k = np.asarray(involved, np.int64)
    n = np.asarray(episodes, np.int64)
    keep = n > 0
    k, n = k[keep], n[keep]
    total = int(k.sum())
    if len(n) < 2 or total == 0 or total == int(n.sum()):
        return 1.0
    log_fact = _log_factorials(int(n.sum()))
    observed = float(_log_table_probability(k, n, log_fact))
    # Tables this close to the observed one count as equally likely (rounding).
    tolerance = 1e-7 * max(1.0, abs(observed))
    log_norm = float(log_fact[n.sum()] - log_fact[total] - log_fact[n.sum() - total])
    if _configurations(n, total) <= EXACT_LIMIT:
        tables = _enumerate(n, total)
        log_p = _log_table_probability(tables, n, log_fact)
        probability = np.exp(log_p - log_norm)
        return float(min(1.0, probability[log_p <= observed + tolerance].sum()))
    exact = _network_p_value(n, total, observed + tolerance, tolerance, log_fact, log_norm)
    if exact is not None:
        return exact
    return _sampled_p_value(n, total, observed + tolerance, log_fact, n_resamples, rng)


def _sampled_p_value(
    n: NDArray[np.int64],
    total: int,
    bound: float,
    log_fact: NDArray[np.float64],
    n_resamples: int,
    rng: np.random.Generator | int | None,
) -> float:
    """Sequential Monte Carlo p-value: the share of null tables with log
    probability at most *bound*."""
    generator = np.random.default_rng(rng)
    # "count" draws the total items one by one: far cheaper than one
    # hypergeometric draw per group when groups outnumber the involvements.
    method: Literal["count", "marginals"] = "count" if total < len(n) * 8 else "marginals"
    # Each group's log C(n_g, k) for every k, end to end: one gather per
    # sampled table, with the same terms (and sum) as _log_table_probability.
    starts = np.concatenate([[0], np.cumsum(n + 1)[:-1]])
    ks = np.arange(int((n + 1).sum())) - np.repeat(starts, n + 1)
    sizes = np.repeat(n, n + 1)
    terms = log_fact[sizes] - log_fact[ks] - log_fact[sizes - ks]
    hits = drawn = 0
    while drawn < n_resamples:
        batch = min(_BATCH, n_resamples - drawn)
        sampled = generator.multivariate_hypergeometric(n, total, size=batch, method=method)
        hits += int((terms[sampled + starts].sum(axis=-1) <= bound).sum())
        drawn += batch
        if hits >= _ENOUGH_HITS:
            # Besag & Clifford's sequential p-value: a table this ordinary is
            # stopped early, as more samples would not make it significant.
            return hits / drawn
    return (1.0 + hits) / (1.0 + n_resamples)


def _network_p_value(
    n: NDArray[np.int64],
    total: int,
    bound: float,
    tolerance: float,
    log_fact: NDArray[np.float64],
    log_norm: float,
    budget: int | None = None,
) -> float | None:
    """Exact p-value by the network algorithm (Mehta & Patel), or ``None``
    when more than *budget* nodes stay open at some stage.

    Groups are stages; a node is a partial table (the involvements placed
    so far and their log probability ``past``). For the groups still to
    place, the largest and smallest achievable log probability ``hi`` and
    ``lo`` are computed once by dynamic programming. A node whose every
    completion is at most as likely as the observed table (``past + hi <=
    bound``) adds the null mass of all its completions at once
    (Vandermonde: ``C(N_rest, total - s)``); one with none
    (``past + lo > bound``) is dropped; the others are expanded. Nodes with
    the same sum and (to well within the tolerance) the same ``past`` are
    merged, adding their masses.
    """
    budget = NETWORK_BUDGET if budget is None else budget
    if budget <= 0:
        return None
    n = np.sort(n)[::-1]
    stages = len(n)
    rest = np.concatenate([np.cumsum(n[::-1])[::-1], [0]])  # rest[g] = sum(n[g:])
    sums = np.arange(total + 1)
    hi = np.full((stages + 1, total + 1), -np.inf)
    lo = np.full((stages + 1, total + 1), np.inf)
    hi[stages, 0] = lo[stages, 0] = 0.0
    for g in range(stages - 1, -1, -1):
        choices = np.arange(min(int(n[g]), total) + 1)
        gain = log_fact[n[g]] - log_fact[choices] - log_fact[n[g] - choices]
        before = sums[:, None] - choices[None, :]
        valid = before >= 0
        before = np.where(valid, before, 0)
        hi[g] = np.where(valid, gain[None, :] + hi[g + 1][before], -np.inf).max(axis=1)
        lo[g] = np.where(valid, gain[None, :] + lo[g + 1][before], np.inf).min(axis=1)
    # Merging moves a node's past by less than one grid step per stage: in
    # all, below 1 % of the tolerance.
    grid = tolerance / (100.0 * stages)
    placed = np.zeros(1, np.int64)
    past = np.zeros(1)
    log_mass = np.zeros(1)  # log of the summed weight prod C(n_g, k_g) of merged nodes
    p_value = 0.0
    for g in range(stages):
        choices = np.arange(min(int(n[g]), total) + 1)
        gain = log_fact[n[g]] - log_fact[choices] - log_fact[n[g] - choices]
        s = (placed[:, None] + choices[None, :]).ravel()
        value = (past[:, None] + gain[None, :]).ravel()
        mass = (log_mass[:, None] + gain[None, :]).ravel()
        left = total - s
        feasible = (left >= 0) & (left <= rest[g + 1])
        s, value, mass, left = s[feasible], value[feasible], mass[feasible], left[feasible]
        complete = value + hi[g + 1][left] <= bound
        if complete.any():
            r = left[complete]
            log_rest = log_fact[rest[g + 1]] - log_fact[r] - log_fact[rest[g + 1] - r]
            p_value += float(np.exp(mass[complete] + log_rest - log_norm).sum())
        open_ = ~complete & (value + lo[g + 1][left] <= bound)
        if not open_.any():
            break
        s, value, mass = s[open_], value[open_], mass[open_]
        key = np.round(value / grid).astype(np.int64)
        order = np.lexsort((key, s))
        s, key, value, mass = s[order], key[order], value[order], mass[order]
        starts = np.flatnonzero(np.r_[True, (s[1:] != s[:-1]) | (key[1:] != key[:-1])])
        if starts.size > budget:
            return None
        placed, past = s[starts], value[starts]
        log_mass = np.logaddexp.reduceat(mass, starts)
    return float(min(1.0, p_value))


def _enumerate(n: NDArray[np.int64], total: int) -> NDArray[np.int64]:
    """Every vector ``0 <= k_g <= n_g`` with ``sum k = total``."""
    partial = np.zeros((1, 0), np.int64)
    sums = np.zeros(1, np.int64)
    remaining = np.concatenate([np.cumsum(n[::-1])[::-1][1:], [0]])
    for g, size in enumerate(n):
        choices = np.arange(min(size, total) + 1)
        new_sums = (sums[:, None] + choices[None, :]).ravel()
        rows = np.repeat(partial, len(choices), axis=0)
        cols = np.tile(choices, len(partial))
        ok = (new_sums <= total) & (new_sums + remaining[g] >= total)
        partial = np.column_stack([rows[ok], cols[ok]])
        sums = new_sums[ok]
    return partial


def adjust_p_values(
    p_values: ArrayLike, correction: Correction | str = Correction.HOLM
) -> NDArray[np.float64]:
    """Holm or Benjamini-Hochberg adjusted p-values (monotone, capped at 1).

    Examples
    --------
    >>> adjust_p_values([0.01, 0.04, 0.03], "holm").tolist()
    [0.03, 0.06, 0.06]
    >>> [round(float(x), 3) for x in adjust_p_values([0.01, 0.04, 0.03], "bh")]
    [0.03, 0.04, 0.04]
    """
    p = np.asarray(p_values, np.float64)
    method = Correction(correction)
    m = p.size
    if m == 0 or method is Correction.NONE:
        return np.array(p, dtype=np.float64)
    order = np.argsort(p, kind="stable")
    ranked = p[order]
    if method is Correction.HOLM:
        adjusted = np.maximum.accumulate((m - np.arange(m)) * ranked)
    else:
        adjusted = np.minimum.accumulate(m / np.arange(m, 0, -1) * ranked[::-1])[::-1]
    out = np.empty(m)
    out[order] = np.minimum(adjusted, 1.0)
    return out


@dataclass(frozen=True)
class Confound:
    """One heterogeneity test of a pair across the groups of a factor.

    ``p_value`` is corrected for all tests run together, ``p_raw`` is not.
    ``group`` is the group with the highest involvement rate (several joined
    by ``+`` when tied), with its counts; ``label_without`` (and its
    confidence) is the label the pair gets from the other groups' episodes
    alone.
    """

    action: str
    object: str
    by: Factor
    p_value: float
    p_raw: float
    flagged: bool
    group: str
    group_involved: int
    group_episodes: int
    rest_involved: int
    rest_episodes: int
    groups: int
    label: Label
    label_without: Label
    confidence_without: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "action": self.action,
            "object": self.object,
            "by": self.by.value,
            "p_value": self.p_value,
            "p_raw": self.p_raw,
            "flagged": self.flagged,
            "group": self.group,
            "group_involved": self.group_involved,
            "group_episodes": self.group_episodes,
            "rest_involved": self.rest_involved,
            "rest_episodes": self.rest_episodes,
            "label": self.label.value,
            "label_without": self.label_without.value,
            "confidence_without": self.confidence_without,
        }


def _group_codes(episodes: EpisodeSet, factor: Factor) -> tuple[tuple[str, ...], NDArray[np.intp]]:
    values = episodes.scenes if factor is Factor.SCENE else episodes.participants
    names, codes = np.unique(np.asarray(values, dtype=object), return_inverse=True)
    return tuple(str(v) for v in names), codes.astype(np.intp).ravel()


def find_confounds(
    kb: KnowledgeBase,
    *,
    by: Sequence[Factor | str] = (Factor.SCENE, Factor.PARTICIPANT),
    alpha: float = 0.05,
    correction: Correction | str = Correction.HOLM,
    n_resamples: int = 20_000,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[Confound, ...]:
    """Test every pair for heterogeneity across scenes and participants.

    Parameters
    ----------
    kb
        A KB fitted on per-episode data (``kb.episodes_`` is set).
    by
        The factors to test; a factor whose value is the same (or unknown)
        in all episodes is skipped.
    alpha
        Level of the corrected test; ``flagged`` is ``p_value < alpha``.
    correction
        ``"holm"`` (default), ``"bh"`` or ``"none"``.
    n_resamples, seed
        Null sampling for tables too large for both exact methods.
    progress
        Called as ``progress(done, total)`` after each action of each factor
        (the command line draws its progress bar with it).

    Returns
    -------
    tuple of Confound
        Every test run, smallest p-value first.

    Raises
    ------
    ParameterError
        When the KB has no per-episode data (counts cannot show where the
        involvement came from), or for a bad *alpha*.
    """
    check_is_fitted(kb)
    episodes = kb.episodes_
    if episodes is None:
        raise ParameterError(
            "confound tests need per-episode data with scenes or participants; "
            "this KB was fitted on counts only"
        )
    if not 0.0 < alpha < 1.0:
        raise ParameterError(f"alpha must lie strictly between 0 and 1, found {alpha!r}")
    factors = [Factor(f) for f in by]
    method = Correction(correction)
    rng = np.random.default_rng(seed)
    involved = episodes.involved
    thesis_rule = kb.decision_rule is DecisionRule.THESIS
    rows: list[dict[str, Any]] = []
    total = len(factors) * len(episodes.actions)
    for done_factors, factor in enumerate(factors):
        names, codes = _group_codes(episodes, factor)
        if len(names) < 2 or (len(names) == 1 and names[0] == ""):
            continue
        n_groups = len(names)
        for i in range(len(episodes.actions)):
            if progress is not None:
                progress(done_factors * len(episodes.actions) + i, total)
            in_action = episodes.action_index == i
            g = codes[in_action]
            n_g = _group_sums(episodes.present[in_action], g, n_groups).T
            k_g = _group_sums(involved[in_action], g, n_groups).T
            # per group and criterion, only the thesis rule's label needs them
            c_g = _group_sums(episodes.flags[in_action], g, n_groups) if thesis_rule else None
            for j in np.flatnonzero((k_g.sum(axis=1) > 0) & (k_g.sum(axis=1) < n_g.sum(axis=1))):
                if (n_g[j] > 0).sum() < 2:
                    continue
                p_raw = heterogeneity_p_value(k_g[j], n_g[j], n_resamples=n_resamples, rng=rng)
                rate = np.divide(k_g[j], n_g[j], out=np.full(n_groups, -1.0), where=n_g[j] > 0)
                top = np.flatnonzero(rate == rate.max())
                k_top, n_top = int(k_g[j, top].sum()), int(n_g[j, top].sum())
                rest = np.ones(n_groups, bool)
                rest[top] = False
                rows.append(
                    {
                        "i": i,
                        "j": j,
                        "factor": factor,
                        "p_raw": p_raw,
                        "group": "+".join(names[t] for t in top),
                        "k_top": k_top,
                        "n_top": n_top,
                        "k_rest": int(k_g[j].sum()) - k_top,
                        "n_rest": int(n_g[j].sum()) - n_top,
                        "criteria_rest": None if c_g is None else c_g[rest, j].sum(axis=0),
                        "groups": int((n_g[j] > 0).sum()),
                    }
                )
    if progress is not None:
        progress(total, total)
    adjusted = adjust_p_values([r["p_raw"] for r in rows], method)
    labels_without, confidences_without = _labels_without(kb, rows)
    results = []
    for row, p_adj, label_without, confidence_without in zip(
        rows, adjusted, labels_without, confidences_without, strict=False
    ):
        i, j = row["i"], row["j"]
        results.append(
            Confound(
                action=episodes.actions[i],
                object=episodes.objects[j],
                by=row["factor"],
                p_value=float(p_adj),
                p_raw=float(row["p_raw"]),
                flagged=bool(p_adj < alpha),
                group=row["group"],
                group_involved=row["k_top"],
                group_episodes=row["n_top"],
                rest_involved=row["k_rest"],
                rest_episodes=row["n_rest"],
                groups=row["groups"],
                label=LABELS[int(kb.labels_[i, j])],
                label_without=LABELS[int(label_without)],
                confidence_without=float(confidence_without),
            )
        )
    results.sort(key=lambda c: (c.p_value, c.p_raw, c.action, c.object, c.by.value))
    return tuple(results)


def _group_sums(values: NDArray[Any], groups: NDArray[np.intp], n_groups: int) -> NDArray[np.int64]:
    """Sums of the rows of *values* per group: ``(n_groups, *values.shape[1:])``."""
    out = np.zeros((n_groups, *values.shape[1:]), np.int64)
    if len(groups) == 0:
        return out
    order = np.argsort(groups, kind="stable")
    ordered = groups[order]
    starts = np.flatnonzero(np.r_[True, ordered[1:] != ordered[:-1]])
    out[ordered[starts]] = np.add.reduceat(values[order].astype(np.int64), starts, axis=0)
    return out


def _labels_without(
    kb: KnowledgeBase, rows: Sequence[dict[str, Any]]
) -> tuple[NDArray[np.int8], NDArray[np.float64]]:
    """Each tested pair's label code and confidence from the episodes outside
    its top group only (all pairs at once)."""
    if not rows:
        return np.zeros(0, np.int8), np.zeros(0)
    pair = np.array([(r["i"], r["j"]) for r in rows], np.intp)
    n = np.array([r["n_rest"] for r in rows], np.int64)
    k_any = np.array([r["k_rest"] for r in rows], np.int64)
    i, j = pair[:, 0], pair[:, 1]
    # The KB's own decision path, on the counts outside the top group.
    decision = decide(
        k_any,
        n,
        np.array(
            [(0, 0, 0) if r["criteria_rest"] is None else r["criteria_rest"] for r in rows],
            np.int64,
        ).reshape(len(rows), 3),
        (kb.prior_alpha_[i, j], kb.prior_beta_[i, j]),
        kb.decision_rule,
        kb.thresholds,
        criterion_prior=(
            kb.prior_alpha_[i, j] - kb.pseudo_alpha_[i, j],
            kb.prior_beta_[i, j] - kb.pseudo_beta_[i, j],
        ),
        episodes_needed=False,
    )
    return decision.labels, np.asarray(decision.confidence, np.float64)


def _one_group_p_values(group_size: int, other_sizes: Sequence[int]) -> NDArray[np.float64]:
    """p-value of the table (k, 0, ..., 0) for k = 0..group_size."""
    n = np.array([group_size, *other_sizes], np.int64)
    p = [1.0]
    for k in range(1, group_size + 1):
        table = np.zeros(len(n), np.int64)
        table[0] = k
        p.append(heterogeneity_p_value(table, n))
    return np.array(p)


def min_detectable(
    group_sizes: Sequence[int], *, alpha: float = 0.05, tests: int = 1
) -> int | None:
    """Fewest involvements, all in the first group, that a Bonferroni/Holm-level
    test (``alpha / tests``) flags; ``None`` when no count can.

    Examples
    --------
    >>> min_detectable([10, 10, 10], alpha=0.05, tests=1)
    4
    """
    p = _one_group_p_values(int(group_sizes[0]), [int(s) for s in group_sizes[1:]])
    hits = np.flatnonzero(p < alpha / max(tests, 1))
    return int(hits[0]) if hits.size else None


def power(rate: float, group_sizes: Sequence[int], *, alpha: float = 0.05, tests: int = 1) -> float:
    """Probability of flagging an artifact that involves the object at *rate*
    in the first group and never in the others.

    The involved count of the first group is ``Binomial(n_1, rate)``; the
    test rejects at the level ``alpha / tests`` (the strictest step of Holm).

    Examples
    --------
    >>> round(power(0.9, [10, 10, 10], alpha=0.05, tests=20), 3)
    0.998
    """
    if not 0.0 <= rate <= 1.0:
        raise ParameterError(f"rate must lie in [0, 1], found {rate!r}")
    size = int(group_sizes[0])
    p = _one_group_p_values(size, [int(s) for s in group_sizes[1:]])
    pmf = stats.binom.pmf(np.arange(size + 1), size, rate)
    return float(pmf[p < alpha / max(tests, 1)].sum())


@dataclass(frozen=True)
class DetectionLimit:
    """What a corrected test can detect in a design with ``groups`` groups of
    ``group_size`` episodes each (per action): the fewest involvements, all
    in one group, that reach significance, and the power against an
    artifact involving the object at each rate in one group only."""

    by: Factor
    groups: int
    group_size: int
    tests: int
    alpha: float
    min_detectable: int | None
    power: tuple[tuple[float, float], ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "by": self.by.value,
            "groups": self.groups,
            "group_size": self.group_size,
            "tests": self.tests,
            "alpha": self.alpha,
            "min_detectable": self.min_detectable,
            "power": [{"rate": r, "power": p} for r, p in self.power],
        }


def detection_limit(
    episodes: EpisodeSet,
    *,
    by: Factor | str = Factor.SCENE,
    tests: int = 1,
    alpha: float = 0.05,
    rates: Sequence[float] = (0.3, 0.5, 0.7, 0.9),
) -> DetectionLimit | None:
    """The detection limit of the design of *episodes* for one factor.

    The design is summarised by the median number of groups per action and
    the median episodes per group and action; ``None`` when the factor has
    fewer than two groups.
    """
    factor = Factor(by)
    names, codes = _group_codes(episodes, factor)
    if len(names) < 2:
        return None
    sizes = []
    group_counts = []
    for i in range(len(episodes.actions)):
        per_group = np.bincount(codes[episodes.action_index == i], minlength=len(names))
        used = per_group[per_group > 0]
        if used.size:
            sizes.extend(used.tolist())
            group_counts.append(used.size)
    n_groups = int(np.median(group_counts))
    size = int(np.median(sizes))
    if n_groups < 2:
        return None
    design = [size] * n_groups
    return DetectionLimit(
        by=factor,
        groups=n_groups,
        group_size=size,
        tests=tests,
        alpha=alpha,
        min_detectable=min_detectable(design, alpha=alpha, tests=tests),
        power=tuple((float(r), power(r, design, alpha=alpha, tests=tests)) for r in rates),
    )
