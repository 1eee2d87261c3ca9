"""Timestamps of recorded frames: their rate, and resampling onto a uniform grid.

Trackers stamp each frame with the time it was captured. The stamps jitter by a few
milliseconds and frames get dropped, but dmmgan's windows count frames at one rate, so the
readers of timestamped formats put every sequence onto a uniform grid.

>>> times = np.array([0.0, 0.034, 0.066, 0.1])  # about 30 Hz, with jitter
>>> frames = times[:, None, None] * np.ones((4, 1, 3))  # one joint moving 1 m/s
>>> grid = resample_uniform(times, frames, fps=30.0)
>>> grid.shape, round(float(grid[1, 0, 0]), 4)  # its frame 1 is at 1/30 s
((4, 1, 3), 0.0333)
"""

from __future__ import annotations

import math

import numpy as np


def median_rate(times: np.ndarray) -> float:
    """The frame rate (Hz) of strictly increasing ``times (T,)`` in seconds: one over the median
    interval between frames, rounded to 1 mHz (a 30 Hz camera's 33,333,333 ns gives 30.0).
    Robust to dropped frames and jitter; needs at least two frames."""
    intervals = np.diff(np.asarray(times, dtype=np.float64))
    if len(intervals) == 0:
        raise ValueError("one frame has no frame rate; need at least two timestamps")
    if not (intervals > 0).all():
        frame = int(np.flatnonzero(intervals <= 0)[0]) + 1
        raise ValueError(f"timestamps must increase strictly, but frame {frame} is not after "
                         f"frame {frame - 1}")
    return round(1.0 / float(np.median(intervals)), 3)


def resample_uniform(times: np.ndarray, frames: np.ndarray, fps: float) -> np.ndarray:
    """``frames (T, J, 3)`` at strictly increasing ``times (T,)`` in seconds -> ``(T', J, 3)``
    at ``times[0] + k / fps`` for ``k = 0, 1, ...`` up to ``times[-1]``, by linear
    interpolation in time. Frames already on that grid come back unchanged."""
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number of frames a second, got {fps!r}")
    times = np.asarray(times, dtype=np.float64)
    if len(times) == 1:
        return np.asarray(frames).copy()
    duration = times[-1] - times[0]
    count = int(math.floor(duration * fps + 1e-6)) + 1
    grid = times[0] + np.arange(count) / fps
    after = np.clip(np.searchsorted(times, grid, side="right"), 1, len(times) - 1)
    before = after - 1
    weight = np.clip((grid - times[before]) / (times[after] - times[before]), 0.0, 1.0)
    weight = weight[:, None, None]
    return (1 - weight) * frames[before] + weight * frames[after]
