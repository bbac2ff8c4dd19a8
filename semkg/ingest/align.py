"""Put streams of different rates, phases and gaps on one time grid.

Motion-capture and game-engine publishers run at their own rates and phases,
and occluded markers drop frames; co-motion needs the hand and the object at
the same instants. Streams are linearly interpolated onto a uniform grid, and
grid points that fall in a gap longer than ``max_gap`` are marked invalid
rather than bridged (a gap is missing data, not motion).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from semkg.ingest.streams import PoseStream

__all__ = ["common_grid", "resample", "window_valid"]

_MIN_STEP = 1e-3
_MAX_STEP = 0.1


def common_grid(*streams: PoseStream) -> NDArray[np.float64]:
    """A uniform time grid over the overlap of *streams*.

    The step is the median sampling interval of the first stream (clipped to
    1 ms .. 100 ms so a pathological stream cannot explode the grid).
    Returns an empty array when the streams do not overlap.
    """
    if any(len(s) < 2 for s in streams):
        return np.empty(0)
    start = max(float(s.t[0]) for s in streams)
    stop = min(float(s.t[-1]) for s in streams)
    step = float(np.clip(np.median(np.diff(streams[0].t)), _MIN_STEP, _MAX_STEP))
    if stop <= start:
        return np.empty(0)
    return start + step * np.arange(int((stop - start) / step) + 1, dtype=np.float64)


def resample(
    stream: PoseStream, grid: NDArray[np.float64], *, max_gap: float
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Interpolate *stream* at the times *grid*.

    Returns
    -------
    xyz, valid
        Positions ``(m, 3)`` and a mask that is ``False`` where the grid time
        lies outside the stream or between two samples more than *max_gap*
        seconds apart.
    """
    t = stream.t
    xyz = np.column_stack([np.interp(grid, t, stream.xyz[:, k]) for k in range(3)])
    right = np.clip(np.searchsorted(t, grid, side="left"), 0, len(t) - 1)
    left = np.clip(right - 1, 0, len(t) - 1)
    exact = t[right] == grid
    inside = (grid >= t[0]) & (grid <= t[-1])
    valid = inside & (exact | (t[right] - t[left] <= max_gap))
    return xyz, valid


def window_valid(valid: NDArray[np.bool_], half: int) -> NDArray[np.bool_]:
    """``True`` where every sample within *half* steps either side is valid.

    Border samples (without a full window) are ``False``.
    """
    n = valid.shape[0]
    out = np.zeros(n, dtype=bool)
    if n <= 2 * half:
        return out
    bad = np.concatenate(([0], np.cumsum(~valid)))
    width = 2 * half + 1
    out[half : n - half] = (bad[width:] - bad[: n - width + 1]) == 0
    return out
