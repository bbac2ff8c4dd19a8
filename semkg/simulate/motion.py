"""Motions of one simulated episode: hands reaching, grasping, carrying, placing.

:class:`EpisodeBuilder` lays out one setup of the table, then performs an
action as a sequence of hand moves on a fixed-rate time grid, writing true
(noise-free) trajectories of both hands and all objects and the true
involvement of every object. Moves follow minimum-jerk profiles (the
standard model of human reaching); a grasped object follows its hand
rigidly at the hand's 10-25 cm marker offset, which may turn during a carry.
"""

from __future__ import annotations

from collections.abc import Collection
from enum import Enum

import numpy as np
from numpy.typing import NDArray

__all__ = ["BEHAVIOURS", "Behaviour", "EpisodeBuilder"]


class Behaviour(str, Enum):
    """Things participants sometimes do (thesis Fig. 4.6 and its discussion)."""

    BOARD = "board"
    """*cut*: fetch the board first (else the apple goes onto it where it lies)."""
    PEN_MISTAKE = "pen_mistake"
    """*cut*: grab the pen lying next to the knife, put it back."""
    JAR_ASIDE = "jar_aside"
    """*light*: put aside the jar that hides the lighter."""
    REMOTE_MISTAKE = "remote_mistake"
    """*light*: grab the remote first."""
    JAR_BUMP = "jar_bump"
    """*light*, *write*: knock the jar while reaching."""
    GLASS = "glass"
    """*refill*: bring the glass closer (else it stays untouched)."""
    JAR_MISTAKE = "jar_mistake"
    """*TV*: grab the jar first."""
    KNIFE_MISTAKE = "knife_mistake"
    """*write*: grab the knife lying next to the pen."""
    PAPER = "paper"
    """*write*: pull the paper closer."""
    BOARD_PUSH = "board_push"
    """*write*: the board is pushed along without a hand touching it."""
    SWITCH_FAILS = "switch_fails"
    """*TV*, *light*: the TV stays off (empty battery), the candle unlit."""


#: Per action: (behaviour, rate, the only setup it happens in or ``None``).
BEHAVIOURS: dict[str, tuple[tuple[Behaviour, float, int | None], ...]] = {
    "cut the apple": ((Behaviour.BOARD, 0.4, None), (Behaviour.PEN_MISTAKE, 0.3, 2)),
    "light the candle": (
        (Behaviour.JAR_ASIDE, 0.8, 3),
        (Behaviour.REMOTE_MISTAKE, 1 / 30, None),
        (Behaviour.JAR_BUMP, 1 / 30, None),
        (Behaviour.SWITCH_FAILS, 0.07, None),
    ),
    "refill the glass": ((Behaviour.GLASS, 0.7, None),),
    "turn on the TV": ((Behaviour.JAR_MISTAKE, 1 / 30, None), (Behaviour.SWITCH_FAILS, 0.07, None)),
    "write something down": (
        (Behaviour.KNIFE_MISTAKE, 0.1, 2),
        (Behaviour.PAPER, 28 / 30, None),
        (Behaviour.BOARD_PUSH, 0.1, None),
        (Behaviour.JAR_BUMP, 1 / 30, None),
    ),
}

_TABLE = 0.75
# Object origins on the table per setup (x right, y away from the participant).
_LAYOUTS: dict[int, dict[str, tuple[float, float]]] = {
    # Setup 3: the jar stands in front of the lighter and hides it.
    3: {"knife": (0.35, 0.10), "apple": (0.10, 0.15), "board": (0.05, 0.32),
        "lighter": (-0.25, 0.44), "jar": (-0.25, 0.28), "candle": (-0.48, 0.30),
        "glass": (-0.05, 0.48), "remote": (0.45, 0.35), "pen": (0.30, 0.50),
        "paper": (0.25, 0.28), "TV": (0.0, 1.0)},
    # Setup 2: the pen lies right next to the knife.
    2: {"knife": (-0.30, 0.12), "pen": (-0.26, 0.15), "apple": (0.15, 0.30), "board": (0.35, 0.15),
        "lighter": (0.42, 0.40), "candle": (0.20, 0.50), "glass": (-0.10, 0.36), "jar": (0.0, 0.20),
        "remote": (-0.45, 0.40), "paper": (-0.05, 0.52), "TV": (0.3, 1.0)},
    1: {"knife": (0.05, 0.42), "apple": (-0.35, 0.15), "board": (-0.15, 0.33),
        "lighter": (0.30, 0.12), "candle": (0.46, 0.30), "glass": (0.22, 0.42),
        "jar": (-0.42, 0.42), "remote": (0.02, 0.15), "pen": (0.42, 0.50),
        "paper": (0.25, 0.25), "TV": (-0.3, 1.0)},
}  # fmt: skip
_HEIGHT = {"TV": 1.10}
_REST = {"hand_left": np.array([-0.25, -0.20, 0.95]), "hand_right": np.array([0.25, -0.20, 0.95])}
_WORK = np.array([0.0, 0.12, _TABLE])
_UP = np.array([0.0, 0.0, 1.0])


def _min_jerk(m: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    u = np.linspace(0.0, 1.0, m)
    return u, u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def _rotate(
    v: NDArray[np.float64], axis: NDArray[np.float64], angle: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Rodrigues' rotation of vector *v* about unit *axis* by each of *angle*."""
    cos, sin = np.cos(angle)[:, None], np.sin(angle)[:, None]
    return v * cos + np.cross(axis, v) * sin + axis * (axis @ v) * (1.0 - cos)


class EpisodeBuilder:
    """True trajectories and involvement of one episode, built move by move.

    Parameters
    ----------
    scene
        Table setup, 1, 2 or 3.
    rng
        The study's random generator.
    rate
        Samples per second of the time grid.
    max_seconds
        Capacity of the grid; the episode is cut to its actual length.
    """

    def __init__(
        self, scene: int, rng: np.random.Generator, *, rate: float, max_seconds: float = 60.0
    ) -> None:
        self._rng = rng
        self._rate = rate
        n = int(max_seconds * rate)
        self._hands = {h: np.full((n, 3), np.nan) for h in _REST}
        self._hand_at: dict[str, NDArray[np.float64]] = {}
        for hand, rest in _REST.items():
            self._hand_at[hand] = rest + rng.normal(0.0, 0.02, 3)
            self._hands[hand][0] = self._hand_at[hand]
        self._obj_at = {
            name: np.array([x, y, _HEIGHT.get(name, _TABLE)]) + np.r_[rng.normal(0.0, 0.01, 2), 0.0]
            for name, (x, y) in _LAYOUTS[scene].items()
        }
        self._objects = {name: np.tile(pos, (n, 1)) for name, pos in self._obj_at.items()}
        self._held: dict[str, tuple[str, NDArray[np.float64]]] = {}
        self._truth = {name: [False, False] for name in self._obj_at}
        self._scene = scene
        self._i = int(rng.uniform(0.8, 1.3) * rate)

    # -- primitives -------------------------------------------------------

    def _steps(self, low: float, high: float) -> int:
        return max(2, round(self._rng.uniform(low, high) * self._rate))

    def _pause(self, low: float = 0.15, high: float = 0.3) -> None:
        self._i += self._steps(low, high)

    def _set_object(self, name: str, start: int, path: NDArray[np.float64]) -> None:
        """Object follows *path* from *start*, then stays where the path ends."""
        stop = start + path.shape[0]
        self._objects[name][start:stop] = path
        self._objects[name][stop:] = path[-1]
        self._obj_at[name] = path[-1].copy()
        self._truth[name][1] = True

    def _move(
        self,
        hand: str,
        target: NDArray[np.float64],
        steps: int,
        *,
        lift: float = 0.0,
        turn: tuple[NDArray[np.float64], float, bool] | None = None,
        knock: str | None = None,
    ) -> None:
        """Move *hand* (and what it holds) to *target* in *steps* samples.

        ``turn = (axis, angle, back)`` turns a held object's marker offset by
        *angle* (returning to the start orientation if *back*); *knock* names
        an object the hand bumps on its way.
        """
        start = self._i
        u, s = _min_jerk(steps)
        origin = self._hand_at[hand]
        path = origin + s[:, None] * (target - origin) + lift * np.sin(np.pi * u)[:, None] * _UP
        self._hands[hand][start : start + steps] = path
        self._hand_at[hand] = path[-1].copy()
        if hand in self._held:
            name, offset = self._held[hand]
            if turn is None:
                offsets = np.broadcast_to(offset, path.shape)
            else:
                axis, angle, back = turn
                angles = angle * (np.sin(np.pi * u) if back else s)
                offsets = _rotate(offset, axis, angles)
                self._held[hand] = (name, offsets[-1].copy())
            self._set_object(name, start, path - offsets)
        if knock is not None:
            at = start + int(0.6 * steps)
            heading = path[min(int(0.6 * steps) + 1, steps - 1)] - path[int(0.6 * steps) - 1]
            heading[2] = 0.0
            heading /= max(float(np.linalg.norm(heading)), 1e-9)
            slide = self._steps(0.25, 0.4)
            ease = 1.0 - (1.0 - np.linspace(0.0, 1.0, slide)) ** 2
            shift = heading * self._rng.uniform(0.04, 0.10)
            self._set_object(knock, at, self._obj_at[knock] + ease[:, None] * shift)
        self._i = start + steps

    def _grasp_offset(self) -> NDArray[np.float64]:
        # The controller's rigid body sits above and behind the grasp point.
        direction = np.array(
            [
                self._rng.uniform(-0.5, 0.5),
                -self._rng.uniform(0.3, 1.0),
                self._rng.uniform(0.4, 1.0),
            ]
        )
        offset: NDArray[np.float64] = (
            direction / np.linalg.norm(direction) * self._rng.uniform(0.10, 0.25)
        )
        return offset

    def _pick(self, hand: str, name: str, *, knock: str | None = None) -> None:
        offset = self._grasp_offset()
        self._move(hand, self._obj_at[name] + offset, self._steps(0.6, 1.1),
                   lift=self._rng.uniform(0.03, 0.1), knock=knock)  # fmt: skip
        self._pause()
        self._held[hand] = (name, offset)
        self._truth[name][0] = True

    def _carry(self, hand: str, dest: NDArray[np.float64], *, lift: float = 0.08, low: float = 0.7,
               high: float = 1.3) -> None:  # fmt: skip
        offset = self._held[hand][1]
        yaw = self._rng.uniform(-0.4, 0.4)
        self._move(hand, dest + _rotate(offset, _UP, np.array([yaw]))[0], self._steps(low, high),
                   lift=lift, turn=(_UP, yaw, False))  # fmt: skip

    def _use(
        self, hand: str, amplitude: NDArray[np.float64], freq: float, low: float, high: float
    ) -> None:
        steps = self._steps(low, high)
        t = np.arange(steps) / self._rate
        wobble = np.sin(2.0 * np.pi * freq * t)[:, None] * amplitude
        path = self._hand_at[hand] + wobble
        start = self._i
        self._hands[hand][start : start + steps] = path
        if hand in self._held:
            name, offset = self._held[hand]
            self._set_object(name, start, path - offset)
        self._i = start + steps

    def _release(self, hand: str, *, retreat: bool = True) -> None:
        self._held.pop(hand)
        self._pause(0.1, 0.25)
        if retreat:
            self._move(hand, _REST[hand] + self._rng.normal(0.0, 0.03, 3), self._steps(0.5, 0.9))

    def _fumble(self, hand: str, name: str) -> None:
        """Grab the wrong object, lift it a little and put it back."""
        home = self._obj_at[name].copy()
        self._pick(hand, name)
        self._carry(hand, home + np.array([0.0, -0.03, 0.08]), lift=0.02, low=0.4, high=0.7)
        self._carry(hand, home, lift=0.0, low=0.4, high=0.7)
        self._release(hand)

    def _push(self, name: str, low: float, high: float) -> None:
        """Displace *name* without a hand (pushed by another object), from now on."""
        steps = self._steps(0.4, 0.7)
        _, s = _min_jerk(steps)
        angle = self._rng.uniform(0.0, 2.0 * np.pi)
        shift = np.array([np.cos(angle), np.sin(angle), 0.0]) * self._rng.uniform(low, high)
        self._set_object(name, self._i, self._obj_at[name] + s[:, None] * shift)

    # -- actions ----------------------------------------------------------

    def perform(self, action: str, behaviours: Collection[Behaviour] = ()) -> float | None:
        """Perform *action* with *behaviours*; return when (s) the TV/candle switches, if it
        does."""
        right, left = "hand_right", "hand_left"
        does = set(behaviours)
        switch: float | None = None
        if action == "cut the apple":
            if Behaviour.BOARD in does:
                self._pick(left, "board")
                self._carry(left, _WORK + np.array([0.0, 0.1, 0.0]), lift=0.05)
                self._release(left)
            self._pick(left, "apple")
            self._carry(left, self._obj_at["board"] + np.array([0.0, 0.0, 0.03]))
            self._release(left, retreat=False)
            if Behaviour.PEN_MISTAKE in does:
                self._fumble(right, "pen")
            home = self._obj_at["knife"].copy()
            self._pick(right, "knife")
            self._carry(right, self._obj_at["apple"] + np.array([0.03, -0.02, 0.08]))
            self._use(right, np.array([0.0, 0.01, 0.03]), self._rng.uniform(1.5, 2.5), 1.5, 3.0)
            self._carry(right, home + np.r_[self._rng.normal(0.0, 0.03, 2), 0.0])
            self._release(right)
            self._move(left, _REST[left], self._steps(0.5, 0.9))
        elif action == "light the candle":
            moved_jar = Behaviour.JAR_ASIDE in does
            if moved_jar:
                self._pick(left, "jar")
                self._carry(left, self._obj_at["jar"] + np.array([-0.12, -0.1, 0.0]), lift=0.05)
                self._release(left)
            if Behaviour.REMOTE_MISTAKE in does:
                self._fumble(right, "remote")
            home = self._obj_at["lighter"].copy()
            bump = "jar" if not moved_jar and Behaviour.JAR_BUMP in does else None
            self._pick(right, "lighter", knock=bump)
            self._carry(right, self._obj_at["candle"] + np.array([0.0, -0.03, 0.12]))
            switch = self._i / self._rate + 0.5
            self._use(right, np.array([0.005, 0.0, 0.005]), 1.0, 1.0, 2.0)
            self._carry(right, home + np.r_[self._rng.normal(0.0, 0.03, 2), 0.0])
            self._release(right)
        elif action == "refill the glass":
            if Behaviour.GLASS in does:
                self._pick(left, "glass")
                self._carry(left, _WORK + np.array([-0.05, 0.05, 0.0]), lift=0.05)
                self._release(left, retreat=False)
            home = self._obj_at["jar"].copy()
            self._pick(right, "jar")
            self._carry(right, self._obj_at["glass"] + np.array([0.08, 0.0, 0.15]))
            tilt = np.array([0.0, 1.0, 0.0])
            self._move(
                right,
                self._hand_at[right] + np.array([0.0, 0.0, 0.01]),
                self._steps(1.2, 2.0),
                turn=(tilt, -self._rng.uniform(0.8, 1.4), True),
            )
            self._carry(right, home + np.r_[self._rng.normal(0.0, 0.03, 2), 0.0])
            self._release(right)
            if left in self._held:
                self._release(left)
        elif action == "turn on the TV":
            if Behaviour.JAR_MISTAKE in does:
                self._fumble(right, "jar")
            home = self._obj_at["remote"].copy()
            self._pick(right, "remote")
            self._carry(right, home + np.array([0.0, -0.12, 0.25]))
            switch = self._i / self._rate + 0.3
            self._use(right, np.array([0.0, 0.004, 0.004]), 1.0, 1.0, 2.0)
            self._carry(right, home + np.r_[self._rng.normal(0.0, 0.03, 2), 0.0])
            self._release(right)
        elif action == "write something down":
            if Behaviour.KNIFE_MISTAKE in does:
                self._fumble(right, "knife")
            if Behaviour.PAPER in does:
                self._pick(left, "paper")
                self._carry(left, _WORK + np.array([0.05, 0.05, 0.0]), lift=0.0)
                self._release(left, retreat=False)
            if Behaviour.BOARD_PUSH in does:
                self._push("board", 0.03, 0.08)
            bump = "jar" if Behaviour.JAR_BUMP in does else None
            self._pick(right, "pen", knock=bump)
            self._carry(right, self._obj_at["paper"] + np.array([0.0, 0.0, 0.02]))
            self._use(right, np.array([0.015, 0.01, 0.0]), self._rng.uniform(1.5, 3.0), 2.0, 3.0)
            self._carry(right, self._obj_at["paper"] + np.array([0.12, 0.0, 0.0]))
            self._release(right)
            if left in self._held:
                self._release(left)
        else:
            raise ValueError(f"unknown action {action!r}")
        return None if Behaviour.SWITCH_FAILS in does else switch

    # -- results ----------------------------------------------------------

    def trajectories(
        self,
    ) -> tuple[NDArray[np.float64], dict[str, NDArray[np.float64]], dict[str, NDArray[np.float64]]]:
        """Time grid and true positions of hands and objects, cut to the episode."""
        stop = self._i + self._steps(0.6, 1.0)
        t = np.arange(stop) / self._rate
        hands = {}
        for hand, xyz in self._hands.items():
            xyz = xyz[:stop]
            filled = np.where(~np.isnan(xyz[:, 0]), np.arange(stop), 0)
            xyz = xyz[np.maximum.accumulate(filled)]
            # Hands are never still: a slow sway of a few millimetres.
            freq = self._rng.uniform(0.2, 0.8, 3)
            phase = self._rng.uniform(0.0, 2.0 * np.pi, 3)
            sway = self._rng.uniform(0.002, 0.006, 3) * np.sin(
                2.0 * np.pi * freq * t[:, None] + phase
            )
            hands[hand] = xyz + sway
        objects = {name: xyz[:stop] for name, xyz in self._objects.items()}
        return t, hands, objects

    def truth(self, name: str) -> tuple[bool, bool, bool]:
        """True ``(in_hand, moved, state_changed=False)`` of object *name*."""
        in_hand, moved = self._truth[name]
        return in_hand, moved, False
