"""Write ``semkg/data/thesis_study.csv``: a per-episode table of the thesis study.

The thesis published only the sums (Fig. 4.6); this script lays out 150
episodes (10 participants x 3 setups x 5 actions, all 11 objects present in
every scene) whose sums equal Fig. 4.6 exactly, with the structure its
discussion reports:

* the board in *cut the apple* is used by some participants every time
  (4 of 10 people, 12 episodes), never by the others;
* the pen in *cut the apple* and the knife in *write something down* are
  grabbed by mistake in setup 2, where pen and knife lie side by side;
* the jar in *light the candle* is put aside in setup 3, where it stands in
  front of the lighter (8 grasps, 1 knocked without a grasp);
* the glass in *refill the glass* is left untouched by 3 participants;
* the board and the jar are knocked (moved, not grasped) a few times.

No state changes are recorded: the thesis's VR scenes could not show them.
Run from the repository root: ``python tools/make_thesis_study.py``.
"""

from __future__ import annotations

import csv
from pathlib import Path

from semkg.data import THESIS_ACTIONS, THESIS_OBJECTS

OBJECTS = THESIS_OBJECTS
ACTIONS = THESIS_ACTIONS
PARTICIPANTS = tuple(f"p{i:02d}" for i in range(1, 11))
SCENES = ("setup1", "setup2", "setup3")
GRASPED = "110"
KNOCKED = "010"

# (action, object) -> {(participant, scene): involvement type}; "all" = every episode.
EVERY = {(p, s): GRASPED for p in PARTICIPANTS for s in SCENES}
USE = {
    ("cut the apple", "knife"): EVERY,
    ("cut the apple", "apple"): EVERY,
    ("cut the apple", "board"): {
        (p, s): GRASPED for p in ("p01", "p02", "p03", "p04") for s in SCENES
    },
    ("cut the apple", "pen"): {(p, "setup2"): GRASPED for p in ("p05", "p07", "p09")},
    ("light the candle", "lighter"): EVERY,
    ("light the candle", "jar"): {
        **{(f"p{i:02d}", "setup3"): GRASPED for i in range(1, 9)},
        ("p09", "setup3"): KNOCKED,
    },
    ("light the candle", "remote"): {("p10", "setup1"): GRASPED},
    ("refill the glass", "jar"): EVERY,
    ("refill the glass", "glass"): {(f"p{i:02d}", s): GRASPED for i in range(1, 8) for s in SCENES},
    ("turn on the TV", "remote"): EVERY,
    ("turn on the TV", "jar"): {("p06", "setup2"): GRASPED},
    ("write something down", "pen"): EVERY,
    ("write something down", "paper"): {
        k: v for k, v in EVERY.items() if k not in {("p03", "setup1"), ("p08", "setup3")}
    },
    ("write something down", "knife"): {("p07", "setup2"): GRASPED},
    ("write something down", "board"): {
        ("p02", "setup1"): KNOCKED,
        ("p05", "setup2"): KNOCKED,
        ("p09", "setup3"): KNOCKED,
    },
    ("write something down", "jar"): {("p04", "setup1"): KNOCKED},
}


def main() -> None:
    target = Path(__file__).resolve().parent.parent / "semkg" / "data" / "thesis_study.csv"
    with target.open("w", encoding="utf-8", newline="") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(("episode", "action", "object", "involvement_type", "participant", "scene"))
        for participant in PARTICIPANTS:
            for scene in SCENES:
                for action in ACTIONS:
                    episode = f"{participant}-{scene}-{action.replace(' ', '_')}"
                    for obj in OBJECTS:
                        code = USE.get((action, obj), {}).get((participant, scene), "000")
                        writer.writerow((episode, action, obj, code, participant, scene))


if __name__ == "__main__":
    main()
