"""Metrics of diverse motion prediction, as pure functions (see ``EVALUATION.md``).

Inputs are NumPy arrays in metres:

- ``pred_pose (W, N, T, D)``: N predicted pose sequences per window, flattened hip-relative
  pose (D = 3 (J - 1), 48 for Human3.6M);
- ``true_pose (W, T, D)``: the ground truth;
- ``pred_hip (W, N, T, 3)`` and ``true_hip (W, T, 3)``: hip relative to the hip at the last
  observed frame.

Distances are L2 norms of the whole per-frame vector (48-D for pose, 3-D for the hip), not
per-joint means. Every function returns one value per window; the reported figure is the mean.
"""

from __future__ import annotations

import numpy as np


def frame_distances(pred: np.ndarray, true: np.ndarray) -> np.ndarray:
    """``pred (W, N, T, D)``, ``true (W, T, D)`` -> per-frame L2 distance ``(W, N, T)``."""
    return np.linalg.norm(pred - true[:, None], axis=-1)


def apd(pred_pose: np.ndarray) -> np.ndarray:
    """Average pairwise distance ``(W,)``: the mean over unordered pairs of samples of the L2
    distance between the two whole sequences, each flattened to ``T * D`` values. 0 for N=1."""
    num_windows, num_samples = pred_pose.shape[:2]
    if num_samples < 2:
        return np.zeros(num_windows)
    flat = pred_pose.reshape(num_windows, num_samples, -1).astype(np.float64)
    squared = (flat ** 2).sum(-1)
    gram = flat @ flat.transpose(0, 2, 1)
    distances = np.sqrt(np.maximum(squared[:, :, None] + squared[:, None, :] - 2 * gram, 0.0))
    upper = np.triu_indices(num_samples, k=1)
    return distances[:, upper[0], upper[1]].mean(-1)


def ade(pred_pose: np.ndarray, true_pose: np.ndarray) -> np.ndarray:
    """Best-of-N average displacement error ``(W,)``: min over samples of the mean over frames
    of the per-frame pose distance."""
    return frame_distances(pred_pose, true_pose).mean(-1).min(-1)


def fde(pred_pose: np.ndarray, true_pose: np.ndarray) -> np.ndarray:
    """Best-of-N final displacement error ``(W,)``: min over samples of the last frame's distance."""
    return frame_distances(pred_pose[:, :, -1:], true_pose[:, -1:])[..., 0].min(-1)


def hip_errors(pred_pose: np.ndarray, true_pose: np.ndarray, pred_hip: np.ndarray,
               true_hip: np.ndarray) -> dict[str, np.ndarray]:
    """Trajectory errors ``(W,)`` of the samples selected by pose, as the DMMGAN paper does.

    - ``ade_hip``: mean hip distance of the sample with the best pose ADE;
    - ``fde_hip``: final hip distance of the sample with the best pose FDE;
    - ``ade_hip_best``, ``fde_hip_best``: the hip's own best-of-N, for reference.
    """
    pose_frames = frame_distances(pred_pose, true_pose)
    hip_frames = frame_distances(pred_hip, true_hip)
    rows = np.arange(len(pred_pose))
    by_ade = pose_frames.mean(-1).argmin(-1)
    by_fde = pose_frames[..., -1].argmin(-1)
    return {
        "ade_hip": hip_frames.mean(-1)[rows, by_ade],
        "fde_hip": hip_frames[..., -1][rows, by_fde],
        "ade_hip_best": hip_frames.mean(-1).min(-1),
        "fde_hip_best": hip_frames[..., -1].min(-1),
    }


def horizon_errors(pred_pose: np.ndarray, true_pose: np.ndarray, frame: int) -> dict[str, np.ndarray]:
    """Errors ``(W,)`` at one predicted ``frame`` (0-based):

    - ``de``: best-of-N pose distance at that frame (the FDE at that horizon);
    - ``mpjpe``: per-joint MPJPE, the mean over the non-hip joints of the Euclidean distance
      of each joint, for the sample with the best pose ADE.
    """
    distances = frame_distances(pred_pose[:, :, frame:frame + 1], true_pose[:, frame:frame + 1])
    best = frame_distances(pred_pose, true_pose).mean(-1).argmin(-1)
    chosen = pred_pose[np.arange(len(pred_pose)), best, frame]
    per_joint = (chosen - true_pose[:, frame]).reshape(len(chosen), -1, 3)
    return {"de": distances[..., 0].min(-1), "mpjpe": np.linalg.norm(per_joint, axis=-1).mean(-1)}


def multimodal_groups(last_observed_pose: np.ndarray, threshold: float = 0.5) -> list[np.ndarray]:
    """For each window, the indices of all windows whose pose at their last observed frame is
    within ``threshold`` (L2, ``(W, D)`` input) of its own. A window is always in its group."""
    pose = last_observed_pose.astype(np.float64)
    squared = (pose ** 2).sum(-1)
    distances = squared[:, None] + squared[None, :] - 2 * pose @ pose.T
    close = distances < threshold ** 2
    np.fill_diagonal(close, True)
    return [np.flatnonzero(row) for row in close]


def multimodal_errors(pred_pose: np.ndarray, pred_hip: np.ndarray, group_pose: np.ndarray,
                      group_hip: np.ndarray) -> dict[str, float]:
    """Errors of ONE window's samples against its multimodal ground truth.

    ``pred_pose (N, T, D)``, ``pred_hip (N, T, 3)``; ``group_pose (M, T, D)`` and
    ``group_hip (M, T, 3)`` are the futures of the M windows of its group.

    - ``mmade``: mean over members of the best-of-N pose ADE against that member's future;
    - ``mmfde``: the same with FDE;
    - ``mmade_hip``, ``mmfde_hip``: the hip error of the sample chosen by pose ADE (FDE) for
      each member, averaged over members.
    """
    pose_frames = _pairwise_frame_distances(pred_pose, group_pose)  # (N, M, T)
    hip_frames = _pairwise_frame_distances(pred_hip, group_hip)
    members = np.arange(len(group_pose))
    by_ade = pose_frames.mean(-1).argmin(0)
    by_fde = pose_frames[..., -1].argmin(0)
    return {
        "mmade": float(pose_frames.mean(-1).min(0).mean()),
        "mmfde": float(pose_frames[..., -1].min(0).mean()),
        "mmade_hip": float(hip_frames.mean(-1)[by_ade, members].mean()),
        "mmfde_hip": float(hip_frames[..., -1][by_fde, members].mean()),
    }


def _pairwise_frame_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a (N, T, D)``, ``b (M, T, D)`` -> per-frame L2 distances ``(N, M, T)``."""
    # A float32 Gram matrix is ~5x faster than float64 here. Centring both sets on b's mean
    # frame keeps the cancellation error in |a|^2 + |b|^2 - 2ab near 1e-6 m.
    centre = b.mean(0, keepdims=True)
    a_frames = (a - centre).astype(np.float32).transpose(1, 0, 2)  # (T, N, D)
    b_frames = (b - centre).astype(np.float32).transpose(1, 0, 2)  # (T, M, D)
    gram = a_frames @ b_frames.transpose(0, 2, 1)  # (T, N, M)
    squared = ((a_frames ** 2).sum(-1)[:, :, None] + (b_frames ** 2).sum(-1)[:, None, :]
               - 2 * gram)
    return np.sqrt(np.maximum(squared, 0.0)).transpose(1, 2, 0)
