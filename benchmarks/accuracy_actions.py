"""Action recognition on real data: semkg's ``actions_for`` against baselines.

Everything semkg reports here goes through the public path a user calls:
``semkg.KnowledgeBase()`` at its defaults, ``fit`` on the training episodes,
then ``kb.actions_for(observed, closed_world=...)`` once per held-out
episode. The baselines are written here, independently of semkg's code:

majority
    the most frequent training action, probability = its training share.
naive Bayes
    multi-Bernoulli naive Bayes over the objects involved in an episode,
    ``P(a) prod_o p(o|a)`` with ``p(o|a) = (c_ao + 1) / (N_a + 2)`` over all
    training episodes of ``a`` (closed world also multiplies ``1 - p`` for
    every other object); with flags, the same over the 7 involvement types
    of each object (``(c_aot + 1) / (N_a + 8)``, type 000 taking the rest).

Metrics (also written here): top-1, top-3, log loss and Brier of the
posterior, and the expected calibration error (ECE) of the top-1
probability with 15 equal-width bins.

Splits: EPIC-KITCHENS-100 leave one participant out (open and closed
world); ALFRED train -> valid_seen + valid_unseen, closed world, with object
names and with involvement types; the thesis study, leave one setup out.

Run: ``python benchmarks/accuracy_actions.py [--data ../shared/data] [--only epic|alfred|thesis]``.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import date
from pathlib import Path

import numpy as np

import semkg
from semkg.datasets import read_alfred, read_epic
from semkg.episodes import EpisodeSet

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
TYPE_NAMES = tuple(f"{t:03b}" for t in range(8))


@dataclass
class Scores:
    """Predictions of one method on one split: probabilities and truths."""

    probabilities: list[np.ndarray]
    truth: list[int]

    def metrics(self) -> dict[str, float]:
        p = np.vstack(self.probabilities)
        y = np.asarray(self.truth)
        rows = np.arange(len(y))
        top = p.argmax(axis=1)
        confidence = p[rows, top]
        correct = top == y
        # Ties get the expected credit of a random tie-break.
        mine = p[rows, y][:, None]
        greater = (p > mine).sum(axis=1)
        tied = (p == mine).sum(axis=1)

        def top_k(k: int) -> float:
            return float(np.clip((k - greater) / tied, 0.0, 1.0).mean())

        onehot = np.zeros_like(p)
        onehot[rows, y] = 1.0
        edges = np.linspace(0, 1, 16)
        which = np.clip(np.digitize(confidence, edges[1:-1], right=True), 0, 14)
        ece = 0.0
        for b in range(15):
            mask = which == b
            if mask.any():
                ece += mask.mean() * abs(confidence[mask].mean() - correct[mask].mean())
        return {
            "top1": top_k(1),
            "top3": top_k(3),
            "log_loss": float(-np.log(np.clip(p[rows, y], 1e-300, 1)).mean()),
            "brier": float(((p - onehot) ** 2).sum(axis=1).mean()),
            "ece": ece,
        }


def involved_objects(episodes: EpisodeSet, e: int) -> dict[str, str]:
    """``{object: type code}`` of the objects involved in episode *e*."""
    out = {}
    for j in np.flatnonzero(episodes.flags[e].any(axis=1)):
        bits = episodes.flags[e, j]
        out[episodes.objects[j]] = "".join("1" if b else "0" for b in bits)
    return out


class NaiveBayes:
    """Multi-Bernoulli naive Bayes over involved objects (optionally typed)."""

    def __init__(self, train: EpisodeSet, *, typed: bool) -> None:
        n_a, n_o = len(train.actions), len(train.objects)
        self.actions = train.actions
        self.objects = {o: j for j, o in enumerate(train.objects)}
        self.typed = typed
        per_action = np.bincount(train.action_index, minlength=n_a).astype(float)
        self.log_prior = np.where(per_action > 0, np.log(np.maximum(per_action, 1e-300)), -np.inf)
        self.log_prior -= np.log(per_action.sum())
        bits = train.flags.astype(int)
        kind = bits[:, :, 0] * 4 + bits[:, :, 1] * 2 + bits[:, :, 2]
        counts = np.zeros((n_a, n_o, 8))
        for t in range(1, 8):
            np.add.at(counts[:, :, t], train.action_index, (kind == t).astype(float))
        involved = counts[:, :, 1:].sum(axis=2)
        denominator = np.maximum(per_action, 0)[:, None]
        self.p_involved = (involved + 1) / (denominator + 2)
        self.p_type = (counts + 1) / (denominator[:, :, None] + 8)
        self.p_type[:, :, 0] = 1 - self.p_type[:, :, 1:].sum(axis=2)
        self.trained = per_action > 0

    def predict(self, observed: dict[str, str], *, closed_world: bool) -> np.ndarray:
        score = self.log_prior.copy()
        given = [self.objects[o] for o in observed]
        for o, code in observed.items():
            j = self.objects[o]
            if self.typed:
                score += np.log(self.p_type[:, j, int(code, 2)])
            else:
                score += np.log(self.p_involved[:, j])
        if closed_world:
            others = np.ones(len(self.objects), bool)
            others[given] = False
            absent = self.p_type[:, others, 0] if self.typed else 1 - self.p_involved[:, others]
            score += np.log(absent).sum(axis=1)
        score = np.where(self.trained, score, -np.inf)
        score -= score.max()
        p = np.exp(score)
        return p / p.sum()


Setting = tuple[bool, bool]  # (closed world, with involvement types)


def evaluate_split(
    train: EpisodeSet,
    test: EpisodeSet,
    settings: Sequence[Setting],
    into: dict[Setting, dict[str, Scores]],
) -> None:
    """Score one train/test split with every method and setting, appending to *into*.

    The KB is fitted once per split, as a user would, and asked once per
    held-out episode and setting.
    """
    kb = semkg.KnowledgeBase().fit(train)
    position = {a: i for i, a in enumerate(train.actions)}
    per_action = np.bincount(train.action_index, minlength=len(train.actions)).astype(float)
    majority = per_action / per_action.sum()
    for closed_world, typed in settings:
        nb = NaiveBayes(train, typed=typed)
        results = into.setdefault((closed_world, typed), {})
        for e in range(len(test)):
            observed = involved_objects(test, e)
            if not observed:
                continue
            truth = position[test.actions[test.action_index[e]]]
            query: dict[str, str | None] | list[str] = dict(observed) if typed else list(observed)
            answer = kb.actions_for(query, closed_world=closed_world)
            p_kb = np.zeros(len(train.actions))
            for score in answer.actions:
                p_kb[position[score.action]] = score.probability
            for name, p in (
                ("majority", majority),
                ("naive Bayes", nb.predict(observed, closed_world=closed_world)),
                ("semkg actions_for", p_kb),
            ):
                results.setdefault(name, Scores([], [])).probabilities.append(p)
                results[name].truth.append(truth)


def split_by(episodes: EpisodeSet, labels: Sequence[str]) -> list[tuple[EpisodeSet, EpisodeSet]]:
    """Leave-one-label-out train/test pairs."""
    values = np.asarray(labels, dtype=object)
    return [
        (episodes.select(values != value), episodes.select(values == value))
        for value in sorted(set(labels))
    ]


def report(title: str, results: dict[str, Scores], seconds: float) -> None:
    print(f"\n{title}  ({len(next(iter(results.values())).truth)} episodes, {seconds:.0f} s)")
    print(f"  {'method':<20} {'top-1':>6} {'top-3':>6} {'logloss':>8} {'Brier':>6} {'ECE':>6}")
    for name, scores in results.items():
        m = scores.metrics()
        print(
            f"  {name:<20} {m['top1']:6.3f} {m['top3']:6.3f} {m['log_loss']:8.3f} "
            f"{m['brier']:6.3f} {m['ece']:6.3f}"
        )
    sys.stdout.flush()


def run_rows(
    title: str,
    splits: Callable[[], list[tuple[EpisodeSet, EpisodeSet]]],
    settings: Sequence[Setting],
) -> dict[Setting, dict[str, Scores]]:
    """Evaluate every split in *settings* and print one table per setting."""
    start = time.perf_counter()
    results: dict[Setting, dict[str, Scores]] = {}
    for train, test in splits():
        evaluate_split(train, test, settings, results)
    seconds = time.perf_counter() - start
    for closed_world, typed in settings:
        world = "closed" if closed_world else "open"
        kind = "flags" if typed else "names"
        report(f"{title}, {world} world, {kind}", results[(closed_world, typed)], seconds)
    return results


def thesis_algorithm3(episodes: EpisodeSet) -> float:
    """Top-1 of the thesis's Algorithm 3 (``kb.thesis_actions_for``), leave one
    setup out, ties broken at random in expectation."""
    credit = []
    for train, test in split_by(episodes, episodes.scenes):
        kb = semkg.KnowledgeBase(rule="thesis", prior="uniform").fit(train)
        for e in range(len(test)):
            observed = list(involved_objects(test, e))
            truth = test.actions[test.action_index[e]]
            matches = kb.thesis_actions_for(observed)
            if not matches:
                credit.append(1.0 / len(kb.actions) if truth in kb.actions else 0.0)
                continue
            best = (matches[0].matched, len(matches[0].required))
            tied = [m.action for m in matches if (m.matched, len(m.required)) == best]
            credit.append(1.0 / len(tied) if truth in tied else 0.0)
    return float(np.mean(credit))


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--only", choices=["epic", "alfred", "thesis"], action="append")
    args = parser.parse_args(argv)
    wanted = set(args.only or ["epic", "alfred", "thesis"])
    print(
        f"semkg {semkg.__version__} action recognition, {date.today()}, "
        f"{platform.machine()} {platform.python_version()}"
    )

    if "thesis" in wanted:
        thesis = semkg.thesis_episodes()
        run_rows(
            "thesis study, leave one setup out",
            lambda: split_by(thesis, thesis.scenes),
            [(False, False), (True, False)],
        )
        print(f"  {'thesis Algorithm 3':<20} {thesis_algorithm3(thesis):6.3f}")

    epic_file = args.data / "epic100" / "segments.csv"
    if "epic" in wanted and epic_file.is_file():
        epic = read_epic(epic_file)
        run_rows(
            "EPIC-KITCHENS-100, leave one participant out",
            lambda: split_by(epic, epic.participants),
            [(False, False), (True, False)],
        )
    elif "epic" in wanted:
        print(f"\nEPIC-KITCHENS-100 skipped: {epic_file} not found")

    alfred_file = args.data / "alfred" / "subgoals.csv"
    if "alfred" in wanted and alfred_file.is_file():
        alfred = read_alfred(alfred_file)
        split = np.asarray(alfred.splits, dtype=object)
        run_rows(
            "ALFRED train -> valid_seen + valid_unseen",
            lambda: [(alfred.select(split == "train"), alfred.select(split != "train"))],
            [(True, False), (True, True)],
        )
    elif "alfred" in wanted:
        print(f"\nALFRED skipped: {alfred_file} not found")


if __name__ == "__main__":
    main()
