"""ALFRED expert demonstrations: one manipulation subgoal = one episode.

The action is the subgoal's high-level action (``PickupObject``,
``PutObject``, ``SliceObject``, ``HeatObject``, ``CoolObject``,
``CleanObject``, ``ToggleObject``; ``GotoLocation`` and ``NoOp`` are
dropped). The flags of its objects are what an observer of the scene
sees, never the subgoal's own action or arguments (which would give the
label away):

* the object held when the subgoal starts or ends (``held_before``,
  ``held_after``), and any object picked up or put down: **in hand**;
* an object picked up or put down: **moved**;
* the target of ``OpenObject``, ``CloseObject``, ``ToggleObjectOn/Off``
  and ``SliceObject``, and the receptacle an object is put into (its
  contents change): **state changed**.

So *heat the apple* is seen as: the microwave opened, closed and switched
on (state changed), the apple picked up and put down (in hand, moved); the
apple's temperature is not observed.

Two layouts are read: the original ``traj_data.json`` files (a file, or a
directory searched recursively) and this project's compact
``subgoals.csv`` (with ``trajectories.csv`` beside it for the floor plans).
The scene is the AI2-THOR floor plan; there are no participants (a planner
made the demonstrations). The **object universe** is per floor plan by
default: an object is present in a subgoal when any subgoal in the same
floor plan used it (``universe="trial"`` narrows it to the trajectory,
``"all"`` widens it to the dataset).
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from semkg.datasets._build import Record, build_episodes
from semkg.episodes import EpisodeSet
from semkg.errors import EpisodeFormatError, ParameterError

__all__ = ["ALFRED_UNIVERSES", "is_alfred_header", "read_alfred", "subgoal_flags"]

ALFRED_UNIVERSES = ("scene", "trial", "all")
_SUBGOAL_COLUMNS = ("trial_id", "high_idx", "action", "held_before", "low_interactions")
_SKIPPED = {"GotoLocation", "NoOp"}
_STATE_CHANGING = {"OpenObject", "CloseObject", "ToggleObjectOn", "ToggleObjectOff", "SliceObject"}

Interaction = tuple[str, str, str]  # (low-level action, object class, receptacle class or "")


def is_alfred_header(header: Sequence[str]) -> bool:
    """True for the header of the compact ``subgoals.csv``."""
    return all(c in header for c in _SUBGOAL_COLUMNS)


def subgoal_flags(
    held_before: str, held_after: str, interactions: Iterable[Interaction]
) -> dict[str, tuple[bool, bool, bool]]:
    """The (in hand, moved, state changed) flags of a subgoal's objects.

    Parameters
    ----------
    held_before, held_after
        The object class in the agent's hand when the subgoal starts and
        ends (``""``: none).
    interactions
        The subgoal's low-level interactions ``(action, object, receptacle)``.

    Examples
    --------
    >>> flags = subgoal_flags("Knife", "Knife", [("SliceObject", "Apple", "")])
    >>> flags["Knife"], flags["Apple"]
    ((True, False, False), (False, False, True))
    """
    hand: dict[str, list[bool]] = {}

    def mark(obj: str, slot: int) -> None:
        if obj:
            hand.setdefault(obj, [False, False, False])[slot] = True

    mark(held_before, 0)
    mark(held_after, 0)
    for low, obj, receptacle in interactions:
        if low in ("PickupObject", "PutObject"):
            mark(obj, 0)
            mark(obj, 1)
            if low == "PutObject":
                mark(receptacle, 2)
        elif low in _STATE_CHANGING:
            mark(obj, 2)
    return {obj: (f[0], f[1], f[2]) for obj, f in hand.items()}


def read_alfred(
    path: str | os.PathLike[str],
    *,
    trajectories: str | os.PathLike[str] | None = None,
    universe: str = "scene",
) -> EpisodeSet:
    """Read ALFRED subgoals as an :class:`EpisodeSet`.

    Parameters
    ----------
    path
        A ``traj_data.json``, a directory holding them (searched
        recursively), or the compact ``subgoals.csv``.
    trajectories
        The compact ``trajectories.csv`` giving each trial's floor plan
        (default: beside ``subgoals.csv``; without it the scene is unknown).
    universe
        ``"scene"`` (floor plan, default), ``"trial"`` or ``"all"``.

    Raises
    ------
    EpisodeFormatError
        For a missing file, a file of neither layout, or a malformed row or
        JSON document (file and line or key named).
    """
    source = Path(path)
    if universe not in ALFRED_UNIVERSES:
        raise ParameterError(
            f"universe must be one of {', '.join(ALFRED_UNIVERSES)}, found {universe!r}"
        )
    if source.is_dir():
        files = sorted(source.rglob("traj_data.json"))
        if not files:
            raise EpisodeFormatError(f"{source}: no traj_data.json below this directory")
        return build_episodes(_json_records(files, universe), source=str(source))
    if not source.is_file():
        raise EpisodeFormatError(f"{source}: no such file")
    if source.suffix.lower() == ".json":
        return build_episodes(_json_records([source], universe), source=str(source))
    plans = Path(trajectories) if trajectories is not None else source.parent / "trajectories.csv"
    floor = _floor_plans(plans) if plans.is_file() else {}
    return build_episodes(_csv_records(source, floor, universe), source=str(source))


def _floor_plans(path: Path) -> dict[str, str]:
    with path.open(newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        if "trial_id" not in (reader.fieldnames or []) or "floor_plan" not in (
            reader.fieldnames or []
        ):
            raise EpisodeFormatError(f"{path}:1: trajectories file needs trial_id and floor_plan")
        return {row["trial_id"]: row["floor_plan"] for row in reader}


def _subgoal_record(
    trial: str,
    index: str | int,
    action: str,
    scene: str,
    universe: str,
    flags: dict[str, tuple[bool, bool, bool]],
    split: str,
) -> Record:
    """Subgoal *index* of *trial* as the episode ``TRIAL:INDEX``.

    The CSV and the JSON reader both go through here, so they name episodes
    alike; *universe* (``scene``, ``trial`` or ``all``) picks the key of the
    episode's object universe.
    """
    return Record(
        episode=f"{trial}:{index}",
        action=action,
        participant="",
        scene=scene,
        universe={"scene": scene, "trial": trial, "all": ""}[universe],
        flags=flags,
        split=split,
    )


def _parse_interaction(file: Path, line_no: int, text: str) -> Interaction:
    low, sep, rest = text.partition(":")
    if not sep or not low:
        raise EpisodeFormatError(
            f"{file}:{line_no}: low-level interaction {text!r} is not Action:Object"
        )
    obj, _, receptacle = rest.partition(">")
    return low, obj, receptacle


def _csv_records(file: Path, floor: dict[str, str], universe: str) -> Iterator[Record]:
    with file.open(newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        header = list(reader.fieldnames or [])
        if not is_alfred_header(header):
            raise EpisodeFormatError(
                f"{file}:1: not an ALFRED subgoals file; needs {','.join(_SUBGOAL_COLUMNS)}"
            )
        for row in reader:
            line_no = reader.line_num
            action = row["action"]
            if action in _SKIPPED:
                continue
            interactions = [
                _parse_interaction(file, line_no, t)
                for t in row["low_interactions"].split(";")
                if t
            ]
            trial = row["trial_id"]
            scene = floor.get(trial, "")
            flags = subgoal_flags(row["held_before"], row.get("held_after") or "", interactions)
            split = row.get("split") or ""
            yield _subgoal_record(trial, row["high_idx"], action, scene, universe, flags, split)


def _object_class(object_id: str) -> str:
    """``"Apple|-01.2|+00.9|-01.0"`` -> ``"Apple"``."""
    return object_id.split("|", 1)[0]


def _json_records(files: Sequence[Path], universe: str) -> Iterator[Record]:
    for file in files:
        try:
            data: dict[str, Any] = json.loads(file.read_text(encoding="utf-8"))
            plan = data["plan"]
            high = {int(h["high_idx"]): h["discrete_action"] for h in plan["high_pddl"]}
            lows = plan["low_actions"]
            scene = str(data.get("scene", {}).get("floor_plan", ""))
            trial = str(data.get("task_id", file.parent.name))
        except (KeyError, TypeError, ValueError) as err:
            raise EpisodeFormatError(f"{file}: not an ALFRED traj_data.json ({err!r})") from err
        by_subgoal: dict[int, list[Interaction]] = {}
        held_at_start: dict[int, str] = {}
        held_at_end: dict[int, str] = {}
        held = ""
        for low in lows:
            index = int(low["high_idx"])
            held_at_start.setdefault(index, held)
            api = low.get("api_action", {})
            name = str(api.get("action", ""))
            if "objectId" not in api:
                continue
            obj = _object_class(str(api["objectId"]))
            receptacle = _object_class(str(api.get("receptacleObjectId", "")))
            by_subgoal.setdefault(index, []).append((name, obj, receptacle))
            if name == "PickupObject":
                held = obj
            elif name == "PutObject":
                held = ""
            held_at_end[index] = held
        split = _split_of(file)
        for index in sorted(high):
            action = str(high[index].get("action", ""))
            if action in _SKIPPED or not action:
                continue
            start = held_at_start.get(index, held)
            flags = subgoal_flags(start, held_at_end.get(index, start), by_subgoal.get(index, []))
            yield _subgoal_record(trial, index, action, scene, universe, flags, split)


def _split_of(file: Path) -> str:
    """The ALFRED split a ``traj_data.json`` lies in (``.../valid_seen/<task>/<trial>/``)."""
    for part in reversed(file.parts[:-1]):
        if part in ("train", "valid_seen", "valid_unseen", "tests_seen", "tests_unseen"):
            return part
    return ""
