"""Beta priors: the global prior and per-pair pseudo-counts.

The global prior ``Beta(a0, b0)`` applies to every rate; per-pair
pseudo-counts (``action,object,alpha,beta`` rows) add prior knowledge about
one pair's involvement rate, which demonstrations then override as they
accumulate.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from semkg.errors import EpisodeFormatError, ParameterError
from semkg.tables import MAX_COUNT, decimal_number, read_rows

__all__ = ["HIERARCHICAL", "Prior", "PseudoCounts", "load_pseudo_counts", "parse_prior"]

#: The name of the fitted per-pair prior (see :mod:`semkg.hierarchy`), the default.
HIERARCHICAL = "hierarchical"

#: ``{(action, object): (alpha, beta)}`` pseudo-counts added to the prior.
PseudoCounts = dict[tuple[str, str], tuple[float, float]]


@dataclass(frozen=True)
class Prior:
    """A Beta prior ``Beta(alpha, beta)`` on a rate.

    Examples
    --------
    >>> parse_prior("jeffreys")
    Prior(alpha=0.5, beta=0.5)
    >>> str(parse_prior("2,3"))
    '2,3'
    """

    alpha: float = 1.0
    beta: float = 1.0

    def __post_init__(self) -> None:
        for name, value in (("alpha", self.alpha), ("beta", self.beta)):
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f"prior {name} must be a positive number, found {value!r}")

    def __str__(self) -> str:
        if (self.alpha, self.beta) == (1.0, 1.0):
            return "uniform"
        if (self.alpha, self.beta) == (0.5, 0.5):
            return "jeffreys"
        return f"{self.alpha:g},{self.beta:g}"


_NAMED = {"uniform": Prior(1.0, 1.0), "jeffreys": Prior(0.5, 0.5)}


def parse_prior(spec: str | Prior | tuple[float, float]) -> Prior | None:
    """A :class:`Prior` from ``"uniform"``, ``"jeffreys"`` or ``"A,B"``;
    ``None`` for ``"hierarchical"`` (fitted per pair, see :mod:`semkg.hierarchy`).

    Raises
    ------
    ParameterError
        For any other text, or non-positive numbers.
    """
    if isinstance(spec, Prior):
        return spec
    if isinstance(spec, tuple):
        return Prior(float(spec[0]), float(spec[1]))
    text = spec.strip().lower()
    if text == HIERARCHICAL:
        return None
    if text in _NAMED:
        return _NAMED[text]
    parts = text.split(",")
    if len(parts) == 2:
        try:
            return Prior(float(parts[0]), float(parts[1]))
        except ValueError:
            pass
    raise ParameterError(
        f"prior must be 'hierarchical', 'uniform', 'jeffreys' or 'A,B' with positive numbers, "
        f"found {spec!r}"
    )


def load_pseudo_counts(path: str | os.PathLike[str]) -> PseudoCounts:
    """Read per-pair pseudo-counts from a CSV (or JSONL) ``action,object,alpha,beta``.

    Raises
    ------
    EpisodeFormatError
        For other columns, a value that is not a non-negative finite number,
        or a duplicate pair.
    """
    file = Path(path)
    header, rows = read_rows(file)
    expected = ["action", "object", "alpha", "beta"]
    if sorted(header) != sorted(expected):
        raise EpisodeFormatError(
            f"{file}:1: pseudo-count columns must be {','.join(expected)}, "
            f"found {','.join(header)!r}"
        )
    counts: PseudoCounts = {}
    for line_no, row in rows:
        values = []
        for column in ("alpha", "beta"):
            # Plain decimals up to 2^53: larger ones overflow alpha + beta.
            number = decimal_number(row[column])
            value = math.nan if number is None else number
            if not (math.isfinite(value) and 0 <= value <= MAX_COUNT):
                raise EpisodeFormatError(
                    f"{file}:{line_no}: column {column!r} must be a number from 0 to 2^53, "
                    f"found {row[column][:40]!r}"
                )
            values.append(value)
        key = (row["action"], row["object"])
        if not all(key):
            raise EpisodeFormatError(f"{file}:{line_no}: action and object must not be empty")
        if key in counts:
            raise EpisodeFormatError(
                f"{file}:{line_no}: duplicate pseudo-counts for {key[0]!r} and {key[1]!r}"
            )
        counts[key] = (values[0], values[1])
    if not counts:
        raise EpisodeFormatError(f"{file}: the table has a header but no rows")
    return counts
