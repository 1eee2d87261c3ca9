"""The futures of a whole recording: a prediction every few seconds, or at a chosen time.

What ``dmmgan predict`` computes. Each sequence of an archive (at its own frame rate,
``archive.fps``) is cut into windows whose last observed frame is at ``times`` seconds into
the sequence: every ``every`` seconds (by default the model's observed length,
``T_obs / fps``, so that the observed stretches tile the recording), starting from the first
frame with a whole history behind it, or at one chosen time ``at``. The history of each window
is resampled to the model's rate with :func:`dmmgan.predict.resample_history`, ending at that
frame, and the model predicts from it. A window needs no ground truth after it, so the last
window may end at the last frame of the recording.

>>> futures = predict_archive(predictor, load_archive("walk.npz"), every=1.0)  # doctest: +SKIP
>>> futures.predicted.shape  # (W, N, T_pred, J, 3)  # doctest: +SKIP
>>> save_futures(futures, "futures.npz")  # doctest: +SKIP
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dmmgan.data import DataError, MotionArchive, save_npz
from dmmgan.predict import Predictor, resample_history
from dmmgan.protocols import Protocol
from dmmgan.resample import check_smoothing, smooth_history

# Times are matched to source frames to within this many frames (rounding of ``t * fps``).
_FRAME_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Futures:
    """Predictions for ``W`` windows of an archive, world coordinates, metres, z up.

    - ``keys (W,)``: each window's sequence; ``times (W,)``: seconds from the start of that
      sequence to the window's last observed frame, which the predicted frames count from
      (predicted frame ``k`` is at ``times + (k + 1) / protocol.fps``); ``start_times (W,)``:
      seconds to its first observed frame;
    - ``observed (W, T_obs, J, 3)``: the history at the model's rate;
    - ``predicted (W, N, T_pred, J, 3)``: the N futures;
    - ``protocol``: the model's; ``source_fps``: the archive's frame rate.
    """

    keys: list[str]
    times: np.ndarray
    start_times: np.ndarray
    observed: np.ndarray
    predicted: np.ndarray
    protocol: Protocol
    source_fps: float

    def __len__(self) -> int:
        return len(self.keys)


def window_ends(num_frames: int, fps: float, protocol: Protocol, *, every: float | None = None,
                at: float | None = None) -> np.ndarray:
    """Source frames ``(W,)`` that end the observed windows of a sequence of ``num_frames``
    frames at ``fps``: every ``every`` seconds from the first frame with ``T_obs`` model frames
    of history behind it, or the last frame at or before ``at`` seconds (none if that has too
    little history or is past the end)."""
    if every is not None and at is not None:
        raise ValueError("give every= or at=, not both")
    first = math.ceil((protocol.observed_frames - 1) / protocol.fps * fps - _FRAME_TOLERANCE)
    if at is not None:
        if not math.isfinite(at):
            raise ValueError(f"at must be a finite number of seconds, got {at!r}")
        end = math.floor(at * fps + _FRAME_TOLERANCE)
        return np.array([end] if first <= end < num_frames else [], dtype=np.int64)
    every = protocol.observed_frames / protocol.fps if every is None else every
    if not (math.isfinite(every) and every > 0):
        raise ValueError(f"every must be a positive number of seconds, got {every!r}")
    if num_frames <= first:
        return np.zeros(0, dtype=np.int64)
    times = first / fps + np.arange(0.0, (num_frames - 1 - first) / fps + _FRAME_TOLERANCE, every)
    return np.unique(np.floor(times * fps + _FRAME_TOLERANCE).astype(np.int64))


def predict_archive(predictor: Predictor, archive: MotionArchive, *, every: float | None = None,
                    at: float | None = None, keys: list[str] | None = None,
                    batch_size: int = 256, smoothing: float | None = None) -> Futures:
    """The futures of every window (see :func:`window_ends`) of the sequences ``keys`` (all by
    default) of ``archive``. A ``DataError`` when no sequence has a window. ``smoothing``
    (seconds): each history is the local fit of its source frames instead
    (:func:`dmmgan.resample.smooth_history`, as ``Predictor(..., smoothing=)``), reaching
    ``smoothing / 2`` seconds before its first model frame where the sequence has them; the
    futures' ``observed`` are those smoothed histories."""
    if archive.skeleton.num_joints != predictor.skeleton.num_joints:
        raise DataError(f"{archive.source!r} has {archive.skeleton.num_joints} joints per frame "
                        f"(skeleton {archive.skeleton.name!r}); the model predicts "
                        f"{predictor.skeleton.num_joints} ({predictor.skeleton.name!r})")
    keys = list(archive.sequences) if keys is None else keys
    for key in keys:
        if key not in archive.sequences:
            raise DataError(f"no sequence {key!r} in {archive.source!r}; it has "
                            f"{', '.join(list(archive.sequences)[:10])}"
                            + (", ..." if len(archive.sequences) > 10 else ""))
    smoothing = check_smoothing(smoothing)
    protocol, fps = predictor.protocol, archive.fps
    # Source frames behind the last one that a history of T_obs model frames spans.
    behind = math.ceil((protocol.observed_frames - 1) / protocol.fps * fps - _FRAME_TOLERANCE)
    window_keys, ends, observed = [], [], []
    for key in keys:
        sequence = archive.sequences[key]
        found = window_ends(len(sequence), fps, protocol, every=every, at=at)
        if len(found) and smoothing is not None:
            before = behind + math.ceil(smoothing / 2 * fps - _FRAME_TOLERANCE)
            # The first windows (ascending ends) start nearer the sequence's start than the
            # fit reaches, and take the frames there are, one by one; the rest share one fit.
            early, full = found[found < before], found[found >= before]
            pieces = [sequence[None, :end + 1] for end in early]
            if len(full):
                pieces.append(sequence[full[:, None] + np.arange(-before, 1)])
            observed.append(np.concatenate([
                smooth_history(piece, fps, protocol.fps, protocol.observed_frames, width=smoothing)
                for piece in pieces]).astype(np.float32))
        elif len(found):
            frames = found[:, None] + np.arange(-behind, 1)  # (W, behind + 1)
            observed.append(resample_history(sequence[frames], fps, protocol.fps,
                                             protocol.observed_frames).astype(np.float32))
        if len(found):
            window_keys += [key] * len(found)
            ends.append(found)
    if not window_keys:
        history = (protocol.observed_frames - 1) / protocol.fps
        durations = ", ".join(f"{key!r} {(len(archive.sequences[key]) - 1) / fps:g} s"
                              for key in keys[:5])
        where = f" at {at:g} s" if at is not None else ""
        raise DataError(f"no window{where} in {archive.source!r}: a window needs {history:g} s of "
                        f"history before its last frame; the sequences last {durations}")
    observed = np.concatenate(observed)  # (W, T_obs, J, 3)
    predicted = np.concatenate([predictor(observed[begin:begin + batch_size]).joints
                                for begin in range(0, len(observed), batch_size)])
    times = np.concatenate(ends) / fps
    return Futures(keys=window_keys, times=times,
                   start_times=times - (protocol.observed_frames - 1) / protocol.fps,
                   observed=observed, predicted=predicted.astype(np.float32), protocol=protocol,
                   source_fps=float(fps))


def ground_truth(archive: MotionArchive, key: str, time: float, protocol: Protocol) -> np.ndarray | None:
    """The recorded future ``(T_pred, J, 3)`` at the model's rate after ``time`` seconds into
    sequence ``key``, or ``None`` when the recording ends sooner or the prediction's end falls
    between two source frames."""
    fps, sequence = archive.fps, archive.sequences[key]
    span = protocol.window_frames - 1  # model frames from the first observed to the last predicted
    last = (time + protocol.predicted_frames / protocol.fps) * fps  # source frame of the last one
    behind = span / protocol.fps * fps
    if abs(last - round(last)) > 1e-6 or abs(behind - round(behind)) > 1e-6 or round(last) >= len(sequence):
        return None
    frames = sequence[None, round(last) - round(behind):round(last) + 1]
    return resample_history(frames, fps, protocol.fps, protocol.window_frames)[0, protocol.observed_frames:]


def save_futures(futures: Futures, path: str | Path) -> Path:
    """Write ``futures`` to the ``.npz`` at ``path`` atomically (a hidden ``.partial`` file in
    the same folder, then a rename): ``times``, ``start_times``, ``keys``, ``observed``, ``predicted``,
    ``source_fps``, ``fps`` and ``protocol`` (the protocol as a JSON string). It is read
    without pickle: ``np.load(path)``."""
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"cannot write {str(path)!r}: the futures are written to an .npz file")
    return save_npz(path, {
        "times": futures.times, "start_times": futures.start_times,
        "keys": np.array(futures.keys, dtype=str), "observed": futures.observed,
        "predicted": futures.predicted, "source_fps": np.float64(futures.source_fps),
        "fps": np.float64(futures.protocol.fps),
        "protocol": np.array(json.dumps(futures.protocol.to_dict()))})
