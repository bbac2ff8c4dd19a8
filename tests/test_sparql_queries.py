"""Every shipped query on the thesis KB: expected rows, and the Python API's answers."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats
from scipy.special import logsumexp

from semkg import sparql
from semkg.cli import main
from semkg.data import thesis_episodes
from semkg.errors import QueryError
from semkg.kb import KnowledgeBase
from semkg.namespace import DEFAULT_KB_BASE, SEMKG_IRI
from semkg.rdf import write_kb

ENGINES = ["rdflib", "oxigraph"]
REQUIRED = SEMKG_IRI + "Required"
OPTIONAL = SEMKG_IRI + "Optional"


@pytest.fixture(scope="module", params=ENGINES)
def store(request: pytest.FixtureRequest, thesis_kb: KnowledgeBase) -> sparql.Backend:
    return sparql.open_kb(thesis_kb, engine=request.param)


def test_objects_for_action_rows(store: sparql.Backend) -> None:
    rows = sparql.run(store, "objects_for_action", actionLabel="cut the apple", all=True).rows
    assert rows[0] == {
        "object": DEFAULT_KB_BASE + "Knife",
        "objectLabel": "knife",
        "level": REQUIRED,
        "confidence": pytest.approx(0.9618479575523053),
        "mean": 0.96875,
        "lower": pytest.approx(stats.beta(31, 1).ppf(0.025)),
        "upper": pytest.approx(stats.beta(31, 1).ppf(0.975)),
        "episodes": 30,
        "involved": 30,
        "undecided": False,
    }
    assert [r["objectLabel"] for r in rows[:3]] == ["knife", "apple", "board"]
    assert rows[2]["level"] == OPTIONAL
    assert len(rows) == 11


@pytest.mark.parametrize("action", ["cut the apple", "light the candle", "write something down"])
def test_objects_for_action_equals_the_api(
    store: sparql.Backend, thesis_kb: KnowledgeBase, action: str
) -> None:
    rows = sparql.run(store, "objects_for_action", actionLabel=action, all=True).rows
    api = thesis_kb.objects_for(action).objects
    assert [r["objectLabel"] for r in rows] == [o.object for o in api]
    for row, obj in zip(rows, api, strict=False):
        assert (
            row["level"]
            == SEMKG_IRI
            + {"required": "Required", "optional": "Optional", "not_required": "NotRequired"}[
                obj.label.value
            ]
        )
        assert (row["confidence"], row["mean"]) == (obj.confidence, obj.mean)
        assert (row["lower"], row["upper"]) == obj.interval
        assert (row["episodes"], row["involved"], row["undecided"]) == (
            obj.episodes,
            obj.involved,
            obj.undecided,
        )


@pytest.mark.parametrize(
    "action", ["cut the apple", "light the candle", "write something down", "turn on the TV"]
)
def test_relevant_objects_are_the_full_answer_without_the_decided_tail(
    store: sparql.Backend, action: str
) -> None:
    everything = sparql.run(store, "objects_for_action", actionLabel=action, all=True).rows
    relevant = sparql.run(store, "relevant_objects_for_action", actionLabel=action).rows
    kept = [r for r in everything if r["level"] != SEMKG_IRI + "NotRequired" or r["undecided"]]
    assert relevant == tuple(kept)
    assert 0 < len(relevant) < len(everything)
    # objects_for_action at its default answers the same rows.
    assert sparql.run(store, "objects_for_action", actionLabel=action).rows == relevant
    assert sparql.run(store, "objects_for_action", actionLabel=action, all=False).rows == relevant


def test_relevant_objects_keep_undecided_not_required_pairs(store: sparql.Backend) -> None:
    # "light the candle" x jar is undecided; whatever its label, it is listed.
    rows = sparql.run(store, "relevant_objects_for_action", actionLabel="light the candle").rows
    assert "jar" in [r["objectLabel"] for r in rows]
    assert sparql.run(store, "relevant_objects_for_action", actionLabel="unicorn").rows == ()


def _check_ranking(
    rows: tuple[dict, ...], api_kb: KnowledgeBase, objects: list[str], closed: bool
) -> None:
    api = api_kb.actions_for(objects, closed_world=closed)
    assert [r["actionLabel"] for r in rows] == [a.action for a in api.actions]
    scores = np.array([r["logScore"] for r in rows])
    np.testing.assert_allclose(scores, [a.log_score for a in api.actions], rtol=1e-12, atol=1e-12)
    probability = np.exp(scores - logsumexp(scores))
    np.testing.assert_allclose(probability, [a.probability for a in api.actions], rtol=1e-9)
    assert {r["matched"] for r in rows} == {len(set(objects))}


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize(
    "objects", [["pen", "paper"], ["knife"], ["lighter", "candle", "jar"], ["remote", "TV", "TV"]]
)
def test_actions_for_objects_equals_the_api(
    store: sparql.Backend, thesis_kb: KnowledgeBase, objects: list[str], closed: bool
) -> None:
    rows = sparql.run(store, "actions_for_objects", objectLabel=objects, closedWorld=closed).rows
    _check_ranking(rows, thesis_kb, objects, closed)


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize(
    "settings",
    [
        {"action_prior": "episodes"},
        {"rule": "thesis", "prior": "jeffreys"},
        {"taxonomy": str(Path(__file__).parent / "data" / "taxonomy.csv")},
    ],
)
def test_actions_for_objects_other_settings(engine: str, settings: dict) -> None:
    kb = KnowledgeBase(**settings).fit(thesis_episodes())
    store = sparql.open_kb(kb, engine=engine)
    for closed in (False, True):
        rows = sparql.run(
            store, "actions_for_objects", objectLabel=["glass", "jar"], closedWorld=closed
        ).rows
        _check_ranking(rows, kb, ["glass", "jar"], closed)


def test_actions_for_unknown_object_gives_no_rows(store: sparql.Backend) -> None:
    assert sparql.run(store, "actions_for_objects", objectLabel=["pen", "unicorn"]).rows == ()


def test_relation_between_objects_rows(store: sparql.Backend) -> None:
    rows = sparql.run(
        store, "relation_between_objects", objectALabel="knife", objectBLabel="apple"
    ).rows
    assert len(rows) == 1
    assert rows[0]["actionLabel"] == "cut the apple"
    assert (rows[0]["levelA"], rows[0]["levelB"]) == (REQUIRED, REQUIRED)
    assert rows[0]["jointMean"] == pytest.approx(0.96875**2)
    assert (
        sparql.run(store, "relation_between_objects", objectALabel="knife", objectBLabel="TV").rows
        == ()
    )


def test_undecided_pairs_rows(store: sparql.Backend, thesis_kb: KnowledgeBase) -> None:
    rows = sparql.run(store, "undecided_pairs").rows
    expected = sorted(
        (float(thesis_kb.confidence_[i, j]), thesis_kb.actions[i], thesis_kb.objects[j])
        for i, j in zip(*np.nonzero(thesis_kb.undecided_), strict=False)
    )
    assert [(r["confidence"], r["actionLabel"], r["objectLabel"]) for r in rows] == expected
    assert [(r["actionLabel"], r["objectLabel"]) for r in rows] == [
        ("light the candle", "jar"),
        ("write something down", "paper"),
    ]
    assert rows[0]["episodesToDecide"] == thesis_kb.pair("light the candle", "jar").episodes_needed


def test_required_objects_for_action_rows(store: sparql.Backend, thesis_kb: KnowledgeBase) -> None:
    for action in thesis_kb.actions:
        rows = sparql.run(store, "required_objects_for_action", actionLabel=action).rows
        assert sorted(r["objectLabel"] for r in rows) == sorted(
            thesis_kb.objects_for(action).with_label("required")
        )
    rows = sparql.run(store, "required_objects_for_action", actionLabel="cut the apple").rows
    assert [r["objectLabel"] for r in rows] == ["apple", "knife"]


def test_kb_summary_row(store: sparql.Backend) -> None:
    (row,) = sparql.run(store, "kb_summary").rows
    assert row == {
        "actions": 5,
        "objects": 11,
        "pairs": 55,
        "required": 7,
        "optional": 3,
        "notRequired": 45,
        "undecided": 2,
        "rule": "bayes",
        "priorModel": "uniform",
        "priorAlpha": 1.0,
        "priorBeta": 1.0,
        "episodeCount": 150,
    }


def test_confident_pairs_use_the_extension_functions(
    store: sparql.Backend, thesis_kb: KnowledgeBase
) -> None:
    rows = sparql.run(store, "confident_pairs", rate=0.8, credibility=0.95).rows
    alpha, beta = thesis_kb.posterior_.alpha, thesis_kb.posterior_.beta
    sf = stats.beta(alpha, beta).sf(0.8)
    assert len(rows) == int((sf >= 0.95).sum()) == 7
    for row in rows:
        i, j = (
            thesis_kb.action_index(row["actionLabel"]),
            thesis_kb.object_index(row["objectLabel"]),
        )
        assert row["probability"] == pytest.approx(sf[i, j], rel=1e-12)
        assert row["median"] == pytest.approx(
            stats.beta(alpha[i, j], beta[i, j]).median(), rel=1e-10
        )
    assert len(sparql.run(store, "confident_pairs", rate=0.95, credibility=0.99).rows) == 0


@pytest.mark.parametrize("function", ["betaSF", "betaCDF", "betaPPF"])
def test_extension_functions_match_scipy(store: sparql.Backend, function: str) -> None:
    text = (
        "PREFIX semkg: <https://w3id.org/semkg/ontology#>\n"
        f"SELECT ?v WHERE {{ BIND (semkg:{function}(2.5, 4.0, 0.3) AS ?v) }}"
    )
    (row,) = store.select(text).rows
    expected = {
        "betaSF": stats.beta(2.5, 4).sf(0.3),
        "betaCDF": stats.beta(2.5, 4).cdf(0.3),
        "betaPPF": stats.beta(2.5, 4).ppf(0.3),
    }[function]
    assert row["v"] == pytest.approx(expected, rel=1e-12)
    # An invalid argument is an expression error: unbound (Oxigraph) or, as
    # rdflib does for any error in a lone BIND, no row.
    assert all(r["v"] is None for r in store.select(text.replace("2.5", "-1.0")).rows)


def test_backends_give_identical_rows(thesis_kb: KnowledgeBase) -> None:
    backends = [sparql.open_kb(thesis_kb, engine=e) for e in ENGINES]
    for name, params in [
        ("objects_for_action", {"actionLabel": "refill the glass"}),
        ("actions_for_objects", {"objectLabel": ["glass"], "closedWorld": True}),
        ("kb_summary", {}),
        ("undecided_pairs", {}),
    ]:
        first, second = (sparql.run(b, name, **params).rows for b in backends)
        assert sparql.rows_equal(first, second, rel=1e-12), name


def test_bad_query_text_is_a_query_error(store: sparql.Backend) -> None:
    with pytest.raises(QueryError):
        store.select("SELECT ?x WHERE { ?x ")
    with pytest.raises(QueryError, match="SELECT and ASK"):
        store.select("CONSTRUCT { ?s ?p ?o } WHERE { ?s ?p ?o }")
    assert store.select("ASK { ?s ?p ?o }").boolean is True


def test_file_backends_pick_an_engine(thesis_kb: KnowledgeBase, tmp_path: Path) -> None:
    for suffix in (".ttl", ".nt", ".jsonld", ".rdf"):
        path = write_kb(thesis_kb, tmp_path / f"kb{suffix}")
        for engine in ("auto", "oxigraph"):
            rows = sparql.run(sparql.open_kb(path, engine=engine), "kb_summary").rows
            assert rows[0]["pairs"] == 55
    assert sparql.open_kb(tmp_path / "kb.ttl").name == "rdflib"
    assert sparql.run(tmp_path / "kb.nt", "kb_summary").rows[0]["objects"] == 11


def test_cli_sparql(
    thesis_kb: KnowledgeBase, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    kb = write_kb(thesis_kb, tmp_path / "kb.ttl")
    assert (
        main(
            [
                "sparql",
                "actions_for_objects",
                "--kb",
                str(kb),
                "--param",
                "objectLabel=pen,paper",
                "--format",
                "json",
            ]
        )
        == 0
    )
    payload = json.loads(capsys.readouterr().out)
    assert payload["rows"][0]["actionLabel"] == "write something down"
    assert math.isclose(
        payload["rows"][0]["logScore"], thesis_kb.actions_for(["pen", "paper"]).actions[0].log_score
    )
    assert (
        main(
            [
                "sparql",
                "objects_for_action",
                "--kb",
                str(kb),
                "--engine",
                "oxigraph",
                "--param",
                "actionLabel=cut the apple",
                "--format",
                "csv",
            ]
        )
        == 0
    )
    assert capsys.readouterr().out.splitlines()[1].startswith(DEFAULT_KB_BASE + "Knife,knife,")
    assert main(["sparql", "kb_summary", "--kb", str(kb)]) == 0
    assert "bayes" in capsys.readouterr().out
    assert main(["sparql", "objects_for_action", "--kb", str(kb), "--param", "actionLabel"]) == 1
    assert "NAME=VALUE" in capsys.readouterr().err
    assert main(["sparql", "--list"]) == 0
    assert "actions_for_objects" in capsys.readouterr().out


def test_kb_summary_of_a_hierarchical_kb() -> None:
    kb = KnowledgeBase().fit(thesis_episodes())
    (row,) = sparql.run(sparql.open_kb(kb), "kb_summary").rows
    assert row["priorModel"] == "hierarchical" and row["pairs"] == 55
    assert "priorAlpha" not in row or row["priorAlpha"] is None
