"""The one evaluation path that every method goes through: baselines and trained models.

A method is a function ``predict(observed (B, T_obs, J, 3)) -> (B, N, T_pred, J, 3)`` in world
coordinates and metres. :func:`evaluate` feeds it the test windows in batches, computes every
metric of :mod:`dmmgan.metrics` per window, and can stream all predictions to an ``.npz`` so
that anyone can recompute the figures from the arrays alone. The realism of the predicted
poses is measured against :func:`realism_reference`, poses of the training subjects.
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
from dmmgan.skeleton import Skeleton, hip_joints
from dmmgan.windows import WindowSet

MAIN_METRICS = ("apd", "ade", "fde", "mmade", "mmfde", "ade_hip", "fde_hip", "mmade_hip", "mmfde_hip")
# Metrics of diverse prediction, not applicable to a deterministic method (N = 1), as in the
# DMMGAN paper's tables: APD is 0 and the multimodal errors measure one guess against many.
DIVERSE_METRICS = ("apd", "mmade", "mmfde", "mmade_hip", "mmfde_hip")
# Not per window, and left out for N = 1 as well: which samples are ever the best one.
SAMPLE_METRICS = ("effective_samples",)
REALISM_SECONDS = (1.0, 2.0)
# A predicted pose is implausible when it is farther from every training pose than this
# percentile of the ground-truth future poses are, so the ground truth scores 5%.
IMPLAUSIBLE_PERCENTILE = 95.0


def window_metrics(pred_pose: np.ndarray, true_pose: np.ndarray, pred_hip: np.ndarray,
                   true_hip: np.ndarray, *, protocol: Protocol,
                   pose_distances: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per-window metrics ``{name: (W,)}`` of the pose and hip (not the multimodal ones, nor
    realism).

    ``pred_pose (W, N, T_pred, D)``, ``true_pose (W, T_pred, D)``, ``pred_hip (W, N, T_pred, 3)``,
    ``true_hip (W, T_pred, 3)``, as in :mod:`dmmgan.metrics`; ``pose_distances (W, N, T_pred)``
    of ``pred_pose`` to ``true_pose`` when the caller already has them.
    """
    if pose_distances is None:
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


def realism_frames(protocol: Protocol) -> dict[float, int]:
    """``{seconds: predicted frame}`` of the :data:`REALISM_SECONDS` horizons that the
    protocol's prediction reaches."""
    return {seconds: protocol.horizon_frames(seconds) for seconds in REALISM_SECONDS
            if 0 <= protocol.horizon_frames(seconds) < protocol.predicted_frames}


def realism_reference(windows: WindowSet, *, max_poses: int = 20_000, seed: int = 0) -> np.ndarray:
    """Canonical poses ``(R, D)`` (:func:`dmmgan.metrics.canonical_poses`) of a seeded random
    subset of at most ``max_poses`` frames of ``windows`` (the training split), drawn from all of
    its frames so that the reference covers every subject and action: the reference of the pose
    realism metrics of :func:`evaluate`."""
    skeleton = _skeleton(windows)
    left, right = hip_joints(skeleton)
    count = min(len(windows.buffer), max_poses)
    chosen = np.sort(np.random.default_rng(seed).choice(len(windows.buffer), size=count, replace=False))
    return metrics.canonical_poses(windows.buffer[chosen], left_hip=left,
                                   right_hip=right).astype(np.float32)


def _skeleton(windows: WindowSet) -> Skeleton:
    if windows.skeleton is None:
        raise ValueError("the windows have no skeleton; cut them with make_windows, or give "
                         "WindowSet a skeleton")
    return windows.skeleton


def evaluate(predict: PredictFn, windows: WindowSet, *, batch_size: int = 64,
             save_predictions: str | Path | None = None, progress: bool = True,
             multimodal_threshold: float = 0.5,
             realism_reference: np.ndarray | None = None) -> dict[str, Any]:
    """Evaluate ``predict`` on every window of ``windows`` (usually the test split).

    Returns ``{"protocol", "num_windows", "num_samples", "not_applicable", "metrics",
    "per_action"}``, where each metric is its mean over windows, and ``"useful_samples"``
    (N > 1). When ``windows`` has a skeleton, the metrics include ``limb_stretch`` and
    ``limb_jitter``. With ``realism_reference``, canonical training poses ``(R, D)``
    (:func:`realism_reference`), they include ``realism@Hs`` and ``implausible@Hs`` at 1 s and
    2 s, and the report has ``"implausible_cut"`` and ``"implausible_per_sample@2s"``. The
    report has ``"off_floor_per_sample@Hs"``, each sample's off-floor share, at each horizon.
    """
    if not isinstance(batch_size, int) or batch_size < 1:
        raise ValueError(f"batch_size must be a positive integer, got {batch_size!r}")
    protocol, keys, starts = windows.protocol, windows.keys, windows.starts
    motion = windows.gather()
    observed, future = motion[:, :protocol.observed_frames], motion[:, protocol.observed_frames:]
    num_windows = len(observed)
    groups = metrics.multimodal_groups(pose_vectors(observed[:, -1]), multimodal_threshold)
    true_hip, _, _ = split_motion(motion, protocol.observed_frames - 1)
    group_pose = pose_vectors(future)  # (W, T_pred, D)
    group_hip = true_hip[:, protocol.observed_frames:]  # (W, T_pred, 3)

    bones = windows.skeleton.bones if windows.skeleton is not None else None
    if bones is not None:
        reference_lengths = metrics.bone_lengths(observed[:, -1], bones)  # (W, E)
    floor = metrics.floor_height(observed)  # (W,)
    floor_frames = realism_frames(protocol)
    off_floor: dict[float, list[np.ndarray]] = defaultdict(list)  # {H: [(B, N)]}
    last_pose = pose_vectors(observed[:, -1])  # (W, D)
    onsets: list[np.ndarray] = []  # [(B, N)]
    realism = (None if realism_reference is None else
               _PoseRealism(realism_reference, future, skeleton=_skeleton(windows), protocol=protocol))

    per_window: dict[str, list[np.ndarray]] = defaultdict(list)
    best_counts = 0.0  # (N,) windows in which each sample has the best pose ADE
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
                pose_distances = metrics.frame_distances(pred_pose, group_pose[batch])  # (B, N, T_pred)
                for name, value in window_metrics(pred_pose, group_pose[batch], pred_hip,
                                                  group_hip[batch], protocol=protocol,
                                                  pose_distances=pose_distances).items():
                    per_window[name].append(value)
                for row, window in enumerate(range(batch.start, batch.stop)):
                    members = groups[window]
                    for name, value in metrics.multimodal_errors(
                            pred_pose[row], pred_hip[row], group_pose[members],
                            group_hip[members]).items():
                        per_window[name].append(np.array([value]))
                best_counts = best_counts + metrics.best_sample_shares(pose_distances) * len(predicted)
                onsets.append(metrics.onset_steps(pred_pose, last_pose[batch]))
                if bones is not None:
                    per_window["limb_stretch"].append(
                        metrics.limb_stretch(predicted, reference_lengths[batch], bones))
                    per_window["limb_jitter"].append(
                        metrics.limb_jitter(predicted, reference_lengths[batch], bones))
                for seconds, frame in floor_frames.items():
                    off_floor[seconds].append(metrics.floor_offsets(predicted[:, :, frame], floor[batch]))
                if realism is not None:
                    realism.add(predicted)
                bar.update(batch.stop - begin)
        except BaseException:
            if writer is not None:
                writer.abort()
            raise
    if writer is not None:
        writer.close()
    values = {name: np.concatenate(chunks) for name, chunks in per_window.items()}
    extras: dict[str, Any] = {"off_floor_cut": {}}
    for seconds, frame in floor_frames.items():
        # As for the implausible share: the cut is the truth's 95th percentile at that horizon
        # (and at least 2 cm, metrics.floor_cut).
        cut = metrics.floor_cut(metrics.floor_offsets(future[:, frame], floor), IMPLAUSIBLE_PERCENTILE)
        offsets = np.concatenate(off_floor[seconds])  # (W, N)
        values[f"off_floor@{seconds:g}s"] = metrics.implausible_share(offsets, cut)
        extras["off_floor_cut"][f"{seconds:g}s"] = cut
        extras[f"off_floor_per_sample@{seconds:g}s"] = (offsets > cut).mean(0).tolist()
    # The share of samples whose first step is larger than 95% of the true futures' first steps.
    jump_cut = float(np.percentile(metrics.onset_steps(group_pose[:, None], last_pose), IMPLAUSIBLE_PERCENTILE))
    values["jump"] = metrics.implausible_share(np.concatenate(onsets), jump_cut)
    extras["jump_cut"] = jump_cut
    if realism is not None:
        realism_values, realism_extras = realism.summary()
        values.update(realism_values)
        extras.update(realism_extras)
    report = summarize(values, actions=windows.actions, protocol=protocol, num_samples=num_samples,
                       sample_shares=best_counts / num_windows)
    return {**report, **extras}


class _PoseRealism:
    """The nearest-reference distances of the predicted and true canonical poses at the
    :data:`REALISM_SECONDS` horizons, gathered batch by batch.

    ``reference (R, D)`` canonical training poses; ``future (W, T_pred, J, 3)`` the truth.
    """

    def __init__(self, reference: np.ndarray, future: np.ndarray, *, skeleton: Skeleton,
                 protocol: Protocol) -> None:
        dims = 3 * (skeleton.num_joints - 1)
        if reference.ndim != 2 or reference.shape[1] != dims:
            raise ValueError(f"realism_reference has shape {reference.shape}; expected canonical "
                             f"poses (R, {dims}) of skeleton {skeleton.name!r} (see realism_reference)")
        self._reference = reference
        self._left, self._right = hip_joints(skeleton)
        self._frames = realism_frames(protocol)
        self._true = {seconds: self._nearest(future[:, frame])
                      for seconds, frame in self._frames.items()}  # {H: (W,)}
        self._predicted: dict[float, list[np.ndarray]] = defaultdict(list)  # {H: [(B, N)]}

    def _nearest(self, joints: np.ndarray) -> np.ndarray:
        """``joints (..., J, 3)`` -> distances ``(...)`` to the nearest reference pose."""
        poses = metrics.canonical_poses(joints, left_hip=self._left, right_hip=self._right)
        flat = metrics.nearest_distances(poses.reshape(-1, poses.shape[-1]), self._reference)
        return flat.reshape(poses.shape[:-1])

    def add(self, predicted: np.ndarray) -> None:
        """The next batch of predictions ``(B, N, T_pred, J, 3)``."""
        for seconds, frame in self._frames.items():
            self._predicted[seconds].append(self._nearest(predicted[:, :, frame]))

    def summary(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Per-window values ``{name: (W,)}`` and the report's extra entries."""
        values, cuts, extras = {}, {}, {}
        # The cut needs the truth of every window, so the shares wait for the last batch.
        for seconds in self._frames:
            nearest = np.concatenate(self._predicted[seconds])  # (W, N)
            cut = float(np.percentile(self._true[seconds], IMPLAUSIBLE_PERCENTILE))
            values[f"realism@{seconds:g}s"] = nearest.mean(-1)
            values[f"implausible@{seconds:g}s"] = metrics.implausible_share(nearest, cut)
            cuts[f"{seconds:g}s"] = cut
            if seconds == 2.0:
                # (N,): by sample index, the share of windows where that sample is implausible.
                extras["implausible_per_sample@2s"] = (nearest > cut).mean(0).tolist()
        if cuts:
            extras = {"implausible_cut": cuts, **extras}
        return values, extras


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
              num_samples: int | None, sample_shares: np.ndarray | None = None) -> dict[str, Any]:
    """Per-window values ``{name: (W,)}`` -> the report: overall and per-action means.

    ``sample_shares (N,)`` (:func:`dmmgan.metrics.best_sample_shares` over all windows) adds
    ``"useful_samples"`` (the shares, by sample index) and the metric ``effective_samples``.
    With ``num_samples == 1`` the :data:`DIVERSE_METRICS` are left out and listed as
    ``not_applicable``, and so are the sample shares (but not listed).
    """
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
    report = {
        "protocol": protocol.name,
        "num_windows": len(actions),
        "num_samples": num_samples,
        "not_applicable": not_applicable,
        "metrics": {name: float(values[name].mean()) for name in ordered},
        "per_action": per_action,
    }
    if sample_shares is not None and num_samples != 1:
        report["metrics"]["effective_samples"] = metrics.effective_samples(sample_shares)
        report["useful_samples"] = [float(share) for share in sample_shares]
    return report


def _percent(value: float) -> str:
    return f"{100 * value:.1f}%"


# (metric, column title, format) of format_table.
TABLE_COLUMNS = (*((name, name, "{:.3f}".format) for name in MAIN_METRICS),
                 ("limb_stretch", "stretch", _percent), ("implausible@1s", "impl@1s", _percent),
                 ("implausible@2s", "impl@2s", _percent), ("off_floor@2s", "floor@2s", _percent),
                 ("jump", "jump", _percent), ("effective_samples", "eff.N", "{:.2f}".format))


def not_applicable(report: dict[str, Any], name: str) -> bool:
    """Whether metric ``name`` does not apply to the method of ``report`` (N = 1)."""
    return name in report.get("not_applicable", ()) or (
        name in SAMPLE_METRICS and report.get("num_samples") == 1)


def format_table(results: dict[str, dict[str, Any]]) -> str:
    """A readable table: one row per method, the main and realism metrics as columns ("n/a":
    not applicable to a deterministic method, "-": not computed)."""
    def cell(report: dict[str, Any], name: str, style) -> str:
        if name in report["metrics"]:
            return style(report["metrics"][name])
        return "n/a" if not_applicable(report, name) else "-"

    names = ["method", *(title for _, title, _ in TABLE_COLUMNS)]
    rows = [[method, *(cell(report, name, style) for name, _, style in TABLE_COLUMNS)]
            for method, report in results.items()]
    widths = [max(len(str(cell)) for cell in column) for column in zip(names, *rows)]
    line = lambda cells: "  ".join(str(cell).rjust(width) for cell, width in zip(cells, widths))
    return "\n".join([line(names), line("-" * width for width in widths), *map(line, rows)])
