"""Involvement flags from pose and state streams, vectorised over whole streams.

Three rules, one per criterion of the thesis (Sec. 3.3):

*moved*
    The object's displacement from its rest pose (median of the first
    ``rest_window`` seconds) exceeds ``max(moved_floor, noise_sigmas * noise)``
    for at least ``min_moved_duration`` seconds in a row, where *noise* is
    measured on that object's own stream from second differences (which
    cancel smooth motion, so a moving object does not inflate its own noise).
    The floor matters: a game engine publishes a resting object exactly
    constant, with zero noise.
*in_hand*
    Some hand *carries* or *steadies* the object.

    Carried: the hand moves with the object. On a common grid, both move
    faster than ``min_speed``, their velocities point the same way (cosine
    at least ``min_velocity_correlation``), their relative speed stays below
    ``max_relative_speed`` times the faster of the two (the relative position
    is steady), and the hand is within the generous ``grasp_distance`` gate —
    for at least ``min_grasp_duration`` seconds in total. A motion-capture
    hand sits on the back of the hand, 10-25 cm from a grasped object's
    origin, so a tight radius would miss real grasps; co-motion does not.

    Steadied: the hand holds a still object in place while something else
    works on it (a bowl held while whisking, a jar while opening it). The
    object moves only millimetres, so co-motion's speeds never show; what
    shows is that those small motions are the hand's. Over a window of
    ``steady_window`` seconds, with both streams smoothed over
    ``velocity_window``: the hand stays within ``contact_distance`` of the
    object; the object's spread (RMS deviation from its window mean) is
    above its noise floor (``steady_noise_sigmas`` times its measured noise
    after smoothing, or, for an exactly noise-free stream, the smallest step
    its values take: the quantisation); and the hand follows the object:
    the correlation of their small motions is at least ``min_follow``, for
    positions and for velocities (over one window two slow drifts may look
    alike by chance; quick knocks do not unless hand and object move as
    one), and the hand moves no more than ``follow_ratio`` times as much as
    the object nor less than its inverse (a hand on a tilting bowl's rim
    moves more than the bowl's origin; a hand whisking near the bowl far
    more). A hand resting beside a knocked object fails (its own sway does
    not follow the knocks), and there is nothing to test while the object
    is still: that is not a grasp the poses can show.

    Carried on another: an object that sits on another one the same hand
    holds (a cup on a carried tray) moves exactly as if held. Evidence for an
    object B is dropped at the times B lies on an object A (B's origin
    ``support_min_height``..``support_height`` above A's, z up as in ROS
    REP 103, and within ``support_radius`` horizontally) while the same hand
    carries or steadies A. Two objects held side by side in one hand stay in
    hand; two held stacked count as the lower one only.
*state_changed*
    A state value differs from the first one.

Examples
--------
>>> import numpy as np
>>> from semkg.ingest.streams import PoseStream
>>> t = np.arange(0, 3, 1 / 90)
>>> still = PoseStream(t, np.zeros((t.size, 3)))
>>> detect_moved(still, DetectionParams())
False
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from semkg.ingest.align import common_grid, resample, window_valid
from semkg.ingest.streams import PoseStream, Recording, StateStream

__all__ = [
    "DetectionParams",
    "Flags",
    "Interval",
    "ObjectReport",
    "detect_flags",
    "detect_in_hand",
    "detect_moved",
    "detect_report",
    "detect_state_changed",
    "estimate_noise",
]

# Scale from a median absolute deviation to a Gaussian standard deviation.
_MAD_TO_SIGMA = 1.4826
# Var(x[i+1] - 2 x[i] + x[i-1]) = 6 sigma^2 for white noise.
_SECOND_DIFF_GAIN = math.sqrt(6.0)


@dataclass(frozen=True)
class DetectionParams:
    """Thresholds of the involvement rules (SI units: metres, seconds).

    Parameters
    ----------
    rest_window
        Seconds at the start of a stream whose median is the rest pose (0.5).
    noise_sigmas
        *moved* threshold in multiples of the stream's measured noise (8.0).
    moved_floor
        Smallest *moved* threshold in metres, whatever the noise (0.02).
    min_moved_duration
        Seconds the displacement must stay above threshold, so a one-frame
        tracking glitch is not motion (0.15).
    max_gap
        Longest gap in seconds that *in_hand* interpolates across (0.8);
        longer gaps are missing data. Markers are occluded most often while
        a hand carries the object, so a carry half hidden by a gap must still
        count: across a gap the object's displacement is then compared with
        the hand's. *moved* never interpolates.
    grasp_distance
        Distance gate between hand and object origins in metres (0.40);
        generous on purpose, co-motion does the real work.
    velocity_window
        Half-width in seconds of the finite difference that gives velocities
        (0.1); smooths out tracking noise.
    min_speed
        Speed in m/s both hand and object must exceed to count as moving (0.1).
    min_velocity_correlation
        Smallest cosine between hand and object velocities (0.8).
    max_relative_speed
        Largest relative speed as a fraction of the faster speed (0.5).
    min_grasp_duration
        Seconds of co-motion needed for *in_hand* (0.4); a knock moves an
        object along with a hand only briefly.
    contact_distance
        Largest hand-to-object distance in metres for *steadied* (0.30): a
        hand body 10-25 cm from the object's origin, as when grasping.
    steady_window
        Seconds the steadying must hold without a break (1.0).
    steady_noise_sigmas
        The object's spread must exceed this many times its smoothed noise (4.0).
    min_follow
        Smallest correlation between the object's and the hand's small
        motions, for positions and for velocities (0.8).
    follow_ratio
        Largest ratio between the hand's and the object's motion, either way
        (3.0): a hand on a tilting bowl's rim moves more than its origin; a
        hand whisking near it moves far more.
    support_height
        Highest an object's origin may be above a carried object's to count
        as carried on it, in metres (0.30).
    support_min_height
        Lowest it may be (0.01); objects side by side in one hand are level.
    support_radius
        Largest horizontal distance for *carried on* in metres (0.25).
    """

    rest_window: float = 0.5
    noise_sigmas: float = 8.0
    moved_floor: float = 0.02
    min_moved_duration: float = 0.15
    max_gap: float = 0.8
    grasp_distance: float = 0.40
    velocity_window: float = 0.1
    min_speed: float = 0.1
    min_velocity_correlation: float = 0.8
    max_relative_speed: float = 0.5
    min_grasp_duration: float = 0.4
    contact_distance: float = 0.30
    steady_window: float = 1.0
    steady_noise_sigmas: float = 4.0
    min_follow: float = 0.8
    follow_ratio: float = 3.0
    support_height: float = 0.30
    support_min_height: float = 0.01
    support_radius: float = 0.25

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if not 0 < self.min_velocity_correlation <= 1:
            raise ValueError(
                f"min_velocity_correlation must be in (0, 1], got {self.min_velocity_correlation!r}"
            )
        if not 0 < self.min_follow <= 1:
            raise ValueError(f"min_follow must be in (0, 1], got {self.min_follow!r}")
        if self.follow_ratio < 1:
            raise ValueError(f"follow_ratio must be at least 1, got {self.follow_ratio!r}")
        if self.max_gap <= 0:
            raise ValueError(f"max_gap must be above 0 s, got {self.max_gap!r}")


@dataclass(frozen=True)
class Flags:
    """The three involvement criteria of one object in one episode."""

    in_hand: bool
    moved: bool
    state_changed: bool


def estimate_noise(xyz: NDArray[np.float64]) -> float:
    """Standard deviation (metres, 3-D) of the white noise on a position stream.

    Robust (median absolute deviation of second differences), so motion and
    occasional glitches barely move it; 0.0 for an exactly constant stream.
    """
    if xyz.shape[0] < 3:
        return 0.0
    second = xyz[2:] - 2.0 * xyz[1:-1] + xyz[:-2]
    mad = np.median(np.abs(second - np.median(second, axis=0)), axis=0)
    return float(np.linalg.norm(_MAD_TO_SIGMA * mad / _SECOND_DIFF_GAIN))


def _longest_run(mask: NDArray[np.bool_], t: NDArray[np.float64]) -> float:
    """Longest time span (seconds) of consecutive ``True`` samples in *mask*."""
    if not mask.any():
        return 0.0
    edges = np.diff(np.concatenate(([0], mask.view(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    return float(np.max(t[ends] - t[starts]))


def detect_moved(stream: PoseStream, params: DetectionParams) -> bool:
    """Whether the object left its rest pose beyond the noise (see module doc)."""
    if len(stream) < 2:
        return False
    at_rest = stream.t <= stream.t[0] + params.rest_window
    rest = np.median(stream.xyz[at_rest], axis=0)
    threshold = max(params.moved_floor, params.noise_sigmas * estimate_noise(stream.xyz))
    displaced = np.linalg.norm(stream.xyz - rest, axis=1) > threshold
    return _longest_run(displaced, stream.t) >= params.min_moved_duration


def _velocity(
    xyz: NDArray[np.float64], valid: NDArray[np.bool_], step: float, half: int
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    velocity = np.zeros_like(xyz)
    velocity[half:-half] = (xyz[2 * half :] - xyz[: -2 * half]) / (2 * half * step)
    return velocity, window_valid(valid, half)


def _window_sums(values: NDArray[np.float64], width: int) -> NDArray[np.float64]:
    """Sums over every run of *width* consecutive rows (``n - width + 1`` rows)."""
    total = np.concatenate((np.zeros((1,) + values.shape[1:]), np.cumsum(values, axis=0)))
    out: NDArray[np.float64] = total[width:] - total[:-width]
    return out


def _smooth(xyz: NDArray[np.float64], half: int) -> NDArray[np.float64]:
    """Moving average over ``2 * half + 1`` samples (borders keep their values)."""
    out: NDArray[np.float64] = xyz.copy()
    width = 2 * half + 1
    if xyz.shape[0] > width:
        out[half:-half] = _window_sums(xyz, width) / width
    return out


def _quantum(xyz: NDArray[np.float64]) -> float:
    """Smallest step between consecutive distinct values (the quantisation), 0 if none."""
    steps = np.abs(np.diff(xyz, axis=0))
    steps = steps[steps > 0]
    return float(steps.min()) if steps.size else 0.0


@dataclass(frozen=True)
class _Evidence:
    """Where one hand carried or steadied one object, on their common grid."""

    grid: NDArray[np.float64]
    carried: NDArray[np.bool_]
    steadied: NDArray[np.bool_]
    positions: NDArray[np.float64]


def _steadied(
    obj_xyz: NDArray[np.float64],
    hand_xyz: NDArray[np.float64],
    velocities: tuple[NDArray[np.float64], NDArray[np.float64]],
    ok: NDArray[np.bool_],
    floor: Callable[[], float],
    width: int,
    smooth_half: int,
    params: DetectionParams,
) -> NDArray[np.bool_]:
    """Samples covered by a window in which the hand holds the object in place.

    The hand must follow the object's positions and its velocities: over
    one window two slow drifts may look alike by chance, the object's quick
    knocks and the hand's do not unless they move as one. Following is a
    correlation, not equality, with the hand's motion at most
    ``follow_ratio`` times the object's or as little as its inverse: a hand
    on a bowl's rim moves more than the bowl's origin when the bowl tilts.
    """
    n = obj_xyz.shape[0]
    covered = np.zeros(n, dtype=bool)
    if n < width:
        return covered
    near = ok & (np.linalg.norm(hand_xyz - obj_xyz, axis=1) <= params.contact_distance)
    whole = _window_sums(near.astype(np.float64), width) == width
    # Most pairs never stay close for a window: skip the rest for them.
    if not whole.any():
        return covered
    # Smoothed, then centred, so that sums of squares keep millimetres at any origin.
    obj_xyz, hand_xyz = _smooth(obj_xyz, smooth_half), _smooth(hand_xyz, smooth_half)
    centre = obj_xyz[ok].mean(axis=0)
    obj = np.where(ok[:, None], obj_xyz - centre, 0.0)
    hand = np.where(ok[:, None], hand_xyz - centre, 0.0)

    def moments(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
        """Per window: the sum over axes of the co-deviation of *x* and *y*."""
        sums = _window_sums(x, width) * _window_sums(y, width) / width
        products = _window_sums(x * y, width) - sums
        out: NDArray[np.float64] = np.sum(products, axis=1)
        return out

    def follows(of_obj: NDArray[np.float64], of_hand: NDArray[np.float64]) -> NDArray[np.bool_]:
        var_obj = np.maximum(moments(of_obj, of_obj), 0.0)
        var_hand = np.maximum(moments(of_hand, of_hand), 0.0)
        both = np.sqrt(var_obj * var_hand)
        rho = np.divide(moments(of_obj, of_hand), both, out=np.zeros_like(both), where=both > 0)
        k2 = params.follow_ratio**2
        scaled = (var_hand <= k2 * var_obj) & (var_obj <= k2 * var_hand)
        out: NDArray[np.bool_] = (rho >= params.min_follow) & scaled
        return out

    v_obj, v_hand = velocities
    v_obj = np.where(ok[:, None], v_obj, 0.0)
    v_hand = np.where(ok[:, None], v_hand, 0.0)
    candidate = whole & (np.maximum(moments(obj, obj), 0.0) > width * floor() ** 2)
    if not candidate.any():
        return covered
    starts = np.flatnonzero(candidate & follows(obj, hand) & follows(v_obj, v_hand))
    if starts.size:
        marks = np.zeros(n + 1, dtype=np.int64)
        np.add.at(marks, starts, 1)
        np.add.at(marks, starts + width, -1)
        covered = np.cumsum(marks[:n]) > 0
    return covered


def _evidence(obj: PoseStream, hand: PoseStream, params: DetectionParams) -> _Evidence | None:
    grid = common_grid(obj, hand)
    if grid.size < 3:
        return None
    step = float(grid[1] - grid[0])
    half = max(1, round(params.velocity_window / step))
    if grid.size <= 2 * half:
        return None
    obj_xyz, obj_ok = resample(obj, grid, max_gap=params.max_gap)
    hand_xyz, hand_ok = resample(hand, grid, max_gap=params.max_gap)
    v_obj, obj_vok = _velocity(obj_xyz, obj_ok, step, half)
    v_hand, hand_vok = _velocity(hand_xyz, hand_ok, step, half)
    s_obj = np.linalg.norm(v_obj, axis=1)
    s_hand = np.linalg.norm(v_hand, axis=1)
    faster = np.maximum(s_obj, s_hand)
    moving = (s_obj > params.min_speed) & (s_hand > params.min_speed)
    both = s_obj * s_hand
    cosine = np.divide(np.einsum("ij,ij->i", v_obj, v_hand), both, out=np.zeros_like(both),
                       where=both > 0)  # fmt: skip
    relative = np.divide(np.linalg.norm(v_obj - v_hand, axis=1), faster,
                         out=np.ones_like(faster), where=faster > 0)  # fmt: skip
    near = np.linalg.norm(obj_xyz - hand_xyz, axis=1) <= params.grasp_distance
    carried = (
        obj_vok
        & hand_vok
        & moving
        & near
        & (cosine >= params.min_velocity_correlation)
        & (relative <= params.max_relative_speed)
    )
    width = 2 * half + 1

    def floor() -> float:
        # The smoothed noise, or the quantisation of a noise-free stream.
        noise = params.steady_noise_sigmas * estimate_noise(obj.xyz) / math.sqrt(width)
        return max(noise, _quantum(obj.xyz))

    steady_width = max(width, round(params.steady_window / step))
    smoothed_ok = obj_vok & hand_vok
    steadied = _steadied(obj_xyz, hand_xyz, (v_obj, v_hand), smoothed_ok, floor, steady_width,
                         half, params)  # fmt: skip
    return _Evidence(grid, carried, steadied, obj_xyz)


def _held(evidence: _Evidence, params: DetectionParams) -> bool:
    step = float(evidence.grid[1] - evidence.grid[0])
    if np.count_nonzero(evidence.carried) * step >= params.min_grasp_duration:
        return True
    # A steadied stretch is one window long (what is left after dropping
    # carried-on times must still be).
    return _longest_run(evidence.steadied, evidence.grid) >= params.steady_window - 1.5 * step


def _dilate(mask: NDArray[np.bool_], width: int) -> NDArray[np.bool_]:
    """*mask* grown by *width* samples on either side."""
    if width <= 0 or not mask.any():
        return mask
    marks = np.concatenate(([0], np.cumsum(mask.astype(np.int64))))
    n = mask.size
    index = np.arange(n)
    lo = np.clip(index - width, 0, n)
    hi = np.clip(index + width + 1, 0, n)
    grown: NDArray[np.bool_] = (marks[hi] - marks[lo]) > 0
    return grown


def detect_in_hand(obj: PoseStream, hands: Sequence[PoseStream], params: DetectionParams) -> bool:
    """Whether some hand carried or steadied the object (see module doc).

    This judges one object alone; :func:`detect_report` also drops the
    evidence of an object carried on another.
    """
    for hand in hands:
        evidence = _evidence(obj, hand, params)
        if evidence is not None and _held(evidence, params):
            return True
    return False


def detect_state_changed(state: StateStream) -> bool:
    """Whether any state value differs from the first one."""
    if len(state) < 2:
        return False
    return bool(np.any(state.values[1:] != state.values[0]))


@dataclass(frozen=True)
class Interval:
    """A stretch of time in which a hand held an object."""

    hand: str
    start: float
    stop: float
    how: str
    """``"carried"`` or ``"steadied"``."""


@dataclass(frozen=True)
class ObjectReport:
    """An object's flags and what they rest on (for ``-v`` summaries).

    Attributes
    ----------
    flags
        The three criteria.
    held
        Stretches in which a hand carried or steadied it.
    carried_on
        Objects it was carried on (their hand's evidence was dropped for it).
    gaps_bridged
        Gaps in its stream (longer than twice its sample interval, at most
        ``max_gap``) that *in_hand* interpolated across.
    """

    flags: Flags
    held: tuple[Interval, ...] = ()
    carried_on: tuple[str, ...] = ()
    gaps_bridged: int = 0


def _runs(
    mask: NDArray[np.bool_], grid: NDArray[np.float64], join: float
) -> list[tuple[float, float]]:
    """``(start, stop)`` times of the runs of *mask*, runs closer than *join* merged."""
    if not mask.any():
        return []
    edges = np.diff(np.concatenate(([0], mask.view(np.int8), [0])))
    starts = grid[np.flatnonzero(edges == 1)]
    stops = grid[np.flatnonzero(edges == -1) - 1]
    merged: list[tuple[float, float]] = []
    for a, b in zip(starts.tolist(), stops.tolist(), strict=False):
        if merged and a - merged[-1][1] <= join:
            merged[-1] = (merged[-1][0], b)
        else:
            merged.append((a, b))
    return merged


def _on_top(
    upper: NDArray[np.float64], lower: NDArray[np.float64], params: DetectionParams
) -> NDArray[np.bool_]:
    """Where *upper* sits on *lower* (z up): above it, within its footprint."""
    rise = upper[:, 2] - lower[:, 2]
    across = np.linalg.norm(upper[:, :2] - lower[:, :2], axis=1)
    on: NDArray[np.bool_] = (
        (rise >= params.support_min_height)
        & (rise <= params.support_height)
        & (across <= params.support_radius)
    )
    return on


def _gaps_bridged(stream: PoseStream, max_gap: float) -> int:
    if len(stream) < 3:
        return 0
    dt = np.diff(stream.t)
    step = float(np.median(dt))
    return int(np.count_nonzero((dt > 2.0 * step) & (dt <= max_gap)))


def detect_report(recording: Recording, params: DetectionParams) -> Mapping[str, ObjectReport]:
    """Flags of every object present in *recording* with their evidence, by object name."""
    evidence: dict[tuple[str, str], _Evidence] = {}
    for name, pose in recording.objects.items():
        for hand_name, hand in recording.hands.items():
            found = _evidence(pose, hand, params)
            if found is not None and (found.carried.any() or found.steadied.any()):
                evidence[(name, hand_name)] = found
    reports: dict[str, ObjectReport] = {}
    for name in recording.object_names:
        track = recording.objects.get(name)
        state = recording.states.get(name)
        held: list[Interval] = []
        carried_on: set[str] = set()
        in_hand = False
        for (obj, hand_name), mine in evidence.items():
            if obj != name:
                continue
            carried, steadied = mine.carried.copy(), mine.steadied.copy()
            for (other, other_hand), theirs in evidence.items():
                if other_hand != hand_name or other == name:
                    continue
                # The other object's evidence and position on this pair's grid.
                theirs_held = (
                    np.interp(
                        mine.grid, theirs.grid, (theirs.carried | theirs.steadied).astype(float)
                    )
                    > 0.5
                )
                below = np.column_stack([np.interp(mine.grid, theirs.grid, theirs.positions[:, k])
                                         for k in range(3)])  # fmt: skip
                # Grown by a window: a window that saw the support for part of
                # its length is no evidence of its own.
                step = float(mine.grid[1] - mine.grid[0])
                support = _dilate(theirs_held & _on_top(mine.positions, below, params),
                                  round(params.steady_window / step))  # fmt: skip
                if np.any(support & (carried | steadied)):
                    carried_on.add(other)
                carried &= ~support
                steadied &= ~support
            kept = _Evidence(mine.grid, carried, steadied, mine.positions)
            if _held(kept, params):
                in_hand = True
                join = params.max_gap
                # A carry's start and end also pass as steadied windows; an
                # object the hand carried is reported as carried only.
                how, mask = ("carried", carried) if carried.any() else ("steadied", steadied)
                held.extend(Interval(hand_name, a, b, how) for a, b in _runs(mask, mine.grid, join))
        flags = Flags(
            in_hand=in_hand,
            moved=track is not None and detect_moved(track, params),
            state_changed=state is not None and detect_state_changed(state),
        )
        reports[name] = ObjectReport(
            flags,
            tuple(sorted(held, key=lambda h: h.start)),
            tuple(sorted(carried_on)),
            _gaps_bridged(track, params.max_gap) if track is not None else 0,
        )
    return reports


def detect_flags(recording: Recording, params: DetectionParams) -> Mapping[str, Flags]:
    """Flags of every object present in *recording*, by object name."""
    return {name: report.flags for name, report in detect_report(recording, params).items()}
