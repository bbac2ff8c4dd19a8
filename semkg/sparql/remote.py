"""A SPARQL 1.1 endpoint over HTTP, and the Graph Store Protocol push.

Only the standard library (:mod:`urllib`) is used, so the core has no HTTP
dependency. Queries go as ``application/x-www-form-urlencoded`` POSTs
(SPARQL 1.1 Protocol) asking for ``application/sparql-results+json``; a KB
is pushed with one ``PUT`` (SPARQL 1.1 Graph Store HTTP Protocol), which
replaces the target graph in a single request, so readers of the store see
either the old or the new KB.

Endpoints of common stores (query URL / graph store URL)::

    Oxigraph server   http://HOST:7878/query            http://HOST:7878/store
    Apache Jena Fuseki http://HOST:3030/DS/query        http://HOST:3030/DS/data
    GraphDB           http://HOST:7200/repositories/R   http://HOST:7200/repositories/R/rdf-graphs/service
"""

from __future__ import annotations

import json
import os
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass
from typing import Any

from semkg._rdfterms import rdf_file
from semkg.errors import QueryError, RDFFormatError
from semkg.sparql.backends import QueryResult, Value, term_value

__all__ = ["CONTENT_TYPES", "EndpointBackend", "PushResult", "push_file"]

#: Media type of each rdflib format name, for the Graph Store Protocol.
CONTENT_TYPES: dict[str, str] = {
    "turtle": "text/turtle",
    "nt": "application/n-triples",
    "json-ld": "application/ld+json",
    "xml": "application/rdf+xml",
}

_USER_AGENT = "semkg-sparql/0.1"


def _http_error(url: str, err: urllib.error.HTTPError) -> QueryError:
    try:
        body = err.read().decode("utf-8", "replace").strip()
    except OSError:
        body = ""
    detail = body.splitlines()[0][:300] if body else err.reason
    return QueryError(f"{url}: HTTP {err.code} ({detail})")


def _check_url(url: str) -> str:
    parsed = urllib.parse.urlparse(url)
    if parsed.scheme not in ("http", "https") or not parsed.netloc:
        raise QueryError(f"endpoint must be an http(s) URL, found {url!r}")
    return url


class EndpointBackend:
    """A remote SPARQL 1.1 query endpoint.

    Parameters
    ----------
    url
        The query endpoint, e.g. ``http://127.0.0.1:7878/query``.
    default_graph
        IRI of the graph to query as the default graph
        (``default-graph-uri``), e.g. the one ``semkg push --graph`` wrote.
    timeout
        Seconds to wait for an answer.
    """

    name = "endpoint"

    def __init__(
        self, url: str, *, default_graph: str | None = None, timeout: float = 60.0
    ) -> None:
        self.url = _check_url(url)
        self.default_graph = default_graph
        self.timeout = timeout

    def select(self, query: str) -> QueryResult:
        fields = [("query", query)]
        if self.default_graph:
            fields.append(("default-graph-uri", self.default_graph))
        request = urllib.request.Request(
            self.url,
            data=urllib.parse.urlencode(fields).encode("utf-8"),
            method="POST",
            headers={
                "Content-Type": "application/x-www-form-urlencoded",
                "Accept": "application/sparql-results+json",
                "User-Agent": _USER_AGENT,
            },
        )
        try:
            with urllib.request.urlopen(request, timeout=self.timeout) as response:
                payload: dict[str, Any] = json.load(response)
        except urllib.error.HTTPError as err:
            raise _http_error(self.url, err) from err
        except urllib.error.URLError as err:
            raise QueryError(f"{self.url}: cannot reach the endpoint ({err.reason})") from err
        except (OSError, ValueError) as err:
            raise QueryError(f"{self.url}: not a SPARQL JSON answer ({err})") from err
        return _parse_json_results(payload, self.url)


def _parse_json_results(payload: dict[str, Any], url: str) -> QueryResult:
    if "boolean" in payload:
        return QueryResult((), (), bool(payload["boolean"]), "endpoint")
    try:
        variables = tuple(payload["head"]["vars"])
        bindings = payload["results"]["bindings"]
    except (KeyError, TypeError) as err:
        raise QueryError(f"{url}: SPARQL JSON answer without head/results ({err})") from err
    rows = []
    for binding in bindings:
        row: dict[str, Value] = {}
        for name in variables:
            term = binding.get(name)
            if term is None:
                row[name] = None
                continue
            kind = {"typed-literal": "literal"}.get(term["type"], term["type"])
            datatype = term.get("datatype")
            if kind == "literal" and datatype is None and "xml:lang" not in term:
                datatype = "http://www.w3.org/2001/XMLSchema#string"
            row[name] = term_value(kind, term["value"], datatype)
        rows.append(row)
    return QueryResult(variables, tuple(rows), None, "endpoint")


@dataclass(frozen=True)
class PushResult:
    """What a Graph Store Protocol push did."""

    url: str
    graph: str | None
    status: int
    bytes_sent: int


def push_file(
    path: str | os.PathLike[str],
    endpoint: str,
    *,
    graph: str | None = None,
    format: str | None = None,
    timeout: float = 600.0,
) -> PushResult:
    """Replace a graph of a triple store with an RDF file (Graph Store ``PUT``).

    Parameters
    ----------
    path
        The KB (or any RDF file); its serialisation is sent as it is, with
        the media type of its format.
    endpoint
        The store's Graph Store Protocol URL, e.g.
        ``http://127.0.0.1:7878/store``.
    graph
        The named graph to replace (``?graph=IRI``); the default graph when
        omitted (``?default``).

    Raises
    ------
    RDFFormatError
        For a missing file or unknown format.
    QueryError
        When the store refuses the data or cannot be reached.
    """
    file, fmt = rdf_file(path, format)
    if fmt not in CONTENT_TYPES:
        raise RDFFormatError(f"{file}: cannot push format {fmt!r}")
    _check_url(endpoint)
    if graph is not None:
        parsed = urllib.parse.urlparse(graph)
        if not parsed.scheme:
            raise QueryError(f"graph must be an absolute IRI, found {graph!r}")
        query = urllib.parse.urlencode({"graph": graph})
    else:
        query = "default"
    url = f"{endpoint}{'&' if '?' in endpoint else '?'}{query}"
    size = file.stat().st_size
    with file.open("rb") as body:
        request = urllib.request.Request(
            url,
            data=body,
            method="PUT",
            headers={
                "Content-Type": f"{CONTENT_TYPES[fmt]}; charset=utf-8"
                if fmt != "json-ld"
                else CONTENT_TYPES[fmt],
                "Content-Length": str(size),
                "User-Agent": _USER_AGENT,
            },
        )
        try:
            with urllib.request.urlopen(request, timeout=timeout) as response:
                status = int(response.status)
        except urllib.error.HTTPError as err:
            raise _http_error(endpoint, err) from err
        except urllib.error.URLError as err:
            raise QueryError(f"{endpoint}: cannot reach the graph store ({err.reason})") from err
    return PushResult(url=url, graph=graph, status=status, bytes_sent=size)
