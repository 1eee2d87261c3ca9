"""Metrics of diverse motion prediction, as pure functions (see ``EVALUATION.md``).

Inputs are NumPy arrays in metres:

- ``pred_pose (W, N, T, D)``: N predicted pose sequences per window, flattened hip-relative
  pose (D = 3 (J - 1), 48 for Human3.6M);
- ``true_pose (W, T, D)``: the ground truth;
- ``pred_hip (W, N, T, 3)`` and ``true_hip (W, T, 3)``: hip relative to the hip at the last
  observed frame.

Distances are L2 norms of the whole per-frame vector (48-D for pose, 3-D for the hip), not
per-joint means. Every function returns one value per window; the reported figure is the mean.

The realism metrics take global joints instead: ``pred_joints (W, N, T, J, 3)``, with
``bones`` the skeleton's ``(child, parent)`` pairs (E of them), and canonical poses
(:func:`canonical_poses`) compared with a reference of training poses.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch


def frame_distances(pred: np.ndarray, true: np.ndarray) -> np.ndarray:
    """``pred (W, N, T, D)``, ``true (W, T, D)`` -> per-frame L2 distance ``(W, N, T)``."""
    return _norm(pred - true[:, None])


def _norm(vectors: np.ndarray) -> np.ndarray:
    """L2 norm over the last axis; torch's kernel is several times faster than NumPy's here."""
    return torch.linalg.vector_norm(torch.from_numpy(np.ascontiguousarray(vectors)), dim=-1).numpy()


def apd(pred_pose: np.ndarray) -> np.ndarray:
    """Average pairwise distance ``(W,)``: the mean over unordered pairs of samples of the L2
    distance between the two whole sequences, each flattened to ``T * D`` values. 0 for N=1."""
    num_windows, num_samples = pred_pose.shape[:2]
    if num_samples < 2:
        return np.zeros(num_windows)
    flat = torch.from_numpy(np.ascontiguousarray(pred_pose, dtype=np.float32))
    flat = flat.reshape(num_windows, num_samples, -1)
    # Centring on the mean sample keeps the float32 Gram-matrix rounding small (and exactly 0
    # for identical samples); cdist then runs as one batched matrix product.
    flat = flat - flat.mean(1, keepdim=True)
    distances = torch.cdist(flat, flat, compute_mode="use_mm_for_euclid_dist").numpy()  # (W, N, N)
    upper = np.triu_indices(num_samples, k=1)
    return distances[:, upper[0], upper[1]].mean(-1)


def ade(distances: np.ndarray) -> np.ndarray:
    """Best-of-N average displacement error ``(W,)`` from per-frame pose distances
    ``(W, N, T)`` (:func:`frame_distances`): min over samples of the mean over frames."""
    return distances.mean(-1).min(-1)


def fde(distances: np.ndarray) -> np.ndarray:
    """Best-of-N final displacement error ``(W,)``: min over samples of the last frame's
    distance, from per-frame pose distances ``(W, N, T)``."""
    return distances[..., -1].min(-1)


def hip_errors(pose_distances: np.ndarray, hip_distances: np.ndarray) -> dict[str, np.ndarray]:
    """Trajectory errors ``(W,)`` of the samples selected by pose, as the DMMGAN paper does.

    Takes per-frame pose and hip distances ``(W, N, T)`` (:func:`frame_distances`).

    - ``ade_hip``: mean hip distance of the sample with the best pose ADE;
    - ``fde_hip``: final hip distance of the sample with the best pose FDE;
    - ``ade_hip_best``, ``fde_hip_best``: the hip's own best-of-N, for reference.
    """
    rows = np.arange(len(pose_distances))
    by_ade = pose_distances.mean(-1).argmin(-1)
    by_fde = pose_distances[..., -1].argmin(-1)
    return {
        "ade_hip": hip_distances.mean(-1)[rows, by_ade],
        "fde_hip": hip_distances[..., -1][rows, by_fde],
        "ade_hip_best": hip_distances.mean(-1).min(-1),
        "fde_hip_best": hip_distances[..., -1].min(-1),
    }


def horizon_errors(pred_pose: np.ndarray, true_pose: np.ndarray, pose_distances: np.ndarray,
                   frame: int) -> dict[str, np.ndarray]:
    """Errors ``(W,)`` at one predicted ``frame`` (0-based), given the per-frame pose
    distances ``(W, N, T)`` of ``pred_pose (W, N, T, D)`` to ``true_pose (W, T, D)``:

    - ``de``: best-of-N pose distance at that frame (the FDE at that horizon);
    - ``mpjpe``: per-joint MPJPE, the mean over the non-hip joints of the Euclidean distance
      of each joint, for the sample with the best pose ADE.
    """
    best = pose_distances.mean(-1).argmin(-1)
    chosen = pred_pose[np.arange(len(pred_pose)), best, frame]
    per_joint = (chosen - true_pose[:, frame]).reshape(len(chosen), -1, 3)
    return {"de": pose_distances[..., frame].min(-1),
            "mpjpe": _norm(per_joint).mean(-1)}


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
    hip_frames = _norm(pred_hip[:, None] - group_hip[None])  # (N, M, T)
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
    # cdist's matrix-product mode is ~5x faster than a NumPy Gram matrix. Centring both sets
    # on b's mean frame keeps its float32 rounding to about 1e-6 m for distances of a few cm
    # and more (and under 1e-3 m near zero).
    centre = b.mean(0, keepdims=True)
    a_frames = torch.from_numpy(np.ascontiguousarray(a - centre, dtype=np.float32)).transpose(0, 1)
    b_frames = torch.from_numpy(np.ascontiguousarray(b - centre, dtype=np.float32)).transpose(0, 1)
    distances = torch.cdist(a_frames, b_frames, compute_mode="use_mm_for_euclid_dist")  # (T, N, M)
    return distances.permute(1, 2, 0).numpy()


# --- realism ---------------------------------------------------------------------------------------


def bone_lengths(joints: np.ndarray, bones: Sequence[tuple[int, int]]) -> np.ndarray:
    """Lengths ``(..., E)`` of the ``bones`` (``(child, parent)`` pairs) of ``joints (..., J, 3)``."""
    children, parents = np.asarray(bones).T
    # np.take on (M, J, 3) is several times faster than fancy indexing joints[..., children, :].
    flat = joints.reshape(-1, *joints.shape[-2:])
    vectors = np.take(flat, children, axis=1) - np.take(flat, parents, axis=1)  # (M, E, 3)
    return _norm(vectors).reshape(*joints.shape[:-2], len(children))


def limb_stretch(pred_joints: np.ndarray, reference_lengths: np.ndarray,
                 bones: Sequence[tuple[int, int]]) -> np.ndarray:
    """Limb stretch ``(W,)``: the mean over samples, frames and bones of
    ``|length - reference| / reference``.

    ``pred_joints (W, N, T, J, 3)``; ``reference_lengths (W, E)`` (positive), each bone's
    length at the window's last observed frame.
    """
    lengths = bone_lengths(pred_joints, bones)  # (W, N, T, E)
    reference = reference_lengths[:, None, None, :]
    return (np.abs(lengths - reference) / reference).mean((1, 2, 3))


def limb_jitter(pred_joints: np.ndarray, reference_lengths: np.ndarray,
                bones: Sequence[tuple[int, int]]) -> np.ndarray:
    """Limb jitter ``(W,)``: the mean over samples, frames and bones of
    ``|length_t - length_(t-1)| / reference``, where frame ``-1`` is the last observed one (whose
    lengths are the reference). Shapes as in :func:`limb_stretch`.
    """
    lengths = bone_lengths(pred_joints, bones)  # (W, N, T, E)
    reference = np.broadcast_to(reference_lengths[:, None, None, :], (*lengths.shape[:2], 1,
                                                                      lengths.shape[-1]))
    previous = np.concatenate([reference, lengths[:, :, :-1]], axis=2)
    return (np.abs(lengths - previous) / reference).mean((1, 2, 3))


def canonical_poses(joints: np.ndarray, *, left_hip: int, right_hip: int) -> np.ndarray:
    """Poses ``(..., 3 (J - 1))`` of ``joints (..., J, 3)`` that ignore where the body stands
    and which way it faces: relative to the root (joint 0), turned about the vertical z axis so
    that the floor projection of the ``left_hip -> right_hip`` axis points along +x, then
    flattened without the root.

    >>> joints = np.array([[5.0, 0, 1], [5, 0.1, 1], [5, -0.1, 1]])  # left -> right along -y
    >>> np.allclose(canonical_poses(joints, left_hip=1, right_hip=2), [-0.1, 0, 0, 0.1, 0, 0])
    True
    """
    relative = joints[..., 1:, :] - joints[..., :1, :]  # (..., J - 1, 3)
    across = joints[..., right_hip, :] - joints[..., left_hip, :]  # (..., 3)
    angle = np.arctan2(across[..., 1], across[..., 0])[..., None]  # (..., 1)
    cos, sin = np.cos(angle), np.sin(angle)
    x, y = relative[..., 0], relative[..., 1]
    turned = np.stack([cos * x + sin * y, cos * y - sin * x, relative[..., 2]], axis=-1)
    return turned.reshape(*turned.shape[:-2], -1)


def nearest_distances(queries: np.ndarray, reference: np.ndarray, *, chunk: int = 2048) -> np.ndarray:
    """L2 distance ``(M,)`` from each row of ``queries (M, D)`` to its nearest row of
    ``reference (R, D)``, ``chunk`` queries at a time (memory ``chunk * R`` floats)."""
    # float32 matrix products; centring both on the reference's mean keeps their rounding to
    # about 1e-6 m at the distances of interest (centimetres and more).
    centre = reference.mean(0, keepdims=True)
    rows = torch.from_numpy(np.ascontiguousarray(reference - centre, dtype=np.float32))
    flat = torch.from_numpy(np.ascontiguousarray(queries - centre, dtype=np.float32))
    nearest = [torch.cdist(part, rows, compute_mode="use_mm_for_euclid_dist").amin(1)
               for part in flat.split(chunk)]
    return torch.cat(nearest).numpy() if nearest else np.zeros(0, np.float32)


def implausible_share(distances: np.ndarray, cut: float) -> np.ndarray:
    """The fraction ``(W,)`` of each window's samples whose distance ``distances (W, N)`` (to
    the nearest reference pose, :func:`nearest_distances`, or to the floor,
    :func:`floor_offsets`) is above ``cut``."""
    return (distances > cut).mean(-1)


def onset_steps(pred_pose: np.ndarray, last_pose: np.ndarray) -> np.ndarray:
    """The first predicted step ``(W, N)``: the L2 distance between each sample's first
    predicted pose vector and the last observed one, in metres. A person's pose moves
    smoothly; a future that starts with a leap is not a continuation of its history.

    pred_pose ``(W, N, T, D)``, last_pose ``(W, D)``."""
    return _norm(pred_pose[:, :, 0] - last_pose[:, None])


def floor_height(observed: np.ndarray) -> np.ndarray:
    """The floor of each window ``(W,)``: the median over the observed frames
    ``observed (W, T_obs, J, 3)`` (z up) of the lowest joint's height."""
    return np.median(observed[..., 2].min(-1), axis=-1)


# The off-floor cut is never below 2 cm. On recorded motion the true futures' lowest joint is
# 3.1 to 4.7 cm from the window's floor at their 95th percentile (Human3.6M, validation and test,
# 1 s and 2 s), so the floor never binds there; the synthetic generator puts the lower foot on
# the floor exactly, where a cut of 0 m would count every millimetre of hover.
FLOOR_TOLERANCE = 0.02


def floor_cut(true_offsets: np.ndarray, percentile: float = 95.0) -> float:
    """The off-floor cut, metres: the ``percentile`` of the true futures' floor offsets
    (:func:`floor_offsets`, any shape), and at least :data:`FLOOR_TOLERANCE`."""
    return max(float(np.percentile(true_offsets, percentile)), FLOOR_TOLERANCE)


def floor_offsets(joints: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """How far the lowest joint of each pose ``joints (W, ..., J, 3)`` is from its window's
    ``floor (W,)``, in metres, ``(W, ...)``: a body that floats or sinks into the floor is far
    from it, whatever its pose (the nearest-pose realism sees hip-relative poses only)."""
    lowest = joints[..., 2].min(-1)
    return np.abs(lowest - floor.reshape(-1, *([1] * (lowest.ndim - 1))))


def best_sample_shares(pose_distances: np.ndarray) -> np.ndarray:
    """The share ``(N,)`` of windows in which each sample has the best pose ADE, from per-frame
    pose distances ``(W, N, T)`` (:func:`frame_distances`); a tie goes to the first sample."""
    best = pose_distances.mean(-1).argmin(-1)
    return np.bincount(best, minlength=pose_distances.shape[1]) / len(pose_distances)


def effective_samples(shares: np.ndarray) -> float:
    """``exp`` of the entropy of ``shares (N,)`` (:func:`best_sample_shares`): 1 when one sample
    always wins, N when all win equally often.

    >>> round(effective_samples(np.array([0.5, 0.5, 0.0])), 6)
    2.0
    """
    shares = shares[shares > 0]
    return float(np.exp(-(shares * np.log(shares)).sum()))
