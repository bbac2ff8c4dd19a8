r"""Which action for these objects: the one scorer of the posterior over actions.

Every consumer of the action posterior (``KnowledgeBase.actions_for``,
cross-validation, ``semkg evaluate``, the HTTP ``/actions`` endpoint) goes
through :class:`ActionScorer`, so what is measured is what users get.

The posterior
-------------
For observed objects ``O`` (each either merely *involved*, or with its
involvement type ``t``, see :mod:`semkg.involvement_types`):

.. math::

    \log P(a \mid O) = \frac{1}{T} \Big[\log P(a) + \sum_{o \in O} \log \ell(a, o)
        + [\text{closed}] \Big(\sum_{o \notin O} \log (1 - p_{ao}) + \text{size term}\Big)\Big]
        + \text{const}

with ``l(a, o) = p_ao`` for a name and ``P(t | a, o)`` for a type, and in
the closed world a *size* term (below). Here
``p_ao`` is the probability that ``o`` is involved in an episode of ``a``
*whatever the scene held*: the share of ``a``'s episodes in which ``o``
was present, ``(n_ao + 1/2) / (N_a + 1)``, times the involvement rate's
posterior mean given presence. A query names what was involved, not what
stood around, so an object rarely found where ``a`` is done is weak
evidence for ``a`` even if it is always used when there. Closed world
treats every other object the KB knows as not involved (absent, or present
and untouched); its sum is precomputed per action, so a query touches only
the given objects. ``P(a)`` is the share of episodes of each action
(``"episodes"``) or equal over the actions with episodes (``"uniform"``).

Independent objects cannot say "exactly one receptacle": putting down always
involves the object and one of many receptacles, yet the product of
``1 - p`` over the receptacles leaves a fair chance of none. The closed
world knows how many objects ``m`` were involved, so its likelihood is the
independent model *conditioned on* ``m``, times the share of episodes of
``a`` that involved ``m`` objects:

.. math::

    P(O \mid a) = P_{\text{indep}}(O \mid a)\,
        \frac{\hat P(m \mid a)}{P_{\text{indep}}(m \mid a)},
    \qquad \hat P(m \mid a) = \frac{c_{am} + s\,P_{\text{indep}}(m \mid a)}{N_a + s}

with ``P_indep(m | a)`` the Poisson-binomial distribution of the number of
involved objects under independence, ``c_am`` the episodes of ``a`` with
``m`` involved objects and ``s`` = :data:`SIZE_SMOOTHING`
(:class:`SizeModel`; without per-episode data there is no such term).

Calibration
-----------
A product of per-object likelihoods treats correlated evidence as
independent, so its probabilities are too sharp or too flat. The log
posterior is divided by a temperature ``T`` (one per query kind: names or
types, open or closed world), which leaves the ranking unchanged and only
calibrates the probabilities. ``T`` is chosen when the KB is fitted, by
minimising the held-out log loss of the true action in a grouped K-fold
cross-validation *on the training episodes only*
(:func:`fit_temperatures`), within [0.25, 20]: separable training data
would otherwise drive ``T`` to 0 and the probabilities to exactly 0 and 1.
Without per-episode data ``T = 1``.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray
from scipy import special

from semkg.episodes import EpisodeSet
from semkg.involvement_types import (
    TypeModel,
    _fit_type_factors,
    _TypeTable,
    sum_types,
    type_probabilities,
)

__all__ = [
    "ACTION_PRIORS",
    "SIZE_SMOOTHING",
    "ActionScorer",
    "DenseColumns",
    "InvolvementColumns",
    "Observations",
    "SizeModel",
    "Temperatures",
    "action_log_prior",
    "fit_size_model",
    "fit_temperatures",
    "index_ranges",
    "involvement_probability",
    "involvement_tables",
    "normalise_log_scores",
    "poisson_binomial_log",
    "type_cells",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: The priors over actions :meth:`KnowledgeBase.actions_for` can start from.
ACTION_PRIORS: tuple[str, ...] = ("episodes", "uniform")

#: Pseudo-episodes with which the observed number of involved objects per
#: action is smoothed towards the independent model's (see :class:`SizeModel`).
SIZE_SMOOTHING = 1.0

#: Number of folds of the calibration cross-validation.
CALIBRATION_FOLDS = 5

_LOG_TEMPERATURE_BOUNDS = (np.log(0.25), np.log(20.0))


@dataclass(frozen=True)
class Temperatures:
    """The temperatures ``T`` of the four query kinds.

    ``source`` says how they were chosen: ``"cross-validation"`` or
    ``"none"`` (no per-episode data: all 1).
    """

    names_open: float = 1.0
    names_closed: float = 1.0
    types_open: float = 1.0
    types_closed: float = 1.0
    source: str = "none"

    def of(self, *, typed: bool, closed_world: bool) -> float:
        """The temperature of one query kind."""
        if typed:
            return self.types_closed if closed_world else self.types_open
        return self.names_closed if closed_world else self.names_open

    def to_dict(self) -> dict[str, float | str]:
        return {
            "names_open": self.names_open,
            "names_closed": self.names_closed,
            "types_open": self.types_open,
            "types_closed": self.types_closed,
            "source": self.source,
        }


@dataclass(frozen=True)
class Observations:
    """A batch of observations as flat index arrays.

    Entry ``m`` says that in observation ``row[m]`` object ``obj[m]`` was
    involved, with type ``kind[m]`` (1-7) or ``-1`` for "involved, type not
    given". ``typed[r]`` is True when observation ``r`` gives any type.
    """

    count: int
    row: IntArray
    obj: IntArray
    kind: IntArray

    @property
    def typed(self) -> NDArray[np.bool_]:
        out = np.zeros(self.count, bool)
        out[self.row[self.kind >= 0]] = True
        return out

    @cached_property
    def summing(self) -> Any:
        """The ``(count, entries)`` 0/1 sparse matrix summing each observation's
        entries (in entry order; made once, every query kind sums with it)."""
        from scipy import sparse  # on first use: keeps it off the import path

        entries = self.row.size
        if entries == 0 or bool(np.all(self.row[1:] >= self.row[:-1])):
            # Rows in order: the compressed rows directly, the same matrix.
            indptr = np.zeros(self.count + 1, np.intp)
            np.cumsum(np.bincount(self.row, minlength=self.count), out=indptr[1:])
            return sparse.csr_matrix(
                (np.ones(entries), np.arange(entries), indptr), shape=(self.count, entries)
            )
        return sparse.csr_matrix(
            (np.ones(entries), (self.row, np.arange(entries))), shape=(self.count, entries)
        )

    @classmethod
    def from_episodes(cls, episodes: EpisodeSet, *, with_types: bool) -> Observations:
        """The involved objects of every episode (with their types if asked)."""
        row, obj = np.nonzero(episodes.involved)
        flags = episodes.flags[row, obj].astype(np.intp)
        kind = flags[:, 0] * 4 + flags[:, 1] * 2 + flags[:, 2] if with_types else -np.ones_like(row)
        return cls(len(episodes), row.astype(np.intp), obj.astype(np.intp), kind.astype(np.intp))


def involvement_tables(
    rate: FloatArray,
    episodes: NDArray[np.integer],
    involved: NDArray[np.integer],
    per_action: NDArray[np.integer],
    type_counts: NDArray[np.integer] | None,
    type_model: TypeModel | None,
    criteria: NDArray[np.integer] | None = None,
) -> tuple[FloatArray, FloatArray]:
    """``(A, O)`` involvement and ``(A, O, 8)`` type probabilities per episode of each action.

    Parameters
    ----------
    rate
        ``(A, O)`` posterior mean of the involvement rate given presence.
    episodes, involved
        ``(A, O)`` counts ``n`` and ``k``.
    per_action
        ``(A,)`` episodes of each action ``N_a``.
    type_counts, type_model, criteria
        As :func:`semkg.involvement_types.type_probabilities` takes them.
    """
    marginal = involvement_probability(rate, episodes, per_action)
    return marginal, type_probabilities(marginal, involved, type_counts, type_model, criteria)


def involvement_probability(
    rate: FloatArray, episodes: NDArray[np.integer], per_action: NDArray[np.integer]
) -> FloatArray:
    """``(A, O)`` probability that an episode of each action involves each object:
    the share of the action's episodes with the object present,
    ``(n + 1/2) / (N_a + 1)``, times the involvement *rate* given presence."""
    presence = (np.asarray(episodes, np.float64) + 0.5) / (
        np.asarray(per_action, np.float64)[:, None] + 1.0
    )
    return np.asarray(np.minimum(presence, 1.0) * rate, np.float64)


def action_log_prior(per_action: NDArray[np.integer] | FloatArray, kind: str) -> FloatArray:
    """``(A,)`` log prior over actions: ``-inf`` for actions with no episode.

    Examples
    --------
    >>> action_log_prior(np.array([3, 1, 0]), "episodes").round(3).tolist()
    [-0.288, -1.386, -inf]
    """
    weights = np.asarray(per_action, np.float64)
    if kind == "uniform":
        weights = (weights > 0).astype(np.float64)
    total = weights.sum()
    with np.errstate(divide="ignore"):
        return np.asarray(np.log(weights / total) if total > 0 else np.log(weights), np.float64)


def poisson_binomial_log(probability: FloatArray, upto: int) -> FloatArray:
    """``(A, upto + 1)`` log probability that exactly ``m`` objects are involved,
    each independently with its ``(A, O)`` *probability*.

    The recursion over objects runs on the probabilities themselves (sums
    and products of positive numbers: no cancellation, three cheap steps an
    object); where a probability would come near the bottom of the floating
    point range, it runs on their logarithms instead.
    """
    n_actions = probability.shape[0]
    # One contiguous row of the actions per object, and the distribution
    # stored count by count: every step of the loop (once per object) runs
    # over contiguous memory (the same products and sums as action by action).
    p = np.ascontiguousarray(probability.T)
    q = np.ascontiguousarray((1.0 - probability).T)
    dist = np.zeros((upto + 1, n_actions))
    dist[0] = 1.0
    step = np.empty((upto, n_actions))
    fewer, more = dist[:-1], dist[1:]
    for j in range(probability.shape[1]):
        np.multiply(fewer, p[j], out=step)
        dist *= q[j]
        more += step
    if dist.min(initial=1.0) > _SMALLEST_LINEAR:
        return np.asarray(np.log(np.ascontiguousarray(dist.T)), np.float64)
    return _poisson_binomial_log_space(probability, upto)


# Below this a probability of the linear recursion may have lost digits to
# the floating point range (or underflowed to 0): the log-space one decides.
_SMALLEST_LINEAR = 1e-250


def _poisson_binomial_log_space(probability: FloatArray, upto: int) -> FloatArray:
    """:func:`poisson_binomial_log` by the recursion on log probabilities."""
    n_actions = probability.shape[0]
    log_dist = np.full((n_actions, upto + 1), -np.inf)
    log_dist[:, 0] = 0.0
    with np.errstate(divide="ignore"):
        log_p = np.ascontiguousarray(np.log(probability).T)[:, :, None]
        log_q = np.ascontiguousarray(np.log1p(-probability).T)[:, :, None]
    stay = np.empty_like(log_dist)
    step = np.full_like(log_dist, -np.inf)  # no way to reach m = 0 by a step
    for j in range(probability.shape[1]):
        np.add(log_dist, log_q[j], out=stay)
        np.add(log_dist[:, :-1], log_p[j], out=step[:, 1:])
        np.logaddexp(stay, step, out=log_dist)
    return log_dist


@dataclass(frozen=True, eq=False)
class SizeModel:
    """The closed world's correction for the number of involved objects.

    Attributes
    ----------
    correction
        ``(A, M + 1)`` ``log P^(m | a) - log P_indep(m | a)`` for ``m = 0..M``.
    beyond
        ``(A,)`` the same for any ``m`` no episode of the action showed:
        ``log(s / (N_a + s))``.
    """

    correction: FloatArray
    beyond: FloatArray

    def of(self, sizes: IntArray) -> FloatArray:
        """``(N, A)`` correction for observations with *sizes* involved objects."""
        upto = self.correction.shape[1] - 1
        # One row per size, the sizes beyond in the last: a single gather.
        return np.asarray(self._by_size[np.where(sizes <= upto, sizes, upto + 1)], np.float64)

    @cached_property
    def _by_size(self) -> FloatArray:
        """``(M + 2, A)`` the correction of each size ``0..M``, then ``beyond``."""
        return np.ascontiguousarray(np.vstack([self.correction.T, self.beyond[None, :]]))


def fit_size_model(
    involvement: FloatArray,
    size_counts: NDArray[np.integer],
    smoothing: float = SIZE_SMOOTHING,
    *,
    log_independent: FloatArray | None = None,
) -> SizeModel:
    """The :class:`SizeModel` of ``(A, M + 1)`` episode counts by involved objects.

    *log_independent* is ``poisson_binomial_log(involvement, M)``, when already made.
    """
    counts = np.asarray(size_counts, np.float64)
    upto = counts.shape[1] - 1
    if log_independent is None:
        log_independent = poisson_binomial_log(involvement, upto)
    episodes = counts.sum(axis=1, keepdims=True)
    with np.errstate(divide="ignore"):
        smoothed = np.logaddexp(np.log(counts), np.log(smoothing) + log_independent) - np.log(
            episodes + smoothing
        )
    # Where seen counts are 0 the correction is exactly log(s / (N + s)), as beyond.
    beyond = np.log(smoothing) - np.log(episodes[:, 0] + smoothing)
    correction = np.where(counts > 0, smoothed - log_independent, beyond[:, None])
    return SizeModel(np.asarray(correction, np.float64), np.asarray(beyond, np.float64))


class DenseColumns:
    """The log involvement tables of every pair, as ``(A, O)`` arrays.

    Parameters
    ----------
    involvement
        ``(A, O)`` predictive involvement probability ``p``.
    type_probability
        ``(A, O, 8)`` predictive type probabilities (type 0 = ``1 - p``), or a
        function computing them on the first typed query.
    """

    def __init__(
        self,
        involvement: FloatArray,
        type_probability: FloatArray | Callable[[], FloatArray],
    ) -> None:
        with np.errstate(divide="ignore"):
            self.log_involved_table = np.log(involvement)
            self.log_not_involved_table = np.log1p(-involvement)
        self._type_probability = type_probability
        self._log_type: FloatArray | None = None
        self._by_object: tuple[FloatArray, FloatArray] | None = None
        # The log type rows last computed, and of which columns.
        self._asked: tuple[IntArray, FloatArray] | None = None
        self.n_actions = int(involvement.shape[0])
        self.total_not_involved = self.log_not_involved_table.sum(axis=1)

    @property
    def log_type_table(self) -> FloatArray:
        """``(A, O, 8)`` log type probabilities, computed on the first typed query
        (eight numbers per pair: large KBs asked by names never pay for them)."""
        if self._log_type is None:
            table = self._type_probability
            table = table() if callable(table) else table
            with np.errstate(divide="ignore"):
                self._log_type = np.log(table)
        return self._log_type

    def entry_terms(self, obj: IntArray, kind: IntArray, *, closed_world: bool) -> FloatArray:
        """``(len(obj), A)`` the scorer's term of each entry: ``log p`` (type
        ``-1``) or the log probability of its type, less ``log (1 - p)`` in
        the closed world; the numbers of :meth:`log_involved` and its kin,
        gathered as rows of the transposed tables (contiguous reads)."""
        # The closed world's tables have log (1 - p) subtracted once, not per
        # entry (the same numbers: the same subtraction of the same terms).
        if self._by_object is None:
            involved = np.ascontiguousarray(self.log_involved_table.T)
            not_involved = np.ascontiguousarray(self.log_not_involved_table.T)
            self._by_object = (involved, involved - not_involved)
        involved = self._by_object[1 if closed_world else 0]
        typed = kind >= 0
        if not typed.any():
            return np.asarray(involved[obj], np.float64)
        # Each distinct type asked once (a batch asks few of the eight per pair).
        wanted, where = np.unique(obj[typed] * 8 + kind[typed], return_inverse=True)
        rows = self._type_rows(wanted)
        if closed_world:
            rows = rows - self.log_not_involved_table[:, wanted // 8].T
        if typed.all():
            return np.asarray(rows[where.ravel()], np.float64)
        terms = involved[obj]
        terms[typed] = rows[where.ravel()]
        return np.asarray(terms, np.float64)

    def _type_rows(self, wanted: IntArray) -> FloatArray:
        """``(len(wanted), A)`` log type probabilities of the columns *wanted*
        (``8 object + type``): of the log table once made, else of the type
        probabilities, only those columns computed where a fitted type model
        can (the same numbers: every step is elementwise)."""
        asked = self._asked
        if asked is not None and np.array_equal(asked[0], wanted):
            return asked[1]  # the other world's query of the same batch
        if self._log_type is not None:
            rows = np.ascontiguousarray(self._log_type.reshape(self.n_actions, -1)[:, wanted].T)
        else:
            source = self._type_probability
            if isinstance(source, _TypeTable):
                columns = source.columns(wanted)
            else:
                if callable(source):
                    source = self._type_probability = source()  # made once, kept
                columns = source.reshape(self.n_actions, -1)[:, wanted]
            with np.errstate(divide="ignore"):
                rows = np.ascontiguousarray(np.log(columns).T)
        self._asked = (wanted, rows)
        return rows

    def log_involved(self, obj: IntArray) -> FloatArray:
        """``(A, len(obj))`` ``log p`` of the given objects."""
        return self.log_involved_table[:, obj]

    def log_not_involved(self, obj: IntArray) -> FloatArray:
        """``(A, len(obj))`` ``log (1 - p)`` of the given objects."""
        return self.log_not_involved_table[:, obj]

    def log_type(self, obj: IntArray, kind: IntArray) -> FloatArray:
        """``(A, len(obj))`` log probability of each given object's type."""
        flat = self.log_type_table.reshape(self.n_actions, -1)
        return flat[:, obj * 8 + kind]


class InvolvementColumns(Protocol):
    """What the scorer reads of a KB: log involvement terms of the given objects
    (:class:`DenseColumns`, or a sparse KB's columns computed on demand)."""

    n_actions: int
    total_not_involved: FloatArray

    def log_involved(self, obj: IntArray) -> FloatArray: ...

    def log_not_involved(self, obj: IntArray) -> FloatArray: ...

    def log_type(self, obj: IntArray, kind: IntArray) -> FloatArray: ...


class ActionScorer:
    """Log tables of one fitted KB, ready to score observations.

    Parameters
    ----------
    involvement
        ``(A, O)`` predictive involvement probability ``p``, or the
        :class:`InvolvementColumns` of a sparse KB.
    type_probability
        ``(A, O, 8)`` predictive type probabilities (type 0 = ``1 - p``), or a
        function computing them; ignored when *involvement* is columns.
    log_prior
        ``(A,)`` log prior over actions.
    temperatures
        The temperature of each query kind.
    sizes
        The closed world's size correction; ``None`` without per-episode data.
    """

    def __init__(
        self,
        involvement: FloatArray | InvolvementColumns,
        type_probability: FloatArray | Callable[[], FloatArray] | None,
        log_prior: FloatArray,
        temperatures: Temperatures,
        sizes: SizeModel | None = None,
    ) -> None:
        if isinstance(involvement, np.ndarray):
            if type_probability is None:
                raise ValueError("dense involvement needs its type probabilities")
            involvement = DenseColumns(involvement, type_probability)
        self.columns: InvolvementColumns = involvement
        self.log_prior = log_prior
        self.temperatures = temperatures
        self.sizes = sizes

    def log_likelihood(self, batch: Observations, *, closed_world: bool) -> FloatArray:
        """``(N, A)`` log-likelihood of every observation (untempered)."""
        columns = self.columns
        # One (entries, A) table of each entry's log term, then a sparse sum per row.
        if isinstance(columns, DenseColumns):
            by_entry = columns.entry_terms(batch.obj, batch.kind, closed_world=closed_world)
        else:
            typed = batch.kind >= 0
            terms = columns.log_involved(batch.obj)
            if typed.any():
                terms = np.where(
                    typed[None, :], columns.log_type(batch.obj, np.maximum(batch.kind, 0)), terms
                )
            if closed_world:
                terms = terms - columns.log_not_involved(batch.obj)
            by_entry = np.ascontiguousarray(terms.T)
        n_actions = columns.n_actions
        loglik = np.asarray(batch.summing @ by_entry, np.float64).reshape(batch.count, n_actions)
        if closed_world:
            # In place: the same sums as loglik + ..., without a new table each.
            loglik += columns.total_not_involved[None, :]
            if self.sizes is not None:
                sizes = np.bincount(batch.row, minlength=batch.count).astype(np.intp)
                loglik += self.sizes.of(sizes)
        return loglik

    def log_score(self, batch: Observations, *, closed_world: bool) -> FloatArray:
        """``(N, A)`` tempered, unnormalised log posterior: ``(log P(a) + log-likelihood) / T``."""
        loglik = self.log_likelihood(batch, closed_world=closed_world)
        temperature = np.where(
            batch.typed,
            self.temperatures.of(typed=True, closed_world=closed_world),
            self.temperatures.of(typed=False, closed_world=closed_world),
        )
        return np.asarray((self.log_prior[None, :] + loglik) / temperature[:, None])

    def log_posterior(self, batch: Observations, *, closed_world: bool) -> FloatArray:
        """``(N, A)`` normalised log posterior over actions."""
        return normalise_log_scores(self.log_score(batch, closed_world=closed_world))


def normalise_log_scores(log_score: FloatArray) -> FloatArray:
    """Rows of log scores as log probabilities (``-inf`` stays ``-inf``)."""
    with np.errstate(invalid="ignore"):
        return np.asarray(log_score - special.logsumexp(log_score, axis=1, keepdims=True))


#: The group columns calibration tries, in order (the episode id is the last resort).
CALIBRATION_KEYS: tuple[str, ...] = ("participant", "scene", "episode")


def group_fold(label: str) -> int:
    """The calibration fold of one group label: a fixed hash of its UTF-8 text.

    A function of the label alone, so any part of the episodes (one file,
    one worker's partition) assigns its groups the folds a fit on all of
    them would.

    Examples
    --------
    >>> group_fold("P01") == group_fold("P01")
    True
    """
    return zlib.crc32(label.encode("utf-8", "surrogatepass")) % CALIBRATION_FOLDS


def _label_folds(labels: Sequence[str]) -> NDArray[np.intp]:
    """:func:`group_fold` of every label (hashed once per distinct label)."""
    if not len(labels):
        return np.zeros(0, np.intp)
    names, codes = np.unique(np.asarray(labels, dtype=object).astype(str), return_inverse=True)
    deal = np.fromiter((group_fold(str(n)) for n in names), np.intp, len(names))
    return deal[codes.ravel()]


def _key_labels(episodes: EpisodeSet, key: str) -> Sequence[str]:
    return {
        "participant": episodes.participants,
        "scene": episodes.scenes,
        "episode": episodes.episode_ids,
    }[key]


def choose_calibration_key(participants: Iterable[str], scenes: Iterable[str]) -> str:
    """The column calibration groups episodes by.

    Parameters
    ----------
    participants, scenes
        The distinct participant and scene labels of all episodes (``""``
        for unknown).

    Returns
    -------
    str
        ``"participant"`` when at least two participants are named and
        their groups fall into two folds or more; else ``"scene"`` on the
        same terms; else ``"episode"`` (each episode its own group).
    """
    for key, labels in (("participant", set(participants)), ("scene", set(scenes))):
        named = {label for label in labels if label}
        if len(named) >= 2 and len({group_fold(label) for label in labels}) >= 2:
            return key
    return "episode"


def calibration_groups(episodes: EpisodeSet, key: str | None = None) -> NDArray[np.intp]:
    """The calibration fold (0 to :data:`CALIBRATION_FOLDS` - 1) of every episode.

    Episodes are grouped by *key* (default: :func:`choose_calibration_key`
    of these episodes) and every group goes to the fold :func:`group_fold`
    of its label: the same episodes give the same folds in any order and
    in any partition.
    """
    if key is None:
        key = choose_calibration_key(set(episodes.participants), set(episodes.scenes))
    return _label_folds(_key_labels(episodes, key))


@dataclass(frozen=True, eq=False)
class FoldStatistics:
    """What the calibration folds need of a set of episodes, per fold.

    Sums over episodes, so the statistics of partitions add up to those of
    all episodes (:meth:`__add__`). Fold ``f`` of the calibration is fitted
    on the total minus fold ``f``.

    Attributes
    ----------
    type_counts
        ``(F, A, O, 8)`` episodes per pair and involvement type
        (:meth:`EpisodeSet.type_counts`) of each fold.
    size_counts
        ``(F, A, M + 1)`` episodes per action by number of involved objects.
    per_action
        ``(F, A)`` episodes per action.
    """

    type_counts: NDArray[np.int64]
    size_counts: NDArray[np.int64]
    per_action: NDArray[np.int64]

    @classmethod
    def of(
        cls,
        episodes: EpisodeSet,
        fold: NDArray[np.intp],
    ) -> FoldStatistics:
        """The statistics of *episodes* split by *fold* (one fold id per episode)."""
        n_actions, n_objects = len(episodes.actions), len(episodes.objects)
        sizes = episodes.involved.sum(axis=1)
        upto = int(sizes.max()) if len(episodes) else 0
        size = CALIBRATION_FOLDS * n_actions * n_objects * 8
        # Counted a block of episodes at a time: the cells of all episodes
        # (one number per present object) are never held at once.
        types = np.zeros(size, np.int64)
        for *_, block in _cell_blocks(episodes, fold):
            np.add.at(types, block, 1)
        by_action = fold * n_actions + episodes.action_index
        size_cells = by_action * (upto + 1) + sizes
        size_counts = np.bincount(
            size_cells, minlength=CALIBRATION_FOLDS * n_actions * (upto + 1)
        ).astype(np.int64, copy=False)
        per_action = np.bincount(by_action, minlength=CALIBRATION_FOLDS * n_actions)
        return cls(
            types.reshape(CALIBRATION_FOLDS, n_actions, n_objects, 8),
            size_counts.reshape(CALIBRATION_FOLDS, n_actions, upto + 1),
            per_action.astype(np.int64).reshape(CALIBRATION_FOLDS, n_actions),
        )

    def without(
        self,
        episodes: EpisodeSet,
        fold: NDArray[np.intp],
        *,
        sizes: NDArray[np.intp] | None = None,
    ) -> FoldStatistics:
        """These statistics without those of *episodes*, a subset of them split by *fold*.

        The same numbers as ``self - FoldStatistics.of(episodes, fold)``,
        made by subtracting the cells the episodes touch from a copy (a
        cross-validation fold holds out few episodes of many). *sizes* are
        the episodes' numbers of involved objects, when already known.
        """
        n_actions = len(episodes.actions)
        actions = episodes.action_index.astype(np.intp)
        types = self.type_counts.copy()
        np.subtract.at(types.reshape(-1), type_cells(episodes, fold)[0], 1)
        width = self.size_counts.shape[2]
        if sizes is None:
            sizes = episodes.involved.sum(axis=1).astype(np.intp)
        if sizes.size and int(sizes.max()) >= width:
            raise ValueError("the episodes to leave out are not part of these statistics")
        by_action = fold * n_actions + actions
        size_counts = self.size_counts.copy()
        np.subtract.at(size_counts.reshape(-1), by_action * width + sizes, 1)
        per_action = self.per_action.copy()
        np.subtract.at(per_action.reshape(-1), by_action, 1)
        seen = np.flatnonzero(size_counts.sum(axis=(0, 1)))
        width = int(seen[-1]) + 1 if seen.size else 1
        return FoldStatistics(types, np.ascontiguousarray(size_counts[:, :, :width]), per_action)

    def __add__(self, other: FoldStatistics) -> FoldStatistics:
        """The statistics of both sets of episodes (on the same names)."""
        width = max(self.size_counts.shape[2], other.size_counts.shape[2])
        return FoldStatistics(
            self.type_counts + other.type_counts,
            _widen(self.size_counts, width) + _widen(other.size_counts, width),
            self.per_action + other.per_action,
        )

    def __sub__(self, other: FoldStatistics) -> FoldStatistics:
        """The statistics of these episodes without *other*, a subset of them.

        The size axis is cut to the largest size left, as
        :meth:`EpisodeSet.size_counts` of the remaining episodes has it.
        """
        sizes = self.size_counts - _widen(other.size_counts, self.size_counts.shape[2])
        seen = np.flatnonzero(sizes.sum(axis=(0, 1)))
        width = int(seen[-1]) + 1 if seen.size else 1
        return FoldStatistics(
            self.type_counts - other.type_counts,
            np.ascontiguousarray(sizes[:, :, :width]),
            self.per_action - other.per_action,
        )

    @property
    def folds(self) -> tuple[int, ...]:
        """The folds holding at least one episode."""
        return tuple(int(f) for f in np.flatnonzero(self.per_action.sum(axis=1)))

    def total_types(self) -> NDArray[np.int64]:
        """``(A, O, 8)`` type counts of all episodes (summed once, read-only)."""
        return self._total_types

    @cached_property
    def _total_types(self) -> NDArray[np.int64]:
        # A fold's KB and its calibration folds each read the total.
        total = np.asarray(self.type_counts.sum(axis=0), np.int64)
        total.flags.writeable = False
        return total

    def total_sizes(self) -> NDArray[np.int64]:
        """``(A, M + 1)`` size counts of all episodes."""
        return np.asarray(self.size_counts.sum(axis=0), np.int64)

    def total_per_action(self) -> NDArray[np.int64]:
        """``(A,)`` episodes per action of all episodes."""
        return np.asarray(self.per_action.sum(axis=0), np.int64)


#: Objects (present or not) of the episodes :func:`type_cells` handles at a time.
_CELL_BLOCK = 1 << 18


def type_cells(
    episodes: EpisodeSet, fold: NDArray[np.intp]
) -> tuple[NDArray[np.int64], NDArray[np.intp]]:
    """The flat ``(F, A, O, 8)`` cell of every present object of every episode
    (its fold, action, object and involvement type ``4 in_hand + 2 moved +
    state_changed``), episode by episode, and where each episode's cells
    start (one more entry: the end)."""
    starts = np.zeros(len(episodes) + 1, np.intp)
    np.cumsum(episodes.present.sum(axis=1), out=starts[1:])
    cell = np.empty(int(starts[-1]), np.int64)
    for begin, end, block in _cell_blocks(episodes, fold):
        cell[starts[begin] : starts[end]] = block
    return cell, starts


def _cell_blocks(
    episodes: EpisodeSet, fold: NDArray[np.intp]
) -> Iterator[tuple[int, int, NDArray[np.int64]]]:
    """:func:`type_cells` a block of episodes at a time (``begin`` to ``end - 1``,
    about :data:`_CELL_BLOCK` objects): the temporaries stay small and are
    reused, instead of several arrays of one number per cell (millions on
    EPIC-KITCHENS)."""
    n_actions, n_objects = len(episodes.actions), len(episodes.objects)
    flags = np.ascontiguousarray(episodes.flags).view(np.uint8).reshape(-1, 3)
    present = episodes.present
    width = n_objects * 8
    # Each episode's part of the cell: its fold and action, less its own
    # position's (the objects' positions episode * O + object are added below).
    base = (np.asarray(fold, np.int64) * n_actions + episodes.action_index) * width
    base -= np.arange(len(episodes), dtype=np.int64) * width
    block = max(1, _CELL_BLOCK // max(n_objects, 1))
    for begin in range(0, len(episodes), block):
        end = min(begin + block, len(episodes))
        part = present[begin:end]
        # The present objects' positions within the block, then their cells in
        # place (whole numbers: any order of the sums gives the same cells).
        cell = np.flatnonzero(part).astype(np.int64, copy=False)
        # take() gathers the three-byte rows several times faster than indexing.
        mine = np.take(flags[begin * n_objects : end * n_objects], cell, axis=0)
        cell <<= 3
        cell += np.repeat(base[begin:end] + begin * width, part.sum(axis=1))
        code = mine[:, 0] << 2
        code |= mine[:, 1] << 1
        code |= mine[:, 2]
        cell += code
        yield begin, end, cell


def _widen(sizes: NDArray[np.int64], width: int) -> NDArray[np.int64]:
    """*sizes* with zero columns appended up to *width* on its last axis."""
    missing = width - sizes.shape[-1]
    if missing <= 0:
        return sizes
    pad = [(0, 0)] * (sizes.ndim - 1) + [(0, missing)]
    return np.pad(sizes, pad)


#: Fits a fold's per-pair prior ``(alpha0, beta0)`` from its ``(k, n)`` counts.
FoldPrior = Callable[[NDArray[np.int64], NDArray[np.int64]], tuple[FloatArray, FloatArray]]


def fold_scorers(
    stats: FoldStatistics,
    fold_prior: FoldPrior | Mapping[int, FoldPrior],
    action_prior: str,
    *,
    folds: Iterable[int] | None = None,
    type_start: float | None = None,
) -> dict[int, ActionScorer]:
    """The untempered scorer of every calibration fold, fitted on the other folds.

    Each is fitted as the KB is: per-pair prior (*fold_prior*, e.g. the
    hierarchical prior refitted, or one such function per fold), posterior
    mean, type model, sizes and action prior; the type counts hold ``n``
    (all types) and ``k`` (types 1-7), so no separate count pass is needed.
    *folds* chooses some of the folds (default: every fold holding an
    episode). *type_start* is where each type model's concentration search
    starts (see :func:`~semkg.involvement_types.fit_type_model`).
    """
    total_types = stats.total_types()
    total_sizes = stats.total_sizes()
    total_per_action = stats.total_per_action()
    chosen = list(stats.folds if folds is None else folds)
    fitted: list[tuple[FloatArray, _TypeTable, NDArray[np.int64], NDArray[np.int64]]] = []
    for f in chosen:
        types = total_types - stats.type_counts[f]
        k = sum_types(types, range(1, 8))
        n = k + types[..., 0]
        per_action = total_per_action - stats.per_action[f]
        sizes = total_sizes - _widen(stats.size_counts[f], total_sizes.shape[1])
        prior_of = fold_prior[f] if isinstance(fold_prior, Mapping) else fold_prior
        prior_alpha, prior_beta = prior_of(k, n)
        rate = (prior_alpha + k) / (prior_alpha + prior_beta + n)
        # involvement_tables' numbers, the type table made only where a query reads it.
        marginal = involvement_probability(rate, n, per_action)
        factors, gamma = _fit_type_factors(types, start=type_start, involved=k)
        fitted.append((marginal, _TypeTable(marginal, k, types, factors, gamma), per_action, sizes))
    if not fitted:
        return {}
    # The folds' size distributions in one recursion over the objects (each
    # action's row is computed alone: the same numbers as fold by fold).
    n_actions = total_per_action.size
    independent = poisson_binomial_log(
        np.concatenate([marginal for marginal, *_ in fitted]), total_sizes.shape[1] - 1
    )
    scorers: dict[int, ActionScorer] = {}
    for i, (f, (marginal, probability, per_action, sizes)) in enumerate(
        zip(chosen, fitted, strict=True)
    ):
        scorers[f] = ActionScorer(
            marginal,
            probability,
            action_log_prior(per_action, action_prior),
            Temperatures(),
            fit_size_model(
                marginal, sizes, log_independent=independent[i * n_actions : (i + 1) * n_actions]
            ),
        )
    return scorers


#: The four query kinds (typed, closed world) whose temperatures are calibrated.
QUERY_KINDS: tuple[tuple[bool, bool], ...] = (
    (False, False),
    (False, True),
    (True, False),
    (True, True),
)

#: Observations scored at a time: bounds the ``(A, entries)`` tables of the scorer.
SCORE_BLOCK = 16_384


@dataclass(frozen=True, eq=False)
class ObservationIndex:
    """The distinct observations of a set of episodes (by names or with types).

    Episodes that involved the same objects (with the same types) get the
    same score from a scorer, so each distinct observation is scored once.

    Attributes
    ----------
    codes
        ``(N,)`` the distinct observation of each episode.
    sizes
        ``(N,)`` the number of objects each episode involved.
    distinct
        The distinct observations, observation ``c`` for code ``c``.
    """

    codes: IntArray
    sizes: IntArray
    distinct: Observations
    _starts: IntArray

    @classmethod
    def of(cls, episodes: EpisodeSet, *, with_types: bool) -> ObservationIndex:
        """The distinct observations of *episodes* and which one each episode made."""
        return cls._of_batch(Observations.from_episodes(episodes, with_types=with_types))

    @classmethod
    def _of_batch(cls, batch: Observations) -> ObservationIndex:
        """The distinct observations of the observations in *batch*."""
        n = batch.count
        sizes = np.bincount(batch.row, minlength=n).astype(np.intp)
        starts = np.zeros(n + 1, np.intp)
        np.cumsum(sizes, out=starts[1:])
        # One row per episode: its entries (object, type) as numbers, padded with -1;
        # entries come in object order, so equal observations give equal rows.
        width = int(sizes.max()) if n else 0
        keys = np.full((n, max(width, 1)), -1, np.int64)
        position = np.arange(batch.row.size) - starts[batch.row]
        keys[batch.row, position] = batch.obj.astype(np.int64) * 9 + batch.kind + 1
        rows = keys.view(np.dtype((np.void, keys.shape[1] * 8))).ravel()
        _, first, codes = np.unique(rows, return_index=True, return_inverse=True)
        lengths = sizes[first]
        take = index_ranges(starts[first], lengths)
        distinct = Observations(
            first.size,
            np.repeat(np.arange(first.size, dtype=np.intp), lengths),
            batch.obj[take],
            batch.kind[take],
        )
        offsets = np.zeros(first.size + 1, np.intp)
        np.cumsum(lengths, out=offsets[1:])
        return cls(codes.astype(np.intp).ravel(), sizes, distinct, offsets)

    def select(self, codes: IntArray) -> Observations:
        """The observations of the given codes, in that order."""
        lengths = self._starts[codes + 1] - self._starts[codes]
        take = index_ranges(self._starts[codes], lengths)
        return Observations(
            int(codes.size),
            np.repeat(np.arange(codes.size, dtype=np.intp), lengths),
            self.distinct.obj[take],
            self.distinct.kind[take],
        )


def index_ranges(starts: IntArray, lengths: IntArray) -> IntArray:
    """The positions ``starts[i] .. starts[i] + lengths[i] - 1`` of every ``i``, in order.

    The rows of ragged data stored one after the other (each episode's
    entries, say), without a Python loop over them.

    Examples
    --------
    >>> import numpy as np
    >>> index_ranges(np.array([5, 0, 9]), np.array([2, 0, 3])).tolist()
    [5, 6, 9, 10, 11]
    """
    nonempty = lengths > 0
    begin, length = starts[nonempty], lengths[nonempty]
    if begin.size == 0:
        return np.zeros(0, np.intp)
    ends = np.cumsum(length)
    # Steps of one within a range; at a range's first position, the jump from
    # the previous range's last.
    step = np.ones(int(ends[-1]), np.intp)
    step[0] = begin[0]
    step[ends[:-1]] = begin[1:] - (begin[:-1] + length[:-1] - 1)
    return np.asarray(np.cumsum(step), np.intp)


def observation_indexes(episodes: EpisodeSet) -> dict[bool, ObservationIndex]:
    """The :class:`ObservationIndex` of *episodes* by names (False) and with types (True)."""
    # The involved objects found once (a pass over every episode's objects):
    # by names they are the same entries without their types.
    typed = Observations.from_episodes(episodes, with_types=True)
    names = Observations(typed.count, typed.row, typed.obj, -np.ones_like(typed.kind))
    return {False: ObservationIndex._of_batch(names), True: ObservationIndex._of_batch(typed)}


@dataclass(frozen=True, eq=False)
class HeldOutScores:
    """The untempered log scores of held-out episodes, one row per distinct observation.

    ``totals[kind]`` is ``(R, A)`` ``log P(a) + log-likelihood`` of the
    distinct observations scored for that query kind (per calibration
    fold), ``counts[kind]`` ``(R, A)`` how many held-out episodes of each
    true action made that observation. Rows of different partitions can be
    pooled in any order: :func:`temperatures_from_scores` merges equal rows
    first.
    """

    totals: dict[tuple[bool, bool], FloatArray]
    counts: dict[tuple[bool, bool], NDArray[np.int64]]


def held_out_scores(
    episodes: EpisodeSet,
    fold: NDArray[np.intp],
    scorers: dict[int, ActionScorer],
    *,
    index: dict[bool, ObservationIndex] | None = None,
) -> HeldOutScores:
    """Score every episode with the scorer of its fold (fitted without it).

    Episodes whose action has no training episode in their fold, or that
    involve no object, are left out. Each distinct observation of a fold is
    scored once (the score depends on the observation and the fold's
    scorer only, so any partition of the episodes gives the same rows).

    Parameters
    ----------
    index
        :func:`observation_indexes` of *episodes*, when already made.
    """
    if index is None:
        index = observation_indexes(episodes)
    n_actions = len(episodes.actions)
    truth_all = episodes.action_index.astype(np.intp)
    # First which rows each fold scores, then every score written in place
    # (the rows of all folds, one after the other, without a copy).
    plan: dict[bool, list[tuple[ActionScorer, IntArray, IntArray]]] = {
        typed: [] for typed in (False, True)
    }
    for f, scorer in scorers.items():
        candidates = (fold == f) & np.isfinite(scorer.log_prior)[truth_all]
        for typed in (False, True):
            observations = index[typed]
            scored = candidates & (observations.sizes > 0)
            codes = observations.codes[scored]
            # np.unique(codes, return_inverse=True) by a count per code (no sort).
            seen = np.bincount(codes, minlength=observations.distinct.count) > 0
            which = np.flatnonzero(seen)
            inverse = (np.cumsum(seen) - 1)[codes]
            # Each episode's (row, true action) cell of this fold's table.
            plan[typed].append((scorer, which, inverse * n_actions + truth_all[scored]))
    totals: dict[tuple[bool, bool], FloatArray] = {}
    pooled: dict[tuple[bool, bool], NDArray[np.int64]] = {}
    for typed, parts in plan.items():
        rows = sum(which.size for _, which, _ in parts)
        # The folds' tables one after the other: their cells shifted by the rows
        # before them, counted at once (the same counts as table by table).
        shift = np.cumsum([0] + [which.size * n_actions for _, which, _ in parts])[:-1]
        cells = _stack(
            [cells + int(by) for (_, _, cells), by in zip(parts, shift, strict=True)], (0,), np.intp
        )
        counts_of_kind = np.bincount(cells, minlength=rows * n_actions)
        counts_of_kind = counts_of_kind.astype(np.int64, copy=False).reshape(rows, n_actions)
        for closed in (False, True):
            totals[(typed, closed)] = np.empty((rows, n_actions))
            pooled[(typed, closed)] = counts_of_kind
        observations = index[typed]
        offset = 0
        for scorer, which, _ in parts:
            for begin in range(0, which.size, SCORE_BLOCK):
                chunk = which[begin : begin + SCORE_BLOCK]
                batch = observations.select(chunk)
                for closed in (False, True):
                    loglik = scorer.log_likelihood(batch, closed_world=closed)
                    out = totals[(typed, closed)][offset : offset + chunk.size]
                    np.add(scorer.log_prior[None, :], loglik, out=out)
                offset += chunk.size
    return HeldOutScores(
        totals={kind: totals[kind] for kind in QUERY_KINDS},
        counts={kind: pooled[kind] for kind in QUERY_KINDS},
    )


def _stack(arrays: list[NDArray[Any]], empty: tuple[int, ...], dtype: Any) -> NDArray[Any]:
    return np.concatenate(arrays) if arrays else np.zeros(empty, dtype)


def _pooled(arrays: list[NDArray[Any]]) -> NDArray[Any]:
    """The rows of *arrays* one after the other (one array as it is: no copy)."""
    return arrays[0] if len(arrays) == 1 else np.concatenate(arrays)


def temperatures_from_scores(scores: Sequence[HeldOutScores]) -> Temperatures:
    """The four temperatures minimising the held-out log loss of the pooled *scores*."""
    best: dict[tuple[bool, bool], float] = {}
    # Both worlds of a query kind usually hold the same counts: pooled and
    # their nonzero cells found once.
    shared: dict[bool, tuple[list[NDArray[np.int64]], NDArray[np.int64], _Cells]] = {}
    for typed, closed in QUERY_KINDS:
        # Each search starts from a kind already chosen, which is often near:
        # closed world from open world, with types from by names.
        start = best[(False, closed)] if typed else best.get((False, False), 1.0)
        parts = [s.counts[(typed, closed)] for s in scores]
        before = shared.get(typed)
        if before is not None and all(a is b for a, b in zip(before[0], parts, strict=True)):
            counts, cells = before[1], before[2]
        else:
            counts = _pooled(parts)
            cells = _nonzero_cells(counts)
            shared[typed] = (parts, counts, cells)
        best[(typed, closed)] = _best_temperature(
            _pooled([s.totals[(typed, closed)] for s in scores]), counts, start, cells=cells
        )
    return Temperatures(
        names_open=best[(False, False)],
        names_closed=best[(False, True)],
        types_open=best[(True, False)],
        types_closed=best[(True, True)],
        source="cross-validation",
    )


def fit_temperatures(
    episodes: EpisodeSet,
    fold_prior: FoldPrior,
    action_prior: str,
) -> Temperatures:
    """Choose the four temperatures by grouped cross-validation on *episodes*.

    The folds are :func:`calibration_groups`; each fold's scorer is fitted
    on the other folds (:func:`fold_scorers`) and scores the fold's
    episodes (:func:`held_out_scores`). The temperature of each query kind
    minimises the mean held-out negative log probability of the true
    action. With fewer than two folds, all 1. :mod:`semkg.partitioned`
    runs the same three steps over partitions of the episodes.
    """
    fold = calibration_groups(episodes)
    stats = FoldStatistics.of(episodes, fold)
    if len(stats.folds) < 2:
        return Temperatures()
    scorers = fold_scorers(stats, fold_prior, action_prior)
    return temperatures_from_scores([held_out_scores(episodes, fold, scorers)])


#: Columns of a score row hashed into its sort key (see :func:`_row_groups`).
_KEY_COLUMNS = 16

# The multipliers of the row hash (odd, so no column's bits are lost).
_KEY_MULTIPLIERS = np.random.default_rng(0x5E3C6).integers(
    0, 2**63, size=_KEY_COLUMNS, dtype=np.uint64
) * np.uint64(2) + np.uint64(1)

# Newton's method on the temperature takes its last step when that moves
# 1 / T by less than this, relatively: its error then shrinks about as the
# square of the step (to 1e-11 or so), far below the 1e-5 in log T that a
# search of the loss alone stopped at. At most this many steps.
_TEMPERATURE_STEP = 1e-6
_TEMPERATURE_STEPS = 60

# A score of -inf (an action without training episodes) as a finite number
# whose exp() is 0 at every temperature: 0 times it is 0, not nan.
_FAR_BELOW = -1e300


@lru_cache(maxsize=16)
def _key_columns(width: int) -> IntArray:
    """The columns of a row of *width* that make its key (read-only)."""
    columns = np.unique(np.linspace(0, width - 1, _KEY_COLUMNS).astype(np.intp))
    columns.flags.writeable = False
    return columns


def _row_groups(total: FloatArray) -> tuple[IntArray, IntArray]:
    """The distinct rows of *total* in an order that depends on their values
    only: one row index of each (``first``), and the group of every row
    (``group``, into ``first``).

    Rows are ordered by an integer hash of their bits (exact arithmetic, so
    equal rows get equal keys wherever they are); should two different rows
    share a key, a lexicographic sort decides instead.
    """
    bits = np.ascontiguousarray(total, np.float64).view(np.uint64)
    # A few columns make the key: different rows differ in nearly every column,
    # and rows whose keys tie are compared whole below.
    columns = _key_columns(bits.shape[1])
    part = bits[:, columns]
    with np.errstate(over="ignore"):
        key = ((part ^ (part >> np.uint64(29))) * _KEY_MULTIPLIERS[: columns.size]).sum(
            axis=1, dtype=np.uint64
        )
    order = np.argsort(key, kind="stable")
    key = key[order]
    tied = np.flatnonzero(key[1:] == key[:-1])
    # Only the rows whose keys tie are compared (most keys are distinct).
    if not np.array_equal(bits[order[tied]], bits[order[tied + 1]]):
        _, first, group = np.unique(total, axis=0, return_index=True, return_inverse=True)
        return first.astype(np.intp), group.astype(np.intp).ravel()
    starts = np.concatenate([[True], key[1:] != key[:-1]])
    group = np.empty(key.size, np.intp)
    group[order] = np.cumsum(starts) - 1
    return order[starts], group


#: The ``(row, column)`` indices of the nonzero entries of a table, row by row.
_Cells = tuple[IntArray, IntArray]


def _nonzero_cells(counts: NDArray[np.int64]) -> _Cells:
    """``np.nonzero(counts)`` of a 2-D table (the same indices, sooner)."""
    row, column = np.divmod(np.flatnonzero(counts), max(counts.shape[1], 1))
    return row.astype(np.intp), column.astype(np.intp)


def _best_temperature(
    total: FloatArray,
    counts: NDArray[np.int64],
    start: float = 1.0,
    *,
    cells: _Cells | None = None,
) -> float:
    """The temperature minimising the mean negative log probability of the truth.

    Parameters
    ----------
    total
        ``(R, A)`` untempered log scores of the held-out observations.
    counts
        ``(R, A)`` held-out episodes of each true action per row.
    start
        Where the search starts (a temperature near the answer saves steps).
    cells
        :func:`_nonzero_cells` of *counts*, when already found.

    Equal rows are merged and put in a fixed order first, so that the same
    episodes given in another order or split otherwise (``partial_fit``,
    partitions) give exactly the same temperature: every sum over rows runs
    over the distinct rows in that order, and a merged row's episodes are
    whole numbers, summed exactly.

    Notes
    -----
    With ``s = 1 / T`` the loss is ``sum_r w_r logsumexp(s L_r) - s t``,
    convex in ``s``: its derivative is the rows' mean score under the
    tempered posterior (less ``t``), its second derivative their variance.
    Newton's method on ``s``, kept within a bracket that every step's
    derivative narrows, reaches the minimum in a few steps.
    """
    if total.shape[0] == 0:
        return 1.0
    row, action = _nonzero_cells(counts) if cells is None else cells
    if row.size == 0:
        return 1.0
    episodes = counts[row, action]
    first, group = _row_groups(total)
    # Each row's episodes from its nonzero counts (whole numbers: the sums of
    # counts.sum(axis=1), without another pass over the table).
    weight = np.bincount(group, np.bincount(row, episodes, total.shape[0]), first.size)
    # Actions without training episodes have a -inf prior: probability 0 at
    # any temperature (exp(-inf) = 0). Shifting each row by its maximum
    # leaves the posterior unchanged and keeps exp() in range.
    shifted = total - total.max(axis=1, keepdims=True)
    # Each distinct row's true scores times their episodes, summed action by
    # action; a repeated row's episodes are summed first (whole numbers: exact
    # in any order), so a row's sum is the same however its episodes come.
    true_rows = np.bincount(row, shifted[row, action] * episodes, total.shape[0])
    true_sums = true_rows[first]
    repeated = np.flatnonzero(np.bincount(group, minlength=first.size) > 1)
    if repeated.size:
        where = np.full(first.size, -1, np.intp)
        where[repeated] = np.arange(repeated.size)
        members = np.flatnonzero(where[group] >= 0)
        merged = np.zeros((repeated.size, counts.shape[1]), np.int64)
        np.add.at(merged, where[group[members]], counts[members])
        row, action = np.nonzero(merged)
        scores = shifted[first[repeated][row], action] * merged[row, action]
        true_sums[repeated] = np.bincount(row, scores, repeated.size)
    keep = np.flatnonzero(weight > 0)
    weight = weight[keep]
    rows = first[keep]
    true_sum = float(true_sums[keep].sum())
    np.maximum(shifted, _FAR_BELOW, out=shifted)
    work = np.empty_like(shifted)

    def slopes(scale: float) -> tuple[float, float]:
        """The loss's first and second derivatives along 1 / T, times the episodes."""
        np.multiply(shifted, scale, out=work)
        np.exp(work, out=work)
        z = work.sum(axis=1)[rows]
        np.multiply(work, shifted, out=work)
        mean = work.sum(axis=1)[rows] / z
        np.multiply(work, shifted, out=work)
        square = work.sum(axis=1)[rows] / z
        return float(weight @ mean) - true_sum, float(weight @ (square - mean * mean))

    low, high = np.exp(-_LOG_TEMPERATURE_BOUNDS[1]), np.exp(-_LOG_TEMPERATURE_BOUNDS[0])
    bracket = [low, high]
    scale = float(np.clip(1.0 / start, low, high))
    for _ in range(_TEMPERATURE_STEPS):
        slope, curvature = slopes(scale)
        if slope > 0.0:
            bracket[1] = scale
        else:
            bracket[0] = scale
        step = -slope / curvature if curvature > 0.0 else np.nan
        if abs(step) <= _TEMPERATURE_STEP * scale:
            return float(1.0 / min(max(scale + step, low), high))
        after = scale + step
        if not bracket[0] < after < bracket[1]:
            # Beyond a bound of the search, the minimum may be that bound;
            # elsewhere the bracket's middle.
            if after >= bracket[1] == high and slopes(high)[0] <= 0.0:
                return float(np.exp(_LOG_TEMPERATURE_BOUNDS[0]))
            if after <= bracket[0] == low and slopes(low)[0] >= 0.0:
                return float(np.exp(_LOG_TEMPERATURE_BOUNDS[1]))
            after = 0.5 * (bracket[0] + bracket[1])
        scale = after
    return float(1.0 / scale)
