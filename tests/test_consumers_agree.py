"""Every consumer of one fitted KB reports the same label, confidence, mean and
interval per pair: the API, the RDF read back, SPARQL on both engines, the
CLI's JSON, the HTTP answer, the ProbLog export, confounds and evaluation.

Numbers are written as the shortest text that reads back as the same double
(RDF, JSON and ProbLog alike) and re-derived on reading from the same counts
and restored prior, so they should agree to the last bit; ``REL`` leaves
room only for a different order of floating-point operations.
"""

from __future__ import annotations

import json
import re
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from semkg import sparql
from semkg.cli import main
from semkg.confounds import Factor, find_confounds
from semkg.data import thesis_episodes
from semkg.episodes import CRITERIA, EpisodeSet
from semkg.evaluation import cross_validate, fold_labels
from semkg.export import problog_atoms, problog_program
from semkg.kb import KnowledgeBase
from semkg.namespace import SEMKG_IRI
from semkg.rdf import read_kb, write_kb
from semkg.serve import create_app
from semkg.stats import Label

#: Relative tolerance of every comparison of numbers (see the module docstring).
REL = 1e-12
#: Label IRIs of the RDF, by label.
LEVELS = {
    Label.REQUIRED: SEMKG_IRI + "Required",
    Label.OPTIONAL: SEMKG_IRI + "Optional",
    Label.NOT_REQUIRED: SEMKG_IRI + "NotRequired",
}


@dataclass(frozen=True)
class Row:
    """What a consumer reports for one pair."""

    label: Label
    confidence: float
    mean: float
    lower: float
    upper: float


Table = dict[tuple[str, str], Row]


@dataclass(frozen=True)
class Fitted:
    kb: KnowledgeBase
    path: Path
    episodes: EpisodeSet


@pytest.fixture(
    scope="module",
    params=[
        ("bayes", "hierarchical"),
        ("bayes", "uniform"),
        ("thesis", "hierarchical"),
        ("thesis", "uniform"),
    ],
    ids=lambda p: "-".join(p),
)
def fitted(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Fitted:
    rule, prior = request.param
    episodes = thesis_episodes()
    kb = KnowledgeBase(rule=rule, prior=prior).fit(episodes)
    path = write_kb(kb, tmp_path_factory.mktemp("agree") / "kb.ttl")
    return Fitted(kb, path, episodes)


def _reference(kb: KnowledgeBase) -> Table:
    """The KB's own per-pair numbers, through :meth:`KnowledgeBase.pair`."""
    table: Table = {}
    for action in kb.actions:
        for obj in kb.objects:
            p = kb.pair(action, obj)
            table[(action, obj)] = Row(p.label, p.confidence, p.mean, *p.interval)
    return table


def _from_objects_for(kb: KnowledgeBase) -> Table:
    table: Table = {}
    for action in kb.actions:
        for o in kb.objects_for(action).objects:
            table[(action, o.object)] = Row(o.label, o.confidence, o.mean, *o.interval)
    return table


def _from_json(action: str, payload: dict) -> Iterator[tuple[tuple[str, str], Row]]:
    for o in payload["objects"]:
        lower, upper = o["interval"]
        row = Row(Label(o["label"]), o["confidence"], o["mean"], lower, upper)
        yield (action, o["object"]), row


def _assert_same(got: Table, expected: Table, consumer: str) -> None:
    assert got.keys() == expected.keys(), consumer
    for pair, want in expected.items():
        have = got[pair]
        assert have.label is want.label, (consumer, pair, have.label, want.label)
        for field in ("confidence", "mean", "lower", "upper"):
            assert getattr(have, field) == pytest.approx(getattr(want, field), rel=REL, abs=0), (
                consumer,
                pair,
                field,
            )


def test_the_reference_is_scipy_s_beta_for_one_pair(fitted: Fitted) -> None:
    # 12 of 30 episodes involve the board in "cut the apple" (all of them in hand).
    kb = fitted.kb
    i, j = kb.action_index("cut the apple"), kb.object_index("board")
    counts = kb.counts_
    n, k = int(counts.episodes[i, j]), int(counts.involved[i, j])
    assert (n, k) == (30, 12)
    a0, b0 = float(kb.prior_alpha_[i, j]), float(kb.prior_beta_[i, j])
    if kb.prior == "uniform":
        assert (a0, b0) == (1.0, 1.0)
    ref = stats.beta(a0 + k, b0 + n - k)
    regions = [ref.sf(0.9), ref.cdf(0.9) - ref.cdf(0.3), ref.cdf(0.3)]
    row = _reference(kb)[("cut the apple", "board")]
    assert row.mean == pytest.approx(ref.mean(), rel=REL)
    assert (row.lower, row.upper) == pytest.approx(ref.interval(0.95), rel=1e-10)
    # Optional under both rules: 12/30 lies between 0.3 and 0.9 (thesis), and
    # the middle region holds the most mass (bayes); its confidence is that mass.
    assert row.label is Label.OPTIONAL
    assert int(np.argmax(regions)) == 1
    assert row.confidence == pytest.approx(regions[1], rel=1e-10)


def test_api_views_agree(fitted: Fitted) -> None:
    kb = fitted.kb
    reference = _reference(kb)
    _assert_same(_from_objects_for(kb), reference, "objects_for")
    records = {
        (r["action"], r["object"]): Row(
            Label(r["label"]), r["confidence"], r["mean"], *r["interval"]
        )
        for r in kb.to_records()
    }
    _assert_same(records, reference, "to_records")
    # the arrays behind them
    for (action, obj), row in reference.items():
        i, j = kb.action_index(action), kb.object_index(obj)
        assert int(kb.labels_[i, j]) == row.label.code
        assert kb.confidence_[i, j] == row.confidence


def test_rdf_read_back_agrees(fitted: Fitted) -> None:
    back = read_kb(fitted.path)
    assert back.equals(fitted.kb)
    _assert_same(_reference(back), _reference(fitted.kb), "read_kb(write_kb(kb))")


@pytest.mark.parametrize("engine", ["oxigraph", "rdflib"])
def test_sparql_objects_for_action_agrees(fitted: Fitted, engine: str) -> None:
    store = sparql.open_kb(fitted.path, engine=engine)
    by_iri = {iri: label for label, iri in LEVELS.items()}
    got: Table = {}
    for action in fitted.kb.actions:
        rows = sparql.run(store, "objects_for_action", actionLabel=action, all=True).rows
        # the query's order is objects_for's
        assert [r["objectLabel"] for r in rows] == [
            o.object for o in fitted.kb.objects_for(action).objects
        ]
        for r in rows:
            got[(action, r["objectLabel"])] = Row(
                by_iri[r["level"]], r["confidence"], r["mean"], r["lower"], r["upper"]
            )
    _assert_same(got, _reference(fitted.kb), f"objects_for_action.rq ({engine})")


def test_cli_json_agrees(fitted: Fitted, capsys: pytest.CaptureFixture[str]) -> None:
    got: Table = {}
    for action in fitted.kb.actions:
        argv = ["query", "objects-for", action, "--kb", str(fitted.path), "--format", "json"]
        assert main(argv) == 0
        payload = json.loads(capsys.readouterr().out)
        assert payload["action"] == action and payload["rule"] == fitted.kb.rule
        got.update(_from_json(action, payload))
    _assert_same(got, _reference(fitted.kb), "semkg query objects-for --format json")


def test_http_objects_agrees(fitted: Fitted) -> None:
    with warnings.catch_warnings():
        # Starlette asks for httpx2 on import; the client works as it is.
        warnings.simplefilter("ignore")
        from starlette.testclient import TestClient

    got: Table = {}
    # The app's lifespan loads the KB (and starts its one SPARQL worker).
    with TestClient(create_app(fitted.path, workers=1)) as client:
        for action in fitted.kb.actions:
            response = client.get("/objects", params={"action": action})
            assert response.status_code == 200, response.text
            got.update(_from_json(action, response.json()))
    _assert_same(got, _reference(fitted.kb), "HTTP /objects")


def test_problog_export_agrees(fitted: Fitted) -> None:
    kb = fitted.kb
    program = problog_program(kb)
    action_of = dict(zip(problog_atoms(kb.actions), kb.actions, strict=True))
    object_of = dict(zip(problog_atoms(kb.objects), kb.objects, strict=True))
    requires = {
        (action_of[a], object_of[o]): float(p)
        for p, a, o in re.findall(r"^([0-9.]+)::requires\((\w+), (\w+)\)\.$", program, re.M)
    }
    levels = {
        (action_of[a], object_of[o]): Label(level)
        for a, o, level in re.findall(r"^level\((\w+), (\w+), (\w+)\)\.$", program, re.M)
    }
    reference = _reference(kb)
    assert requires.keys() == levels.keys() == reference.keys()
    for pair, row in reference.items():
        # ProbLog holds the posterior mean and the label (no confidence or interval).
        assert requires[pair] == pytest.approx(row.mean, rel=REL), pair
        assert levels[pair] is row.label, pair


def test_confounds_agree(fitted: Fitted) -> None:
    kb, episodes = fitted.kb, fitted.episodes
    reference = _reference(kb)
    confounds = find_confounds(kb)
    assert confounds, "the thesis study has pairs that vary across setups and participants"
    for c in confounds:
        assert c.label is reference[(c.action, c.object)].label, c
    if kb.prior != "uniform":
        return  # a hierarchical prior refitted on fewer episodes is another prior
    # label_without is the label a KB of the same settings gives without the
    # top group's episodes of that action.
    values = {Factor.SCENE: episodes.scenes, Factor.PARTICIPANT: episodes.participants}
    action_names = np.asarray(episodes.actions, dtype=object)[episodes.action_index]
    checked = 0
    for c in confounds:
        if c.rest_episodes == 0:
            continue
        groups = set(c.group.split("+"))
        group = np.isin(np.asarray(values[c.by], dtype=object), list(groups))
        keep = ~((action_names == c.action) & group)
        rest = KnowledgeBase(**kb.get_params()).fit(episodes.select(keep.tolist()).counts())
        without = rest.pair(c.action, c.object)
        assert (without.episodes, without.involved) == (c.rest_episodes, c.rest_involved), c
        assert without.label is c.label_without, c
        assert without.confidence == pytest.approx(c.confidence_without, rel=REL), c
        checked += 1
    assert checked >= 10


def test_evaluation_labels_agree(fitted: Fitted) -> None:
    kb, episodes = fitted.kb, fitted.episodes
    result = cross_validate(KnowledgeBase(**kb.get_params()), episodes, groups="scene")
    folds = fold_labels(episodes, groups="scene")
    # Required-object precision and recall, recomputed from the labels of KBs
    # fitted through the public path: the thesis rule's (Algorithm 2, on
    # counts) and the bayes rule's with the estimator's other parameters.
    hits = {"bayes": np.zeros(3), "thesis": np.zeros(3)}
    involved = episodes.involved
    for f in range(int(folds.max()) + 1):
        test = folds == f
        train = episodes.select((~test).tolist())
        held = episodes.select(test.tolist())
        labels = {
            "bayes": KnowledgeBase(**{**kb.get_params(), "rule": "bayes"}).fit(train).labels_,
            "thesis": KnowledgeBase(rule="thesis").fit(train.counts()).labels_,
        }
        actual = involved[test]
        for rule, table in labels.items():
            predicted = (table[held.action_index] == Label.REQUIRED.code) & held.present
            hits[rule] += [(predicted & actual).sum(), predicted.sum(), actual.sum()]
    scores = {r.rule: r for r in result.required}
    for rule, (tp, predicted, actual) in hits.items():
        assert predicted > 0 and actual > 0
        assert scores[rule].precision == pytest.approx(tp / predicted, rel=REL), rule
        assert scores[rule].recall == pytest.approx(tp / actual, rel=REL), rule


def test_thesis_labels_follow_the_counts_alone(fitted: Fitted) -> None:
    # What evaluation relies on: the thesis rule's labels depend on the counts
    # only, not on the prior nor on whether episodes or counts were given.
    if fitted.kb.rule != "thesis":
        pytest.skip("thesis rule only")
    from_counts = KnowledgeBase(rule="thesis", prior="jeffreys").fit(fitted.kb.counts_)
    np.testing.assert_array_equal(from_counts.labels_, fitted.kb.labels_)
    # and they are the exact integer rule on the criterion counts
    counts = fitted.kb.counts_
    n = counts.episodes
    best = np.max([counts.criterion(c) for c in CRITERIA], axis=0)
    required = (best * 10 >= 9 * n) & (n > 0)
    not_required = (counts.involved * 10 <= 3 * n) & ~required
    expected = np.where(required, 0, np.where(not_required, 2, 1))
    np.testing.assert_array_equal(fitted.kb.labels_, expected)
