"""Live prediction from a body tracker: frames at any rate in, a prediction per model frame out.

A tracker (a ZED2 camera's body tracking, say) delivers frames at its own rate, often 30 Hz
and jittery, while the model reads a history at ``predictor.protocol.fps`` (10 FPS for the
``dmmgan`` protocol). :class:`StreamingPredictor` resamples the stream onto the model's frame
grid by linear interpolation between the two received frames around each grid time, keeping
only the last ``T_obs`` grid frames and the last received frame. Whenever a pushed frame
completes a grid frame and ``T_obs`` of them are buffered, it predicts from them.

The resampling is :class:`FrameResampler` (one person's frames, no model) and the timestamps
are read by :class:`StreamClock`; :class:`dmmgan.tracks.MultiPersonPredictor` shares both,
one resampler per person.

- **Timestamps** are numbers in ``timestamp_unit``: ``"s"`` (the default), ``"ms"``, ``"us"``
  or ``"ns"`` (a ZED camera gives nanoseconds since the Unix epoch). They are turned into
  seconds since the stream's first frame, an integer timestamp minus the first one exactly
  before dividing, so nanosecond epoch clocks (about 1.7e18) keep their precision.
  :attr:`~StreamingPredictor.last_frame_time` is in seconds on the caller's clock.
- **Implausible timestamps are refused**: when the first three intervals of a stream are all
  longer than ``max_gap_seconds`` (every frame would reset the stream, and nothing would ever
  be predicted) or all shorter than 0.1 ms (a tracker above 10 kHz), the fourth frame is a
  ``ValueError`` that names the unit the timestamps look like, for example
  ``timestamp_unit="ns"`` for a ZED clock given as seconds.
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
- **Smoothing** (``smoothing=`` seconds, off by default): each grid frame of a prediction's
  history is instead the local quadratic fit of the received frames within ``smoothing / 2``
  of its time (:func:`dmmgan.resample.local_fit`), which filters a tracker's jitter; the
  newest grid frame's window is one-sided. The received frames those windows reach are kept.
- **Refused frames** raise ``ValueError`` and leave the stream as it was, so a caller may catch
  the error and go on: a wrong shape, a timestamp that does not increase, inf values,
  millimetres, more than half of the joints NaN (an all-NaN frame: the tracker lost the body),
  or NaN joints with no earlier frame to fill them from (the first frame after a start or a
  reset).
"""

from __future__ import annotations

import math
import numbers
import warnings
from collections import deque

import numpy as np

from dmmgan.data import validate_joints
from dmmgan.missing import MissingJointsWarning, fill_missing_joints
from dmmgan.predict import Prediction, Predictor, checked_threads
from dmmgan.resample import SMOOTHING_DEGREE, check_smoothing, local_fit
from dmmgan.skeleton import Skeleton

# Grid times within this many seconds of a frame's timestamp count as reached by it.
_TIME_TOLERANCE = 1e-6
# Seconds per unit of the timestamps a stream may be given in.
TIMESTAMP_UNITS = {"s": 1, "ms": 1_000, "us": 1_000_000, "ns": 1_000_000_000}
# The first intervals of a stream that are checked for a plausible spacing, and the shortest
# plausible interval (a 10 kHz tracker).
_CHECKED_INTERVALS = 3
_MIN_INTERVAL_SECONDS = 1e-4
_TYPICAL_INTERVAL_SECONDS = 1 / 30
# Frames up to this far apart might come from a slow tracker rather than from another unit.
_SLOWEST_TRACKER_SECONDS = 10.0


class StreamClock:
    """Timestamps in ``unit`` -> seconds since the first timestamp of the stream.

    The first timestamp is kept as given (a Python ``int`` for integer timestamps) and
    subtracted before dividing by the unit, so that integer nanoseconds since the epoch turn
    into seconds without the float64 rounding of ``1.7e18 / 1e9``. The first
    ``_CHECKED_INTERVALS`` intervals are checked for a plausible spacing (see the module).
    """

    def __init__(self, *, unit: str = "s", max_gap_seconds: float) -> None:
        if unit not in TIMESTAMP_UNITS:
            raise ValueError(f"timestamp_unit must be one of {', '.join(map(repr, TIMESTAMP_UNITS))}, "
                             f"got {unit!r}")
        self.unit = unit
        self.max_gap_seconds = max_gap_seconds
        self.reset()

    def reset(self) -> None:
        """Forget the first timestamp and the checked intervals."""
        self._origin: int | float | None = None
        self._previous: float | None = None
        self._intervals: list[float] | None = []  # None once the spacing was found plausible

    def seconds(self, timestamp: object) -> float:
        """``timestamp`` in this clock's unit -> seconds since the stream's first timestamp,
        or a ``ValueError`` for a timestamp that is not a finite real number."""
        if isinstance(timestamp, (bool, np.bool_)) or not isinstance(timestamp, numbers.Real):
            raise ValueError(f"timestamp must be a number of {self._unit_name}, got {timestamp!r}")
        raw = int(timestamp) if isinstance(timestamp, numbers.Integral) else float(timestamp)
        if not math.isfinite(raw):
            raise ValueError(f"the timestamp must be a finite number of {self._unit_name}, "
                             f"got {raw!r}")
        if self._origin is None:
            self._origin = raw
        return (raw - self._origin) / TIMESTAMP_UNITS[self.unit]

    def to_caller(self, seconds: float) -> float:
        """Seconds since the first timestamp -> seconds on the caller's clock."""
        return self._origin / TIMESTAMP_UNITS[self.unit] + seconds

    def check(self, seconds: float) -> None:
        """Refuse the timestamp ``seconds`` (from :meth:`seconds`) when it ends the first
        intervals of the stream and they are all implausibly long or short; no state changes."""
        if self._intervals is None or self._previous is None:
            return
        intervals = [*self._intervals, seconds - self._previous]
        if len(intervals) < _CHECKED_INTERVALS:
            return
        if all(interval > self.max_gap_seconds for interval in intervals):
            problem = (f"are all more than max_gap_seconds={self.max_gap_seconds:g} s apart, so "
                       "every frame would restart the stream and nothing would be predicted")
        elif all(interval < _MIN_INTERVAL_SECONDS for interval in intervals):
            problem = (f"are all less than {_MIN_INTERVAL_SECONDS * 1000:g} ms apart, more than "
                       f"{1 / _MIN_INTERVAL_SECONDS:g} frames a second")
        else:
            return
        spacing = float(np.median(intervals)) * TIMESTAMP_UNITS[self.unit]  # in the given unit
        raise ValueError(f"the first {len(intervals) + 1} timestamps, read as {self._unit_name} "
                         f"(timestamp_unit={self.unit!r}), {problem}: they are {spacing:g} "
                         f"{self.unit} apart. {self._advice(spacing)}")

    def commit(self, seconds: float) -> None:
        """Record ``seconds`` as the newest timestamp, after :meth:`check` let it pass."""
        if self._intervals is not None and self._previous is not None:
            self._intervals.append(seconds - self._previous)
            if len(self._intervals) >= _CHECKED_INTERVALS:
                self._intervals = None
        self._previous = seconds

    @property
    def _unit_name(self) -> str:
        return {"s": "seconds", "ms": "milliseconds", "us": "microseconds",
                "ns": "nanoseconds"}[self.unit]

    def _advice(self, spacing: float) -> str:
        """What to do about frames ``spacing`` apart in this clock's unit."""
        plausible = {unit: spacing / scale for unit, scale in TIMESTAMP_UNITS.items()
                     if _MIN_INTERVAL_SECONDS <= spacing / scale <= self.max_gap_seconds}
        if not plausible:
            return ("No timestamp unit makes that a tracker's frame rate; check the timestamps, "
                    "or raise max_gap_seconds for a tracker this slow.")
        unit = min(plausible, key=lambda name: abs(math.log(plausible[name] / _TYPICAL_INTERVAL_SECONDS)))
        advice = (f"They look like {unit} ({1 / plausible[unit]:.3g} frames a second): pass "
                  f"timestamp_unit={unit!r}")
        seconds = spacing / TIMESTAMP_UNITS[self.unit]
        if self.max_gap_seconds < seconds <= _SLOWEST_TRACKER_SECONDS:
            advice += ", or raise max_gap_seconds for a tracker this slow"
        return advice + "."


class FrameResampler:
    """One person's frames at any rate -> the last ``observed_frames`` frames on the model's
    grid, as described in the module. Timestamps are seconds (:meth:`StreamClock.seconds`).

    A frame is first checked with :meth:`checked` (no state changes), then added with
    :meth:`add`, so that a caller with several people can refuse a push as a whole.
    """

    def __init__(self, *, skeleton: Skeleton, fps: float, observed_frames: int,
                 max_gap_seconds: float, smoothing: float | None = None) -> None:
        self.skeleton = skeleton
        self.period = 1.0 / fps
        self.max_gap_seconds = max_gap_seconds
        self.smoothing = check_smoothing(smoothing)
        self._history: deque[np.ndarray] = deque(maxlen=observed_frames)
        # With smoothing, the received frames the grid frames' windows reach: (seconds, frame).
        self._received: deque[tuple[float, np.ndarray]] = deque()
        self._last: tuple[float, np.ndarray] | None = None  # the last received frame (J, 3)
        self._start = 0.0  # time of grid frame 0
        self._next = 0  # index of the next grid frame to complete

    @property
    def last_frame_time(self) -> float | None:
        """Time (seconds) of the newest grid frame, or ``None`` before the first frame."""
        return self._start + (self._next - 1) * self.period if self._history else None

    @property
    def last_received_time(self) -> float | None:
        """Time (seconds) of the last frame added, or ``None``."""
        return None if self._last is None else self._last[0]

    @property
    def history(self) -> np.ndarray:
        """The buffered grid frames ``(T, J, 3)``, oldest first, ``T <= observed_frames``:
        linear interpolation between received frames, or with ``smoothing`` the local fit
        (:func:`~dmmgan.resample.local_fit`) of the received frames within ``smoothing / 2``
        seconds of each grid time, taken when the history is read."""
        if self.smoothing is None:
            return np.stack(self._history)
        times, frames = zip(*self._received)
        grid = self._oldest_grid_time() + np.arange(len(self._history)) * self.period
        return local_fit(np.array(times), np.stack(frames), grid, width=self.smoothing).astype(np.float32)

    def reset(self) -> None:
        self._history.clear()
        self._received.clear()
        self._last = None

    def checked(self, frame: np.ndarray, seconds: float, name: str) -> tuple[np.ndarray, bool]:
        """``(frame as float32 (J, 3) with missing joints filled, whether any were filled)``,
        or a ``ValueError`` whose message starts with ``name``."""
        skeleton = self.skeleton
        if self._last is not None and seconds <= self._last[0]:
            raise ValueError(f"{name}: timestamps must increase, but this one is "
                             f"{self._last[0] - seconds:g} s before the previous frame's")
        frame = np.asarray(frame)
        if frame.shape != (skeleton.num_joints, 3):
            raise ValueError(f"{name} has shape {frame.shape}; expected ({skeleton.num_joints}, 3) "
                             f"for skeleton {skeleton.name!r}")
        filled = np.issubdtype(frame.dtype, np.floating) and bool(np.isnan(frame).any())
        if filled:
            frame = self._filled(frame, seconds, name)
        # A copy: trackers often write each frame into the same buffer.
        return validate_joints(name, frame[None], skeleton)[0].astype(np.float32), filled

    def add(self, frame: np.ndarray, seconds: float) -> bool:
        """Add a frame from :meth:`checked`; whether it completed a grid frame with
        ``observed_frames`` of them buffered (a prediction is due)."""
        if self._starts_stretch(seconds):
            self._history.clear()
            self._received.clear()
            self._history.append(frame)
            self._start, self._next = seconds, 1
            self._last = (seconds, frame)
            self._keep_received(seconds, frame)
            return False
        previous_time, previous = self._last
        completed = False
        while (grid_time := self._start + self._next * self.period) <= seconds + _TIME_TOLERANCE:
            weight = min((grid_time - previous_time) / (seconds - previous_time), 1.0)
            self._history.append(((1 - weight) * previous + weight * frame).astype(np.float32))
            self._next += 1
            completed = True
        self._last = (seconds, frame)
        self._keep_received(seconds, frame)
        return completed and len(self._history) == self._history.maxlen

    def _keep_received(self, seconds: float, frame: np.ndarray) -> None:
        """With smoothing, keep the received frame, and drop those that the oldest buffered
        grid frame's window no longer reaches (keeping enough for one fit)."""
        if self.smoothing is None:
            return
        self._received.append((seconds, frame))
        reach = self._oldest_grid_time() - self.smoothing / 2 - _TIME_TOLERANCE
        while len(self._received) > SMOOTHING_DEGREE + 1 and self._received[0][0] < reach:
            self._received.popleft()

    def _oldest_grid_time(self) -> float:
        """Time (seconds) of the oldest buffered grid frame."""
        return self._start + (self._next - len(self._history)) * self.period

    def _starts_stretch(self, seconds: float) -> bool:
        """Whether a frame at ``seconds`` starts the stream or follows a gap that resets it."""
        return self._last is None or seconds - self._last[0] > self.max_gap_seconds

    def _filled(self, frame: np.ndarray, seconds: float, name: str) -> np.ndarray:
        """``frame (J, 3)`` with its NaN joints filled from the previous frame of the stream."""
        missing = np.isnan(frame).any(-1)  # (J,)
        if missing.sum() > len(missing) / 2:
            raise ValueError(f"{name} has {int(missing.sum())} of {len(missing)} joints NaN "
                             "(missing); at most half can be filled from the previous frame")
        if self._starts_stretch(seconds):
            raise ValueError(f"{name} has NaN (missing) joints {np.flatnonzero(missing).tolist()} "
                             "and no earlier frame to fill them from (it starts the stream, or "
                             "follows a gap that resets it)")
        return fill_missing_joints(np.stack([self._last[1], frame]), name)[1]


def check_max_gap(max_gap_seconds: float) -> float:
    """``max_gap_seconds`` as a float, or a ``ValueError`` unless it is positive."""
    if not (isinstance(max_gap_seconds, numbers.Real) and max_gap_seconds > 0):
        raise ValueError(f"max_gap_seconds must be positive, got {max_gap_seconds!r}")
    return float(max_gap_seconds)


def frame_name(timestamp: object, unit: str) -> str:
    """How error messages name the frame received at ``timestamp``."""
    return f"frame at t={timestamp:g} {unit}" if isinstance(timestamp, numbers.Real) else "frame"


class StreamingPredictor:
    """Feeds a :class:`~dmmgan.predict.Predictor` from a stream of timestamped frames.

    >>> stream = StreamingPredictor(predictor, timestamp_unit="ns")  # doctest: +SKIP
    >>> for timestamp, frame in tracker:  # frame (J, 3), metres, z up  # doctest: +SKIP
    ...     prediction = stream.push(frame, timestamp)  # a Prediction, or None
    """

    def __init__(self, predictor: Predictor, *, max_gap_seconds: float = 0.5,
                 timestamp_unit: str = "s", num_threads: int | None = None,
                 smoothing: float | None = None) -> None:
        self.predictor = predictor
        # The CPU threads of each prediction; None: the predictor's (one, for one history).
        self.num_threads = checked_threads(num_threads)
        self.max_gap_seconds = check_max_gap(max_gap_seconds)
        self.clock = StreamClock(unit=timestamp_unit, max_gap_seconds=self.max_gap_seconds)
        protocol = predictor.protocol
        self._frames = FrameResampler(skeleton=predictor.skeleton, fps=protocol.fps,
                                      observed_frames=protocol.observed_frames,
                                      max_gap_seconds=self.max_gap_seconds,
                                      smoothing=smoothing)
        self.period = self._frames.period
        self._warned = False

    @property
    def last_frame_time(self) -> float | None:
        """Timestamp of the newest grid frame, which a prediction's ``times`` count from, in
        seconds on the caller's clock (whatever ``timestamp_unit`` the stream is in)."""
        newest = self._frames.last_frame_time
        return None if newest is None else self.clock.to_caller(newest)

    def reset(self) -> None:
        """Forget the stream, for example when the tracked person changes."""
        self._frames.reset()
        self.clock.reset()

    def push(self, frame: np.ndarray, timestamp: float | int) -> Prediction | None:
        """Add ``frame (J, 3)`` (global, metres, z up) received at ``timestamp`` (in the
        stream's ``timestamp_unit``).

        Returns a prediction from the last ``T_obs`` grid frames when this frame completes a
        grid frame and enough history is buffered, else ``None``.
        """
        seconds = self.clock.seconds(timestamp)
        frame, filled = self._frames.checked(frame, seconds, frame_name(timestamp, self.clock.unit))
        self.clock.check(seconds)
        if filled and not self._warned:
            warnings.warn("the stream has frames with missing (NaN) joints; they are filled from "
                          "the previous frame (see dmmgan.missing); warning once per stream",
                          MissingJointsWarning, stacklevel=2)
            self._warned = True
        self.clock.commit(seconds)
        if self._frames.add(frame, seconds):
            return self.predictor(self._frames.history, num_threads=self.num_threads)
        return None

