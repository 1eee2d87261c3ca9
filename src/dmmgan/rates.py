"""A model that rolls out at a lower rate than the protocol it is evaluated under.

The ``dlow`` protocol asks for 100 future frames at 50 Hz and K = 50 samples. A DMMGAN that
rolls its GRUs out 100 steps costs about five times one that rolls out 20. So a model can be
trained on a *model protocol* with the same windows at a lower rate (``dlow-10fps``: 10 FPS,
5 -> 20 frames, N = 50) and evaluated under the *target protocol* (``dlow``) through a
:class:`RateAdapter`: it keeps every ``step``-th observed frame, ending at the last one, and
interpolates the futures back to the target's rate with a natural cubic spline through the
observed frames at the target rate and the predicted ones. What is evaluated is unchanged: the
target protocol's windows, its frames and its K.

What the interpolation alone costs is measured on the truth by
``benchmarks/interpolation_error.py``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.interpolate import CubicSpline

from dmmgan.protocols import Protocol


@dataclass(frozen=True)
class RateAdapter:
    """Runs a ``model`` protocol's predictor under the ``target`` protocol.

    The two must read the same source rate and the same number of samples, the model's rate
    must divide the target's (``step = model.frame_step / target.frame_step``), the model must
    predict the same horizon, and the target must observe at least as long a history.

    >>> from dmmgan.protocols import get_protocol
    >>> adapter = RateAdapter(model=get_protocol("dlow-10fps"), target=get_protocol("dlow"))
    >>> adapter.step, adapter.observed_indices.tolist()
    (5, [4, 9, 14, 19, 24])
    """

    model: Protocol
    target: Protocol

    def __post_init__(self) -> None:
        model, target = self.model, self.target
        step = model.frame_step // target.frame_step
        problems = []
        if model.source_fps != target.source_fps:
            problems.append(f"source rates {model.source_fps:g} and {target.source_fps:g} Hz differ")
        if model.num_samples != target.num_samples:
            problems.append(f"N = {model.num_samples} and {target.num_samples} differ")
        if step < 1 or model.frame_step % target.frame_step:
            problems.append(f"{model.fps:g} FPS does not divide {target.fps:g} FPS")
        elif model.predicted_frames * step != target.predicted_frames:
            problems.append(f"horizons {model.predicted_frames / model.fps:g} s and "
                            f"{target.predicted_frames / target.fps:g} s differ")
        elif (model.observed_frames - 1) * step > target.observed_frames - 1:
            problems.append("the model needs a longer history than the protocol observes")
        if problems:
            raise ValueError(f"a model of protocol {model.name!r} cannot be evaluated under "
                             f"{target.name!r}: {'; '.join(problems)}")

    @property
    def step(self) -> int:
        """Target frames per model frame."""
        return self.model.frame_step // self.target.frame_step

    @property
    def observed_indices(self) -> np.ndarray:
        """Which of the target's ``T_obs`` observed frames the model reads ``(T_obs_model,)``."""
        last = self.target.observed_frames - 1
        return last - self.step * np.arange(self.model.observed_frames)[::-1]

    @cached_property
    def spline(self) -> np.ndarray:
        """``(T_pred_target, T_obs_target + T_pred_model)``: the target's future frames as
        linear combinations of its observed frames and the model's predicted ones (a natural
        cubic spline is linear in its knots' values)."""
        observed = np.arange(-self.target.observed_frames + 1, 1)  # target frames, 0 = last seen
        predicted = self.step * np.arange(1, self.model.predicted_frames + 1)
        knots = np.concatenate([observed, predicted]).astype(np.float64)
        basis = CubicSpline(knots, np.eye(len(knots)), axis=0, bc_type="natural")
        return basis(np.arange(1, self.target.predicted_frames + 1, dtype=np.float64))

    def observed(self, history: np.ndarray) -> np.ndarray:
        """``(B, T_obs_target, J, 3)`` -> the model's history ``(B, T_obs_model, J, 3)``."""
        return history[:, self.observed_indices]

    def future(self, history: np.ndarray, predicted: np.ndarray) -> np.ndarray:
        """The target's ``history (B, T_obs_target, J, 3)`` and the model's futures
        ``(B, N, T_pred_model, J, 3)`` -> futures at the target's rate ``(B, N, T_pred_target, J, 3)``."""
        num_samples = predicted.shape[1]
        observed = np.broadcast_to(history[:, None], (len(history), num_samples, *history.shape[1:]))
        knots = np.concatenate([observed, predicted], axis=2)
        return np.einsum("qk,bnkjc->bnqjc", self.spline, knots).astype(predicted.dtype, copy=False)

    def wrap(self, predict: Callable[[np.ndarray], np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
        """A model protocol's evaluation interface ``(B, T_obs_model, J, 3) -> (B, N, T_pred_model,
        J, 3)`` as the target's ``(B, T_obs_target, J, 3) -> (B, N, T_pred_target, J, 3)``."""
        def predict_target(history: np.ndarray) -> np.ndarray:
            return self.future(history, predict(self.observed(history)))
        return predict_target
