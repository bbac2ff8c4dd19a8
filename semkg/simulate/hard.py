"""Hard cases of involvement detection, recorded as a motion-capture rig records them.

The thesis's study (:mod:`semkg.simulate.study`) has easy negatives; real
bimanual tasks do not. Each case here is a short recording of a kitchen-like
task on a rig like an OptiTrack set-up publishing TF: 236 Hz, frames
``world`` -> hands and objects, hand rigid bodies 11-26 cm from a held
object's origin, object streams exactly noise-free (float32 values, so a
still object repeats the same number), hands with 0.1-0.3 mm noise and a
slow sway, about 7 % of a carried object's frames dropped. Hand frame names
are drawn from the spellings rigs use (``HandLeft``, ``left_hand``,
``l_wrist``, ...), never semkg's defaults.

Cases (the ``scene`` column of the ground truth names the case):

``carry``
    One hand carries an object and puts it down; the other rests.
``on_tray``
    A hand carries a tray with a cup standing on it: the tray is in hand,
    the cup moved but not in hand.
``two_in_hand``
    One hand picks up two objects lying side by side and carries both.
``hand_over``
    The left hand carries an object to the middle, the right takes it over.
``pass_by``
    A hand passes a few centimetres from a cup to fetch a bottle behind it;
    the other hand rests beside a plate.
``steadied``
    One hand holds a bowl in place (it moves 1-18 mm; the hand with it, by
    0.6-2 times as much, as a hand on a tilting rim does) while the other
    whisks in it: the bowl is in hand, not moved.
``rest_beside``
    The same, but the first hand rests beside the bowl without holding it:
    the bowl moves with the whisk's knocks only, not with that hand.
``zero_stamps``
    ``carry`` with every header stamp 0 (receive times are true).
``burst_drops``
    ``carry`` with 20 % of every stream's frames dropped in bursts.

Examples
--------
>>> import tempfile
>>> with tempfile.TemporaryDirectory() as folder:
...     simulate_hard_cases(folder, per_case=1, cases=["carry"]).name
'manifest.csv'
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from semkg._atomic import atomic_write
from semkg.errors import IngestError, ParameterError
from semkg.ingest.streams import PoseStream
from semkg.ingest.writers import BagFormat, PoseLayout, bag_path, write_recording

__all__ = ["HARD_CASES", "HardEpisode", "simulate_hard_case", "simulate_hard_cases"]

RATE = 236.0
_TABLE = 0.80
_HAND_NAMES = (
    ("HandLeft", "HandRight"), ("left_hand", "right_hand"), ("l_wrist", "r_wrist"),
    ("LeftHand", "RightHand"), ("hand_l", "hand_r"),
)  # fmt: skip
_COLUMNS = (
    "episode", "action", "object", "in_hand", "moved", "state_changed", "participant", "scene",
)  # fmt: skip
Vector = NDArray[np.float64]


def _min_jerk(u: Vector) -> Vector:
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def _keyframes(t: Vector, keys: Sequence[tuple[float, Vector]]) -> Vector:
    """A path through ``(time, position)`` keys, minimum-jerk between them."""
    out = np.tile(keys[0][1], (t.size, 1)).astype(np.float64)
    for (t0, p0), (t1, p1) in zip(keys[:-1], keys[1:], strict=False):
        inside = t >= t0
        if t1 > t0:
            s = _min_jerk((t[inside] - t0) / (t1 - t0))
            out[inside] = p0 + s[:, None] * (p1 - p0)
        else:
            out[inside] = p1
    return out


@dataclass
class HardEpisode:
    """True trajectories of one hard case and its true flags per object."""

    t: Vector
    hands: dict[str, Vector]
    objects: dict[str, Vector]
    truth: dict[str, tuple[bool, bool]]
    carried: set[str] = field(default_factory=set)
    zero_stamps: bool = False
    burst_drops: bool = False


class _Case:
    """Shared pieces of the cases: time grid, hand names, offsets, resting hands."""

    def __init__(self, rng: np.random.Generator, seconds: float) -> None:
        self.rng = rng
        self.t = np.arange(0.0, seconds, 1.0 / RATE)
        self.left, self.right = _HAND_NAMES[int(rng.integers(len(_HAND_NAMES)))]
        self.rest = {
            self.left: np.array([-0.30, -0.25, 1.00]) + rng.normal(0.0, 0.02, 3),
            self.right: np.array([0.30, -0.25, 1.00]) + rng.normal(0.0, 0.02, 3),
        }
        # Hands are never still: a slow sway of a few millimetres, which a
        # held object shares (it is part of the hand's true path).
        self.sway = {
            hand: rng.uniform(0.001, 0.004, 3)
            * np.sin(
                2 * np.pi * rng.uniform(0.2, 0.6, 3) * self.t[:, None] + rng.uniform(0, 6.3, 3)
            )
            for hand in (self.left, self.right)
        }

    def path(self, hand: str, keys: Sequence[tuple[float, Vector]]) -> Vector:
        """The true path of *hand* through *keys*, with its sway."""
        return _keyframes(self.t, keys) + self.sway[hand]

    def spot(self, x: float, y: float, z: float = _TABLE) -> Vector:
        spot: Vector = np.array([x, y, z]) + np.r_[self.rng.normal(0.0, 0.02, 2), 0.0]
        return spot

    def offset(self, low: float = 0.11, high: float = 0.26) -> Vector:
        """Hand rigid body relative to a grasped object's origin: above and behind."""
        d = np.array([self.rng.uniform(-0.5, 0.5), -self.rng.uniform(0.3, 1.0),
                      self.rng.uniform(0.4, 1.0)])  # fmt: skip
        out: Vector = d / np.linalg.norm(d) * self.rng.uniform(low, high)
        return out

    def times(self, *gaps: tuple[float, float]) -> list[float]:
        """Cumulative key times from (low, high) durations, starting 0.5-1 s in."""
        now = self.rng.uniform(0.5, 1.0)
        out = [now]
        for low, high in gaps:
            now += self.rng.uniform(low, high)
            out.append(now)
        return out

    def still(self, hand: str) -> Vector:
        return self.rest[hand] + self.sway[hand]

    def carry(
        self, start: Vector, dest: Vector, off: Vector, lift: float = 0.1
    ) -> tuple[Vector, Vector, Vector]:
        """Reach, grasp, carry, place, retreat: hand path, object path, key times."""
        k = self.times((0.7, 1.1), (0.2, 0.3), (0.9, 1.4), (0.2, 0.3), (0.6, 0.9))
        mid = (start + dest) / 2 + np.array([0.0, 0.0, lift])
        rest = self.rest[self.right]
        hand = self.path(self.right, [(0.0, rest), (k[1], start + off), (k[2], start + off),
                                   ((k[2] + k[3]) / 2, mid + off), (k[3], dest + off),
                                   (k[4], dest + off), (k[5], rest)])  # fmt: skip
        obj = np.tile(start, (self.t.size, 1))
        held = (self.t >= k[2]) & (self.t <= k[4])
        obj[held] = hand[held] - off
        obj[self.t > k[4]] = dest
        return hand, obj, np.asarray(k)


def _carry(rng: np.random.Generator) -> HardEpisode:
    case = _Case(rng, 6.0)
    start, dest = case.spot(0.25, 0.25), case.spot(-0.05, 0.35)
    hand, obj, _ = case.carry(start, dest, case.offset())
    return HardEpisode(case.t, {case.left: case.still(case.left), case.right: hand},
                       {"Bottle": obj}, {"Bottle": (True, True)}, {"Bottle"})  # fmt: skip


def _on_tray(rng: np.random.Generator) -> HardEpisode:
    case = _Case(rng, 6.0)
    start, dest = case.spot(0.20, 0.30), case.spot(-0.15, 0.30)
    # A tray is gripped at its edge, further from its origin than a small object.
    hand, tray, _ = case.carry(start, dest, case.offset(0.18, 0.30), lift=0.06)
    on = np.r_[rng.uniform(-0.12, 0.12, 2), rng.uniform(0.03, 0.08)]
    cup = tray + on
    return HardEpisode(case.t, {case.left: case.still(case.left), case.right: hand},
                       {"Tray": tray, "Cup": cup}, {"Tray": (True, True), "Cup": (False, True)},
                       {"Tray", "Cup"})  # fmt: skip


def _two_in_hand(rng: np.random.Generator) -> HardEpisode:
    case = _Case(rng, 6.0)
    start, dest = case.spot(0.25, 0.20), case.spot(0.0, 0.40)
    off = case.offset()
    hand, first, _ = case.carry(start, dest, off)
    angle = rng.uniform(0.0, 2.0 * np.pi)
    side = np.array([np.cos(angle), np.sin(angle), 0.0]) * rng.uniform(0.02, 0.06)
    side[2] = rng.uniform(-0.004, 0.004)
    second = first + side
    hands = {case.left: case.still(case.left), case.right: hand}
    truth = {"Fork": (True, True), "Spoon": (True, True)}
    return HardEpisode(case.t, hands, {"Fork": first, "Spoon": second}, truth, {"Fork", "Spoon"})


def _hand_over(rng: np.random.Generator) -> HardEpisode:
    case = _Case(rng, 8.0)
    start, meet, dest = case.spot(-0.30, 0.25), case.spot(0.0, 0.20, 0.95), case.spot(0.30, 0.35)
    off_l, off_r = case.offset(), case.offset()
    off_r[0] = abs(off_r[0])
    off_l[0] = -abs(off_l[0])
    k = case.times((0.7, 1.0), (0.2, 0.3), (0.8, 1.2), (0.3, 0.5), (0.3, 0.5), (0.8, 1.2),
                   (0.2, 0.3), (0.6, 0.9))  # fmt: skip
    rest_l, rest_r = case.rest[case.left], case.rest[case.right]
    left = case.path(case.left, [(0.0, rest_l), (k[1], start + off_l), (k[2], start + off_l),
                                 (k[3], meet + off_l), (k[5], meet + off_l),
                                 (k[6], rest_l)])  # fmt: skip
    right = case.path(case.right, [(0.0, rest_r), (k[3], rest_r), (k[4], meet + off_r),
                                   (k[5], meet + off_r), (k[6], dest + off_r), (k[7], dest + off_r),
                                   (k[8], rest_r)])  # fmt: skip
    obj = np.tile(start, (case.t.size, 1))
    by_left = (case.t >= k[2]) & (case.t < k[5])
    obj[by_left] = left[by_left] - off_l
    by_right = (case.t >= k[5]) & (case.t <= k[7])
    obj[by_right] = right[by_right] - off_r
    obj[case.t > k[7]] = dest
    return HardEpisode(case.t, {case.left: left, case.right: right}, {"Bottle": obj},
                       {"Bottle": (True, True)}, {"Bottle"})  # fmt: skip


def _pass_by(rng: np.random.Generator) -> HardEpisode:
    case = _Case(rng, 7.0)
    cup, bottle, dest = case.spot(0.15, 0.25), case.spot(0.20, 0.45), case.spot(-0.05, 0.30)
    plate = case.spot(-0.30, 0.15)
    off = case.offset()
    k = case.times((0.5, 0.7), (0.4, 0.6), (0.2, 0.3), (0.9, 1.3), (0.2, 0.3), (0.6, 0.9))
    rest = case.rest[case.right]
    # The hand's path runs over the cup, a few centimetres from its origin.
    near_cup = cup + np.array([0.0, 0.0, rng.uniform(0.04, 0.10)])
    hand = case.path(case.right, [(0.0, rest), (k[1], near_cup), (k[2], bottle + off),
                                  (k[3], bottle + off), (k[4], dest + off), (k[5], dest + off),
                                  (k[6], rest)])  # fmt: skip
    obj = np.tile(bottle, (case.t.size, 1))
    held = (case.t >= k[3]) & (case.t <= k[5])
    obj[held] = hand[held] - off
    obj[case.t > k[5]] = dest
    # The other hand rests on the table beside the plate the whole time.
    beside = plate + case.offset()
    left = case.path(case.left, [(0.0, case.rest[case.left]), (k[1], beside)])
    return HardEpisode(case.t, {case.left: left, case.right: hand},
                       {"Bottle": obj, "Cup": np.tile(cup, (case.t.size, 1)),
                        "Plate": np.tile(plate, (case.t.size, 1))},
                       {"Bottle": (True, True), "Cup": (False, False), "Plate": (False, False)},
                       {"Bottle"})  # fmt: skip


def _jostle(case: _Case, active: NDArray[np.bool_], freq: float) -> Vector:
    """Small motion of a bowl being worked in: knocks at the whisk's rhythm plus a slow drift."""
    rng, t = case.rng, case.t
    peak = rng.uniform(0.001, 0.018)
    knocks = np.sin(2.0 * np.pi * freq * t[:, None] + rng.uniform(0, 2 * np.pi, 3))
    knocks *= rng.uniform(0.3, 1.0, 3)
    drift = np.sin(2.0 * np.pi * rng.uniform(0.1, 0.3, 3) * t[:, None] + rng.uniform(0, 6.3, 3))
    motion = 0.5 * knocks + 0.5 * drift
    motion[:, 2] *= 0.3
    ramp = np.convolve(active.astype(float), np.ones(int(0.2 * RATE)) / int(0.2 * RATE), "same")
    motion *= ramp[:, None]
    scale = float(np.max(np.linalg.norm(motion, axis=1))) or 1.0
    out: Vector = motion * (peak / scale)
    return out


def _whisking(rng: np.random.Generator, *, held: bool) -> HardEpisode:
    case = _Case(rng, 10.0)
    bowl, whisk, home = case.spot(0.0, 0.30), case.spot(0.30, 0.20), case.spot(0.30, 0.25)
    off_w = case.offset()
    k = case.times((0.6, 0.9), (0.2, 0.3), (0.6, 0.9), (3.0, 5.0), (0.6, 0.9), (0.2, 0.3),
                   (0.6, 0.9))  # fmt: skip
    rest_r = case.rest[case.right]
    above = bowl + np.array([0.0, 0.0, 0.12])
    right = case.path(case.right, [(0.0, rest_r), (k[1], whisk + off_w), (k[2], whisk + off_w),
                                   (k[3], above + off_w), (k[4], above + off_w),
                                   (k[5], home + off_w), (k[6], home + off_w),
                                   (k[7], rest_r)])  # fmt: skip
    freq = rng.uniform(3.0, 5.0)
    working = (case.t >= k[3]) & (case.t <= k[4])
    stir = np.zeros_like(right)
    stir[working, 0] = rng.uniform(0.02, 0.04) * np.sin(2 * np.pi * freq * case.t[working])
    stir[working, 1] = rng.uniform(0.02, 0.04) * np.cos(2 * np.pi * freq * case.t[working])
    right += stir
    w = np.tile(whisk, (case.t.size, 1))
    carried = (case.t >= k[2]) & (case.t <= k[6])
    w[carried] = right[carried] - off_w
    w[case.t > k[6]] = home
    # The left hand comes to the bowl before the whisk and leaves after it.
    hold = bowl + case.offset() * np.array([-1.0, 1.0, 1.0])
    rest_l = case.rest[case.left]
    t_on, t_off = k[2] - 0.3, k[5] + 0.3
    left = case.path(case.left, [(0.0, rest_l), (t_on - 0.8, rest_l), (t_on, hold),
                                 (t_off, hold), (t_off + 0.8, rest_l)])  # fmt: skip
    jostle = _jostle(case, working, freq)
    b = bowl + jostle
    if held:
        # The holding hand and the bowl move as one: the knocks move the hand,
        # the hand's sway moves the bowl (faded in and out with the grip), and
        # the grip slips by a tenth of a millimetre. A hand on the rim of a
        # tilting bowl moves more than the bowl's origin, one lower down less:
        # the hand takes 0.6-2 times the bowl's knocks, a little unevenly per axis.
        grip = (case.t >= t_on) & (case.t <= t_off)
        width = int(0.2 * RATE)
        fade = np.convolve(grip.astype(float), np.ones(width) / width, "same")[:, None]
        sway = case.sway[case.left] - case.sway[case.left][np.argmax(grip)]
        b = b + fade * sway
        slip = rng.normal(0.0, 0.0001, left.shape)
        lever = rng.uniform(0.6, 2.0) * rng.uniform(0.85, 1.15, 3)
        left = left + fade * (lever * jostle + slip)
    truth = {"Bowl": (held, False), "Whisk": (True, True)}
    return HardEpisode(case.t, {case.left: left, case.right: right}, {"Bowl": b, "Whisk": w},
                       truth, {"Whisk"})  # fmt: skip


def _zero_stamps(rng: np.random.Generator) -> HardEpisode:
    episode = _carry(rng)
    episode.zero_stamps = True
    return episode


def _burst_drops(rng: np.random.Generator) -> HardEpisode:
    episode = _carry(rng)
    episode.burst_drops = True
    return episode


#: The cases, by name, with the action the manifest gives them.
HARD_CASES: dict[str, tuple[str, Callable[[np.random.Generator], HardEpisode]]] = {
    "carry": ("put the bottle away", _carry),
    "on_tray": ("serve the cup", _on_tray),
    "two_in_hand": ("set the table", _two_in_hand),
    "hand_over": ("pass the bottle", _hand_over),
    "pass_by": ("fetch the bottle", _pass_by),
    "steadied": ("whisk the eggs", lambda rng: _whisking(rng, held=True)),
    "rest_beside": ("whisk the eggs", lambda rng: _whisking(rng, held=False)),
    "zero_stamps": ("put the bottle away", _zero_stamps),
    "burst_drops": ("put the bottle away", _burst_drops),
}


def _drop(rng: np.random.Generator, n: int, share: float, bursts: bool) -> NDArray[np.bool_]:
    """Frames kept: a *share* dropped one by one, or in bursts of 0.05-0.4 s."""
    keep = np.ones(n, dtype=bool)
    if bursts:
        while np.count_nonzero(~keep) < share * n:
            start = int(rng.integers(0, n))
            keep[start : start + int(rng.uniform(0.05, 0.4) * RATE)] = False
    else:
        keep &= rng.random(n) >= share
    keep[[0, -1]] = True
    return keep


def _observe(episode: HardEpisode, rng: np.random.Generator) -> dict[str, PoseStream]:
    """What the rig publishes: float32 values, hand noise, dropped frames."""
    t = episode.t + 1.7e9
    poses: dict[str, PoseStream] = {}
    n = t.size
    for name, xyz in episode.hands.items():
        seen = xyz + rng.normal(0.0, rng.uniform(0.0001, 0.0003), xyz.shape)
        keep = _drop(rng, n, 0.2, True) if episode.burst_drops else np.ones(n, dtype=bool)
        poses[name] = PoseStream(t[keep], seen.astype(np.float32).astype(np.float64)[keep])
    for name, xyz in episode.objects.items():
        if episode.burst_drops:
            keep = _drop(rng, n, 0.2, True)
        elif name in episode.carried:
            keep = _drop(rng, n, rng.uniform(0.05, 0.09), False)
        else:
            keep = np.ones(n, dtype=bool)
        poses[name] = PoseStream(t[keep], xyz.astype(np.float32).astype(np.float64)[keep])
    return poses


def simulate_hard_case(
    case: str, rng: np.random.Generator
) -> tuple[HardEpisode, dict[str, PoseStream]]:
    """One recording of *case*: its truth and the streams the rig publishes.

    Raises
    ------
    ParameterError
        For an unknown case.
    """
    if case not in HARD_CASES:
        raise ParameterError(f"unknown hard case {case!r}; known: {', '.join(HARD_CASES)}")
    episode = HARD_CASES[case][1](rng)
    return episode, _observe(episode, rng)


def simulate_hard_cases(
    out_dir: str | Path,
    *,
    fmt: BagFormat | str = BagFormat.ROS1,
    seed: int = 0,
    per_case: int = 10,
    cases: Sequence[str] | None = None,
) -> Path:
    """Write *per_case* recordings of every hard case, a manifest and the ground truth.

    Recordings are named ``<case>_<k>`` (``.bag`` or a ROS2 bag folder), TF
    on ``/tf``; ``ground_truth.csv`` has the episodes columns with the case in
    ``scene`` and ``rig`` as participant.

    Returns
    -------
    Path
        The manifest ``path,action,participant,scene``.

    Raises
    ------
    ParameterError
        For an unknown case or ``per_case < 1``.
    IngestError
        If a recording exists in *out_dir* already.
    """
    fmt = BagFormat(fmt)
    chosen = list(HARD_CASES) if cases is None else list(cases)
    for case in chosen:
        if case not in HARD_CASES:
            raise ParameterError(f"unknown hard case {case!r}; known: {', '.join(HARD_CASES)}")
    if per_case < 1:
        raise ParameterError(f"per_case must be at least 1, got {per_case}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = [(case, k) for case in chosen for k in range(1, per_case + 1)]
    for case, k in names:
        taken = bag_path(out / f"{case}_{k:02d}", fmt)
        if taken.exists():
            raise IngestError(f"{taken}: exists already; simulate into a new or empty folder")
    rng = np.random.default_rng(seed)
    manifest: list[tuple[str, ...]] = []
    truth: list[tuple[object, ...]] = []
    for case, k in names:
        episode, poses = simulate_hard_case(case, rng)
        path = bag_path(out / f"{case}_{k:02d}", fmt)
        write_recording(path, poses, fmt=fmt, layout=PoseLayout.TF,
                        zero_stamps=episode.zero_stamps)  # fmt: skip
        action = HARD_CASES[case][0]
        manifest.append((path.name, action, "rig", case))
        for obj, (in_hand, moved) in sorted(episode.truth.items()):
            truth.append((f"{case}_{k:02d}", action, obj, int(in_hand), int(moved), 0, "rig", case))
    with atomic_write(out / "ground_truth.csv") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(_COLUMNS)
        writer.writerows(truth)
    target = out / "manifest.csv"
    with atomic_write(target) as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(("path", "action", "participant", "scene"))
        writer.writerows(manifest)
    return target
