"""Several people at once: one stream per track id of a body tracker, one model call per frame.

A tracker that follows several people gives each a track id and reports, per camera frame,
the bodies it sees. :class:`MultiPersonPredictor` keeps one bounded history per track (the
resampling of :class:`~dmmgan.streaming.FrameResampler`, exactly as a
:class:`~dmmgan.streaming.StreamingPredictor` of its own would), and whenever a frame
completes a model frame for some of the tracks, it predicts for all of those in one batched
call of the predictor.

- **Timestamps** are one per push, shared by the people in it, in ``timestamp_unit`` and
  checked as in :mod:`dmmgan.streaming`.
- **Forgetting**: a track with no frame for more than ``forget_after_seconds`` is dropped (at
  the next push); if its id comes back, it starts afresh. A shorter absence is bridged or
  resets the track's history exactly as a gap does in a single stream.
- **At most** ``max_tracks`` tracks are kept. Frames of new track ids beyond that are skipped,
  with a :class:`TrackLimitWarning`, until a track is forgotten.
- **Refused pushes**: a bad frame of any person (see :mod:`dmmgan.streaming`) raises a
  ``ValueError`` that names its track, and nothing of that push is kept.
"""

from __future__ import annotations

import warnings
from collections.abc import Hashable, Mapping, Sequence

import numpy as np

from dmmgan.missing import MissingJointsWarning
from dmmgan.predict import Prediction, Predictor, checked_threads
from dmmgan.resample import check_smoothing
from dmmgan.streaming import FrameResampler, StreamClock, check_max_gap, frame_name


class TrackLimitWarning(UserWarning):
    """Frames of a new track were skipped: ``max_tracks`` tracks are already kept."""


class MultiPersonPredictor:
    """:class:`~dmmgan.streaming.StreamingPredictor` for several people, keyed by track id.

    >>> people = MultiPersonPredictor(predictor, timestamp_unit="ns")  # doctest: +SKIP
    >>> for timestamp, bodies in tracker:  # {track id: (J, 3)}  # doctest: +SKIP
    ...     for track, prediction in people.push(bodies, timestamp).items():
    ...         ...  # prediction: a Prediction, its times from people.last_frame_time(track)
    """

    def __init__(self, predictor: Predictor, *, max_gap_seconds: float = 0.5,
                 forget_after_seconds: float = 2.0, max_tracks: int = 32,
                 timestamp_unit: str = "s", num_threads: int | None = None,
                 smoothing: float | None = None) -> None:
        self.predictor = predictor
        # Seconds of each track's local fit (StreamingPredictor's smoothing), or None.
        self.smoothing = check_smoothing(smoothing)
        # The CPU threads of each batched call; None: the predictor's policy.
        self.num_threads = checked_threads(num_threads)
        self.max_gap_seconds = check_max_gap(max_gap_seconds)
        if not forget_after_seconds > 0:
            raise ValueError(f"forget_after_seconds must be positive, got {forget_after_seconds!r}")
        if not (isinstance(max_tracks, int) and max_tracks >= 1):
            raise ValueError(f"max_tracks must be a positive integer, got {max_tracks!r}")
        self.forget_after_seconds = float(forget_after_seconds)
        self.max_tracks = max_tracks
        self.clock = StreamClock(unit=timestamp_unit, max_gap_seconds=self.max_gap_seconds)
        self._tracks: dict[Hashable, FrameResampler] = {}
        self._previous: float | None = None  # seconds of the last push
        self._warned = False

    @property
    def tracks(self) -> list[Hashable]:
        """The track ids kept, in the order they appeared."""
        return list(self._tracks)

    def last_frame_time(self, track: Hashable) -> float | None:
        """The newest grid frame of ``track``, which its predictions' ``times`` count from, in
        seconds on the caller's clock; ``None`` for a track not kept."""
        frames = self._tracks.get(track)
        newest = None if frames is None else frames.last_frame_time
        return None if newest is None else self.clock.to_caller(newest)

    def forget(self, track: Hashable) -> None:
        """Drop ``track`` now (a tracker that reports a lost person, say)."""
        self._tracks.pop(track, None)

    def reset(self) -> None:
        """Forget every track and the clock."""
        self._tracks.clear()
        self.clock.reset()
        self._previous = None

    def push_many(self, tracks: Sequence[Hashable], frames: np.ndarray,
                  timestamp: float | int) -> dict[Hashable, Prediction]:
        """``frames (P, J, 3)`` of the ``P`` people ``tracks`` seen at ``timestamp``; see
        :meth:`push`."""
        frames = np.asarray(frames)
        tracks = list(tracks)
        if frames.ndim != 3 or len(frames) != len(tracks):
            raise ValueError(f"frames must have shape (P, J, 3) with P = {len(tracks)} track ids, "
                             f"got {frames.shape}")
        if len(set(tracks)) != len(tracks):
            raise ValueError(f"track ids must be distinct within a push, got {tracks}")
        return self.push(dict(zip(tracks, frames)), timestamp)

    def push(self, frames: Mapping[Hashable, np.ndarray],
             timestamp: float | int) -> dict[Hashable, Prediction]:
        """Add each person's ``frame (J, 3)`` (global, metres, z up) of ``{track id: frame}``,
        seen at ``timestamp`` (in ``timestamp_unit``).

        Returns ``{track id: Prediction}`` for the tracks whose history this push completed a
        model frame of (with ``T_obs`` of them buffered), from one call of the predictor; an
        empty dict when none did.
        """
        if not isinstance(frames, Mapping):
            raise ValueError(f"frames must be a dict {{track id: (J, 3) frame}}, got "
                             f"{type(frames).__name__}; for an array (P, J, 3) use push_many")
        seconds = self.clock.seconds(timestamp)
        if self._previous is not None and seconds <= self._previous:
            raise ValueError(f"{frame_name(timestamp, self.clock.unit)}: timestamps must "
                             f"increase, but this one is {self._previous - seconds:g} s before "
                             "the previous push's")
        self.clock.check(seconds)
        kept = {track: resampler for track, resampler in self._tracks.items()
                if seconds - resampler.last_received_time <= self.forget_after_seconds}
        checked, skipped, filled, new = {}, [], False, 0
        for track, frame in frames.items():
            resampler = kept.get(track)
            if resampler is None:
                if len(kept) + new >= self.max_tracks:
                    skipped.append(track)
                    continue
                resampler, new = self._new_resampler(), new + 1
            name = f"track {track!r}: {frame_name(timestamp, self.clock.unit)}"
            checked[track] = (resampler, *resampler.checked(frame, seconds, name))
            filled |= checked[track][2]
        # Nothing was refused: from here on the push is kept.
        self.clock.commit(seconds)
        self._previous = seconds
        self._tracks = kept
        if skipped:
            warnings.warn(f"more than max_tracks={self.max_tracks} people at once; frames of new "
                          "track ids are skipped until a track is forgotten", TrackLimitWarning,
                          stacklevel=2)
        if filled and not self._warned:
            warnings.warn("some tracks have frames with missing (NaN) joints; they are filled "
                          "from the previous frame (see dmmgan.missing); warning once",
                          MissingJointsWarning, stacklevel=2)
            self._warned = True
        due = []
        for track, (resampler, frame, _) in checked.items():
            self._tracks.setdefault(track, resampler)
            if resampler.add(frame, seconds):
                due.append(track)
        if not due:
            return {}
        batch = self.predictor(np.stack([self._tracks[track].history for track in due]),
                               num_threads=self.num_threads)
        return {track: Prediction(joints=batch.joints[index], hip=batch.hip[index],
                                  pose=batch.pose[index], times=batch.times, fps=batch.fps)
                for index, track in enumerate(due)}

    def _new_resampler(self) -> FrameResampler:
        protocol = self.predictor.protocol
        return FrameResampler(skeleton=self.predictor.skeleton, fps=protocol.fps,
                              observed_frames=protocol.observed_frames,
                              max_gap_seconds=self.max_gap_seconds, smoothing=self.smoothing)
