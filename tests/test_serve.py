"""The HTTP server, tested live: a real ``semkg serve`` on a free loopback port,
queried with SPARQLWrapper and httpx."""

from __future__ import annotations

import csv
import io
import json
import logging
import math
import os
import socket
import subprocess
import sys
import threading
import time
import urllib.error
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx
import pytest
from SPARQLWrapper import CSV, JSON, TSV, TURTLE, XML, SPARQLWrapper
from SPARQLWrapper.SPARQLExceptions import QueryBadFormed

from semkg.data import thesis_episodes
from semkg.errors import ParameterError, RDFFormatError
from semkg.graph import relation
from semkg.kb import KnowledgeBase
from semkg.rdf import read_kb, write_kb
from semkg.serve import GENERATION_HEADER, create_app
from semkg.serve._load import load_snapshot
from semkg.serve._protocol import QueryForm, Refusal, inspect_query, negotiate

from .servers import answers, await_sparql_workers, free_port, running

PREFIX = "PREFIX semkg: <https://w3id.org/semkg/ontology#>\n"
#: A cross product of the whole store with itself four times: runs for hours.
RUNAWAY = "SELECT (COUNT(*) AS ?n) WHERE { ?a ?b ?c . ?d ?e ?f . ?g ?h ?i . ?j ?k ?l }"
SUM_ALPHA = PREFIX + "SELECT (SUM(?a) AS ?total) WHERE { ?x semkg:alpha ?a }"


@pytest.fixture(scope="module")
def kb_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("serve") / "kb.ttl"
    # The same settings as the thesis_kb fixture, which several tests compare with.
    write_kb(KnowledgeBase(prior="uniform").fit(thesis_episodes()), path)
    return path


def _start(kb: Path, *options: str) -> Iterator[str]:
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    with running(
        [sys.executable, "-m", "semkg", "serve", str(kb), "--port", str(port), *options],
        lambda: answers(url + "/health"),
        timeout=90,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    ):
        yield url


@pytest.fixture(scope="module")
def server(kb_file: Path) -> Iterator[str]:
    yield from _start(
        kb_file,
        "--query-timeout",
        "2",
        "--max-result-bytes",
        "50000",
        "--max-body",
        "4096",
        "--cors",
        "http://robot.example",
    )


def _sparql(url: str, query: str, fmt: str = JSON, method: str = "GET") -> SPARQLWrapper:
    client = SPARQLWrapper(url + "/sparql")
    client.setQuery(query)
    client.setReturnFormat(fmt)
    client.setMethod(method)
    return client


def test_snapshot_reads_the_same_kb(kb_file: Path, thesis_kb: KnowledgeBase) -> None:
    snapshot = load_snapshot(kb_file)
    try:
        assert snapshot.kb.equals(thesis_kb)
        assert snapshot.store_dir.is_dir()
    finally:
        snapshot.discard()
    assert not snapshot.store_dir.exists()


@pytest.mark.parametrize(
    ("query", "form"),
    [
        ("SELECT * WHERE { ?s ?p ?o }", QueryForm.SELECT),
        ("PREFIX x: <http://x/> ASK { x:a ?p ?o }", QueryForm.ASK),
        ("CONSTRUCT WHERE { ?s ?p ?o }", QueryForm.CONSTRUCT),
        ("DESCRIBE <http://x/a>", QueryForm.DESCRIBE),
        ("# LOAD <http://x/> \nSELECT ('INSERT DATA' AS ?x) WHERE {}", QueryForm.SELECT),
    ],
)
def test_inspect_query_forms(query: str, form: QueryForm) -> None:
    assert inspect_query(query) is form


@pytest.mark.parametrize(
    ("query", "status"),
    [
        ("", 400),
        ("SELECT ?x WHERE { { SELECT ?x WHERE { SERVICE <http://x/> { ?x ?p ?o } } } }", 403),
        ("SELECT * WHERE { OPTIONAL { SERVICE ?endpoint { ?s ?p ?o } } }", 403),
        ("DROP ALL", 403),
        ("INSERT { ?s ?p 1 } WHERE { ?s ?p ?o }", 403),
        ("WITH <http://x/> DELETE { ?s ?p ?o } WHERE { ?s ?p ?o }", 403),
    ],
)
def test_inspect_query_refusals(query: str, status: int) -> None:
    with pytest.raises(Refusal) as refusal:
        inspect_query(query)
    assert refusal.value.status == status


@pytest.mark.parametrize(
    ("form", "accept", "media"),
    [
        (QueryForm.SELECT, None, "application/sparql-results+json"),
        (QueryForm.SELECT, "application/json", "application/sparql-results+json"),
        (
            QueryForm.SELECT,
            "text/csv;q=0.2, text/tab-separated-values;q=0.9",
            "text/tab-separated-values",
        ),
        (QueryForm.ASK, "application/xml", "application/sparql-results+xml"),
        (QueryForm.SELECT, "text/*", "text/csv"),
        (QueryForm.DESCRIBE, "application/ld+json, text/turtle;q=0.5", "application/ld+json"),
        (QueryForm.CONSTRUCT, "*/*", "text/turtle"),
        (QueryForm.CONSTRUCT, "application/rdf+xml", "application/rdf+xml"),
    ],
)
def test_negotiate(form: QueryForm, accept: str | None, media: str) -> None:
    assert negotiate(form, accept).media_type == media


def test_negotiate_refuses_what_it_cannot_give() -> None:
    with pytest.raises(Refusal) as refusal:
        negotiate(QueryForm.CONSTRUCT, "text/csv, application/sparql-results+json;q=0.5")
    assert refusal.value.status == 406
    with pytest.raises(Refusal):
        negotiate(QueryForm.SELECT, "text/csv;q=0")


def test_create_app_checks_its_settings(kb_file: Path, tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="query_timeout"):
        create_app(kb_file, query_timeout=0)
    with pytest.raises(ParameterError, match="workers"):
        create_app(kb_file, workers=0)
    with pytest.raises(RDFFormatError, match="no-such"):
        create_app(tmp_path / "no-such.ttl")
    bad = tmp_path / "bad.ttl"
    bad.write_text("<a> <b> .", encoding="utf-8")
    with pytest.raises(RDFFormatError, match="cannot parse"):
        create_app(bad)


def test_serve_cli_refuses_a_bad_kb(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "semkg", "serve", str(tmp_path / "none.ttl")],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 1
    assert done.stderr.strip().splitlines()[-1].startswith("semkg: error:")


# -- JSON endpoints -------------------------------------------------------------


def _outside_address() -> str | None:
    """An address of this machine that is not loopback (no packet is sent)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.connect(("192.0.2.1", 9))
        except OSError:
            return None
        address = str(sock.getsockname()[0])
    return None if address.startswith("127.") else address


def test_health_and_loopback(server: str) -> None:
    body = httpx.get(server + "/health").json()
    assert body["status"] == "ok" and body["actions"] == 5 and body["objects"] == 11
    assert body["triples"] > 1000 and body["sparql_workers"] == 2
    outside = _outside_address()
    if outside is None:
        pytest.skip("this machine has no non-loopback address to try")
    port = server.rsplit(":", 1)[1]
    with pytest.raises(httpx.TransportError):
        httpx.get(f"http://{outside}:{port}/health", timeout=2)


def test_objects_is_the_cli_json(server: str, thesis_kb: KnowledgeBase) -> None:
    answer = httpx.get(server + "/objects", params={"action": "cut the apple"})
    assert answer.status_code == 200
    assert answer.json() == json.loads(json.dumps(thesis_kb.objects_for("cut the apple").to_dict()))


def test_actions_open_and_closed_world(server: str, kb_file: Path) -> None:
    served = read_kb(kb_file)
    for flag, closed in (("false", False), ("true", True)):
        answer = httpx.get(
            server + "/actions", params={"objects": "pen, paper", "closed_world": flag}
        )
        expected = served.actions_for(["pen", "paper"], closed_world=closed).to_dict()
        assert answer.json() == json.loads(json.dumps(expected))
    assert answer.json()["actions"][0]["action"] == "write something down"


def test_actions_with_involvement_types(server: str, kb_file: Path) -> None:
    served = read_kb(kb_file)
    answer = httpx.get(server + "/actions", params={"objects": "knife:110,apple:001"})
    expected = served.actions_for({"knife": "110", "apple": "001"}).to_dict()
    assert answer.json() == json.loads(json.dumps(expected))
    assert answer.json()["actions"][0]["action"] == "cut the apple"


def test_relation(server: str, kb_file: Path) -> None:
    # A KB read from RDF has counts, not episodes: the CLI answers the same.
    expected = relation(read_kb(kb_file), "pen", "paper").to_dict()
    answer = httpx.get(server + "/relation", params={"objects": "pen,paper"})
    assert answer.json() == json.loads(json.dumps(expected))


@pytest.mark.parametrize(
    ("path", "params", "status", "fragment"),
    [
        ("/objects", {"action": "cut the aple"}, 404, "did you mean 'cut the apple'"),
        ("/objects", {}, 400, "missing query parameter 'action'"),
        ("/actions", {"objects": "pen,papr"}, 404, "did you mean 'paper'"),
        ("/actions", {"objects": " , "}, 400, "names no object"),
        ("/actions", {"objects": "pen", "closed_world": "maybe"}, 400, "true or false"),
        ("/relation", {"objects": "pen"}, 400, "exactly two objects"),
        ("/relation", {"objects": "pen,knif"}, 404, "did you mean 'knife'"),
        ("/nowhere", {}, 404, "Not Found"),
    ],
)
def test_json_refusals(
    server: str, path: str, params: dict[str, str], status: int, fragment: str
) -> None:
    answer = httpx.get(server + path, params=params)
    assert answer.status_code == status
    assert fragment in answer.json()["error"]


def test_cors(server: str) -> None:
    allowed = httpx.get(server + "/health", headers={"Origin": "http://robot.example"})
    assert allowed.headers["access-control-allow-origin"] == "http://robot.example"
    other = httpx.get(server + "/health", headers={"Origin": "http://elsewhere.example"})
    assert "access-control-allow-origin" not in other.headers


# -- SPARQL 1.1 Protocol ------------------------------------------------------------

_REQUIRED = (
    PREFIX
    + """
SELECT ?object WHERE {
  ?x semkg:action ?a ; semkg:object ?o ; semkg:level semkg:Required .
  ?a rdfs:label "cut the apple"@en . ?o rdfs:label ?object .
} ORDER BY ?object"""
)
_REQUIRED = "PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>\n" + _REQUIRED


@pytest.mark.parametrize("method", ["GET", "POST"])
def test_sparqlwrapper_select_json(server: str, method: str) -> None:
    result = _sparql(server, _REQUIRED, JSON, method).queryAndConvert()
    assert [b["object"]["value"] for b in result["results"]["bindings"]] == ["apple", "knife"]


def test_sparqlwrapper_post_directly(server: str) -> None:
    client = _sparql(server, _REQUIRED, JSON, "POST")
    client.setRequestMethod("postdirectly")
    result = client.queryAndConvert()
    assert len(result["results"]["bindings"]) == 2


def test_select_in_xml_csv_tsv(server: str) -> None:
    xml = _sparql(server, _REQUIRED, XML).queryAndConvert()
    assert [n.firstChild.data for n in xml.getElementsByTagName("literal")] == ["apple", "knife"]
    text = _sparql(server, _REQUIRED, CSV).queryAndConvert().decode()
    assert list(csv.reader(io.StringIO(text))) == [["object"], ["apple"], ["knife"]]
    tsv = _sparql(server, _REQUIRED, TSV).queryAndConvert().decode()
    assert tsv.splitlines() == ["?object", '"apple"@en', '"knife"@en']


def test_ask(server: str) -> None:
    assert _sparql(server, "ASK { ?s ?p ?o }", JSON).queryAndConvert()["boolean"] is True


@pytest.mark.parametrize(
    ("accept", "marker"),
    [
        ("text/turtle", "@prefix"),
        ("application/n-triples", "<https://w3id.org/semkg/kb/Knife>"),
        ("application/ld+json", '"@id"'),
    ],
)
def test_construct_formats(server: str, accept: str, marker: str) -> None:
    query = PREFIX + "CONSTRUCT WHERE { ?c rdfs:subClassOf semkg:Object ; rdfs:label ?l }"
    query = "PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>\n" + query
    answer = httpx.get(server + "/sparql", params={"query": query}, headers={"Accept": accept})
    assert answer.status_code == 200
    assert answer.headers["content-type"].startswith(accept)
    assert marker in answer.text


def test_construct_with_sparqlwrapper_turtle(server: str) -> None:
    graph = _sparql(server, "DESCRIBE <https://w3id.org/semkg/kb/Knife>", TURTLE).queryAndConvert()
    assert b"Knife" in graph


_PARAMS: dict[str, dict[str, object]] = {
    "actions_for_objects": {"objectLabel": ["pen", "paper"]},
    "objects_for_action": {"actionLabel": "cut the apple"},
    "required_objects_for_action": {"actionLabel": "cut the apple"},
    "relation_between_objects": {"objectALabel": "knife", "objectBLabel": "apple"},
    "relevant_objects_for_action": {"actionLabel": "cut the apple"},
}


def test_named_queries_answer_the_same_over_http(server: str, kb_file: Path) -> None:
    """Every shipped queries/*.rq gives the endpoint the rows Oxigraph gives locally
    (semkg:betaSF and the other extension functions included)."""
    from semkg import sparql

    local = sparql.open_kb(kb_file)
    names = sparql.list_queries()
    assert "confident_pairs" in names
    for name in names:
        params = _PARAMS.get(name, {})
        remote = sparql.run(server + "/sparql", name, **params)  # type: ignore[arg-type]
        expected = sparql.run(local, name, **params)  # type: ignore[arg-type]
        assert remote.rows, name
        assert sparql.rows_equal(remote.rows, expected.rows), name


def test_service_in_a_comment_or_string_is_fine(server: str) -> None:
    query = 'SELECT ("SERVICE <http://x/>" AS ?s) WHERE { } # SERVICE <http://evil.example/>'
    answer = httpx.get(server + "/sparql", params={"query": query})
    assert answer.status_code == 200


_UPDATE_REFUSED = "SPARQL Update"


@pytest.mark.parametrize(
    ("request_kwargs", "status", "fragment"),
    [
        (
            {
                "method": "POST",
                "content": "INSERT DATA { <a:a> <a:b> <a:c> }",
                "headers": {"Content-Type": "application/sparql-update"},
            },
            403,
            _UPDATE_REFUSED,
        ),
        ({"method": "POST", "data": {"update": "CLEAR ALL"}}, 403, _UPDATE_REFUSED),
        ({"method": "GET", "params": {"query": "DELETE WHERE { ?s ?p ?o }"}}, 403, "DELETE WHERE"),
        ({"method": "POST", "data": {"query": "LOAD <http://example.org/x.ttl>"}}, 403, "LOAD"),
        (
            {
                "method": "GET",
                "params": {
                    "query": "SELECT * WHERE { SERVICE <http://127.0.0.1:1/sparql> { ?s ?p ?o } }"
                },
            },
            403,
            "SERVICE",
        ),
        (
            {
                "method": "GET",
                "params": {
                    "query": "SELECT * WHERE { ?s ?p ?o FILTER EXISTS "
                    "{ SERVICE SILENT <http://example.org/> { ?s ?p ?o } } }"
                },
            },
            403,
            "SERVICE",
        ),
        ({"method": "GET", "params": {"query": "SELECT * WHERE { ?s ?p }"}}, 400, "cannot parse"),
        ({"method": "GET", "params": {}}, 400, "missing the 'query'"),
        (
            {"method": "GET", "params": {"query": "ASK {}"}, "headers": {"Accept": "image/png"}},
            406,
            "cannot answer",
        ),
        (
            {
                "method": "POST",
                "content": "query=ASK {}",
                "headers": {"Content-Type": "text/plain"},
            },
            415,
            "application/sparql-query",
        ),
        ({"method": "POST", "data": {"query": "ASK {} #" + "x" * 5000}}, 413, "larger than"),
        ({"method": "GET", "params": {"query": "SELECT * WHERE { ?s ?p ?o }"}}, 422, "LIMIT"),
        ({"method": "PUT", "content": "ASK {}"}, 405, "Method Not Allowed"),
    ],
    ids=[
        "update-post",
        "update-form",
        "update-as-query",
        "load",
        "service",
        "service-nested",
        "syntax",
        "no-query",
        "not-acceptable",
        "content-type",
        "body-size",
        "result-size",
        "method",
    ],
)
def test_sparql_refusals(server: str, request_kwargs: dict, status: int, fragment: str) -> None:
    answer = httpx.request(url=server + "/sparql", **request_kwargs)
    assert answer.status_code == status, answer.text
    assert fragment in answer.json()["error"]


def test_chunked_body_over_the_limit(server: str) -> None:
    def chunks() -> Iterator[bytes]:
        yield b"ASK {} #"
        for _ in range(10):
            yield b"x" * 1000

    answer = httpx.post(
        server + "/sparql", content=chunks(), headers={"Content-Type": "application/sparql-query"}
    )
    assert answer.status_code == 413


def test_sparqlwrapper_sees_refusals(server: str) -> None:
    with pytest.raises(QueryBadFormed):
        _sparql(server, "SELECT * WHERE { ?s ?p }").query()
    with pytest.raises(urllib.error.HTTPError, match="503"):
        _sparql(server, RUNAWAY).query()


def test_timeout_never_hangs_the_server(server: str) -> None:
    """A runaway query is answered 503 at its limit while others go on."""
    await_sparql_workers(server, 2)
    with ThreadPoolExecutor(max_workers=1) as pool:
        runaway = pool.submit(httpx.get, server + "/sparql", params={"query": RUNAWAY}, timeout=60)
        time.sleep(0.3)
        quick = httpx.get(server + "/sparql", params={"query": "ASK { ?s ?p ?o }"}, timeout=30)
        assert quick.status_code == 200
        assert httpx.get(server + "/health").status_code == 200
        answer = runaway.result()
    assert answer.status_code == 503
    assert "time limit" in answer.json()["error"]
    # The killed worker is replaced: the endpoint still answers, repeatedly.
    await_sparql_workers(server, 2)
    for _ in range(4):
        again = httpx.get(server + "/sparql", params={"query": "ASK { ?s ?p ?o }"}, timeout=30)
        assert again.status_code == 200


def test_sparql_workers_start_without_the_heavy_libraries() -> None:
    """A worker process imports the guard, the functions and Oxigraph only."""
    from semkg.namespace import SEMKG_IRI
    from semkg.sparql import functions

    assert functions.SEMKG_IRI == SEMKG_IRI
    code = (
        "import sys, semkg.serve._workers, semkg.sparql.functions, semkg.sparql.guard, "
        "semkg.sparql.cache\n"
        "print(sorted(m for m in ('rdflib', 'scipy', 'starlette', 'semkg.kb', 'semkg.rdf') "
        "if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "[]"


# -- answer cache ---------------------------------------------------------------


def test_repeated_answers_are_kept_within_their_budget(kb_file: Path) -> None:
    """A repeated request is answered from the kept bytes (same body); many distinct
    queries keep the cache within its budget; refusals are never kept."""
    from starlette.testclient import TestClient

    budget = 64 * 1024
    app = create_app(kb_file, answer_cache_bytes=budget, workers=1)
    with TestClient(app) as client:
        first = client.get("/sparql", params={"query": SUM_ALPHA})
        again = client.get("/sparql", params={"query": SUM_ALPHA})
        assert first.status_code == again.status_code == 200
        assert first.content == again.content
        objects = [client.get("/objects", params={"action": "cut the apple"}) for _ in range(2)]
        assert objects[0].json() == objects[1].json()
        assert objects[1].json()["objects"][0]["object"] == "knife"
        assert objects[1].headers["content-type"] == "application/json"
        cache = client.get("/health").json()["answer_cache"]
        assert (cache["entries"], cache["limit"]) == (2, budget)
        for n in range(300):
            query = f"SELECT ?n ?pad WHERE {{ BIND ({n} AS ?n) BIND ('{'x' * 400}' AS ?pad) }}"
            answer = client.get("/sparql", params={"query": query})
            assert answer.status_code == 200
            assert answer.json()["results"]["bindings"][0]["n"]["value"] == str(n)
        cache = client.get("/health").json()["answer_cache"]
        assert 0 < cache["bytes"] <= budget and cache["entries"] < 300
        refused = client.get("/sparql", params={"query": "SELECT * WHERE { SERVICE <x:y> {} }"})
        assert refused.status_code == 403
        assert client.get("/objects", params={"action": "cut the aple"}).status_code == 404
        assert client.get("/health").json()["answer_cache"]["entries"] == cache["entries"]
        # a query whose value changes per evaluation is answered afresh each time
        volatile = "SELECT ?u WHERE { BIND (struuid () AS ?u) }"
        uuids = {
            client.get("/sparql", params={"query": volatile}).json()["results"]["bindings"][0]["u"][
                "value"
            ]
            for _ in range(3)
        }
        assert len(uuids) == 3
        assert client.get("/health").json()["answer_cache"]["entries"] == cache["entries"]
    with TestClient(create_app(kb_file, answer_cache_bytes=0, workers=1)) as client:
        assert client.get("/sparql", params={"query": SUM_ALPHA}).content == first.content
        assert client.get("/health").json()["answer_cache"] == {
            "entries": 0,
            "bytes": 0,
            "limit": 0,
        }
    with pytest.raises(ParameterError, match="answer_cache_bytes"):
        create_app(kb_file, answer_cache_bytes=-1)


# -- store cache ----------------------------------------------------------------


def _alpha_sum(store_dir: Path) -> float:
    import pyoxigraph

    store = pyoxigraph.Store.read_only(str(store_dir))
    (row,) = list(store.query(SUM_ALPHA))
    return float(row["total"].value)


def _same_answers(got: KnowledgeBase, want: KnowledgeBase) -> None:
    assert got.equals(want)
    for action in want.actions:
        assert got.objects_for(action).to_dict() == want.objects_for(action).to_dict()
    for closed in (False, True):
        for observed in (["glass", "jar"], {"knife": "110", "apple": "001"}):
            assert (
                got.actions_for(observed, closed_world=closed).to_dict()
                == want.actions_for(observed, closed_world=closed).to_dict()
            )


def test_store_cache_serves_the_same_bytes_and_never_an_edited_kb(tmp_path: Path) -> None:
    from semkg.serve._store_cache import StoreCache

    episodes = thesis_episodes()
    versions = [KnowledgeBase().fit(episodes), KnowledgeBase(prior="jeffreys").fit(episodes)]
    sums = [float(kb.posterior_.alpha.sum()) for kb in versions]
    path = tmp_path / "kb.nt"
    write_kb(versions[0], path)
    cache = StoreCache(tmp_path / "cache")

    first = load_snapshot(path, cache=cache)
    assert (first.cached, first.reused) == (True, False)
    again = load_snapshot(path, cache=cache)
    assert (again.cached, again.reused) == (True, True)
    assert again.store_dir == first.store_dir and again.triples == first.triples
    # SPARQL sums in the store's order, numpy pairwise: equal to rounding.
    assert _alpha_sum(again.store_dir) == pytest.approx(sums[0], rel=1e-12)
    assert again.kb is not None
    _same_answers(again.kb, read_kb(path))
    again.discard()  # a kept store outlives the snapshot
    assert load_snapshot(path, cache=cache).reused

    # An edited file with the old size and mtime is another KB: loaded afresh.
    stat = path.stat()
    write_kb(versions[1], path)
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    edited = load_snapshot(path, cache=cache)
    assert not edited.reused and edited.store_dir != first.store_dir
    assert _alpha_sum(edited.store_dir) == pytest.approx(sums[1], rel=1e-12)
    assert edited.kb is not None
    _same_answers(edited.kb, versions[1])

    # An entry read without the check serves --trust only; a broken entry is rebuilt.
    write_kb(versions[0], path)
    trusted = load_snapshot(path, cache=StoreCache(tmp_path / "other"), trust=True)
    assert load_snapshot(path, cache=StoreCache(tmp_path / "other"), trust=True).reused
    checked = load_snapshot(path, cache=StoreCache(tmp_path / "other"))
    assert not checked.reused and checked.store_dir != trusted.store_dir
    (checked.store_dir.parent / "meta.json").unlink()
    assert not load_snapshot(path, cache=StoreCache(tmp_path / "other")).reused


def test_a_trusted_load_takes_the_node_index_of_the_served_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """--trust reads the private copy with the index beside the user's file:
    no node is parsed from the text, and the copy is not hashed twice."""
    import semkg.rdf._reader as reader
    from semkg import _digest
    from semkg.rdf import _blocks, _nodeindex
    from semkg.serve._store_cache import StoreCache

    from .test_rdf_sparse import sparse_episodes

    kb = KnowledgeBase(layout="sparse").fit(sparse_episodes())
    path = write_kb(kb, tmp_path / "kb.nt")
    assert _nodeindex.index_path(path).is_file()
    parsed: list[Path] = []
    hashed: list[Path] = []
    real_blocks, real_digest = _blocks.read_blocks, _digest.file_digest

    def blocks(file: Path, *args: Any, **kwargs: Any) -> Any:
        parsed.append(file)
        return real_blocks(file, *args, **kwargs)

    def digest(file: Path) -> str:
        hashed.append(file)
        return real_digest(file)

    monkeypatch.setattr(reader, "read_blocks", blocks)
    monkeypatch.setattr(_nodeindex, "file_digest", digest)
    snapshot = load_snapshot(path, cache=StoreCache(tmp_path / "cache"), trust=True)
    assert snapshot.kb is not None and snapshot.kb.equals(kb)
    assert parsed == [] and hashed == []
    snapshot.discard()


def test_store_cache_keeps_few_entries(tmp_path: Path) -> None:
    from semkg.serve import _store_cache

    cache = _store_cache.StoreCache(tmp_path / "cache", max_entries=1)
    path = tmp_path / "kb.nt"
    mine = tmp_path / "cache" / "notes"  # not a cache entry: never pruned
    mine.parent.mkdir(mode=0o700)
    mine.mkdir()
    (mine / "meta.json").write_text("{}", encoding="utf-8")
    held = None
    for k in range(5):
        write_kb(KnowledgeBase(prior=f"{k + 1},1").fit(thesis_episodes()), path)
        snapshot = load_snapshot(path, cache=cache)
        if k == 0:
            held = snapshot  # a server still serving the first KB holds its entry
        # Pretend every entry was last opened long ago, so none counts as in use.
        old = time.time() - 2 * _store_cache._IN_USE_SECONDS
        for meta in (tmp_path / "cache").glob("*/meta.json"):
            os.utime(meta, (old, old))
        if k < 4:
            del snapshot  # the next generation replaces this one
    assert held is not None
    entries = {p for p in (tmp_path / "cache").iterdir() if not p.name.startswith(".")}
    assert entries == {mine, held.store_dir.parent, snapshot.store_dir.parent}
    os.utime(snapshot.store_dir.parent / "meta.json", (old + 60, old + 60))  # the newest
    held = None  # released: the next prune may take it
    cache.prune()
    assert {p for p in (tmp_path / "cache").iterdir() if not p.name.startswith(".")} == {
        mine,
        snapshot.store_dir.parent,
    }


def test_a_store_cache_open_to_others_is_not_used(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from semkg.serve import _store_cache

    path = tmp_path / "kb.nt"
    write_kb(KnowledgeBase(prior="uniform").fit(thesis_episodes()), path)
    root = tmp_path / "shared-cache"
    load_snapshot(path, cache=_store_cache.StoreCache(root))
    os.chmod(root, 0o777)  # anyone could now plant a pickle in it
    with caplog.at_level(logging.WARNING, logger="semkg.serve._store_cache"):
        again = load_snapshot(path, cache=_store_cache.StoreCache(root))
    assert not again.reused and not again.cached
    assert "not using the store cache" in caplog.text and "chmod 700" in caplog.text
    os.chmod(root, 0o700)
    assert load_snapshot(path, cache=_store_cache.StoreCache(root)).reused


def test_restart_opens_the_kept_store(tmp_path: Path) -> None:
    """A restart on the same file opens the kept store; on an edited file it loads."""
    path = tmp_path / "kb.ttl"
    episodes = thesis_episodes()
    write_kb(KnowledgeBase().fit(episodes), path)
    cache = ("--store-cache", str(tmp_path / "cache"))
    bodies = []
    for expect_reused in (False, True):
        for url in _start(path, *cache):
            assert httpx.get(url + "/health").json()["store_reused"] is expect_reused
            bodies.append(httpx.get(url + "/sparql", params={"query": SUM_ALPHA}).json())
    assert bodies[0] == bodies[1]
    stat = path.stat()
    edited = KnowledgeBase(prior="jeffreys").fit(episodes)
    write_kb(edited, path)
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    for url in _start(path, *cache):
        assert httpx.get(url + "/health").json()["store_reused"] is False
        total = httpx.get(url + "/sparql", params={"query": SUM_ALPHA}).json()
        value = float(total["results"]["bindings"][0]["total"]["value"])
        assert value == float(edited.posterior_.alpha.sum())
    for url in _start(path, "--no-store-cache"):
        assert httpx.get(url + "/health").json()["store_reused"] is False


# -- reload -------------------------------------------------------------------


def test_reload_is_atomic(tmp_path: Path) -> None:
    """Clients querying while the file is rewritten see the old KB or the new one."""
    episodes = thesis_episodes()
    versions = [KnowledgeBase().fit(episodes), KnowledgeBase(prior="jeffreys").fit(episodes)]
    path = tmp_path / "kb.nt"
    write_kb(versions[0], path)
    expected_objects = [
        json.loads(json.dumps(kb.objects_for("light the candle").to_dict())) for kb in versions
    ]
    # Alphas are whole or half numbers: their sum is exact in any order.
    expected_sums = [float(kb.posterior_.alpha.sum()) for kb in versions]
    assert expected_sums[0] != expected_sums[1]

    seen: list[tuple[str, int, int]] = []
    errors: list[str] = []
    stop = threading.Event()

    def client(url: str) -> None:
        with httpx.Client(base_url=url, timeout=30) as http:
            while not stop.is_set():
                try:
                    ask(http, url)
                except Exception as err:  # noqa: BLE001 - any client failure fails the test
                    errors.append(repr(err))

    def ask(http: httpx.Client, url: str) -> None:
        objects = http.get("/objects", params={"action": "light the candle"})
        if objects.status_code != 200 or objects.json() not in expected_objects:
            errors.append(f"objects: {objects.status_code} {objects.text[:200]}")
        else:
            seen.append(
                (
                    "objects",
                    expected_objects.index(objects.json()),
                    int(objects.headers[GENERATION_HEADER]),
                )
            )
        total = _sparql(url, SUM_ALPHA).queryAndConvert()
        value = float(total["results"]["bindings"][0]["total"]["value"])
        # SPARQL sums in the store's order, numpy pairwise: equal to rounding.
        close = [
            i for i, want in enumerate(expected_sums) if math.isclose(value, want, rel_tol=1e-12)
        ]
        if not close:
            errors.append(f"sparql: sum of alpha {value}")
        else:
            seen.append(("sparql", close[0], -1))

    for url in _start(path, "--reload-kb"):
        threads = [threading.Thread(target=client, args=(url,)) for _ in range(4)]
        for thread in threads:
            thread.start()
        for round_ in range(1, 5):
            time.sleep(1.5)
            write_kb(versions[round_ % 2], path)
            deadline = time.monotonic() + 30
            while httpx.get(url + "/health").json()["generation"] < round_ + 1:
                if time.monotonic() > deadline:
                    raise AssertionError("the server did not reload")
                time.sleep(0.1)
        time.sleep(0.5)
        stop.set()
        for thread in threads:
            thread.join()
        assert httpx.get(url + "/health").json()["generation"] == 5
    assert not errors, errors[:5]
    assert {version for kind, version, _ in seen if kind == "objects"} == {0, 1}
    assert {version for kind, version, _ in seen if kind == "sparql"} == {0, 1}
    # The generation number tells which file a JSON answer came from.
    assert all(
        version == (generation - 1) % 2 for kind, version, generation in seen if kind == "objects"
    )


def test_reload_keeps_the_old_kb_on_a_bad_file(tmp_path: Path) -> None:
    path = tmp_path / "kb.ttl"
    write_kb(KnowledgeBase().fit(thesis_episodes()), path)
    for url in _start(path, "--reload-kb"):
        path.write_text("this is not turtle", encoding="utf-8")
        time.sleep(2.5)
        health = httpx.get(url + "/health").json()
        assert health["generation"] == 1
        assert httpx.get(url + "/objects", params={"action": "cut the apple"}).status_code == 200


# -- property-based run against the OpenAPI description -------------------------------


def test_openapi_finds_no_server_error(server: str) -> None:
    """Hypothesis-generated requests for every operation of /openapi.json: no 5xx,
    and every status, content type and body is the one the description documents."""
    import schemathesis
    from hypothesis import HealthCheck, given, settings
    from schemathesis.checks import (
        content_type_conformance,
        not_a_server_error,
        response_schema_conformance,
        status_code_conformance,
    )

    schema = schemathesis.openapi.from_url(server + "/openapi.json")
    failures: list[str] = []
    calls: list[str] = []
    for result in schema.get_all_operations():
        operation = result.ok()

        @settings(
            max_examples=25, deadline=None, database=None, suppress_health_check=list(HealthCheck)
        )
        @given(case=operation.as_strategy())
        def check(case: schemathesis.Case) -> None:
            response = case.call(timeout=30)
            calls.append(case.operation.label)
            if response.status_code >= 500:
                failures.append(
                    f"{case.method} {case.formatted_path} {case.query}: "
                    f"{response.status_code} {response.text[:200]}"
                )
            case.validate_response(
                response,
                checks=[
                    not_a_server_error,
                    status_code_conformance,
                    content_type_conformance,
                    response_schema_conformance,
                ],
            )

        check()
    assert not failures, failures[:5]
    assert len(set(calls)) == 6  # every operation of the description was exercised


def test_file_digest_reads_what_content_digest_hashes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from semkg import _digest

    monkeypatch.setattr(_digest, "_CHUNK", 1000)  # many chunks, read in parallel
    path = tmp_path / "kb.nt"
    data = bytes(range(256)) * 40 + b"tail"
    path.write_bytes(data)
    assert _digest.file_digest(path) == _digest.content_digest(data)
    written = _digest.ChunkedDigest()
    for start in range(0, len(data), 700):  # pieces across chunk ends
        written.update(data[start : start + 700])
    assert written.hexdigest() == _digest.content_digest(data)
    path.write_bytes(b"")
    assert _digest.file_digest(path) == _digest.content_digest(b"")
    assert _digest.ChunkedDigest().hexdigest() == _digest.content_digest(b"")
