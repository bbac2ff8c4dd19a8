"""``semkg evaluate``: cross-validated accuracy and calibration of the KB."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from semkg.cli._common import (
    OutputFormat,
    add_dataset_inputs,
    add_format_option,
    at_least,
    emit_json,
    emit_rows,
    progress_bar,
)
from semkg.datasets import load_dataset
from semkg.episodes import EpisodeSet
from semkg.errors import ParameterError
from semkg.evaluation import GROUPINGS, SPLIT_COLUMNS, cross_validate, default_jobs
from semkg.kb import KnowledgeBase
from semkg.recognition import ACTION_PRIORS

__all__ = ["register", "run"]

_EXAMPLES = """\
examples:
  semkg evaluate episodes.csv                       # leave one participant out
  semkg evaluate segments.csv --groups participant  # EPIC-KITCHENS, leave one kitchen out
  semkg evaluate subgoals.csv --groups scene --folds 5 --format json   # ALFRED
  semkg evaluate subgoals.csv --split split          # ALFRED: train -> valid_seen + valid_unseen
  semkg evaluate episodes.csv --prior uniform --action-prior uniform

Action recognition (from the objects an episode involved): the KB's posterior over
actions exactly as `semkg query actions-for` gives it, by object names or with
involvement types, open or closed world: top-1, top-3, log loss, Brier score and
expected calibration error (ECE, 15 bins) of the top-1 probability; the thesis's
Algorithm 3 and the majority class for comparison.
Object prediction: precision / recall of the required objects, Brier score and
ECE of the predictive probabilities, reliability table.
"""


def register(subparsers: Any) -> None:
    """Add ``semkg evaluate``."""
    parser = subparsers.add_parser(
        "evaluate",
        help="cross-validated action recognition and object prediction",
        description=(
            "Fit the KB on all groups but one (participants, scenes, or K folds of them) and "
            "score its answers on the held-out episodes."
        ),
        epilog=_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_dataset_inputs(parser)
    parser.add_argument(
        "--groups",
        choices=GROUPINGS,
        default="participant",
        help="what is held out together (default: participant)",
    )
    parser.add_argument(
        "--split",
        metavar="COLUMN",
        choices=SPLIT_COLUMNS,
        default=None,
        help="instead of --groups: train on the episodes whose COLUMN is 'train', test on the "
        f"rest (COLUMN: {', '.join(SPLIT_COLUMNS)})",
    )
    parser.add_argument(
        "--folds",
        type=at_least(2),
        default=None,
        help="deal the groups into K folds (default: one fold per group)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the fold assignment")
    parser.add_argument(
        "--prior",
        default="hierarchical",
        help="hierarchical (default), uniform, jeffreys or A,B",
    )
    parser.add_argument("--rule", choices=["bayes", "thesis"], default="bayes")
    parser.add_argument(
        "--action-prior",
        choices=list(ACTION_PRIORS),
        default="episodes",
        help="prior over actions (default: training share of episodes)",
    )
    parser.add_argument(
        "--bins", type=at_least(1), default=10, help="reliability bins (default: 10)"
    )
    parser.add_argument(
        "--jobs",
        type=at_least(1),
        default=None,
        help="processes fitting folds at once (default: the processor cores available; "
        "every number gives the same result)",
    )
    add_format_option(parser)
    parser.set_defaults(func=run)


_SUMMARY_COLUMNS = (
    "episodes",
    "actions",
    "objects",
    "folds",
    "groups",
    "unseen_action_episodes",
    "object_predictions",
    "brier",
    "ece",
)


def run(args: argparse.Namespace) -> int:
    """Run ``semkg evaluate``."""
    data = load_dataset(args.inputs, kind=args.dataset)
    if not isinstance(data, EpisodeSet):
        raise ParameterError(
            "evaluate needs per-episode data; a count table has no episodes to hold out"
        )
    template = KnowledgeBase(rule=args.rule, prior=args.prior, action_prior=args.action_prior)
    # Decided before the progress bar starts its drawing thread, which the
    # forked workers never touch (the bar is drawn in this process only).
    jobs = args.jobs if args.jobs is not None else default_jobs()
    with progress_bar(
        "cross-validation folds", enabled=args.format != OutputFormat.JSON.value
    ) as bar:
        result = cross_validate(
            template,
            data,
            groups=args.groups,
            folds=args.folds,
            seed=args.seed,
            split=args.split,
            bins=args.bins,
            progress=bar,
            jobs=jobs,
        )
    fmt = OutputFormat(args.format)
    payload = result.to_dict()
    if fmt is OutputFormat.JSON:
        emit_json(payload)
        return 0
    summary_columns: tuple[str, ...]
    if fmt is OutputFormat.CSV:
        summary, summary_columns = [{k: payload[k] for k in _SUMMARY_COLUMNS}], _SUMMARY_COLUMNS
    else:
        # One measure a line: nine columns would not fit 80.
        summary = [{"measure": k, "value": payload[k]} for k in _SUMMARY_COLUMNS]
        summary_columns = ("measure", "value")
    tables = (
        (summary, summary_columns, "evaluation"),
        (
            payload["action_recognition"],
            ("method", "top1", "top3", "log_loss", "brier", "ece"),
            "action recognition",
        ),
        (payload["required_objects"], ("rule", "precision", "recall"), "required objects"),
        (
            payload["reliability"],
            ("lower", "upper", "count", "mean_predicted", "observed"),
            "reliability",
        ),
    )
    for index, (rows, columns, title) in enumerate(tables):
        if fmt is OutputFormat.CSV and index:
            sys.stdout.write("\n")
        emit_rows(rows, columns, fmt, title=title)
    return 0
