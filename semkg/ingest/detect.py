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
    Some hand moves *with* the object: on a common grid, both move faster than
    ``min_speed``, their velocities point the same way (cosine at least
    ``min_velocity_correlation``), their relative speed stays below
    ``max_relative_speed`` times the faster of the two (the relative position
    is steady), and the hand is within the generous ``grasp_distance`` gate —
    for at least ``min_grasp_duration`` seconds in total. A motion-capture
    hand sits on the back of the hand, 10-25 cm from a grasped object's
    origin, so a tight radius would miss real grasps; co-motion does not.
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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from semkg.ingest.align import common_grid, resample, window_valid
from semkg.ingest.streams import PoseStream, Recording, StateStream

__all__ = [
    "DetectionParams",
    "Flags",
    "detect_flags",
    "detect_in_hand",
    "detect_moved",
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

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if not 0 < self.min_velocity_correlation <= 1:
            raise ValueError(
                f"min_velocity_correlation must be in (0, 1], got {self.min_velocity_correlation!r}"
            )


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


def _co_motion_time(obj: PoseStream, hand: PoseStream, params: DetectionParams) -> float:
    grid = common_grid(obj, hand)
    if grid.size < 3:
        return 0.0
    step = float(grid[1] - grid[0])
    half = max(1, round(params.velocity_window / step))
    if grid.size <= 2 * half:
        return 0.0
    obj_xyz, obj_ok = resample(obj, grid, max_gap=params.max_gap)
    hand_xyz, hand_ok = resample(hand, grid, max_gap=params.max_gap)
    v_obj, obj_vok = _velocity(obj_xyz, obj_ok, step, half)
    v_hand, hand_vok = _velocity(hand_xyz, hand_ok, step, half)
    s_obj = np.linalg.norm(v_obj, axis=1)
    s_hand = np.linalg.norm(v_hand, axis=1)
    faster = np.maximum(s_obj, s_hand)
    moving = (s_obj > params.min_speed) & (s_hand > params.min_speed)
    # Division only where both speeds are positive, which `moving` guarantees.
    with np.errstate(divide="ignore", invalid="ignore"):
        cosine = np.einsum("ij,ij->i", v_obj, v_hand) / (s_obj * s_hand)
        relative = np.linalg.norm(v_obj - v_hand, axis=1) / faster
    near = np.linalg.norm(obj_xyz - hand_xyz, axis=1) <= params.grasp_distance
    together = (
        obj_vok
        & hand_vok
        & moving
        & near
        & (cosine >= params.min_velocity_correlation)
        & (relative <= params.max_relative_speed)
    )
    return float(np.count_nonzero(together)) * step


def detect_in_hand(obj: PoseStream, hands: Sequence[PoseStream], params: DetectionParams) -> bool:
    """Whether some hand carried the object (co-motion, see module doc)."""
    return any(_co_motion_time(obj, hand, params) >= params.min_grasp_duration for hand in hands)


def detect_state_changed(state: StateStream) -> bool:
    """Whether any state value differs from the first one."""
    if len(state) < 2:
        return False
    return bool(np.any(state.values[1:] != state.values[0]))


def detect_flags(recording: Recording, params: DetectionParams) -> Mapping[str, Flags]:
    """Flags of every object present in *recording*, by object name."""
    hands = list(recording.hands.values())
    flags: dict[str, Flags] = {}
    for name in recording.object_names:
        pose = recording.objects.get(name)
        state = recording.states.get(name)
        flags[name] = Flags(
            in_hand=pose is not None and detect_in_hand(pose, hands, params),
            moved=pose is not None and detect_moved(pose, params),
            state_changed=state is not None and detect_state_changed(state),
        )
    return flags
