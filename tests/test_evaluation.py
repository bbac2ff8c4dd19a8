"""Tests of semkg.evaluation: cross-validated recognition and calibration."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from semkg.data import thesis_episodes
from semkg.episodes import EpisodeSet
from semkg.errors import ParameterError
from semkg.evaluation import (
    POSTERIOR_METHODS,
    Evaluation,
    Method,
    action_calibration,
    calibration,
    cross_validate,
    fold_labels,
    top_k_credit,
)
from semkg.kb import KnowledgeBase
from semkg.recognition import Observations

from .crafted import substitutes_study


@pytest.fixture(scope="module")
def thesis_result() -> Evaluation:
    return cross_validate(KnowledgeBase(), thesis_episodes(), groups="participant")


def test_thesis_leave_one_participant_out(thesis_result: Evaluation) -> None:
    r = thesis_result
    assert (r.episodes, r.actions, r.objects, r.folds) == (150, 5, 11, 10)
    closed_world = r.action(Method.NAMES_CLOSED)
    assert closed_world.top1 > r.action(Method.ALGORITHM3).top1 > r.action(Method.MAJORITY).top1
    # balanced actions: the majority baseline is chance
    assert r.action(Method.MAJORITY).top1 == pytest.approx(0.2)
    assert r.action(Method.MAJORITY).top3 == pytest.approx(0.6)
    assert r.predictions == 150 * 11
    assert 0.0 <= r.brier < 0.05 and 0.0 <= r.ece < 0.1
    assert sum(b.count for b in r.reliability) == r.predictions
    first = r.to_dict()["action_recognition"][0]
    assert first["method"] == "names_open"
    assert {"top1", "top3", "log_loss", "brier", "ece"} <= set(first)
    for method in POSTERIOR_METHODS:
        scores = r.action(method)
        assert 0 <= scores.ece <= 1 and scores.log_loss > 0 and 0 <= scores.brier <= 2
        assert sum(b.count for b in scores.reliability) == r.episodes


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("typed", [False, True])
def test_cross_validation_is_actions_for(typed: bool, closed: bool) -> None:
    """Every held-out episode's posterior in cross_validate is what
    kb.actions_for answers for that episode's objects (to 1e-9)."""
    episodes = substitutes_study()
    train = np.array([i % 4 != 0 for i in range(len(episodes))])
    template = KnowledgeBase(prior="uniform", action_prior="uniform")
    result = cross_validate(template, episodes, groups=["train" if t else "test" for t in train])
    assert result.folds == 2
    # Refit the fold that holds the test episodes out and ask actions_for.
    method = {
        (False, False): Method.NAMES_OPEN,
        (False, True): Method.NAMES_CLOSED,
        (True, False): Method.TYPES_OPEN,
        (True, True): Method.TYPES_CLOSED,
    }[(typed, closed)]
    kb = KnowledgeBase(**template.get_params()).fit(episodes.select(train))
    held = episodes.select(~train)
    batch = Observations.from_episodes(held, with_types=typed)
    batch_posterior = np.exp(kb.action_log_posterior(batch, closed_world=closed))
    hits = []
    for e in range(len(held)):
        involved = np.flatnonzero(held.involved[e])
        observed: dict[str, str] | list[str]
        if typed:
            observed = {
                held.objects[j]: "".join("1" if f else "0" for f in held.flags[e, j])
                for j in involved
            }
        else:
            observed = [held.objects[j] for j in involved]
        answer = kb.actions_for(observed, closed_world=closed)
        by_action = {a.action: a.probability for a in answer.actions}
        np.testing.assert_allclose(
            [by_action[a] for a in kb.actions], batch_posterior[e], rtol=1e-9, atol=1e-15
        )
        hits.append(answer.best == held.actions[held.action_index[e]])
    # cross_validate's top-1 over the held-out fold is the same as asking actions_for
    # (ties aside, which the substitutes study does not have).
    test_scores = cross_validate(
        template, episodes, split=None, groups=["train" if t else "test" for t in train]
    )
    assert test_scores.action(method).top1 == pytest.approx(
        (
            np.mean(hits) * (~train).sum()
            + _train_fold_hits(template, episodes, train, typed, closed)
        )
        / len(episodes)
    )


def _train_fold_hits(
    template: KnowledgeBase,
    episodes: EpisodeSet,
    train: np.ndarray,
    typed: bool,
    closed: bool,
) -> float:
    """Top-1 hits on the other fold (the 'train' group held out), by actions_for."""
    kb = KnowledgeBase(**template.get_params()).fit(episodes.select(~train))
    held = episodes.select(train)
    batch = Observations.from_episodes(held, with_types=typed)
    posterior = kb.action_log_posterior(batch, closed_world=closed)
    return float((posterior.argmax(axis=1) == held.action_index).sum())


def test_cross_validate_passes_every_parameter_to_the_folds() -> None:
    episodes = thesis_episodes()
    flat = cross_validate(KnowledgeBase(prior="uniform", rule="thesis"), episodes, groups="scene")
    fitted = cross_validate(KnowledgeBase(), episodes, groups="scene")
    assert flat.action(Method.NAMES_OPEN).log_loss != fitted.action(Method.NAMES_OPEN).log_loss
    with pytest.raises(ParameterError, match="KnowledgeBase template"):
        cross_validate(episodes, KnowledgeBase())  # type: ignore[arg-type]


def test_split_column() -> None:
    episodes = substitutes_study()
    labels = tuple("train" if i % 3 else "test" for i in range(len(episodes)))
    with_split = EpisodeSet(**{**episodes.__dict__, "splits": labels})
    result = cross_validate(KnowledgeBase(), with_split, split="split")
    assert result.folds == 1 and result.groups == "split:split"
    assert result.episodes == sum(1 for x in labels if x == "test")
    with pytest.raises(ParameterError, match="'train'"):
        cross_validate(KnowledgeBase(), episodes, split="split")
    with pytest.raises(ParameterError, match="split column"):
        cross_validate(KnowledgeBase(), with_split, split="kitchen")


def test_action_calibration_of_known_forecasts() -> None:
    p = np.array([[0.9, 0.1], [0.6, 0.4], [0.5, 0.5]])
    log_loss, brier, _, table = action_calibration(p, np.array([0, 1, -1]), bins=2)
    assert log_loss == pytest.approx(-(np.log(0.9) + np.log(0.4) + np.log(1e-15)) / 3)
    assert brier == pytest.approx((0.02 + 0.72 + 0.5) / 3)
    assert sum(b.count for b in table) == 3


def test_top_k_credit_splits_ties() -> None:
    scores = np.array([[3.0, 2.0, 2.0, 2.0], [1.0, 1.0, 0.0, 0.0]])
    assert top_k_credit(scores, np.array([2, 1]), 1).tolist() == [0.0, 0.5]
    assert top_k_credit(scores, np.array([2, 1]), 3).tolist() == pytest.approx([2 / 3, 1.0])
    assert top_k_credit(scores, np.array([-1, 0]), 3).tolist() == [0.0, 1.0]


def test_calibration_of_a_perfect_and_a_bad_forecaster() -> None:
    rng = np.random.default_rng(0)
    p = rng.uniform(size=20_000)
    y = rng.uniform(size=p.size) < p
    brier, ece, table = calibration(p, y)
    assert ece < 0.02 and len(table) == 10
    assert brier == pytest.approx(np.mean((p - y) ** 2))
    _, bad, _ = calibration(np.full(100, 0.9), np.zeros(100, bool))
    assert bad == pytest.approx(0.9)


def test_folds() -> None:
    episodes = thesis_episodes()
    labels = fold_labels(episodes, groups="participant")
    assert len(set(labels.tolist())) == 10
    five = fold_labels(episodes, groups="participant", folds=5, seed=1)
    assert len(set(five.tolist())) == 5
    # a participant's episodes stay together
    for p in set(episodes.participants):
        rows = [i for i, q in enumerate(episodes.participants) if q == p]
        assert len(set(five[rows].tolist())) == 1
    assert (five == fold_labels(episodes, groups="participant", folds=5, seed=1)).all()
    with pytest.raises(ParameterError, match="two groups"):
        fold_labels(episodes.select(np.array(episodes.participants) == "p01"))
    with pytest.raises(ParameterError):
        fold_labels(episodes, groups="kitchen")
    with pytest.raises(ParameterError):
        fold_labels(episodes, folds=1)


def _flattened(value: object) -> list[float]:
    """Every number of a nested result, in order (strings are skipped)."""
    if isinstance(value, dict):
        return [x for v in value.values() for x in _flattened(v)]
    if isinstance(value, list):
        return [x for v in value for x in _flattened(v)]
    return [float(value)] if isinstance(value, (int, float)) else []


@pytest.mark.parametrize(
    ("params", "groups"),
    [
        ({}, "participant"),
        ({}, "scene"),
        ({"prior": "uniform", "action_prior": "uniform"}, "participant"),
        ({"pseudo_counts": {("cut the apple", "knife"): (3.0, 1.0)}}, "episode"),
    ],
)
def test_fold_kbs_from_counts_made_once_equal_a_fit_per_fold(
    params: dict[str, Any], groups: str
) -> None:
    from semkg.evaluation import FoldFitter

    episodes = thesis_episodes()
    fitter = FoldFitter(params, episodes)
    fold = fold_labels(episodes, groups=groups, folds=5 if groups == "episode" else None)
    hierarchical = "prior" not in params
    for f in range(int(fold.max()) + 1):
        test = fold == f
        fast = fitter.fit(test)
        reference = KnowledgeBase(**params).fit(episodes.select(~test))
        if hierarchical:
            # The fold's prior search starts from the fit on all episodes, and
            # a calibration fold holding the held-out group is fitted once for
            # all groups: the same maxima to the fits' tolerance, not the same
            # last digits.
            assert fast.hierarchical_prior_ is not None
            assert reference.hierarchical_prior_ is not None
            assert _prior_objective(fast, episodes.select(~test)) == pytest.approx(
                _prior_objective(reference, episodes.select(~test)), rel=1e-9
            )
            rtol = 1e-4
            fast_t, reference_t = fast.temperatures_.to_dict(), reference.temperatures_.to_dict()
            for kind in ("names_open", "names_closed", "types_open", "types_closed"):
                assert fast_t[kind] == pytest.approx(reference_t[kind], rel=1e-4)
            fast.temperatures_ = reference.temperatures_  # compared above
            posterior_rtol = rtol
        else:
            rtol = 1e-12
            # The calibration folds' type models start from the fold KB's and
            # stop within 1e-10 of the maximum (the KB's own search, within
            # 1e-6): the typed temperatures agree to that tolerance.
            fast_t, reference_t = fast.temperatures_.to_dict(), reference.temperatures_.to_dict()
            for kind in ("names_open", "names_closed"):
                assert fast_t[kind] == reference_t[kind]
            for kind in ("types_open", "types_closed"):
                assert fast_t[kind] == pytest.approx(reference_t[kind], rel=1e-6)
            fast.temperatures_ = reference.temperatures_  # compared above
            posterior_rtol = 1e-6
        assert fast.equals(reference)  # settings and evidence
        assert np.array_equal(fast.labels_, reference.labels_)
        np.testing.assert_allclose(fast.mean_, reference.mean_, rtol=rtol, atol=0)
        for typed in (False, True):
            batch = Observations.from_episodes(episodes.select(test), with_types=typed)
            # By names, a flat prior's posteriors are the reference's to rounding.
            close = posterior_rtol if typed or rtol > 1e-6 else 1e-12
            for closed in (False, True):
                np.testing.assert_allclose(
                    np.exp(fast.action_log_posterior(batch, closed_world=closed)),
                    np.exp(reference.action_log_posterior(batch, closed_world=closed)),
                    rtol=close,
                    atol=1e-12 if close < 1e-6 else 1e-5,
                )


def _prior_objective(kb: KnowledgeBase, episodes: EpisodeSet) -> float:
    """The penalised marginal likelihood the prior fit maximises, at *kb*'s prior."""
    from semkg.hierarchy import EFFECT_SCALE, _Likelihood

    prior = kb.hierarchical_prior_
    assert prior is not None
    counts = episodes.counts()
    rows, cols = np.nonzero(counts.episodes > 0)
    likelihood = _Likelihood(
        rows,
        cols,
        counts.involved[rows, cols].astype(np.float64),
        counts.episodes[rows, cols].astype(np.float64),
        counts.shape,
        EFFECT_SCALE,
    )
    x = np.concatenate(
        [
            [prior.intercept],
            prior.action_effects,
            prior.object_effects,
            [np.log(prior.concentration)],
        ]
    )
    return likelihood(x)[0]


def test_cross_validate_equals_the_reference_fit_per_fold(
    monkeypatch: pytest.MonkeyPatch, thesis_result: Evaluation
) -> None:
    from semkg import evaluation

    def refit(self: evaluation.FoldFitter, test: np.ndarray) -> KnowledgeBase:
        return KnowledgeBase(**self.params).fit(self.episodes.select(~test))

    monkeypatch.setattr(evaluation.FoldFitter, "fit", refit)
    reference = cross_validate(KnowledgeBase(), thesis_episodes(), groups="participant")
    # Each fold's prior search starts from the fit on all episodes: the same
    # maximum to the fit's tolerance, every figure the same to 1e-4.
    np.testing.assert_allclose(
        _flattened(thesis_result.to_dict()),
        _flattened(reference.to_dict()),
        rtol=1e-4,
        atol=1e-8,
    )


def test_the_bayes_rows_are_bayes_labels_whatever_the_estimator_rule() -> None:
    # A thesis-rule estimator's labels_ are thesis labels; the "bayes" precision
    # and recall must still score the bayes rule's labels of the same posteriors.
    episodes = thesis_episodes()
    scores = {
        rule: {
            r.rule: (r.precision, r.recall)
            for r in cross_validate(
                KnowledgeBase(rule=rule, prior="uniform"), episodes, groups="scene"
            ).required
        }
        for rule in ("bayes", "thesis")
    }
    assert scores["thesis"] == scores["bayes"]
    assert scores["bayes"]["bayes"] != scores["bayes"]["thesis"]


@pytest.mark.parametrize("groups", ["participant", "scene"])
def test_thesis_labels_are_those_of_a_thesis_rule_fit(groups: str) -> None:
    from semkg.evaluation import _thesis_labels

    episodes = thesis_episodes()
    fold = fold_labels(episodes, groups=groups)
    for f in range(int(fold.max()) + 1):
        counts = episodes.select(fold != f).counts()
        reference = KnowledgeBase(rule="thesis", prior="uniform").fit(counts).labels_
        assert np.array_equal(_thesis_labels(counts), reference)


def test_algorithm3_scores_count_matched_then_required_objects() -> None:
    from semkg.evaluation import _algorithm3_scores
    from semkg.stats import Label

    rng = np.random.default_rng(2)
    labels = rng.choice([lab.code for lab in Label], size=(4, 9)).astype(np.int8)
    involved = (rng.random((30, 9)) < 0.3).astype(np.float64)
    scores = _algorithm3_scores(involved, labels)
    for e in range(30):
        for a in range(4):
            on = involved[e] > 0
            matched = int(np.isin(labels[a, on], [Label.REQUIRED.code, Label.OPTIONAL.code]).sum())
            required = int((labels[a, on] == Label.REQUIRED.code).sum())
            assert scores[e, a] == (matched * 10 + required if matched else -1.0)


@pytest.mark.parametrize(
    ("params", "groups"),
    [({}, "participant"), ({"prior": "uniform", "rule": "thesis"}, "scene")],
)
def test_folds_in_worker_processes_give_exactly_the_serial_result(
    params: dict[str, Any], groups: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    import json

    from semkg import evaluation

    if not evaluation._can_fork():
        pytest.skip("no worker processes here")
    episodes = thesis_episodes()
    seen: list[tuple[int, int]] = []
    serial = cross_validate(KnowledgeBase(**params), episodes, groups=groups, jobs=1)
    # Folds fitted in this process are counted: with workers, none may be.
    here: list[int] = []
    fold_outcome = evaluation._fold_outcome

    def counted(*args: object) -> object:
        here.append(1)
        return fold_outcome(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(evaluation, "_fold_outcome", counted)
    parallel = cross_validate(
        KnowledgeBase(**params),
        episodes,
        groups=groups,
        jobs=3,
        progress=lambda done, total: seen.append((done, total)),
    )
    assert here == []
    # Byte for byte: the same numbers to the last bit (NaN included).
    assert json.dumps(parallel.to_dict()) == json.dumps(serial.to_dict())
    assert seen[0] == (0, parallel.folds) and seen[-1] == (parallel.folds, parallel.folds)
    assert [done for done, _ in seen] == sorted(done for done, _ in seen)


def test_jobs_must_be_a_positive_whole_number() -> None:
    for jobs in (0, -1, 1.5, True):
        with pytest.raises(ParameterError, match="jobs"):
            cross_validate(KnowledgeBase(), thesis_episodes(), jobs=jobs)  # type: ignore[arg-type]


def test_default_jobs_is_one_while_another_thread_runs() -> None:
    # A forked worker could wait forever on a lock another thread held.
    import threading

    from semkg.evaluation import default_jobs

    release = threading.Event()
    waiting = threading.Thread(target=release.wait, daemon=True)
    waiting.start()
    try:
        assert default_jobs() == 1
    finally:
        release.set()
        waiting.join()


def test_newton_fits_give_the_figures_of_lbfgs_fits(
    monkeypatch: pytest.MonkeyPatch, thesis_result: Evaluation
) -> None:
    """The cross-validation with every hierarchical prior searched by L-BFGS
    alone (the plain search, stopped at the same tolerances) gives the same
    figures to the tolerances' reach: Newton's method changes how the
    maxima are found, not which."""
    from semkg import hierarchy

    monkeypatch.setattr(hierarchy, "_NEWTON_CELLS", 0)
    plain = cross_validate(KnowledgeBase(), thesis_episodes(), groups="participant")
    for fast, slow in zip(thesis_result.action_scores, plain.action_scores, strict=True):
        assert (fast.top1, fast.top3) == (slow.top1, slow.top3)
        for name in ("log_loss", "brier", "ece"):
            a, b = getattr(fast, name), getattr(slow, name)
            assert (np.isnan(a) and np.isnan(b)) or a == pytest.approx(b, rel=1e-4, abs=1e-5)
    assert thesis_result.required == plain.required
    assert thesis_result.brier == pytest.approx(plain.brier, rel=1e-6)
