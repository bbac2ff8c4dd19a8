"""``semkg push``: load a KB into a triple store (SPARQL 1.1 Graph Store Protocol)."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from semkg.errors import RDFFormatError
from semkg.rdf import RDF_FORMATS
from semkg.resources import ontology_file
from semkg.sparql import push_file

__all__ = ["ONTOLOGY_GRAPH", "register", "run"]

logger = logging.getLogger(__name__)

#: Named graph the TBox goes to with ``--with-ontology``.
ONTOLOGY_GRAPH = "https://w3id.org/semkg/ontology"

_EPILOG = """\
examples:
  semkg push kb.ttl --endpoint http://127.0.0.1:7878/store --graph https://example.org/kb
  semkg push kb.nt --endpoint http://localhost:3030/ds/data --graph https://example.org/kb
  semkg push kb.ttl --endpoint http://localhost:7200/repositories/kb/rdf-graphs/service \\
      --graph https://example.org/kb --with-ontology

--endpoint is the store's Graph Store Protocol URL (Oxigraph server: /store,
Fuseki: /DATASET/data, GraphDB: /repositories/REPO/rdf-graphs/service). The
graph is replaced with one PUT; without --graph the default graph is.
"""


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``push`` sub-command."""
    parser = subparsers.add_parser(
        "push",
        help="replace a graph of a triple store with a KB (Graph Store Protocol PUT)",
        description="Load a KB file into a triple store through the SPARQL 1.1 Graph Store "
        "HTTP Protocol, replacing the named graph (or the default graph) in one request.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("kb", metavar="KB", help="KB file (ttl, nt, jsonld, rdf/owl/xml)")
    parser.add_argument("--endpoint", required=True, metavar="URL", help="Graph Store URL")
    parser.add_argument("--graph", metavar="IRI", help="named graph to replace (default graph)")
    parser.add_argument(
        "--with-ontology",
        action="store_true",
        help=f"also replace the graph <{ONTOLOGY_GRAPH}> with the semkg TBox",
    )
    parser.add_argument(
        "--format",
        choices=sorted(set(RDF_FORMATS.values())),
        help="serialisation of KB when its suffix does not tell (.ttl .nt .jsonld .rdf .owl .xml)",
    )
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds (default 600)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the ``push`` command."""
    fmt = args.format or RDF_FORMATS.get(Path(args.kb).suffix.lower())
    if fmt is None:
        # Sending an unknown file as Turtle would only fail at the store, or worse, not fail.
        raise RDFFormatError(
            f"{args.kb}: cannot tell the RDF serialisation from the suffix "
            f"{Path(args.kb).suffix or '(none)'!r}; use .ttl, .nt, .jsonld, .rdf, .owl or .xml, "
            "or --format"
        )
    result = push_file(args.kb, args.endpoint, graph=args.graph, format=fmt, timeout=args.timeout)
    logger.info("pushed %d bytes to %s (HTTP %d)", result.bytes_sent, result.url, result.status)
    if args.with_ontology:
        tbox = push_file(
            ontology_file("semkg.ttl"), args.endpoint, graph=ONTOLOGY_GRAPH, timeout=args.timeout
        )
        logger.info("pushed the TBox to %s (HTTP %d)", tbox.url, tbox.status)
    return 0
