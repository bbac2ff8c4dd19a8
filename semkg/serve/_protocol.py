"""The read-only rules and content negotiation of the SPARQL endpoint.

Whether a query may run is decided by :func:`semkg.sparql.guard.guard_query`,
which rewrites the query into a canonical text (no comments, no ``\\u``
escapes, strings and IRIs re-serialised) and judges that text: updates
(``INSERT``, ``DELETE``, ``LOAD``, ``CLEAR``, ...) and ``SERVICE`` anywhere
are refused, and the canonical text is what Oxigraph runs. Oxigraph is built
with an HTTP client and would otherwise follow ``SERVICE`` to any host. The
endpoint judges inside its time-limited workers (:mod:`._workers`);
:func:`inspect_query` is the same judgement for callers in this process.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from semkg.sparql.guard import QueryRefused, guard_query

__all__ = [
    "QueryForm",
    "Refusal",
    "ResultFormat",
    "inspect_query",
    "negotiate",
    "negotiate_kinds",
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
