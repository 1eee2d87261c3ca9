"""The predictor: one obvious entry point from a checkpoint to N futures of global joints.

>>> predictor = Predictor.from_checkpoint("runs/demo/best.pt")  # doctest: +SKIP
>>> prediction = predictor(history)  # history (T_obs, J, 3) metres, z up  # doctest: +SKIP
>>> prediction.joints.shape  # (N, T_pred, J, 3)  # doctest: +SKIP

A few missing (NaN) joints in the history are filled from the neighbouring frames, with a
:class:`~dmmgan.missing.MissingJointsWarning`; see :mod:`dmmgan.missing` for the rule and for
the histories that are refused instead.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from dmmgan.checkpoint import CheckpointError, load_checkpoint, load_state
from dmmgan.config import ConfigError, RunConfig
from dmmgan.data import validate_joints
from dmmgan.devices import resolve_device
from dmmgan.missing import MissingJointsWarning, fill_missing_joints
from dmmgan.methods import build_model
from dmmgan.protocols import Protocol
from dmmgan.representation import Normalizer, facing_hips, model_frame, turned
from dmmgan.resample import check_smoothing, resample_history, smooth_history
from dmmgan.skeleton import Skeleton


# A call that rolls out at most this many sequences (batch x N) runs on one CPU thread by
# default: its small products finish before more threads pay for their start and their
# synchronisation at each of the roll-out's few hundred operations. Past it, torch's count.
SINGLE_THREAD_ROLLOUTS = 160
# A larger call runs in chunks of at most this many roll-outs (64 histories at N = 10): the
# hip module's encoder reads every roll-out as 20 tokens, and past a few hundred histories
# its activations leave the caches (benchmarks/latency.py, throughput; docs/RESULTS.md).
CHUNK_ROLLOUTS = 640


@contextmanager
def torch_threads(count: int | None) -> Iterator[None]:
    """Run the block with ``count`` torch CPU threads (``None``: as they are) and restore the
    previous count after it. ``torch.set_num_threads`` is process-wide, so threads of the
    caller that run torch at the same time see the count too."""
    previous = torch.get_num_threads()
    if count is None or count == previous:
        yield
        return
    torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


@dataclass(frozen=True)
class Prediction:
    """N predicted futures. ``...`` is the batch shape of the history (empty for one history).

    - ``joints (..., N, T_pred, J, 3)``: global joint positions, metres;
    - ``hip (..., N, T_pred, 3)``: the global hip (root) position;
    - ``pose (..., N, T_pred, J, 3)``: joints relative to the hip (root row is zero);
    - ``times (T_pred,)``: seconds after the last observed frame; ``fps``: the model's rate.

    ``joints``, ``hip`` and ``pose`` are NumPy arrays for a NumPy history, and tensors on the
    history's device (and of its float dtype) for a torch history; ``times`` is NumPy.
    """

    joints: np.ndarray
    hip: np.ndarray
    pose: np.ndarray
    times: np.ndarray
    fps: float


def encode_history(history: torch.Tensor, stats: Mapping[str, torch.Tensor],
                   last_observed: int = -1) -> tuple[torch.Tensor, torch.Tensor]:
    """Global ``history (B, T, J, 3)`` -> normalised ``pose (B, T, P)`` and ``hip (B, T, 3)``,
    the hip relative to the hip at frame ``last_observed``: by default the last frame, as for
    an observed history; a whole training window passes ``T_obs - 1``."""
    pose = (history[:, :, 1:] - history[:, :, :1]).flatten(2)
    hip = history[:, :, 0] - history[:, last_observed, None, 0]
    return (pose - stats["pose_mean"]) / stats["pose_std"], (hip - stats["hip_mean"]) / stats["hip_std"]


def decode_future(pose: torch.Tensor, hip: torch.Tensor, origin: torch.Tensor,
                  stats: Mapping[str, torch.Tensor]) -> torch.Tensor:
    """Normalised ``pose (B, N, T, P)``, ``hip (B, N, T, 3)`` and the last observed hip
    ``origin (B, 3)`` -> global joints ``(B, N, T, J, 3)``."""
    root = hip * stats["hip_std"] + stats["hip_mean"] + origin[:, None, None]
    relative = (pose * stats["pose_std"] + stats["pose_mean"]).unflatten(-1, (-1, 3))
    return torch.cat([root[..., None, :], relative + root[..., None, :]], dim=-2)


class Predictor:
    """A trained model (any method of :mod:`dmmgan.methods`) with its normalisation, protocol
    and skeleton.

    ``stats`` holds the normalisation statistics as tensors on ``device``: ``cpu``, ``cuda``
    (``cuda:N``) or ``auto`` (CUDA when available; :func:`dmmgan.devices.resolve_device`). The
    model is used in whatever mode it is in; :meth:`from_checkpoint` puts it in eval mode.

    ``num_threads`` sets the CPU threads of every call (torch's process-wide count is set for
    the call and restored after it). By default (``None``) a call of at most
    :data:`SINGLE_THREAD_ROLLOUTS` roll-outs (batch x N; 16 histories at N = 10) runs on one
    thread, and a larger one on torch's count: many threads make a small call slower, and
    much slower when another process keeps a core busy.
    """

    def __init__(self, *, model: torch.nn.Module, normalizer: Normalizer, protocol: Protocol,
                 skeleton: Skeleton, device: str | torch.device = "cpu",
                 num_threads: int | None = None) -> None:
        self.num_threads = checked_threads(num_threads)
        self.device = resolve_device(device)
        self.model = model.to(self.device)
        self.normalizer = normalizer
        self.protocol = protocol
        self.skeleton = skeleton
        stats = normalizer.to_arrays()
        self.stats = {name: torch.from_numpy(value).to(self.device) for name, value in stats.items()}
        if hasattr(self.model, "use_statistics"):  # DMMGAN's bone projection works in metres
            self.model.use_statistics(self.stats)
        # (left, right) hips of a model that works in each window's facing frame, else None.
        self.facing_hips = facing_hips(self.model.config, skeleton)

    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str | torch.device = "cpu", *,
                        num_threads: int | None = None, hip_mirror: bool | None = None) -> "Predictor":
        """The checkpoint's model in eval mode. ``hip_mirror`` (a DMMGAN of ``heading =
        "facing"`` only) turns the model's ``hip_mirror`` on or off, which changes prediction
        and not the weights; ``None`` keeps the checkpoint's."""
        content = load_checkpoint(path)
        try:
            config = RunConfig.from_resolved(content["config"])
            protocol = Protocol.from_dict(content["protocol"])
            skeleton = Skeleton.from_dict(content["skeleton"])
            normalizer = Normalizer.from_arrays(
                {name: value.numpy() for name, value in content["normalizer"].items()})
        except (ConfigError, KeyError, TypeError, ValueError) as error:
            raise CheckpointError(f"checkpoint {str(path)!r} has an unusable description: {error}") from error
        model_config = config.resolved(protocol, skeleton).model
        if hip_mirror is not None:
            if not hasattr(model_config, "hip_mirror"):
                raise ValueError(f"hip_mirror is a DMMGAN option; {str(path)!r} holds a "
                                 f"{type(model_config).__name__}")
            model_config = replace(model_config, hip_mirror=hip_mirror)  # checks the heading
        model = build_model(model_config)
        load_state(model, content["model"], what="model", path=path)
        model.eval()
        return cls(model=model, normalizer=normalizer, protocol=protocol, skeleton=skeleton,
                   device=device, num_threads=num_threads)

    @property
    def num_samples(self) -> int:
        """N, the futures per history: the protocol's, or 1 for a deterministic model."""
        return self.model.config.num_samples

    def encode(self, history: torch.Tensor, last_observed: int = -1
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """:func:`encode_history` with this predictor's statistics."""
        return encode_history(history, self.stats, last_observed)

    def to_model_frame(self, motion: torch.Tensor, last_observed: int = -1
                       ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """``motion (B, T, J, 3)`` in the frame the model works in, and the turn ``(B, 3, 3)``
        that took it there (:func:`~dmmgan.representation.model_frame`): each window's facing
        frame at ``last_observed`` for a model of ``heading = "facing"``, else ``motion`` as it
        is and ``None``."""
        return model_frame(motion, self.facing_hips, last_observed)

    def decode(self, pose: torch.Tensor, hip: torch.Tensor, origin: torch.Tensor) -> torch.Tensor:
        """:func:`decode_future` with this predictor's statistics."""
        return decode_future(pose, hip, origin, self.stats)

    def threads_for(self, batch: int, num_threads: int | None = None) -> int | None:
        """The CPU threads of a call on ``batch`` histories: ``num_threads``, else the
        predictor's, else one for a small call and ``None`` (torch's count) for a large one."""
        if num_threads is not None:
            return checked_threads(num_threads)
        if self.num_threads is not None:
            return self.num_threads
        return 1 if batch * self.num_samples <= SINGLE_THREAD_ROLLOUTS else None

    @torch.inference_mode()
    def predict_numpy(self, observed: np.ndarray, *, num_threads: int | None = None) -> np.ndarray:
        """``observed (B, T_obs, J, 3)`` -> ``(B, N, T_pred, J, 3)``: the evaluation interface.

        The last observed hip is subtracted in float64 before the model's float32, and added
        back in float64, so that world coordinates far from the origin (UTM, about 5e6 m, where
        float32 steps are 0.5 m) keep millimetre precision. ``num_threads``: see
        :meth:`threads_for`."""
        observed = np.asarray(observed, dtype=np.float64)
        origin = observed[:, -1:, :1]  # (B, 1, 1, 3)
        if len(observed) == 0:
            return np.zeros((0, self.num_samples, self.protocol.predicted_frames, *observed.shape[2:]))
        about_origin = observed - origin
        chunk = max(1, CHUNK_ROLLOUTS // self.num_samples)
        with torch_threads(self.threads_for(len(observed), num_threads)):
            local = np.concatenate([self._predict_local(about_origin[start:start + chunk])
                                    for start in range(0, len(observed), chunk)])
        return local + origin[:, None]

    def _predict_local(self, observed: np.ndarray) -> np.ndarray:
        """``observed (B, T_obs, J, 3)`` about the origin (float64) -> ``(B, N, T_pred, J, 3)``."""
        history = torch.as_tensor(observed.astype(np.float32), device=self.device)
        history, turn = self.to_model_frame(history)
        pose, hip = self.model(*self.encode(history))
        local = self.decode(pose, hip, history[:, -1, 0])  # about the origin
        if turn is not None:
            local = turned(local, turn, back=True)
        return local.float().cpu().numpy()  # float32 also under bfloat16 autocast

    def __call__(self, history: np.ndarray | torch.Tensor, num_samples: int | None = None,
                 *, fps: float | None = None, smoothing: float | None = None,
                 num_threads: int | None = None) -> Prediction:
        """``history (T_obs, J, 3)`` or ``(B, T_obs, J, 3)``, global, metres, at ``protocol.fps``,
        or at ``fps`` frames a second when given: it is then resampled to the model's rate by
        linear interpolation, ending at its last frame (:func:`resample_history`).

        ``smoothing``, seconds (off by default), filters a body tracker's jitter instead: each
        model frame is the local quadratic fit of the frames within ``smoothing / 2`` of it
        (:func:`~dmmgan.resample.smooth_history`; one-sided at the newest frame, and at the
        oldest unless the history reaches ``smoothing / 2`` seconds further back). 0.4 at a 50 Hz
        tracker with 2 cm of jitter took back about half of what the jitter cost (docs/RESULTS.md,
        "Session 42"); on clean motion capture it changes little.

        ``num_samples`` keeps the first ``num_samples`` of the model's N futures (all by
        default). DMMGAN has no random input (its N priors are learned), and neither has the
        deterministic STPOTR-style model: the same history always gives the same futures.
        DLow draws its one Gaussian per history from torch's global generator: call
        ``torch.manual_seed`` first for repeatable futures.

        Only the last ``T_obs`` frames are used; fewer is an error. A few missing (NaN) joints
        are filled from the neighbouring frames with a warning (see :mod:`dmmgan.missing`).
        ``num_threads`` overrides the predictor's CPU threads for this call.
        """
        array = history.detach().cpu().numpy() if isinstance(history, torch.Tensor) else np.asarray(history)
        single = array.ndim == 3
        batch = array[None] if single else array
        needed, num_joints = self.protocol.observed_frames, self.skeleton.num_joints
        if num_samples is not None and not 1 <= num_samples <= self.num_samples:
            raise ValueError(f"num_samples must be in [1, {self.num_samples}] for this model, "
                             f"got {num_samples}")
        if batch.ndim != 4 or batch.shape[2:] != (num_joints, 3) or len(batch) == 0:
            raise ValueError(f"history must have shape (T_obs, {num_joints}, 3) or "
                             f"(B, T_obs, {num_joints}, 3) with B >= 1, got {array.shape}")
        names = ["history"] if single else [f"history item {index}" for index in range(len(batch))]
        if check_smoothing(smoothing) is not None:
            # Missing joints are filled, and the frames checked, at the input's rate first: a
            # fit would spread a NaN or an inf over its window.
            batch = np.stack([validate_joints(name, item, self.skeleton)
                              for item, name in zip(self._filled(batch, names), names)])
            batch = smooth_history(batch, self.protocol.fps if fps is None else fps,
                                   self.protocol.fps, needed, width=smoothing)
        elif fps is not None and fps != self.protocol.fps:
            batch = resample_history(batch, fps, self.protocol.fps, needed)
        if batch.shape[1] < needed:
            raise ValueError(f"history has {batch.shape[1]} frames; the model needs the last "
                             f"{needed} ({needed / self.protocol.fps:g} s at {self.protocol.fps:g} FPS); "
                             "a history at another rate needs fps=")
        batch = self._filled(batch[:, -needed:], names)
        # A DataError is a ValueError.
        batch = np.stack([validate_joints(name, item, self.skeleton) for item, name in zip(batch, names)])
        joints = self.predict_numpy(batch, num_threads=num_threads)[:, :num_samples]
        if single:
            joints = joints[0]
        hip = joints[..., 0, :]
        times = np.arange(1, self.protocol.predicted_frames + 1) / self.protocol.fps
        pose = joints - joints[..., :1, :]
        if isinstance(history, torch.Tensor):  # torch in, torch out, on the input's device
            dtype = history.dtype if history.is_floating_point() else torch.float32
            joints, hip, pose = (torch.from_numpy(np.ascontiguousarray(array)).to(history.device, dtype)
                                 for array in (joints, hip, pose))
        return Prediction(joints=joints, hip=hip, pose=pose, times=times, fps=self.protocol.fps)

    @staticmethod
    def _filled(batch: np.ndarray, names: list[str]) -> np.ndarray:
        """``batch (B, T, J, 3)`` with its missing (NaN) joints filled from the neighbouring
        frames (:func:`~dmmgan.missing.fill_missing_joints`), with a warning; as it is when
        none are missing."""
        if not (np.issubdtype(batch.dtype, np.floating) and np.isnan(batch).any()):
            return batch
        filled = np.stack([fill_missing_joints(item, name) for item, name in zip(batch, names)])
        warnings.warn("the history has missing (NaN) joints; they were filled from the "
                      "neighbouring frames (see dmmgan.missing)", MissingJointsWarning,
                      stacklevel=3)
        return filled


def checked_threads(num_threads: int | None) -> int | None:
    if num_threads is not None and (isinstance(num_threads, bool) or not isinstance(num_threads, int)
                                    or num_threads < 1):
        raise ValueError(f"num_threads must be a positive integer or None, got {num_threads!r}")
    return num_threads
