"""The streams of one recording, as numpy arrays: what readers give detection."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = ["PoseStream", "Recording", "StateStream"]


@dataclass(frozen=True)
class PoseStream:
    """Positions of one object or hand over time.

    Attributes
    ----------
    t
        Times in seconds, shape ``(n,)``, non-decreasing.
    xyz
        Positions in metres, shape ``(n, 3)``. Frames lost to occlusion are
        simply absent (a gap in ``t``), never filled in.
    """

    t: NDArray[np.float64]
    xyz: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.t.shape[0])


@dataclass(frozen=True)
class StateStream:
    """Values of one object's state topic over time (``bool`` or ``str``)."""

    t: NDArray[np.float64]
    values: NDArray[np.generic]

    def __len__(self) -> int:
        return int(self.t.shape[0])


@dataclass(frozen=True)
class Recording:
    """Everything detection needs from one recording.

    Attributes
    ----------
    path
        The file or bag folder it was read from.
    objects
        Pose stream per object name.
    hands
        Pose stream per hand name.
    states
        State stream per object name (an object may have a state and no pose).
    messages
        Number of messages (or CSV rows) read.
    names
        Every pose or state stream name found, whatever its role (hands and
        objects, and the streams the configuration leaves out).
    topics
        Every topic of the bag (empty for a CSV pose table).
    frames
        Every TF child frame (or CSV frame) found.
    warnings
        What the reader had to repair, one line each (zero stamps, positions
        treated as gaps).
    """

    path: Path
    objects: Mapping[str, PoseStream] = field(default_factory=dict)
    hands: Mapping[str, PoseStream] = field(default_factory=dict)
    states: Mapping[str, StateStream] = field(default_factory=dict)
    messages: int = 0
    names: tuple[str, ...] = ()
    topics: tuple[str, ...] = ()
    frames: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()

    @property
    def object_names(self) -> list[str]:
        """Objects with a pose or a state stream, sorted."""
        return sorted(set(self.objects) | set(self.states))
