"""KnowledgeBase: fitting, the thesis's table, partial_fit, the two questions."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from semkg.data import thesis_episodes
from semkg.episodes import CountTable
from semkg.errors import NotFittedError, ParameterError, UnknownNameError
from semkg.kb import KnowledgeBase
from semkg.priors import parse_prior
from semkg.stats import DecisionRule, Label, Thresholds

from .conftest import write


def _fig4_7(path: Path) -> dict[tuple[str, str], str]:
    with path.open(encoding="utf-8") as handle:
        return {(r["action"], r["object"]): r["label"] for r in csv.DictReader(handle)}


def test_thesis_rule_reproduces_every_cell_of_fig4_7(fig4_6: Path, fig4_7: Path) -> None:
    expected = _fig4_7(fig4_7)
    assert len(expected) == 55
    for source in (fig4_6, thesis_episodes()):
        kb = KnowledgeBase(rule="thesis").fit(source)
        got = {(a, o): kb.label(a, o).value for a, o in expected}
        assert got == expected


def test_bayes_rule_on_the_thesis_study(thesis_kb: KnowledgeBase) -> None:
    assert thesis_kb.objects_for("cut the apple").with_label("required") == ("knife", "apple")
    assert thesis_kb.objects_for("cut the apple").with_label("optional") == ("board",)
    # 9 of 30: the thesis says not required (exactly on 70 %); the posterior is undecided.
    jar = thesis_kb.pair("light the candle", "jar")
    assert jar.label is Label.OPTIONAL and jar.undecided and jar.episodes_needed > 0
    # 28 of 30: required by the thesis, required but undecided under bayes.
    paper = thesis_kb.pair("write something down", "paper")
    assert paper.label is Label.REQUIRED and paper.undecided


def test_numbers_of_a_pair_match_scipy(thesis_kb: KnowledgeBase) -> None:
    board = thesis_kb.pair("cut the apple", "board")
    ref = stats.beta(1 + 12, 1 + 18)
    assert board.alpha == 13 and board.beta == 19
    assert math.isclose(board.mean, ref.mean(), rel_tol=1e-12)
    assert np.allclose(board.interval, ref.interval(0.95), rtol=1e-12)
    assert math.isclose(board.masses[0], ref.sf(0.9), rel_tol=1e-9, abs_tol=1e-15)
    assert math.isclose(board.masses[2], ref.cdf(0.3), rel_tol=1e-12)
    assert board.confidence == max(board.masses)


def test_partial_fit_equals_fit_on_everything() -> None:
    episodes = thesis_episodes()
    by_scene = [
        episodes.select([s == scene for s in episodes.scenes])
        for scene in ("setup1", "setup2", "setup3")
    ]
    whole = KnowledgeBase().fit(episodes)
    piecewise = KnowledgeBase()
    for part in by_scene:
        piecewise.partial_fit(part)
    assert piecewise.equals(whole)
    for name in (
        "labels_",
        "confidence_",
        "masses_",
        "mean_",
        "lower_",
        "upper_",
        "episodes_needed_",
    ):
        np.testing.assert_array_equal(getattr(piecewise, name), getattr(whole, name))
    assert len(piecewise.episodes_) == 150
    counts_only = (
        KnowledgeBase()
        .fit(by_scene[0].counts())
        .partial_fit(by_scene[1])
        .partial_fit(by_scene[2].counts())
    )
    assert counts_only.episodes_ is None
    # The same posteriors and labels; not an equal KB: without episodes it
    # knows no involvement types and no calibrated temperatures.
    for name in ("labels_", "confidence_", "mean_", "lower_", "upper_"):
        np.testing.assert_array_equal(getattr(counts_only, name), getattr(whole, name))
    assert not counts_only.equals(whole)
    assert counts_only.type_counts_ is None and counts_only.temperatures_.source == "none"


def test_partial_fit_adds_new_actions_and_objects() -> None:
    first = CountTable(
        ("cut",),
        ("knife",),
        np.array([[10]]),
        np.array([[9]]),
        np.array([[9]]),
        np.array([[0]]),
        np.array([[9]]),
    )
    second = CountTable(
        ("write",),
        ("pen",),
        np.array([[5]]),
        np.array([[5]]),
        np.array([[5]]),
        np.array([[0]]),
        np.array([[5]]),
    )
    kb = KnowledgeBase().fit(first).partial_fit(second)
    assert kb.actions == ("cut", "write") and kb.objects == ("knife", "pen")
    assert kb.pair("cut", "pen").episodes == 0
    assert kb.pair("write", "pen").involved == 5


def _expected_posterior(kb: KnowledgeBase, log_likelihood: np.ndarray, temperature: float) -> dict:
    """The posterior the module docs of semkg.recognition state, computed by hand."""
    per_action = np.array(
        [
            len([e for e in range(len(kb.episodes_)) if kb.episodes_.action_index[e] == i])
            for i in range(len(kb.actions))
        ],
        float,
    )
    score = (np.log(per_action / per_action.sum()) + log_likelihood) / temperature
    return dict(zip(kb.actions, np.exp(score - np.logaddexp.reduce(score)), strict=False))


def _poisson_binomial(p: np.ndarray) -> np.ndarray:
    """``(A, O + 1)`` P(m objects involved) under independence, by direct convolution."""
    dist = np.zeros((p.shape[0], p.shape[1] + 1))
    dist[:, 0] = 1.0
    for j in range(p.shape[1]):
        q = p[:, j : j + 1]
        moved = np.zeros_like(dist)
        moved[:, 1:] = dist[:, :-1] * q
        dist = dist * (1 - q) + moved
    return dist


def _presence(kb: KnowledgeBase) -> np.ndarray:
    n_a = np.bincount(kb.episodes_.action_index, minlength=len(kb.actions))
    return (kb.counts_.episodes + 0.5) / (n_a[:, None] + 1.0)


def test_actions_for_is_the_tempered_normalised_product(thesis_kb: KnowledgeBase) -> None:
    answer = thesis_kb.actions_for(["pen", "paper"])
    assert answer.best == "write something down"
    assert math.isclose(sum(a.probability for a in answer.actions), 1.0)
    p = _presence(thesis_kb) * thesis_kb.mean_
    pen, paper = thesis_kb.object_index("pen"), thesis_kb.object_index("paper")
    expected = _expected_posterior(
        thesis_kb, np.log(p[:, pen] * p[:, paper]), thesis_kb.temperatures_.names_open
    )
    for score in answer.actions:
        assert math.isclose(score.probability, expected[score.action], rel_tol=1e-12)
    assert thesis_kb.actions_for(["glass", "jar"]).best == "refill the glass"
    cut = next(a for a in answer.actions if a.action == "cut the apple")
    assert cut.required_missing == ("knife", "apple")


def test_closed_world_multiplies_the_absence_of_every_other_object(
    thesis_kb: KnowledgeBase,
) -> None:
    closed = thesis_kb.actions_for(["jar"], closed_world=True)
    p = _presence(thesis_kb) * thesis_kb.mean_
    jar = thesis_kb.object_index("jar")
    others = [j for j in range(len(thesis_kb.objects)) if j != jar]
    log_likelihood = np.log(p[:, jar]) + np.log1p(-p[:, others]).sum(axis=1)
    # ... and the size term: how often one object alone is involved (semkg.recognition).
    counts = thesis_kb.size_counts_
    independent = _poisson_binomial(p)
    n_a = counts.sum(axis=1)
    seen = (counts[:, 1] + independent[:, 1]) / (n_a + 1.0)
    log_likelihood = log_likelihood + np.log(seen) - np.log(independent[:, 1])
    expected = _expected_posterior(thesis_kb, log_likelihood, thesis_kb.temperatures_.names_closed)
    for score in closed.actions:
        assert math.isclose(score.probability, expected[score.action], rel_tol=1e-9)
    open_best = thesis_kb.actions_for(["jar"]).actions[0]
    assert closed.best == open_best.action == "refill the glass"


def test_actions_for_with_involvement_types() -> None:
    kb = KnowledgeBase().fit(thesis_episodes())
    by_code = kb.actions_for({"knife": "110", "apple": "001"})
    by_flags = kb.actions_for(
        {"knife": {"in_hand": True, "moved": True}, "apple": {"state_changed": True}}
    )
    assert by_code == by_flags and by_code.best == "cut the apple"
    # The types are evidence: a knife picked up and carried vs only its name.
    names = kb.actions_for(["knife"])
    assert kb.actions_for({"knife": "110"}).actions != names.actions
    # P(type | a, o) sums to one over the eight types, type 000 is 1 - p.
    np.testing.assert_allclose(kb.type_probability_.sum(axis=2), 1.0, rtol=1e-12)
    np.testing.assert_allclose(kb.type_probability_[..., 0], 1 - kb.involvement_probability_)
    with pytest.raises(ParameterError, match="three digits"):
        kb.actions_for({"knife": "11"})
    with pytest.raises(ParameterError, match="not involved"):
        kb.actions_for({"knife": "000"})
    with pytest.raises(ParameterError, match="at least one object"):
        kb.actions_for({})


def test_unseen_pairs_borrow_strength_from_the_kb() -> None:
    """A pair with no episode gets the hierarchical prior's mean, not 0.5."""
    episodes = thesis_episodes()
    # Drop every episode of "cut the apple" in which the TV was present:
    # the TV was then never seen with that action.
    tv = episodes.objects.index("TV")
    cut = episodes.actions.index("cut the apple")
    keep = ~((episodes.action_index == cut) & episodes.present[:, tv])
    kb = KnowledgeBase().fit(episodes.select(keep))
    pair = kb.pair("cut the apple", "TV")
    assert pair.episodes == 0 and pair.mean < 0.2
    flat = KnowledgeBase(prior="uniform").fit(episodes.select(keep)).pair("cut the apple", "TV")
    assert flat.mean == 0.5
    prior = kb.hierarchical_prior_
    assert prior is not None and prior.concentration > 0
    assert pair.alpha == pytest.approx(prior.alpha()[cut, kb.object_index("TV")], rel=1e-12)


def test_thesis_algorithms_two_and_three(thesis_kb: KnowledgeBase) -> None:
    required, optional = thesis_kb.thesis_objects_for("cut the apple")
    assert required == ("knife", "apple") and optional == ("board",)
    matches = thesis_kb.thesis_actions_for(["glass", "jar"])
    assert matches[0].action == "refill the glass" and matches[0].matched == 2
    assert [m.action for m in thesis_kb.thesis_actions_for(["candle"])] == []


def test_unknown_names_suggest_the_nearest(thesis_kb: KnowledgeBase) -> None:
    with pytest.raises(UnknownNameError, match=r"unknown object 'kinfe'; did you mean 'knife'"):
        thesis_kb.objects_for("cut the apple") and thesis_kb.actions_for(["kinfe"])
    with pytest.raises(UnknownNameError, match="did you mean 'cut the apple'"):
        thesis_kb.objects_for("cut")
    assert thesis_kb.objects_for("Cut_The_Apple").action == "cut the apple"
    assert thesis_kb.objects_for("CutTheApple").action == "cut the apple"


def test_not_fitted_and_bad_parameters() -> None:
    with pytest.raises(NotFittedError):
        KnowledgeBase().objects_for("x")
    with pytest.raises(ParameterError, match="rule"):
        KnowledgeBase(rule="vote").fit(thesis_episodes())
    with pytest.raises(ParameterError, match="prior"):
        KnowledgeBase(prior="flat").fit(thesis_episodes())
    with pytest.raises(ParameterError, match="not_required"):
        KnowledgeBase(not_required=0.95).fit(thesis_episodes())
    with pytest.raises(ParameterError, match="at least one object"):
        KnowledgeBase().fit(thesis_episodes()).actions_for([])


def test_pseudo_counts_move_the_posterior_and_are_overridden(tmp_path: Path) -> None:
    path = write(tmp_path / "prior.csv", "action,object,alpha,beta\nrefill the glass,glass,20,0\n")
    plain = KnowledgeBase(prior="uniform").fit(thesis_episodes())
    informed = KnowledgeBase(prior="uniform", pseudo_counts=path).fit(thesis_episodes())
    assert plain.label("refill the glass", "glass") is Label.OPTIONAL
    glass = informed.pair("refill the glass", "glass")
    assert glass.alpha == 1 + 20 + 21 and glass.beta == 1 + 9
    assert informed.nonzero_pseudo_counts() == {("refill the glass", "glass"): (20.0, 0.0)}
    # Under the hierarchical prior the pseudo-counts add to the pair's fitted prior.
    hierarchical = KnowledgeBase(pseudo_counts=path).fit(thesis_episodes())
    i, j = hierarchical.action_index("refill the glass"), hierarchical.object_index("glass")
    assert hierarchical.posterior_.alpha[i, j] == pytest.approx(
        hierarchical.hierarchical_prior_.alpha()[i, j] + 20 + 21, rel=1e-12
    )
    with pytest.raises(UnknownNameError, match="pseudo-counts"):
        KnowledgeBase(pseudo_counts={("refill the glas", "glass"): (1.0, 1.0)}).fit(
            thesis_episodes()
        )


def test_jeffreys_prior_and_records(thesis_kb: KnowledgeBase) -> None:
    kb = KnowledgeBase(prior="jeffreys").fit(thesis_episodes())
    assert kb.pair("cut the apple", "knife").alpha == 30.5
    records = thesis_kb.to_records()
    assert len(records) == 55
    # actions outer, objects inner, each record the pair's own summary
    order = [(a, o) for a in thesis_kb.actions for o in thesis_kb.objects]
    assert [(r["action"], r["object"]) for r in records] == order
    assert records == [thesis_kb.pair(a, o).to_dict() for a, o in order]
    board = records[order.index(("cut the apple", "board"))]
    assert (board["label"], board["alpha"], board["beta"]) == ("optional", 13.0, 19.0)
    assert board["interval"] == pytest.approx(list(stats.beta(13, 19).interval(0.95)), rel=1e-10)


def test_settings_are_parameters_and_old_names_warn() -> None:
    kb = KnowledgeBase(rule="thesis", prior="jeffreys", required=0.85, decisive=0.7)
    # usable before fit: they read the constructor's arguments, not learned state
    assert kb.decision_rule is DecisionRule.THESIS
    assert kb.flat_prior == parse_prior("jeffreys") and kb.prior_name == "jeffreys"
    assert kb.thresholds == Thresholds(required=0.85, not_required=0.3, decisive=0.7)
    assert KnowledgeBase().flat_prior is None  # the hierarchical prior
    with pytest.raises(ParameterError, match="rule must be"):
        _ = KnowledgeBase(rule="bayesian").decision_rule
    for old, new in (
        ("rule_", "decision_rule"),
        ("prior_", "flat_prior"),
        ("thresholds_", "thresholds"),
    ):
        with pytest.warns(DeprecationWarning, match=f"KnowledgeBase.{new}"):
            assert getattr(kb, old) == getattr(kb, new)


def test_a_fitted_kb_pickles_and_answers_the_same() -> None:
    import pickle

    kb = KnowledgeBase().fit(thesis_episodes())
    back = pickle.loads(pickle.dumps(kb))
    assert back.equals(kb)
    asked = {"knife": "110", "apple": "001"}
    for closed_world in (False, True):
        assert back.actions_for(asked, closed_world=closed_world) == kb.actions_for(
            asked, closed_world=closed_world
        )
    assert "not fitted" in repr(pickle.loads(pickle.dumps(KnowledgeBase())))


@pytest.mark.parametrize("rule", ["bayes", "thesis"])
def test_intervals_and_episodes_to_decide_computed_on_access_are_those_of_the_fit(
    rule: str,
) -> None:
    import pickle

    from semkg.episodes import CRITERIA
    from semkg.stats import decide

    kb = KnowledgeBase(layout="dense", rule=rule, decisive=0.95).fit(thesis_episodes())
    assert "lower_" not in vars(kb)  # not computed by the fit
    counts = kb.counts_
    eager = decide(
        counts.involved,
        counts.episodes,
        np.stack([counts.criterion(c) for c in CRITERIA], axis=-1),
        (kb.prior_alpha_, kb.prior_beta_),
        DecisionRule(rule),
        kb.thresholds,
        criterion_prior=(kb.prior_alpha_ - kb.pseudo_alpha_, kb.prior_beta_ - kb.pseudo_beta_),
    )
    kb.decisive = 0.5  # a parameter set after the fit: the fit's thresholds count
    again = pickle.loads(pickle.dumps(kb))
    for got in (kb, again):
        np.testing.assert_array_equal(got.lower_, eager.lower)
        np.testing.assert_array_equal(got.upper_, eager.upper)
        np.testing.assert_array_equal(got.episodes_needed_, eager.episodes_needed)
    assert (eager.episodes_needed > 0).any() and np.isfinite(eager.lower).all()
