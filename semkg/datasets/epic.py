"""EPIC-KITCHENS-100 and EPIC-KITCHENS-55 action segments as episodes.

One action segment is one episode: its **verb class** is the action, the
nouns of its narration (``all_noun_classes``) are the involved objects.
Two layouts are read:

official annotation CSVs
    ``EPIC_100_{train,validation}.csv`` (``narration_id, participant_id,
    video_id, ..., verb_class, ..., all_noun_classes``) and EPIC-55's
    ``EPIC_train_action_labels.csv`` (``uid, video_id, participant_id, ...``);
    class ids are mapped to class keys with the noun and verb class files
    (``EPIC_100_noun_classes.csv`` / ``EPIC_noun_classes.csv``, looked up
    beside the annotations unless given).
the compact extracts of this project
    ``participant_id, video_id, verb_class_key, noun_keys`` with
    ``;``-joined keys.

What the data can and cannot say
--------------------------------
Narrations name the nouns that were *spoken*, not every object touched,
and never which criterion held. Every named noun is therefore marked with
one criterion (``criterion``, in hand by default): role hints are
meaningless on EPIC. Objects a segment does not name are not observed as
untouched. The **object universe** (see :mod:`semkg.datasets._build`) is
per kitchen by default (``universe="participant"``: every EPIC participant
recorded in their own kitchen): a noun is present in a segment when it is
named anywhere in that kitchen. ``"video"`` narrows it to the video,
``"all"`` widens it to the whole dataset. The scene is the video, the
participant the kitchen's owner. EPIC-55's class 0 "Nothing" is dropped.
"""

from __future__ import annotations

import ast
import csv
import os
from collections.abc import Iterator
from pathlib import Path

from semkg.datasets._build import Record, build_episodes
from semkg.episodes import CRITERIA, Criterion, EpisodeSet
from semkg.errors import EpisodeFormatError, ParameterError

__all__ = ["EPIC_UNIVERSES", "is_epic_header", "read_epic"]

EPIC_UNIVERSES = ("participant", "video", "all")
_COMPACT = ("participant_id", "video_id", "verb_class_key", "noun_keys")
_OFFICIAL = ("participant_id", "video_id", "verb_class", "all_noun_classes")
_NOUN_FILES = ("EPIC_100_noun_classes.csv", "EPIC_noun_classes.csv")
_VERB_FILES = ("EPIC_100_verb_classes.csv", "EPIC_verb_classes.csv")
_NOTHING = "Nothing"


def is_epic_header(header: list[str]) -> bool:
    """True for the header of an EPIC segments file of either layout."""
    return all(c in header for c in _COMPACT) or all(c in header for c in _OFFICIAL)


def _class_keys(path: Path) -> dict[int, str]:
    """``{class id: key}`` from an EPIC class file (either release's columns)."""
    with path.open(newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        header = reader.fieldnames or []
        id_col = next((c for c in ("id", "noun_id", "verb_id") if c in header), None)
        key_col = next((c for c in ("key", "class_key") if c in header), None)
        if id_col is None or key_col is None:
            raise EpisodeFormatError(f"{path}:1: not an EPIC class file (needs id and key columns)")
        return {int(row[id_col]): row[key_col] for row in reader}


def _find(directory: Path, names: tuple[str, ...], given: str | os.PathLike[str] | None) -> Path:
    if given is not None:
        return Path(given)
    for name in names:
        if (directory / name).is_file():
            return directory / name
    raise EpisodeFormatError(
        f"{directory}: official EPIC annotations need a class file ({' or '.join(names)}) "
        "beside them or passed explicitly"
    )


def _ids(file: Path, line_no: int, text: str) -> list[int]:
    try:
        value = ast.literal_eval(text)
    except (ValueError, SyntaxError) as err:
        raise EpisodeFormatError(
            f"{file}:{line_no}: all_noun_classes {text!r} is not a list"
        ) from err
    values = value if isinstance(value, (list, tuple)) else [value]
    return [int(v) for v in values]


def read_epic(
    path: str | os.PathLike[str],
    *,
    noun_classes: str | os.PathLike[str] | None = None,
    verb_classes: str | os.PathLike[str] | None = None,
    universe: str = "participant",
    criterion: Criterion | str = Criterion.IN_HAND,
) -> EpisodeSet:
    """Read EPIC-KITCHENS action segments as an :class:`EpisodeSet`.

    Parameters
    ----------
    path
        A segments CSV in the official or the compact layout.
    noun_classes, verb_classes
        Class files for the official layout (default: found beside *path*).
    universe
        ``"participant"`` (kitchen, default), ``"video"`` or ``"all"``.
    criterion
        The criterion a named noun meets.

    Raises
    ------
    EpisodeFormatError
        For a missing file or column, an unknown class id or an empty verb,
        naming the file and line.
    """
    file = Path(path)
    if universe not in EPIC_UNIVERSES:
        raise ParameterError(
            f"universe must be one of {', '.join(EPIC_UNIVERSES)}, found {universe!r}"
        )
    slot = CRITERIA.index(Criterion(criterion))
    flags = (slot == 0, slot == 1, slot == 2)
    if not file.is_file():
        raise EpisodeFormatError(f"{file}: no such file")
    return build_episodes(
        _records(file, noun_classes, verb_classes, universe, flags), source=str(file)
    )


def _records(
    file: Path,
    noun_classes: str | os.PathLike[str] | None,
    verb_classes: str | os.PathLike[str] | None,
    universe: str,
    flags: tuple[bool, bool, bool],
) -> Iterator[Record]:
    with file.open(newline="", encoding="utf-8") as handle:
        # Rows as lists, columns by position: a dict per row (csv.DictReader)
        # costs a third of reading a large file.
        reader = csv.reader(handle)
        header = next(reader, [])
        compact = all(c in header for c in _COMPACT)
        if not compact and not all(c in header for c in _OFFICIAL):
            raise EpisodeFormatError(
                f"{file}:1: not an EPIC segments file; needs {','.join(_COMPACT)} "
                f"or {','.join(_OFFICIAL)}"
            )
        # A repeated column name means its last column, as with csv.DictReader.
        column = {name: i for i, name in enumerate(header)}
        id_col = next((column[c] for c in ("narration_id", "uid") if c in column), None)
        split_col = column.get("split")
        participant_col, video_col = column["participant_id"], column["video_id"]
        nouns = verbs = None
        if compact:
            verb_col, nouns_col = column["verb_class_key"], column["noun_keys"]
        else:
            verb_col, nouns_col = column["verb_class"], column["all_noun_classes"]
            nouns = _class_keys(_find(file.parent, _NOUN_FILES, noun_classes))
            verbs = _class_keys(_find(file.parent, _VERB_FILES, verb_classes))
        # Blank rows are skipped and rows numbered as csv.DictReader does.
        for line_no, row in enumerate((r for r in reader if r), start=2):
            if len(row) < len(header):
                # A short row's missing trailing fields read as empty.
                row = row + [""] * (len(header) - len(row))
            participant, video = row[participant_col], row[video_col]
            if nouns is None or verbs is None:
                verb = row[verb_col]
                keys = [k for k in row[nouns_col].split(";") if k]
            else:
                try:
                    verb = verbs[int(row[verb_col])]
                    keys = [nouns[i] for i in _ids(file, line_no, row[nouns_col])]
                except (KeyError, ValueError) as err:
                    raise EpisodeFormatError(f"{file}:{line_no}: unknown class id ({err})") from err
            if not verb:
                raise EpisodeFormatError(f"{file}:{line_no}: empty verb class")
            used = {k: flags for k in keys if k != _NOTHING}
            key = {"participant": participant, "video": video, "all": ""}[universe]
            episode = row[id_col] if id_col is not None else f"{file.name}:{line_no}"
            split = row[split_col] if split_col is not None else ""
            yield Record(episode, verb, participant, video, key, used, split)
