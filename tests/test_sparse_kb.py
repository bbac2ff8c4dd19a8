"""The sparse layout answers exactly as the dense one (property tests)."""

from __future__ import annotations

import pickle
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from semkg import KnowledgeBase
from semkg.data import thesis_episodes
from semkg.errors import ParameterError
from semkg.kb import _DENSE_VIEWS
from semkg.pairs import COUNT_NAMES, PairCounts

SETTINGS = dict(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def pair_tables(draw: st.DrawFn) -> PairCounts:
    """Count tables with some pairs never seen (no row), as count tables give them."""
    n_actions = draw(st.integers(1, 5))
    n_objects = draw(st.integers(1, 7))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    keep = rng.random((n_actions, n_objects)) < draw(st.floats(0.2, 1.0))
    keep[:, 0] |= ~keep.any(axis=1)  # every action has an episode
    rows, cols = np.nonzero(keep)
    n = rng.integers(1, 12, rows.size)
    k_c = np.stack([rng.binomial(n, rng.random(rows.size)) for _ in range(3)])
    involved = np.minimum(n, np.maximum(k_c.max(axis=0), k_c.sum(axis=0) // 2))
    counts = {
        "episodes": n,
        "in_hand": k_c[0],
        "moved": k_c[1],
        "state_changed": k_c[2],
        "involved": involved,
    }
    return PairCounts.from_arrays(
        tuple(f"action {i}" for i in range(n_actions)),
        tuple(f"object {j}" for j in range(n_objects)),
        rows,
        cols,
        counts,
    )


@st.composite
def settings_of(draw: st.DrawFn, names: PairCounts) -> dict[str, Any]:
    params: dict[str, Any] = {
        "rule": draw(st.sampled_from(["bayes", "thesis"])),
        "prior": draw(st.sampled_from(["hierarchical", "uniform", "jeffreys", "2,5"])),
    }
    if draw(st.booleans()):
        params["required"] = draw(st.sampled_from([0.6, 0.9]))
        params["not_required"] = draw(st.sampled_from([0.1, 0.3]))
    if draw(st.booleans()):
        a = draw(st.integers(0, len(names.actions) - 1))
        o = draw(st.integers(0, len(names.objects) - 1))
        params["pseudo_counts"] = {(names.actions[a], names.objects[o]): (3.0, 0.5)}
    return params


def _fit_both(data: Any, **params: Any) -> tuple[KnowledgeBase, KnowledgeBase]:
    dense = KnowledgeBase(layout="dense", **params).fit(data)
    sparse = KnowledgeBase(layout="sparse", **params).fit(data)
    assert (dense.layout_, sparse.layout_) == ("dense", "sparse")
    return dense, sparse


def _assert_same_answers(dense: KnowledgeBase, sparse: KnowledgeBase, rng: Any) -> None:
    assert dense.actions == sparse.actions and dense.objects == sparse.objects
    for action in dense.actions:
        assert dense.objects_for(action) == sparse.objects_for(action)
        assert dense.objects_for(action, limit=2, offset=1) == sparse.objects_for(
            action, limit=2, offset=1
        )
        for obj in dense.objects:
            assert dense.pair(action, obj) == sparse.pair(action, obj)
    for _ in range(4):
        size = int(rng.integers(1, len(dense.objects) + 1))
        chosen = [str(o) for o in rng.choice(dense.objects, size, replace=False)]
        for closed in (False, True):
            mine, theirs = (kb.actions_for(chosen, closed_world=closed) for kb in (dense, sparse))
            assert [s.action for s in mine.actions] == [s.action for s in theirs.actions]
            for a, b in zip(mine.actions, theirs.actions, strict=True):
                assert b.probability == pytest.approx(a.probability, rel=1e-12, abs=1e-300)
                assert b.log_score == pytest.approx(a.log_score, rel=1e-12)
                assert a.required_missing == b.required_missing
        typed = {o: "110" for o in chosen}
        mine, theirs = (kb.actions_for(typed) for kb in (dense, sparse))
        for a, b in zip(mine.actions, theirs.actions, strict=True):
            assert b.log_score == pytest.approx(a.log_score, rel=1e-12)
        assert dense.thesis_actions_for(chosen) == sparse.thesis_actions_for(chosen)
    assert dense.nonzero_pseudo_counts() == sparse.nonzero_pseudo_counts()
    assert dense.equals(sparse) and sparse.equals(dense)


@settings(**SETTINGS)
@given(data=st.data())
def test_sparse_answers_every_question_as_dense_does(data: st.DataObject) -> None:
    table = data.draw(pair_tables())
    params = data.draw(settings_of(table))
    dense, sparse = _fit_both(table, **params)
    _assert_same_answers(dense, sparse, np.random.default_rng(0))
    # Without touching an (A, O) array: the sparse KB answered from its pairs.
    assert not _DENSE_VIEWS & set(vars(sparse))
    # Its (A, O) views, built on request, are the dense KB's arrays.
    for name in ("labels_", "confidence_", "mean_", "lower_", "upper_", "masses_"):
        assert np.array_equal(getattr(dense, name), getattr(sparse, name)), name
    assert np.array_equal(dense.episodes_needed_, sparse.episodes_needed_)
    assert np.array_equal(dense.involvement_probability_, sparse.involvement_probability_)
    assert dense.to_records() == sparse.to_records()


@pytest.mark.parametrize("prior", ["hierarchical", "uniform"])
def test_sparse_fitted_on_episodes_equals_dense(prior: str) -> None:
    dense, sparse = _fit_both(thesis_episodes(), prior=prior)
    assert sparse.temperatures_ == dense.temperatures_
    _assert_same_answers(dense, sparse, np.random.default_rng(1))


def test_stored_pairs_are_those_with_evidence_or_pseudo_counts() -> None:
    table = thesis_episodes().counts()
    pairs = PairCounts.from_table(table)
    dropped = pairs.take(np.flatnonzero(np.arange(len(pairs)) % 3 != 0))
    kb = KnowledgeBase(layout="sparse", pseudo_counts={("cut the apple", "pen"): (1.0, 4.0)}).fit(
        dropped
    )
    stored = set(zip(kb.pair_counts_.action.tolist(), kb.pair_counts_.object.tolist(), strict=True))
    seen = set(zip(dropped.action.tolist(), dropped.object.tolist(), strict=True))
    pen = (kb.action_index("cut the apple"), kb.object_index("pen"))
    assert stored == seen | {pen}


def test_an_unseen_pair_is_its_prior() -> None:
    table = thesis_episodes().counts()
    pairs = PairCounts.from_table(table)
    dropped = pairs.take(np.flatnonzero(np.arange(len(pairs)) % 2 == 0))
    kb = KnowledgeBase(layout="sparse").fit(dropped)
    i, j = next(
        (i, j)
        for i in range(len(kb.actions))
        for j in range(len(kb.objects))
        if kb.pair_counts_.find(np.array([i]), np.array([j]))[0] < 0
    )
    summary = kb.pair(kb.actions[i], kb.objects[j])
    prior = kb.hierarchical_prior_
    assert prior is not None
    mean = 1.0 / (
        1.0 + np.exp(-(prior.intercept + prior.action_effects[i] + prior.object_effects[j]))
    )
    assert summary.episodes == 0 and summary.involved == 0
    assert summary.mean == pytest.approx(mean, rel=1e-12)
    assert summary.alpha == pytest.approx(prior.concentration * mean, rel=1e-12)
    from scipy import stats

    beta = stats.beta(summary.alpha, summary.beta)
    masses = (beta.sf(0.9), beta.cdf(0.9) - beta.cdf(0.3), beta.cdf(0.3))
    assert summary.masses == pytest.approx(masses, rel=1e-9)
    assert summary.label.code == int(np.argmax(masses))


def test_partial_fit_of_a_sparse_kb_pools_counts() -> None:
    pairs = PairCounts.from_table(thesis_episodes().counts())
    first = pairs.take(np.arange(0, len(pairs), 2))
    second = pairs.take(np.arange(1, len(pairs), 2))
    pooled = KnowledgeBase(layout="sparse").fit(first).partial_fit(second)
    whole = KnowledgeBase(layout="sparse").fit(pairs)
    assert pooled.equals(whole)
    assert pooled.objects_for("cut the apple") == whole.objects_for("cut the apple")


def test_a_sparse_kb_pickles() -> None:
    pairs = PairCounts.from_table(thesis_episodes().counts())
    kb = KnowledgeBase(layout="sparse").fit(pairs.take(np.arange(0, len(pairs), 2)))
    copy = pickle.loads(pickle.dumps(kb))
    assert copy.layout_ == "sparse"
    assert copy.actions_for(["knife"], closed_world=True) == kb.actions_for(
        ["knife"], closed_world=True
    )


def test_auto_layout_picks_sparse_for_large_mostly_empty_tables() -> None:
    rng = np.random.default_rng(3)
    n_actions, n_objects, m = 200, 10_000, 20_000
    keys = rng.choice(n_actions * n_objects, m, replace=False)
    n = rng.integers(1, 5, m)
    counts = {name: np.zeros(m, np.int64) for name in COUNT_NAMES}
    counts["episodes"] = n
    counts["involved"] = counts["in_hand"] = rng.binomial(n, 0.3)
    table = PairCounts.from_arrays(
        [f"a{i}" for i in range(n_actions)],
        [f"o{j}" for j in range(n_objects)],
        keys // n_objects,
        keys % n_objects,
        counts,
    )
    kb = KnowledgeBase(prior="uniform").fit(table)
    assert kb.layout_ == "sparse"
    small = KnowledgeBase().fit(thesis_episodes())
    assert small.layout_ == "dense"
    answer = kb.objects_for("a3", limit=5)
    assert answer.total == n_objects and len(answer.objects) == 5
    assert sum(n for _, n in answer.label_counts or ()) == n_objects


def test_layout_must_be_known() -> None:
    with pytest.raises(ParameterError, match="layout must be one of"):
        KnowledgeBase(layout="packed").fit(thesis_episodes())


def test_dense_views_of_a_huge_sparse_kb_are_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    import semkg.kb as kb_module

    pairs = PairCounts.from_table(thesis_episodes().counts())
    kb = KnowledgeBase(layout="sparse").fit(pairs)
    monkeypatch.setattr(kb_module, "DENSE_VIEW_PAIRS", 10)
    with pytest.raises(ParameterError, match="too many for"):
        _ = kb.labels_
    # Its own questions still answer.
    assert kb.objects_for("cut the apple").with_label("required")


def test_a_trusted_read_takes_the_recorded_totals(
    tmp_path: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    from semkg import read_kb, write_kb
    from semkg.sparse import SparseColumns

    pairs = PairCounts.from_table(thesis_episodes().counts())
    kb = KnowledgeBase(layout="sparse").fit(pairs.take(np.arange(0, len(pairs), 2)))
    path = tmp_path / "kb.nt"
    write_kb(kb, path)
    checked = read_kb(path)

    def refuse(self: SparseColumns) -> None:
        raise AssertionError("a trusted read recomputed the totals over every pair")

    monkeypatch.setattr(SparseColumns, "_totals", refuse)
    trusted = read_kb(path, trust=True)
    assert trusted.equals(checked)
    for closed in (False, True):
        mine, theirs = (
            k.actions_for(["knife", "apple"], closed_world=closed) for k in (trusted, kb)
        )
        for a, b in zip(mine.actions, theirs.actions, strict=True):
            assert a.action == b.action
            assert a.log_score == pytest.approx(b.log_score, rel=1e-12)


def test_pairs_listed_twice_sum_exactly() -> None:
    big = 2**53
    counts = {name: np.array([big, 1, 5], np.int64) for name in COUNT_NAMES}
    pairs = PairCounts.from_arrays(
        ["a", "b"], ["x", "y"], np.array([1, 1, 0]), np.array([0, 0, 1]), counts
    )
    assert pairs.action.tolist() == [0, 1] and pairs.object.tolist() == [1, 0]
    assert pairs.episodes.tolist() == [5, big + 1]
    assert (pairs + pairs).episodes.tolist() == [10, 2 * big + 2]


def test_actions_for_gives_the_most_probable_first_on_request() -> None:
    kb = KnowledgeBase().fit(thesis_episodes())
    whole = kb.actions_for(["knife", "apple"], closed_world=True)
    top = kb.actions_for(["knife", "apple"], closed_world=True, limit=2)
    assert top.actions == whole.actions[:2]
    assert top.total == len(kb.actions) and whole.total is None
    assert top.to_dict()["total"] == len(kb.actions) and "total" not in whole.to_dict()
    with pytest.raises(ParameterError, match="limit must be at least 1"):
        kb.actions_for(["knife"], limit=0)


@pytest.mark.parametrize(
    "changes",
    [{"rule": "thesis"}, {"required": 0.6, "not_required": 0.1}, {"credible": 0.5},
     {"prior": "9,1"}],
)  # fmt: skip
def test_parameters_set_after_fit_change_nothing_until_the_next_fit(
    changes: dict[str, Any],
) -> None:
    pairs = PairCounts.from_table(thesis_episodes().counts())
    dropped = pairs.take(np.flatnonzero(np.arange(len(pairs)) % 2 == 0))
    dense, sparse = _fit_both(dropped)
    for kb in (dense, sparse):
        for name, value in changes.items():
            setattr(kb, name, value)
    for action in dense.actions:
        for obj in dense.objects:
            assert dense.pair(action, obj) == sparse.pair(action, obj)
    for closed in (False, True):
        mine, theirs = (
            kb.actions_for(["knife", "pen"], closed_world=closed) for kb in (dense, sparse)
        )
        assert [a.required_missing for a in mine.actions] == [
            a.required_missing for a in theirs.actions
        ]


def test_pair_counts_refuse_unsorted_or_broken_arrays() -> None:
    counts = {name: np.array([4, 4]) for name in COUNT_NAMES}
    names = {"actions": ("a", "b"), "objects": ("x", "y")}
    with pytest.raises(ValueError, match="sorted by action then object"):
        PairCounts(**names, action=np.array([1, 0]), object=np.array([1, 0]), **counts)
    with pytest.raises(ValueError, match="outside its names"):
        PairCounts(**names, action=np.array([0, 2]), object=np.array([0, 0]), **counts)
    with pytest.raises(ValueError, match="one entry per pair"):
        PairCounts(**names, action=np.array([0]), object=np.array([0]), **counts)
    fine = PairCounts.from_arrays(
        ("a", "b"), ("x", "y"), np.array([1, 0]), np.array([1, 0]), counts
    )
    assert fine.action.tolist() == [0, 1] and fine.episodes.dtype == np.int64


def test_a_sparse_kb_shows_in_a_notebook_without_dense_arrays() -> None:
    pairs = PairCounts.from_table(thesis_episodes().counts())
    dropped = pairs.take(np.flatnonzero(np.arange(len(pairs)) % 2 == 0))
    dense, sparse = _fit_both(dropped)
    assert sparse._repr_html_() == dense._repr_html_()
    assert not _DENSE_VIEWS & set(vars(sparse))


def test_stored_pairs_completed_in_blocks_are_completed_alike(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from semkg import stats

    episodes = thesis_episodes()
    whole = KnowledgeBase(layout="sparse").fit(episodes).pairs_
    monkeypatch.setattr(stats, "COMPLETE_BLOCK", 3)  # many blocks, the last one short
    blocked = KnowledgeBase(layout="sparse").fit(episodes).pairs_
    assert whole is not None and blocked is not None and len(whole.alpha) > 6
    for name in ("lower", "upper", "episodes_needed"):
        np.testing.assert_array_equal(getattr(blocked, name), getattr(whole, name), err_msg=name)
    assert np.isfinite(blocked.lower).all() and (blocked.episodes_needed > 0).any()
