"""An STPOTR-style deterministic predictor (after Mahdavian et al., 2022): one future, one pass.

Written from the paper's description, simplified; the DMMGAN paper's deterministic baseline.

- **Pose.** A spatial transformer mixes the joints of each observed frame (a token per joint),
  a temporal transformer mixes the frames, and a transformer decoder turns ``T_pred`` queries
  (the last observed pose's embedding plus a learned embedding per future step) into all
  future poses at once: non-autoregressive, as residuals from the last observed pose.
- **Trajectory.** A temporal transformer over the observed hip, and a decoder whose queries
  embed the predicted future poses, so that the trajectory follows the predicted body motion.

``forward`` has the DMMGAN interface with ``N = 1``. Tensors are batch-first and normalised,
as in :mod:`dmmgan.model`.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from dmmgan.model import SequenceEncoder, check_shape, require_positive_ints


@dataclass
class STPOTRConfig:
    """Sizes and losses of the STPOTR-style predictor. The frame counts and joints are derived."""

    num_joints: int = 17
    observed_frames: int = 5
    predicted_frames: int = 20
    d_model: int = 128
    # Width of a joint token in the spatial transformer.
    joint_dim: int = 32
    num_heads: int = 4
    num_layers: int = 2
    feedforward_dim: int = 256
    dropout: float = 0.1
    hip_d_model: int = 64
    # Loss: MSE of the normalised pose + hip_weight * MSE of the normalised hip.
    hip_weight: float = 1.0

    def __post_init__(self) -> None:
        require_positive_ints(self, ("num_joints", "observed_frames", "predicted_frames",
                                     "d_model", "joint_dim", "num_heads", "num_layers",
                                     "feedforward_dim", "hip_d_model"))
        for name in ("d_model", "joint_dim", "hip_d_model"):
            if getattr(self, name) % self.num_heads:
                raise ValueError(f"STPOTRConfig.{name}={getattr(self, name)} must be divisible "
                                 f"by num_heads={self.num_heads}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"STPOTRConfig.dropout must be in [0, 1), got {self.dropout!r}")
        if self.hip_weight < 0:
            raise ValueError(f"STPOTRConfig.hip_weight must be >= 0, got {self.hip_weight!r}")

    @property
    def num_samples(self) -> int:
        """Deterministic: one future per history."""
        return 1

    @property
    def pose_dim(self) -> int:
        return (self.num_joints - 1) * 3


class QueryDecoder(nn.Module):
    """``T_pred`` queries cross-attend a memory in one pass: pre-norm ``nn.TransformerDecoder``."""

    def __init__(self, *, d_model: int, num_layers: int, num_heads: int, feedforward_dim: int,
                 dropout: float, out_dim: int) -> None:
        super().__init__()
        layer = nn.TransformerDecoderLayer(d_model, num_heads, feedforward_dim, dropout,
                                           batch_first=True, norm_first=True)
        self.decoder = nn.TransformerDecoder(layer, num_layers, norm=nn.LayerNorm(d_model))
        self.head = nn.Linear(d_model, out_dim)

    def forward(self, queries: Tensor, memory: Tensor) -> Tensor:
        """queries ``(B, T_pred, d)``, memory ``(B, T_obs, d)`` -> ``(B, T_pred, out_dim)``."""
        return self.head(self.decoder(queries, memory))


class STPOTR(nn.Module):
    """Spatio-temporal pose encoder, one-pass pose decoder, pose-conditioned hip decoder."""

    def __init__(self, config: STPOTRConfig) -> None:
        super().__init__()
        self.config = config
        joints = config.num_joints - 1
        sizes = dict(num_heads=config.num_heads, feedforward_dim=config.feedforward_dim,
                     dropout=config.dropout)
        self.spatial = SequenceEncoder(in_dim=3, d_model=config.joint_dim, max_len=joints,
                                       num_layers=1, **sizes)
        # The spatial transformer sees the T_obs * (J - 1) joint tokens of a history at once,
        # each attending only to the joints of its own frame, with its joint's position. (One
        # sequence per frame would be the same, but would fold T_obs into the batch axis, which
        # ONNX export freezes to the traced batch size.)
        frame = torch.arange(config.observed_frames).repeat_interleave(joints)
        self.register_buffer("joint_positions", torch.arange(joints).repeat(config.observed_frames),
                             persistent=False)  # (T_obs (J - 1),)
        self.register_buffer("other_frames", frame[:, None] != frame[None, :],
                             persistent=False)  # (T_obs (J - 1), T_obs (J - 1)) bool
        self.temporal = SequenceEncoder(in_dim=joints * config.joint_dim, d_model=config.d_model,
                                        max_len=config.observed_frames,
                                        num_layers=config.num_layers, **sizes)
        self.pose_query = nn.Linear(config.pose_dim, config.d_model)
        self.pose_steps = nn.Parameter(0.02 * torch.randn(config.predicted_frames, config.d_model))
        self.pose_decoder = QueryDecoder(d_model=config.d_model, num_layers=config.num_layers,
                                         out_dim=config.pose_dim, **sizes)
        self.hip_encoder = SequenceEncoder(in_dim=3, d_model=config.hip_d_model,
                                           max_len=config.observed_frames,
                                           num_layers=config.num_layers, **sizes)
        self.hip_query = nn.Linear(config.pose_dim + 3, config.hip_d_model)
        self.hip_steps = nn.Parameter(0.02 * torch.randn(config.predicted_frames, config.hip_d_model))
        self.hip_decoder = QueryDecoder(d_model=config.hip_d_model, num_layers=config.num_layers,
                                        out_dim=3, **sizes)

    def forward(self, observed_pose: Tensor, observed_hip: Tensor) -> tuple[Tensor, Tensor]:
        """observed_pose ``(B, T_obs, P)``, observed_hip ``(B, T_obs, 3)`` ->
        pose ``(B, 1, T_pred, P)``, hip ``(B, 1, T_pred, 3)``."""
        cfg = self.config
        check_shape("observed_pose", observed_pose, (None, cfg.observed_frames, cfg.pose_dim))
        batch = observed_pose.shape[0]
        check_shape("observed_hip", observed_hip, (batch, cfg.observed_frames, 3))
        joints = observed_pose.reshape(batch, -1, 3)  # (B, T_obs (J - 1), 3)
        spatial = self.spatial(joints, positions=self.joint_positions, mask=self.other_frames)
        spatial = spatial.reshape(batch, cfg.observed_frames, -1)  # (B, T_obs, (J - 1) d_j)
        memory = self.temporal(spatial)  # (B, T_obs, d)
        last_pose = observed_pose[:, -1]  # (B, P)
        queries = self.pose_query(last_pose)[:, None] + self.pose_steps  # (B, T_pred, d)
        pose = last_pose[:, None] + self.pose_decoder(queries, memory)  # (B, T_pred, P)
        hip_memory = self.hip_encoder(observed_hip)  # (B, T_obs, d_h)
        last_hip = observed_hip[:, -1]  # (B, 3)
        hip_queries = self.hip_query(torch.cat(
            [pose, last_hip[:, None].expand(-1, cfg.predicted_frames, -1)], -1)) + self.hip_steps
        hip = last_hip[:, None] + self.hip_decoder(hip_queries, hip_memory)  # (B, T_pred, 3)
        return pose[:, None], hip[:, None]
