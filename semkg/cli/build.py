"""``semkg build``: episodes or count tables -> a knowledge base file (RDF)."""

from __future__ import annotations

import argparse
from typing import Any

from semkg.cli._common import add_rule_option, at_least, note
from semkg.kb import LAYOUTS, KnowledgeBase
from semkg.namespace import DEFAULT_KB_BASE
from semkg.rdf import write_kb
from semkg.tables import load_pair_tables

__all__ = ["add_kb_parameters", "kb_from_args", "register", "run"]

_EXAMPLES = """\
examples:
  semkg build episodes.csv -o kb.ttl
  semkg build fig4_6_counts.csv -o kb.ttl --rule thesis
  semkg build day1.csv day2.jsonl -o kb.nt --prior jeffreys --pseudo-counts prior.csv
  semkg build episodes.csv -o kb.ttl --base https://example.org/lab/kb/
  semkg build episodes.csv -o kb.ttl --taxonomy tools.csv   # e.g. knife -> cutting tool
  semkg build days/ -o kb.ttl                                 # every .csv, .jsonl, .parquet
  semkg build 'days/*.parquet' -o kb.ttl --workers 2          # one partition per file
  semkg build days/ -o kb.ttl --scheduler tcp://127.0.0.1:8786
  semkg build big_counts.csv -o kb.nt --layout sparse       # only the pairs with evidence

large knowledge bases: a count table of millions of pairs gives a sparse KB (--layout auto
decides by size). Write it as N-Triples (.nt): its lines go straight to the file, about three
times faster than Turtle, JSON-LD or RDF/XML, which pass through a serialiser (Turtle files
are smaller).
"""


def add_kb_parameters(parser: argparse.ArgumentParser) -> None:
    """The KnowledgeBase constructor parameters as options."""
    add_rule_option(parser)
    parser.add_argument(
        "--prior",
        default="hierarchical",
        help="prior of the involvement rates: hierarchical (fitted to the whole KB, the default), "
        "or a flat Beta prior for every pair: uniform (the thesis's), jeffreys or A,B",
    )
    parser.add_argument(
        "--action-prior",
        choices=["episodes", "uniform"],
        default="episodes",
        help="prior over actions in actions-for: share of episodes (default) or equal",
    )
    parser.add_argument(
        "--pseudo-counts",
        metavar="CSV",
        help="per-pair prior knowledge: a table action,object,alpha,beta",
    )
    parser.add_argument(
        "--required",
        type=float,
        default=0.9,
        metavar="P",
        help="rate at or above which an object is required (default: 0.9)",
    )
    parser.add_argument(
        "--not-required",
        type=float,
        default=0.3,
        metavar="P",
        help="rate at or below which it is not required (default: 0.3)",
    )
    parser.add_argument(
        "--decisive",
        type=float,
        default=0.8,
        metavar="P",
        help="confidence below which a pair is undecided (default: 0.8)",
    )
    parser.add_argument(
        "--taxonomy",
        metavar="FILE",
        help="object taxonomy (Turtle rdfs:subClassOf or CSV object,parent): "
        "parent classes get posteriors of their own; needs episodes tables",
    )
    parser.add_argument(
        "--layout",
        choices=LAYOUTS,
        default="auto",
        help="how the KB holds its pairs: sparse (only the pairs with evidence; every other "
        "pair from its prior, same answers), dense (every action x object pair), or auto "
        "(the default: sparse above a million pairs when at most a quarter have evidence)",
    )


def kb_from_args(args: argparse.Namespace) -> KnowledgeBase:
    """An unfitted KnowledgeBase with the options of :func:`add_kb_parameters`."""
    params: dict[str, Any] = {
        "rule": args.rule,
        "prior": args.prior,
        "action_prior": args.action_prior,
        "pseudo_counts": args.pseudo_counts,
        "required": args.required,
        "not_required": args.not_required,
        "decisive": args.decisive,
        "taxonomy": args.taxonomy,
        "layout": args.layout,
    }
    return KnowledgeBase(**params)


def register(subparsers: Any) -> None:
    """Add ``semkg build``."""
    parser = subparsers.add_parser(
        "build",
        help="build a knowledge base from episodes or count tables",
        description=(
            "Read episodes tables (episode,action,object,in_hand,moved,state_changed"
            "[,participant,scene] or involvement_type) and/or count tables "
            "(action,object,episodes,in_hand,moved,state_changed[,involved]), as CSV, "
            "JSON Lines or Parquet files, folders or patterns of them, and write the "
            "knowledge base as RDF. With --workers or --scheduler each file is counted on a "
            "dask worker and the counts are merged: the KB equals the single-process one. "
            "Nothing is written if any input is refused."
        ),
        epilog=_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "inputs",
        nargs="+",
        metavar="INPUT",
        help="episodes or counts tables (.csv, .jsonl, .parquet), folders of them, or patterns",
    )
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="KB",
        help="output file; the suffix picks the format (.ttl, .nt, .jsonld, .rdf)",
    )
    parser.add_argument(
        "--base",
        default=DEFAULT_KB_BASE,
        metavar="IRI",
        help=f"namespace of the KB's IRIs (default: {DEFAULT_KB_BASE})",
    )
    parser.add_argument(
        "--workers",
        type=at_least(1),
        default=1,
        metavar="N",
        help="count the files in N local worker processes (dask; default 1: in this process)",
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDR",
        help="count the files on a dask.distributed cluster, tcp://HOST:PORT",
    )
    add_kb_parameters(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Build and write the KB; report a summary on stderr."""
    template = kb_from_args(args)
    if args.scheduler is not None or args.workers > 1:
        from semkg.partitioned import connect, fit_partitioned  # dask only when asked for

        with connect(args.scheduler, args.workers) as client:
            kb = fit_partitioned(template, args.inputs, client=client)
    else:
        kb = template.fit(load_pair_tables(args.inputs))
    sparse = kb.layout_ == "sparse"
    # A sparse KB's pair_counts_ and pairs_ are its stored pairs: no (A, O) array is built.
    if (kb.pair_counts_ if sparse else kb.counts_).involved_estimated:
        note(
            "warning: a count table has no 'involved' column; it is taken as the largest "
            "criterion count (a lower bound of the episodes with any flag)"
        )
    path = write_kb(kb, args.output, base=args.base)
    if sparse:
        assert kb.pairs_ is not None
        pairs = (
            f"sparse: {len(kb.pairs_):,} pairs stored, {int(kb.pairs_.undecided.sum())} of them "
            "undecided; every other pair from its prior"
        )
    else:
        pairs = f"{int(kb.undecided_.sum())} undecided pairs"
    note(
        f"built {len(kb.actions)} actions x {len(kb.objects)} objects from {kb.n_episodes_} "
        f"episodes (rule {kb.decision_rule.value}, {pairs}) -> {path}"
    )
    return 0
