"""``semkg analyze``: confounds, undecided pairs and what to record next."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from semkg.cli._common import (
    OutputFormat,
    add_dataset_inputs,
    add_format_option,
    add_rule_option,
    at_least,
    emit_json,
    emit_rows,
    progress_bar,
)
from semkg.confounds import Correction, Factor, detection_limit, find_confounds
from semkg.datasets import load_dataset
from semkg.episodes import EpisodeSet
from semkg.errors import ParameterError
from semkg.kb import KnowledgeBase
from semkg.planning import recording_plan, undecided_pairs
from semkg.taxonomy import load_taxonomy

__all__ = ["analysis", "register", "run"]

_EXAMPLES = """\
examples:
  semkg analyze episodes.csv
  semkg analyze episodes.csv --format json
  semkg analyze episodes.csv --by scene --correction bh --alpha 0.1
  semkg analyze subgoals.csv --dataset alfred --no-scenes --top 10
  semkg analyze episodes.csv --taxonomy taxonomy.csv

The JSON has three lists:
  confounds  flagged pairs: action, object, by (scene|participant), p_value
             (corrected), label, label_without (the label with that group left out)
  undecided  pairs below the decisiveness level: label, confidence, episodes_needed
  plan       what to record next: action, scene, episodes, expected_gain
"""


def register(subparsers: Any) -> None:
    """Add ``semkg analyze``."""
    parser = subparsers.add_parser(
        "analyze",
        help="confounds, undecided pairs and what to record next",
        description=(
            "Test every action x object pair for heterogeneity across scenes and participants "
            "(Freeman-Halton exact test, corrected for multiple testing), list the undecided "
            "pairs, and rank which action (and scene) to record next by the expected number "
            "of labels it would decide (beta-binomial predictive)."
        ),
        epilog=_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_dataset_inputs(parser)
    parser.add_argument(
        "--taxonomy",
        metavar="FILE",
        help="object taxonomy (CSV object,parent or RDF rdfs:subClassOf)",
    )
    add_rule_option(parser)
    parser.add_argument(
        "--prior", default="hierarchical", help="hierarchical (default), uniform, jeffreys or A,B"
    )
    parser.add_argument(
        "--by",
        nargs="+",
        choices=[f.value for f in Factor],
        default=[f.value for f in Factor],
        help="factors to test (default: both)",
    )
    parser.add_argument(
        "--alpha", type=float, default=0.05, help="level of the corrected test (default: 0.05)"
    )
    parser.add_argument(
        "--correction",
        choices=[c.value for c in Correction],
        default="holm",
        help="multiple-testing correction (default: holm)",
    )
    parser.add_argument(
        "--all-tests", action="store_true", help="list every test, not only the flagged pairs"
    )
    parser.add_argument(
        "--max-episodes",
        type=at_least(1),
        default=30,
        help="largest batch of episodes the plan considers (default: 30)",
    )
    parser.add_argument("--no-scenes", action="store_true", help="plan per action, not per scene")
    parser.add_argument(
        "--top", type=at_least(1), default=None, help="keep the best plan steps only"
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the null sampling for large tables (default: 0)",
    )
    add_format_option(parser)
    parser.set_defaults(func=run)


def analysis(
    args: argparse.Namespace,
) -> tuple[dict[str, list[dict[str, Any]]], list[dict[str, Any]]]:
    """The JSON payload of ``semkg analyze`` and the detection limits."""
    data = load_dataset(args.inputs, kind=args.dataset)
    if not isinstance(data, EpisodeSet):
        raise ParameterError(
            "analyze needs per-episode data (an episodes table or a dataset): "
            "a count table cannot show which setup or person an involvement came from"
        )
    taxonomy = load_taxonomy(args.taxonomy) if args.taxonomy else None
    kb = KnowledgeBase(rule=args.rule, prior=args.prior, taxonomy=taxonomy).fit(data)
    if kb.episodes_ is not None:
        data = kb.episodes_
    with progress_bar("confound tests", enabled=args.format != OutputFormat.JSON.value) as bar:
        tests = find_confounds(
            kb,
            by=args.by,
            alpha=args.alpha,
            correction=args.correction,
            seed=args.seed,
            progress=bar,
        )
    flagged = [c for c in tests if c.flagged]
    exclude = [(c.action, c.object, c.group) for c in flagged if c.by is Factor.SCENE]
    plan = recording_plan(
        kb,
        by_scene=not args.no_scenes,
        max_episodes=args.max_episodes,
        top=args.top,
        exclude=exclude,
    )
    shown = tests if args.all_tests else flagged
    payload = {
        "confounds": [c.to_dict() for c in shown],
        "undecided": [u.to_dict() for u in undecided_pairs(kb)],
        "plan": [p.to_dict() for p in plan],
    }
    limits = [
        limit.to_dict()
        for factor in args.by
        if (limit := detection_limit(data, by=factor, tests=max(len(tests), 1), alpha=args.alpha))
        is not None
    ]
    return payload, limits


def run(args: argparse.Namespace) -> int:
    """Run ``semkg analyze``."""
    payload, limits = analysis(args)
    fmt = OutputFormat(args.format)
    if fmt is OutputFormat.JSON:
        emit_json(payload)
        return 0
    confound_columns: tuple[str, ...] = (
        "action",
        "object",
        "by",
        "group",
        "group_involved",
        "group_episodes",
        "rest_involved",
        "rest_episodes",
        "p_raw",
        "p_value",
        "label",
        "label_without",
    )
    confounds = payload["confounds"]
    drop: tuple[str, ...] = ()
    if fmt is OutputFormat.TABLE:
        # k/n in one cell each: the table keeps every number at 80 columns.
        confounds = [
            {
                **c,
                "group": c["group"].replace("+", " + "),  # may wrap between groups
                "in_group": f"{c['group_involved']}/{c['group_episodes']}",
                "elsewhere": f"{c['rest_involved']}/{c['rest_episodes']}",
            }
            for c in confounds
        ]
        confound_columns = (
            "action",
            "object",
            "by",
            "group",
            "in_group",
            "elsewhere",
            "p_value",
            "p_raw",
            "label",
            "label_without",
        )
        drop = ("p_raw", "by", "elsewhere")
    sections = (
        ("confounds", confounds, confound_columns, drop),
        (
            "undecided",
            payload["undecided"],
            ("action", "object", "label", "confidence", "episodes_needed"),
            (),
        ),
        (
            "plan",
            payload["plan"],
            ("action", "scene", "episodes", "expected_gain", "gain_per_episode"),
            ("gain_per_episode",),
        ),
    )
    for index, (name, rows, columns, droppable) in enumerate(sections):
        if fmt is OutputFormat.CSV and index:
            sys.stdout.write("\n")
        emit_rows(rows, columns, fmt, title=name, drop=droppable)
    if fmt is OutputFormat.TABLE:
        rows = [
            {
                **limit,
                "power": ", ".join(f"{p['rate']:.1f}: {p['power']:.2f}" for p in limit["power"]),
            }
            for limit in limits
        ]
        emit_rows(
            rows,
            ("by", "groups", "group_size", "tests", "min_detectable", "power"),
            fmt,
            title="what the corrected test can detect (all involvements in one group)",
        )
    return 0
