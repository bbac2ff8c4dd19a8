"""The named SPARQL queries of ``queries/`` on rdflib, Oxigraph or an endpoint.

Examples
--------
>>> import semkg
>>> from semkg import sparql
>>> kb = semkg.KnowledgeBase().fit(semkg.thesis_episodes())
>>> store = sparql.open_kb(kb)
>>> rows = sparql.run(store, "objects_for_action", actionLabel="cut the apple")
>>> [r["objectLabel"] for r in rows if r["level"].endswith("#Required")]
['knife', 'apple']
>>> sparql.run(store, "actions_for_objects", objectLabel=["pen", "paper"]).rows[0]["actionLabel"]
'write something down'
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from semkg._lazy import load_lazy

if TYPE_CHECKING:
    import pyoxigraph
    from rdflib import Graph

    from semkg.kb import KnowledgeBase
    from semkg.sparql.backends import (
        OXIGRAPH_MIN_BYTES,
        Backend,
        OxigraphBackend,
        QueryResult,
        RdflibBackend,
        Value,
        kb_store,
        load_store,
        open_kb,
        rows_equal,
    )
    from semkg.sparql.functions import (
        beta_cdf,
        beta_ppf,
        beta_sf,
        oxigraph_functions,
        register_rdflib_functions,
    )
    from semkg.sparql.guard import GuardedQuery, QueryRefused, guard_query
    from semkg.sparql.queryfile import (
        Parameter,
        ParamValue,
        QueryFile,
        find_query,
        format_term,
        list_queries,
    )
    from semkg.sparql.remote import EndpointBackend, PushResult, push_file

    Store = Backend | Graph | pyoxigraph.Store | KnowledgeBase | str | os.PathLike[str]

__all__ = [
    "OXIGRAPH_MIN_BYTES",
    "Backend",
    "EndpointBackend",
    "GuardedQuery",
    "OxigraphBackend",
    "Parameter",
    "PushResult",
    "QueryFile",
    "QueryRefused",
    "QueryResult",
    "RdflibBackend",
    "Value",
    "as_backend",
    "beta_cdf",
    "beta_ppf",
    "beta_sf",
    "find_query",
    "fit_to_kb",
    "format_term",
    "guard_query",
    "kb_store",
    "list_queries",
    "load_store",
    "open_kb",
    "oxigraph_functions",
    "push_file",
    "register_rdflib_functions",
    "rows_equal",
    "run",
]

#: Public name -> the module defining it, imported on first use: the SPARQL
#: workers of ``semkg serve`` need the guard and the extension functions, not
#: rdflib and the KB, and start faster without them.
_LAZY: dict[str, str] = {
    **dict.fromkeys(
        (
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
        ),
        "semkg.sparql.backends",
    ),
    **dict.fromkeys(
        ("beta_cdf", "beta_ppf", "beta_sf", "oxigraph_functions", "register_rdflib_functions"),
        "semkg.sparql.functions",
    ),
    **dict.fromkeys(("GuardedQuery", "QueryRefused", "guard_query"), "semkg.sparql.guard"),
    **dict.fromkeys(
        ("Parameter", "ParamValue", "QueryFile", "find_query", "format_term", "list_queries"),
        "semkg.sparql.queryfile",
    ),
    **dict.fromkeys(("EndpointBackend", "PushResult", "push_file"), "semkg.sparql.remote"),
}


def __getattr__(name: str) -> Any:
    return load_lazy(__name__, _LAZY, globals(), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


def as_backend(store: Store) -> Backend:
    """A backend for anything :func:`run` accepts.

    An ``http(s)://`` string is a remote query endpoint; any other string or
    path is a KB file (see :func:`open_kb`).
    """
    from semkg.sparql.backends import Backend, OxigraphBackend, RdflibBackend, open_kb
    from semkg.sparql.remote import EndpointBackend

    if isinstance(store, (RdflibBackend, OxigraphBackend, EndpointBackend)):
        return store
    if isinstance(store, str) and store.startswith(("http://", "https://")):
        return EndpointBackend(store)
    if isinstance(store, Backend):
        return store
    return open_kb(store)


def run(
    store: Store,
    query: str | os.PathLike[str] | QueryFile,
    /,
    *,
    limit: int | None = None,
    offset: int = 0,
    **params: ParamValue | Sequence[ParamValue],
) -> QueryResult:
    """Run a named query (``"objects_for_action"``) or a ``.rq`` file.

    Parameters
    ----------
    store
        A backend, an rdflib graph, an Oxigraph store, a fitted KB, a KB
        file, or the URL of a SPARQL endpoint.
    query
        A shipped query name, the path of a ``.rq`` file, or a parsed
        :class:`QueryFile`.
    limit, offset
        A page of the answer: *limit* rows from row *offset*, in the
        query's order (``LIMIT`` / ``OFFSET``; default every row).
    **params
        Values of the query's ``# param`` lines; a list for a parameter of
        type ``TYPE+``.

    Raises
    ------
    QueryError
        For an unknown query or parameter, a missing or ill-typed value, or a
        query the backend refuses.
    """
    from semkg.sparql.queryfile import QueryFile, find_query

    parsed = query if isinstance(query, QueryFile) else find_query(query)
    backend = as_backend(store)
    text = fit_to_kb(parsed, parsed.bind(**params), backend)
    return backend.select(parsed.page(text, limit=limit, offset=offset))


#: Whether the KB is a sparse file (nodes for the pairs with evidence only).
_ASK_SPARSE = (
    "PREFIX semkg: <https://w3id.org/semkg/ontology#>\n"
    "ASK { ?build semkg:pairStorage semkg:EvidencePairs }"
)
#: Whether the KB file states ``semkg:relevantFor`` on its relevant nodes.
_ASK_INDEXED = (
    "PREFIX semkg: <https://w3id.org/semkg/ontology#>\n"
    "ASK { ?involvement semkg:relevantFor ?action }"
)


def fit_to_kb(query: QueryFile, text: str, backend: Backend) -> str:
    """The bound *text* of *query* for the KB *backend* holds.

    A named query's ``# sparse begin`` ... ``# sparse end`` parts answer the
    pairs a sparse KB file has no node for; on any other KB they are left
    out, so a dense file runs only the patterns over its nodes, on any
    store, with or without semkg's extension functions. Its ``# unindexed
    begin`` ... ``# unindexed end`` parts answer a KB file without
    ``semkg:relevantFor`` (written before semkg stated it); they are left out
    on any other. Of its ``# oxigraph`` and ``# not oxigraph`` parts it keeps
    those for the backend's engine. Either way the rows are those of the whole file: one
    ``ASK`` per kind of part tells whether it can find anything (two small
    queries rather than one that asks both: rdflib parses them faster).
    """
    from semkg.sparql.queryfile import for_engine, without_sparse_parts, without_unindexed_parts

    if query.has_engine_parts:
        text = for_engine(text, oxigraph=backend.name == "oxigraph")
    if query.has_sparse_parts and not backend.select(_ASK_SPARSE).boolean:
        text = without_sparse_parts(text)
    if query.has_unindexed_parts and backend.select(_ASK_INDEXED).boolean:
        text = without_unindexed_parts(text)
    return text
