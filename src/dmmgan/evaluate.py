"""The one evaluation path that every method goes through: baselines and trained models.

A method is a function ``predict(observed (B, T_obs, J, 3)) -> (B, N, T_pred, J, 3)`` in world
coordinates and metres. :func:`evaluate` feeds it the test windows in batches, computes every
metric of :mod:`dmmgan.metrics` per window, and can stream all predictions to an ``.npz`` so
that anyone can recompute the figures from the arrays alone.
"""

from __future__ import annotations

import os
import zipfile
from collections import defaultdict
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from dmmgan import metrics
from dmmgan.baselines import PredictFn
from dmmgan.protocols import HORIZONS_SECONDS, Protocol
from dmmgan.representation import pose_vectors, split_motion
from dmmgan.windows import WindowSet

MAIN_METRICS = ("apd", "ade", "fde", "mmade", "mmfde", "ade_hip", "fde_hip", "mmade_hip", "mmfde_hip")
# Metrics of diverse prediction, not applicable to a deterministic method (N = 1), as in the
# DMMGAN paper's tables: APD is 0 and the multimodal errors measure one guess against many.
DIVERSE_METRICS = ("apd", "mmade", "mmfde", "mmade_hip", "mmfde_hip")


def window_metrics(pred_pose: np.ndarray, true_pose: np.ndarray, pred_hip: np.ndarray,
                   true_hip: np.ndarray, *, protocol: Protocol) -> dict[str, np.ndarray]:
    """Per-window metrics ``{name: (W,)}`` (all but the multimodal ones).

    ``pred_pose (W, N, T_pred, D)``, ``true_pose (W, T_pred, D)``, ``pred_hip (W, N, T_pred, 3)``,
    ``true_hip (W, T_pred, 3)``, as in :mod:`dmmgan.metrics`.
    """
    pose_distances = metrics.frame_distances(pred_pose, true_pose)  # (W, N, T)
    values = {
        "apd": metrics.apd(pred_pose),
        "ade": metrics.ade(pose_distances),
        "fde": metrics.fde(pose_distances),
        **metrics.hip_errors(pose_distances, metrics.frame_distances(pred_hip, true_hip)),
    }
    for seconds in HORIZONS_SECONDS:
        frame = protocol.horizon_frames(seconds)
        if 0 <= frame < protocol.predicted_frames:
            for name, value in metrics.horizon_errors(pred_pose, true_pose, pose_distances,
                                                      frame).items():
                values[f"{name}@{seconds:g}s"] = value
    return values


class _PredictionWriter:
    """Writes ``observed``, ``future``, ``predicted``, ``keys`` and ``starts`` to an ``.npz``,
    streaming ``predicted`` batch by batch so the whole array never sits in memory."""

    def __init__(self, path: Path, *, observed: np.ndarray, future: np.ndarray,
                 predicted_shape: tuple[int, ...], keys: list[str], starts: np.ndarray) -> None:
        self._stack = ExitStack()
        path.parent.mkdir(parents=True, exist_ok=True)
        self._path, self._partial = path, path.with_name(f".{path.name}.partial")
        self._zip = self._stack.enter_context(zipfile.ZipFile(self._partial, "w", allowZip64=True))
        for name, array in (("observed", observed), ("future", future),
                            ("keys", np.array(keys)), ("starts", starts)):
            with self._zip.open(f"{name}.npy", "w", force_zip64=True) as handle:
                np.lib.format.write_array(handle, np.ascontiguousarray(array), allow_pickle=False)
        self._predicted = self._stack.enter_context(
            self._zip.open("predicted.npy", "w", force_zip64=True))
        header = {"descr": np.lib.format.dtype_to_descr(np.dtype(np.float32)),
                  "fortran_order": False, "shape": predicted_shape}
        np.lib.format.write_array_header_2_0(self._predicted, header)

    def write(self, predicted: np.ndarray) -> None:
        self._predicted.write(np.ascontiguousarray(predicted, dtype=np.float32).tobytes())

    def close(self) -> None:
        self._stack.close()
        os.replace(self._partial, self._path)

    def abort(self) -> None:
        """Drop the partial file: a failed evaluation leaves no truncated ``.npz`` behind."""
        self._stack.close()
        self._partial.unlink(missing_ok=True)


def evaluate(predict: PredictFn, windows: WindowSet, *, batch_size: int = 64,
             save_predictions: str | Path | None = None, progress: bool = True,
             multimodal_threshold: float = 0.5) -> dict[str, Any]:
    """Evaluate ``predict`` on every window of ``windows`` (usually the test split).

    Returns ``{"protocol", "num_windows", "num_samples", "metrics", "per_action"}``, where each
    metric is its mean over windows.
    """
    protocol, keys, starts = windows.protocol, windows.keys, windows.starts
    motion = windows.gather()
    observed, future = motion[:, :protocol.observed_frames], motion[:, protocol.observed_frames:]
    num_windows = len(observed)
    groups = metrics.multimodal_groups(pose_vectors(observed[:, -1]), multimodal_threshold)
    true_hip, _, _ = split_motion(motion, protocol.observed_frames - 1)
    group_pose = pose_vectors(future)  # (W, T_pred, D)
    group_hip = true_hip[:, protocol.observed_frames:]  # (W, T_pred, 3)

    per_window: dict[str, list[np.ndarray]] = defaultdict(list)
    writer = None
    num_samples = None
    with tqdm(total=num_windows, desc=f"evaluate {protocol.name}", unit="window",
              disable=not progress) as bar:
        try:
            for begin in range(0, num_windows, batch_size):
                batch = slice(begin, min(begin + batch_size, num_windows))
                predicted = _checked(predict(observed[batch]), batch.stop - begin, protocol,
                                     observed.shape[2], num_samples)
                num_samples = predicted.shape[1]
                if save_predictions is not None and writer is None:
                    writer = _PredictionWriter(
                        Path(save_predictions), observed=observed, future=future,
                        predicted_shape=(num_windows, *predicted.shape[1:]), keys=keys, starts=starts)
                if writer is not None:
                    writer.write(predicted)
                pred_pose = pose_vectors(predicted)  # (B, N, T_pred, D)
                pred_hip = predicted[:, :, :, 0] - observed[batch, None, None, -1, 0]  # (B, N, T_pred, 3)
                for name, value in window_metrics(pred_pose, group_pose[batch], pred_hip,
                                                  group_hip[batch], protocol=protocol).items():
                    per_window[name].append(value)
                for row, window in enumerate(range(batch.start, batch.stop)):
                    members = groups[window]
                    for name, value in metrics.multimodal_errors(
                            pred_pose[row], pred_hip[row], group_pose[members],
                            group_hip[members]).items():
                        per_window[name].append(np.array([value]))
                bar.update(batch.stop - begin)
        except BaseException:
            if writer is not None:
                writer.abort()
            raise
    if writer is not None:
        writer.close()
    values = {name: np.concatenate(chunks) for name, chunks in per_window.items()}
    return summarize(values, actions=windows.actions, protocol=protocol, num_samples=num_samples)


def _checked(predicted: np.ndarray, batch_size: int, protocol: Protocol, num_joints: int,
             num_samples: int | None) -> np.ndarray:
    """A method's output as float32 ``(B, N, T_pred, J, 3)``, or a clear error."""
    predicted = np.asarray(predicted, dtype=np.float32)
    expected = (batch_size, protocol.predicted_frames, num_joints, 3)
    if predicted.ndim != 5 or (predicted.shape[0], *predicted.shape[2:]) != expected:
        raise ValueError(f"the method returned shape {predicted.shape}; expected "
                         f"(B, N, {', '.join(map(str, expected[1:]))}) with B = {batch_size}")
    if num_samples is not None and predicted.shape[1] != num_samples:
        raise ValueError(f"the method returned {predicted.shape[1]} samples after returning "
                         f"{num_samples} for earlier windows")
    if not np.isfinite(predicted).all():
        raise ValueError("the method returned NaN or inf predictions")
    return predicted


def summarize(values: dict[str, np.ndarray], *, actions: list[str], protocol: Protocol,
              num_samples: int | None) -> dict[str, Any]:
    """Per-window values ``{name: (W,)}`` -> the report: overall and per-action means. With
    ``num_samples == 1`` the :data:`DIVERSE_METRICS` are left out and listed as
    ``not_applicable``."""
    not_applicable = [name for name in DIVERSE_METRICS if name in values] if num_samples == 1 else []
    values = {name: value for name, value in values.items() if name not in not_applicable}
    ordered = [name for name in MAIN_METRICS if name in values]
    ordered += [name for name in values if name not in MAIN_METRICS]
    actions_array = np.array(actions)
    per_action = {}
    for action in sorted(set(actions)):
        mask = actions_array == action
        per_action[action] = {"num_windows": int(mask.sum()),
                              **{name: float(values[name][mask].mean()) for name in ordered}}
    return {
        "protocol": protocol.name,
        "num_windows": len(actions),
        "num_samples": num_samples,
        "not_applicable": not_applicable,
        "metrics": {name: float(values[name].mean()) for name in ordered},
        "per_action": per_action,
    }


def format_table(results: dict[str, dict[str, Any]]) -> str:
    """A readable table: one row per method, the main metrics as columns ("n/a": not
    applicable to a deterministic method, "-": not computed)."""
    def cell(report: dict[str, Any], name: str) -> str:
        if name in report["metrics"]:
            return f"{report['metrics'][name]:.3f}"
        return "n/a" if name in report.get("not_applicable", ()) else "-"

    names = ["method", *MAIN_METRICS]
    rows = [[method, *(cell(report, name) for name in MAIN_METRICS)]
            for method, report in results.items()]
    widths = [max(len(str(cell)) for cell in column) for column in zip(names, *rows)]
    line = lambda cells: "  ".join(str(cell).rjust(width) for cell, width in zip(cells, widths))
    return "\n".join([line(names), line("-" * width for width in widths), *map(line, rows)])
