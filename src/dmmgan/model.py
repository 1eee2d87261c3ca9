"""DMMGAN networks: the 3D pose module, the hip prediction module and the WGAN critic.

All tensors are batch-first and already normalised (z-scores) by the caller:

- ``observed_pose``: ``(B, T_obs, P)`` with ``P = (J - 1) * 3``, the non-root joints minus the
  root, flattened;
- ``observed_hip``: ``(B, T_obs, 3)``, the root minus the root at the last observed frame;
- future poses and hips have the same layout with ``T_pred`` frames, and ``N`` samples are
  stacked on a sample axis after the batch axis: ``(B, N, T_pred, P)``.

Nothing here assumes a particular skeleton: ``ModelConfig.num_joints`` sets ``P``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import torch
from torch import Tensor, nn
from torch.nn import functional as F
from torch.nn.attention import SDPBackend, sdpa_kernel

from dmmgan.representation import NormalisedMirror


BONE_LENGTH_MODES = ("observed", "free")
HEADINGS = ("world", "facing")


@dataclass
class ModelConfig:
    """Sizes and switches of :class:`DMMGAN` and :class:`Critic`."""

    # Human3.6M's 17-joint skeleton, the paper's benchmark.
    num_joints: int = 17
    # 0.5 s observed -> 2 s predicted at 10 FPS (the 50 Hz protocol is 25 -> 100).
    observed_frames: int = 5
    predicted_frames: int = 20
    # The paper's N = 10 diverse futures per history.
    num_samples: int = 10
    # Transformer width/depth of the pose encoder: small, because the input is at most a
    # few dozen frames of 48 numbers; two layers already mix all frames.
    d_model: int = 128
    num_heads: int = 4
    num_layers: int = 2
    feedforward_dim: int = 256
    dropout: float = 0.1
    # Size of each learned prior z_n = f(l_E)_n; it seeds and conditions one roll-out.
    prior_dim: int = 64
    # True: the map to the priors also reads the observed hip trajectory (normalised, relative
    # to the hip at the last observed frame), so that the poses know how fast and which way
    # the body moves; a pose alone does not say whether its legs walk or stand. False: the
    # paper's pose module, which reads the poses only. Session 30 measured it no better
    # (docs/MODEL.md).
    pose_sees_hip: bool = False
    # GRU state of the pose generators, as wide as the encoder: the N roll-outs are most of a
    # training step's cost, and 256 made a step ~2x slower on CPU for the budgeted runs.
    gru_hidden: int = 128
    # True: one GRU shared by the N roll-outs, told apart by their priors (each step input
    # carries z_n and the state starts from z_n). It has N times fewer parameters and runs
    # all N roll-outs as one batched GRU call per step. False: N separate GRU generators as
    # drawn in the paper's figure (N times the parameters, N calls per step).
    share_generators: bool = True
    # The skeleton's parent of each joint (derived from the skeleton, like num_joints). Empty:
    # the generators' poses are free. Otherwise, with bone_lengths = "observed", every
    # generated frame is rebuilt from its bone directions and the bone lengths of the observed
    # frames, inside the roll-out, so no future has a stretched or shrunk limb.
    parents: tuple[int, ...] = ()
    # "observed": bone lengths correct by construction (BodyProjection); "free": the paper's
    # unconstrained poses, shaped only by the bone length loss.
    bone_lengths: str = "observed"
    # "world": the paper's frame, each window as the world has it, relative to the hip at the
    # last observed frame. "facing": each window also turned about the vertical so that the
    # hips' left-to-right axis at that frame points along +x (the Predictor turns the futures
    # back), so that the futures do not depend on which way the person faces in the world.
    heading: str = "world"
    # Width sigma of the hip module's two encoders and its GRU state: the trajectory is 3
    # numbers per frame, so half the pose module's sizes suffice.
    hip_d_model: int = 64
    hip_gru_hidden: int = 128
    # False gives the HipOnly ablation: the hip GRU sees only the hip history (plus a learned
    # step embedding), not the predicted pose.
    use_pose_for_hip: bool = True
    # True: the hip module sees the pose samples detached, so hip errors train the hip module
    # only and never bend the poses (which the pose losses and the critic already shape);
    # the pose->hip mapping is learnt from predicted and ground-truth poses alike.
    detach_pose_for_hip: bool = True
    # True: at prediction (eval mode), each sample's hip trajectory on the floor plane is the
    # mean of the hip module's trajectory for that sample and, mirrored back, of its
    # trajectory for the mirror image of the history and of the sample's poses; the heights
    # stay the hip module's (their mean put twice as many bodies off the floor). Training is
    # unchanged. Needs heading = "facing" and the skeleton's left/right pairs (mirror_order,
    # derived). Session 41 measured it on S8 held out (docs/MODEL.md).
    hip_mirror: bool = False
    # The skeleton's mirror_order (derived): empty for a skeleton without left/right pairs.
    mirror_order: tuple[int, ...] = ()
    # Critic: as wide as the pose encoder so it is no weaker than the generator; no dropout,
    # because a stochastic critic makes the gradient penalty estimate noisy.
    critic_d_model: int = 128
    # One layer: the gradient penalty's double backward makes every critic layer costly.
    critic_layers: int = 1
    critic_dropout: float = 0.0

    def __post_init__(self) -> None:
        require_positive_ints(self, (
            "num_joints", "observed_frames", "predicted_frames", "num_samples", "d_model",
            "num_heads", "num_layers", "feedforward_dim", "prior_dim", "gru_hidden",
            "hip_d_model", "hip_gru_hidden", "critic_d_model", "critic_layers",
        ))
        if self.num_joints < 2:
            raise ValueError(
                "ModelConfig.num_joints must be at least 2 (root + one joint), "
                f"got {self.num_joints}"
            )
        for name in ("d_model", "hip_d_model", "critic_d_model"):
            if getattr(self, name) % self.num_heads:
                raise ValueError(
                    f"ModelConfig.{name}={getattr(self, name)} must be divisible by "
                    f"num_heads={self.num_heads}"
                )
        if self.bone_lengths not in BONE_LENGTH_MODES:
            raise ValueError(f"ModelConfig.bone_lengths must be one of {BONE_LENGTH_MODES}, "
                             f"got {self.bone_lengths!r}")
        if self.heading not in HEADINGS:
            raise ValueError(f"ModelConfig.heading must be one of {HEADINGS}, got {self.heading!r}")
        if self.hip_mirror and self.heading != "facing":
            raise ValueError("ModelConfig.hip_mirror mirrors each window in its facing frame: "
                             "it needs heading = 'facing'")
        if self.mirror_order and len(self.mirror_order) != self.num_joints:
            raise ValueError(f"ModelConfig.mirror_order has {len(self.mirror_order)} entries for "
                             f"{self.num_joints} joints")
        if self.parents and len(self.parents) != self.num_joints:
            raise ValueError(f"ModelConfig.parents has {len(self.parents)} entries for "
                             f"{self.num_joints} joints")
        for name in ("dropout", "critic_dropout"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ValueError(
                    f"ModelConfig.{name} must be in [0, 1), got {getattr(self, name)!r}"
                )

    @property
    def pose_dim(self) -> int:
        """``P = (J - 1) * 3``, the features of one hip-relative pose frame."""
        return (self.num_joints - 1) * 3

    @property
    def projects_bones(self) -> bool:
        """Whether the generators rebuild each frame with the observed bone lengths."""
        return self.bone_lengths == "observed" and bool(self.parents)

    @property
    def motion_dim(self) -> int:
        """``P + 3``, the features of one full-motion frame (pose, then hip) seen by the critic."""
        return self.pose_dim + 3


def require_positive_ints(config: object, names: tuple[str, ...]) -> None:
    """Raise a ValueError naming the first field of ``config`` in ``names`` that is not a
    positive integer (the size checks of every method's config)."""
    for name in names:
        value = getattr(config, name)
        if not isinstance(value, int) or value <= 0:
            raise ValueError(f"{type(config).__name__}.{name} must be a positive integer, "
                             f"got {value!r}")


def check_shape(name: str, tensor: Tensor, expected: tuple[int | None, ...]) -> None:
    """Raise a ValueError unless ``tensor`` has ``expected`` shape (``None`` matches any size)."""
    if tensor.dim() != len(expected) or any(
        want is not None and got != want for got, want in zip(tensor.shape, expected)
    ):
        shown = tuple("*" if want is None else want for want in expected)
        raise ValueError(f"{name} must have shape {shown}, got {tuple(tensor.shape)}")


class SinusoidalPositionalEncoding(nn.Module):
    """Adds the fixed sine/cosine encoding of Vaswani et al. to ``(B, T, d)``, ``T <= max_len``."""

    def __init__(self, d_model: int, max_len: int) -> None:
        super().__init__()
        position = torch.arange(max_len, dtype=torch.float32)[:, None]
        even = torch.arange(0, d_model, 2, dtype=torch.float32)
        frequency = torch.exp(even * (-math.log(10000.0) / d_model))
        table = torch.zeros(max_len, d_model)
        table[:, 0::2] = torch.sin(position * frequency)
        table[:, 1::2] = torch.cos(position * frequency[: d_model // 2])
        self.register_buffer("table", table, persistent=False)  # (max_len, d)

    def forward(self, x: Tensor, positions: Tensor | None = None) -> Tensor:
        """``(B, T, d) -> (B, T, d)``; token ``t`` gets the encoding of ``positions[t]``
        (``(T,)`` long, default ``t``)."""
        return x + (self.table[: x.shape[1]] if positions is None else self.table[positions])


class SequenceEncoder(nn.Module):
    """Linear frame embedding + positional encoding + pre-norm ``nn.TransformerEncoder``."""

    def __init__(
        self,
        *,
        in_dim: int,
        d_model: int,
        max_len: int,
        num_layers: int,
        num_heads: int,
        feedforward_dim: int,
        dropout: float,
    ) -> None:
        super().__init__()
        self.embed = nn.Linear(in_dim, d_model)
        self.position = SinusoidalPositionalEncoding(d_model, max_len)
        layer = nn.TransformerEncoderLayer(
            d_model, num_heads, feedforward_dim, dropout,
            activation="relu", batch_first=True, norm_first=True,
        )
        self.encoder = nn.TransformerEncoder(
            layer, num_layers, norm=nn.LayerNorm(d_model), enable_nested_tensor=False
        )

    def forward(self, x: Tensor, offset: Tensor | None = None, *, positions: Tensor | None = None,
                mask: Tensor | None = None) -> Tensor:
        """``(B, T, in_dim) -> (B, T, d)``; ``offset`` (``(T, d)``) is added to the embedding,
        ``positions`` (``(T,)`` long) replaces the tokens' positions ``0 .. T-1``, and ``mask``
        (``(T, T)`` bool, True: may not attend) restricts the attention."""
        h = self.position(self.embed(x), positions)
        if offset is not None:
            h = h + offset
        if self.training:
            return self.encoder(h, mask=mask)
        fused = mask is None and fused_inference(h.device.type)
        for layer in self.encoder.layers:
            h = fused_encoder_layer(layer, h) if fused else encoder_layer(layer, h, mask)
        norm = self.encoder.norm
        return F.layer_norm(h, norm.normalized_shape, norm.weight, norm.bias, norm.eps)


def encoder_layer(layer: nn.TransformerEncoderLayer, x: Tensor, mask: Tensor | None) -> Tensor:
    """``layer(x, mask)`` for a pre-norm ReLU layer in eval mode (no dropout), from its weights:
    ``x (B, T, d) -> (B, T, d)``, ``mask (T, T)`` bool, True: may not attend. The same function
    without the checks that ``nn.TransformerEncoderLayer`` runs in Python on every call to choose
    its fast path: about 0.05 ms a layer at batch 1 (measured), 0.3 ms over the six layers of
    one DMMGAN prediction."""
    attention, norm1, norm2 = layer.self_attn, layer.norm1, layer.norm2
    batch, length, width = x.shape
    heads = attention.num_heads
    h = F.layer_norm(x, norm1.normalized_shape, norm1.weight, norm1.bias, norm1.eps)
    query, key, value = F.linear(h, attention.in_proj_weight, attention.in_proj_bias).view(
        batch, length, 3, heads, width // heads).permute(2, 0, 3, 1, 4)  # each (B, heads, T, d / heads)
    mixed = F.scaled_dot_product_attention(query, key, value,
                                           attn_mask=None if mask is None else ~mask)
    x = x + F.linear(mixed.transpose(1, 2).reshape(batch, length, width),
                     attention.out_proj.weight, attention.out_proj.bias)
    h = F.layer_norm(x, norm2.normalized_shape, norm2.weight, norm2.bias, norm2.eps)
    return x + F.linear(F.relu(F.linear(h, layer.linear1.weight, layer.linear1.bias)),
                        layer.linear2.weight, layer.linear2.bias)


def fused_inference(device_type: str) -> bool:
    """Whether :func:`fused_encoder_layer` may run on ``device_type`` ("cpu", "cuda"): no
    autograd, no autocast, and no ONNX export or compiler recording the operations (ONNX has
    no counterpart of torch's fused layer; a TorchScript trace keeps it)."""
    return not (torch.is_grad_enabled() or torch.is_autocast_enabled(device_type)
                or torch.onnx.is_in_onnx_export() or torch.jit.is_scripting()
                or torch.compiler.is_compiling())


def fused_encoder_layer(layer: nn.TransformerEncoderLayer, x: Tensor) -> Tensor:
    """:func:`encoder_layer` without a mask, as torch's fused kernel (the fast path that
    ``nn.TransformerEncoderLayer`` takes in inference, called without its checks): one
    operation a layer, 0.01 to 0.02 ms faster than :func:`encoder_layer` at batch 1
    (measured). ``x (B, T, d) -> (B, T, d)``; only where :func:`fused_inference` holds."""
    attention, norm1, norm2 = layer.self_attn, layer.norm1, layer.norm2
    return torch._transformer_encoder_layer_fwd(
        x, attention.embed_dim, attention.num_heads, attention.in_proj_weight,
        attention.in_proj_bias, attention.out_proj.weight, attention.out_proj.bias,
        False, True, norm1.eps, norm1.weight, norm1.bias, norm2.weight, norm2.bias,  # ReLU, pre-norm
        layer.linear1.weight, layer.linear1.bias, layer.linear2.weight, layer.linear2.bias,
        None, None)


class BodyProjection(nn.Module):
    """Rebuilds normalised poses from their bone directions and given bone lengths.

    A pose ``x`` (the ``J - 1`` non-root joints relative to the root) has one bone per non-root
    joint ``c``: ``b_c = x_c - x_parent(c)`` (``x_root = 0``), i.e. ``b = D x``. The projection
    keeps each bone's direction, sets its length, and sums the bones back along the chain,
    ``x = D^-1 b``. Both maps are fixed matrices, so the projection is two small matrix
    products and a normalisation, cheap enough to run at every step of a roll-out.

    The poses are z-scores: :meth:`use_statistics` gives the normalisation (not saved in the
    state dict; the checkpoint's normalizer sets it, see :class:`~dmmgan.predict.Predictor`).
    """

    def __init__(self, parents: tuple[int, ...]) -> None:
        super().__init__()
        count = len(parents) - 1
        difference = torch.eye(count)
        for child, parent in enumerate(parents[1:]):
            if parent > 0:
                difference[child, parent - 1] = -1.0
        # D and D^-1 on flattened rows (P = 3 (J-1) features, joint j at 3j .. 3j+2), as
        # right-hand factors: one (M, P) @ (P, P) product each, the fewest calls a roll-out
        # step can make (an einsum over (J-1, 3) views was several times slower at batch 1).
        eye = torch.eye(3)
        self.register_buffer("to_bones", torch.kron(difference, eye).t().contiguous(),
                             persistent=False)  # (P, P)
        self.register_buffer("to_joints", torch.kron(torch.linalg.inv(difference).contiguous(), eye).t().contiguous(),
                             persistent=False)  # (P, P)
        # Sums each bone's 3 coordinates: (M, P) @ (P, J-1), and back: (M, J-1) @ (J-1, P).
        per_bone = torch.kron(torch.eye(count), torch.ones(3, 1))
        self.register_buffer("per_bone", per_bone, persistent=False)  # (P, J-1)
        self.register_buffer("per_coordinate", per_bone.t().contiguous(), persistent=False)  # (J-1, P)
        self.register_buffer("mean", torch.zeros(count * 3), persistent=False)  # (P,)
        self.register_buffer("std", torch.ones(count * 3), persistent=False)  # (P,)
        # Metres -> z-scores as one element-wise offset + joints * inverse_std, (P,) each.
        self.register_buffer("inverse_std", torch.ones(count * 3), persistent=False)
        self.register_buffer("offset", torch.zeros(count * 3), persistent=False)

    def use_statistics(self, stats: Mapping[str, Tensor]) -> None:
        """Take the pose normalisation ``pose_mean``, ``pose_std`` ``(P,)`` of a normalizer."""
        self.mean.copy_(stats["pose_mean"])
        self.std.copy_(stats["pose_std"])
        self.inverse_std.copy_(1.0 / self.std)
        self.offset.copy_(-self.mean * self.inverse_std)

    def bones(self, pose: Tensor) -> Tensor:
        """Normalised ``pose (..., P)`` -> bone vectors in metres ``(..., J-1, 3)``."""
        return self.bone_rows(pose).unflatten(-1, (-1, 3))

    def lengths(self, pose: Tensor) -> Tensor:
        """Normalised observed ``pose (B, T_obs, P)`` -> mean bone lengths ``(B, J-1)``, metres."""
        return torch.linalg.vector_norm(self.bones(pose), dim=-1).mean(dim=1)

    def forward(self, pose: Tensor, lengths: Tensor) -> Tensor:
        """Normalised ``pose (M, P)``, ``lengths (M, J-1)`` -> normalised ``(M, P)``."""
        return self.pose_rows(self.rescale(lengths)(self.bone_rows(pose)))

    # A roll-out carries each pose as its bones in metres, flat rows ``(..., P)`` (bone ``c``
    # at ``3c .. 3c+2``): the normalisation and the two chain products then fold into the
    # step's input and head weights (in_bone_rows), each step's projection is only
    # the rescaling of its bones, and the poses are rebuilt once after the last step.

    def bone_rows(self, pose: Tensor) -> Tensor:
        """Normalised poses ``(..., P)`` -> their bones in metres, flat rows ``(..., P)``."""
        return torch.addcmul(self.mean, pose, self.std) @ self.to_bones

    def pose_rows(self, bones: Tensor) -> Tensor:
        """Bones in metres, flat rows ``(..., P)`` -> the normalised poses ``(..., P)``."""
        return torch.addcmul(self.offset, bones @ self.to_joints, self.inverse_std)

    def in_bone_rows(self, input_weight: Tensor, head_weight: Tensor, head_bias: Tensor
                     ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """A roll-out's weights on normalised poses -> the same weights on bone rows:
        ``(centre, input_weight, head_weight, head_bias)``.

        The step reads the previous pose through ``input_weight (..., P, G)`` (a right-hand
        factor), and adds ``h @ head_weight + head_bias`` to it (``(..., H, P)``, ``(..., 1,
        P)``). The bone rows' step reads ``(bones - centre) @ input_weight``: ``centre (P,)``
        is the bone rows of the mean pose, so that ``pose = ((bones - centre) @ to_joints) *
        inverse_std`` and ``pose @ W = (bones - centre) @ (to_joints @ diag(inverse_std) @
        W)``. Centred, the product's input is as small as the z-scores: with the mean folded
        into a constant instead, bfloat16's rounding of the two large terms that cancel moved
        the first step's critic loss by 10% (tests/test_devices.py). A pose change ``d`` is the
        bone change ``(d * std) @ to_bones``. The roll-out's first pose and teacher poses go
        through :meth:`bone_rows`, and :meth:`rescale` is its projection.
        """
        return (self.mean @ self.to_bones, self.to_joints @ (self.inverse_std[:, None] * input_weight),
                (head_weight * self.std) @ self.to_bones, (head_bias * self.std) @ self.to_bones)

    def bone_row_inputs(self, start: Tensor, teacher: Tensor | None, lengths: Tensor
                        ) -> tuple[Tensor, Tensor | None, Callable[[Tensor], Tensor]]:
        """A roll-out's first pose ``start (..., M, P)`` and teacher poses ``teacher (..., M,
        T, P)`` (or ``None``) as bone rows, and its projection onto ``lengths (..., M, J-1)``
        (:meth:`rescale`), for the weights of :meth:`in_bone_rows`."""
        return (self.bone_rows(start), None if teacher is None else self.bone_rows(teacher),
                self.rescale(lengths))

    def rescale(self, lengths: Tensor) -> Callable[[Tensor], Tensor]:
        """The projection onto ``lengths (..., J-1)`` as a function of bone rows ``(..., P) ->
        (..., P)``, for the steps of a roll-out: each bone keeps its direction and takes its
        length. It holds the buffers itself, where a module call and its attribute look-ups
        cost about 5 us a step (measured)."""
        per_bone, per_coordinate = self.per_bone, self.per_coordinate

        def rescale(bones: Tensor) -> Tensor:
            # Flat rows throughout, no (..., J-1, 3) views: fewer operations a roll-out step.
            scale = lengths * ((bones * bones) @ per_bone).clamp_min(1e-12).rsqrt()  # (..., J-1)
            return bones * (scale @ per_coordinate)

        return rescale


class PoseGenerator(nn.Module):
    """One GRU generator: rolls out future poses from a prior, predicting per-frame residuals.

    Each step is ``h = GRUCell([previous, prior], h)``, ``previous = project(previous +
    head(h))``.
    """

    def __init__(self, *, pose_dim: int, prior_dim: int, hidden: int) -> None:
        super().__init__()
        self.init_hidden = nn.Linear(prior_dim, hidden)
        self.cell = nn.GRUCell(pose_dim + prior_dim, hidden)
        self.head = nn.Linear(hidden, pose_dim)

    def forward(
        self,
        prior: Tensor,
        last_pose: Tensor,
        steps: int,
        teacher: Tensor | None = None,
        feed_teacher: Tensor | None = None,
        projection: BodyProjection | None = None,
        lengths: Tensor | None = None,
    ) -> Tensor:
        """Roll out ``steps`` poses for ``M`` independent sequences.

        prior ``(M, prior_dim)``; last_pose ``(M, P)``, the input of the first step;
        teacher ``(M, steps, P)`` and feed_teacher ``(M, steps - 1)`` bool: where
        ``feed_teacher[m, t]``, step ``t + 1`` gets ``teacher[m, t]`` as its previous pose
        instead of the prediction of step ``t``. ``projection`` with ``lengths (M, J-1)``,
        when given, turns every predicted frame into a valid body with those bone lengths
        before it is output and fed back. Returns ``(M, steps, P)``.
        """
        cell, pose_dim = self.cell, self.head.out_features
        # Each step is one torch.gru_cell (a single call, where the same GRU written as
        # products and gates is a dozen from Python). The prior's share of the input gates
        # does not change from step to step: it is computed once and passed as the input bias.
        pose_weight, prior_weight = cell.weight_ih.split([pose_dim, cell.input_size - pose_dim], dim=1)
        prior_gates = torch.addmm(cell.bias_ih, prior, prior_weight.t())  # (M, 3H), every step
        head_weight, head_bias = self.head.weight.t(), self.head.bias  # (H, P), (P,)
        previous = last_pose  # (M, P)
        project = None
        centre = None
        if projection is not None:  # the steps carry bone rows in metres (BodyProjection)
            centre, pose_weight, head_weight, head_bias = projection.in_bone_rows(
                pose_weight.t(), head_weight, head_bias)
            pose_weight = pose_weight.t()
            previous, teacher, project = projection.bone_row_inputs(previous, teacher, lengths)
        pose_weight, head_weight = pose_weight.contiguous(), head_weight.contiguous()
        # Everything the steps read is a local: a module attribute costs about 0.5 us a look-up.
        weight_hh, bias_hh = cell.weight_hh, cell.bias_hh
        h = torch.tanh(self.init_hidden(prior))  # (M, H)
        outputs = []
        for t in range(steps):
            inputs = previous if centre is None else previous - centre
            h = torch.gru_cell(inputs, h, pose_weight, weight_hh, prior_gates, bias_hh)
            previous = previous + torch.addmm(head_bias, h, head_weight)  # previous + delta
            if project is not None:
                previous = project(previous)
            outputs.append(previous)
            if feed_teacher is not None and t + 1 < steps:
                previous = torch.where(feed_teacher[:, t, None], teacher[:, t], previous)
        future = torch.stack(outputs, dim=1)  # (M, steps, P)
        return future if projection is None else projection.pose_rows(future)


class GeneratorBank(nn.Module):
    """``N`` GRU generators with weights of their own, as the paper's figure draws them, rolled
    out together: each step is one batched product per weight over the generators. A training
    step costs 1.07 times a shared generator's (measured on one thread, synthetic data); the
    loop over N modules it replaces was about 3 times (docs/MODEL.md).

    Generator ``n`` is :class:`PoseGenerator`'s step with its own weights, stored as torch's
    layers store them (``(out, in)``, gates in the order r, z, n) with a leading ``N``:
    ``init_weight (N, H, Z)``, ``weight_ih (N, 3H, P + Z)``, ``weight_hh (N, 3H, H)``,
    ``head_weight (N, P, H)``, and the matching biases. Each is initialised as torch's
    ``nn.Linear`` and ``nn.GRUCell`` are.
    """

    def __init__(self, *, count: int, pose_dim: int, prior_dim: int, hidden: int) -> None:
        super().__init__()
        self.pose_dim = pose_dim

        def uniform(*shape: int, fan_in: int) -> nn.Parameter:
            bound = fan_in ** -0.5
            return nn.Parameter(torch.empty(count, *shape).uniform_(-bound, bound))

        self.init_weight = uniform(hidden, prior_dim, fan_in=prior_dim)
        self.init_bias = uniform(hidden, fan_in=prior_dim)
        self.weight_ih = uniform(3 * hidden, pose_dim + prior_dim, fan_in=hidden)
        self.bias_ih = uniform(3 * hidden, fan_in=hidden)
        self.weight_hh = uniform(3 * hidden, hidden, fan_in=hidden)
        self.bias_hh = uniform(3 * hidden, fan_in=hidden)
        self.head_weight = uniform(pose_dim, hidden, fan_in=hidden)
        self.head_bias = uniform(pose_dim, fan_in=hidden)
        # (key, weights) of bone_row_weights, kept for predictions; not part of the state.
        self._bone_rows: tuple[tuple[tuple[int, int, int], ...], tuple[Tensor, ...]] | None = None

    def bone_row_weights(self, projection: BodyProjection, pose_weight: Tensor, head_weight: Tensor,
                         head_bias: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """:meth:`BodyProjection.in_bone_rows` of the bank's ``pose_weight (N, P, 3H)``,
        ``head_weight (N, H, P)`` and ``head_bias (N, 1, P)``.

        They depend on the parameters and the projection's buffers only, so without autograd
        or autocast (a prediction) they are computed once and kept until one of those tensors
        changes in place (as an optimiser step or ``load_state_dict`` does) or is replaced (as
        ``.to()`` does). The products took 16% of the roll-out's time at batch 1 (measured,
        one thread); the futures are the same to the bit.
        """
        sources = (self.weight_ih, self.head_weight, self.head_bias, *projection.buffers())
        cacheable = fused_inference(pose_weight.device.type) and not torch.jit.is_tracing()
        key = tuple((id(t), t.data_ptr(), t._version) for t in sources) if cacheable else None
        if key is not None and self._bone_rows is not None and self._bone_rows[0] == key:
            return self._bone_rows[1]
        weights = projection.in_bone_rows(pose_weight, head_weight, head_bias)
        if key is not None:
            self._bone_rows = (key, weights)
        return weights

    def forward(
        self,
        prior: Tensor,
        last_pose: Tensor,
        steps: int,
        teacher: Tensor | None = None,
        feed_teacher: Tensor | None = None,
        projection: BodyProjection | None = None,
        lengths: Tensor | None = None,
    ) -> Tensor:
        """Roll out ``steps`` poses for ``M`` sequences of each of the ``N`` generators.

        prior ``(N, M, Z)``; last_pose ``(N, M, P)``; teacher ``(N, M, steps, P)`` and
        feed_teacher ``(N, M, steps - 1)`` bool, ``lengths (N, M, J-1)``: as for
        :meth:`PoseGenerator.forward`. Returns ``(N, M, steps, P)``.
        """
        pose_weight, prior_weight = self.weight_ih.split(
            [self.pose_dim, self.weight_ih.shape[-1] - self.pose_dim], dim=-1)
        pose_weight = pose_weight.transpose(1, 2)  # (N, P, 3H)
        weight_hh = self.weight_hh.transpose(1, 2)  # (N, H, 3H)
        bias_hh = self.bias_hh[:, None]  # (N, 1, 3H)
        head_weight = self.head_weight.transpose(1, 2)  # (N, H, P)
        head_bias = self.head_bias[:, None]  # (N, 1, P)
        # As in PoseGenerator: the prior's share of the input gates is the same every step.
        prior_gates = torch.baddbmm(self.bias_ih[:, None], prior, prior_weight.transpose(1, 2))
        h = torch.tanh(torch.baddbmm(self.init_bias[:, None], prior,
                                     self.init_weight.transpose(1, 2)))  # (N, M, H)
        previous = last_pose  # (N, M, P)
        project = None
        centre = None
        exporting = torch.onnx.is_in_onnx_export()
        if projection is not None:  # the steps carry bone rows in metres (BodyProjection)
            centre, pose_weight, head_weight, head_bias = self.bone_row_weights(
                projection, pose_weight, head_weight, head_bias)
            previous, teacher, project = projection.bone_row_inputs(previous, teacher, lengths)
            if exporting:
                # (previous - centre) @ W = previous @ W - centre @ W: one subtraction before
                # the steps instead of one a step. Exported only, in float32; under bfloat16
                # the two large terms that cancel cost the centring's precision
                # (BodyProjection.in_bone_rows), and in eager float32 it moved the futures by
                # up to 9e-6 m for 3% of the roll-out's time (measured).
                prior_gates = prior_gates - (centre @ pose_weight)[:, None]
                centre = None
        outputs = []
        hidden = h.shape[-1]
        # torch's ONNX lerp is nine nodes (a Where between two formulas), the same blend
        # written out three: 5% off the exported model's latency (benchmarks/latency.py).
        for t in range(steps):
            # torch's GRU cell in six operations after the two products: the reset and update
            # gates share one sum and one sigmoid, and (1 - z) n + z h is one lerp.
            inputs = previous if centre is None else previous - centre
            input_gates = torch.baddbmm(prior_gates, inputs, pose_weight)  # (N, M, 3H)
            hidden_gates = torch.baddbmm(bias_hh, h, weight_hh)  # (N, M, 3H)
            reset, update = torch.sigmoid(input_gates[..., :2 * hidden]
                                          + hidden_gates[..., :2 * hidden]).chunk(2, -1)
            candidate = torch.tanh(torch.addcmul(input_gates[..., 2 * hidden:], reset,
                                                 hidden_gates[..., 2 * hidden:]))
            if exporting:
                h = candidate + update * (h - candidate)
            else:
                h = torch.lerp(candidate, h, update)
            previous = previous + torch.baddbmm(head_bias, h, head_weight)
            if project is not None:
                previous = project(previous)
            outputs.append(previous)
            if feed_teacher is not None and t + 1 < steps:
                previous = torch.where(feed_teacher[:, :, t, None], teacher[:, :, t], previous)
        future = torch.stack(outputs, dim=2)  # (N, M, steps, P)
        return future if projection is None else projection.pose_rows(future)


class PoseModule(nn.Module):
    """Transformer encoder -> latent ``l_E`` -> ``N`` learned priors -> ``N`` GRU roll-outs."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.encoder = SequenceEncoder(
            in_dim=config.pose_dim,
            d_model=config.d_model,
            max_len=config.observed_frames,
            num_layers=config.num_layers,
            num_heads=config.num_heads,
            feedforward_dim=config.feedforward_dim,
            dropout=config.dropout,
        )
        # z = f(l_E): a deterministic map from the flattened encoding to N priors. The raw
        # observed poses join the encoding: the encoder's layer norms rescale every frame, which
        # hides how fast the body moves.
        self.to_priors = nn.Sequential(
            nn.Linear(config.observed_frames * (config.d_model + config.pose_dim
                                                + (3 if config.pose_sees_hip else 0)), config.gru_hidden),
            nn.ReLU(),
            nn.Linear(config.gru_hidden, config.num_samples * config.prior_dim),
        )
        sizes = dict(pose_dim=config.pose_dim, prior_dim=config.prior_dim, hidden=config.gru_hidden)
        if config.share_generators:
            self.generators = nn.ModuleList([PoseGenerator(**sizes)])
        else:
            self.bank = GeneratorBank(count=config.num_samples, **sizes)
        self.projection = BodyProjection(config.parents) if config.projects_bones else None

    def _projector(self, observed_pose: Tensor, repeats: int = 1) -> dict[str, Tensor | BodyProjection | None]:
        """The keywords of :meth:`PoseGenerator.forward` that project every frame onto the
        observed bone lengths, for roll-outs of ``repeats`` sequences per history (none when
        the poses are free)."""
        if self.projection is None:
            return {}
        lengths = self.projection.lengths(observed_pose).repeat_interleave(repeats, dim=0)
        return {"projection": self.projection, "lengths": lengths}

    def priors(self, observed_pose: Tensor, observed_hip: Tensor | None = None) -> Tensor:
        """observed_pose ``(B, T_obs, P)``, observed_hip ``(B, T_obs, 3)`` (read only with
        ``pose_sees_hip``) -> ``(B, N, prior_dim)``: the priors ``z = f(l_E)``."""
        encoded = self.encoder(observed_pose).flatten(1)  # (B, T_obs * d)
        parts = [encoded, observed_pose.flatten(1)]
        if self.config.pose_sees_hip:
            if observed_hip is None:
                raise ValueError("ModelConfig.pose_sees_hip: the pose module needs observed_hip")
            parts.append(observed_hip.flatten(1))
        latent = torch.cat(parts, dim=1)  # l_E: (B, T_obs * (d + P [+ 3]))
        return self.to_priors(latent).view(-1, self.config.num_samples, self.config.prior_dim)

    def forward(self, observed_pose: Tensor, observed_hip: Tensor | None = None) -> Tensor:
        """observed_pose ``(B, T_obs, P)``, observed_hip ``(B, T_obs, 3)`` (read only with
        ``pose_sees_hip``) -> ``(B, N, T_pred, P)``: the N free-running roll-outs."""
        cfg = self.config
        batch = observed_pose.shape[0]
        priors = self.priors(observed_pose, observed_hip)  # (B, N, Z)
        last_pose = observed_pose[:, -1]  # (B, P)
        if cfg.share_generators:
            flat = self.generators[0](
                priors.reshape(batch * cfg.num_samples, cfg.prior_dim),
                last_pose.repeat_interleave(cfg.num_samples, dim=0),
                cfg.predicted_frames,
                **self._projector(observed_pose, cfg.num_samples),
            )  # (B * N, T_pred, P)
            return flat.view(batch, cfg.num_samples, cfg.predicted_frames, cfg.pose_dim)
        samples = cfg.num_samples
        project = self._projector(observed_pose)
        if project:
            project["lengths"] = project["lengths"].expand(samples, -1, -1)  # (N, B, J-1)
        rollouts = self.bank(priors.transpose(0, 1), last_pose.expand(samples, -1, -1),
                             cfg.predicted_frames, **project)  # (N, B, T_pred, P)
        return rollouts.transpose(0, 1)

    def rollout_teacher_forced(
        self,
        observed_pose: Tensor,
        teacher_pose: Tensor,
        sample_index: Tensor,
        *,
        ratio: float,
        generator: torch.Generator | None = None,
        draws: Tensor | None = None,
        observed_hip: Tensor | None = None,
    ) -> Tensor:
        """Roll out one sample per batch item with teacher forcing.

        observed_pose ``(B, T_obs, P)``; teacher_pose ``(B, T_pred, P)``, the ground truth;
        sample_index ``(B,)`` long, the sample to roll out for each item (the best one, Γ).
        At every step after the first, each item independently (Bernoulli(``ratio``)) gets the
        ground-truth previous frame instead of its own prediction. ``ratio=0`` reproduces
        ``forward(observed_pose, observed_hip)[b, sample_index[b]]``. The coin flips are
        ``draws < ratio`` for uniform ``draws (B, T_pred - 1)``, drawn from ``generator``
        unless given (a distributed run draws them for the whole global batch). observed_hip
        ``(B, T_obs, 3)`` is read only with ``pose_sees_hip``. Returns ``(B, T_pred, P)``.
        """
        if not 0.0 <= ratio <= 1.0:
            raise ValueError(f"teacher forcing ratio must be in [0, 1], got {ratio!r}")
        batch = observed_pose.shape[0]
        steps = self.config.predicted_frames
        priors = self.priors(observed_pose, observed_hip)  # (B, N, Z)
        rows = torch.arange(batch, device=priors.device)
        prior = priors[rows, sample_index]  # (B, Z)
        last_pose = observed_pose[:, -1]  # (B, P)
        if draws is None:
            draw_device = observed_pose.device if generator is None else generator.device
            draws = torch.rand(batch, steps - 1, generator=generator, device=draw_device)
        check_shape("draws", draws, (batch, steps - 1))
        feed_teacher = (draws < ratio).to(observed_pose.device)  # (B, T_pred - 1)
        if self.config.share_generators:
            return self.generators[0](prior, last_pose, steps, teacher_pose, feed_teacher,
                                      **self._projector(observed_pose))
        # History b by generator sample_index[b]: the histories are grouped by generator into
        # N groups of G rows (G: the largest group; the other groups' spare rows repeat history
        # 0 and are not read), so that one batched roll-out serves them all.
        samples = self.config.num_samples
        counts = torch.bincount(sample_index, minlength=samples)  # (N,)
        rows = int(counts.max())
        order = torch.argsort(sample_index, stable=True)  # (B,) histories by generator
        start = torch.cumsum(counts, 0) - counts  # (N,) the first of each generator in order
        generator_of = sample_index[order]
        slot = generator_of * rows + torch.arange(batch, device=order.device) - start[generator_of]
        history_of_slot = order.new_zeros(samples * rows).index_copy_(0, slot, order)  # (N * G,)

        def grouped(tensor: Tensor) -> Tensor:
            return tensor[history_of_slot].view(samples, rows, *tensor.shape[1:])

        project = self._projector(observed_pose)
        if project:
            project["lengths"] = grouped(project["lengths"])  # (N, G, J-1)
        rollouts = self.bank(grouped(prior), grouped(last_pose), steps, grouped(teacher_pose),
                             grouped(feed_teacher), **project)  # (N, G, T_pred, P)
        return rollouts.flatten(0, 1)[slot[torch.argsort(order)]]


class HipModule(nn.Module):
    """Predicts the hip trajectory of each given pose sequence from the observed hip history.

    ``l_H``: a transformer encoder over the observed hip, flattened (``T_obs * sigma``) and
    projected to ``sigma``. ``l_P,i``: a second transformer encoder over one future pose
    sequence, one ``sigma`` vector per future frame. A GRU cell steps through the future,
    reading ``concat(l_P,i, l_H, previous hip)`` and adding a residual to the previous hip.
    Without the pose encoder (HipOnly), a learned step embedding takes the place of ``l_P,i``.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        sigma = config.hip_d_model
        encoder_sizes = dict(
            d_model=sigma,
            num_layers=config.num_layers,
            num_heads=config.num_heads,
            feedforward_dim=config.feedforward_dim,
            dropout=config.dropout,
        )
        self.history_encoder = SequenceEncoder(
            in_dim=3, max_len=config.observed_frames, **encoder_sizes
        )
        # As in the pose module, the raw observed hip joins its encoding, so that its speed
        # survives the encoder's layer norms (without it the module fell behind constant velocity).
        self.history_projection = nn.Linear(config.observed_frames * (sigma + 3), sigma)
        if config.use_pose_for_hip:
            self.pose_encoder = SequenceEncoder(
                in_dim=config.pose_dim, max_len=config.predicted_frames, **encoder_sizes
            )
        else:
            self.step_embedding = nn.Parameter(0.02 * torch.randn(config.predicted_frames, sigma))
        self.init_hidden = nn.Linear(sigma, config.hip_gru_hidden)
        self.cell = nn.GRUCell(2 * sigma + 3, config.hip_gru_hidden)
        self.head = nn.Linear(config.hip_gru_hidden, 3)

    def forward(self, observed_hip: Tensor, future_pose: Tensor) -> Tensor:
        """observed_hip ``(B, T_obs, 3)``, future_pose ``(B, K, T_pred, P)`` ->
        ``(B, K, T_pred, 3)``. HipOnly returns one trajectory expanded (a view) over ``K``."""
        cfg = self.config
        batch, samples = future_pose.shape[:2]
        sigma = cfg.hip_d_model
        encoded = self.history_encoder(observed_hip).flatten(1)  # (B, T_obs * sigma)
        history = self.history_projection(torch.cat([encoded, observed_hip.flatten(1)], 1))  # l_H: (B, sigma)
        last_hip = observed_hip[:, -1]  # (B, 3)
        if cfg.use_pose_for_hip:
            # Every pose sample gets its own trajectory: batch the B * K sequences.
            frames = self.pose_encoder(future_pose.flatten(0, 1))  # l_P: (B * K, T_pred, sigma)
            history = history.repeat_interleave(samples, dim=0)  # (B * K, sigma)
            last_hip = last_hip.repeat_interleave(samples, dim=0)  # (B * K, 3)
        else:
            # HipOnly: the trajectory ignores the pose, so it is the same for all K samples.
            frames = self.step_embedding.expand(batch, -1, -1)  # (B, T_pred, sigma)
        h = torch.tanh(self.init_hidden(history))
        # The GRU reads concat(l_P,t, l_H, previous hip). All but the previous hip are known
        # before the loop: their share of the input gates is one product over all steps,
        # passed to each step's torch.gru_cell as its input bias.
        cell = self.cell
        frame_weight, history_weight, hip_weight = cell.weight_ih.split([sigma, sigma, 3], dim=1)
        step_gates = (frames.transpose(0, 1) @ frame_weight.t()
                      + torch.addmm(cell.bias_ih, history, history_weight.t()))  # (T_pred, M, 3H)
        hip_weight = hip_weight.contiguous()  # (3H, 3)
        head_weight = self.head.weight.t().contiguous()  # (H, 3)
        weight_hh, bias_hh, head_bias = cell.weight_hh, cell.bias_hh, self.head.bias
        previous = last_hip
        outputs = []
        for gates in step_gates.unbind(0):  # (M, 3H) each
            h = torch.gru_cell(previous, h, hip_weight, weight_hh, gates, bias_hh)
            previous = previous + torch.addmm(head_bias, h, head_weight)  # (M, 3)
            outputs.append(previous)
        hip = torch.stack(outputs, dim=1)  # (B * K or B, T_pred, 3)
        if cfg.use_pose_for_hip:
            return hip.view(batch, samples, cfg.predicted_frames, 3)
        return hip[:, None].expand(-1, samples, -1, -1)


class DMMGAN(nn.Module):
    """The DMMGAN generator: N diverse future poses, then a hip trajectory for each."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.pose_module = PoseModule(config)
        self.hip_module = HipModule(config)
        if config.hip_mirror and not config.mirror_order:
            raise ValueError("ModelConfig.hip_mirror needs the skeleton's left/right pairs "
                             "(mirror_order)")
        self.mirror: NormalisedMirror | None = None  # hip_mirror's map, from use_statistics

    def use_statistics(self, stats: Mapping[str, Tensor]) -> None:
        """Give the model the normalisation it works in (``pose_mean``, ``pose_std``, and
        ``hip_mean``, ``hip_std`` for ``hip_mirror``), which the bone projection needs to
        measure lengths in metres and ``hip_mirror`` to mirror a window. A no-op for free
        poses without ``hip_mirror``."""
        if self.pose_module.projection is not None:
            self.pose_module.projection.use_statistics(stats)
        if self.config.hip_mirror:
            self.mirror = NormalisedMirror.build(stats, self.config.mirror_order)

    def forward(self, observed_pose: Tensor, observed_hip: Tensor) -> tuple[Tensor, Tensor]:
        """observed_pose ``(B, T_obs, P)``, observed_hip ``(B, T_obs, 3)`` ->
        pose ``(B, N, T_pred, P)``, hip ``(B, N, T_pred, 3)``."""
        self._check_observed(observed_pose, observed_hip)
        pose = self.pose_module(observed_pose, observed_hip)
        hip_input = pose.detach() if self.config.detach_pose_for_hip else pose
        if self.config.hip_mirror and not self.training:
            return pose, self._mirror_mean(observed_hip, hip_input)
        return pose, self.hip_module(observed_hip, hip_input)

    def _mirror_mean(self, observed_hip: Tensor, future_pose: Tensor) -> Tensor:
        """The hip module's trajectories for ``observed_hip (B, T_obs, 3)`` and ``future_pose
        (B, N, T_pred, P)``, averaged on the floor plane with its trajectories for their mirror
        image, mirrored back (``hip_mirror``): ``(B, N, T_pred, 3)``. Both in one batch."""
        if self.mirror is None:
            raise RuntimeError("hip_mirror needs the normalisation: call use_statistics first "
                               "(a Predictor does)")
        mirror = self.mirror
        hip, other = self.hip_module(torch.cat([observed_hip, mirror.hip(observed_hip)]),
                                     torch.cat([future_pose, mirror.pose(future_pose)])).chunk(2)
        other = mirror.hip(other)
        return torch.cat([(hip[..., :2] + other[..., :2]) / 2, hip[..., 2:]], dim=-1)

    def predict_hip(self, observed_hip: Tensor, future_pose: Tensor) -> Tensor:
        """observed_hip ``(B, T_obs, 3)``, future_pose ``(B, K, T_pred, P)`` ->
        ``(B, K, T_pred, 3)``.

        For example the ground-truth future pose with ``K = 1``. The pose is used as given
        (not detached).
        """
        cfg = self.config
        check_shape("observed_hip", observed_hip, (None, cfg.observed_frames, 3))
        expected = (observed_hip.shape[0], None, cfg.predicted_frames, cfg.pose_dim)
        check_shape("future_pose", future_pose, expected)
        return self.hip_module(observed_hip, future_pose)

    def rollout_teacher_forced(
        self,
        observed_pose: Tensor,
        teacher_pose: Tensor,
        sample_index: Tensor,
        *,
        ratio: float,
        generator: torch.Generator | None = None,
        draws: Tensor | None = None,
        observed_hip: Tensor | None = None,
    ) -> Tensor:
        """Teacher-forced pose roll-out of one sample per item, see
        :meth:`PoseModule.rollout_teacher_forced`. observed_pose ``(B, T_obs, P)``,
        teacher_pose ``(B, T_pred, P)``, sample_index ``(B,)``, observed_hip ``(B, T_obs, 3)``
        (read only with ``pose_sees_hip``) -> ``(B, T_pred, P)``."""
        cfg = self.config
        batch = observed_pose.shape[0]
        check_shape("observed_pose", observed_pose, (None, cfg.observed_frames, cfg.pose_dim))
        check_shape("teacher_pose", teacher_pose, (batch, cfg.predicted_frames, cfg.pose_dim))
        check_shape("sample_index", sample_index, (batch,))
        return self.pose_module.rollout_teacher_forced(
            observed_pose, teacher_pose, sample_index, ratio=ratio, generator=generator,
            draws=draws, observed_hip=observed_hip)

    def _check_observed(self, observed_pose: Tensor, observed_hip: Tensor) -> None:
        cfg = self.config
        check_shape("observed_pose", observed_pose, (None, cfg.observed_frames, cfg.pose_dim))
        check_shape("observed_hip", observed_hip, (observed_pose.shape[0], cfg.observed_frames, 3))


class Critic(nn.Module):
    """Conditional WGAN-GP critic over full motions (pose and hip, ``P + 3`` features a frame).

    The observed history and the (real or generated) future are concatenated along time; a
    learned segment embedding marks which frames are observed, a sinusoidal encoding gives
    their position, a transformer encoder mixes them and the mean over frames is mapped to one
    unbounded score. Layer norm only, no batch norm, as the gradient penalty is per sample.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        total = config.observed_frames + config.predicted_frames
        self.encoder = SequenceEncoder(
            in_dim=config.motion_dim,
            d_model=config.critic_d_model,
            max_len=total,
            num_layers=config.critic_layers,
            num_heads=config.num_heads,
            feedforward_dim=config.feedforward_dim,
            dropout=config.critic_dropout,
        )
        self.segment = nn.Embedding(2, config.critic_d_model)  # 0: observed, 1: future
        segment_ids = (torch.arange(total) >= config.observed_frames).long()
        self.register_buffer("segment_ids", segment_ids, persistent=False)  # (T_obs + T_pred,)
        self.score = nn.Linear(config.critic_d_model, 1)

    def forward(self, observed: Tensor, future: Tensor) -> Tensor:
        """observed ``(B, T_obs, P + 3)``, future ``(B, T_pred, P + 3)`` -> scores ``(B,)``."""
        cfg = self.config
        check_shape("observed", observed, (None, cfg.observed_frames, cfg.motion_dim))
        check_shape("future", future, (observed.shape[0], cfg.predicted_frames, cfg.motion_dim))
        motion = torch.cat([observed, future], dim=1)  # (B, T_obs + T_pred, P + 3)
        # The gradient penalty differentiates the critic twice; the fused attention kernels
        # have no double backward, the math one has.
        with sdpa_kernel(SDPBackend.MATH):
            h = self.encoder(motion, self.segment(self.segment_ids))  # (B, T, d)
        return self.score(h.mean(dim=1)).squeeze(-1)
