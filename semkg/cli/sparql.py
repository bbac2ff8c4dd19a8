"""``semkg sparql``: run a named query or a ``.rq`` file on a KB or an endpoint."""

from __future__ import annotations

import argparse
import re
import sys
import threading

from rich.markup import escape

from semkg.cli._common import (
    OutputFormat,
    add_format_option,
    add_trust_option,
    at_least,
    emit_json,
    emit_rows,
)
from semkg.errors import QueryError
from semkg.rdf import PREFIXES, read_kb
from semkg.sparql import (
    EndpointBackend,
    QueryFile,
    find_query,
    fit_to_kb,
    list_queries,
    open_kb,
)
from semkg.sparql.backends import Backend, QueryResult, Value
from semkg.sparql.guard import guard_query

__all__ = ["parse_params", "register", "run"]

_EPILOG = """\
examples:
  semkg sparql --list
  semkg sparql objects_for_action --kb kb.ttl --param actionLabel="cut the apple"
  semkg sparql objects_for_action --kb kb.ttl --param actionLabel="cut the apple" \\
      --param all=true
  semkg sparql actions_for_objects --kb kb.ttl --param objectLabel=pen,paper --format json
  semkg sparql actions_for_objects --kb kb.ttl --param objectLabel=pen \\
      --param objectLabel=paper --param closedWorld=true
  semkg sparql confident_pairs --kb kb.ttl --param rate=0.8 --param credibility=0.95
  semkg sparql my_query.rq --kb kb.jsonld
  semkg sparql objects_for_action --kb big.nt --param actionLabel="cut the apple" \\
      --param all=true --limit 50 --offset 50
  semkg sparql kb_summary --endpoint http://127.0.0.1:7878/query --graph https://example.org/kb

A parameter of type TYPE+ takes several values: repeat --param, or separate
them by commas (write \\, for a comma inside a value). Values are bound as
escaped RDF terms, never pasted into the query text.

With --kb a query may not use SERVICE (federated query: it would make the
engine fetch from the network) unless --allow-service is given, and may not
nest brackets deeper than 32; every query stops at --timeout.
"""

#: Longest query text ``semkg sparql --kb`` accepts, in bytes.
_MAX_QUERY_BYTES = 16 * 1024 * 1024
#: Stack of the thread that runs the query: the engines recurse on the query.
_QUERY_STACK_BYTES = 256 * 1024 * 1024


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``sparql`` sub-command."""
    parser = subparsers.add_parser(
        "sparql",
        help="run a named SPARQL query (queries/*.rq) or a .rq file",
        description=(
            "Run a SPARQL query on a KB file (rdflib, or Oxigraph for large files), "
            "or on a SPARQL 1.1 endpoint. The query's '# param' header lines declare "
            "its parameters."
        ),
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("query", nargs="?", metavar="NAME_OR_FILE.rq", help="query name or file")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--kb", metavar="FILE", help="KB file in any RDF serialisation")
    source.add_argument("--endpoint", metavar="URL", help="SPARQL 1.1 query endpoint")
    parser.add_argument(
        "--graph", metavar="IRI", help="with --endpoint: query this named graph as default graph"
    )
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a parameter value (repeatable)",
    )
    parser.add_argument(
        "--engine",
        choices=["auto", "rdflib", "oxigraph"],
        default="auto",
        help="local engine for --kb (default: auto, Oxigraph for large files)",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=60.0,
        metavar="S",
        help="stop the query after S seconds (default: 60)",
    )
    parser.add_argument(
        "--allow-service",
        action="store_true",
        help="with --kb: let the query use SERVICE to fetch from other endpoints "
        "(refused by default)",
    )
    parser.add_argument(
        "--limit",
        type=at_least(1),
        metavar="N",
        help="a page of N rows (from --offset), in the query's order",
    )
    parser.add_argument(
        "--offset",
        type=at_least(0),
        default=0,
        metavar="K",
        help="skip the first K rows of the answer (default: 0)",
    )
    parser.add_argument("--list", action="store_true", help="list the shipped queries and exit")
    add_trust_option(parser)
    add_format_option(parser)
    parser.set_defaults(func=run)


def parse_params(query: QueryFile, items: list[str]) -> dict[str, str | list[str]]:
    """``NAME=VALUE`` items as keyword arguments of :meth:`QueryFile.bind`.

    Raises
    ------
    QueryError
        For an item without ``=`` or an unknown name.
    """
    values: dict[str, list[str]] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip().lstrip("?")
        if not sep or not name:
            raise QueryError(f"--param {item!r}: expected NAME=VALUE")
        parameter = query.parameter(name)
        if parameter.many:
            parts = [p.replace("\\,", ",") for p in re.split(r"(?<!\\),", value)]
            values.setdefault(name, []).extend(p.strip() for p in parts)
        else:
            values.setdefault(name, []).append(value)
    return {k: v if query.parameter(k).many or len(v) > 1 else v[0] for k, v in values.items()}


def _short(value: Value) -> Value:
    if isinstance(value, str):
        for prefix, namespace in {**PREFIXES, "kb": "https://w3id.org/semkg/kb/"}.items():
            if value.startswith(namespace) and len(value) > len(namespace):
                return f"{prefix}:{value[len(namespace) :]}"
    return value


def _first_sentence(text: str) -> str:
    sentence = text.split(": ", 1)[0].split("; ", 1)[0].split(". ", 1)[0]
    return sentence if len(sentence) <= 90 else sentence[:89] + "…"


def _list() -> int:
    rows = []
    for name in list_queries():
        query = find_query(name)
        rows.append(
            {
                "query": name,
                "parameters": ", ".join(p.header().split(" -- ")[0] for p in query.parameters),
                "summary": escape(_first_sentence(query.summary)),
            }
        )
    emit_rows(rows, ["query", "parameters", "summary"], OutputFormat.TABLE, title="queries")
    return 0


def _detached(err: BaseException) -> BaseException:
    """*err* without its tracebacks (nor its causes'), freed on this thread.

    The frames would keep engine objects alive that Oxigraph only lets the
    thread which made them drop.
    """
    seen: set[int] = set()
    stack = [err]
    while stack:
        current = stack.pop()
        if id(current) in seen:
            continue
        seen.add(id(current))
        current.__traceback__ = None
        stack.extend(e for e in (current.__cause__, current.__context__) if e is not None)
    return err


def run_limited(backend: Backend, text: str, timeout: float) -> QueryResult:
    """``backend.select(text)``, or :class:`QueryError` after *timeout* seconds.

    The query runs on a daemon thread with a large stack; both engines let
    other threads run meanwhile (Oxigraph releases the GIL), so the limit is
    kept even while the engine is inside native code.
    """
    if not timeout > 0:
        raise QueryError(f"--timeout must be positive, found {timeout!r}")
    outcome: list[QueryResult | BaseException] = []

    def work() -> None:
        try:
            outcome.append(backend.select(text))
        except BaseException as err:  # noqa: BLE001 - handed to the caller's thread
            outcome.append(_detached(err))

    previous = threading.stack_size(_QUERY_STACK_BYTES)
    try:
        worker = threading.Thread(target=work, name="semkg-sparql-query", daemon=True)
    finally:
        threading.stack_size(previous)
    worker.start()
    worker.join(timeout)
    if worker.is_alive() or not outcome:
        raise QueryError(f"the query ran longer than the time limit of {timeout:g} s (--timeout)")
    result = outcome[0]
    if isinstance(result, BaseException):
        if isinstance(result, RecursionError):
            raise QueryError(
                f"the {backend.name} engine cannot read a query nested this deep"
            ) from result
        raise result
    return result


def run(args: argparse.Namespace) -> int:
    """Run the ``sparql`` command."""
    if args.list:
        return _list()
    if not args.query:
        sys.stderr.write("semkg sparql: error: give a query name or file (or --list)\n")
        return 2
    query = find_query(args.query)
    params = parse_params(query, args.param)
    text = query.page(query.bind(**params), limit=args.limit, offset=args.offset)
    backend: Backend
    if args.endpoint:
        backend = EndpointBackend(args.endpoint, default_graph=args.graph, timeout=args.timeout)
        # Parts for sparse KB files only are dropped on other KBs.
        text = fit_to_kb(query, text, backend)
    elif args.kb:
        # Judge the query before anything is loaded, and run the text judged.
        def judge(candidate: str) -> str:
            return guard_query(
                candidate, allow_service=args.allow_service, max_bytes=_MAX_QUERY_BYTES
            ).text

        judged = judge(text)
        if not args.trust:
            read_kb(args.kb)  # queries return stored values: refuse a KB its counts contradict
        backend = open_kb(args.kb, engine=args.engine)
        # The judged text has no comments, hence no marks of the parts for
        # sparse KB files only: those are dropped from the bound text, and the
        # smaller query judged in turn.
        fitted = fit_to_kb(query, text, backend)
        text = judged if fitted == text else judge(fitted)
    else:
        sys.stderr.write("semkg sparql: error: give --kb FILE or --endpoint URL\n")
        return 2
    result = run_limited(backend, text, args.timeout)
    fmt = OutputFormat(args.format)
    if fmt is OutputFormat.JSON:
        paged = (
            {"limit": args.limit, "offset": args.offset}
            if args.limit is not None or args.offset
            else {}
        )
        emit_json({"query": query.name, "backend": result.backend, **paged, **result.to_dict()})
    elif result.boolean is not None:
        sys.stdout.write(("true" if result.boolean else "false") + "\n")
    else:
        rows = result.rows
        if fmt is OutputFormat.TABLE:
            rows = tuple({k: _short(v) for k, v in row.items()} for row in rows)
        emit_rows(rows, result.variables, fmt, title=query.name)
    return 0
