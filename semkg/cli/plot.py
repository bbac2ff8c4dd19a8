"""``semkg plot``: figures of the knowledge base as PNG (or SVG, PDF)."""

from __future__ import annotations

import argparse
from typing import Any

from semkg.cli._common import add_trust_option, note, stderr_console
from semkg.errors import ParameterError
from semkg.evaluation import GROUPINGS

__all__ = ["register", "run"]

_KINDS = ("heatmap", "posterior", "reliability", "graph")

_EXAMPLES = """\
examples:
  semkg plot kb.ttl --kind heatmap -o heatmap.png                 # P(required) per pair
  semkg plot kb.ttl --kind heatmap --value mean -o mean.png
  semkg plot kb.ttl --kind posterior -o posterior.png \\
      --pairs "cut the apple:knife" "write something down:paper"
  semkg plot kb.ttl --kind graph -o graph.svg --size 12x8
  semkg plot kb.ttl --kind reliability --episodes episodes.csv -o reliability.png

--kind posterior without --pairs draws the four least confident pairs with evidence.
--kind reliability cross-validates on per-episode data (--episodes, leave one
participant out) with the KB's prior and thresholds.
"""


def _size(text: str) -> tuple[float, float]:
    width, sep, height = text.lower().partition("x")
    try:
        size = (float(width), float(height))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"size is WIDTHxHEIGHT in inches, found {text!r}"
        ) from None
    if not sep or min(size) <= 0:
        raise argparse.ArgumentTypeError(f"size is WIDTHxHEIGHT in inches, found {text!r}")
    return size


def register(subparsers: Any) -> None:
    """Add ``semkg plot``."""
    parser = subparsers.add_parser(
        "plot",
        help="draw the KB: heatmap, posteriors, reliability diagram, object-action graph",
        description=(
            "Draw one figure of the knowledge base KB with matplotlib and write it to FILE "
            "(PNG, SVG or PDF by suffix). The pixel size of a PNG is --size times --dpi."
        ),
        epilog=_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("kb", metavar="KB", help="knowledge base in any RDF serialisation")
    add_trust_option(parser)
    parser.add_argument("--kind", choices=_KINDS, required=True, help="which figure")
    parser.add_argument("-o", "--output", required=True, metavar="FILE", help="image file to write")
    parser.add_argument(
        "--value",
        choices=["p_required", "mean", "confidence"],
        default="p_required",
        help="heatmap cells (default: p_required)",
    )
    parser.add_argument(
        "--pairs",
        nargs="+",
        default=[],
        metavar="ACTION:OBJECT",
        help="pairs whose posteriors to draw (--kind posterior)",
    )
    parser.add_argument(
        "--episodes",
        nargs="+",
        default=[],
        metavar="INPUT",
        help="per-episode data to cross-validate (--kind reliability)",
    )
    parser.add_argument(
        "--groups",
        choices=GROUPINGS,
        default="participant",
        help="held out together (--kind reliability)",
    )
    parser.add_argument(
        "--method",
        choices=["names_open", "names_closed", "types_open", "types_closed", "objects"],
        default="names_closed",
        help="--kind reliability: which action posterior (default: names_closed), or objects",
    )
    parser.add_argument(
        "--size",
        type=_size,
        default=None,
        metavar="WxH",
        help="figure size in inches (default depends on --kind)",
    )
    parser.add_argument("--dpi", type=float, default=100.0, help="dots per inch (default: 100)")
    parser.set_defaults(func=run)


def _least_confident(kb: Any, count: int = 4) -> list[tuple[str, str]]:
    import numpy as np

    evidence = kb.counts_.involved > 0
    order = np.argsort(np.where(evidence, kb.confidence_, np.inf), axis=None, kind="stable")
    pairs = []
    for flat in order[: min(count, int(evidence.sum()))]:
        i, j = np.unravel_index(flat, kb.confidence_.shape)
        pairs.append((kb.actions[i], kb.objects[j]))
    return pairs


def run(args: argparse.Namespace) -> int:
    """Draw the figure and write it."""
    from semkg import plot
    from semkg.rdf import read_kb

    kb = read_kb(args.kb, trust=args.trust)
    size = {"size": args.size} if args.size else {}
    if args.kind == "heatmap":
        figure = plot.heatmap(kb, value=args.value, dpi=args.dpi, **size)
    elif args.kind == "posterior":
        pairs = plot.parse_pairs(kb, args.pairs) if args.pairs else _least_confident(kb)
        figure = plot.posterior(kb, pairs, dpi=args.dpi, **size)
    elif args.kind == "graph":
        figure = plot.object_action_graph(kb, dpi=args.dpi, **size)
    else:
        figure = plot.reliability(_evaluate(args, kb), method=args.method, dpi=args.dpi, **size)
    path = plot.save_figure(figure, args.output)
    width, height = figure.get_size_inches() * figure.dpi
    note(f"wrote {path} ({round(width)} x {round(height)} px)")
    return 0


def _evaluate(args: argparse.Namespace, kb: Any) -> Any:
    from semkg.datasets import load_dataset
    from semkg.episodes import EpisodeSet
    from semkg.evaluation import cross_validate

    if not args.episodes:
        raise ParameterError("--kind reliability needs --episodes: per-episode data to hold out")
    data = load_dataset(args.episodes)
    if not isinstance(data, EpisodeSet):
        raise ParameterError("--kind reliability needs per-episode data, not a count table")
    from semkg.kb import KnowledgeBase

    with stderr_console().status(f"cross-validating on {len(data)} episodes"):
        return cross_validate(KnowledgeBase(**kb.get_params()), data, groups=args.groups)
