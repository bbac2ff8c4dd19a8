"""A synthetic VR study like the thesis's, written as ROS bags with ground truth.

Ten participants perform five actions in three table setups (thesis Sec. 4.3,
Fig. 4.2): 150 recordings of eleven objects and two hands at 90 Hz, plus the
state topics ``/TV/state`` (``std_msgs/Bool``) and ``/candle/state``
(``std_msgs/String``) that the thesis could not observe. Motions are
reach-grasp-carry-place sequences with minimum-jerk profiles, and the
behaviours of thesis Fig. 4.6 are reproduced with similar rates: the board
is used in about 12/30 *cut the apple*, the glass handled in about 21/30
*refill the glass*, the jar put aside in *light the candle* mostly in setup
3 (where it hides the lighter), the pen grabbed by mistake in *cut the
apple* in setup 2 (pen next to the knife), objects knocked while reaching;
switching the TV on fails in 2/30 episodes (an empty remote battery),
lighting the candle in 2/30 (a lighter that does not catch).

The sensor model is that of a motion-capture rig: the hand's rigid body sits
10-25 cm from a grasped object's origin, streams have their own phase and
Gaussian noise (a resting object of a game engine is exactly constant),
occlusion drops frames, and a marker glitch occasionally throws one frame.

In a study the behaviours are dealt out as quotas (rate x eligible episodes,
rounded: exactly 12 of 30 *cut* episodes use the board, 3 of the 10 in setup 2
grab the pen, ...), so every seed shows the rates of Fig. 4.6; which
participant and setup gets them is random.

Everything random comes from one ``np.random.default_rng(seed)``.
"""

from __future__ import annotations

import csv
import logging
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from semkg._atomic import atomic_write
from semkg.episodes import EPISODE_COLUMNS
from semkg.errors import IngestError, ParameterError
from semkg.ingest.config import THESIS_ACTIONS
from semkg.ingest.streams import PoseStream, StateStream
from semkg.ingest.writers import BagFormat, bag_path, write_recording
from semkg.simulate.motion import BEHAVIOURS, Behaviour, EpisodeBuilder

__all__ = [
    "ACTIONS",
    "EPISODE_COLUMNS",
    "HANDS",
    "MANIFEST_COLUMNS",
    "OBJECTS",
    "SCENES",
    "SimulatedEpisode",
    "SimulationParams",
    "episode_name",
    "simulate_episode",
    "simulate_study",
]

logger = logging.getLogger(__name__)

OBJECTS = (
    "knife", "apple", "board", "lighter", "candle", "glass",
    "jar", "remote", "TV", "pen", "paper",
)  # fmt: skip
ACTIONS = THESIS_ACTIONS
HANDS = ("hand_left", "hand_right")
SCENES = (1, 2, 3)
MANIFEST_COLUMNS = ("path", "action", "participant", "scene")

Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class SimulationParams:
    """Sensor model and behaviour rates of the simulated study.

    The behaviour rates are :data:`semkg.simulate.motion.BEHAVIOURS`.

    Parameters
    ----------
    rate
        Pose rate of objects and hands in Hz (90, as the HTC Vive setup).
    state_rate
        Rate of the state topics in Hz (10).
    noise_range
        Range of the per-stream Gaussian position noise in metres
        ((0.0003, 0.0015)).
    exact_fraction
        Share of object streams that are exactly noise-free, as a game
        engine publishes them (0.3).
    gap_probability
        Chance that a stream loses frames to occlusion (0.35), in 1-3 gaps
        of 0.1-0.6 s.
    glitch_probability
        Chance that a stream has a one-frame marker glitch of 3-6 cm (0.1).
    """

    rate: float = 90.0
    state_rate: float = 10.0
    noise_range: tuple[float, float] = (0.0003, 0.0015)
    exact_fraction: float = 0.3
    gap_probability: float = 0.35
    glitch_probability: float = 0.1


@dataclass(frozen=True)
class SimulatedEpisode:
    """One simulated recording: observed streams and the true flags."""

    poses: dict[str, PoseStream]
    states: dict[str, StateStream]
    truth: dict[str, tuple[bool, bool, bool]]


def episode_name(participant: int, scene: int, action: str) -> str:
    """File stem of a recording: ``p01_s2_cut_the_apple``."""
    return f"p{participant:02d}_s{scene}_{action.replace(' ', '_')}"


def _observe(
    t: NDArray[np.float64],
    xyz: NDArray[np.float64],
    rng: np.random.Generator,
    params: SimulationParams,
    *,
    exact: bool,
) -> PoseStream:
    """Sample a true trajectory the way a tracker would see it."""
    step = 1.0 / params.rate
    phase = rng.uniform(0.0, step)
    times = t[:-1] + phase
    seen = np.column_stack([np.interp(times, t, xyz[:, k]) for k in range(3)])
    if not exact:
        seen += rng.normal(0.0, rng.uniform(*params.noise_range), seen.shape)
        if rng.random() < params.glitch_probability:
            at = rng.integers(0, times.size)
            seen[at] += rng.normal(0.0, 1.0, 3) / np.sqrt(3) * rng.uniform(0.03, 0.06)
    keep = np.ones(times.size, dtype=bool)
    if rng.random() < params.gap_probability:
        for _ in range(rng.integers(1, 4)):
            start = rng.uniform(times[0], times[-1])
            keep &= ~((times >= start) & (times < start + rng.uniform(0.1, 0.6)))
    keep[[0, -1]] = True
    return PoseStream(times[keep], seen[keep])


def simulate_episode(
    action: str,
    scene: int,
    rng: np.random.Generator,
    params: SimulationParams | None = None,
    *,
    behaviours: Collection[Behaviour] | None = None,
    start_time: float = 0.0,
) -> SimulatedEpisode:
    """Simulate one recording of *action* in setup *scene*.

    *behaviours* (default: each drawn at its rate in
    :data:`~semkg.simulate.motion.BEHAVIOURS`) says what this participant does.

    Raises
    ------
    ParameterError
        For an unknown action or scene.
    """
    params = params or SimulationParams()
    if action not in ACTIONS:
        raise ParameterError(f"unknown action {action!r}; known: {', '.join(ACTIONS)}")
    if scene not in SCENES:
        raise ParameterError(f"unknown scene {scene!r}; known: 1, 2, 3")
    if behaviours is None:
        behaviours = {
            b
            for b, rate, only in BEHAVIOURS[action]
            if only in (None, scene) and rng.random() < rate
        }
    builder = EpisodeBuilder(scene, rng, rate=params.rate)
    switch_time = builder.perform(action, behaviours)
    t, hands, objects = builder.trajectories()
    t = t + start_time
    poses: dict[str, PoseStream] = {}
    for name, xyz in hands.items():
        poses[name] = _observe(t, xyz, rng, params, exact=False)
    for name, xyz in objects.items():
        poses[name] = _observe(t, xyz, rng, params, exact=rng.random() < params.exact_fraction)
    state_t = np.arange(t[0], t[-1], 1.0 / params.state_rate)
    on = (
        (state_t >= start_time + switch_time)
        if switch_time is not None
        else np.zeros(state_t.size, bool)
    )
    states = {
        "TV": StateStream(state_t, on if action == "turn on the TV" else np.zeros_like(on)),
        "candle": StateStream(
            state_t,
            np.where(on if action == "light the candle" else np.zeros_like(on), "lit", "unlit"),
        ),
    }
    truth = {name: builder.truth(name) for name in OBJECTS}
    if switch_time is not None:
        switched = "TV" if action == "turn on the TV" else "candle"
        in_hand, moved, _ = truth[switched]
        truth[switched] = (in_hand, moved, True)
    return SimulatedEpisode(poses, states, truth)


def _deal(
    jobs: Sequence[tuple[int, int, str]], rng: np.random.Generator
) -> dict[tuple[int, int, str], set[Behaviour]]:
    """Deal the behaviours out as quotas: rate x eligible episodes, rounded."""
    plan: dict[tuple[int, int, str], set[Behaviour]] = {job: set() for job in jobs}
    for action, table in BEHAVIOURS.items():
        for behaviour, rate, only in table:
            eligible = [
                job for job in jobs
                if job[2] == action and only in (None, job[1])
                # Knocking a jar that was put aside first is not the same mishap.
                and not (behaviour is Behaviour.JAR_BUMP and Behaviour.JAR_ASIDE in plan[job])
            ]  # fmt: skip
            quota = round(rate * len(eligible))
            for index in rng.choice(len(eligible), size=quota, replace=False):
                plan[eligible[index]].add(behaviour)
    return plan


def _write_csv(path: Path, header: Sequence[str], rows: Sequence[Sequence[object]]) -> None:
    with atomic_write(path) as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(header)
        writer.writerows(rows)


def simulate_study(
    out_dir: str | Path,
    *,
    fmt: BagFormat | str = BagFormat.ROS1,
    seed: int = 0,
    participants: int | Sequence[int] = 10,
    actions: Sequence[str] = ACTIONS,
    scenes: Sequence[int] = SCENES,
    params: SimulationParams | None = None,
    progress: Progress | None = None,
) -> Path:
    """Write a simulated study: bags, ``manifest.csv`` and ``ground_truth.csv``.

    Parameters
    ----------
    out_dir
        Folder to write into (created; recordings already there are refused
        by the bag writers rather than overwritten).
    fmt
        ``ros1`` (``.bag`` files), ``ros2`` (sqlite3 bag folders) or ``mcap``
        (mcap bag folders).
    seed
        Seed of the one random generator.
    participants
        Number of participants (numbered from 1) or the participant numbers.
    actions, scenes
        Subsets of :data:`ACTIONS` and :data:`SCENES` (for small tests).
    progress
        Called as ``progress(done, total)`` after each recording.

    Returns
    -------
    Path
        The manifest (``path,action,participant,scene``, paths relative to it).

    Raises
    ------
    IngestError
        If a recording of the study exists in *out_dir* already.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     simulate_study(folder, participants=[1], actions=["turn on the TV"], scenes=[1]).name
    'manifest.csv'
    """
    fmt = BagFormat(fmt)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    people = (
        list(range(1, participants + 1)) if isinstance(participants, int) else list(participants)
    )
    rng = np.random.default_rng(seed)
    jobs = [(p, s, a) for p in people for s in scenes for a in actions]
    plan = _deal(jobs, rng)
    for participant, scene, action in jobs:
        # Checked before anything is written, so a refusal leaves no half study.
        taken = bag_path(out / episode_name(participant, scene, action), fmt)
        if taken.exists():
            raise IngestError(f"{taken}: exists already; simulate into a new or empty folder")
    manifest_rows: list[tuple[object, ...]] = []
    truth_rows: list[tuple[object, ...]] = []
    for done, (participant, scene, action) in enumerate(jobs, start=1):
        name = episode_name(participant, scene, action)
        episode = simulate_episode(
            action, scene, rng, params, behaviours=plan[(participant, scene, action)],
            start_time=1.7e9 + 60.0 * done,
        )  # fmt: skip
        path = bag_path(out / name, fmt)
        write_recording(path, episode.poses, episode.states, fmt=fmt)
        manifest_rows.append((path.name, action, f"p{participant:02d}", f"s{scene}"))
        for obj in OBJECTS:
            in_hand, moved, changed = episode.truth[obj]
            truth_rows.append(
                (
                    name,
                    action,
                    obj,
                    int(in_hand),
                    int(moved),
                    int(changed),
                    f"p{participant:02d}",
                    f"s{scene}",
                )
            )
        if progress is not None:
            progress(done, len(jobs))
    _write_csv(out / "ground_truth.csv", EPISODE_COLUMNS, truth_rows)
    manifest = out / "manifest.csv"
    _write_csv(manifest, MANIFEST_COLUMNS, manifest_rows)
    logger.info("simulated %d recordings in %s", len(jobs), out)
    return manifest
