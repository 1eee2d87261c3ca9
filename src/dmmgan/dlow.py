"""Adapted DLow (Yuan & Kitani, ECCV 2020), the diverse-pose baseline of the DMMGAN paper.

Written from the paper's description. Two parts, trained one after the other in one run:

1. **A CVAE.** A GRU encodes the history into ``h_x``; a second GRU encodes the future, and
   from both an MLP gives the posterior ``q(z | x, y) = N(mu, sigma^2)``. A GRU decoder,
   conditioned on ``(h_x, z)``, rolls out the future frame by frame (residuals from the last
   observed frame). Trained with reconstruction + ``kl_weight`` KL against ``N(0, I)``.
2. **The DLow sampler.** From ``h_x``, an MLP gives K affine maps ``(A_k, b_k)``. One Gaussian
   ``eps`` per history becomes K correlated codes ``z_k = A_k eps + b_k`` (``A_k`` diagonal),
   which the frozen decoder turns into K futures. Trained with best-of-K reconstruction, the
   energy-based diversity prior on pairwise sample distances, and the KL of each
   ``N(b_k, A_k^2)`` against ``N(0, I)``.

"Adapted", as in the DMMGAN paper: the hip trajectory is one more joint of every frame, so a
frame has ``P + 3`` features (the normalised hip-relative pose, then the normalised hip).
With ``predict_hip = False`` it is the original, pose-only DLow: a frame has ``P`` features
and the hip is held at the last observed position.

Tensors are batch-first and normalised, as in :mod:`dmmgan.model`.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from dmmgan.model import PoseGenerator, check_shape, require_positive_ints


@dataclass
class DLowConfig:
    """The networks and losses of Adapted DLow. The frame counts, joints and K are derived."""

    num_joints: int = 17
    observed_frames: int = 5
    predicted_frames: int = 20
    # K, the number of futures: 10 under the dmmgan protocol, 50 under dlow.
    num_samples: int = 10
    # True: the hip is one more joint (the paper's "Adapted DLow"); False: pose only.
    predict_hip: bool = True
    # GRU width of the history and future encoders and of the decoder.
    encoder_hidden: int = 128
    decoder_hidden: int = 128
    latent_dim: int = 32
    # Width of the posterior's and the sampler's MLPs.
    mlp_hidden: int = 256
    # Stage 1 (the CVAE) gets the first vae_fraction of the step budget, stage 2 (the sampler)
    # the rest; the CVAE is frozen in stage 2.
    vae_fraction: float = 0.5
    # Losses (sums of squared errors over a sequence's normalised features, as in DLow). The
    # diversity weight was chosen on validation (docs/RESULTS.md).
    kl_weight: float = 0.1
    diversity_weight: float = 400.0
    # The distance scale s of the diversity energy exp(-D / s), per feature: D is divided by
    # sqrt(T_pred * F), so 0.5 means half a standard deviation per feature, in any protocol.
    diversity_scale: float = 0.5
    sampler_kl_weight: float = 1.0

    def __post_init__(self) -> None:
        require_positive_ints(self, ("num_joints", "observed_frames", "predicted_frames",
                                     "num_samples", "encoder_hidden", "decoder_hidden",
                                     "latent_dim", "mlp_hidden"))
        if not 0.0 < self.vae_fraction < 1.0:
            raise ValueError(f"DLowConfig.vae_fraction must be in (0, 1), got {self.vae_fraction!r}")
        for name in ("kl_weight", "diversity_weight", "sampler_kl_weight"):
            if getattr(self, name) < 0:
                raise ValueError(f"DLowConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if self.diversity_scale <= 0:
            raise ValueError(f"DLowConfig.diversity_scale must be > 0, got {self.diversity_scale!r}")

    @property
    def pose_dim(self) -> int:
        return (self.num_joints - 1) * 3

    @property
    def frame_dim(self) -> int:
        """Features of one frame: ``P + 3`` with the hip, ``P`` pose only."""
        return self.pose_dim + (3 if self.predict_hip else 0)


def _mlp(in_dim: int, hidden: int, out_dim: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(in_dim, hidden), nn.Tanh(), nn.Linear(hidden, out_dim))


class CVAE(nn.Module):
    """Stage 1: history encoder, posterior encoder and GRU decoder over ``F``-feature frames."""

    def __init__(self, config: DLowConfig) -> None:
        super().__init__()
        self.config = config
        features, hidden = config.frame_dim, config.encoder_hidden
        self.history_encoder = nn.GRU(features, hidden, batch_first=True)
        self.future_encoder = nn.GRU(features, hidden, batch_first=True)
        self.posterior = _mlp(2 * hidden, config.mlp_hidden, 2 * config.latent_dim)
        self.decoder = PoseGenerator(pose_dim=features, prior_dim=hidden + config.latent_dim,
                                     hidden=config.decoder_hidden)

    def encode_history(self, observed: Tensor) -> Tensor:
        """``(B, T_obs, F) -> h_x (B, H)``."""
        return self.history_encoder(observed)[1][-1]

    def encode_posterior(self, history: Tensor, future: Tensor) -> tuple[Tensor, Tensor]:
        """``h_x (B, H)``, future ``(B, T_pred, F)`` -> mean and log-variance ``(B, Z)``."""
        future_code = self.future_encoder(future)[1][-1]
        return self.posterior(torch.cat([history, future_code], -1)).chunk(2, dim=-1)

    def decode(self, history: Tensor, z: Tensor, last_frame: Tensor) -> Tensor:
        """``h_x (M, H)``, ``z (M, Z)``, the last observed frame ``(M, F)`` -> ``(M, T_pred, F)``."""
        return self.decoder(torch.cat([history, z], -1), last_frame, self.config.predicted_frames)


class Sampler(nn.Module):
    """Stage 2: ``h_x`` -> K Gaussians ``N(b_k, A_k^2)`` over the latent code."""

    def __init__(self, config: DLowConfig) -> None:
        super().__init__()
        self.config = config
        self.maps = _mlp(config.encoder_hidden, config.mlp_hidden,
                         2 * config.num_samples * config.latent_dim)

    def forward(self, history: Tensor) -> tuple[Tensor, Tensor]:
        """``h_x (B, H)`` -> ``b`` and ``log A^2``, each ``(B, K, Z)``."""
        cfg = self.config
        mean, log_variance = self.maps(history).view(-1, cfg.num_samples, 2, cfg.latent_dim).unbind(2)
        return mean, log_variance


class DLow(nn.Module):
    """The CVAE and its sampler; ``forward`` gives K futures with the DMMGAN interface."""

    def __init__(self, config: DLowConfig) -> None:
        super().__init__()
        self.config = config
        self.vae = CVAE(config)
        self.sampler = Sampler(config)

    def frames(self, pose: Tensor, hip: Tensor) -> Tensor:
        """pose ``(B, T, P)``, hip ``(B, T, 3)`` -> the model's frames ``(B, T, F)``."""
        return torch.cat([pose, hip], -1) if self.config.predict_hip else pose

    def latent_codes(self, history: Tensor, noise: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """``h_x (B, H)``, ``eps (B, Z)`` -> ``z_k = A_k eps + b_k`` ``(B, K, Z)`` and the
        Gaussians' mean and log-variance ``(B, K, Z)``."""
        mean, log_variance = self.sampler(history)
        return mean + (0.5 * log_variance).exp() * noise[:, None], mean, log_variance

    def decode_samples(self, history: Tensor, codes: Tensor, last_frame: Tensor) -> Tensor:
        """``h_x (B, H)``, codes ``(B, K, Z)``, last frame ``(B, F)`` -> ``(B, K, T_pred, F)``."""
        batch, count = codes.shape[:2]
        flat = self.vae.decode(history.repeat_interleave(count, 0), codes.flatten(0, 1),
                               last_frame.repeat_interleave(count, 0))
        return flat.view(batch, count, *flat.shape[1:])

    def forward(self, observed_pose: Tensor, observed_hip: Tensor,
                noise: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """observed_pose ``(B, T_obs, P)``, observed_hip ``(B, T_obs, 3)`` and optionally
        ``eps (B, Z)`` (default: drawn from torch's global generator) ->
        pose ``(B, K, T_pred, P)``, hip ``(B, K, T_pred, 3)``."""
        cfg = self.config
        check_shape("observed_pose", observed_pose, (None, cfg.observed_frames, cfg.pose_dim))
        check_shape("observed_hip", observed_hip, (observed_pose.shape[0], cfg.observed_frames, 3))
        observed = self.frames(observed_pose, observed_hip)
        history = self.vae.encode_history(observed)
        if noise is None:
            noise = torch.randn(observed.shape[0], cfg.latent_dim, device=observed.device)
        codes, _, _ = self.latent_codes(history, noise)
        future = self.decode_samples(history, codes, observed[:, -1])  # (B, K, T_pred, F)
        pose = future[..., :cfg.pose_dim]
        if cfg.predict_hip:
            return pose, future[..., cfg.pose_dim:]
        # Pose only: the hip stays at the last observed position.
        return pose, observed_hip[:, None, -1:].expand(-1, cfg.num_samples, cfg.predicted_frames, -1)
