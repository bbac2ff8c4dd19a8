"""Simulated demonstration studies written as ROS bags (see :mod:`semkg.simulate.study`)."""

from semkg.simulate.hard import HARD_CASES, simulate_hard_cases
from semkg.simulate.motion import BEHAVIOURS, Behaviour
from semkg.simulate.study import (
    ACTIONS,
    EPISODE_COLUMNS,
    HANDS,
    MANIFEST_COLUMNS,
    OBJECTS,
    SCENES,
    SimulatedEpisode,
    SimulationParams,
    episode_name,
    simulate_episode,
    simulate_study,
)

__all__ = [
    "ACTIONS",
    "BEHAVIOURS",
    "EPISODE_COLUMNS",
    "HANDS",
    "HARD_CASES",
    "MANIFEST_COLUMNS",
    "OBJECTS",
    "SCENES",
    "Behaviour",
    "SimulatedEpisode",
    "SimulationParams",
    "episode_name",
    "simulate_episode",
    "simulate_hard_cases",
    "simulate_study",
]
