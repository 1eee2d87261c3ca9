"""A pose prior for training: generated poses must lie near poses that people really take.

Bone lengths correct by construction do not stop a generator from bending joints in ways no
body can (a knee backwards, an arm through the chest). The prior is a bank of canonical poses
of the training split (hip-relative, turned about the vertical so that the hips face one way,
as the realism metric does, :func:`dmmgan.metrics.canonical_poses`). A generated pose farther
from its nearest bank pose than ``margin`` is pulled towards it:

``L = mean over poses of relu(d_nearest - margin)^2``

``margin`` is the 95th percentile of the same distance for other training poses (held out of
the bank), so real poses cost nothing and only outliers are penalised. With ``isolation > 0``,
bank poses farther than ``isolation * margin`` from every other bank pose are dropped: such a
lone pose (a capture glitch, or a moment no one else takes) lets a generator park one sample on
it in every window at no cost, which the realism metric, against another draw of the training
poses, then counts implausible (docs/MODEL.md, session 23). It plays the role of
GSPS's learned pose prior, without a network to train. The bank is drawn with another seed
than the evaluation's reference, and from the training split only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from dmmgan.evaluate import hip_joints, realism_reference
from dmmgan.metrics import nearest_distances
from dmmgan.windows import WindowSet

# Seeds of the bank and of the held-out poses that set the margin; the evaluation's reference
# uses seed 0 (dmmgan.evaluate.realism_reference).
BANK_SEED, HELD_OUT_SEED = 1, 2


def canonical_pose_tensor(pose: Tensor, *, left_hip: int, right_hip: int) -> Tensor:
    """:func:`dmmgan.metrics.canonical_poses` for a hip-relative, differentiable pose:
    ``pose (..., J - 1, 3)`` (the root dropped, so ``left_hip`` and ``right_hip`` index this
    axis) -> ``(..., 3 (J - 1))``."""
    across = pose[..., right_hip, :2] - pose[..., left_hip, :2]  # (..., 2)
    unit = across / torch.linalg.vector_norm(across, dim=-1, keepdim=True).clamp_min(1e-6)
    cos, sin = unit[..., :1], unit[..., 1:]  # (..., 1)
    x, y = pose[..., 0], pose[..., 1]
    turned = torch.stack([cos * x + sin * y, cos * y - sin * x, pose[..., 2]], dim=-1)
    return turned.flatten(-2)


@dataclass
class PosePrior:
    """``bank (R, P)`` canonical poses in metres; ``margin`` metres; hips as pose indices."""

    bank: Tensor
    margin: float
    left_hip: int
    right_hip: int

    @classmethod
    def build(cls, windows: WindowSet, *, size: int, isolation: float = 0.0) -> "PosePrior":
        """A bank of ``size`` random training poses, less those farther than ``isolation`` margins
        from every other bank pose (none dropped when 0), and the margin from 2,000 others."""
        bank = realism_reference(windows, max_poses=size, seed=BANK_SEED)
        held_out = realism_reference(windows, max_poses=2000, seed=HELD_OUT_SEED)
        distances = nearest_distances(held_out, bank)
        # A held-out pose that is also in the bank (distance 0) says nothing about the spread.
        margin = float(np.percentile(distances[distances > 0], 95))
        if isolation > 0:
            bank = bank[~isolated_rows(bank, isolation * margin)]
        left, right = hip_joints(windows.skeleton)
        return cls(bank=torch.from_numpy(bank), margin=margin, left_hip=left - 1,
                   right_hip=right - 1)

    def to(self, device: torch.device) -> "PosePrior":
        """This prior with its bank on ``device``."""
        return PosePrior(bank=self.bank.to(device), margin=self.margin, left_hip=self.left_hip,
                         right_hip=self.right_hip)

    def loss(self, pose: Tensor) -> Tensor:
        """Hip-relative ``pose (..., P)`` in metres (any leading shape) -> the scalar prior."""
        canonical = canonical_pose_tensor(pose.unflatten(-1, (-1, 3)), left_hip=self.left_hip,
                                          right_hip=self.right_hip).reshape(-1, pose.shape[-1])
        with torch.no_grad():
            nearest = nearest_rows(canonical, self.bank)  # (M,)
        distance = torch.linalg.vector_norm(canonical - self.bank[nearest], dim=-1)
        return torch.relu(distance - self.margin).pow(2).mean()


def nearest_other_distances(bank: np.ndarray, *, chunk: int = 1024) -> np.ndarray:
    """The distance ``(R,)`` from each row of ``bank (R, P)`` to its nearest other row (the rows
    centred on their mean first, which keeps the float32 rounding small)."""
    if len(bank) < 2:
        return np.full(len(bank), np.inf, np.float32)
    rows = torch.from_numpy(np.ascontiguousarray(bank - bank.mean(0), dtype=np.float32))
    nearest = []
    for start in range(0, len(rows), chunk):
        distance = torch.cdist(rows[start:start + chunk], rows)  # (chunk, R)
        distance[torch.arange(len(distance)), torch.arange(start, start + len(distance))] = np.inf
        nearest.append(distance.amin(1))
    return torch.cat(nearest).numpy()


def isolated_rows(bank: np.ndarray, radius: float) -> np.ndarray:
    """``(R,)`` True where a row of ``bank (R, P)`` has no other row within ``radius``."""
    return nearest_other_distances(bank) > radius


def nearest_rows(queries: Tensor, reference: Tensor, *, chunk: int = 64) -> Tensor:
    """The index ``(M,)`` of the nearest row of ``reference (R, P)`` to each of ``queries (M,
    P)``: the argmin of ``|r|^2 - 2 q.r``, both centred on the reference's mean (which keeps the
    float32 rounding small), ``chunk`` queries at a time so that each ``(chunk, R)`` block of
    scores stays in cache. The same rows as ``torch.cdist(queries, reference).argmin(1)``, 2.4
    times faster for 1,280 poses against 10,000 (one thread)."""
    centre = reference.mean(0)
    centred = reference - centre
    columns, squares = centred.t().contiguous(), centred.pow(2).sum(1)  # (P, R), (R,)
    if len(queries) == 0:
        return torch.zeros(0, dtype=torch.long, device=queries.device)
    return torch.cat([torch.addmm(squares, part, columns, alpha=-2.0).argmin(dim=1)
                      for part in (queries - centre).split(chunk)])
