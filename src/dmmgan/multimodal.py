"""Multimodal pseudo ground truth for training: other plausible futures of a history.

A training window has one recorded future, but a person in the same pose could have gone on in
several ways. As in the multimodal losses of DLow and GSPS, the futures of *other* training
sequences whose last observed pose is close to a window's own (the same rule as the MMADE
metric's groups, ``EVALUATION.md``) stand in for those other ways, so that samples other than
the best one get a data term too.

:class:`MultimodalPool` holds a random subset of the training windows (their last observed
pose in metres, their normalised future pose and their sequence) and finds, for each window of a
batch, up to ``K`` such neighbours. It is rebuilt identically from the config's seed, so it is
not saved in checkpoints.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch
from torch import Tensor

from dmmgan.representation import pose_vectors
from dmmgan.windows import WindowSet


@dataclass
class MultimodalPool:
    """``last_pose (R, P)`` metres, ``future (R, T_pred, P)`` normalised, ``sequence (R,)``
    long; ``window_sequence (W,)`` long, the sequence of every window of the split."""

    last_pose: Tensor
    future: Tensor
    sequence: Tensor
    window_sequence: Tensor
    threshold: float
    count: int

    @classmethod
    def build(cls, windows: WindowSet, encode, *, size: int, threshold: float, count: int,
              seed: int, frame=None) -> "MultimodalPool":
        """A pool of ``size`` random windows of ``windows``; ``encode`` is
        :meth:`~dmmgan.predict.Predictor.encode` (global ``(B, T, J, 3)`` -> normalised pose
        and hip); ``frame (motion, last_observed) -> motion`` turns the windows into the
        model's frame first (:meth:`~dmmgan.predict.Predictor.to_model_frame`), if given."""
        generator = np.random.default_rng(seed)
        chosen = np.sort(generator.choice(len(windows), min(size, len(windows)), replace=False))
        motion = torch.from_numpy(windows.gather(chosen))  # (R, T, J, 3)
        t_obs = windows.protocol.observed_frames
        if frame is not None:
            motion = frame(motion, t_obs - 1)
        pose, _ = encode(motion, t_obs - 1)
        sequences = torch.from_numpy(sequence_ids(windows))
        return cls(last_pose=torch.from_numpy(pose_vectors(motion[:, t_obs - 1].numpy())),
                   future=pose[:, t_obs:].contiguous(), sequence=sequences[chosen],
                   window_sequence=sequences, threshold=threshold, count=count)

    def to(self, device: torch.device) -> "MultimodalPool":
        """This pool with its tensors on ``device``."""
        return replace(self, last_pose=self.last_pose.to(device), future=self.future.to(device),
                       sequence=self.sequence.to(device),
                       window_sequence=self.window_sequence.to(device))

    def neighbours(self, last_pose: Tensor, window: Tensor, generator: torch.Generator | None = None,
                   *, scores: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """For a batch's last observed poses ``(B, P)`` (metres) and window indices ``(B,)``:
        up to ``count`` random pool futures of other sequences within ``threshold``, in the
        order of uniform random ``scores (B, R)``, drawn from ``generator`` unless given.

        Returns ``futures (B, count, T_pred, P)`` (normalised) and ``valid (B, count)`` bool.
        """
        return self.neighbours_of(last_pose, self.window_sequence[window], generator, scores=scores)

    def neighbours_of(self, last_pose: Tensor, sequence: Tensor,
                      generator: torch.Generator | None = None, *, scores: Tensor | None = None
                      ) -> tuple[Tensor, Tensor]:
        """:meth:`neighbours` of windows given by their sequences ``(B,)`` long instead of
        their indices in the split (the pool's own rows, for instance)."""
        close = torch.cdist(last_pose, self.last_pose) < self.threshold  # (B, R)
        close &= sequence[:, None] != self.sequence[None]
        # A random order among the close ones: random scores, -1 for the others.
        if scores is None:
            scores = torch.rand(close.shape, generator=generator)
        if scores.shape != close.shape:
            raise ValueError(f"scores must have shape {tuple(close.shape)}, got {tuple(scores.shape)}")
        scores = scores.to(close.device).masked_fill(~close, -1.0)
        top, index = scores.topk(self.count, dim=1)  # (B, count)
        return self.future[index], top >= 0


def sequence_ids(windows: WindowSet) -> np.ndarray:
    """``(W,)`` int64: the index of each window's sequence among the distinct keys."""
    return np.unique(np.array(windows.keys), return_inverse=True)[1].astype(np.int64)
