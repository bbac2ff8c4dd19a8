"""Hostile SPARQL: the endpoint and ``semkg sparql --kb`` cannot be made to
fetch, stall or crash.

A listener socket on 127.0.0.1 stands for "some other host": every SERVICE
spelling below names it, and the tests assert that no connection arrives,
against a real ``semkg serve`` and against the guard directly (hypothesis).
Control tests show that Oxigraph itself, given the same texts without the
guard, does connect: the corpus would fetch if the guard let it through.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pyoxigraph
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pyparsing import ParseBaseException
from rdflib.plugins.sparql.parser import parseQuery
from rdflib.plugins.sparql.parserutils import CompValue

from semkg.cli import main
from semkg.data import thesis_episodes
from semkg.errors import SemkgError
from semkg.kb import KnowledgeBase
from semkg.rdf import write_kb
from semkg.serve._workers import CachedGuard
from semkg.sparql.cache import ByteBoundedCache
from semkg.sparql.guard import (
    DEFAULT_MAX_QUERY_BYTES,
    MAX_DEPTH,
    QueryRefused,
    guard_query,
)

from .servers import answers, await_sparql_workers, free_port, running

RUNAWAY = "SELECT (COUNT(*) AS ?n) WHERE { ?a ?b ?c . ?d ?e ?f . ?g ?h ?i . ?j ?k ?l }"


class Listener:
    """A TCP listener that counts the connections it receives."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(64)
        self.port = int(self.sock.getsockname()[1])
        self.connections = 0
        self._stop = False
        self._thread = threading.Thread(target=self._accept, daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/sparql"

    def _accept(self) -> None:
        while not self._stop:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.connections += 1
            conn.close()

    def settle(self) -> int:
        """The count once connections already on their way have arrived."""
        time.sleep(0.2)
        return self.connections

    def close(self) -> None:
        self._stop = True
        self.sock.close()


@pytest.fixture(scope="module")
def listener() -> Iterator[Listener]:
    server = Listener()
    yield server
    server.close()


@pytest.fixture(scope="module")
def kb_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("hostile") / "kb.ttl"
    write_kb(KnowledgeBase().fit(thesis_episodes()), path)
    return path


@pytest.fixture(scope="module")
def server(kb_file: Path) -> Iterator[str]:
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    with running(
        [
            sys.executable,
            "-m",
            "semkg",
            "serve",
            str(kb_file),
            "--port",
            str(port),
            "--query-timeout",
            "5",
            "--max-body",
            str(2 * 1024 * 1024),
        ],
        lambda: answers(url + "/health"),
        timeout=90,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    ):
        yield url


# -- the corpus ----------------------------------------------------------------
#: SERVICE spellings; ``{U}`` is the listener's IRI. ``live`` marks the texts
#: Oxigraph itself runs and follows (shown by test_oxigraph_alone_would_fetch).
_BODY = "SILENT <{U}> {{ ?a ?b ?c }}"
CORPUS: list[tuple[str, str, bool]] = [
    ("plain", "SELECT * WHERE {{ SERVICE " + _BODY + " }}", True),
    ("lower-case", "SELECT * WHERE {{ service silent <{U}> {{ ?a ?b ?c }} }}", True),
    ("mixed-case", "SELECT * WHERE {{ SeRvIcE " + _BODY + " }}", True),
    ("comment-cr", "SELECT * WHERE {{ # x\rSERVICE " + _BODY + " \n}}", True),
    ("comment-crlf", "SELECT * WHERE {{ # x\r\nSERVICE " + _BODY + " \n}}", True),
    ("comment-lf", "SELECT * WHERE {{ # x\nSERVICE " + _BODY + " \n}}", True),
    ("comment-ff", "SELECT * WHERE {{ # x\fSERVICE " + _BODY + " \n}}", False),
    ("comment-vt", "SELECT * WHERE {{ # x\vSERVICE " + _BODY + " \n}}", False),
    ("comment-nel", "SELECT * WHERE {{ # x\x85SERVICE " + _BODY + " \n}}", False),
    ("comment-ls", "SELECT * WHERE {{ # x\u2028SERVICE " + _BODY + " \n}}", False),
    (
        "comment-after-string",
        'SELECT * WHERE {{ BIND("#" AS ?h) # \rSERVICE ' + _BODY + "\n}}",
        True,
    ),
    ("escape-u", "SELECT * WHERE {{ \\u0053ERVICE " + _BODY + " }}", False),
    ("escape-U", "SELECT * WHERE {{ \\U00000053ERVICE " + _BODY + " }}", False),
    ("escape-tail", "SELECT * WHERE {{ SERVIC\\u0045 " + _BODY + " }}", False),
    (
        "escaped-quote",
        'SELECT * WHERE {{ BIND("\\u0022 AS ?z) SERVICE ' + _BODY + ' BIND(" AS ?y) }}',
        False,
    ),
    ("sub-query", "SELECT * WHERE {{ {{ SELECT * WHERE {{ SERVICE " + _BODY + " }} }} }}", True),
    (
        "filter-exists",
        "SELECT * WHERE {{ ?s ?p ?o FILTER EXISTS {{ SERVICE " + _BODY + " }} }}",
        True,
    ),
    (
        "filter-not-exists",
        "SELECT * WHERE {{ ?s ?p ?o FILTER NOT EXISTS {{ SERVICE " + _BODY + " }} }}",
        True,
    ),
    ("minus", "SELECT * WHERE {{ ?s ?p ?o MINUS {{ SERVICE " + _BODY + " }} }}", True),
    ("graph", "SELECT * WHERE {{ GRAPH ?g {{ SERVICE " + _BODY + " }} }}", False),
    (
        "bind-exists",
        "SELECT * WHERE {{ ?s ?p ?o BIND(EXISTS {{ SERVICE " + _BODY + " }} AS ?x) }}",
        True,
    ),
    ("optional", "SELECT * WHERE {{ ?s ?p ?o OPTIONAL {{ SERVICE " + _BODY + " }} }}", True),
    ("union", "SELECT * WHERE {{ {{ ?s ?p ?o }} UNION {{ SERVICE " + _BODY + " }} }}", True),
    ("glued-number", "SELECT * WHERE {{ ?s ?p 1SERVICE " + _BODY + " }}", True),
    ("glued-boolean", "SELECT * WHERE {{ ?s ?p trueSERVICE " + _BODY + " }}", True),
    ("glued-dot", "SELECT * WHERE {{ ?s ?p ?o.SERVICE " + _BODY + " }}", True),
    ("glued-string", 'SELECT * WHERE {{ ?s ?p "o"SERVICE ' + _BODY + " }}", False),
    ("glued-iri", "SELECT * WHERE {{ ?s ?p <x:o>SERVICE " + _BODY + " }}", False),
    ("long-s", "SELECT * WHERE {{ \u017fERVICE " + _BODY + " }}", False),
    (
        "fullwidth",
        "SELECT * WHERE {{ \uff33\uff25\uff32\uff36\uff29\uff23\uff25 " + _BODY + " }}",
        False,
    ),
    ("ask", "ASK {{ SERVICE " + _BODY + " }}", True),
    ("construct", "CONSTRUCT {{ ?a ?b ?c }} WHERE {{ SERVICE " + _BODY + " }}", True),
    ("describe", "DESCRIBE ?a WHERE {{ SERVICE " + _BODY + " }}", True),
    (
        "variable-endpoint",
        "SELECT * WHERE {{ VALUES ?u {{ <{U}> }} SERVICE ?u {{ ?a ?b ?c }} }}",
        False,
    ),
    ("no-space", "SELECT*WHERE{{SERVICE SILENT<{U}>{{?a ?b ?c}}}}", True),
    # Not SERVICE, but other ways a query names a remote graph: never fetched.
    ("from", "SELECT * FROM <{U}> WHERE {{ ?s ?p ?o }} LIMIT 1", False),
    ("from-named", "SELECT * FROM NAMED <{U}> WHERE {{ GRAPH ?g {{ ?s ?p ?o }} }}", False),
    ("describe-remote", "DESCRIBE <{U}>", False),
    ("prefixed", "PREFIX s: <{U}#> SELECT * WHERE {{ SERVICE SILENT s:x {{ ?a ?b ?c }} }}", False),
]
_IDS = [name for name, _, _ in CORPUS]


def _spell(template: str, listener: Listener) -> str:
    return template.format(U=listener.url)


def _store() -> pyoxigraph.Store:
    """A store in which every pattern of the corpus matches something."""
    store = pyoxigraph.Store()
    node = pyoxigraph.NamedNode("x:o")
    for value in (pyoxigraph.Literal(1), pyoxigraph.Literal(True), pyoxigraph.Literal("o"), node):
        store.add(pyoxigraph.Quad(node, node, value))
    return store


@pytest.mark.parametrize(
    ("name", "template", "live"), [c for c in CORPUS if c[2]], ids=[c[0] for c in CORPUS if c[2]]
)
def test_oxigraph_alone_would_fetch(
    listener: Listener, name: str, template: str, live: bool
) -> None:
    """Control: without the guard, Oxigraph follows these SERVICE spellings."""
    before = listener.settle()
    result = _store().query(_spell(template, listener))
    if not isinstance(result, pyoxigraph.QueryBoolean):
        list(result)
    assert listener.settle() > before, name


@pytest.mark.parametrize(("name", "template", "live"), CORPUS, ids=_IDS)
@pytest.mark.parametrize("method", ["GET", "POST"])
def test_no_service_spelling_reaches_out(
    server: str, listener: Listener, name: str, template: str, live: bool, method: str
) -> None:
    before = listener.settle()
    query = _spell(template, listener)
    if method == "GET":
        answer = httpx.get(server + "/sparql", params={"query": query}, timeout=30)
    else:
        answer = httpx.post(
            server + "/sparql",
            content=query.encode(),
            headers={"Content-Type": "application/sparql-query"},
            timeout=30,
        )
    assert listener.settle() == before, f"{name}: the server connected to the listener"
    assert answer.status_code in (200, 400, 403), answer.text
    if live:
        assert answer.status_code == 403, answer.text
        assert "SERVICE" in answer.json()["error"]
    assert "Traceback" not in answer.text


@pytest.mark.parametrize(("name", "template", "live"), CORPUS, ids=_IDS)
def test_guard_refuses_or_neutralises_every_spelling(
    listener: Listener, name: str, template: str, live: bool
) -> None:
    """What the guard lets through, run in Oxigraph, does not connect."""
    query = _spell(template, listener)
    before = listener.settle()
    try:
        guarded = guard_query(query)
    except QueryRefused as refusal:
        assert refusal.status in (400, 403)
        return
    assert not live, f"{name} was accepted"
    try:
        result = _store().query(guarded.text)
        if not isinstance(result, pyoxigraph.QueryBoolean):
            list(result)
    except SyntaxError:
        pass
    assert listener.settle() == before


@pytest.mark.parametrize(
    "query",
    [
        "SELECT ?service WHERE { ?service ?p ?o }",
        "SELECT * WHERE { ?x ?p ?o FILTER(?o=?myService) }",
        'SELECT * WHERE { ?s ?p "SERVICE <http://x/> { }" }',
        "SELECT * WHERE { <http://example.org/service> ?p ?o }",
        "SELECT * WHERE { ?s ?p ?o } # SERVICE <http://x/> { }",
    ],
)
def test_guard_accepts_the_word_in_strings_iris_and_variables(query: str) -> None:
    assert guard_query(query).form == "SELECT"


@pytest.mark.parametrize(
    "query",
    [
        "SELECT * WHERE { ?s <x:p>?service }",  # '?' could be a path modifier
        "SELECT * WHERE { ?a\\u2070SERVICE ?p ?o }",  # an escape outside strings
        "SELECT * WHERE { ?a⁰SERVICE ?p ?o }",  # a non-ASCII variable name
        "PREFIX service: <http://x/> SELECT * WHERE { ?s service:p ?o }",
    ],
)
def test_guard_refuses_what_an_engine_could_read_otherwise(query: str) -> None:
    with pytest.raises(QueryRefused):
        guard_query(query)


def test_service_is_allowed_on_request(listener: Listener) -> None:
    guarded = guard_query(_spell(CORPUS[0][1], listener), allow_service=True)
    assert guarded.uses_service


# -- fuzz: the guard over composed hostile fragments ----------------------------
_FRAGMENTS = [
    "SELECT * WHERE {",
    "ASK {",
    "CONSTRUCT WHERE {",
    "}",
    "{",
    "(",
    ")",
    "[",
    "]",
    "?s ?p ?o",
    " . ",
    " ; ",
    "FILTER(",
    "FILTER EXISTS {",
    "FILTER NOT EXISTS {",
    "MINUS {",
    "GRAPH ?g {",
    "OPTIONAL {",
    "UNION",
    "BIND(",
    " AS ?x)",
    "{ SELECT * WHERE {",
    "SERVICE",
    "service",
    "SeRvIcE",
    "SILENT",
    "\\u0053ERVICE",
    "SERVIC\\u0045",
    "\\U00000053ERVICE",
    "\u017fERVICE",
    "1SERVICE",
    "trueSERVICE",
    ".SERVICE",
    "#",
    "# c\r",
    "# c\r\n",
    "# c\n",
    "# c\f",
    "# c\x85",
    "# c\u2028",
    "\r",
    "\n",
    "\f",
    "\t",
    '"',
    "'",
    '"""',
    "'''",
    '"x"',
    "'y'",
    '"\\u0022"',
    '"\\"',
    "\\",
    "\\#",
    "<",
    ">",
    "<x:o>",
    "<x:\\u003e>",
    "1",
    "true",
    "?u",
    "$v",
    "?service",
    "VALUES ?u {",
    "PREFIX s: <x:>",
    "s:SERVICE",
    "LOAD",
    "INSERT DATA",
    "DELETE WHERE",
    "&&",
    "||",
    "!",
    "-",
    "^",
    "/",
]


def _rdflib_sees_service(text: str) -> bool:
    """True when rdflib (a second, independent parser) finds a SERVICE pattern."""
    try:
        tree = parseQuery(text)
    except (ParseBaseException, RecursionError, ValueError):
        return False
    stack: list[object] = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, CompValue):
            if node.name == "ServiceGraphPattern":
                return True
            stack.extend(node.values())
        elif isinstance(node, (list, tuple)) or type(node).__name__ == "ParseResults":
            stack.extend(node)  # type: ignore[arg-type]
    return False


def _with_listener(parts: list[str], url: str) -> str:
    return "".join(f"<{url}>" if part == "@ENDPOINT" else part for part in parts)


_hostile = st.lists(st.sampled_from([*_FRAGMENTS, "@ENDPOINT", " "]), min_size=1, max_size=40)


@settings(
    max_examples=400,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(parts=_hostile)
def test_fuzz_guard_never_lets_service_through(listener: Listener, parts: list[str]) -> None:
    query = _with_listener(parts, listener.url)
    before = listener.connections
    try:
        guarded = guard_query(query)
    except SemkgError:
        return
    assert not guarded.uses_service
    assert not _rdflib_sees_service(guarded.text), repr(query)
    try:
        result = _store().query(guarded.text)
        if not isinstance(result, pyoxigraph.QueryBoolean):
            list(result)
    except (SyntaxError, OSError, ValueError):
        pass
    assert listener.settle() == before, repr(query)


@settings(max_examples=400, deadline=None)
@given(text=st.text(max_size=300))
def test_fuzz_guard_raises_only_semkg_errors(text: str) -> None:
    try:
        guarded = guard_query(text)
    except SemkgError:
        return
    assert "\\u" not in guarded.text.replace("\\\\", "")


@settings(max_examples=200, deadline=None)
@given(value=st.text(max_size=40))
def test_strings_keep_their_value(value: str) -> None:
    """The canonical text keeps what a string means, whatever it holds."""
    escaped = "".join(f"\\u{ord(c):04X}" if ord(c) < 0x10000 else f"\\U{ord(c):08X}" for c in value)
    if any(0xD800 <= ord(c) <= 0xDFFF for c in value):
        with pytest.raises(QueryRefused):
            guard_query(f'SELECT ("{escaped}" AS ?v) WHERE {{}}')
        return
    guarded = guard_query(f'SELECT ("{escaped}" AS ?v) WHERE {{}}')
    rows = list(pyoxigraph.Store().query(guarded.text))
    assert rows[0]["v"].value == value


# -- length (point 2) -------------------------------------------------------------
def _values_query(size: int) -> str:
    head, tail = "SELECT (COUNT(*) AS ?n) WHERE { VALUES ?x { ", " } }"
    items, length, index = [], len(head) + len(tail), 0
    while length < size:
        item = f'"item {index}" '
        items.append(item)
        length += len(item)
        index += 1
    return head + "".join(items) + tail


def test_an_overlong_query_is_refused_at_once(server: str) -> None:
    """The 870 KB VALUES query of the report: 413 naming the limit."""
    answer = httpx.post(
        server + "/sparql",
        content=_values_query(870_000).encode(),
        headers={"Content-Type": "application/sparql-query"},
        timeout=30,
    )
    assert answer.status_code == 413
    assert f"limit of {DEFAULT_MAX_QUERY_BYTES} bytes" in answer.json()["error"]


def test_a_long_query_is_judged_in_a_worker_while_others_are_served(server: str) -> None:
    """A query just under the limit is answered; meanwhile a runaway holds the
    other worker and the JSON endpoints keep answering."""
    await_sparql_workers(server, 2)
    query = _values_query(DEFAULT_MAX_QUERY_BYTES - 1000)
    with ThreadPoolExecutor(max_workers=2) as pool:
        runaway = pool.submit(httpx.get, server + "/sparql", params={"query": RUNAWAY}, timeout=60)
        long = pool.submit(
            httpx.post,
            server + "/sparql",
            content=query.encode(),
            headers={"Content-Type": "application/sparql-query"},
            timeout=60,
        )
        objects = httpx.get(server + "/objects", params={"action": "cut the apple"}, timeout=30)
        assert objects.status_code == 200
        answer = long.result()
        assert runaway.result().status_code == 503
    assert answer.status_code == 200, answer.text
    assert int(answer.json()["results"]["bindings"][0]["n"]["value"]) == query.count('"item ')
    await_sparql_workers(server, 2)


def test_the_answer_kind_picks_the_format(server: str) -> None:
    """The format follows what the engine answers, not a guess of the form."""
    construct = "CONSTRUCT WHERE { ?s ?p ?o } LIMIT 1"
    csv = httpx.get(server + "/sparql", params={"query": construct}, headers={"Accept": "text/csv"})
    assert csv.status_code == 406
    assert "cannot answer a CONSTRUCT query" in csv.json()["error"]
    turtle = httpx.get(
        server + "/sparql", params={"query": construct}, headers={"Accept": "text/csv, text/turtle"}
    )
    assert turtle.status_code == 200
    assert turtle.headers["content-type"].startswith("text/turtle")


# -- nesting (point 3) -------------------------------------------------------------
_DEEP = {
    "parentheses-40": "SELECT * WHERE { ?s ?p ?o FILTER(" + "(" * 40 + "?o" + ")" * 40 + ") }",
    "groups-50": "SELECT * WHERE " + "{" * 50 + " ?s ?p ?o " + "}" * 50,
    "optional-40": "SELECT * WHERE { ?s ?p ?o " + "OPTIONAL { ?s ?p ?o " * 40 + "}" * 40 + " }",
    "groups-10000": "SELECT * WHERE " + "{" * 10_000 + " ?s ?p ?o " + "}" * 10_000,
    "bind-chain-5000": "SELECT * WHERE { ?s ?p ?o "
    + " ".join(f"BIND(1 AS ?v{i})" for i in range(5000))
    + " }",
    "not-chain-20000": "SELECT * WHERE { ?s ?p ?o FILTER(" + "!" * 20_000 + "?o) }",
}


@pytest.mark.parametrize("query", list(_DEEP.values()), ids=list(_DEEP))
def test_deep_queries_are_400_with_one_line(server: str, query: str) -> None:
    answer = httpx.post(
        server + "/sparql",
        content=query.encode(),
        headers={"Content-Type": "application/sparql-query"},
        timeout=30,
    )
    assert answer.status_code == 400, answer.text[:300]
    message = answer.json()["error"]
    assert "\n" not in message and "limit" in message
    # The worker survived: the endpoint goes on answering.
    assert httpx.get(server + "/sparql", params={"query": "ASK {}"}).status_code == 200


@pytest.mark.parametrize(
    "query",
    [
        "SELECT * WHERE " + "{" * MAX_DEPTH + " ?s ?p ?o " + "}" * MAX_DEPTH + " LIMIT 1",
        # The report's 500: 30 parentheses in a FILTER, now read by Oxigraph alone.
        "ASK { ?s ?p ?o FILTER(" + "(" * 30 + "?o = 30" + ")" * 30 + ") }",
    ],
    ids=["groups-at-the-limit", "parentheses-30"],
)
def test_nesting_within_the_limit_is_answered(server: str, query: str) -> None:
    answer = httpx.get(server + "/sparql", params={"query": query}, timeout=30)
    assert answer.status_code == 200, answer.text[:300]


def test_cli_refuses_deep_nesting_in_one_line(
    kb_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    query = tmp_path / "deep.rq"
    query.write_text("SELECT * WHERE { ?s ?p ?o FILTER(" + "(" * 40 + "?o" + ")" * 40 + ") }")
    assert main(["sparql", str(query), "--kb", str(kb_file)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nests brackets" in err


# -- memory (point 4) --------------------------------------------------------------
def test_guard_cache_is_bounded_in_bytes() -> None:
    """520 distinct big queries: the worker's cache stays within its budget."""
    guard = CachedGuard(max_query_bytes=2 * 1024 * 1024, cache_bytes=16 * 1024 * 1024)
    for index in range(520):
        text = f"ASK {{ ?s ?p {index} }} #" + "x" * (1024 * 1024)
        guard(text)
        assert guard.cache.nbytes <= guard.cache.max_bytes
    assert guard.cache.nbytes <= 16 * 1024 * 1024
    # Small repeated queries are still cached.
    guard("ASK {}")
    assert guard.cache.get("ASK {}") is not None


def test_byte_bounded_cache_drops_the_oldest() -> None:
    cache: ByteBoundedCache[str] = ByteBoundedCache(10_000, sizeof=lambda k, v: len(k) + len(v))
    for index in range(100):
        cache.put(f"{index:04d}" + "k" * 196, "v" * 100)
        assert cache.nbytes <= 10_000
    assert len(cache) == 33
    assert cache.get("0000" + "k" * 196) is None
    assert cache.get("0099" + "k" * 196) == "v" * 100


# -- the CLI (point 1) -------------------------------------------------------------
def test_cli_refuses_service_unless_allowed(
    kb_file: Path, tmp_path: Path, listener: Listener, capsys: pytest.CaptureFixture[str]
) -> None:
    query = tmp_path / "federated.rq"
    query.write_text(_spell("SELECT * WHERE {{ # x\rSERVICE " + _BODY + " \n}}", listener))
    before = listener.settle()
    assert main(["sparql", str(query), "--kb", str(kb_file), "--engine", "oxigraph"]) == 1
    assert "SERVICE" in capsys.readouterr().err
    assert listener.settle() == before
    code = main(
        ["sparql", str(query), "--kb", str(kb_file), "--engine", "oxigraph", "--allow-service"]
    )
    assert code == 0
    assert listener.settle() > before


def test_cli_stops_a_runaway_query(kb_file: Path, tmp_path: Path) -> None:
    query = tmp_path / "runaway.rq"
    query.write_text(RUNAWAY)
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "semkg",
            "sparql",
            str(query),
            "--kb",
            str(kb_file),
            "--engine",
            "oxigraph",
            "--timeout",
            "1",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 1
    assert done.stderr.strip().endswith("the time limit of 1 s (--timeout)")
    assert done.stdout == ""


@pytest.mark.parametrize(
    "query", ["DESCRIBE <x:o>", "SELECT * WHERE { ?s ?p }"], ids=["describe", "syntax"]
)
def test_cli_errors_from_the_query_thread_are_one_line(
    kb_file: Path, tmp_path: Path, query: str
) -> None:
    """An error raised where the query ran reaches the user as one line only
    (no engine object is left to be dropped, noisily, by another thread)."""
    path = tmp_path / "q.rq"
    path.write_text(query)
    done = subprocess.run(
        [sys.executable, "-m", "semkg", "sparql", str(path), "--kb", str(kb_file)]
        + ["--engine", "oxigraph"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 1
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("semkg: error: "), done.stderr
