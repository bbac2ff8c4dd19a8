"""Building a knowledge base from many tables on a dask.distributed cluster.

Every input file is a *partition*: a worker reads and checks it, and keeps
it in memory. The driver (the process that calls :func:`fit_partitioned`)
only ever sees sums and names, never rows:

1. each worker reports its partition's names, episode ids and groups;
   the driver fixes the name order (first appearance, file by file, as
   :func:`semkg.tables.load_tables` has it), refuses an episode id found
   in two files, and chooses the calibration groups
   (:func:`semkg.recognition.choose_calibration_key`);
2. each worker returns its episodes' per-fold sufficient statistics (type
   counts, size counts and episodes per action of each calibration fold,
   :class:`~semkg.recognition.FoldStatistics`); their sum holds the counts
   of the whole KB (the Beta posteriors need only sums);
3. the driver fits the KB on the totals and each calibration fold's scorer
   on the total minus that fold; each worker scores its held-out episodes
   with their fold's scorer and returns the per-episode score vectors;
4. the driver chooses the temperatures from the pooled scores.

A fold is a fixed function of an episode's group label, and each score
vector depends only on its episode and its fold's scorer, so the result
*equals* the single-process ``KnowledgeBase(...).fit(paths)``
(:meth:`KnowledgeBase.equals`, and the same RDF). When an input is a
count table, everything is pooled into counts, as the single-process build
does: each worker reads its file as pairs (:class:`~semkg.pairs.PairCounts`,
no ``(A, O)`` array of a count table) and the driver sums them.

From Python, with a cluster of one's own (``semkg build --workers 2`` or
``--scheduler tcp://HOST:PORT`` does the same)::

    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, host="127.0.0.1") as cluster, Client(cluster) as client:
        kb = fit_partitioned(KnowledgeBase(), ["day1.parquet", "day2.parquet"], client=client)
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from semkg._counts import pool_counts
from semkg._extras import raise_missing
from semkg.episodes import CountTable, EpisodeSet
from semkg.errors import EpisodeFormatError, ParameterError
from semkg.involvement_types import fit_type_model, sum_types
from semkg.kb import KnowledgeBase, RestoredState
from semkg.pairs import PairCounts
from semkg.recognition import (
    ActionScorer,
    FoldStatistics,
    HeldOutScores,
    Temperatures,
    calibration_groups,
    choose_calibration_key,
    fold_scorers,
    held_out_scores,
    temperatures_from_scores,
)
from semkg.tables import expand_inputs, load_pair_table
from semkg.taxonomy import Taxonomy, expand_episodes, load_taxonomy

__all__ = ["PartitionSummary", "connect", "counts_of", "fit_partitioned", "uncalibrated_state"]

#: How long to wait for a dask scheduler before giving up on it (seconds).
CONNECT_TIMEOUT = 10

PathLike = str | os.PathLike[str]


@dataclass(frozen=True)
class PartitionSummary:
    """What the driver learns of one partition before counting."""

    is_episodes: bool
    actions: tuple[str, ...]
    objects: tuple[str, ...]
    episode_ids: tuple[str, ...]
    participants: frozenset[str]
    scenes: frozenset[str]
    rows: int


def _summary(table: EpisodeSet | PairCounts) -> PartitionSummary:
    if isinstance(table, PairCounts):
        return PartitionSummary(
            False, table.actions, table.objects, (), frozenset(), frozenset(), len(table)
        )
    return PartitionSummary(
        True,
        table.actions,
        table.objects,
        table.episode_ids,
        frozenset(table.participants),
        frozenset(table.scenes),
        int(table.present.sum()),
    )


def _on_names(
    episodes: EpisodeSet,
    actions: tuple[str, ...],
    objects: tuple[str, ...],
    taxonomy: Taxonomy | None,
) -> EpisodeSet:
    """A partition on the global names (and the taxonomy's parent classes)."""
    if episodes.actions != actions or episodes.objects != objects:
        episodes = episodes.reindex(actions, objects)
    return expand_episodes(episodes, taxonomy) if taxonomy is not None else episodes


Placed = tuple[EpisodeSet, NDArray[np.intp]]


def _placed(
    episodes: EpisodeSet,
    actions: tuple[str, ...],
    objects: tuple[str, ...],
    taxonomy: Taxonomy | None,
    grouping: str,
) -> Placed:
    """A partition on the global names, with the calibration fold of each episode."""
    part = _on_names(episodes, actions, objects, taxonomy)
    return part, calibration_groups(part, grouping)


def _fold_statistics(placed: Placed) -> FoldStatistics:
    return FoldStatistics.of(*placed)


def _held_out(placed: Placed, scorers: dict[int, ActionScorer]) -> HeldOutScores:
    return held_out_scores(*placed, scorers)


def _counts(table: EpisodeSet | PairCounts) -> PairCounts:
    return PairCounts.from_table(table.counts()) if isinstance(table, EpisodeSet) else table


def counts_of(
    stats: FoldStatistics,
    names: tuple[tuple[str, ...], tuple[str, ...]],
    sources: tuple[str, ...] = (),
    unmeasured: tuple[str, ...] = (),
) -> CountTable:
    """The :class:`CountTable` that per-fold statistics hold.

    The involvement type index is ``4 in_hand + 2 moved + state_changed``,
    so every count is a sum over types: ``episodes`` over all eight,
    ``involved`` over types 1-7, each criterion over the types with its bit
    (whole numbers, added column by column: the same sums, sooner).
    """
    types = stats.total_types()
    involved = sum_types(types, range(1, 8))
    return CountTable(
        actions=names[0],
        objects=names[1],
        episodes=involved + types[..., 0],
        in_hand=sum_types(types, (4, 5, 6, 7)),
        moved=sum_types(types, (2, 3, 6, 7)),
        state_changed=sum_types(types, (1, 3, 5, 7)),
        involved=involved,
        sources=sources,
        unmeasured=unmeasured,
    )


def uncalibrated_state(stats: FoldStatistics) -> RestoredState:
    """The :class:`RestoredState` that per-fold statistics hold before calibration.

    The type model is fitted to the pooled type counts; the hierarchical
    prior is left to the fit and the temperatures are 1 until the
    calibration folds set them.
    """
    types = stats.total_types()
    return RestoredState(
        hierarchical_prior=None,
        type_counts=types,
        type_concentration=fit_type_model(types).concentration,
        temperatures=Temperatures(),
        action_episodes=stats.total_per_action(),
        size_counts=stats.total_sizes(),
    )


@contextmanager
def connect(scheduler: str | None = None, workers: int = 2) -> Iterator[Any]:
    """A ``distributed.Client``: to the scheduler at *scheduler*
    (``tcp://HOST:PORT``), or to a local cluster of *workers* processes on
    127.0.0.1 that is shut down afterwards.

    Raises
    ------
    MissingExtraError
        When dask.distributed (the 'dask' extra) is not installed.
    ParameterError
        When the scheduler cannot be reached or *workers* is below 1.
    """
    try:
        from distributed import Client
    except ImportError as err:
        raise_missing(err, "partitioned builds", "dask")
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT)  # type: ignore[no-untyped-call]
        except (OSError, TimeoutError, ValueError) as err:
            raise ParameterError(
                f"{scheduler}: cannot connect to the dask scheduler: {err}"
            ) from err
        with client:
            yield client
        return
    if workers < 1:
        raise ParameterError(f"workers must be at least 1, found {workers}")
    # A local cluster's start and stop are no news to the user of a build.
    chatty = logging.getLogger("distributed")
    level = chatty.level
    chatty.setLevel(logging.ERROR)
    try:
        with _local(workers) as client:
            yield client
    finally:
        chatty.setLevel(level)


@contextmanager
def _local(workers: int) -> Iterator[Any]:
    from distributed import Client, LocalCluster

    with (
        LocalCluster(  # type: ignore[no-untyped-call]
            n_workers=workers,
            threads_per_worker=1,
            host="127.0.0.1",
            silence_logs=logging.CRITICAL,
            dashboard_address=None,
        ) as cluster,
        Client(cluster) as client,  # type: ignore[no-untyped-call]
    ):
        yield client


def fit_partitioned(
    estimator: KnowledgeBase, inputs: Sequence[PathLike], *, client: Any
) -> KnowledgeBase:
    """Fit ``KnowledgeBase(**estimator.get_params())`` on *inputs*, one
    partition per file, on the workers of *client* (see the module docstring).

    Parameters
    ----------
    estimator
        The template: its parameters are used, it is not changed.
    inputs
        Table files, folders or patterns (:func:`semkg.tables.expand_inputs`).
    client
        A ``distributed.Client`` (see :func:`connect`).

    Returns
    -------
    KnowledgeBase
        Equal to ``KnowledgeBase(**estimator.get_params()).fit(inputs)``.

    Raises
    ------
    EpisodeFormatError
        For a bad file (as the single-process reader says it), or an
        episode id in two files.
    """
    files = expand_inputs(inputs)
    if not files:
        raise EpisodeFormatError("no input table given")
    kb = KnowledgeBase(**estimator.get_params())
    taxonomy = _taxonomy(kb)
    # Absolute paths: a remote worker resolves a relative one against its own
    # working directory. The files must be readable at that path on every worker.
    parts = client.map(load_pair_table, [str(Path(f).resolve()) for f in files], pure=False)
    try:
        _first_error(parts)
        return _fit(kb, taxonomy, files, parts, client)
    finally:
        del parts  # releases the partitions the workers hold


def _fit(
    kb: KnowledgeBase, taxonomy: Taxonomy | None, files: list[Path], parts: Any, client: Any
) -> KnowledgeBase:
    """The steps of :func:`fit_partitioned` on partitions already submitted."""
    summaries: list[PartitionSummary] = client.gather(client.map(_summary, parts))
    actions = _union(s.actions for s in summaries)
    objects = _union(s.objects for s in summaries)
    if not all(s.is_episodes for s in summaries):
        if taxonomy is not None:
            raise ParameterError(
                "a taxonomy needs per-episode data: from counts alone it is unknown whether "
                "two children were involved in the same episodes "
                "(see semkg.taxonomy.count_bounds)"
            )
        tables: list[PairCounts] = client.gather(client.map(_counts, parts))
        return kb.fit(pool_counts(tables))
    _refuse_shared_episodes(files, summaries)
    grouping = choose_calibration_key(
        set().union(*(s.participants for s in summaries)),
        set().union(*(s.scenes for s in summaries)),
    )
    names = (actions, objects)
    if taxonomy is not None:
        objects = _on_names(_empty(actions, objects), actions, objects, taxonomy).objects
    sources, unmeasured = _provenance(client.gather(client.map(_origin, parts)))
    placed = client.map(
        _placed, parts, actions=actions, objects=names[1], taxonomy=taxonomy, grouping=grouping
    )
    parts.clear()  # the workers keep each partition once, on the global names
    stats = _sum(client.gather(client.map(_fold_statistics, placed)))
    counts = counts_of(stats, (actions, objects), sources, unmeasured)
    state = uncalibrated_state(stats)
    kb._fit_restored(counts, state)
    temperatures = Temperatures()
    if len(stats.folds) >= 2:
        scorers = fold_scorers(stats, kb._fold_prior, str(kb.action_prior))
        shared = client.scatter(scorers, broadcast=True)
        scores = client.gather(client.map(_held_out, placed, scorers=shared))
        temperatures = temperatures_from_scores(scores)
    final = replace(state, hierarchical_prior=kb.hierarchical_prior_, temperatures=temperatures)
    # Only the recognition state depends on the temperatures: the posteriors stay.
    kb._learn_recognition(counts, None, final)
    kb.taxonomy_ = taxonomy
    return kb


def _first_error(futures: list[Any]) -> None:
    """Wait for every future; raise the error of the first that failed, in
    input order (the file the single-process reader would stop at)."""
    from distributed import wait

    wait(futures)  # type: ignore[no-untyped-call]
    for future in futures:
        if future.status == "error":
            raise future.exception()


def _taxonomy(kb: KnowledgeBase) -> Taxonomy | None:
    if kb.taxonomy is None:
        return None
    return kb.taxonomy if isinstance(kb.taxonomy, Taxonomy) else load_taxonomy(kb.taxonomy)


def _empty(actions: tuple[str, ...], objects: tuple[str, ...]) -> EpisodeSet:
    """No episodes on these names (to learn the names a taxonomy adds)."""
    return EpisodeSet(
        (),
        actions,
        objects,
        np.zeros(0, np.intp),
        (),
        (),
        np.zeros((0, len(objects)), bool),
        np.zeros((0, len(objects), 3), bool),
    )


def _origin(episodes: EpisodeSet) -> tuple[tuple[str, ...], tuple[str, ...]]:
    return episodes.sources, episodes.unmeasured


def _provenance(
    origins: list[tuple[tuple[str, ...], tuple[str, ...]]],
) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Sources in file order and the criteria any partition did not measure."""
    sources = _union(o[0] for o in origins)
    unmeasured: set[str] = set()
    for _, criteria in origins:
        unmeasured |= set(criteria)
    # One file keeps its own order (criteria order); several are sorted, as concat does.
    if len(origins) == 1:
        return sources, origins[0][1]
    return sources, tuple(sorted(unmeasured))


def _sum(stats: list[FoldStatistics]) -> FoldStatistics:
    total = stats[0]
    for more in stats[1:]:
        total = total + more
    return total


def _union(groups: Any) -> tuple[str, ...]:
    """Names in order of first appearance over the groups, in order."""
    seen: dict[str, None] = {}
    for names in groups:
        seen.update(dict.fromkeys(names))
    return tuple(seen)


def _refuse_shared_episodes(files: Sequence[Path], summaries: Sequence[PartitionSummary]) -> None:
    """The single-process reader's error for an episode id in two files."""
    seen: set[str] = set()
    for path, summary in zip(files, summaries, strict=True):
        ids = set(summary.episode_ids)
        clash = seen & ids
        if clash:
            raise EpisodeFormatError(
                f"{path}: episode {min(clash)!r} occurs in more than one input"
            )
        seen |= ids
