"""A real Oxigraph server: push a KB (Graph Store Protocol), query it over
the SPARQL 1.1 Protocol, and get the embedded answers."""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest

from semkg import sparql
from semkg.cli import main
from semkg.data import thesis_episodes
from semkg.errors import QueryError
from semkg.kb import KnowledgeBase
from semkg.rdf import write_kb

from .servers import answers, free_port, running

GRAPH = "https://example.org/graphs/kb"

pytestmark = pytest.mark.skipif(
    shutil.which("oxigraph") is None,
    reason="the oxigraph server CLI (pip install oxigraph) is missing",
)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """Base URL of an Oxigraph server on a free loopback port."""
    location = tmp_path_factory.mktemp("oxigraph")
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    with running(
        ["oxigraph", "serve", "--location", str(location), "--bind", f"127.0.0.1:{port}"],
        lambda: answers(f"{base}/query?query=ASK%7B%7D"),
        timeout=30,
    ):
        yield base


@pytest.fixture(scope="module")
def pushed(server: str, thesis_kb: KnowledgeBase, tmp_path_factory: pytest.TempPathFactory) -> str:
    kb = write_kb(thesis_kb, tmp_path_factory.mktemp("kb") / "kb.ttl")
    assert (
        main(
            ["push", str(kb), "--endpoint", f"{server}/store", "--graph", GRAPH, "--with-ontology"]
        )
        == 0
    )
    return f"{server}/query"


CASES = [
    ("objects_for_action", {"actionLabel": "cut the apple"}),
    ("actions_for_objects", {"objectLabel": ["pen", "paper"]}),
    ("actions_for_objects", {"objectLabel": ["glass", "jar"], "closedWorld": True}),
    ("relation_between_objects", {"objectALabel": "knife", "objectBLabel": "board"}),
    ("undecided_pairs", {}),
    ("required_objects_for_action", {"actionLabel": "turn on the TV"}),
    ("kb_summary", {}),
]


@pytest.mark.parametrize(("name", "params"), CASES)
def test_endpoint_answers_equal_embedded(
    pushed: str, thesis_kb: KnowledgeBase, name: str, params: dict
) -> None:
    remote = sparql.EndpointBackend(pushed, default_graph=GRAPH)
    embedded = sparql.open_kb(thesis_kb, engine="oxigraph")
    got, want = sparql.run(remote, name, **params), sparql.run(embedded, name, **params)
    assert got.variables == want.variables
    assert got.rows, name
    assert sparql.rows_equal(got.rows, want.rows, rel=1e-12), name


def test_objects_and_actions_equal_the_python_api(pushed: str, thesis_kb: KnowledgeBase) -> None:
    remote = sparql.EndpointBackend(pushed, default_graph=GRAPH)
    rows = sparql.run(remote, "objects_for_action", actionLabel="light the candle", all=True).rows
    assert [r["objectLabel"] for r in rows] == [
        o.object for o in thesis_kb.objects_for("light the candle").objects
    ]
    ranked = sparql.run(remote, "actions_for_objects", objectLabel=["lighter"]).rows
    api = thesis_kb.actions_for(["lighter"]).actions
    assert [r["actionLabel"] for r in ranked] == [a.action for a in api]
    assert [r["logScore"] for r in ranked] == pytest.approx([a.log_score for a in api], rel=1e-12)


def test_cli_queries_the_endpoint(
    pushed: str, thesis_kb: KnowledgeBase, capsys: pytest.CaptureFixture[str]
) -> None:
    capsys.readouterr()
    assert (
        main(
            [
                "sparql",
                "actions_for_objects",
                "--endpoint",
                pushed,
                "--graph",
                GRAPH,
                "--param",
                "objectLabel=pen,paper",
                "--format",
                "json",
            ]
        )
        == 0
    )
    payload = json.loads(capsys.readouterr().out)
    assert payload["backend"] == "endpoint"
    assert payload["rows"][0]["actionLabel"] == thesis_kb.actions_for(["pen", "paper"]).best


def test_the_tbox_graph_was_pushed(pushed: str) -> None:
    remote = sparql.EndpointBackend(pushed, default_graph="https://w3id.org/semkg/ontology")
    result = remote.select(
        "ASK { <https://w3id.org/semkg/ontology#requiresObject> "
        "<http://www.w3.org/2000/01/rdf-schema#subPropertyOf> "
        "<https://w3id.org/semkg/ontology#involvesObject> }"
    )
    assert result.boolean is True


def test_push_replaces_the_graph(server: str, tmp_path: Path) -> None:
    graph = "https://example.org/graphs/replaced"
    episodes = thesis_episodes()
    big = write_kb(KnowledgeBase().fit(episodes), tmp_path / "big.nt")
    small_kb = KnowledgeBase(prior="jeffreys").fit(episodes)
    small = write_kb(small_kb, tmp_path / "small.jsonld")
    query = f"{server}/query"
    remote = sparql.EndpointBackend(query, default_graph=graph)
    sparql.push_file(big, f"{server}/store", graph=graph)
    sparql.push_file(small, f"{server}/store", graph=graph)
    (row,) = sparql.run(remote, "kb_summary").rows
    assert (row["priorAlpha"], row["pairs"]) == (0.5, 55)
    count = remote.select("SELECT (COUNT(*) AS ?n) WHERE { ?s ?p ?o }").rows[0]["n"]
    assert count == len(sparql.load_store(small))
    (build_count,) = remote.select(
        "SELECT (COUNT(?b) AS ?n) "
        "WHERE { ?b a <https://w3id.org/semkg/ontology#KnowledgeBaseBuild> }"
    ).rows
    assert build_count["n"] == 1


def test_refused_data_and_unreachable_store_are_query_errors(server: str, tmp_path: Path) -> None:
    broken = tmp_path / "broken.ttl"
    broken.write_text("<a> <b> .", encoding="utf-8")
    with pytest.raises(QueryError, match="HTTP 400"):
        sparql.push_file(broken, f"{server}/store", graph=GRAPH + "/broken")
    with pytest.raises(QueryError, match="HTTP 400"):
        sparql.EndpointBackend(f"{server}/query").select("SELECT WHERE {")
    port = free_port()
    with pytest.raises(QueryError, match="cannot reach"):
        sparql.EndpointBackend(f"http://127.0.0.1:{port}/query", timeout=2).select("ASK {}")
    with pytest.raises(QueryError, match="http"):
        sparql.EndpointBackend("ftp://example.org/sparql")
