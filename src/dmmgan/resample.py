"""Resampling motion in time, by linear interpolation between neighbouring frames.

One rule for every place that changes a motion's rate: a history handed to the predictor at
another rate (:func:`resample_history`, which ends at the history's last frame) and an archive
read at another rate than a protocol's (:func:`resample_sequence`, which starts at its first).
"""

from __future__ import annotations

import math

import numpy as np


def resample_history(history: np.ndarray, fps: float, target_fps: float, frames: int) -> np.ndarray:
    """The last ``frames`` frames at ``target_fps`` of ``history (B, T, J, 3)`` at ``fps``, by
    linear interpolation in time, the last one at the history's last frame -> ``(B, frames, J, 3)``.
    A history shorter than ``(frames - 1) / target_fps`` seconds is a ``ValueError``."""
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number of frames a second, got {fps!r}")
    duration = (history.shape[1] - 1) / fps
    needed = (frames - 1) / target_fps
    if duration + 1e-9 < needed:
        raise ValueError(f"history covers {duration:g} s at {fps:g} FPS; the model needs "
                         f"{needed:g} s ({frames} frames at {target_fps:g} FPS)")
    position = (duration - needed + np.arange(frames) / target_fps) * fps  # in input frames
    before = np.clip(np.floor(position + 1e-9).astype(int), 0, history.shape[1] - 1)
    after = np.minimum(before + 1, history.shape[1] - 1)
    weight = np.clip(position - before, 0.0, 1.0)[None, :, None, None]
    return (1 - weight) * history[:, before] + weight * history[:, after]


def resample_sequence(joints: np.ndarray, fps: float, target_fps: float) -> np.ndarray:
    """``joints (T, J, 3)`` at ``fps`` -> ``(T', J, 3)`` at ``target_fps``: the frames at times
    ``0, 1 / target_fps, ...`` up to the last frame's, by linear interpolation (the same array
    when the rates are equal).

    >>> resample_sequence(np.arange(5.0)[:, None, None] * np.ones(3), 4.0, 2.0)[:, 0, 0]
    array([0., 2., 4.])
    """
    if not (math.isfinite(target_fps) and target_fps > 0):
        raise ValueError(f"target_fps must be a positive number of frames a second, got {target_fps!r}")
    if math.isclose(fps, target_fps) or len(joints) == 0:
        return joints
    frames = math.floor((len(joints) - 1) / fps * target_fps + 1e-9) + 1
    if len(joints) == 1:
        return joints
    # The last `frames` frames of the sequence at the new rate start within a frame of time 0;
    # take them from the start instead by reversing time twice.
    reversed_in_time = joints[None, ::-1]
    return resample_history(reversed_in_time, fps, target_fps, frames)[0, ::-1].astype(joints.dtype)
