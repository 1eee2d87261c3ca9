"""Simple deterministic baselines, with the same interface as a trained model's predictor:
``predict(observed (B, T_obs, J, 3)) -> (B, N, T_pred, J, 3)``, world coordinates, metres."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

PredictFn = Callable[[np.ndarray], np.ndarray]


def zero_velocity(*, predicted_frames: int, num_samples: int) -> PredictFn:
    """Repeat the last observed pose, with the hip standing still."""

    def predict(observed: np.ndarray) -> np.ndarray:
        last = observed[:, None, -1:]  # (B, 1, 1, J, 3)
        return np.broadcast_to(last, (len(observed), num_samples, predicted_frames, *last.shape[-2:]))

    return predict


def constant_velocity(*, predicted_frames: int, num_samples: int) -> PredictFn:
    """Extrapolate the last velocity of every joint (and so of the hip)."""
    steps = np.arange(1, predicted_frames + 1, dtype=np.float32)[:, None, None]

    def predict(observed: np.ndarray) -> np.ndarray:
        if observed.shape[1] < 2:
            raise ValueError("constant-velocity needs at least 2 observed frames")
        velocity = observed[:, -1] - observed[:, -2]  # (B, J, 3)
        future = observed[:, None, -1] + steps * velocity[:, None]  # (B, T_pred, J, 3)
        return np.broadcast_to(future[:, None], (len(observed), num_samples, *future.shape[1:]))

    return predict


BASELINES = {"zero-velocity": zero_velocity, "constant-velocity": constant_velocity}


def make_baseline(name: str, *, predicted_frames: int, num_samples: int) -> PredictFn:
    try:
        factory = BASELINES[name]
    except KeyError:
        raise ValueError(f"unknown baseline {name!r}; valid: {', '.join(BASELINES)}") from None
    return factory(predicted_frames=predicted_frames, num_samples=num_samples)
