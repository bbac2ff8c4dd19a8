"""``semkg serve``: the KB over HTTP (SPARQL 1.1 Protocol and JSON)."""

from __future__ import annotations

import argparse
from typing import Any

from semkg.cli._common import add_trust_option, at_least, note, stderr_console

__all__ = ["register", "run"]

_EXAMPLES = """\
examples:
  semkg serve kb.ttl                                  # http://127.0.0.1:8000
  semkg serve kb.ttl --port 9000 --reload-kb          # swap in kb.ttl when it changes
  semkg serve kb.ttl --host 0.0.0.0 --cors '*'        # reachable from the network
  semkg serve --any-rdf data.trig                     # any RDF dataset, SPARQL only
  curl 'http://127.0.0.1:8000/objects?action=cut%20the%20apple'
  curl 'http://127.0.0.1:8000/actions?objects=pen,paper&closed_world=true'
  curl http://127.0.0.1:8000/sparql -H 'Accept: text/csv' \\
       --data-urlencode 'query=SELECT * WHERE { ?s ?p ?o } LIMIT 5'
"""


def register(subparsers: Any) -> None:
    """Add ``semkg serve``."""
    parser = subparsers.add_parser(
        "serve",
        help="serve the KB over HTTP: read-only SPARQL endpoint and JSON questions",
        description=(
            "Serve KB over HTTP: a read-only SPARQL 1.1 endpoint at /sparql (Oxigraph; "
            "SPARQL Update, LOAD and SERVICE are refused), the questions as JSON at "
            "/objects, /actions and /relation (the same JSON as 'semkg query'), /health "
            "and the OpenAPI description at /openapi.json. Binds to 127.0.0.1 unless "
            "--host says otherwise."
        ),
        epilog=_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "kb",
        metavar="KB",
        help="knowledge base in any RDF serialisation (any RDF file with --any-rdf)",
    )
    parser.add_argument(
        "--any-rdf",
        action="store_true",
        help="serve KB as a plain RDF dataset for SPARQL only (.nq, .trig, .nt, .ttl, .rdf, "
        ".owl, .xml, .jsonld; named graphs kept): not read as a semkg KB, no KB checks, "
        "no /objects, /actions or /relation",
    )
    parser.add_argument(
        "--host", default="127.0.0.1", help="interface to bind (default: 127.0.0.1, loopback only)"
    )
    parser.add_argument("--port", type=int, default=8000, help="TCP port (default: 8000)")
    parser.add_argument(
        "--reload-kb",
        action="store_true",
        help="reload KB when the file changes (atomically: a request sees "
        "the old KB or the new one)",
    )
    parser.add_argument(
        "--cors",
        action="append",
        default=[],
        metavar="ORIGIN",
        help="allow browser requests from ORIGIN ('*' for any); repeatable",
    )
    parser.add_argument(
        "--query-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="time limit of a SPARQL query in seconds (default: 10)",
    )
    parser.add_argument(
        "--max-result-bytes",
        type=at_least(1),
        default=32 * 1024 * 1024,
        metavar="N",
        help="largest SPARQL result in bytes (default: 32 MiB)",
    )
    parser.add_argument(
        "--max-body",
        type=at_least(1),
        default=1024 * 1024,
        metavar="N",
        help="largest request body in bytes (default: 1 MiB)",
    )
    parser.add_argument(
        "--max-query-bytes",
        type=at_least(1),
        default=256 * 1024,
        metavar="N",
        help="longest SPARQL query in bytes (default: 256 KiB)",
    )
    parser.add_argument(
        "--workers",
        type=at_least(1),
        default=2,
        metavar="N",
        help="SPARQL worker processes (default: 2)",
    )
    parser.add_argument(
        "--answer-cache-bytes",
        type=at_least(0),
        default=64 * 1024 * 1024,
        metavar="N",
        help="answers kept for repeated requests, per loaded KB, in bytes (default: 64 MiB; "
        "0 keeps none)",
    )
    cache = parser.add_mutually_exclusive_group()
    cache.add_argument(
        "--store-cache",
        metavar="DIR",
        help="keep the loaded KB's store in DIR for the next start, under the hash of the "
        "file's bytes (default: $SEMKG_CACHE_DIR or ~/.cache/semkg/stores)",
    )
    cache.add_argument(
        "--no-store-cache",
        action="store_true",
        help="load the KB into a new store at every start",
    )
    add_trust_option(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Serve until interrupted (Ctrl-C)."""
    from semkg._extras import require

    uvicorn = require("uvicorn", "semkg serve", "serve")
    from semkg.serve import create_app

    with stderr_console().status(f"loading {args.kb}"):
        app = create_app(
            args.kb,
            query_timeout=args.query_timeout,
            max_result_bytes=args.max_result_bytes,
            max_body=args.max_body,
            max_query_bytes=args.max_query_bytes,
            cors_origins=tuple(args.cors),
            reload_kb=args.reload_kb,
            workers=args.workers,
            trust=args.trust,
            any_rdf=args.any_rdf,
            answer_cache_bytes=args.answer_cache_bytes,
            store_cache=False if args.no_store_cache else (args.store_cache or True),
        )
    note(f"serving {args.kb} at http://{args.host}:{args.port} (Ctrl-C stops)")
    uvicorn.run(
        app,
        host=args.host,
        port=args.port,
        lifespan="on",
        log_level="info" if args.verbose else "warning",
    )
    return 0
