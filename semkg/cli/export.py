"""``semkg export``: the KB for other reasoners (OWL, ProbLog) and RDF formats."""

from __future__ import annotations

import argparse
import logging

from semkg.cli._common import add_trust_option
from semkg.errors import ParameterError
from semkg.export import ExportFormat, export_kb
from semkg.graph import write_graphml
from semkg.namespace import DEFAULT_KB_BASE
from semkg.owl import IMPORTS
from semkg.rdf import read_kb

__all__ = ["register", "run"]

logger = logging.getLogger(__name__)

_EPILOG = """\
examples:
  semkg export kb.ttl --to owl -o kb.owl            # Protégé, owlready2 + HermiT
  semkg export kb.ttl --to owl --align -o kb.owl    # DUL/SOMA alignment, local DUL excerpt
  semkg export kb.ttl --to owl --import soma --ontology-dir ~/soma/owl -o out/kb.owl
                              # imports SOMA by IRI, writes out/catalog-v001.xml
  semkg export kb.ttl --to problog -o kb.pl         # problog kb.pl (after adding queries)
  semkg export kb.ttl --to jsonld -o kb.jsonld
  semkg export kb.jsonld --to nt -o kb.nt
  semkg export kb.ttl --to graphml -o kb.graphml     # required and optional pairs as edges
"""


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``export`` sub-command."""
    parser = subparsers.add_parser(
        "export",
        help="export a KB to OWL (RDF/XML), ProbLog, or another RDF serialisation",
        description="Export a KB: 'owl' is RDF/XML of the semkg TBox and the KB with the class "
        "axioms of required pairs; 'problog' a program of probabilistic facts and rules for "
        "the two queries; ttl, nt, jsonld and xml the KB's RDF; graphml the object-action graph.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("kb", metavar="KB", help="KB file in any RDF serialisation")
    add_trust_option(parser)
    parser.add_argument(
        "--to",
        required=True,
        choices=[*(f.value for f in ExportFormat), "graphml"],
        help="export target (graphml: the object-action graph of semkg.graph)",
    )
    parser.add_argument("-o", "--output", required=True, metavar="FILE", help="file to write")
    parser.add_argument(
        "--align",
        action="store_true",
        help="owl: add the DUL alignment and the SOMA links (ontology/soma-links.toml), "
        "with a minimal local DUL excerpt",
    )
    parser.add_argument(
        "--import",
        dest="imports",
        action="append",
        default=[],
        choices=list(IMPORTS),
        help="owl: owl:imports DUL, SOMA or SOMA-HOME by IRI (implies --align, replaces the "
        "local DUL excerpt) and write catalog-v001.xml beside the output; repeatable",
    )
    parser.add_argument(
        "--ontology-dir",
        metavar="DIR",
        help="owl with --import: folder of DUL.owl and SOMA*.owl that the catalog maps the "
        "imports to (default: those file names beside the output)",
    )
    parser.add_argument(
        "--base", default=DEFAULT_KB_BASE, metavar="IRI", help="namespace of the KB's IRIs"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the ``export`` command."""
    owl_only = [
        flag
        for flag, given in (
            ("--align", args.align),
            ("--import", args.imports),
            ("--ontology-dir", args.ontology_dir),
        )
        if given
    ]
    if owl_only and args.to != "owl":
        raise ParameterError(f"{owl_only[0]} applies to --to owl only, not --to {args.to}")
    kb = read_kb(args.kb, trust=args.trust)
    if args.to == "graphml":
        path = write_graphml(kb, args.output)
    else:
        path = export_kb(
            kb,
            args.output,
            to=args.to,
            base=args.base,
            align=args.align,
            imports=args.imports,
            ontology_dir=args.ontology_dir,
        )
        if args.imports and args.ontology_dir is None:
            logger.warning(
                "the catalog maps the imports to DUL.owl and SOMA*.owl beside %s: copy them "
                "there, or pass --ontology-dir",
                path,
            )
    logger.info("wrote %s", path)
    return 0
