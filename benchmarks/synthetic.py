"""The synthetic knowledge bases every benchmark measures on."""

from __future__ import annotations

import numpy as np

from semkg.episodes import CountTable


def synthetic_counts(actions: int, objects: int, *, seed: int = 0) -> CountTable:
    """A random count table shaped like real studies: 20-40 episodes per pair;
    each action needs a few objects (rate 0.97), may use some (0.5) and
    ignores most (0.02)."""
    rng = np.random.default_rng(seed)
    shape = (actions, objects)
    n = rng.integers(20, 40, size=shape)
    rate = rng.choice([0.02, 0.5, 0.97], p=[0.9, 0.05, 0.05], size=shape)
    involved = rng.binomial(n, rate)
    return CountTable(
        actions=tuple(f"action {i}" for i in range(actions)),
        objects=tuple(f"object {j}" for j in range(objects)),
        episodes=n,
        in_hand=rng.binomial(involved, 0.9),
        moved=involved,
        state_changed=rng.binomial(involved, 0.1),
        involved=involved,
    )
