"""The read-only rules, request reading and content negotiation of the SPARQL endpoint.

Whether a query may run is decided by :func:`semkg.sparql.guard.guard_query`,
which rewrites the query into a canonical text (no comments, no ``\\u``
escapes, strings and IRIs re-serialised) and judges that text: updates
(``INSERT``, ``DELETE``, ``LOAD``, ``CLEAR``, ...) and ``SERVICE`` anywhere
are refused, and the canonical text is what Oxigraph runs. Oxigraph is built
with an HTTP client and would otherwise follow ``SERVICE`` to any host. The
endpoint judges inside its time-limited workers (:mod:`._workers`);
:func:`inspect_query` is the same judgement for callers in this process.

:func:`read_request` reads a SPARQL 1.1 Protocol query request (GET, HEAD,
POST form, POST ``application/sparql-query``) into the query text and the
dataset the client asked for with ``default-graph-uri`` and
``named-graph-uri``. Those IRIs only name graphs of the served store: a name
the store does not hold is an empty graph, and nothing is ever fetched.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from urllib.parse import parse_qsl

import pyoxigraph

from semkg.sparql.guard import QueryRefused, guard_query

__all__ = [
    "Dataset",
    "QueryForm",
    "QueryRequest",
    "Refusal",
    "ResultFormat",
    "inspect_query",
    "negotiate",
    "negotiate_kinds",
    "read_request",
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
    try:
        guarded = guard_query(text)
    except QueryRefused as refusal:
        raise Refusal(refusal.status, refusal.message) from None
    if guarded.form is None:
        raise Refusal(400, "cannot tell the form of the SPARQL query")
    return QueryForm(guarded.form)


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


def negotiate_kinds(accept: str | None) -> tuple[ResultFormat | None, ResultFormat | None]:
    """The preferred format for solutions and for triples (None: none fits).

    The engine's answer decides which of the two is used, so the format never
    rests on a guess of the query's form. :class:`Refusal` 406 when the
    header accepts neither kind.

    Examples
    --------
    >>> solutions, triples = negotiate_kinds("text/csv")
    >>> solutions.media_type, triples
    ('text/csv', None)
    """
    chosen: list[ResultFormat | None] = []
    for form in (QueryForm.SELECT, QueryForm.CONSTRUCT):
        try:
            chosen.append(negotiate(form, accept))
        except Refusal:
            chosen.append(None)
    if chosen[0] is None and chosen[1] is None:
        negotiate(QueryForm.SELECT, accept)
    return chosen[0], chosen[1]


_FORM = "application/x-www-form-urlencoded"
_DIRECT = "application/sparql-query"
_UPDATE = "application/sparql-update"
_READ_ONLY = "SPARQL Update is refused: this endpoint is read-only"
_DATASET_KEYS = ("default-graph-uri", "named-graph-uri")


@dataclass(frozen=True)
class Dataset:
    """The RDF dataset a request names with the protocol's parameters.

    When a request names one, it replaces any ``FROM`` / ``FROM NAMED`` of
    the query, as the SPARQL 1.1 Protocol says; the graphs it does not name
    are not part of the query's dataset (an empty tuple is an empty set).
    """

    default_graphs: tuple[str, ...]
    named_graphs: tuple[str, ...]


@dataclass(frozen=True)
class QueryRequest:
    """A query request: the text and the protocol dataset (None: the store's)."""

    text: str
    dataset: Dataset | None


def _media(content_type: str | None) -> tuple[str, str | None]:
    """``(media type, charset)`` of a Content-Type header, lower case."""
    if not content_type:
        return "", None
    media, *params = (part.strip() for part in content_type.split(";"))
    charset = None
    for param in params:
        key, _, value = param.partition("=")
        if key.strip().lower() == "charset":
            charset = value.strip().strip('"').lower()
    return media.lower(), charset


def _utf8(body: bytes, charset: str | None) -> str:
    if charset not in (None, "utf-8", "utf8"):
        raise Refusal(415, f"the request body must be UTF-8, not charset={charset}")
    try:
        return body.decode("utf-8")
    except UnicodeDecodeError as err:
        raise Refusal(400, "the request body is not UTF-8") from err


def _graph_names(params: Sequence[tuple[str, str]], key: str) -> tuple[str, ...]:
    names = []
    for name, value in params:
        if name != key:
            continue
        try:
            pyoxigraph.NamedNode(value)
        except ValueError:
            raise Refusal(400, f"{key} must be an absolute IRI, found {value!r}") from None
        names.append(value)
    return tuple(names)


def read_request(
    method: str,
    url_params: Sequence[tuple[str, str]],
    content_type: str | None,
    body: bytes,
) -> QueryRequest:
    """The query and dataset of a SPARQL 1.1 Protocol query request.

    Parameters
    ----------
    method
        ``GET`` and ``HEAD`` read the URL's parameters; ``POST`` reads a
        form body (with the URL's parameters) or a query body
        (``application/sparql-query``, dataset in the URL).
    url_params
        The URL's parameters in order, repeats kept.
    content_type
        The ``Content-Type`` header of a POST.
    body
        The request body of a POST.

    Raises
    ------
    Refusal
        403 for any update, 415 for another content type or charset, 400 for
        a missing or repeated query or a graph name that is not an IRI.

    Examples
    --------
    >>> read_request("GET", [("query", "ASK {}"), ("named-graph-uri", "http://e/g")], None, b"")
    QueryRequest(text='ASK {}', dataset=Dataset(default_graphs=(), named_graphs=('http://e/g',)))
    >>> try:
    ...     read_request("GET", [("query", "ASK {}"), ("query", "ASK {}")], None, b"")
    ... except Refusal as refusal:
    ...     print(refusal.status, refusal.message)
    400 the request holds 2 'query' parameters; send exactly one
    """
    params = list(url_params)
    texts = [value for name, value in params if name == "query"]
    if method == "POST":
        media, charset = _media(content_type)
        if media == _UPDATE:
            raise Refusal(403, _READ_ONLY)
        if media == _FORM:
            try:
                form = parse_qsl(_utf8(body, charset), keep_blank_values=True, errors="strict")
            except UnicodeDecodeError as err:
                raise Refusal(400, "the form holds a value that is not UTF-8") from err
            params += form
            texts += [value for name, value in form if name == "query"]
        elif media == _DIRECT:
            if texts:
                raise Refusal(400, "a query in the body and a 'query' parameter; send one")
            texts = [_utf8(body, charset)]
        else:
            raise Refusal(
                415,
                f"POST a query as {_FORM} (query=...) or {_DIRECT}, "
                f"not {media or 'no content type'!r}",
            )
    elif method not in ("GET", "HEAD"):
        raise Refusal(405, f"a SPARQL query is sent by GET or POST, not {method}")
    if any(name == "update" for name, _ in params):
        raise Refusal(403, _READ_ONLY)
    if not texts:
        raise Refusal(400, "missing the 'query' parameter")
    if len(texts) > 1:
        raise Refusal(400, f"the request holds {len(texts)} 'query' parameters; send exactly one")
    dataset = None
    if any(name in _DATASET_KEYS for name, _ in params):
        dataset = Dataset(*(_graph_names(params, key) for key in _DATASET_KEYS))
    return QueryRequest(texts[0], dataset)
