"""Readers for public demonstration datasets, each giving an :class:`~semkg.episodes.EpisodeSet`.

:func:`~semkg.datasets.epic.read_epic`
    EPIC-KITCHENS-100 / -55 action segments (verb = action, nouns = objects).
:func:`~semkg.datasets.alfred.read_alfred`
    ALFRED subgoals from ``traj_data.json`` or the compact extract.
:func:`load_dataset`
    any of these, or a semkg episodes / counts table, detected from the
    file's header.

These datasets name the objects an episode used, never those left alone;
each reader defines an *object universe* (kitchen, floor plan) inside which
an unused object counts as not involved. See the reader modules.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Sequence
from enum import Enum
from pathlib import Path

from semkg.datasets.alfred import is_alfred_header, read_alfred
from semkg.datasets.epic import is_epic_header, read_epic
from semkg.episodes import CountTable, EpisodeSet
from semkg.errors import EpisodeFormatError
from semkg.tables import load_tables

__all__ = ["DatasetKind", "detect_kind", "load_dataset", "read_alfred", "read_epic"]


class DatasetKind(str, Enum):
    """What a demonstration file is."""

    AUTO = "auto"
    TABLE = "table"
    EPIC = "epic"
    ALFRED = "alfred"


def detect_kind(path: str | os.PathLike[str]) -> DatasetKind:
    """The kind of *path*, from its name (``traj_data.json``; a directory holding
    them is ALFRED, any other directory a folder of tables) or CSV header."""
    file = Path(path)
    if file.is_dir():
        alfred = next(file.rglob("traj_data.json"), None) is not None
        return DatasetKind.ALFRED if alfred else DatasetKind.TABLE
    if file.suffix.lower() == ".json":
        return DatasetKind.ALFRED
    if file.suffix.lower() != ".csv" or not file.is_file():
        return DatasetKind.TABLE
    with file.open(newline="", encoding="utf-8") as handle:
        header = next(csv.reader(handle), [])
    header = [h.strip() for h in header]
    if is_epic_header(header):
        return DatasetKind.EPIC
    if is_alfred_header(header):
        return DatasetKind.ALFRED
    return DatasetKind.TABLE


def load_dataset(
    paths: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    *,
    kind: DatasetKind | str = DatasetKind.AUTO,
) -> EpisodeSet | CountTable:
    """Read demonstration files of any supported kind and pool them.

    Parameters
    ----------
    paths
        One path or several; several are concatenated (episode ids must not
        repeat) or, for semkg count tables, summed.
    kind
        Force a reader instead of detecting it per file.

    Raises
    ------
    EpisodeFormatError
        For unreadable input, or when count tables and episodes are mixed.
    """
    items = [paths] if isinstance(paths, (str, os.PathLike)) else list(paths)
    if not items:
        raise EpisodeFormatError("no input files given")
    wanted = DatasetKind(kind)
    tables: list[str | os.PathLike[str]] = []
    sets: list[EpisodeSet] = []
    for item in items:
        which = detect_kind(item) if wanted is DatasetKind.AUTO else wanted
        if which is DatasetKind.EPIC:
            sets.append(read_epic(item))
        elif which is DatasetKind.ALFRED:
            sets.append(read_alfred(item))
        else:
            tables.append(item)
    if tables:
        loaded = load_tables(tables)
        if isinstance(loaded, CountTable):
            if sets:
                raise EpisodeFormatError("count tables cannot be pooled with per-episode datasets")
            return loaded
        sets.insert(0, loaded)
    result = sets[0]
    for more in sets[1:]:
        try:
            result = result.concat(more)
        except ValueError as err:
            raise EpisodeFormatError(str(err)) from err
    return result
