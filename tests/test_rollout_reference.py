"""The model's fast roll-outs give the futures of a plain step-by-step reference.

The reference below is the roll-out written the straightforward way (one ``nn.GRUCell`` call
per step on the concatenated input, the head, then the bone projection as directions times
lengths through the chain, with einsums): what the model computed before its roll-outs were
restructured for speed. A speed-up must not change the predictions: the same weights give
the same futures to within 1e-5 m. The reference runs in float64, on a float64 copy of the
model: float32 roundings grow along a 20-step roll-out, and two float32 versions that round
differently can each be within the tolerance of the exact futures and not of each other.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from dmmgan.model import DMMGAN, ModelConfig, PoseGenerator
from dmmgan.predict import Predictor, decode_future
from dmmgan.protocols import get_protocol
from dmmgan.representation import Normalizer
from dmmgan.skeleton import H36M_17
from dmmgan.synthetic import generate_synthetic_archive

pytestmark = pytest.mark.usefixtures("single_thread")

TOLERANCE_METRES = 1e-5
SIZES = dict(d_model=32, num_heads=2, num_layers=1, feedforward_dim=64, prior_dim=16,
             gru_hidden=48, hip_d_model=16, hip_gru_hidden=32, dropout=0.0)


def reference_projection(pose, lengths, parents, mean, std):
    """Normalised ``pose (M, P)`` -> the normalised body with bone lengths ``lengths (M, J-1)``."""
    count = len(parents) - 1
    difference = torch.eye(count, dtype=pose.dtype)
    for child, parent in enumerate(parents[1:]):
        if parent > 0:
            difference[child, parent - 1] = -1.0
    joints = (pose * std + mean).unflatten(-1, (-1, 3))
    bones = torch.einsum("ij,...jk->...ik", difference, joints)
    direction = bones / torch.linalg.vector_norm(bones, dim=-1, keepdim=True).clamp_min(1e-6)
    rebuilt = torch.einsum("ij,...jk->...ik", torch.linalg.inv(difference), direction * lengths[..., None])
    return (rebuilt.flatten(-2) - mean) / std


def reference_lengths(observed_pose, parents, mean, std):
    """Normalised ``(B, T_obs, P)`` -> the mean bone lengths ``(B, J-1)``, metres."""
    joints = torch.cat([observed_pose.new_zeros(*observed_pose.shape[:2], 1, 3),
                        (observed_pose * std + mean).unflatten(-1, (-1, 3))], dim=2)
    bones = torch.stack([joints[:, :, child] - joints[:, :, parent]
                         for child, parent in enumerate(parents) if parent >= 0], dim=2)
    return torch.linalg.vector_norm(bones, dim=-1).mean(dim=1)


def bank_generator(bank, n):
    """Generator ``n`` of a :class:`~dmmgan.model.GeneratorBank` as torch's layers
    (``nn.Linear``, ``nn.GRUCell``, ``nn.Linear``) holding its weights."""
    count, hidden, prior_dim = bank.init_weight.shape
    pose_dim = bank.head_weight.shape[1]
    generator = PoseGenerator(pose_dim=pose_dim, prior_dim=prior_dim, hidden=hidden).to(bank.init_weight.dtype)
    with torch.no_grad():
        for layer, names in ((generator.init_hidden, ("init_weight", "init_bias")),
                             (generator.head, ("head_weight", "head_bias"))):
            layer.weight.copy_(getattr(bank, names[0])[n])
            layer.bias.copy_(getattr(bank, names[1])[n])
        for name in ("weight_ih", "bias_ih", "weight_hh", "bias_hh"):
            getattr(generator.cell, name).copy_(getattr(bank, name)[n])
    return generator


def reference_generator(generator, prior, last_pose, steps, project, teacher=None, feed=None):
    """``(M, Z)``, ``(M, P)`` -> ``(M, steps, P)``, one GRUCell call a step."""
    h = torch.tanh(generator.init_hidden(prior))
    previous, outputs = last_pose, []
    for t in range(steps):
        h = generator.cell(torch.cat([previous, prior], dim=-1), h)
        previous = previous + generator.head(h)
        if project is not None:
            previous = project(previous)
        outputs.append(previous)
        if feed is not None and t + 1 < steps:
            previous = torch.where(feed[:, t, None], teacher[:, t], previous)
    return torch.stack(outputs, dim=1)


def reference_forward(model: DMMGAN, observed_pose, observed_hip, stats):
    """The model's ``forward``, the plain way: pose ``(B, N, T, P)``, hip ``(B, N, T, 3)``."""
    cfg = model.config
    batch, samples = observed_pose.shape[0], cfg.num_samples
    pose_module, hip_module = model.pose_module, model.hip_module
    priors = pose_module.priors(observed_pose)  # (B, N, Z)

    def projector(observed, repeats):
        if not cfg.projects_bones:
            return None
        lengths = reference_lengths(observed, cfg.parents, stats["pose_mean"], stats["pose_std"])
        lengths = lengths.repeat_interleave(repeats, dim=0)
        return lambda pose: reference_projection(pose, lengths, cfg.parents, stats["pose_mean"],
                                                 stats["pose_std"])

    if cfg.share_generators:
        pose = reference_generator(
            pose_module.generators[0], priors.flatten(0, 1),
            observed_pose[:, -1].repeat_interleave(samples, dim=0), cfg.predicted_frames,
            projector(observed_pose, samples)).view(batch, samples, cfg.predicted_frames, -1)
    else:
        pose = torch.stack([reference_generator(bank_generator(pose_module.bank, n), priors[:, n],
                                                observed_pose[:, -1], cfg.predicted_frames,
                                                projector(observed_pose, 1))
                            for n in range(samples)], dim=1)

    encoded = hip_module.history_encoder(observed_hip).flatten(1)
    history = hip_module.history_projection(torch.cat([encoded, observed_hip.flatten(1)], 1))
    last_hip = observed_hip[:, -1]
    if cfg.use_pose_for_hip:
        frames = hip_module.pose_encoder(pose.flatten(0, 1))
        history = history.repeat_interleave(samples, dim=0)
        last_hip = last_hip.repeat_interleave(samples, dim=0)
    else:
        frames = hip_module.step_embedding.expand(batch, -1, -1)
    h = torch.tanh(hip_module.init_hidden(history))
    previous, outputs = last_hip, []
    for t in range(cfg.predicted_frames):
        h = hip_module.cell(torch.cat([frames[:, t], history, previous], dim=-1), h)
        previous = previous + hip_module.head(h)
        outputs.append(previous)
    hip = torch.stack(outputs, dim=1)
    hip = (hip.view(batch, samples, cfg.predicted_frames, 3) if cfg.use_pose_for_hip
           else hip[:, None].expand(-1, samples, -1, -1))
    return pose, hip


def random_stats(config: ModelConfig, generator: torch.Generator) -> dict[str, torch.Tensor]:
    """Plausible normalisation statistics: a rest pose of 0.1-0.5 m offsets, 5-20 cm spreads."""
    pose_mean = (torch.rand(config.pose_dim, generator=generator) - 0.5)
    return {"pose_mean": pose_mean,
            "pose_std": 0.05 + 0.15 * torch.rand(config.pose_dim, generator=generator),
            "hip_mean": torch.zeros(3), "hip_std": torch.tensor([0.3, 0.3, 0.05])}


def in_float64(model: DMMGAN, stats: dict[str, torch.Tensor]
               ) -> tuple[DMMGAN, dict[str, torch.Tensor]]:
    """A float64 copy of ``model`` and of the statistics, the copy told the statistics."""
    exact_stats = {name: value.double() for name, value in stats.items()}
    exact = copy.deepcopy(model).double()
    exact.use_statistics(exact_stats)
    return exact, exact_stats


CONFIGS = {
    "paper-sizes-17-joints": dict(),
    "free-poses": dict(bone_lengths="free"),
    "separate-generators": dict(share_generators=False),
    "hip-only": dict(use_pose_for_hip=False),
}


@pytest.mark.parametrize("overrides", CONFIGS.values(), ids=CONFIGS.keys())
def test_the_rollouts_match_the_step_by_step_reference(overrides: dict) -> None:
    torch.manual_seed(0)
    config = ModelConfig(**SIZES, num_samples=4, parents=H36M_17.parents, **overrides)
    model = DMMGAN(config).eval()
    generator = torch.Generator().manual_seed(1)
    stats = random_stats(config, generator)
    model.use_statistics(stats)
    # Perturb the weights so that the residual steps are large (fresh heads are near zero).
    with torch.no_grad():
        for parameter in model.parameters():
            parameter.add_(0.05 * torch.randn(parameter.shape, generator=generator))
    observed_pose = torch.randn(3, config.observed_frames, config.pose_dim, generator=generator)
    observed_hip = torch.randn(3, config.observed_frames, 3, generator=generator)
    with torch.inference_mode():
        pose, hip = model(observed_pose, observed_hip)
        joints = decode_future(pose, hip, torch.zeros(3, 3), stats)  # (B, N, T, J, 3) metres
        exact, exact_stats = in_float64(model, stats)
        ref_pose, ref_hip = reference_forward(exact, observed_pose.double(), observed_hip.double(),
                                              exact_stats)
        expected = decode_future(ref_pose, ref_hip, torch.zeros(3, 3, dtype=torch.float64), exact_stats)
    assert joints.shape == (3, 4, config.predicted_frames, 17, 3)
    error = (joints.double() - expected).abs().max().item()
    # float32 rounds relative to the size of its numbers: these perturbed weights send the
    # futures up to 8 m from the origin, where 1e-5 m is about ten float32 steps, and 20
    # steps of a roll-out add them up. The tolerance grows with that size (a trained model's
    # futures stay within a metre or two; the predictor test below keeps 1e-5 m).
    tolerance = TOLERANCE_METRES * max(1.0, expected.abs().max().item())
    assert error < tolerance, f"fast roll-out differs from the reference by {error:.2e} m"


@pytest.mark.parametrize("share_generators", [True, False])
def test_teacher_forced_rollouts_match_the_reference(share_generators: bool) -> None:
    torch.manual_seed(0)
    config = ModelConfig(**SIZES, num_samples=3, parents=H36M_17.parents,
                         share_generators=share_generators)
    model = DMMGAN(config).eval()
    stats = random_stats(config, torch.Generator().manual_seed(2))
    model.use_statistics(stats)
    observed_pose = torch.randn(6, config.observed_frames, config.pose_dim)
    teacher = torch.randn(6, config.predicted_frames, config.pose_dim)
    index = torch.tensor([0, 2, 1, 1, 0, 2])
    with torch.inference_mode():
        forced = model.rollout_teacher_forced(observed_pose, teacher, index, ratio=0.5,
                                              generator=torch.Generator().manual_seed(3))
        feed = torch.rand(6, config.predicted_frames - 1, generator=torch.Generator().manual_seed(3)) < 0.5
        prior = model.pose_module.priors(observed_pose)[torch.arange(6), index]
        lengths = reference_lengths(observed_pose, config.parents, stats["pose_mean"], stats["pose_std"])
        def rollout(generator, rows):
            return reference_generator(
                generator, prior[rows], observed_pose[rows, -1], config.predicted_frames,
                lambda pose: reference_projection(pose, lengths[rows], config.parents,
                                                  stats["pose_mean"], stats["pose_std"]),
                teacher[rows], feed[rows])

        if share_generators:
            expected = rollout(model.pose_module.generators[0], slice(None))
        else:  # history b by generator index[b] of the bank
            expected = torch.cat([rollout(bank_generator(model.pose_module.bank, int(n)), slice(b, b + 1))
                                  for b, n in enumerate(index)])
    metres = ((forced - expected) * stats["pose_std"]).abs().max().item()
    assert 0 < feed.float().mean() < 1 and metres < TOLERANCE_METRES


def test_the_predictor_matches_the_reference_on_global_histories() -> None:
    """End to end, through the predictor's float64 origin handling."""
    torch.manual_seed(0)
    protocol = get_protocol("dmmgan")
    config = ModelConfig(**SIZES, parents=H36M_17.parents)
    model = DMMGAN(config).eval()
    rng = np.random.default_rng(0)
    normalizer = Normalizer(
        pose_mean=(rng.uniform(-0.5, 0.5, config.pose_dim)).astype(np.float32),
        pose_std=rng.uniform(0.05, 0.2, config.pose_dim).astype(np.float32),
        hip_mean=np.zeros(3, np.float32), hip_std=np.array([0.3, 0.3, 0.05], np.float32))
    predictor = Predictor(model=model, normalizer=normalizer, protocol=protocol, skeleton=H36M_17)
    walk = next(iter(generate_synthetic_archive(subjects=("S9",), sequences_per_subject=1,
                                                 frames=200).values()))[::protocol.frame_step]
    history = np.stack([walk[start:start + protocol.observed_frames] for start in (0, 7, 19, 30)])
    history = (history + [2.0, -1.0, 0.0]).astype(np.float32)  # away from the origin
    joints = predictor(history).joints  # (4, N, T, J, 3)
    stats = predictor.stats
    with torch.inference_mode():
        local = torch.from_numpy((history - history[:, -1:, :1]).astype(np.float32))
        pose, hip = reference_forward(model, *predictor.encode(local), stats)
        expected = decode_future(pose, hip, local[:, -1, 0], stats).numpy() + history[:, -1:, :1][:, None]
    np.testing.assert_allclose(joints, expected, atol=TOLERANCE_METRES, rtol=0)


def test_the_reference_can_tell_a_changed_rollout_apart() -> None:
    """The comparison can fail: one changed head bias moves the futures far beyond 1e-5 m."""
    torch.manual_seed(0)
    config = ModelConfig(**SIZES, num_samples=2, parents=H36M_17.parents)
    model = DMMGAN(config).eval()
    stats = random_stats(config, torch.Generator().manual_seed(4))
    model.use_statistics(stats)
    observed_pose, observed_hip = torch.randn(2, 5, config.pose_dim), torch.randn(2, 5, 3)
    with torch.inference_mode():
        expected = decode_future(*reference_forward(model, observed_pose, observed_hip, stats),
                                 torch.zeros(2, 3), stats)
        model.pose_module.generators[0].head.bias[0] += 1e-3
        changed = decode_future(*model(observed_pose, observed_hip), torch.zeros(2, 3), stats)
    assert (changed - expected).abs().max() > 10 * TOLERANCE_METRES

