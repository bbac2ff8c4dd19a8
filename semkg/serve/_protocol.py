"""The read-only rules and content negotiation of the SPARQL endpoint.

A query is parsed (rdflib's SPARQL 1.1 grammar) *before* it reaches
Oxigraph, and refused when it is an update (``INSERT``, ``DELETE``,
``LOAD``, ``CLEAR``, ...) or uses ``SERVICE`` anywhere, including inside
``FILTER EXISTS`` or a sub-query. Inspecting the parse tree rather than the
text means a keyword in a comment, a string or an IRI fools nothing.
Oxigraph is built with an HTTP client and would otherwise follow ``SERVICE``
to any host, so a query the parser cannot read is refused too.

rdflib's parser (pyparsing) keeps state between calls and gives wrong
answers when two threads parse at once, so parsing holds a lock.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from dataclasses import dataclass
from enum import Enum
from typing import Any

from pyparsing import ParseBaseException
from rdflib.plugins.sparql.parser import parseQuery, parseUpdate
from rdflib.plugins.sparql.parserutils import CompValue

__all__ = [
    "QueryForm",
    "Refusal",
    "ResultFormat",
    "inspect_query",
    "negotiate",
]


class Refusal(Exception):
    """A request the endpoint will not serve: an HTTP status and one line."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


class QueryForm(str, Enum):
    """The four SPARQL query forms."""

    SELECT = "SELECT"
    ASK = "ASK"
    CONSTRUCT = "CONSTRUCT"
    DESCRIBE = "DESCRIBE"

    @property
    def is_graph(self) -> bool:
        """True for the forms whose answer is RDF triples."""
        return self in (QueryForm.CONSTRUCT, QueryForm.DESCRIBE)


@dataclass(frozen=True)
class ResultFormat:
    """A serialisation the endpoint can answer in.

    ``oxigraph`` names the ``pyoxigraph.QueryResultsFormat`` (solutions) or
    ``pyoxigraph.RdfFormat`` (triples) attribute.
    """

    media_type: str
    oxigraph: str
    graph: bool


_SOLUTION_FORMATS = (
    ResultFormat("application/sparql-results+json", "JSON", False),
    ResultFormat("application/sparql-results+xml", "XML", False),
    ResultFormat("text/csv", "CSV", False),
    ResultFormat("text/tab-separated-values", "TSV", False),
)
_GRAPH_FORMATS = (
    ResultFormat("text/turtle", "TURTLE", True),
    ResultFormat("application/n-triples", "N_TRIPLES", True),
    ResultFormat("application/ld+json", "JSON_LD", True),
    ResultFormat("application/rdf+xml", "RDF_XML", True),
)
#: Accepted aliases of the media types above.
_ALIASES = {
    "application/json": "application/sparql-results+json",
    "application/xml": "application/sparql-results+xml",
    "text/xml": "application/sparql-results+xml",
    "text/plain": "application/n-triples",
    "application/x-turtle": "text/turtle",
    "application/json+ld": "application/ld+json",
}
_PARSER_LOCK = threading.Lock()
_UPDATE_NAMES = {
    "Load": "LOAD",
    "Clear": "CLEAR",
    "Drop": "DROP",
    "Create": "CREATE",
    "Add": "ADD",
    "Move": "MOVE",
    "Copy": "COPY",
    "InsertData": "INSERT DATA",
    "DeleteData": "DELETE DATA",
    "DeleteWhere": "DELETE WHERE",
    "Modify": "DELETE/INSERT",
}


def _nodes(tree: Any) -> Iterator[CompValue]:
    """Every parse-tree node under *tree* (depth first, iteratively)."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, CompValue):
            yield node
            stack.extend(node.values())
        elif isinstance(node, (list, tuple)) or type(node).__name__ == "ParseResults":
            stack.extend(node)


def _update_kind(text: str) -> str | None:
    try:
        with _PARSER_LOCK:
            tree = parseUpdate(text)
    except ParseBaseException:
        return None
    for node in _nodes(tree):
        if node.name in _UPDATE_NAMES:
            return _UPDATE_NAMES[node.name]
    return "update"


def inspect_query(text: str) -> QueryForm:
    """The form of a read-only query; :class:`Refusal` for anything else.

    Examples
    --------
    >>> inspect_query("SELECT * WHERE { ?s ?p ?o } # SERVICE <x> in a comment")
    <QueryForm.SELECT: 'SELECT'>
    >>> try:
    ...     inspect_query("LOAD <http://example.org/data.ttl>")
    ... except Refusal as refusal:
    ...     print(refusal.status, refusal.message)
    403 SPARQL Update (LOAD) is refused: this endpoint is read-only
    """
    if not text.strip():
        raise Refusal(400, "the query is empty")
    try:
        with _PARSER_LOCK:
            tree = parseQuery(text)
    except ParseBaseException as err:
        kind = _update_kind(text)
        if kind is not None:
            raise Refusal(
                403, f"SPARQL Update ({kind}) is refused: this endpoint is read-only"
            ) from err
        raise Refusal(
            400, f"cannot parse the SPARQL query: {err.msg} (line {err.lineno}, column {err.col})"
        ) from err
    form: QueryForm | None = None
    for node in _nodes(tree):
        if node.name == "ServiceGraphPattern":
            raise Refusal(
                403,
                "SERVICE (federated query) is refused: this endpoint only "
                "answers from its own knowledge base",
            )
        if form is None and node.name.endswith("Query"):
            form = QueryForm(node.name[: -len("Query")].upper())
    if form is None:
        raise Refusal(400, "cannot tell the form of the SPARQL query")
    return form


def _accepted(header: str) -> list[tuple[float, int, str]]:
    """``(q, position, media range)`` of an Accept header, best first."""
    ranges = []
    for position, part in enumerate(header.split(",")):
        fields = [f.strip() for f in part.split(";")]
        media = fields[0].lower()
        if not media:
            continue
        q = 1.0
        for field in fields[1:]:
            if field.startswith("q="):
                try:
                    q = float(field[2:])
                except ValueError:
                    q = 0.0
        if q > 0:
            ranges.append((-q, position, _ALIASES.get(media, media)))
    ranges.sort()
    return [(-q, p, m) for q, p, m in ranges]


def negotiate(form: QueryForm, accept: str | None) -> ResultFormat:
    """The result format for *form* that the ``Accept`` header prefers.

    JSON (solutions) and Turtle (triples) when the header is missing or
    says ``*/*``; :class:`Refusal` 406 when it accepts nothing on offer.

    Examples
    --------
    >>> negotiate(QueryForm.SELECT, "text/csv;q=0.5, application/sparql-results+xml").oxigraph
    'XML'
    >>> negotiate(QueryForm.CONSTRUCT, "text/html,*/*;q=0.8").media_type
    'text/turtle'
    """
    offers = _GRAPH_FORMATS if form.is_graph else _SOLUTION_FORMATS
    if not accept or not accept.strip():
        return offers[0]
    by_type = {f.media_type: f for f in offers}
    for _, _, media in _accepted(accept):
        if media in by_type:
            return by_type[media]
        if media in ("*/*", "*"):
            return offers[0]
        if media.endswith("/*"):
            family = media[:-1]
            for offer in offers:
                if offer.media_type.startswith(family):
                    return offer
    raise Refusal(
        406,
        f"cannot answer a {form.value} query in {accept!r}; available: "
        + ", ".join(f.media_type for f in offers),
    )
