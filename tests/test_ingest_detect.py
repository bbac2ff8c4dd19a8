"""Detection rules on crafted trajectories."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from semkg.ingest import DetectionParams, PoseStream, Recording, StateStream, detect_flags
from semkg.ingest.detect import detect_in_hand, detect_moved, detect_state_changed, estimate_noise

RATE = 90.0
PARAMS = DetectionParams()


def _t(seconds: float = 5.0) -> np.ndarray:
    return np.arange(0.0, seconds, 1.0 / RATE)


def _ramp(t: np.ndarray, start: float, stop: float) -> np.ndarray:
    """Minimum-jerk progress 0 -> 1 between *start* and *stop*."""
    u = np.clip((t - start) / (stop - start), 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2)


def _noisy(t: np.ndarray, xyz: np.ndarray, sigma: float, seed: int = 0) -> PoseStream:
    rng = np.random.default_rng(seed)
    return PoseStream(t, xyz + rng.normal(0.0, sigma, xyz.shape))


OFFSET_15CM = np.array([0.0, -0.09, 0.12])


def _carry() -> tuple[PoseStream, PoseStream]:
    """Hand reaches the object (1-2 s), carries it 30 cm (2.2-3.4 s), leaves (3.6-4.4 s)."""
    offset = OFFSET_15CM
    t = _t()
    start = np.array([0.2, 0.3, 0.75])
    rest = np.array([0.3, -0.2, 0.95])
    carried = np.array([-0.1, 0.2, 0.0]) * _ramp(t, 2.2, 3.4)[:, None]
    obj = start + carried
    hand = rest + (start + offset - rest) * _ramp(t, 1.0, 2.0)[:, None] + carried
    hand += (rest - start - offset - carried[-1]) * _ramp(t, 3.6, 4.4)[:, None]
    return _noisy(t, obj, 0.001, 1), _noisy(t, hand, 0.001, 2)


def test_grasp_and_carry_with_15cm_offset() -> None:
    obj, hand = _carry()
    assert np.isclose(np.linalg.norm(OFFSET_15CM), 0.15)
    assert detect_moved(obj, PARAMS)
    assert detect_in_hand(obj, [hand], PARAMS)


def test_carry_half_hidden_by_occlusion() -> None:
    obj, hand = _carry()
    keep = (obj.t < 2.6) | (obj.t > 3.1)
    hidden = PoseStream(obj.t[keep], obj.xyz[keep])
    assert detect_moved(hidden, PARAMS)
    assert detect_in_hand(hidden, [hand], PARAMS)


def test_tight_distance_gate_misses_offset_grasp() -> None:
    obj, hand = _carry()
    tight = DetectionParams(grasp_distance=0.05, contact_distance=0.05)
    assert not detect_in_hand(obj, [hand], tight)


def test_push_without_a_hand() -> None:
    t = _t()
    obj = np.array([0.0, 0.3, 0.75]) + np.array([0.08, 0.0, 0.0]) * _ramp(t, 2.0, 2.6)[:, None]
    hand = np.tile([0.6, -0.3, 0.95], (t.size, 1))
    flags = detect_flags(
        Recording(
            Path("x"), {"board": _noisy(t, obj, 0.001)}, {"hand_left": _noisy(t, hand, 0.001, 3)}
        ),
        PARAMS,
    )
    assert flags["board"].moved and not flags["board"].in_hand


def test_hand_passing_close_without_touching() -> None:
    t = _t()
    at = np.array([0.0, 0.3, 0.75])
    path = np.array([-0.4, 0.33, 0.78]) + np.array([0.8, 0.0, 0.0]) * _ramp(t, 1.5, 3.0)[:, None]
    obj, hand = _noisy(t, np.tile(at, (t.size, 1)), 0.001), _noisy(t, path, 0.001, 4)
    assert np.min(np.linalg.norm(path - at, axis=1)) < 0.05
    assert not detect_moved(obj, PARAMS)
    assert not detect_in_hand(obj, [hand], PARAMS)


def test_knock_while_reaching_moves_but_is_not_a_grasp() -> None:
    t = _t()
    at = np.array([0.0, 0.3, 0.75])
    path = np.array([-0.4, 0.32, 0.8]) + np.array([0.8, 0.0, 0.0]) * _ramp(t, 1.5, 2.5)[:, None]
    u = np.clip((t - 2.0) / 0.3, 0.0, 1.0)
    obj = at + np.array([0.06, 0.0, 0.0]) * (1 - (1 - u) ** 2)[:, None]
    assert detect_moved(_noisy(t, obj, 0.001), PARAMS)
    assert not detect_in_hand(_noisy(t, obj, 0.001), [_noisy(t, path, 0.001, 5)], PARAMS)


@pytest.mark.parametrize("sigma", [0.0005, 0.002])
def test_pure_noise_is_not_motion(sigma: float) -> None:
    t = _t(10.0)
    obj = _noisy(t, np.tile([0.1, 0.2, 0.75], (t.size, 1)), sigma)
    hand = _noisy(t, np.tile([0.1, 0.05, 0.9], (t.size, 1)), sigma, 7)
    assert estimate_noise(obj.xyz) == pytest.approx(np.sqrt(3) * sigma, rel=0.15)
    assert not detect_moved(obj, PARAMS)
    assert not detect_in_hand(obj, [hand], PARAMS)


def test_exactly_constant_stream_uses_the_floor() -> None:
    t = _t()
    still = np.tile([0.1, 0.2, 0.75], (t.size, 1))
    assert estimate_noise(still) == 0.0
    assert not detect_moved(PoseStream(t, still), PARAMS)
    for step, moved in ((0.01, False), (0.05, True)):
        shifted = still + np.array([step, 0.0, 0.0]) * (t > 2.0)[:, None]
        assert detect_moved(PoseStream(t, shifted), PARAMS) is moved


def test_gap_from_occlusion_is_not_motion() -> None:
    t = _t(6.0)
    keep = (t < 2.0) | (t > 3.5)
    obj = _noisy(t[keep], np.tile([0.1, 0.2, 0.75], (keep.sum(), 1)), 0.001)
    assert not detect_moved(obj, PARAMS)


def test_one_frame_glitch_is_not_motion() -> None:
    t = _t()
    xyz = np.tile([0.1, 0.2, 0.75], (t.size, 1))
    xyz[200] += [0.05, 0.0, 0.0]
    assert not detect_moved(_noisy(t, xyz, 0.0005), PARAMS)


@pytest.mark.parametrize(
    ("values", "changed"),
    [
        (np.array([False, False, True, True]), True),
        (np.array([True, True, True, True]), False),
        (np.array(["unlit", "unlit", "lit", "lit"]), True),
        (np.array(["off", "off", "off", "off"]), False),
        (np.array(["on", "off", "on", "on"]), True),
    ],
)
def test_state_toggle(values: np.ndarray, changed: bool) -> None:
    assert detect_state_changed(StateStream(np.arange(4.0), values)) is changed


def test_state_only_object_is_present() -> None:
    state = StateStream(np.arange(3.0), np.array([False, True, True]))
    flags = detect_flags(Recording(Path("x"), states={"TV": state}), PARAMS)
    assert flags == {"TV": flags["TV"]} and flags["TV"].state_changed and not flags["TV"].moved


@pytest.mark.parametrize(
    "bad", [{"moved_floor": -0.1}, {"min_speed": float("nan")}, {"min_velocity_correlation": 0.0}]
)
def test_parameters_are_validated(bad: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        DetectionParams(**bad)


def _bowl_and_hand(*, held: bool, knocked: bool = True) -> tuple[PoseStream, PoseStream]:
    """A bowl knocked by a whisk at 4 Hz (peak about 6 mm), 236 Hz, noise-free and float32;
    one hand 20 cm away that holds it (moves with it) or rests beside it (sways on its own)."""
    rate = 236.0
    t = np.arange(0.0, 6.0, 1.0 / rate)
    rng = np.random.default_rng(7)
    on = ((t > 1.0) & (t < 5.0))[:, None] * knocked
    knocks = on * (0.004 * np.sin(2 * np.pi * 4.0 * t)[:, None] * np.array([1.0, 0.6, 0.2]))
    bowl = np.array([0.0, 0.3, 0.8]) + knocks
    sway = 0.003 * np.sin(2 * np.pi * 0.3 * t[:, None] + np.array([0.0, 1.0, 2.0]))
    hand = np.array([-0.12, 0.2, 0.93]) + sway
    if held:
        # The grip moves bowl and hand as one: the knocks move the hand, the sway the bowl.
        hand = hand + knocks
        bowl = bowl + sway
    hand = hand + rng.normal(0.0, 0.0002, hand.shape)
    as_float32 = bowl.astype(np.float32).astype(np.float64)
    return PoseStream(t, as_float32), PoseStream(t, hand)


def test_steadied_bowl_is_in_hand() -> None:
    bowl, hand = _bowl_and_hand(held=True)
    assert detect_in_hand(bowl, [hand], PARAMS)
    assert not detect_moved(bowl, PARAMS)


def test_hand_resting_beside_a_knocked_bowl_is_not_holding_it() -> None:
    bowl, hand = _bowl_and_hand(held=False)
    assert not detect_in_hand(bowl, [hand], PARAMS)


def test_hand_resting_beside_a_still_bowl_is_not_holding_it() -> None:
    bowl, hand = _bowl_and_hand(held=False, knocked=False)
    assert np.ptp(bowl.xyz, axis=0).max() == 0.0
    assert not detect_in_hand(bowl, [hand], PARAMS)


def test_steadied_needs_the_contact_distance() -> None:
    bowl, hand = _bowl_and_hand(held=True)
    assert not detect_in_hand(bowl, [hand], DetectionParams(contact_distance=0.1))


def test_cup_carried_on_a_tray_is_not_in_hand() -> None:
    tray, hand = _carry()
    cup = PoseStream(tray.t, tray.xyz + np.array([0.05, -0.04, 0.05]))
    side = PoseStream(tray.t, tray.xyz + np.array([0.04, 0.0, 0.002]))
    recording = Recording(Path("x"), {"tray": tray, "cup": cup, "spoon": side}, {"hand": hand})
    flags = detect_flags(recording, PARAMS)
    assert flags["tray"].in_hand and flags["tray"].moved
    assert not flags["cup"].in_hand and flags["cup"].moved
    # Side by side, level with the tray: held together, not carried on it.
    assert flags["spoon"].in_hand
