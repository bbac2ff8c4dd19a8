"""The named queries on a sparse KB file answer as on the dense file and as the API.

The KBs are fitted on the thesis study's counts with about half of the pairs
dropped (never seen together), once sparse and once dense; a sparse file
holds nodes for the kept pairs only, so every pair without a node is
answered from its prior inside the query.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy import special, stats

from semkg import sparql
from semkg.cli import main
from semkg.data import thesis_episodes
from semkg.errors import QueryError
from semkg.kb import KnowledgeBase
from semkg.namespace import SEMKG_IRI
from semkg.pairs import PairCounts
from semkg.rdf import write_kb
from semkg.sparql.queryfile import for_engine, page, without_unindexed_parts

ENGINES = ("rdflib", "oxigraph")
LEVELS = {
    "required": SEMKG_IRI + "Required",
    "optional": SEMKG_IRI + "Optional",
    "not_required": SEMKG_IRI + "NotRequired",
}
REL = 1e-9


def _dropped_counts() -> PairCounts:
    """The thesis counts with about half of the pairs never seen (seeded)."""
    full = PairCounts.from_table(thesis_episodes().counts())
    keep = np.random.default_rng(0).random(len(full)) < 0.5
    return full.take(np.flatnonzero(keep))


COUNTS = _dropped_counts()
# A pair without episodes that gets pseudo-counts: stored in the sparse layout.
_UNSEEN = sorted(
    set(np.ndindex(*COUNTS.shape))
    - set(zip(COUNTS.action.tolist(), COUNTS.object.tolist(), strict=True))
)[0]
SETTINGS: dict[str, dict[str, Any]] = {
    "hierarchical-bayes": {"prior": "hierarchical", "rule": "bayes"},
    "hierarchical-thesis": {"prior": "hierarchical", "rule": "thesis"},
    "uniform-bayes": {"prior": "uniform", "rule": "bayes"},
    "uniform-thesis": {"prior": "uniform", "rule": "thesis"},
    "hierarchical-thresholds-pseudo": {
        "prior": "hierarchical",
        "rule": "bayes",
        "required": 0.6,
        "not_required": 0.1,
        "pseudo_counts": {
            (COUNTS.actions[_UNSEEN[0]], COUNTS.objects[_UNSEEN[1]]): (3.0, 0.5),
        },
    },
}


#: The settings rdflib answers in the default run (both priors, both rules);
#: the slow run (``-m slow``) gives it every setting. Oxigraph has them all.
RDFLIB_SETTINGS = ("hierarchical-bayes", "uniform-thesis")


class Case:
    """One setting: the dense and sparse KBs and a backend per engine for each."""

    def __init__(self, name: str, engines: tuple[str, ...] | None = None) -> None:
        if engines is None:
            engines = ENGINES if name in RDFLIB_SETTINGS else ("oxigraph",)
        self.engines = engines
        self.name = name
        self.flat = SETTINGS[name]["prior"] != "hierarchical"
        self.thesis = SETTINGS[name]["rule"] == "thesis"
        self.dense = KnowledgeBase(layout="dense", **SETTINGS[name]).fit(COUNTS)
        self.sparse = KnowledgeBase(layout="sparse", **SETTINGS[name]).fit(COUNTS)
        assert (self.dense.layout_, self.sparse.layout_) == ("dense", "sparse")
        self.dense_backends = {e: sparql.open_kb(self.dense, engine=e) for e in engines}
        self.sparse_backends = {e: sparql.open_kb(self.sparse, engine=e) for e in engines}

    def both(self, name: str, **params: Any) -> list[tuple[str, Any, Any]]:
        """Per engine, the rows on the sparse and on the dense file."""
        return [
            (
                engine,
                sparql.run(self.sparse_backends[engine], name, **params).rows,
                sparql.run(self.dense_backends[engine], name, **params).rows,
            )
            for engine in self.engines
        ]

    def stored(self, action: str, obj: str) -> bool:
        pairs = self.sparse.pair_counts_
        i, j = self.sparse.action_index(action), self.sparse.object_index(obj)
        return bool(pairs.find(np.array([i]), np.array([j]))[0] >= 0)


@pytest.fixture(scope="module", params=list(SETTINGS))
def case(request: pytest.FixtureRequest) -> Case:
    return Case(request.param)


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in SETTINGS if n not in RDFLIB_SETTINGS])
def test_rdflib_in_every_setting(name: str) -> None:
    rdflib = Case(name, engines=("rdflib",))
    for action in rdflib.sparse.actions:
        for query in ("objects_for_action", "relevant_objects_for_action"):
            for _, sparse, dense in rdflib.both(query, actionLabel=action):
                assert sparql.rows_equal(sparse, dense, rel=REL), (query, action)
    for objects in (["pen", "paper"], ["lighter", "candle", "jar"]):
        for _, sparse, dense in rdflib.both(
            "actions_for_objects", objectLabel=objects, closedWorld=True
        ):
            assert sparql.rows_equal(sparse, dense, rel=REL), objects
    for _, sparse, dense in rdflib.both("kb_summary"):
        assert sparse[0]["pairs"] == dense[0]["pairs"]


def _close(x: float, y: float) -> bool:
    return math.isclose(x, y, rel_tol=REL, abs_tol=1e-300) or x == y


def test_the_sparse_file_lacks_nodes_and_has_prior_required_pairs(case: Case) -> None:
    # The comparison means something only if nodes are missing (and, for
    # the hierarchical bayes KB, some pairs are required by the prior alone).
    assert len(case.sparse.pair_counts_) < len(case.sparse.actions) * len(case.sparse.objects)
    (row,) = (
        case.sparse_backends["oxigraph"]
        .select(
            "PREFIX semkg: <https://w3id.org/semkg/ontology#>\n"
            "SELECT (COUNT(?i) AS ?n) WHERE { ?i a semkg:Involvement }"
        )
        .rows
    )
    assert row["n"] == len(case.sparse.pair_counts_)
    if case.name == "hierarchical-bayes":
        required = [
            (a, o)
            for a in case.sparse.actions
            for o in case.sparse.objects_for(a).with_label("required")
        ]
        assert any(not case.stored(a, o) for a, o in required)


def test_objects_for_action(case: Case) -> None:
    for action in case.sparse.actions:
        api = case.sparse.objects_for(action).objects
        for engine, sparse, dense in case.both("objects_for_action", actionLabel=action, all=True):
            assert sparql.rows_equal(sparse, dense, rel=REL), (engine, action)
            assert [r["objectLabel"] for r in sparse] == [o.object for o in api]
            for row, obj in zip(sparse, api, strict=True):
                assert row["level"] == LEVELS[obj.label.value]
                assert _close(row["confidence"], obj.confidence)
                assert _close(row["mean"], obj.mean)
                assert _close(row["lower"], obj.interval[0])
                assert _close(row["upper"], obj.interval[1])
                assert (row["episodes"], row["involved"], row["undecided"]) == (
                    obj.episodes,
                    obj.involved,
                    obj.undecided,
                )
        assert any(not case.stored(action, o.object) for o in api)


def test_objects_without_a_node_follow_the_prior(case: Case) -> None:
    # An independent computation of one pair without a node from the
    # prior's definition (not through the KB's code).
    kb = case.sparse
    action = kb.actions[0]
    rows = sparql.run(case.sparse_backends["oxigraph"], "objects_for_action", actionLabel=action)
    unseen = [r for r in rows if not case.stored(action, str(r["objectLabel"]))]
    assert unseen
    row = unseen[0]
    if case.flat:
        alpha, beta = kb.flat_prior.alpha, kb.flat_prior.beta  # type: ignore[union-attr]
    else:
        h = kb.hierarchical_prior_
        assert h is not None
        j = kb.object_index(str(row["objectLabel"]))
        mu = special.expit(h.intercept + h.action_effects[0] + h.object_effects[j])
        alpha, beta = h.concentration * mu, h.concentration * (1 - mu)
    prior = stats.beta(alpha, beta)
    thresholds = kb.thresholds
    masses = [
        prior.sf(thresholds.required),
        prior.cdf(thresholds.required) - prior.cdf(thresholds.not_required),
        prior.cdf(thresholds.not_required),
    ]
    label = 2 if case.thesis else int(np.argmax(masses))
    assert row["level"] == list(LEVELS.values())[label]
    assert row["confidence"] == pytest.approx(masses[label], rel=1e-7)
    assert row["mean"] == pytest.approx(alpha / (alpha + beta), rel=1e-12)
    assert row["lower"] == pytest.approx(prior.ppf(0.025), rel=1e-7)
    assert (row["episodes"], row["involved"]) == (0, 0)


def test_relevant_objects_for_action(case: Case) -> None:
    for action in case.sparse.actions:
        api = [
            o
            for o in case.sparse.objects_for(action).objects
            if o.label.value != "not_required" or o.undecided
        ]
        for engine, sparse, dense in case.both("relevant_objects_for_action", actionLabel=action):
            assert sparql.rows_equal(sparse, dense, rel=REL), (engine, action)
            assert [r["objectLabel"] for r in sparse] == [o.object for o in api]


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize(
    "objects", [["pen", "paper"], ["knife"], ["lighter", "candle", "jar"], ["remote", "TV"]]
)
def test_actions_for_objects(case: Case, objects: list[str], closed: bool) -> None:
    api = case.sparse.actions_for(objects, closed_world=closed).actions
    scored = [a for a in api if a.probability > 0 or math.isfinite(a.log_score)]
    for engine, sparse, dense in case.both(
        "actions_for_objects", objectLabel=objects, closedWorld=closed
    ):
        assert sparql.rows_equal(sparse, dense, rel=REL), engine
        assert [r["actionLabel"] for r in sparse] == [a.action for a in scored]
        for row, score in zip(sparse, scored, strict=True):
            assert _close(row["logScore"], score.log_score)
            assert row["matched"] == len(objects)


def test_required_objects_for_action(case: Case) -> None:
    for action in case.sparse.actions:
        required = case.sparse.objects_for(action).with_label("required")
        for engine, sparse, dense in case.both("required_objects_for_action", actionLabel=action):
            assert sparql.rows_equal(sparse, dense, rel=REL), (engine, action)
            assert sorted(r["objectLabel"] for r in sparse) == sorted(required)
            for row in sparse:
                pair = case.sparse.pair(action, str(row["objectLabel"]))
                assert _close(row["confidence"], pair.confidence)
                assert _close(row["mean"], pair.mean)


@pytest.mark.parametrize(
    ("a", "b"),
    [("knife", "apple"), ("lighter", "candle"), ("pen", "paper"), ("glass", "jar"), ("TV", "pen")],
)
def test_relation_between_objects(case: Case, a: str, b: str) -> None:
    kb = case.sparse
    expected = []
    for action in kb.actions:
        pa, pb = kb.pair(action, a), kb.pair(action, b)
        if "not_required" not in (pa.label.value, pb.label.value):
            expected.append((action, pa.mean * pb.mean))
    expected.sort(key=lambda t: (-t[1], t[0]))
    for engine, sparse, dense in case.both(
        "relation_between_objects", objectALabel=a, objectBLabel=b
    ):
        assert sparql.rows_equal(sparse, dense, rel=REL), engine
        assert [r["actionLabel"] for r in sparse] == [t[0] for t in expected]
        for row, (_, joint) in zip(sparse, expected, strict=True):
            assert _close(row["jointMean"], joint)


def test_kb_summary(case: Case) -> None:
    kb = case.sparse
    for engine, sparse, dense in case.both("kb_summary"):
        (s,), (d,) = sparse, dense
        assert d["pairs"] == len(kb.actions) * len(kb.objects)
        exact = ["actions", "objects", "pairs", "required", "rule", "priorModel", "episodeCount"]
        if case.flat:
            exact += ["optional", "notRequired", "undecided", "priorAlpha", "priorBeta"]
        elif case.thesis:
            exact += ["optional", "notRequired"]
        for key in exact:
            assert s[key] == d[key] and type(s[key]) is type(d[key]), (engine, key)
        for key in set(s) - set(exact) - {"priorAlpha", "priorBeta"}:
            assert s[key] is None, (engine, key)
        # The dense file's counts are the API's.
        labels = [kb.pair(a, o).label.value for a in kb.actions for o in kb.objects]
        assert d["required"] == labels.count("required")
        assert d["optional"] == labels.count("optional")


def _restricted(case: Case, rows: Any) -> list[dict[str, Any]]:
    return [r for r in rows if case.stored(str(r["actionLabel"]), str(r["objectLabel"]))]


def test_undecided_pairs_list_the_stored_pairs(case: Case) -> None:
    kb = case.sparse
    values = kb.pairs_
    assert values is not None
    expected = sorted(
        (float(c), kb.actions[i], kb.objects[j])
        for i, j, c, u in zip(
            values.action.tolist(),
            values.object.tolist(),
            values.confidence.tolist(),
            values.undecided.tolist(),
            strict=True,
        )
        if u
    )
    for engine, sparse, dense in case.both("undecided_pairs"):
        assert sparql.rows_equal(sparse, _restricted(case, dense), rel=REL), engine
        got = [(r["confidence"], r["actionLabel"], r["objectLabel"]) for r in sparse]
        assert [g[1:] for g in got] == [e[1:] for e in expected]


def test_confident_pairs_test_the_stored_pairs(case: Case) -> None:
    for rate, credibility in ((0.8, 0.95), (0.5, 0.5), (0.2, 0.6)):
        params = {"rate": rate, "credibility": credibility}
        for engine, sparse, dense in case.both("confident_pairs", **params):
            assert sparql.rows_equal(sparse, _restricted(case, dense), rel=REL), engine


@pytest.mark.parametrize("engine", ENGINES)
def test_a_sparse_file_answers_as_the_kb_it_was_written_from(engine: str, tmp_path: Path) -> None:
    case = Case("hierarchical-bayes")
    path = write_kb(case.sparse, tmp_path / "kb.ttl")
    backend = sparql.open_kb(path, engine=engine)
    for action in case.sparse.actions:
        assert sparql.rows_equal(
            sparql.run(backend, "objects_for_action", actionLabel=action).rows,
            sparql.run(case.dense_backends[engine], "objects_for_action", actionLabel=action).rows,
            rel=REL,
        )


@pytest.mark.parametrize("engine", ENGINES)
def test_prior_functions(engine: str) -> None:
    backend = sparql.open_kb(Case("uniform-bayes").dense, engine=engine)
    prefix = "PREFIX semkg: <https://w3id.org/semkg/ontology#>\n"
    for call, expected in [
        ("semkg:expit(-1.5e0)", special.expit(-1.5)),
        ("semkg:expit(40e0)", special.expit(40.0)),
        ("semkg:log(0.25e0)", np.log(0.25)),
        ("semkg:log1p(-1e-12)", np.log1p(-1e-12)),
        ("semkg:log(0e0)", -math.inf),
        ("semkg:log1p(-1e0)", -math.inf),
    ]:
        (row,) = backend.select(f"{prefix}SELECT ?v WHERE {{ BIND ({call} AS ?v) }}").rows
        assert row["v"] == expected, call
    # A value out of the domain, or the wrong number of arguments, is an
    # expression error: unbound (or, in rdflib's lone BIND, no row).
    for call in ("semkg:log(-1e0)", "semkg:log1p(-2e0)", "semkg:expit(1e0, 2e0)"):
        rows = backend.select(f"{prefix}SELECT ?v WHERE {{ BIND ({call} AS ?v) }}").rows
        assert all(r["v"] is None for r in rows), call


@pytest.mark.parametrize("engine", ENGINES)
def test_paging(engine: str) -> None:
    case = Case("hierarchical-thesis", engines=ENGINES)
    backend = case.sparse_backends[engine]
    action = case.sparse.actions[1]
    everything = sparql.run(backend, "objects_for_action", actionLabel=action, all=True).rows
    assert len(everything) == len(case.sparse.objects)
    for limit, offset in ((3, 0), (3, 2), (None, 4), (100, 9)):
        rows = sparql.run(
            backend, "objects_for_action", limit=limit, offset=offset, actionLabel=action, all=True
        ).rows
        end = None if limit is None else offset + limit
        assert rows == everything[offset:end]
    api = case.sparse.objects_for(action, limit=4, offset=3).objects
    rows = sparql.run(
        backend, "objects_for_action", limit=4, offset=3, actionLabel=action, all=True
    ).rows
    assert [r["objectLabel"] for r in rows] == [o.object for o in api]


def test_page_refuses_what_it_cannot_page() -> None:
    with pytest.raises(QueryError, match="own LIMIT"):
        page("SELECT * WHERE { ?s ?p ?o } LIMIT 3", limit=2)
    with pytest.raises(QueryError, match="at least 1"):
        page("SELECT * WHERE { ?s ?p ?o }", limit=0)
    with pytest.raises(QueryError, match="at least 0"):
        page("SELECT * WHERE { ?s ?p ?o }", offset=-1)
    text = "SELECT * WHERE { ?s ?p 'LIMIT' } # LIMIT\n"
    assert page(text) == text
    assert page(text, limit=2).endswith("\nLIMIT 2\n")


def test_cli_pages(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    case = Case("uniform-bayes")
    path = write_kb(case.sparse, tmp_path / "kb.nt")
    action = case.sparse.actions[2]
    argv = ["sparql", "objects_for_action", "--kb", str(path), "--param", f"actionLabel={action}"]
    assert main([*argv, "--format", "json"]) == 0
    everything = json.loads(capsys.readouterr().out)
    assert "limit" not in everything
    assert main([*argv, "--limit", "2", "--offset", "5", "--format", "json"]) == 0
    paged = json.loads(capsys.readouterr().out)
    assert (paged["limit"], paged["offset"]) == (2, 5)
    assert paged["rows"] == everything["rows"][5:7]
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--limit", "0"])
    assert exit_info.value.code == 2
    assert "--limit" in capsys.readouterr().err


class _PlainOxigraph(sparql.OxigraphBackend):
    """An Oxigraph store that knows none of semkg's functions (a plain endpoint)."""

    def __init__(self, kb: KnowledgeBase) -> None:
        super().__init__(sparql.kb_store(kb))
        self._functions = {}


def test_a_store_without_the_functions_answers_a_dense_file_only() -> None:
    case = Case("hierarchical-bayes")
    plain_dense, plain_sparse = _PlainOxigraph(case.dense), _PlainOxigraph(case.sparse)
    params: dict[str, dict[str, Any]] = {
        "objects_for_action": {"actionLabel": "cut the apple"},
        "relevant_objects_for_action": {"actionLabel": "cut the apple"},
        "required_objects_for_action": {"actionLabel": "cut the apple"},
        "actions_for_objects": {"objectLabel": ["knife"], "closedWorld": True},
        "relation_between_objects": {"objectALabel": "knife", "objectBLabel": "apple"},
        "kb_summary": {},
        "undecided_pairs": {},
    }
    for name, values in params.items():
        query = sparql.find_query(name)
        text = query.bind(**values)
        assert query.has_sparse_parts == ("semkg:expit(" in text or "semkg:betaCDF(" in text)
        # On a dense file the parts that call the functions are left out.
        fitted = sparql.fit_to_kb(query, text, plain_dense)
        assert "semkg:expit(" not in fitted and "semkg:betaCDF(" not in fitted
        assert sparql.run(plain_dense, name, **values).rows == (
            sparql.run(case.dense_backends["oxigraph"], name, **values).rows
        ), name
        # On a sparse file they stay, and such a store refuses them.
        kept = for_engine(without_unindexed_parts(text), oxigraph=True)
        assert sparql.fit_to_kb(query, text, plain_sparse) == kept
        if query.has_sparse_parts:
            with pytest.raises((QueryError, RuntimeError), match="custom function"):
                sparql.run(plain_sparse, name, **values)


def test_cli_leaves_the_sparse_parts_out_on_a_dense_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from semkg.cli import sparql as cli_sparql

    ran: list[str] = []
    original = cli_sparql.run_limited

    def spy(backend: sparql.Backend, text: str, timeout: float) -> sparql.QueryResult:
        ran.append(text)
        return original(backend, text, timeout)

    monkeypatch.setattr(cli_sparql, "run_limited", spy)
    case = Case("uniform-bayes")
    answers = []
    for layout, kb in (("dense", case.dense), ("sparse", case.sparse)):
        path = write_kb(kb, tmp_path / f"{layout}.nt")
        argv = ["sparql", "objects_for_action", "--kb", str(path), "--format", "json"]
        assert main([*argv, "--param", "actionLabel=cut the apple"]) == 0
        answers.append(json.loads(capsys.readouterr().out)["rows"])
    dense_text, sparse_text = ran
    assert "semkg:expit(" not in dense_text and "semkg:expit(" in sparse_text
    assert sparql.rows_equal(answers[0], answers[1], rel=REL)


def test_an_unknown_extension_function_is_a_query_error() -> None:
    import pyoxigraph

    from semkg.errors import QueryError
    from semkg.sparql.backends import OxigraphBackend

    backend = OxigraphBackend(pyoxigraph.Store())
    with pytest.raises(QueryError, match="is not supported"):
        backend.select("PREFIX x: <http://example.org/> SELECT (x:f(1) AS ?y) WHERE {}")
