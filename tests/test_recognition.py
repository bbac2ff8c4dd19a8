"""The action posterior: hierarchical prior, involvement types, calibration, one scorer."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest
from scipy import special, stats

from semkg.cli import main
from semkg.data import thesis_episodes
from semkg.episodes import EpisodeSet
from semkg.hierarchy import fit_hierarchical_prior
from semkg.involvement_types import TYPE_CODES, fit_type_model, parse_observed
from semkg.kb import KnowledgeBase
from semkg.rdf import read_kb, write_kb
from semkg.recognition import action_log_prior, calibration_groups

from .conftest import DATA

if TYPE_CHECKING:
    from semkg.recognition import ActionScorer, HeldOutScores


def test_hierarchical_prior_maximises_the_marginal_likelihood() -> None:
    """The fit is a maximum: small moves of any hyper-parameter lower the
    penalised beta-binomial marginal likelihood."""
    counts = thesis_episodes().counts()
    k, n = counts.involved.astype(float), counts.episodes.astype(float)
    prior = fit_hierarchical_prior(k, n)

    def objective(c: float, u: np.ndarray, v: np.ndarray, kappa: float) -> float:
        mu = special.expit(c + u[:, None] + v[None, :])
        a, b = kappa * mu, kappa * (1 - mu)
        value = float(np.sum(stats.betabinom.logpmf(k, n, a, b)))
        return float(value - (u @ u + v @ v) / (2 * 2.0**2))

    best = objective(
        prior.intercept, prior.action_effects, prior.object_effects, prior.concentration
    )
    for step in (1e-3, -1e-3):
        assert (
            objective(
                prior.intercept + step,
                prior.action_effects,
                prior.object_effects,
                prior.concentration,
            )
            <= best + 1e-9
        )
        assert (
            objective(
                prior.intercept,
                prior.action_effects,
                prior.object_effects,
                prior.concentration * (1 + step),
            )
            <= best + 1e-9
        )
        moved = prior.object_effects.copy()
        moved[3] += step
        assert (
            objective(prior.intercept, prior.action_effects, moved, prior.concentration)
            <= best + 1e-9
        )


def test_fig_4_7_under_both_priors(
    fig4_6_table: Path, fig4_7_labels: dict[tuple[str, str], str]
) -> None:
    for prior in ("uniform", "hierarchical"):
        kb = KnowledgeBase(rule="thesis", prior=prior).fit(fig4_6_table)
        got = {(a, o): kb.label(a, o).value for a in kb.actions for o in kb.objects}
        assert got == fig4_7_labels


@pytest.fixture
def fig4_6_table() -> Path:
    return DATA / "fig4_6_counts.csv"


@pytest.fixture
def fig4_7_labels() -> dict[tuple[str, str], str]:
    with (DATA / "fig4_7_labels.csv").open(newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    return {(r["action"], r["object"]): r["label"] for r in rows}


def test_action_prior_counts_episodes_not_pair_counts() -> None:
    """With objects missing from some scenes, the largest pair count is not
    the number of episodes; the prior uses the latter."""
    episodes = thesis_episodes()
    # Remove every object but the knife from half of the cut-the-apple episodes.
    cut = episodes.actions.index("cut the apple")
    rows = np.flatnonzero(episodes.action_index == cut)[::2]
    present = episodes.present.copy()
    flags = episodes.flags.copy()
    knife = episodes.objects.index("knife")
    keep = np.zeros(len(episodes.objects), bool)
    keep[knife] = True
    present[rows] &= keep
    flags[rows] &= keep[:, None]
    changed = EpisodeSet(**{**episodes.__dict__, "present": present, "flags": flags})
    kb = KnowledgeBase().fit(changed)
    assert kb.action_episodes_.tolist() == [30] * 5
    np.testing.assert_allclose(kb.action_log_prior_, np.log(np.full(5, 0.2)))
    assert (
        KnowledgeBase(action_prior="uniform").fit(changed).action_log_prior_.tolist()
        == [pytest.approx(np.log(0.2))] * 5
    )


def test_type_model_is_a_distribution_and_learns_the_types() -> None:
    episodes = thesis_episodes()
    kb = KnowledgeBase().fit(episodes)
    types = episodes.type_counts()
    assert types.sum() == len(episodes) * len(episodes.objects)
    assert types[..., 0].sum() == (episodes.present & ~episodes.involved).sum()
    model = fit_type_model(types)
    np.testing.assert_allclose(model.base[..., 1:].sum(axis=-1), 1.0)
    i, j = kb.action_index("cut the apple"), kb.object_index("knife")
    observed = types[i, j, 1:].argmax() + 1
    assert kb.type_probability_[i, j, 1:].argmax() + 1 == observed
    assert TYPE_CODES[observed][0] == "1"  # the knife is held


def test_typed_queries_survive_a_round_trip(tmp_path: Path) -> None:
    kb = KnowledgeBase().fit(thesis_episodes())
    back = read_kb(write_kb(kb, tmp_path / "kb.ttl"))
    assert back.equals(kb)
    np.testing.assert_array_equal(back.type_counts_, kb.type_counts_)
    assert back.temperatures_ == kb.temperatures_
    assert back.hierarchical_prior_ is not None and kb.hierarchical_prior_ is not None
    assert back.hierarchical_prior_.equals(kb.hierarchical_prior_)
    for closed in (False, True):
        query = {"knife": "110", "apple": "001"}
        assert back.actions_for(query, closed_world=closed) == kb.actions_for(
            query, closed_world=closed
        )
    text = (tmp_path / "kb.ttl").read_text(encoding="utf-8")
    for term in (
        "priorIntercept",
        "priorConcentration",
        "priorEffect",
        "temperatureNamesOpen",
        "involvementTypeCounts",
        "typeConcentration",
    ):
        assert f"semkg:{term}" in text


def test_temperatures_are_chosen_on_training_folds_only() -> None:
    episodes = thesis_episodes()
    kb = KnowledgeBase().fit(episodes)
    assert kb.temperatures_.source == "cross-validation"
    folds = calibration_groups(episodes)
    # Participants are the groups: each one's episodes stay in one fold.
    for participant in set(episodes.participants):
        rows = [e for e, p in enumerate(episodes.participants) if p == participant]
        assert len(set(folds[rows].tolist())) == 1
    # Counts alone cannot be cross-validated: temperature 1.
    assert KnowledgeBase().fit(episodes.counts()).temperatures_.names_open == 1.0


def test_action_log_prior_leaves_out_actions_without_episodes() -> None:
    assert np.isneginf(action_log_prior(np.array([2, 0]), "uniform")[1])
    assert action_log_prior(np.array([2, 0]), "uniform")[0] == 0.0


def test_parse_observed() -> None:
    assert parse_observed(["knife:110", "apple:001"]) == {"knife": "110", "apple": "001"}
    assert parse_observed(["a:b", "pen"]) == ["a:b", "pen"]


def test_cli_actions_for_with_types(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    kb_file = tmp_path / "kb.ttl"
    write_kb(KnowledgeBase().fit(thesis_episodes()), kb_file)
    code = main(
        ["query", "actions-for", "knife:110", "apple:001", "--kb", str(kb_file), "--format", "json"]
    )
    assert code == 0
    answer = json.loads(capsys.readouterr().out)
    assert answer["actions"][0]["action"] == "cut the apple"
    expected = read_kb(kb_file).actions_for({"knife": "110", "apple": "001"})
    assert answer["actions"][0]["probability"] == pytest.approx(
        expected.actions[0].probability, rel=1e-12
    )
    assert main(["query", "actions-for", "knife:11x", "--kb", str(kb_file)]) == 1


def test_evaluate_prints_the_action_posterior_metrics(capsys: pytest.CaptureFixture[str]) -> None:
    from semkg.data import thesis_study_path

    assert (
        main(["evaluate", str(thesis_study_path()), "--groups", "scene", "--format", "json"]) == 0
    )
    payload = json.loads(capsys.readouterr().out)
    rows = {r["method"]: r for r in payload["action_recognition"]}
    for method in ("names_open", "names_closed", "types_open", "types_closed"):
        assert {"top1", "top3", "log_loss", "brier", "ece"} <= set(rows[method])
    # Leave one setup out: the closed-world posterior is ahead of Algorithm 3.
    assert rows["names_closed"]["top1"] > rows["algorithm3"]["top1"]


def test_evaluate_split_column(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--split COLUMN: train where the column says 'train', test on the rest."""
    lines = (DATA / "alfred_subgoals.csv").read_text(encoding="utf-8").splitlines()
    header, rows = lines[0], lines[1:]
    # Three copies of the trials for training, one renamed copy held out.
    out = [header]
    for copy in range(4):
        split = "train" if copy < 3 else "valid_seen"
        out += [f"{split},{r.split(',', 2)[1]}_{copy},{r.split(',', 2)[2]}" for r in rows]
    path = tmp_path / "subgoals.csv"
    path.write_text("\n".join(out) + "\n", encoding="utf-8")
    assert main(["evaluate", str(path), "--split", "split", "--format", "json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["folds"] == 1 and payload["episodes"] == len(rows)
    assert payload["groups"] == "split:split"
    assert main(["evaluate", str(DATA / "alfred_subgoals.csv"), "--split", "split"]) == 1
    assert "'train'" in capsys.readouterr().err


def test_calibration_fold_is_a_function_of_the_group() -> None:
    from semkg.recognition import group_fold

    episodes = thesis_episodes()
    folds = calibration_groups(episodes, "participant")
    assert folds.tolist() == [group_fold(p) for p in episodes.participants]
    # Any part of the episodes, in any order, gets the same folds.
    order = np.random.default_rng(3).permutation(len(episodes))[:40]
    part = episodes.select(np.isin(np.arange(len(episodes)), order))
    kept = np.flatnonzero(np.isin(np.arange(len(episodes)), order))
    assert calibration_groups(part, "participant").tolist() == folds[kept].tolist()


def _flat_fold_prior(k: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.ones(k.shape), np.ones(k.shape)


def _thesis_held_out() -> tuple[EpisodeSet, np.ndarray, dict[int, ActionScorer], HeldOutScores]:
    """The thesis episodes, their calibration folds, the folds' scorers
    (flat prior) and the held-out scores those give."""
    from semkg.recognition import FoldStatistics, fold_scorers, held_out_scores

    episodes = thesis_episodes()
    fold = calibration_groups(episodes)
    scorers = fold_scorers(FoldStatistics.of(episodes, fold), _flat_fold_prior, "episodes")
    return episodes, fold, scorers, held_out_scores(episodes, fold, scorers)


def test_each_distinct_observation_scored_once_equals_scoring_every_episode() -> None:
    from collections import Counter

    from semkg.recognition import Observations

    episodes, fold, scorers, held = _thesis_held_out()
    truth = episodes.action_index
    for typed in (False, True):
        for closed in (False, True):
            expected: Counter[tuple[tuple[float, ...], int]] = Counter()
            for e in range(len(episodes)):
                scorer = scorers[int(fold[e])]
                one = episodes.select(np.arange(len(episodes)) == e)
                batch = Observations.from_episodes(one, with_types=typed)
                if batch.row.size == 0 or not np.isfinite(scorer.log_prior[truth[e]]):
                    continue
                row = scorer.log_prior + scorer.log_likelihood(batch, closed_world=closed)[0]
                expected[(tuple(row.tolist()), int(truth[e]))] += 1
            found: Counter[tuple[tuple[float, ...], int]] = Counter()
            totals, counts = held.totals[(typed, closed)], held.counts[(typed, closed)]
            for r, a in zip(*np.nonzero(counts), strict=True):
                found[(tuple(totals[r].tolist()), int(a))] += int(counts[r, a])
            # The same numbers exactly: a row depends on its observation only.
            assert found == expected
            # Fewer rows than episodes: equal observations are scored once.
            assert totals.shape[0] < sum(expected.values())


def _per_episode_temperature(total: np.ndarray, truth: np.ndarray) -> float:
    """The temperature by the definition: every episode's own row and log loss."""
    from scipy import optimize

    rows = np.arange(truth.size)

    def loss(log_t: float) -> float:
        log_p = special.log_softmax(total / np.exp(log_t), axis=1)
        return float(-log_p[rows, truth].mean())

    bounds = (np.log(0.25), np.log(20.0))
    result = optimize.minimize_scalar(
        loss, bounds=bounds, method="bounded", options={"xatol": 1e-5}
    )
    return float(np.exp(result.x))


def test_the_temperature_of_merged_rows_is_that_of_every_episode() -> None:
    from semkg.recognition import _best_temperature

    rng = np.random.default_rng(5)
    distinct = rng.normal(scale=2.0, size=(30, 6))
    distinct[:, 5] = -np.inf  # an action without training episodes
    which = rng.integers(0, 30, size=400)
    # The true action is the row's best one more often than not.
    best = distinct[:, :5].argmax(axis=1)[which]
    truth = np.where(rng.random(400) < 0.6, best, rng.integers(0, 5, size=400))
    total = distinct[which]
    expected = _per_episode_temperature(total, truth)
    counts = np.zeros(total.shape, np.int64)
    counts[np.arange(400), truth] = 1
    merged = _best_temperature(total, counts)
    assert 0.3 < merged < 15.0  # not at a bound
    assert merged == pytest.approx(expected, rel=1e-4)
    # Any order and grouping of the same episodes: exactly the same temperature.
    order = rng.permutation(400)
    assert _best_temperature(total[order], counts[order]) == merged
    grouped = np.zeros((30, 6), np.int64)
    np.add.at(grouped, (which, truth), 1)
    assert _best_temperature(distinct, grouped) == merged
    halves = np.concatenate([distinct, total[:200]]), np.concatenate([grouped * 0, counts[:200]])
    assert _best_temperature(halves[0], halves[1]) == _best_temperature(total[:200], counts[:200])
    assert _best_temperature(total[:0], counts[:0]) == 1.0


def _minimised_temperature(total: np.ndarray, counts: np.ndarray) -> float:
    """The temperature by a bounded search of the loss itself, as far as it goes."""
    from scipy import optimize

    weight = counts.sum(axis=1).astype(np.float64)
    shifted = total - total.max(axis=1, keepdims=True)
    true = counts > 0
    true_sum = float(shifted[true] @ counts[true].astype(np.float64))

    def loss(log_t: float) -> float:
        tempered = np.exp(shifted / np.exp(log_t)).sum(axis=1)
        return float(weight @ np.log(tempered) - true_sum / np.exp(log_t))

    bounds = (np.log(0.25), np.log(20.0))
    result = optimize.minimize_scalar(
        loss, bounds=bounds, method="bounded", options={"xatol": 1e-10}
    )
    return float(np.exp(result.x))


@pytest.mark.parametrize(
    ("sharpness", "agreement"), [(2.0, 0.6), (0.3, 0.95), (0.5, 0.3), (6.0, 1.0), (3.0, 0.0)]
)
def test_newton_temperature_is_the_minimum_of_the_loss(sharpness: float, agreement: float) -> None:
    """Newton's method on 1 / T lands where a search of the loss does (to
    its precision, 1e-7), inside the bounds or at one of them, from any
    start; a start near the answer gives it to 1e-9."""
    from semkg.recognition import _best_temperature

    rng = np.random.default_rng(int(sharpness * 10 + agreement * 100))
    total = rng.normal(scale=sharpness, size=(300, 8))
    total[:, 7] = -np.inf
    best = total[:, :7].argmax(axis=1)
    truth = np.where(rng.random(300) < agreement, best, rng.integers(0, 7, size=300))
    counts = np.zeros(total.shape, np.int64)
    np.add.at(counts, (np.arange(300), truth), rng.integers(1, 4, size=300))
    expected = _minimised_temperature(total, counts)
    found = _best_temperature(total, counts)
    if 0.26 < expected < 19.0:
        assert found == pytest.approx(expected, rel=1e-7)
    else:
        assert min(abs(found - 0.25), abs(found - 20.0)) < 1e-12
        assert found == pytest.approx(expected, rel=1e-4)
    for start in (0.25, 3.0, 20.0):
        assert _best_temperature(total, counts, start) == pytest.approx(found, rel=1e-9)


def test_statistics_without_held_out_episodes_equal_the_difference() -> None:
    from semkg.recognition import FoldStatistics

    episodes = thesis_episodes()
    fold = calibration_groups(episodes)
    total = FoldStatistics.of(episodes, fold)
    for participant in sorted(set(episodes.participants))[:4]:
        out = np.array([p == participant for p in episodes.participants])
        fast = total.without(episodes.select(out), fold[out])
        reference = total - FoldStatistics.of(episodes.select(out), fold[out])
        kept = FoldStatistics.of(episodes.select(~out), fold[~out])
        for mine, theirs in ((fast, reference), (fast, kept)):
            assert np.array_equal(mine.type_counts, theirs.type_counts)
            assert np.array_equal(mine.size_counts, theirs.size_counts)
            assert np.array_equal(mine.per_action, theirs.per_action)


@pytest.mark.parametrize("typed", [False, True])
def test_observation_index_names_each_distinct_observation_once(typed: bool) -> None:
    from semkg.recognition import ObservationIndex, Observations

    episodes = thesis_episodes()
    index = ObservationIndex.of(episodes, with_types=typed)
    batch = Observations.from_episodes(episodes, with_types=typed)

    def entries(obs: Observations, r: int) -> list[tuple[int, int]]:
        on = obs.row == r
        return list(zip(obs.obj[on].tolist(), obs.kind[on].tolist(), strict=True))

    seen: dict[int, list[tuple[int, int]]] = {}
    for e in range(len(episodes)):
        mine = entries(batch, e)
        code = int(index.codes[e])
        # Equal observations share a code, different ones do not.
        assert seen.setdefault(code, mine) == mine
        assert index.sizes[e] == len(mine)
    assert len(seen) == index.distinct.count < len(episodes)
    codes = np.array(sorted(seen)[::-1], np.intp)
    chosen = index.select(codes)
    assert chosen.count == codes.size
    for r, code in enumerate(codes.tolist()):
        assert entries(chosen, r) == seen[code]
    empty = ObservationIndex.of(episodes.select(np.zeros(len(episodes), bool)), with_types=typed)
    assert empty.codes.size == 0 and empty.select(np.zeros(0, np.intp)).count == 0


def _type_loglik(type_counts: np.ndarray, base: np.ndarray, gamma: float) -> float:
    """The Dirichlet-multinomial log likelihood of the involved types, written
    out over every pair with involved episodes (the type model's objective)."""
    counts = type_counts[..., 1:].astype(np.float64)
    k = counts.sum(axis=-1)
    on = k > 0
    n, m = counts[on], base[..., 1:][on]
    return float(
        (special.gammaln(gamma) - special.gammaln(k[on] + gamma)).sum()
        + (special.gammaln(n + gamma * m) - special.gammaln(gamma * m)).sum()
    )


def _searched_concentration(type_counts: np.ndarray, base: np.ndarray) -> float:
    """The concentration by a bounded search of :func:`_type_loglik` itself."""
    from scipy import optimize

    result = optimize.minimize_scalar(
        lambda log_g: -_type_loglik(type_counts, base, float(np.exp(log_g))),
        bounds=(np.log(1e-2), np.log(1e4)),
        method="bounded",
        options={"xatol": 1e-9},
    )
    return float(np.exp(result.x))


@pytest.mark.parametrize("start", [None, 0.05, 1.0, 300.0])
def test_type_model_started_near_reaches_the_searched_maximum(start: float | None) -> None:
    episodes = thesis_episodes()
    types = episodes.type_counts()
    started = fit_type_model(types, start=start)
    searched = _searched_concentration(types, started.base)
    # Both are the maximum: Newton's method to about 1e-10, the search to its precision.
    assert np.log(started.concentration) == pytest.approx(np.log(searched), abs=1e-7)
    grid = np.exp(
        np.linspace(np.log(started.concentration) - 1e-3, np.log(started.concentration) + 1e-3, 9)
    )
    values = [_type_loglik(types, started.base, g) for g in grid]
    assert int(np.argmax(values)) == 4  # the middle of the grid: a maximum


def test_type_model_at_a_bound_is_the_bound() -> None:
    # Every pair keeps to one type, different from its action's and object's
    # usual ones: the likelihood rises as the concentration falls, to the bound.
    rng = np.random.default_rng(4)
    types = np.zeros((6, 7, 8), np.int64)
    for a in range(6):
        for o in range(7):
            types[a, o, 1 + (a * 7 + o) % 7] = rng.integers(3, 9)
    types[..., 0] = 2
    cold = fit_type_model(types)
    started = fit_type_model(types, start=1.0)
    assert _searched_concentration(types, cold.base) == pytest.approx(1e-2, rel=1e-5)
    assert started.concentration == cold.concentration == 1e-2
    base = cold.base
    assert _type_loglik(types, base, 1e-2) > _type_loglik(types, base, 1.1e-2)


def test_type_model_without_newton_searches_the_bounds(monkeypatch: pytest.MonkeyPatch) -> None:
    """Where Newton's method cannot decide, the bounded search finds the maximum."""
    from semkg import involvement_types

    types = thesis_episodes().type_counts()
    newton = fit_type_model(types)
    monkeypatch.setattr(involvement_types, "_newton_concentration", lambda *args: None)
    searched = fit_type_model(types)
    assert np.log(searched.concentration) == pytest.approx(np.log(newton.concentration), abs=2e-6)


def test_fold_statistics_are_each_folds_own_counts() -> None:
    from semkg.recognition import FoldStatistics, type_cells

    episodes = thesis_episodes()
    fold = calibration_groups(episodes)
    stats = FoldStatistics.of(episodes, fold)
    cells, starts = type_cells(episodes, fold)
    assert np.array_equal(np.diff(starts), episodes.present.sum(axis=1))
    assert cells.size == int(episodes.present.sum())
    for f in stats.folds:
        mine = episodes.select(fold == f)
        # Counted directly from the episodes, not from the cells.
        assert np.array_equal(stats.type_counts[f], mine.type_counts())
        assert np.array_equal(stats.per_action[f], mine.episodes_per_action())
        # Each episode's cells are its present objects, in order.
        first = int(np.flatnonzero(fold == f)[0])
        objects = (cells[starts[first] : starts[first + 1]] // 8) % len(episodes.objects)
        assert objects.tolist() == np.flatnonzero(episodes.present[first]).tolist()


def test_fold_scorers_fitted_together_equal_each_fitted_alone() -> None:
    from semkg.recognition import FoldStatistics, fold_scorers

    episodes = thesis_episodes()
    fold = calibration_groups(episodes)
    stats = FoldStatistics.of(episodes, fold)
    together = fold_scorers(stats, _flat_fold_prior, "episodes")
    assert len(together) >= 2
    for f, scorer in together.items():
        alone = fold_scorers(stats, {f: _flat_fold_prior}, "episodes", folds=[f])[f]
        assert scorer.sizes is not None and alone.sizes is not None
        # The size model's recursion over all folds at once gives each fold's numbers.
        assert np.array_equal(scorer.sizes.correction, alone.sizes.correction)
        assert np.array_equal(scorer.sizes.beyond, alone.sizes.beyond)
        assert np.array_equal(scorer.log_prior, alone.log_prior)


def test_sum_types_is_the_reduction_over_the_chosen_types() -> None:
    from semkg.involvement_types import sum_types

    rng = np.random.default_rng(5)
    counts = rng.integers(0, 1000, (5, 6, 8)).astype(np.int64)
    for types in (range(8), range(1, 8), (4, 5, 6, 7), (1, 3, 5, 7)):
        chosen = list(types)
        assert np.array_equal(sum_types(counts, types), counts[..., chosen].sum(axis=-1))
        as_float = counts.astype(np.float64)
        assert np.array_equal(sum_types(as_float, types), as_float[..., chosen].sum(axis=-1))
    # The input is left as it was.
    before = counts.copy()
    sum_types(counts, (0, 1))
    assert np.array_equal(counts, before)


def test_index_ranges_are_the_ranges_one_after_the_other() -> None:
    from semkg.recognition import index_ranges

    rng = np.random.default_rng(11)
    starts = rng.integers(0, 100, 40)
    lengths = rng.integers(0, 5, 40)
    lengths[[0, 7, 39]] = 0  # empty ranges first, inside and last
    expected = np.concatenate([np.arange(s, s + n) for s, n in zip(starts, lengths, strict=True)])
    np.testing.assert_array_equal(index_ranges(starts, lengths), expected)
    assert index_ranges(starts[:0], lengths[:0]).size == 0
    assert index_ranges(starts[:1], lengths[:1]).size == 0


def test_poisson_binomial_is_the_distribution_of_the_count() -> None:
    """Against every subset of five objects; on the probabilities or, where
    they would underflow (2,000 likely objects), on their logarithms."""
    from itertools import product

    from semkg.recognition import _poisson_binomial_log_space, poisson_binomial_log

    rng = np.random.default_rng(12)
    p = rng.uniform(0.0, 1.0, (3, 5))
    p[0, 0], p[1, :] = 1e-9, 0.999999
    expected = np.zeros((3, 6))
    for involved in product([False, True], repeat=5):
        chosen = np.array(involved)
        expected[:, chosen.sum()] += np.prod(np.where(chosen, p, 1.0 - p), axis=1)
    with np.errstate(divide="ignore"):
        expected_log = np.log(expected[:, :4])
    np.testing.assert_allclose(poisson_binomial_log(p, 3), expected_log, rtol=1e-12)
    np.testing.assert_allclose(_poisson_binomial_log_space(p, 3), expected_log, rtol=1e-12)
    many = np.full((2, 2000), 0.5)
    many[1] = 0.9
    found = poisson_binomial_log(many, 2)
    assert np.all(np.isfinite(found))
    assert found[0, 0] == pytest.approx(2000 * np.log(0.5), rel=1e-12)
    assert found[1, 1] == pytest.approx(np.log(2000 * 0.9) + 1999 * np.log(0.1), rel=1e-12)


@pytest.mark.parametrize("share_typed", [0.0, 0.5, 1.0])
def test_scorer_reading_type_columns_equals_the_whole_table(share_typed: float) -> None:
    """A fold scorer's type terms, computed for the types asked only, are the
    whole table's numbers (names only, mixed, and all typed)."""
    from semkg.involvement_types import _fit_type_factors, _TypeTable, type_probabilities
    from semkg.recognition import DenseColumns

    rng = np.random.default_rng(11)
    types = thesis_episodes().type_counts()
    involved = types[..., 1:].sum(axis=-1)
    involvement = rng.uniform(0.0, 0.95, involved.shape)
    involvement[0, :2] = 0.0  # log 0 = -inf terms stay -inf
    factors, gamma = _fit_type_factors(types)
    lazy = _TypeTable(involvement, involved, types, factors, gamma)
    whole = type_probabilities(involvement, involved, types, fit_type_model(types))
    entries = 60
    obj = rng.integers(0, types.shape[1], entries).astype(np.intp)
    kind = rng.integers(0, 8, entries).astype(np.intp)
    kind[rng.random(entries) >= share_typed] = -1
    for closed in (False, True):
        # Entry by entry, from the tables themselves.
        rows = []
        with np.errstate(divide="ignore"):
            for o, t in zip(obj.tolist(), kind.tolist(), strict=True):
                term = np.log(involvement[:, o]) if t < 0 else np.log(whole[:, o, t])
                rows.append(term - np.log1p(-involvement[:, o]) if closed else term)
        expected = np.array(rows).reshape(entries, -1)
        for source in (whole, lambda: whole, lazy):
            found = DenseColumns(involvement, source).entry_terms(obj, kind, closed_world=closed)
            np.testing.assert_array_equal(found, expected)
    # Once the whole table is made, the scorer reads it.
    columns = DenseColumns(involvement, lazy)
    with np.errstate(divide="ignore"):
        np.testing.assert_array_equal(columns.log_type_table, np.log(whole))
    found = columns.entry_terms(obj, kind, closed_world=True)
    np.testing.assert_array_equal(found, expected)


def test_temperatures_of_shared_counts_equal_those_of_copies() -> None:
    """Both worlds' counts found once when shared: the same temperatures as
    each kind's own copy, and the nonzero cells are np.nonzero's."""
    from semkg.recognition import (
        QUERY_KINDS,
        HeldOutScores,
        _nonzero_cells,
        temperatures_from_scores,
    )

    held = _thesis_held_out()[3]
    assert held.counts[(True, False)] is held.counts[(True, True)]
    copies = HeldOutScores(
        totals=held.totals, counts={kind: held.counts[kind].copy() for kind in QUERY_KINDS}
    )
    assert temperatures_from_scores([held]) == temperatures_from_scores([copies])
    assert temperatures_from_scores([held, held]) == temperatures_from_scores([copies, held])
    for counts in (held.counts[(False, False)], np.zeros((3, 0), np.int64), np.eye(4, 6)):
        found = _nonzero_cells(np.asarray(counts))
        for got, expected in zip(found, np.nonzero(counts), strict=True):
            assert got.tolist() == expected.tolist()


def test_poisson_binomial_is_the_scalar_recursions_numbers() -> None:
    """The vectorised recursion gives, exactly, the numbers of the recursion
    written out with Python floats, action by action and object by object."""
    from semkg.recognition import poisson_binomial_log

    rng = np.random.default_rng(8)
    probability = rng.uniform(0.0, 1.0, (7, 23)) ** 3
    upto = 5
    expected = np.zeros((7, upto + 1))
    for a in range(7):
        dist = [1.0] + [0.0] * upto
        for p in probability[a].tolist():
            for m in range(upto, 0, -1):
                dist[m] = dist[m] * (1.0 - p) + dist[m - 1] * p
            dist[0] = dist[0] * (1.0 - p)
        expected[a] = np.log(dist)
    found = poisson_binomial_log(probability, upto)
    np.testing.assert_array_equal(found, expected)
    assert found.flags.c_contiguous


@pytest.mark.parametrize("block", [1, 40, 1 << 18])
def test_type_cells_are_each_present_objects_cell(
    block: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The cells made a block of episodes at a time are those written out."""
    from semkg import recognition

    monkeypatch.setattr(recognition, "_CELL_BLOCK", block)
    episodes = thesis_episodes()
    fold = calibration_groups(episodes)
    cells, starts = recognition.type_cells(episodes, fold)
    n_actions, n_objects = len(episodes.actions), len(episodes.objects)
    expected, where = [], [0]
    for e in range(len(episodes)):
        for o in np.flatnonzero(episodes.present[e]).tolist():
            in_hand, moved, changed = (int(f) for f in episodes.flags[e, o])
            kind = 4 * in_hand + 2 * moved + changed
            action = int(episodes.action_index[e])
            expected.append(((int(fold[e]) * n_actions + action) * n_objects + o) * 8 + kind)
        where.append(len(expected))
    assert cells.dtype == np.int64
    assert cells.tolist() == expected
    assert starts.tolist() == where
    # Counted a block of episodes at a time: the counts of these cells.
    size = recognition.CALIBRATION_FOLDS * n_actions * n_objects * 8
    given = np.bincount(cells, minlength=size)
    counted = recognition.FoldStatistics.of(episodes, fold)
    assert np.array_equal(given, counted.type_counts.reshape(-1))
    assert counted.type_counts.sum() == len(expected)


def test_size_correction_of_each_observation_is_its_sizes_row() -> None:
    from semkg.recognition import SizeModel

    rng = np.random.default_rng(3)
    model = SizeModel(rng.normal(size=(4, 3)), rng.normal(size=4))
    sizes = np.array([0, 2, 1, 3, 7, 2, 0], np.intp)
    found = model.of(sizes)
    for r, size in enumerate(sizes.tolist()):
        expected = model.correction[:, size] if size <= 2 else model.beyond
        assert found[r].tolist() == expected.tolist()
    assert model.of(np.zeros(0, np.intp)).shape == (0, 4)


def test_observation_indexes_are_each_kinds_own_index() -> None:
    from semkg.recognition import ObservationIndex, observation_indexes

    episodes = thesis_episodes()
    both = observation_indexes(episodes)
    for typed in (False, True):
        alone = ObservationIndex.of(episodes, with_types=typed)
        mine = both[typed]
        for name in ("codes", "sizes", "_starts"):
            assert np.array_equal(getattr(mine, name), getattr(alone, name))
        for name in ("row", "obj", "kind"):
            assert np.array_equal(getattr(mine.distinct, name), getattr(alone.distinct, name))
        assert mine.distinct.count == alone.distinct.count
    assert (both[False].distinct.kind == -1).all()
    assert (both[True].distinct.kind >= 0).all()
