"""The split of a motion into hip trajectory and hip-relative pose, and z-score normalisation.

For a window whose last observed frame is ``t``:

- ``hip[T] = joints[T, 0] - joints[t, 0]``: the trajectory, relative to the hip at ``t``;
- ``pose[T] = joints[T, 1:] - joints[T, 0]``: the other joints relative to the hip.

``join_motion`` inverts it given the hip at ``t`` (the origin).

A model may work in the *facing frame* of each window (:func:`facing_turn`): the window turned
about the vertical so that the hips' left-to-right axis at ``t`` points along +x. Its futures
do not then depend on which way the person faces in the world (a sensor's yaw).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch

from dmmgan.skeleton import Skeleton, hip_joints


def split_motion(joints: np.ndarray, last_observed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``joints (..., T, J, 3)`` -> ``hip (..., T, 3)``, ``pose (..., T, J-1, 3)``, ``origin (..., 3)``."""
    origin = joints[..., last_observed, 0, :]
    hip = joints[..., :, 0, :] - origin[..., None, :]
    pose = joints[..., :, 1:, :] - joints[..., :, :1, :]
    return hip, pose, origin


def join_motion(hip: np.ndarray, pose: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Inverse of :func:`split_motion`: ``hip (..., T, 3)``, ``pose (..., T, J-1, 3)``,
    ``origin (..., 3)`` broadcastable -> global ``joints (..., T, J, 3)``."""
    root = hip + origin[..., None, :]
    return np.concatenate([root[..., None, :], pose + root[..., None, :]], axis=-2)


def facing_turn(joints: torch.Tensor, *, left_hip: int, right_hip: int) -> torch.Tensor:
    """One frame's ``joints (B, J, 3)`` -> ``turn (B, 3, 3)``, the rotation about the vertical
    (z) axis that takes the floor projection of the ``left_hip -> right_hip`` axis onto +x,
    as :func:`dmmgan.metrics.canonical_poses` does; the identity where that projection is
    shorter than 1 mm. ``turned(motion, turn)`` applies it, ``turned(x, turn, back=True)``
    undoes it. Only products and a square root: it exports to ONNX."""
    across = joints[:, right_hip, :2] - joints[:, left_hip, :2]  # (B, 2)
    length = torch.linalg.vector_norm(across, dim=-1)  # (B,)
    flat = length < 1e-3
    cos = torch.where(flat, torch.ones_like(length), across[:, 0] / length.clamp_min(1e-3))
    sin = torch.where(flat, torch.zeros_like(length), across[:, 1] / length.clamp_min(1e-3))
    zero, one = torch.zeros_like(cos), torch.ones_like(cos)
    return torch.stack([cos, sin, zero, -sin, cos, zero, zero, zero, one], -1).view(-1, 3, 3)


def turned(points: torch.Tensor, turn: torch.Tensor, *, back: bool = False) -> torch.Tensor:
    """``points (B, ..., 3)`` turned by ``turn (B, 3, 3)`` (about the coordinate origin), or
    turned back with ``back``."""
    matrix = turn if back else turn.transpose(1, 2)  # row vectors: p' = p @ turn^T
    flat = points.flatten(1, -2) if points.dim() > 2 else points[:, None]  # (B, K, 3)
    return (flat @ matrix).view(points.shape)


def facing_hips(config: object, skeleton: Skeleton) -> tuple[int, int] | None:
    """The ``(left, right)`` hips of a model config whose ``heading`` is ``"facing"``; ``None``
    for one in the world frame (and for a method without a ``heading``)."""
    return hip_joints(skeleton) if getattr(config, "heading", "world") == "facing" else None


def model_frame(motion: torch.Tensor, hips: tuple[int, int] | None, last_observed: int = -1
                ) -> tuple[torch.Tensor, torch.Tensor | None]:
    """``motion (B, T, J, 3)`` turned into each window's facing frame at ``last_observed``
    (about the coordinate origin), and the turn ``(B, 3, 3)``; with ``hips = None`` (a model
    in the world frame), ``motion`` as it is and ``None``."""
    if hips is None:
        return motion, None
    turn = facing_turn(motion[:, last_observed], left_hip=hips[0], right_hip=hips[1])
    return turned(motion, turn), turn


@dataclass(frozen=True)
class NormalisedMirror:
    """The mirror image across the ``x = 0`` plane of a facing frame (``x -> -x``, left and
    right joints swapped), as an affine map of the normalised features: ``pose (..., P)`` and
    ``hip (..., 3)``. A body in its facing frame stays in it (its right hip stays at +x). The
    map is its own inverse."""

    pose_index: torch.Tensor  # (P,) long: feature i of the mirror image reads feature pose_index[i]
    pose_scale: torch.Tensor  # (P,)
    pose_shift: torch.Tensor  # (P,)
    hip_scale: torch.Tensor  # (3,)
    hip_shift: torch.Tensor  # (3,)

    @classmethod
    def build(cls, stats: Mapping[str, torch.Tensor], mirror_order: tuple[int, ...]) -> "NormalisedMirror":
        """From the normalisation ``stats`` (``pose_mean``, ``pose_std``, ``hip_mean``,
        ``hip_std``) and the skeleton's ``mirror_order`` (:attr:`Skeleton.mirror_order`)."""
        pose_mean, pose_std = stats["pose_mean"], stats["pose_std"]
        hip_mean, hip_std = stats["hip_mean"], stats["hip_std"]
        joints = torch.as_tensor(mirror_order[1:], device=pose_mean.device) - 1  # (J-1,) non-root
        index = (3 * joints[:, None] + torch.arange(3, device=joints.device)).flatten()  # (P,)
        sign = hip_mean.new_tensor([-1.0, 1.0, 1.0])
        pose_sign = sign.repeat(len(joints))  # (P,)
        # x' = sign * x[index] with x = f * std + mean, and f' = (x' - mean) / std.
        return cls(pose_index=index,
                   pose_scale=pose_sign * pose_std[index] / pose_std,
                   pose_shift=(pose_sign * pose_mean[index] - pose_mean) / pose_std,
                   hip_scale=sign, hip_shift=(sign * hip_mean - hip_mean) / hip_std)

    def pose(self, pose: torch.Tensor) -> torch.Tensor:
        """Normalised ``pose (..., P)`` -> its mirror image ``(..., P)``."""
        return pose[..., self.pose_index] * self.pose_scale + self.pose_shift

    def hip(self, hip: torch.Tensor) -> torch.Tensor:
        """Normalised ``hip (..., 3)`` -> its mirror image ``(..., 3)``."""
        return hip * self.hip_scale + self.hip_shift


def pose_vectors(joints: np.ndarray) -> np.ndarray:
    """Global joints ``(..., J, 3)`` -> flattened hip-relative pose ``(..., (J-1)*3)``."""
    pose = joints[..., 1:, :] - joints[..., :1, :]
    return pose.reshape(*pose.shape[:-2], -1)


@dataclass(frozen=True)
class Normalizer:
    """Per-feature z-scores of the flattened pose ``(P,)`` and of the hip trajectory ``(3,)``.

    Fitted on the training split only, and saved with anything trained.
    """

    pose_mean: np.ndarray
    pose_std: np.ndarray
    hip_mean: np.ndarray
    hip_std: np.ndarray

    @classmethod
    def fit(cls, windows: np.ndarray, last_observed: int, *, min_std: float = 1e-3) -> "Normalizer":
        """Statistics of training windows ``(W, T, J, 3)``, over all their frames."""
        hip, pose, _ = split_motion(windows.astype(np.float64), last_observed)
        pose = pose.reshape(-1, pose.shape[-2] * 3)
        hip = hip.reshape(-1, 3)
        return cls(
            pose_mean=pose.mean(0).astype(np.float32),
            pose_std=np.maximum(pose.std(0), min_std).astype(np.float32),
            hip_mean=hip.mean(0).astype(np.float32),
            hip_std=np.maximum(hip.std(0), min_std).astype(np.float32),
        )

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"pose_mean": self.pose_mean, "pose_std": self.pose_std,
                "hip_mean": self.hip_mean, "hip_std": self.hip_std}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> "Normalizer":
        return cls(**{name: np.asarray(arrays[name], dtype=np.float32)
                      for name in ("pose_mean", "pose_std", "hip_mean", "hip_std")})
