"""Hand-made episode sets with known answers, for the analysis tests."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from semkg.episodes import EpisodeSet

#: One episode: (action, participant, scene, {object: "in_hand moved state_changed" digits}).
Row = tuple[str, str, str, Mapping[str, str]]


def make_episodes(rows: Sequence[Row], objects: Sequence[str]) -> EpisodeSet:
    """Episodes where every object in *objects* is present; unnamed objects
    are present and not involved."""
    actions = tuple(dict.fromkeys(r[0] for r in rows))
    flags = np.zeros((len(rows), len(objects), 3), dtype=bool)
    for e, (_, _, _, used) in enumerate(rows):
        for obj, code in used.items():
            flags[e, objects.index(obj)] = [ch == "1" for ch in code]
    return EpisodeSet(
        episode_ids=tuple(f"e{e:04d}" for e in range(len(rows))),
        actions=actions,
        objects=tuple(objects),
        action_index=np.array([actions.index(r[0]) for r in rows], dtype=np.intp),
        participants=tuple(r[1] for r in rows),
        scenes=tuple(r[2] for r in rows),
        present=np.ones((len(rows), len(objects)), dtype=bool),
        flags=flags,
    )


def substitutes_study() -> EpisodeSet:
    """Knife and butter knife are substitutes (each used in half of the
    slicing episodes, never together); the bread is always sliced with one of
    them; the board is used in some; the pen and paper are for writing."""
    objects = ["knife", "butter knife", "bread", "board", "pen", "paper"]
    rows: list[Row] = []
    for e in range(20):
        tool = "knife" if e % 2 else "butter knife"
        used = {tool: "110", "bread": "110"}
        if e % 5 < 2:
            used["board"] = "010"
        rows.append(("slice the bread", f"p{e % 5}", f"s{e % 2}", used))
    for e in range(20):
        rows.append(("write", f"p{e % 5}", f"s{e % 2}", {"pen": "110", "paper": "110"}))
    return make_episodes(rows, objects)


def setup_artifact_study() -> EpisodeSet:
    """A planted setup artifact: in scene s3 the jar stands in front of the
    lighter and is moved in 10 of 10 episodes; in s1 and s2 never."""
    objects = ["lighter", "candle", "jar"]
    rows: list[Row] = []
    for scene in ("s1", "s2", "s3"):
        for p in range(10):
            used = {"lighter": "110", "candle": "001"}
            if scene == "s3":
                used["jar"] = "110"
            rows.append(("light", f"p{p}", scene, used))
    return make_episodes(rows, objects)
