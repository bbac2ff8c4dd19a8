"""The W3C SPARQL 1.1 Protocol test manifest against a real ``semkg serve``.

The manifest is read from ``../shared/w3c-sparql11-protocol`` (never copied
here); each test's HTTP requests are sent as written, to a server started on
127.0.0.1: ``semkg serve --any-rdf`` on an N-Quads file holding the test's
``ut:graphData`` under their names, and for the tests that load no data also
``semkg serve`` on a KB. The endpoint is read-only, so the manifest's
``update_*`` tests must be refused with 403 (its ``bad_update_*`` tests expect
a 4xx, which the refusal is); every other test must pass as the manifest says.
"""

from __future__ import annotations

import http.client
import json
import os
import socket
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx
import pyoxigraph
import pytest

from semkg.data import thesis_episodes
from semkg.errors import RDFFormatError
from semkg.kb import KnowledgeBase
from semkg.rdf import write_kb
from semkg.serve import create_app
from semkg.serve._load import load_snapshot
from semkg.serve._protocol import Dataset, Refusal, read_request

from .conftest import write
from .servers import answers, free_port, running

PROTOCOL = Path(__file__).resolve().parents[2] / "shared" / "w3c-sparql11-protocol"
MANIFEST = PROTOCOL / "manifest.ttl"
_ABSENT = f"the W3C protocol manifest is absent ({MANIFEST})"

_MF = "http://www.w3.org/2001/sw/DataAccess/tests/test-manifest#"
_HT = "http://www.w3.org/2011/http#"
_UT = "http://www.w3.org/2009/sparql/tests/test-update#"
_CNT = "http://www.w3.org/2011/content#"
_RDF = "http://www.w3.org/1999/02/22-rdf-syntax-ns#"
_RDFS = "http://www.w3.org/2000/01/rdf-schema#"
_STATUS = "http://www.w3.org/2011/http-statusCodes#StatusCode"

#: Result media types the manifest's expectedFormat values allow.
_BOOLEAN = {"application/sparql-results+json": "JSON", "application/sparql-results+xml": "XML"}
_TABULAR = {**_BOOLEAN, "text/csv": "CSV", "text/tab-separated-values": "TSV"}
_RDF_TYPES = {
    "application/rdf+xml": pyoxigraph.RdfFormat.RDF_XML,
    "text/turtle": pyoxigraph.RdfFormat.TURTLE,
    "application/n-triples": pyoxigraph.RdfFormat.N_TRIPLES,
}


@dataclass(frozen=True)
class Step:
    """One HTTP request of a protocol test and what its answer must be."""

    method: str
    path: str
    headers: tuple[tuple[str, str], ...]
    body: bytes | None
    statuses: frozenset[str]
    result_format: str | None
    boolean: bool | None


@dataclass(frozen=True)
class ProtocolTest:
    """A manifest entry: its requests and the graphs it loads first."""

    name: str
    steps: tuple[Step, ...]
    graphs: tuple[tuple[str, str], ...]

    @property
    def is_update(self) -> bool:
        """An ``update_*`` test: it needs a writable endpoint."""
        return self.name.startswith("update_")


class _Manifest:
    """The manifest graph, read with Oxigraph, and walks over it."""

    def __init__(self, path: Path) -> None:
        self.store = pyoxigraph.Store()
        self.store.load(path=str(path), format=pyoxigraph.RdfFormat.TURTLE, base_iri=path.as_uri())

    def objects(self, subject: object, predicate: str) -> list[pyoxigraph.Term]:
        quads = self.store.quads_for_pattern(subject, pyoxigraph.NamedNode(predicate), None)  # type: ignore[arg-type]
        return [quad.object for quad in quads]

    def one(self, subject: object, predicate: str) -> pyoxigraph.Term | None:
        found = self.objects(subject, predicate)
        return found[0] if found else None

    def items(self, head: pyoxigraph.Term | None) -> list[pyoxigraph.Term]:
        """The members of an RDF list."""
        members = []
        while head is not None and head != pyoxigraph.NamedNode(_RDF + "nil"):
            first = self.one(head, _RDF + "first")
            assert first is not None, "a broken RDF list in the manifest"
            members.append(first)
            head = self.one(head, _RDF + "rest")
        return members

    def step(self, request: pyoxigraph.Term) -> Step:
        headers = []
        for header in self.items(self.one(request, _HT + "headers")):
            name, value = self.one(header, _HT + "fieldName"), self.one(header, _HT + "fieldValue")
            assert name is not None and value is not None
            headers.append((name.value, value.value))
        body_node = self.one(request, _HT + "body")
        chars = None if body_node is None else self.one(body_node, _CNT + "chars")
        response = self.one(request, _HT + "resp")
        statuses = frozenset(
            term.value.removeprefix(_STATUS)[0]
            for term in self.objects(response, _MF + "expectedStatus")
        )
        fmt = self.one(response, _MF + "expectedFormat")
        boolean = self.one(response, _MF + "expectedBoolean")
        method, path = (
            self.one(request, _HT + "methodName"),
            self.one(request, _HT + "absolutePath"),
        )
        assert method is not None and path is not None
        return Step(
            method=method.value,
            path=path.value,
            headers=tuple(headers),
            body=None if chars is None else chars.value.encode("utf-8"),
            statuses=statuses,
            result_format=None if fmt is None else fmt.value,
            boolean=None if boolean is None else boolean.value == "true",
        )

    def tests(self) -> list[ProtocolTest]:
        (manifest,) = self.store.quads_for_pattern(
            None, pyoxigraph.NamedNode(_RDF + "type"), pyoxigraph.NamedNode(_MF + "Manifest")
        )
        found = []
        for entry in self.items(self.one(manifest.subject, _MF + "entries")):
            assert isinstance(entry, pyoxigraph.NamedNode)
            action = self.one(entry, _MF + "action")
            graphs = []
            for data in self.objects(entry, _UT + "graphData"):
                file, label = self.one(data, _UT + "graph"), self.one(data, _RDFS + "label")
                assert file is not None and label is not None
                graphs.append((file.value, label.value))
            requests = self.items(self.one(action, _HT + "requests"))
            found.append(
                ProtocolTest(
                    name=entry.value.rsplit("#", 1)[1],
                    steps=tuple(self.step(request) for request in requests),
                    graphs=tuple(sorted(graphs)),
                )
            )
        return found


def _manifest_tests() -> list[ProtocolTest]:
    return _Manifest(MANIFEST).tests() if MANIFEST.is_file() else []


TESTS = _manifest_tests()
#: Each test against the dataset server; those that load no data also against a KB.
CASES = [
    pytest.param(test, mode, id=f"{test.name}-{mode}")
    for test in TESTS
    for mode in (("any-rdf", "kb") if not test.graphs else ("any-rdf",))
] or [pytest.param(None, "any-rdf", marks=pytest.mark.skip(reason=_ABSENT), id="manifest")]


def _dataset(test: ProtocolTest, path: Path) -> Path:
    """An N-Quads file with each of the test's data files under its graph name."""
    lines = []
    for file, label in test.graphs:
        source = Path(file.removeprefix("file://"))
        for triple in pyoxigraph.parse(path=str(source), format=pyoxigraph.RdfFormat.N_TRIPLES):
            quad = pyoxigraph.Quad(
                triple.subject, triple.predicate, triple.object, pyoxigraph.NamedNode(label)
            )
            lines.append(f"{quad} .\n")
    path.write_text("".join(lines), encoding="utf-8")
    return path


class _Servers:
    """Real servers started on demand, one per served file, stopped at the end."""

    def __init__(self, folder: Path, stack: ExitStack) -> None:
        self.folder = folder
        self.stack = stack
        self.urls: dict[tuple[str, str], tuple[str, int]] = {}

    def _start(self, path: Path, *options: str) -> tuple[str, int]:
        port = free_port()
        command = [sys.executable, "-m", "semkg", "serve", str(path), "--port", str(port)]
        self.stack.enter_context(
            running(
                [*command, "--workers", "1", *options],
                lambda: answers(f"http://127.0.0.1:{port}/health"),
                timeout=90,
                env={**os.environ, "PYTHONUNBUFFERED": "1"},
            )
        )
        return ("127.0.0.1", port)

    def for_test(self, test: ProtocolTest, mode: str) -> tuple[str, int]:
        key = (mode, repr(test.graphs))
        if key not in self.urls:
            if mode == "kb":
                kb = self.folder / "kb.ttl"
                write_kb(KnowledgeBase().fit(thesis_episodes()), kb)
                self.urls[key] = self._start(kb)
            else:
                self.urls[key] = self._start(
                    _dataset(test, self.folder / f"dataset{len(self.urls)}.nq"), "--any-rdf"
                )
        return self.urls[key]


@pytest.fixture(scope="module")
def servers(tmp_path_factory: pytest.TempPathFactory) -> Iterator[_Servers]:
    with ExitStack() as stack:
        yield _Servers(tmp_path_factory.mktemp("w3c"), stack)


def _send(address: tuple[str, int], step: Step) -> tuple[int, str, bytes]:
    """Send *step* as written (the manifest's /sparql/ is the endpoint's /sparql)."""
    assert step.path.startswith("/sparql/"), step.path
    path = "/sparql" + step.path[len("/sparql/") :]
    connection = http.client.HTTPConnection(*address, timeout=30)
    try:
        connection.request(step.method, path, body=step.body, headers=dict(step.headers))
        response = connection.getresponse()
        content = response.read()
        media = (response.getheader("content-type") or "").split(";")[0].strip().lower()
        return response.status, media, content
    finally:
        connection.close()


def _boolean(media: str, content: bytes) -> bool:
    if _BOOLEAN[media] == "JSON":
        value = json.loads(content)["boolean"]
        assert isinstance(value, bool)
        return value
    element = ET.fromstring(content).find("{http://www.w3.org/2005/sparql-results#}boolean")
    assert element is not None and element.text in ("true", "false")
    return element.text == "true"


def _check(step: Step, status: int, media: str, content: bytes) -> None:
    """Assert the answer is what the manifest expects of *step*."""
    assert str(status)[0] in step.statuses, (status, content[:300])
    if step.result_format == "boolean":
        assert media in _BOOLEAN, media
        assert step.boolean is None or _boolean(media, content) is step.boolean
    elif step.result_format == "tabular":
        assert media in _TABULAR, media
        fmt = getattr(pyoxigraph.QueryResultsFormat, _TABULAR[media])
        solutions = pyoxigraph.parse_query_results(content, fmt)
        assert isinstance(solutions, pyoxigraph.QuerySolutions)
        list(solutions)
    elif step.result_format == "RDF":
        assert media in _RDF_TYPES, media
        list(pyoxigraph.parse(content, _RDF_TYPES[media]))


@pytest.mark.parametrize(("test", "mode"), CASES)
def test_protocol(servers: _Servers, test: ProtocolTest, mode: str) -> None:
    address = servers.for_test(test, mode)
    if test.is_update:
        # Read-only: the update request is refused, and nothing changes.
        status, _, content = _send(address, test.steps[0])
        assert status == 403, content[:300]
        assert b"read-only" in content
        for step in test.steps[1:]:  # the check that follows finds nothing written
            status, media, content = _send(address, step)
            assert status == 200 and _boolean(media, content) is False, content[:300]
        return
    for step in test.steps:
        _check(step, *_send(address, step))


def test_the_manifest_is_the_one_described() -> None:
    if not TESTS:
        pytest.skip(_ABSENT)
    assert len(TESTS) == 34
    assert sum(test.is_update for test in TESTS) == 7


# -- What the manifest does not cover: HEAD, base IRI, --any-rdf, errors ---------------

_G1, _G2 = "http://example.org/g1", "http://example.org/g2"
_TRIG = f"""@prefix ex: <http://example.org/> .
ex:inDefault a ex:Thing .
<{_G1}> {{ ex:one a ex:Thing . }}
<{_G2}> {{ ex:two a ex:Thing . <relative> a ex:Thing . }}
"""


@contextmanager
def _serving(path: Path, *options: str) -> Iterator[str]:
    """``semkg serve --any-rdf PATH`` on a free loopback port, until the block ends."""
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    command = [sys.executable, "-m", "semkg", "serve", "--any-rdf", str(path), "--port", str(port)]
    with running(
        [*command, "--workers", "1", *options],
        lambda: answers(url + "/health"),
        timeout=90,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    ):
        yield url


@pytest.fixture(scope="module")
def dataset_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    path = tmp_path_factory.mktemp("trig") / "data.trig"
    path.write_text(_TRIG, encoding="utf-8")
    with _serving(path) as url:
        yield url


def _select(url: str, query: str, **params: str | list[str]) -> list[str]:
    answer = httpx.get(url + "/sparql", params={"query": query, **params})
    assert answer.status_code == 200, answer.text
    return sorted(row["s"]["value"] for row in answer.json()["results"]["bindings"] if "s" in row)


def test_any_rdf_keeps_named_graphs_and_selects_datasets(dataset_server: str) -> None:
    everything = "SELECT ?s WHERE { { ?s a ?t } UNION { GRAPH ?g { ?s a ?t } } }"
    ex = "http://example.org/"
    found = _select(dataset_server, everything)
    assert ex + "inDefault" in found and ex + "one" in found and ex + "two" in found
    assert any(iri.startswith("file://") and iri.endswith("/relative") for iri in found)
    # The protocol dataset replaces the store's: g1 as the default graph, no named graphs.
    assert _select(dataset_server, everything, **{"default-graph-uri": _G1}) == [ex + "one"]
    # ... and replaces the query's FROM (here FROM g2) as the SPARQL 1.1 Protocol says.
    with_from = f"SELECT ?s FROM <{_G2}> WHERE {{ ?s a ?t }}"
    assert _select(dataset_server, with_from, **{"default-graph-uri": _G1}) == [ex + "one"]
    assert ex + "two" in _select(dataset_server, with_from)
    named = "SELECT ?s WHERE { GRAPH ?g { ?s a ?t } }"
    assert _select(dataset_server, named, **{"named-graph-uri": _G1}) == [ex + "one"]
    # A name the store does not hold is an empty graph: nothing is fetched.
    assert (
        _select(dataset_server, everything, **{"default-graph-uri": "http://nowhere.example/"})
        == []
    )


def test_any_rdf_has_no_kb_routes_and_stays_read_only(dataset_server: str) -> None:
    answer = httpx.get(dataset_server + "/objects", params={"action": "cut the apple"})
    assert answer.status_code == 404 and "--any-rdf" in answer.json()["error"]
    health = httpx.get(dataset_server + "/health").json()
    assert health["named_graphs"] == 2 and health["triples"] == 4
    assert health["dataset"].endswith("data.trig")
    for params, status in (
        ({"query": "SELECT * WHERE { SERVICE <http://127.0.0.1:1/> { ?s ?p ?o } }"}, 403),
        ({"query": "INSERT DATA { <a:a> <a:b> <a:c> }"}, 403),
        ({"update": "CLEAR ALL"}, 403),
        ({"query": "ASK {}", "default-graph-uri": "not an iri"}, 400),
    ):
        assert httpx.get(dataset_server + "/sparql", params=params).status_code == status


def test_dataset_names_are_never_fetched(dataset_server: str) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen(1)
        listener.settimeout(0.5)
        remote = f"http://127.0.0.1:{listener.getsockname()[1]}/graph.ttl"
        params = {"default-graph-uri": remote, "named-graph-uri": remote}
        query = f"ASK FROM <{remote}> FROM NAMED <{remote}> {{ GRAPH ?g {{ ?s ?p ?o }} }}"
        answer = httpx.get(dataset_server + "/sparql", params={"query": query, **params})
        assert answer.status_code == 200 and answer.json()["boolean"] is False
        with pytest.raises(TimeoutError):
            listener.accept()


def test_head_answers_like_get_and_relative_iris_use_the_endpoint(dataset_server: str) -> None:
    params = {"query": "SELECT ?s WHERE { ?s a ?t }"}
    got = httpx.get(dataset_server + "/sparql", params=params)
    head = httpx.head(dataset_server + "/sparql", params=params)
    assert head.status_code == 200 and head.content == b""
    assert head.headers["content-type"] == got.headers["content-type"]
    assert head.headers["content-length"] == str(len(got.content))
    construct = httpx.post(
        dataset_server + "/sparql",
        content="CONSTRUCT { <s> <p> 1 } WHERE {}",
        headers={"Content-Type": "application/sparql-query", "Accept": "application/n-triples"},
    )
    assert construct.status_code == 200
    (triple,) = pyoxigraph.parse(construct.content, pyoxigraph.RdfFormat.N_TRIPLES)
    assert triple.subject == pyoxigraph.NamedNode(dataset_server + "/s")
    assert triple.predicate == pyoxigraph.NamedNode(dataset_server + "/p")


def test_plain_ntriples_file_is_served_with_any_rdf(tmp_path: Path) -> None:
    path = write(tmp_path / "data1.nt", "<http://e/a> <http://e/p> <http://e/b> .\n")
    with _serving(path) as url:
        answer = httpx.get(url + "/sparql", params={"query": "ASK { <http://e/a> ?p ?o }"})
        assert answer.json()["boolean"] is True
    # Without --any-rdf it is refused as a KB, naming the user's file.
    with pytest.raises(RDFFormatError, match=str(path)) as refused:
        create_app(path)
    assert "semkg-serve-" not in str(refused.value)


@pytest.mark.parametrize(
    ("name", "text", "fragment"),
    [
        ("bad.nq", "<http://e/a> <http://e/p> .\n", "line 1"),
        ("bad.trig", "<http://e/g> { <http://e/a> <http://e/p> }\n", "TriG"),
        ("data.n3", "<http://e/a> <http://e/p> <http://e/b> .\n", "cannot tell the RDF format"),
    ],
)
def test_any_rdf_errors_name_the_file(tmp_path: Path, name: str, text: str, fragment: str) -> None:
    path = write(tmp_path / name, text)
    done = subprocess.run(
        [sys.executable, "-m", "semkg", "serve", "--any-rdf", str(path), "--port", "1"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 1
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("semkg: error:") and str(path) in last and fragment in last, last
    assert "semkg-serve-" not in done.stderr


def test_a_kb_in_nquads_or_trig_points_to_any_rdf(tmp_path: Path) -> None:
    for name in ("kb.nq", "kb.trig"):
        path = write(tmp_path / name, "")
        with pytest.raises(RDFFormatError, match="--any-rdf"):
            load_snapshot(path)


def test_any_rdf_reload_swaps_the_dataset(tmp_path: Path) -> None:
    path = write(tmp_path / "data.nq", "<http://e/a> <http://e/p> <http://e/b> <http://e/g> .\n")
    ask = {"query": "ASK { GRAPH <http://e/g2> { ?s ?p ?o } }"}
    with _serving(path, "--reload-kb") as url:
        assert httpx.get(url + "/sparql", params=ask).json()["boolean"] is False
        write(path, "<http://e/a> <http://e/p> <http://e/b> <http://e/g2> .\n# rewritten\n")
        deadline = time.monotonic() + 60
        while httpx.get(url + "/health").json()["generation"] < 2:
            assert time.monotonic() < deadline, "the dataset was not reloaded"
            time.sleep(0.1)
        assert httpx.get(url + "/sparql", params=ask).json()["boolean"] is True


@pytest.mark.parametrize(
    ("method", "url", "content_type", "body", "status", "fragment"),
    [
        ("GET", [("query", "ASK {}"), ("query", "ASK {}")], None, b"", 400, "2 'query'"),
        (
            "POST",
            [("query", "ASK {}")],
            "application/x-www-form-urlencoded",
            b"query=ASK",
            400,
            "2 'query'",
        ),
        ("POST", [("query", "ASK {}")], "application/sparql-query", b"ASK {}", 400, "send one"),
        ("POST", [], "application/sparql-query; charset=UTF-16", b"ASK {}", 415, "UTF-8"),
        ("POST", [], "application/sparql-query", "ASK {}".encode("utf-16"), 400, "not UTF-8"),
        ("POST", [], "application/x-www-form-urlencoded", b"query=%FF", 400, "not UTF-8"),
        ("POST", [], None, b"query=ASK", 415, "no content type"),
        ("POST", [], "application/sparql-update", b"CLEAR ALL", 403, "read-only"),
        ("POST", [], "application/x-www-form-urlencoded", b"update=CLEAR+ALL", 403, "read-only"),
        ("GET", [("query", "ASK {}"), ("named-graph-uri", "g")], None, b"", 400, "absolute IRI"),
        ("PUT", [("query", "ASK {}")], None, b"", 405, "GET or POST"),
    ],
)
def test_read_request_refusals(
    method: str,
    url: list[tuple[str, str]],
    content_type: str | None,
    body: bytes,
    status: int,
    fragment: str,
) -> None:
    with pytest.raises(Refusal) as refused:
        read_request(method, url, content_type, body)
    assert refused.value.status == status and fragment in refused.value.message


def test_read_request_merges_the_url_and_the_form() -> None:
    asked = read_request(
        "POST",
        [("default-graph-uri", _G1)],
        "application/x-www-form-urlencoded; charset=utf-8",
        b"query=ASK+%7B%7D&named-graph-uri=" + _G2.encode(),
    )
    assert asked.text == "ASK {}"
    assert asked.dataset == Dataset(default_graphs=(_G1,), named_graphs=(_G2,))
    assert read_request("HEAD", [("query", "ASK {}")], None, b"").dataset is None
