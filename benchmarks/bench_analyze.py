"""``semkg analyze`` speed on EPIC-KITCHENS-55: before versus now, and the p-values.

Prints, in one run:

* the wall time of each phase of ``semkg analyze`` as it is now (load, fit,
  confound tests, recording plan) and their sum against the goal (< 60 s);
* the confound tests before and now on the same 2 x G tables: the former
  method (enumeration up to 2 million tables, otherwise 20,000 sampled null
  tables, per-element ``gammaln``, one hypergeometric draw per group), kept
  here as the reference, against today's (enumeration, the exact network
  algorithm, faster sampling only beyond its budget), with their ratio and
  the ratio to a numpy lower bound (building the tables from the episodes);
* the recording plan before: it recomputed the dense (episodes x objects)
  involvement matrix once per (action, scene) step; that cost is the
  measured time of one such computation times the number of steps
  (an estimate: running it takes about ten minutes);
* how the p-values compare: identical where both methods enumerate, and
  where only the former sampled, how many of the exact values lie within
  three standard errors (plus the resolution) of the sampled ones.

By default the confound comparison runs on a seeded sample of the tables
(``--tables 400``); ``--tables 0`` runs all of them (a few minutes more).

Run: ``python benchmarks/bench_analyze.py [--data ../shared/data/epic55] [--tables 400]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy import special

from semkg import confounds
from semkg.confounds import Factor, find_confounds
from semkg.datasets import load_dataset
from semkg.episodes import EpisodeSet
from semkg.kb import KnowledgeBase
from semkg.planning import recording_plan

GOAL_SECONDS = 60.0
DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "epic55"


def former_p_value(
    involved: NDArray[np.int64], episodes: NDArray[np.int64], rng: np.random.Generator
) -> tuple[float, int]:
    """The former test (reference): the p-value and the null tables it drew
    (0 when it was exact)."""
    k, n = involved[episodes > 0], episodes[episodes > 0]
    total = int(k.sum())
    if len(n) < 2 or total == 0 or total == int(n.sum()):
        return 1.0, 0

    def log_p(tables: NDArray[np.int64]) -> NDArray[np.float64]:
        terms = special.gammaln(n + 1) - special.gammaln(tables + 1)
        return np.asarray((terms - special.gammaln(n - tables + 1)).sum(axis=-1))

    observed = float(log_p(k))
    bound = observed + 1e-7 * max(1.0, abs(observed))
    if confounds._configurations(n, total) <= confounds.EXACT_LIMIT:
        tables = confounds._enumerate(n, total)
        values = log_p(tables)
        log_norm = special.gammaln(n.sum() + 1) - special.gammaln(total + 1)
        log_norm -= special.gammaln(n.sum() - total + 1)
        return float(min(1.0, np.exp(values - log_norm)[values <= bound].sum())), 0
    hits = drawn = 0
    while drawn < 20_000:
        sampled = rng.multivariate_hypergeometric(n, total, size=1_000)
        hits += int((log_p(sampled) <= bound).sum())
        drawn += 1_000
        if hits >= 50:
            return hits / drawn, drawn
    return (1.0 + hits) / 20_001.0, drawn


def collect_tables(kb: KnowledgeBase) -> list[tuple[NDArray[np.int64], NDArray[np.int64]]]:
    """Every (k_g, n_g) table :func:`find_confounds` tests, in its order."""
    tables: list[tuple[NDArray[np.int64], NDArray[np.int64]]] = []
    original = confounds.heterogeneity_p_value

    def record(k: NDArray[np.int64], n: NDArray[np.int64], **_: object) -> float:
        tables.append((np.array(k, np.int64), np.array(n, np.int64)))
        return 1.0

    confounds.heterogeneity_p_value = record  # type: ignore[assignment]
    try:
        find_confounds(kb)
    finally:
        confounds.heterogeneity_p_value = original
    return tables


def lower_bound(episodes: EpisodeSet) -> float:
    """numpy only: the per-action 2 x G tables of both factors from the episodes."""
    start = time.perf_counter()
    involved = episodes.involved
    for values in (episodes.scenes, episodes.participants):
        codes = np.unique(np.asarray(values, dtype=object), return_inverse=True)[1].ravel()
        for i in range(len(episodes.actions)):
            rows = episodes.action_index == i
            n_g = np.zeros((codes.max() + 1, len(episodes.objects)), np.int64)
            k_g = np.zeros_like(n_g)
            np.add.at(n_g, codes[rows], episodes.present[rows])
            np.add.at(k_g, codes[rows], involved[rows])
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--tables", type=int, default=400, help="sampled tables (0: all)")
    args = parser.parse_args()
    segments = args.data / "segments.csv"
    if not segments.exists():
        sys.exit(f"bench_analyze: {segments} not found (pass --data)")
    print(
        f"# {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, {platform.machine()}, "
        f"{os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}"
    )
    # -- now, phase by phase ---------------------------------------------------------
    start = time.perf_counter()
    data = load_dataset([segments])
    loaded = time.perf_counter()
    assert isinstance(data, EpisodeSet)
    kb = KnowledgeBase(prior="uniform").fit(data)
    fitted = time.perf_counter()
    tests = find_confounds(kb)
    tested = time.perf_counter()
    recording_plan(kb)
    planned = time.perf_counter()
    now = {
        "load": loaded - start,
        "fit": fitted - loaded,
        "confound tests": tested - fitted,
        "recording plan": planned - tested,
    }
    total = sum(now.values())
    print(f"\n{'phase (now)':<22} {'s':>8}")
    for phase, seconds in now.items():
        print(f"{phase:<22} {seconds:8.2f}")
    status = "met" if total < GOAL_SECONDS else "NOT met"
    print(f"{'total':<22} {total:8.2f}   goal < {GOAL_SECONDS:.0f} s: {status}")
    print(f"{len(tests)} tests, {sum(t.flagged for t in tests)} flagged (holm, alpha 0.05)")

    # -- confound tests: former versus now on the same tables --------------------------
    episodes = kb.episodes_
    assert episodes is not None
    tables = collect_tables(kb)
    chosen = np.arange(len(tables))
    if 0 < args.tables < len(tables):
        chosen = np.sort(np.random.default_rng(0).choice(len(tables), args.tables, replace=False))
    rng_old, rng_new = np.random.default_rng(1), np.random.default_rng(1)
    old_p, old_drawn, new_p = [], [], []
    t_old = t_new = 0.0
    for index in chosen:
        k, n = tables[index]
        t0 = time.perf_counter()
        p, drawn = former_p_value(k, n, rng_old)
        t1 = time.perf_counter()
        new_p.append(confounds.heterogeneity_p_value(k, n, rng=rng_new))
        t_new += time.perf_counter() - t1
        t_old += t1 - t0
        old_p.append(p)
        old_drawn.append(drawn)
    bound = lower_bound(episodes)
    scale = len(tables) / len(chosen)
    print(f"\nconfound tests on {len(chosen)} of {len(tables)} tables (seeded sample)")
    print(f"{'method':<10} {'s':>9} {'s, all tables':>14} {'ratio to numpy':>15}")
    print(f"{'former':<10} {t_old:9.2f} {t_old * scale:14.1f} {t_old / bound:15.0f}")
    print(f"{'now':<10} {t_new:9.2f} {t_new * scale:14.1f} {t_new / bound:15.0f}")
    print(f"{'numpy':<10} {bound:9.2f} {'(all tables)':>14}")
    print(f"speed-up of the tests: {t_old / t_new:.1f}x")
    old, new, drawn = np.array(old_p), np.array(new_p), np.array(old_drawn)
    exact = drawn == 0
    if exact.any():
        diff = np.abs(old[exact] - new[exact]).max()
        print(f"enumerated by both: {exact.sum()} tables, largest difference {diff:.1e}")
    sampled = ~exact
    if sampled.any():
        p = new[sampled]
        error = 3 * np.sqrt(p * (1 - p) / drawn[sampled]) + 1 / 20_001
        within = np.abs(old[sampled] - new[sampled]) <= error
        print(
            f"sampled before: {sampled.sum()} tables; now within 3 standard errors "
            f"(+ resolution) of the former estimate: {within.sum()}; "
            f"now below the former resolution 1/20001: {(new[sampled] < 1 / 20_001).sum()}"
        )

    # -- recording plan before: one dense involvement matrix per (action, scene) step --
    # (what the former loop recomputed; the matrix is now computed once)
    steps = sum(
        len(set(np.asarray(episodes.scenes, dtype=object)[episodes.action_index == i].tolist()))
        for i in range(len(episodes.actions))
    )
    repeat = 5
    t0 = time.perf_counter()
    for _ in range(repeat):
        np.asarray(episodes.flags.any(axis=2))
    one = (time.perf_counter() - t0) / repeat
    before_plan = one * steps + now["recording plan"]
    print(
        f"\nrecording plan: now {now['recording plan']:.1f} s; before about "
        f"{before_plan:.0f} s ({steps} steps x {one * 1e3:.0f} ms per involvement matrix, "
        f"estimated); ratio {before_plan / now['recording plan']:.0f}x"
    )
    before_total = now["load"] + now["fit"] + t_old * scale + before_plan
    print(
        f"semkg analyze, all phases: before about {before_total:.0f} s, now {total:.0f} s "
        f"(ratio {before_total / total:.1f}x; confound tests by factor "
        f"{[f.value for f in Factor]})"
    )


if __name__ == "__main__":
    main()
