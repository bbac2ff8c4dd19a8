"""Where queries run: rdflib in memory, Oxigraph embedded, or an endpoint.

Every backend answers the same bound query text (see
:mod:`semkg.sparql.queryfile`) with the same :class:`QueryResult`: RDF terms
become plain Python values (IRIs and strings as ``str``, numbers as ``int`` or
``float``, booleans as ``bool``, unbound as ``None``), so answers compare
equal across backends.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import pyoxigraph
from rdflib import BNode, Graph, Literal, URIRef

from semkg._rdfterms import OXIGRAPH_FORMATS, literal_value, rdf_file
from semkg.errors import QueryError, RDFFormatError, first_line
from semkg.kb import KnowledgeBase
from semkg.namespace import DEFAULT_KB_BASE
from semkg.rdf import guess_format, kb_to_graph, ntriples_stream
from semkg.sparql.functions import oxigraph_functions, register_rdflib_functions

__all__ = [
    "OXIGRAPH_MIN_BYTES",
    "Backend",
    "OxigraphBackend",
    "QueryResult",
    "RdflibBackend",
    "Value",
    "kb_store",
    "load_store",
    "open_kb",
    "rows_equal",
    "term_value",
]

Value = str | int | float | bool | None

#: KB files at least this large open in Oxigraph when the engine is "auto".
OXIGRAPH_MIN_BYTES = 2_000_000


def term_value(kind: str, value: str, datatype: str | None = None) -> Value:
    """A Python value for an RDF term given as kind (``uri``, ``bnode``,
    ``literal``), lexical form and datatype IRI.

    Examples
    --------
    >>> term_value("literal", "27", "http://www.w3.org/2001/XMLSchema#nonNegativeInteger")
    27
    >>> term_value("literal", "INF", "http://www.w3.org/2001/XMLSchema#double")
    inf
    """
    if kind == "bnode":
        return f"_:{value}"
    if kind != "literal":
        return value
    return literal_value(value, datatype)


@dataclass(frozen=True)
class QueryResult:
    """The answer of a SELECT (``variables`` and ``rows``) or ASK (``boolean``)."""

    variables: tuple[str, ...]
    rows: tuple[dict[str, Value], ...]
    boolean: bool | None = None
    backend: str = field(default="", compare=False)

    def __len__(self) -> int:
        return len(self.rows)

    def __iter__(self) -> Iterator[dict[str, Value]]:
        return iter(self.rows)

    def column(self, name: str) -> list[Value]:
        """The values of one variable, row by row."""
        if name not in self.variables:
            raise QueryError(f"the result has no variable {name!r} ({', '.join(self.variables)})")
        return [row.get(name) for row in self.rows]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready form."""
        if self.boolean is not None:
            return {"boolean": self.boolean}
        return {"variables": list(self.variables), "rows": [dict(r) for r in self.rows]}


@runtime_checkable
class Backend(Protocol):
    """Something that answers SPARQL query text."""

    name: str

    def select(self, query: str) -> QueryResult:
        """Run a SELECT or ASK query."""


def _rdflib_value(term: object) -> Value:
    if term is None:
        return None
    if isinstance(term, Literal):
        datatype = str(term.datatype) if term.datatype is not None else None
        return term_value("literal", str(term), datatype)
    if isinstance(term, BNode):
        return term_value("bnode", str(term))
    if isinstance(term, URIRef):
        return str(term)
    return str(term)


class RdflibBackend:
    """Queries over an rdflib :class:`~rdflib.Graph` (with the extension functions)."""

    name = "rdflib"

    def __init__(self, graph: Graph) -> None:
        register_rdflib_functions()
        self.graph = graph

    def select(self, query: str) -> QueryResult:
        try:
            result = self.graph.query(query)
            if result.type == "ASK":
                return QueryResult((), (), bool(result.askAnswer), self.name)
            if result.type != "SELECT":
                raise QueryError(f"only SELECT and ASK queries are supported, got {result.type}")
            variables = tuple(str(v) for v in (result.vars or []))
            rows = tuple(
                {v: _rdflib_value(row[i]) for i, v in enumerate(variables)}  # type: ignore[index]
                for row in result
            )
        except QueryError:
            raise
        except Exception as err:  # pyparsing and evaluation errors of many types
            raise QueryError(f"rdflib cannot run the query: {first_line(err)}") from err
        return QueryResult(variables, rows, None, self.name)


def _oxigraph_value(term: object) -> Value:
    if term is None:
        return None
    if isinstance(term, pyoxigraph.Literal):
        return term_value("literal", term.value, term.datatype.value)
    if isinstance(term, pyoxigraph.BlankNode):
        return term_value("bnode", term.value)
    if isinstance(term, pyoxigraph.NamedNode):
        return term.value
    return str(term)


class OxigraphBackend:
    """Queries over a :class:`pyoxigraph.Store` (with the extension functions)."""

    name = "oxigraph"

    def __init__(self, store: pyoxigraph.Store) -> None:
        self.store = store
        self._functions = oxigraph_functions()

    def select(self, query: str) -> QueryResult:
        try:
            result = self.store.query(query, custom_functions=self._functions)
        except (SyntaxError, OSError, ValueError, RuntimeError) as err:
            # RuntimeError: a function Oxigraph does not know, e.g. another tool's extension.
            raise QueryError(f"Oxigraph cannot run the query: {first_line(err)}") from err
        if isinstance(result, pyoxigraph.QueryBoolean):
            return QueryResult((), (), bool(result), self.name)
        if not isinstance(result, pyoxigraph.QuerySolutions):
            raise QueryError("only SELECT and ASK queries are supported, got CONSTRUCT/DESCRIBE")
        variables = tuple(v.value for v in result.variables)
        try:
            rows = _oxigraph_rows(variables, result)
        except (OSError, ValueError) as err:
            raise QueryError(f"Oxigraph failed while evaluating: {first_line(err)}") from err
        return QueryResult(variables, rows, None, self.name)


def _oxigraph_rows(
    variables: tuple[str, ...], solutions: pyoxigraph.QuerySolutions
) -> tuple[dict[str, Value], ...]:
    """Rows of plain values, converted as fast as Python allows.

    Iterating a solution yields its terms in variable order (unbound as
    None), so no term is looked up by name, and the two common kinds are told
    by their exact class; on a 1,000 x 10 answer this is about half the cost
    of indexing each solution by variable name.
    """
    literal, named = pyoxigraph.Literal, pyoxigraph.NamedNode
    rows = []
    for solution in solutions:
        row: dict[str, Value] = {}
        for name, term in zip(variables, solution, strict=True):
            kind = term.__class__
            if kind is literal:
                row[name] = term_value("literal", term.value, term.datatype.value)
            elif kind is named:
                row[name] = term.value
            else:
                row[name] = _oxigraph_value(term)
        rows.append(row)
    return tuple(rows)


def load_store(path: str | os.PathLike[str], *, format: str | None = None) -> pyoxigraph.Store:
    """An in-memory Oxigraph store holding one RDF file (any serialisation).

    Raises
    ------
    RDFFormatError
        For a missing or unparseable file.
    """
    file, name = rdf_file(path, format)
    store = pyoxigraph.Store()
    fmt = OXIGRAPH_FORMATS.get(name, pyoxigraph.RdfFormat.TURTLE)
    try:
        store.bulk_load(path=file, format=fmt)
    except (SyntaxError, ValueError, OSError) as err:
        raise RDFFormatError(f"{file}: cannot parse as RDF ({first_line(err)})") from err
    return store


def kb_store(kb: KnowledgeBase, *, base: str = DEFAULT_KB_BASE) -> pyoxigraph.Store:
    """An in-memory Oxigraph store holding the KB's RDF."""
    store = pyoxigraph.Store()
    store.bulk_load(ntriples_stream(kb, base=base), format=pyoxigraph.RdfFormat.N_TRIPLES)
    return store


def open_kb(
    source: str | os.PathLike[str] | KnowledgeBase | Graph | pyoxigraph.Store,
    *,
    engine: str = "auto",
    format: str | None = None,
) -> Backend:
    """A local backend for a KB file, KB object, graph or store.

    Parameters
    ----------
    source
        A KB file in any RDF serialisation, a fitted :class:`KnowledgeBase`,
        an rdflib graph or an Oxigraph store.
    engine : {"auto", "rdflib", "oxigraph"}
        ``auto`` uses Oxigraph for files of :data:`OXIGRAPH_MIN_BYTES` or
        more and for KB objects, rdflib for small files.
    """
    if engine not in ("auto", "rdflib", "oxigraph"):
        raise QueryError(f"unknown engine {engine!r}; expected auto, rdflib or oxigraph")
    if isinstance(source, Graph):
        return RdflibBackend(source) if engine != "oxigraph" else _graph_to_oxigraph(source)
    if isinstance(source, pyoxigraph.Store):
        if engine == "rdflib":
            raise QueryError("an Oxigraph store cannot be queried with the rdflib engine")
        return OxigraphBackend(source)
    if isinstance(source, KnowledgeBase):
        if engine == "rdflib":
            return RdflibBackend(kb_to_graph(source))
        return OxigraphBackend(kb_store(source))
    file = Path(source)
    if not file.is_file():
        raise RDFFormatError(f"{file}: no such file")
    use_oxigraph = engine == "oxigraph" or (
        engine == "auto" and file.stat().st_size >= OXIGRAPH_MIN_BYTES
    )
    if use_oxigraph:
        return OxigraphBackend(load_store(file, format=format))
    graph = Graph(bind_namespaces="none")
    try:
        graph.parse(file, format=format or guess_format(file))
    except Exception as err:  # rdflib raises many unrelated types on bad input
        raise RDFFormatError(f"{file}: cannot parse as RDF ({first_line(err)})") from err
    return RdflibBackend(graph)


def _graph_to_oxigraph(graph: Graph) -> OxigraphBackend:
    store = pyoxigraph.Store()
    store.bulk_load(
        graph.serialize(format="nt", encoding="utf-8"), format=pyoxigraph.RdfFormat.N_TRIPLES
    )
    return OxigraphBackend(store)


def rows_equal(
    left: Sequence[Mapping[str, Value]], right: Sequence[Mapping[str, Value]], *, rel: float = 1e-9
) -> bool:
    """True when two row lists agree, numbers up to a relative tolerance."""
    if len(left) != len(right):
        return False
    for a, b in zip(left, right, strict=False):
        if a.keys() != b.keys():
            return False
        for key in a:
            x, y = a[key], b[key]
            if isinstance(x, float) or isinstance(y, float):
                if not isinstance(x, (int, float)) or not isinstance(y, (int, float)):
                    return False
                if abs(x - y) > rel * max(1.0, abs(x), abs(y)):
                    return False
            elif x != y:
                return False
    return True
