"""Precision and recall of detected flags against a ground-truth episodes table."""

from __future__ import annotations

import csv
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from semkg.errors import IngestError
from semkg.ingest.pipeline import EpisodeRow

__all__ = ["FLAGS", "FlagScore", "read_episodes", "score_flags"]

FLAGS = ("in_hand", "moved", "state_changed")


@dataclass(frozen=True)
class FlagScore:
    """Confusion counts of one flag, with precision and recall (1.0 when undefined)."""

    true_positive: int
    false_positive: int
    false_negative: int

    @property
    def precision(self) -> float:
        """Share of detected flags that are true."""
        found = self.true_positive + self.false_positive
        return self.true_positive / found if found else 1.0

    @property
    def recall(self) -> float:
        """Share of true flags that are detected."""
        real = self.true_positive + self.false_negative
        return self.true_positive / real if real else 1.0


def read_episodes(path: str | Path) -> list[EpisodeRow]:
    """Read an episodes table as written by :func:`~semkg.ingest.write_episodes`."""
    path = Path(path)
    with path.open(newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        rows = []
        for number, row in enumerate(reader, start=2):
            try:
                in_hand, moved, changed = (row[flag] == "1" for flag in FLAGS)
                episode, action, obj = row["episode"], row["action"], row["object"]
            except KeyError as err:
                raise IngestError(f"{path}: line {number}: missing column {err}") from err
            extra = (row.get("participant") or "", row.get("scene") or "")
            rows.append(EpisodeRow(episode, action, obj, in_hand, moved, changed, *extra))
    return rows


def score_flags(
    detected: Iterable[EpisodeRow], truth: Iterable[EpisodeRow]
) -> Mapping[str, FlagScore]:
    """Score each flag over the (episode, object) pairs present in both tables."""
    found = {(r.episode, r.object): r for r in detected}
    counts = {flag: [0, 0, 0] for flag in FLAGS}
    for real in truth:
        guess = found.get((real.episode, real.object))
        if guess is None:
            continue
        for flag in FLAGS:
            said, was = getattr(guess, flag), getattr(real, flag)
            if said and was:
                counts[flag][0] += 1
            elif said:
                counts[flag][1] += 1
            elif was:
                counts[flag][2] += 1
    return {flag: FlagScore(*c) for flag, c in counts.items()}
