"""The split of a motion into hip trajectory and hip-relative pose, and z-score normalisation.

For a window whose last observed frame is ``t``:

- ``hip[T] = joints[T, 0] - joints[t, 0]``: the trajectory, relative to the hip at ``t``;
- ``pose[T] = joints[T, 1:] - joints[T, 0]``: the other joints relative to the hip.

``join_motion`` inverts it given the hip at ``t`` (the origin).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
