"""Stream names: which are hands, and the nearest names for a mistyped one.

A recording made without semkg in mind names its hands as its rig does:
``HandLeft`` (OptiTrack Motive), ``left_hand``, ``r_hand``, ``l_wrist``,
``RightHand``, ``/hand/right/pose``. :func:`is_hand_name` recognises them
without configuration by a rule on the words of the name, not on a list of
spellings:

1. the name is split into words at separators (``_ - / . :`` and spaces),
   at lower-to-upper case changes (``HandLeft`` -> ``Hand``, ``Left``) and
   between letters and digits; words are compared in lower case;
2. every word must be a *hand word* (``hand``, ``hands``, ``wrist``), a *side
   word* (``left``, ``right``, ``l``, ``r``, ``lh``, ``rh``), a number, or a
   *neutral word* a rig adds to any stream (``pose``, ``frame``, ``link``,
   ``marker``, ``body``, ``rb``, ``tracker``, ``tf``, and the rig names
   ``vicon``, ``optitrack``, ``vrpn``, ``mocap``, ``natnet``, ``qualisys``,
   ``client``, ``node``); a word glued from a side
   and a hand word (``lhand``, ``handr``, ``rightwrist``) counts as a hand word;
3. at least one word is a hand word.

So ``hand_mixer``, ``Handle`` or ``handbook`` are objects (``mixer``,
``handle`` and ``handbook`` are none of these words), and ``HandLeft``,
``hand_r``, ``left_hand``, ``l_wrist``, ``RightHand``, ``/hand/right/pose`` and
``LeftHand_1`` are hands.

Examples
--------
>>> [is_hand_name(n) for n in ("HandLeft", "r_hand", "/hand/right/pose", "hand_mixer")]
[True, True, True, False]
>>> nearest("Handleft", ["HandLeft", "HandRight", "Bowl"])
['HandLeft', 'HandRight']
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable

__all__ = ["HAND_WORDS", "NEUTRAL_WORDS", "SIDE_WORDS", "is_hand_name", "nearest", "words"]

HAND_WORDS = frozenset({"hand", "hands", "wrist"})
SIDE_WORDS = frozenset({"left", "right", "l", "r", "lh", "rh"})
NEUTRAL_WORDS = frozenset(
    {"pose", "frame", "link", "marker", "body", "rb", "tracker", "tf",
     "vicon", "optitrack", "vrpn", "mocap", "natnet", "qualisys", "client", "node"}
)  # fmt: skip

_SPLIT = re.compile(r"[_\-/.:\s]+")
# Lower-to-upper case changes and letter-digit boundaries start a new word.
_CAMEL = re.compile(r"(?<=[a-z])(?=[A-Z])|(?<=[A-Za-z])(?=[0-9])|(?<=[0-9])(?=[A-Za-z])")
_GLUED = re.compile(r"^(?:l|r|left|right)?(?:hand|wrist)(?:l|r|left|right)?$")


def words(name: str) -> list[str]:
    """The lower-case words of a stream name (see the module doc)."""
    out: list[str] = []
    for part in _SPLIT.split(name):
        out.extend(w.lower() for w in _CAMEL.split(part) if w)
    return out


def is_hand_name(name: str) -> bool:
    """Whether a frame or topic name says it is a hand (rule in the module doc)."""
    found = False
    for word in words(name):
        if word in HAND_WORDS or _GLUED.match(word):
            found = True
        elif not (word in SIDE_WORDS or word in NEUTRAL_WORDS or word.isdigit()):
            return False
    return found


def nearest(name: str, present: Iterable[str], count: int = 3) -> list[str]:
    """Up to *count* names of *present* closest to *name* (case-insensitive)."""
    by_key: dict[str, str] = {}
    for candidate in present:
        by_key.setdefault(candidate.lower(), candidate)
    keys = difflib.get_close_matches(name.lower(), list(by_key), n=count, cutoff=0.5)
    return [by_key[k] for k in keys]
