"""Live prediction from a body tracker: frames at any rate in, a prediction per model frame out.

A tracker (a ZED2 camera's body tracking, say) delivers frames at its own rate, often 30 Hz
and jittery, while the model reads a history at ``predictor.protocol.fps`` (10 FPS for the
``dmmgan`` protocol). :class:`StreamingPredictor` resamples the stream onto the model's frame
grid by linear interpolation between the two received frames around each grid time, keeping
only the last ``T_obs`` grid frames and the last received frame. Whenever a pushed frame
completes a grid frame and ``T_obs`` of them are buffered, it predicts from them.

- **The grid** starts at the first frame of the stream (or of the stretch after a reset); grid
  frame ``k`` is at ``start + k / fps`` seconds. A prediction's ``times`` count from the newest
  grid frame, :attr:`StreamingPredictor.last_frame_time`, which trails the newest received
  frame by less than one model period. A push that completes several grid frames (a tracker
  slower than the model) predicts once, from the newest.
- **Missing joints**: a frame with a few NaN joints (at most half) gets them from the previous
  received frame, moved along with the body (see :mod:`dmmgan.missing`), with one
  :class:`~dmmgan.missing.MissingJointsWarning` per stream.
- **Gaps**: a frame more than ``max_gap_seconds`` after the previous one resets the stream:
  the buffered history is dropped, the grid restarts at that frame and the next prediction
  comes once ``T_obs`` new grid frames are in. Interpolating across a longer gap would invent
  motion the tracker never saw.
- **Refused frames** raise ``ValueError`` and leave the stream as it was, so a caller may catch
  the error and go on: a wrong shape, a timestamp that does not increase, inf values,
  millimetres, more than half of the joints NaN (an all-NaN frame: the tracker lost the body),
  or NaN joints with no earlier frame to fill them from (the first frame after a start or a
  reset).
"""

from __future__ import annotations

import math
import warnings
from collections import deque

import numpy as np

from dmmgan.data import validate_joints
from dmmgan.missing import MissingJointsWarning, fill_missing_joints
from dmmgan.predict import Prediction, Predictor

# Grid times within this many seconds of a frame's timestamp count as reached by it.
_TIME_TOLERANCE = 1e-6


class StreamingPredictor:
    """Feeds a :class:`~dmmgan.predict.Predictor` from a stream of timestamped frames.

    >>> stream = StreamingPredictor(predictor)  # doctest: +SKIP
    >>> for timestamp, frame in tracker:  # frame (J, 3), metres, z up  # doctest: +SKIP
    ...     prediction = stream.push(frame, timestamp)  # a Prediction, or None
    """

    def __init__(self, predictor: Predictor, *, max_gap_seconds: float = 0.5,
                 num_threads: int | None = None) -> None:
        if not max_gap_seconds > 0:
            raise ValueError(f"max_gap_seconds must be positive, got {max_gap_seconds!r}")
        self.predictor = predictor
        if num_threads is not None and (isinstance(num_threads, bool) or not isinstance(num_threads, int)
                                        or num_threads < 1):
            raise ValueError(f"num_threads must be a positive integer or None, got {num_threads!r}")
        # The CPU threads of each prediction; None: the predictor's (one, for one history).
        self.num_threads = num_threads
        self.max_gap_seconds = float(max_gap_seconds)
        self.period = 1.0 / predictor.protocol.fps
        self._history: deque[np.ndarray] = deque(maxlen=predictor.protocol.observed_frames)
        self._last: tuple[float, np.ndarray] | None = None  # the last received frame (J, 3)
        self._start = 0.0  # time of grid frame 0
        self._next = 0  # index of the next grid frame to complete
        self._warned = False

    @property
    def last_frame_time(self) -> float | None:
        """Timestamp of the newest grid frame, which a prediction's ``times`` count from."""
        return self._start + (self._next - 1) * self.period if self._history else None

    def reset(self) -> None:
        """Forget the stream, for example when the tracked person changes."""
        self._history.clear()
        self._last = None

    def push(self, frame: np.ndarray, timestamp: float) -> Prediction | None:
        """Add ``frame (J, 3)`` (global, metres, z up) received at ``timestamp`` seconds.

        Returns a prediction from the last ``T_obs`` grid frames when this frame completes a
        grid frame and enough history is buffered, else ``None``.
        """
        try:
            timestamp = float(timestamp)
        except (TypeError, ValueError):
            raise ValueError(f"timestamp must be a number of seconds, got {timestamp!r}") from None
        frame = self._checked(frame, timestamp)
        if self._last is None or timestamp - self._last[0] > self.max_gap_seconds:
            self._history.clear()
            self._history.append(frame)
            self._start, self._next = timestamp, 1
            self._last = (timestamp, frame)
            return None
        previous_time, previous = self._last
        completed = False
        while (grid_time := self._start + self._next * self.period) <= timestamp + _TIME_TOLERANCE:
            weight = min((grid_time - previous_time) / (timestamp - previous_time), 1.0)
            self._history.append(((1 - weight) * previous + weight * frame).astype(np.float32))
            self._next += 1
            completed = True
        self._last = (timestamp, frame)
        if completed and len(self._history) == self._history.maxlen:
            history = np.stack(self._history)
            if self.num_threads is None:
                return self.predictor(history)
            return self.predictor(history, num_threads=self.num_threads)
        return None

    def _checked(self, frame: np.ndarray, timestamp: float) -> np.ndarray:
        """The frame as float32 ``(J, 3)`` with missing joints filled, or a ``ValueError``."""
        name = f"frame at t={timestamp:g} s"
        skeleton = self.predictor.skeleton
        if not math.isfinite(timestamp):
            raise ValueError(f"{name}: the timestamp must be a finite number of seconds")
        if self._last is not None and timestamp <= self._last[0]:
            raise ValueError(f"{name}: timestamps must increase, but the previous frame was at "
                             f"t={self._last[0]:g} s")
        frame = np.asarray(frame)
        if frame.shape != (skeleton.num_joints, 3):
            raise ValueError(f"{name} has shape {frame.shape}; expected ({skeleton.num_joints}, 3) "
                             f"for skeleton {skeleton.name!r}")
        if np.issubdtype(frame.dtype, np.floating) and np.isnan(frame).any():
            frame = self._filled(frame, timestamp, name)
        # A copy: trackers often write each frame into the same buffer.
        return validate_joints(name, frame[None], skeleton)[0].copy()

    def _filled(self, frame: np.ndarray, timestamp: float, name: str) -> np.ndarray:
        """``frame (J, 3)`` with its NaN joints filled from the previous frame of the stream."""
        missing = np.isnan(frame).any(-1)  # (J,)
        if missing.sum() > len(missing) / 2:
            raise ValueError(f"{name} has {int(missing.sum())} of {len(missing)} joints NaN "
                             "(missing); at most half can be filled from the previous frame")
        if self._last is None or timestamp - self._last[0] > self.max_gap_seconds:
            raise ValueError(f"{name} has NaN (missing) joints {np.flatnonzero(missing).tolist()} "
                             "and no earlier frame to fill them from (it starts the stream, or "
                             "follows a gap that resets it)")
        if not self._warned:
            warnings.warn("the stream has frames with missing (NaN) joints; they are filled from "
                          "the previous frame (see dmmgan.missing); warning once per stream",
                          MissingJointsWarning, stacklevel=4)
            self._warned = True
        return fill_missing_joints(np.stack([self._last[1], frame]), name)[1]
