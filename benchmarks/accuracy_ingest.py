"""Accuracy of ingest's flags against the simulator's ground truth, per seed.

The detection thresholds (``DetectionParams`` defaults) were tuned on seed 0;
seeds 1.. are unseen. For each seed: simulate the 150-bag study, ingest it,
and print precision / recall of each flag, and how many of the 55
(action, object) labels of the thesis rule differ from thesis Fig. 4.7.

``--stress`` simulates a worse rig (noise 2-5 mm, occlusion gaps in 80 % of
streams, marker glitches in 50 %) with the same thresholds.

``--hard-cases`` measures instead the hard cases of
:mod:`semkg.simulate.hard` (a 236 Hz TF rig: a cup on a carried tray, two
objects in one hand, a hand-over, a hand passing close by, a bowl steadied
while the other hand whisks and its twin with the hand only resting beside,
all-zero header stamps, 20 % of frames dropped in bursts), ingested without
any configuration: precision / recall of in_hand and moved per case.

Run: ``python benchmarks/accuracy_ingest.py [--seeds 0 1 2 3 4] [--stress]``
or ``python benchmarks/accuracy_ingest.py --hard-cases [--per-case 20] [--format ros1]``.
"""

from __future__ import annotations

import argparse
import csv
import sys
import tempfile
from pathlib import Path

from semkg.ingest import ingest, write_episodes
from semkg.ingest.accuracy import FLAGS, FlagScore, read_episodes, score_flags
from semkg.kb import KnowledgeBase
from semkg.simulate import HARD_CASES, SimulationParams, simulate_hard_cases, simulate_study
from semkg.tables import load_episodes

FIG_4_7 = Path(__file__).resolve().parents[1] / "tests" / "data" / "fig4_7_labels.csv"


def hard_cases(seeds: list[int], per_case: int, fmt: str) -> int:
    """Print precision / recall of in_hand and moved per hard case, all seeds pooled."""
    # Episode names repeat across seeds: score each seed, then add the counts.
    counts = {case: {f: [0, 0, 0] for f in ("in_hand", "moved")} for case in HARD_CASES}
    for seed in seeds:
        with tempfile.TemporaryDirectory(prefix="semkg-hard-") as folder:
            manifest = simulate_hard_cases(folder, fmt=fmt, seed=seed, per_case=per_case)
            detected = ingest(manifest).rows
            truth = read_episodes(Path(folder) / "ground_truth.csv")
        for case in HARD_CASES:
            scores = score_flags([r for r in detected if r.scene == case],
                                 [r for r in truth if r.scene == case])  # fmt: skip
            for flag, total in counts[case].items():
                score = scores[flag]
                total[0] += score.true_positive
                total[1] += score.false_positive
                total[2] += score.false_negative
    print(
        f"{per_case} recordings per case and seed, seeds {seeds}, {fmt}; "
        "precision / recall (true positives + false negatives, false positives)"
    )
    print("| case | in_hand P / R | moved P / R |")
    print("|---|---|---|")
    for case in HARD_CASES:
        cells = []
        for flag in ("in_hand", "moved"):
            score = FlagScore(*counts[case][flag])
            cells.append(
                f"{score.precision:.3f} / {score.recall:.3f} "
                f"({score.true_positive}+{score.false_negative}, {score.false_positive} FP)"
            )
        print(f"| {case} | " + " | ".join(cells) + " |")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--stress", action="store_true", help="a noisier, more occluded rig")
    parser.add_argument("--hard-cases", action="store_true", help="the hard cases, per case")
    parser.add_argument("--per-case", type=int, default=20, help="hard-case recordings per seed")
    parser.add_argument("--format", default="ros1", choices=["ros1", "ros2", "mcap"])
    args = parser.parse_args()
    if args.hard_cases:
        return hard_cases(args.seeds, args.per_case, args.format)
    params = (
        SimulationParams(noise_range=(0.002, 0.005), gap_probability=0.8, glitch_probability=0.5)
        if args.stress
        else SimulationParams()
    )
    with FIG_4_7.open() as handle:
        thesis = {(r["action"], r["object"]): r["label"] for r in csv.DictReader(handle)}
    print("| seed | " + " | ".join(f"{f} P / R" for f in FLAGS) + " | labels unlike Fig. 4.7 |")
    print("|---|" + "---|" * (len(FLAGS) + 1))
    for seed in args.seeds:
        with tempfile.TemporaryDirectory(prefix="semkg-acc-") as folder:
            manifest = simulate_study(folder, seed=seed, params=params)
            rows = ingest(manifest, workers=2).rows
            scores = score_flags(rows, read_episodes(Path(folder) / "ground_truth.csv"))
            episodes = write_episodes(Path(folder) / "episodes.csv", rows)
            kb = KnowledgeBase(rule="thesis").fit(load_episodes(episodes))
            differ = sorted(
                f"{o} in {a}: {kb.label(a, o).value}"
                for (a, o), label in thesis.items()
                if kb.label(a, o).value != label
            )
        cells = [
            f"{scores[f].precision:.3f} / {scores[f].recall:.3f} "
            f"({scores[f].true_positive}+{scores[f].false_negative})"
            for f in FLAGS
        ]
        tuned = " (tuned)" if seed == 0 else ""
        print(
            f"| {seed}{tuned} | " + " | ".join(cells) + f" | {len(differ)}: {'; '.join(differ)} |"
        )
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
