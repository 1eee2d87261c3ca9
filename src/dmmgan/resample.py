"""Resampling motion in time, by linear interpolation between neighbouring frames, or by a
local polynomial fit that also filters a tracker's jitter (:func:`local_fit`).

One rule for every place that changes a motion's rate: a history handed to the predictor at
another rate (:func:`resample_history`, which ends at the history's last frame), an archive
read at another rate than a protocol's (:func:`resample_sequence`, which starts at its first),
and timestamped frames put onto a uniform grid (:func:`resample_uniform`): trackers stamp
each frame with the time it was captured, the stamps jitter by a few milliseconds and frames
get dropped, but dmmgan's windows count frames at one rate.

>>> times = np.array([0.0, 0.034, 0.066, 0.1])  # about 30 Hz, with jitter
>>> frames = times[:, None, None] * np.ones((4, 1, 3))  # one joint moving 1 m/s
>>> grid = resample_uniform(times, frames, fps=30.0)
>>> grid.shape, round(float(grid[1, 0, 0]), 4)  # its frame 1 is at 1/30 s
((4, 1, 3), 0.0333)
"""

from __future__ import annotations

import math
import numbers

import numpy as np


def resample_history(history: np.ndarray, fps: float, target_fps: float, frames: int) -> np.ndarray:
    """The last ``frames`` frames at ``target_fps`` of ``history (B, T, J, 3)`` at ``fps``, by
    linear interpolation in time, the last one at the history's last frame -> ``(B, frames, J, 3)``.
    A history shorter than ``(frames - 1) / target_fps`` seconds is a ``ValueError``."""
    position = _history_grid(history.shape[1], fps, target_fps, frames) * fps  # in input frames
    before = np.clip(np.floor(position + 1e-9).astype(int), 0, history.shape[1] - 1)
    after = np.minimum(before + 1, history.shape[1] - 1)
    weight = np.clip(position - before, 0.0, 1.0)[None, :, None, None]
    return (1 - weight) * history[:, before] + weight * history[:, after]


def _history_grid(count: int, fps: float, target_fps: float, frames: int) -> np.ndarray:
    """The times (seconds from the first of ``count`` frames at ``fps``) of the last ``frames``
    frames at ``target_fps``, the last one at the last frame; a ``ValueError`` when the
    ``count`` frames cover less than ``(frames - 1) / target_fps`` seconds."""
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number of frames a second, got {fps!r}")
    duration = (count - 1) / fps
    needed = (frames - 1) / target_fps
    if duration + 1e-9 < needed:
        raise ValueError(f"history covers {duration:g} s at {fps:g} FPS; the model needs "
                         f"{needed:g} s ({frames} frames at {target_fps:g} FPS)")
    return duration - needed + np.arange(frames) / target_fps


# The polynomial degree of the smoothing's local fit: a quadratic keeps a body's acceleration
# over the window, where a line fitted over 0.4 s cost clean motion capture 0.004 m of ADE
# (docs/RESULTS.md, "Session 42").
SMOOTHING_DEGREE = 2


def check_smoothing(smoothing: float | None) -> float | None:
    """``smoothing`` (seconds) as a float, or ``None``; a ``ValueError`` unless it is positive."""
    if smoothing is None:
        return None
    if not _positive_seconds(smoothing):
        raise ValueError(f"smoothing must be a positive number of seconds or None, got {smoothing!r}")
    return float(smoothing)


def _positive_seconds(value: object) -> bool:
    """Whether ``value`` is a finite positive real number (not a bool)."""
    return (isinstance(value, numbers.Real) and not isinstance(value, bool)
            and math.isfinite(value) and value > 0)


def local_fit(times: np.ndarray, frames: np.ndarray, at: np.ndarray, *, width: float,
              degree: int = SMOOTHING_DEGREE) -> np.ndarray:
    """``frames (T, ...)`` at ``times (T,)`` seconds -> ``(len(at), ...)``: the value at each
    time of ``at`` of the least-squares polynomial of ``degree`` in time fitted to the frames
    within ``width / 2`` seconds of it (a Savitzky-Golay filter for any timestamps).

    A window with fewer than ``degree + 1`` frames takes the ``degree + 1`` nearest instead
    (all of them, and a lower degree, when there are fewer in all), so sparse or dropped
    frames never leave a time without a value. Near the end of the frames the window is
    one-sided: the newest frame is smoothed without waiting for later ones. It is a linear map
    of the frames whose weights sum to 1 for each output, and motion that is a polynomial of at
    most ``degree`` in time comes back unchanged, so it only takes off what moves faster (of
    Gaussian jitter at 50 Hz, ``width = 0.4`` and ``degree = 2`` leave 0.33 of its standard
    deviation in the middle of the frames and 0.76 at the newest one).

    >>> times = np.arange(11) / 50.0
    >>> walk = 1.2 * times[:, None]  # 1.2 m/s
    >>> bool(np.allclose(local_fit(times, walk, times[[0, 5, 10]], width=0.2), walk[[0, 5, 10]]))
    True
    """
    if not _positive_seconds(width):
        raise ValueError(f"the smoothing width must be a positive number of seconds, got {width!r}")
    if isinstance(degree, bool) or not isinstance(degree, int) or degree < 0:
        raise ValueError(f"the smoothing degree must be a non-negative integer, got {degree!r}")
    times = np.asarray(times, dtype=np.float64)
    if len(times) == 0:
        raise ValueError("a local fit needs at least one frame")
    at = np.asarray(at, dtype=np.float64)
    weights = np.zeros((len(at), len(times)))
    for row, centre in enumerate(at):
        distance = np.abs(times - centre)
        inside = np.flatnonzero(distance <= width / 2 + 1e-9)
        if len(inside) <= degree:
            inside = np.sort(np.argsort(distance, kind="stable")[:degree + 1])
        # Row 0 of the pseudo-inverse of the window's Vandermonde matrix in (t - centre): the
        # fitted polynomial's value at the centre, as weights on the window's frames.
        vandermonde = np.vander(times[inside] - centre, min(degree, len(inside) - 1) + 1,
                                increasing=True)
        weights[row, inside] = np.linalg.pinv(vandermonde)[0]
    return np.tensordot(weights, np.asarray(frames, dtype=np.float64), axes=1)


def smooth_history(history: np.ndarray, fps: float, target_fps: float, frames: int, *,
                   width: float, degree: int = SMOOTHING_DEGREE) -> np.ndarray:
    """:func:`resample_history` by :func:`local_fit` instead of linear interpolation: the last
    ``frames`` frames at ``target_fps`` of ``history (B, T, J, 3)`` at ``fps``, the last one at
    the history's last frame, each the local fit of ``degree`` over ``width`` seconds ->
    ``(B, frames, J, 3)``. A history shorter than ``(frames - 1) / target_fps`` seconds is a
    ``ValueError``."""
    at = _history_grid(history.shape[1], fps, target_fps, frames)
    times = np.arange(history.shape[1]) / fps
    fitted = local_fit(times, np.moveaxis(history, 1, 0), at, width=width, degree=degree)
    return np.moveaxis(fitted, 0, 1)


def resample_sequence(joints: np.ndarray, fps: float, target_fps: float) -> np.ndarray:
    """``joints (T, J, 3)`` at ``fps`` -> ``(T', J, 3)`` at ``target_fps``: the frames at times
    ``0, 1 / target_fps, ...`` up to the last frame's, by linear interpolation (the same array
    when the rates are equal).

    >>> resample_sequence(np.arange(5.0)[:, None, None] * np.ones(3), 4.0, 2.0)[:, 0, 0]
    array([0., 2., 4.])
    """
    if not (math.isfinite(target_fps) and target_fps > 0):
        raise ValueError(f"target_fps must be a positive number of frames a second, got {target_fps!r}")
    if math.isclose(fps, target_fps) or len(joints) < 2:
        return joints
    times = np.arange(len(joints)) / fps
    return resample_uniform(times, joints, target_fps).astype(joints.dtype, copy=False)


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
