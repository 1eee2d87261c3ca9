"""Missing joints: filling a few NaN joint positions from the neighbouring frames.

Body trackers lose single joints now and then (an occluded hand, a foot out of view) and
report them as NaN. Rather than refuse such a history, dmmgan fills it under one rule:

- a joint missing between two frames where it was seen is interpolated linearly in time;
- a joint missing at the start or at the end takes its position at the nearest frame where it
  was seen, moved along with the body: shifted by the mean displacement, between that frame and
  this one, of the joints seen in both.

A joint counts as missing where any of its coordinates is NaN. Histories that cannot be filled
this way are refused with a ``ValueError``: more than half of a frame's joints missing, or a
joint missing in every frame.

>>> frames = np.zeros((3, 4, 3))
>>> frames[:, :, 0] = [[0.0], [1.0], [2.0]]  # the body moves 1 m along x per frame
>>> frames[1, 2] = frames[2, 3] = np.nan
>>> filled = fill_missing_joints(frames)
>>> float(filled[1, 2, 0]), float(filled[2, 3, 0])  # interpolated; shifted with the body
(1.0, 2.0)
"""

from __future__ import annotations

import numpy as np


class MissingJointsWarning(UserWarning):
    """Some missing (NaN) joint positions were filled from the neighbouring frames."""


def fill_missing_joints(frames: np.ndarray, name: str = "history") -> np.ndarray:
    """``frames (T, J, 3)`` -> a copy with every missing joint filled, ``(T, J, 3)``.

    Frames without NaN (or of a non-float dtype) come back as they are. ``name`` starts the
    message of the ``ValueError`` raised when the frames cannot be filled.
    """
    frames = np.asarray(frames)
    if not np.issubdtype(frames.dtype, np.floating) or not np.isnan(frames).any():
        return frames
    missing = np.isnan(frames).any(-1)  # (T, J)
    num_frames, num_joints = missing.shape
    crowded = np.flatnonzero(missing.sum(1) > num_joints / 2)
    if len(crowded):
        frame = int(crowded[0])
        raise ValueError(f"{name}: frame {frame} has {int(missing[frame].sum())} of {num_joints} "
                         "joints NaN (missing); at most half of a frame's joints can be filled "
                         "from the neighbouring frames")
    never = np.flatnonzero(missing.all(0))
    if len(never):
        raise ValueError(f"{name}: joint {int(never[0])} is NaN (missing) in all {num_frames} "
                         "frames, so it cannot be filled from the neighbouring frames")
    seen = ~missing
    filled = frames.copy()
    for joint in np.flatnonzero(missing.any(0)):
        known = np.flatnonzero(seen[:, joint])
        for frame in np.flatnonzero(missing[:, joint]):
            before, after = known[known < frame], known[known > frame]
            if len(before) and len(after):
                a, b = before[-1], after[0]
                weight = (frame - a) / (b - a)
                filled[frame, joint] = (1 - weight) * frames[a, joint] + weight * frames[b, joint]
                continue
            source = before[-1] if len(before) else after[0]
            both = seen[frame] & seen[source]
            shift = (frames[frame, both] - frames[source, both]).mean(0) if both.any() else 0.0
            filled[frame, joint] = frames[source, joint] + shift
    return filled
