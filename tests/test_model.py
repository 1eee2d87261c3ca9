"""Shapes, teacher forcing, gradients and a tiny overfit of the DMMGAN networks."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from dmmgan.losses import best_of_n_loss, best_sample_index, critic_loss, gradient_penalty
from dmmgan.model import DMMGAN, Critic, ModelConfig


pytestmark = pytest.mark.usefixtures("single_thread")


@pytest.fixture(autouse=True)
def seed() -> None:
    torch.manual_seed(0)


TINY = dict(
    d_model=16, num_heads=2, num_layers=1, feedforward_dim=32, prior_dim=8, gru_hidden=32,
    hip_d_model=8, hip_gru_hidden=16, critic_d_model=16, critic_layers=1, dropout=0.0,
)


def tiny_config(**overrides: object) -> ModelConfig:
    return ModelConfig(**{**TINY, "observed_frames": 3, "predicted_frames": 4, **overrides})


def observed(config: ModelConfig, batch: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    generator = torch.Generator().manual_seed(seed)
    pose = torch.randn(batch, config.observed_frames, config.pose_dim, generator=generator)
    hip = torch.randn(batch, config.observed_frames, 3, generator=generator)
    return pose, hip


@pytest.mark.parametrize("num_samples", [1, 3, 10])
@pytest.mark.parametrize("num_joints", [17, 15])
@pytest.mark.parametrize("share_generators", [True, False])
@pytest.mark.parametrize("use_pose_for_hip", [True, False])
def test_output_shapes(
    num_samples: int, num_joints: int, share_generators: bool, use_pose_for_hip: bool
) -> None:
    config = tiny_config(
        num_samples=num_samples, num_joints=num_joints,
        share_generators=share_generators, use_pose_for_hip=use_pose_for_hip,
    )
    model = DMMGAN(config)
    obs_pose, obs_hip = observed(config, batch=2)
    pose, hip = model(obs_pose, obs_hip)
    P = (num_joints - 1) * 3
    assert pose.shape == (2, num_samples, 4, P)
    assert hip.shape == (2, num_samples, 4, 3)
    assert model.predict_hip(obs_hip, torch.randn(2, 1, 4, P)).shape == (2, 1, 4, 3)
    index = torch.tensor([0, num_samples - 1])
    forced = model.rollout_teacher_forced(obs_pose, torch.randn(2, 4, P), index, ratio=0.5)
    assert forced.shape == (2, 4, P)
    critic = Critic(config)
    motion = torch.cat([pose[:, 0], hip[:, 0]], dim=-1)
    history = torch.cat([obs_pose, obs_hip], dim=-1)
    assert critic(history, motion).shape == (2,)


def test_default_protocols_shapes() -> None:
    fifty_hz = ModelConfig(observed_frames=25, predicted_frames=100, num_samples=50)
    protocols = (ModelConfig(), fifty_hz)
    for config in protocols:
        model = DMMGAN(config).eval()
        obs_pose, obs_hip = observed(config, batch=1)
        with torch.inference_mode():
            pose, hip = model(obs_pose, obs_hip)
        assert pose.shape == (1, config.num_samples, config.predicted_frames, 48)
        assert hip.shape == (1, config.num_samples, config.predicted_frames, 3)


@pytest.mark.parametrize("share_generators", [True, False])
def test_batch_items_are_independent(share_generators: bool) -> None:
    config = tiny_config(num_samples=3, share_generators=share_generators)
    model = DMMGAN(config).eval()
    obs_pose, obs_hip = observed(config, batch=3)
    pose, hip = model(obs_pose, obs_hip)
    for b in range(3):
        pose_b, hip_b = model(obs_pose[b : b + 1], obs_hip[b : b + 1])
        torch.testing.assert_close(pose_b[0], pose[b])
        torch.testing.assert_close(hip_b[0], hip[b])


def test_samples_differ_without_random_input() -> None:
    config = tiny_config(num_samples=3)
    model = DMMGAN(config).eval()
    obs_pose, obs_hip = observed(config, batch=1)
    first, second = model(obs_pose, obs_hip), model(obs_pose, obs_hip)
    torch.testing.assert_close(first, second)  # deterministic: the priors are learned
    pose, hip = first
    assert not torch.allclose(pose[0, 0], pose[0, 1])
    assert not torch.allclose(hip[0, 0], hip[0, 1])  # each pose sample gets its own hip


def test_hip_only_ignores_the_pose() -> None:
    config = tiny_config(num_samples=3, use_pose_for_hip=False)
    model = DMMGAN(config).eval()
    obs_pose, obs_hip = observed(config, batch=2)
    _, hip = model(obs_pose, obs_hip)
    torch.testing.assert_close(hip, hip[:, :1].expand_as(hip))
    future = torch.randn(2, 2, 4, config.pose_dim)
    torch.testing.assert_close(model.predict_hip(obs_hip, future), hip[:, :2])


@pytest.mark.parametrize("share_generators", [True, False])
def test_pose_sees_hip(share_generators: bool) -> None:
    """With pose_sees_hip the poses depend on the observed hip trajectory (the paper's pose
    module does not), teacher forcing at ratio 0 still reproduces the free roll-out, and a
    call without the hip is an error."""
    obs_pose, obs_hip = observed(tiny_config(), batch=3)
    moved = obs_hip + torch.tensor([0.3, -0.2, 0.0])
    for sees in (False, True):
        model = DMMGAN(tiny_config(num_samples=3, share_generators=share_generators,
                                   pose_sees_hip=sees)).eval()
        pose, _ = model(obs_pose, obs_hip)
        other, _ = model(obs_pose, moved)
        assert torch.equal(pose, other) is not sees
    index = torch.tensor([2, 0, 1])
    forced = model.rollout_teacher_forced(obs_pose, torch.randn(3, 4, model.config.pose_dim), index,
                                          ratio=0.0, observed_hip=obs_hip)
    torch.testing.assert_close(forced, pose[torch.arange(3), index])
    with pytest.raises(ValueError, match="needs observed_hip"):
        model.pose_module(obs_pose)


@pytest.mark.parametrize("share_generators", [True, False])
def test_teacher_forcing_ratio_zero_reproduces_the_free_rollout(share_generators: bool) -> None:
    config = tiny_config(num_samples=3, share_generators=share_generators)
    model = DMMGAN(config).eval()
    obs_pose, obs_hip = observed(config, batch=3)
    pose, _ = model(obs_pose, obs_hip)
    index = torch.tensor([2, 0, 2])
    teacher = torch.randn(3, 4, config.pose_dim)
    forced = model.rollout_teacher_forced(obs_pose, teacher, index, ratio=0.0)
    torch.testing.assert_close(forced, pose[torch.arange(3), index])


@pytest.mark.parametrize("share_generators", [True, False])
def test_teacher_forcing_ratio_one_feeds_the_ground_truth(share_generators: bool) -> None:
    config = tiny_config(num_samples=3, share_generators=share_generators)
    model = DMMGAN(config).eval()
    obs_pose, _ = observed(config, batch=2)
    index = torch.tensor([1, 2])
    teacher = torch.randn(2, 4, config.pose_dim)
    changed = teacher.clone()
    changed[:, 1] += 1.0  # ground-truth frame 1 is the input of step 2
    forced = model.rollout_teacher_forced(obs_pose, teacher, index, ratio=1.0)
    forced_changed = model.rollout_teacher_forced(obs_pose, changed, index, ratio=1.0)
    torch.testing.assert_close(forced[:, :2], forced_changed[:, :2])  # steps 0 and 1 precede it
    assert not torch.allclose(forced[:, 2:], forced_changed[:, 2:])
    # With zero residuals (heads zeroed), each step outputs exactly the pose it was fed.
    with torch.no_grad():
        if share_generators:
            model.pose_module.generators[0].head.weight.zero_()
            model.pose_module.generators[0].head.bias.zero_()
        else:
            model.pose_module.bank.head_weight.zero_()
            model.pose_module.bank.head_bias.zero_()
    forced = model.rollout_teacher_forced(obs_pose, teacher, index, ratio=1.0)
    torch.testing.assert_close(forced[:, 0], obs_pose[:, -1])
    torch.testing.assert_close(forced[:, 1:], teacher[:, :-1])


def test_teacher_forcing_is_reproducible_with_a_generator() -> None:
    config = tiny_config(num_samples=2)
    model = DMMGAN(config).eval()
    obs_pose, _ = observed(config, batch=8)
    teacher, index = torch.randn(8, 4, config.pose_dim), torch.zeros(8, dtype=torch.long)
    runs = [
        model.rollout_teacher_forced(
            obs_pose, teacher, index, ratio=0.5, generator=torch.Generator().manual_seed(3)
        )
        for _ in range(2)
    ]
    torch.testing.assert_close(runs[0], runs[1])
    with pytest.raises(ValueError, match="ratio"):
        model.rollout_teacher_forced(obs_pose, teacher, index, ratio=1.5)


@pytest.mark.parametrize("detach", [True, False])
def test_detach_pose_for_hip(detach: bool) -> None:
    config = tiny_config(num_samples=2, detach_pose_for_hip=detach)
    model = DMMGAN(config)
    obs_pose, obs_hip = observed(config, batch=2)
    _, hip = model(obs_pose, obs_hip)
    hip.pow(2).sum().backward()
    pose_grads = [p.grad for p in model.pose_module.parameters()]
    assert all(g is None for g in pose_grads) == detach
    assert all(p.grad is not None for p in model.hip_module.parameters())


def test_critic_gradient_penalty_backpropagates() -> None:
    config = tiny_config(num_samples=2)
    model, critic = DMMGAN(config), Critic(config)
    obs_pose, obs_hip = observed(config, batch=3)
    pose, hip = model(obs_pose, obs_hip)
    history = torch.cat([obs_pose, obs_hip], dim=-1)
    fake = torch.cat([pose[:, 0], hip[:, 0]], dim=-1).detach()
    real = torch.randn_like(fake)
    loss = critic_loss(critic(history, real), critic(history, fake))
    loss = loss + 10.0 * gradient_penalty(lambda future: critic(history, future), real, fake)
    loss.backward()
    grads = [p.grad for p in critic.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)


def test_wrong_shapes_are_rejected() -> None:
    config = tiny_config()
    model = DMMGAN(config)
    obs_pose, obs_hip = observed(config, batch=2)
    with pytest.raises(ValueError, match="observed_pose"):
        model(obs_pose[:, 1:], obs_hip)
    with pytest.raises(ValueError, match="observed_hip"):
        model(obs_pose, obs_hip[:1])
    with pytest.raises(ValueError, match="future_pose"):
        model.predict_hip(obs_hip, torch.randn(2, 1, 5, config.pose_dim))


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"d_model": 30, "num_heads": 4}, "divisible"),
        ({"num_samples": 0}, "num_samples"),
        ({"num_joints": 1}, "num_joints"),
        ({"dropout": 1.0}, "dropout"),
        ({"gru_hidden": -3}, "gru_hidden"),
        ({"bone_lengths": "fixed"}, "bone_lengths"),
        ({"parents": (-1, 0)}, "parents"),
    ],
)
def test_config_validation(overrides: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ModelConfig(**overrides)


def test_config_properties() -> None:
    config = ModelConfig(num_joints=15)
    assert (config.pose_dim, config.motion_dim) == (42, 45)
    assert dataclasses.replace(config, num_samples=3).num_samples == 3


def test_tiny_model_overfits_one_batch() -> None:
    config = tiny_config(num_joints=5, num_samples=2)
    model = DMMGAN(config)
    obs_pose, obs_hip = observed(config, batch=4)
    generator = torch.Generator().manual_seed(1)
    future_pose = torch.randn(4, 4, config.pose_dim, generator=generator)
    future_hip = torch.randn(4, 4, 3, generator=generator)
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-2)

    def loss_fn() -> torch.Tensor:
        pose, _ = model(obs_pose, obs_hip)
        target = future_pose.view(4, 4, -1, 3)
        index = best_sample_index(pose.view(4, 2, 4, -1, 3), target)
        hip = model.predict_hip(obs_hip, future_pose[:, None])
        hip_loss = best_of_n_loss(hip, future_hip, torch.zeros_like(index))
        return best_of_n_loss(pose, future_pose, index) + hip_loss

    initial = loss_fn().item()
    for _ in range(200):
        optimiser.zero_grad()
        loss = loss_fn()
        loss.backward()
        optimiser.step()
    assert loss_fn().item() < 0.1 * initial


def test_body_projection_keeps_directions_and_sets_the_lengths(skeleton_15) -> None:
    from dmmgan.model import BodyProjection

    projection = BodyProjection(skeleton_15.parents)
    pose_dim = (skeleton_15.num_joints - 1) * 3
    stats = {"pose_mean": torch.randn(pose_dim) * 0.1, "pose_std": torch.rand(pose_dim) + 0.5}
    projection.use_statistics(stats)
    pose = torch.randn(6, pose_dim)  # normalised, arbitrary (broken) bodies
    lengths = torch.rand(6, skeleton_15.num_joints - 1) * 0.3 + 0.1
    projected = projection(pose, lengths)

    def bones(normalised: torch.Tensor) -> torch.Tensor:  # (M, J-1, 3), metres, by hand
        joints = torch.cat([torch.zeros(len(normalised), 1, 3),
                            (normalised * stats["pose_std"] + stats["pose_mean"]).view(len(normalised), -1, 3)], 1)
        return torch.stack([joints[:, c] - joints[:, p] for c, p in skeleton_15.bones], 1)

    before, after = bones(pose), bones(projected)
    torch.testing.assert_close(torch.linalg.vector_norm(after, dim=-1), lengths)
    cosine = torch.nn.functional.cosine_similarity(before, after, dim=-1)
    torch.testing.assert_close(cosine, torch.ones_like(cosine))
    # A body that already has the lengths is left as it is.
    torch.testing.assert_close(projection(projected, lengths), projected, atol=1e-5, rtol=1e-5)


def test_projected_rollouts_keep_the_observed_bone_lengths(skeleton_15) -> None:
    config = tiny_config(num_joints=15, num_samples=3, parents=skeleton_15.parents)
    model = DMMGAN(config)
    stats = {"pose_mean": torch.zeros(config.pose_dim), "pose_std": torch.full((config.pose_dim,), 0.2)}
    model.use_statistics(stats)
    projection = model.pose_module.projection
    # Observed frames of one body (the same lengths in every frame), moved about.
    body = projection(torch.randn(2, config.pose_dim), torch.rand(2, 14) * 0.3 + 0.1)
    obs_pose = body[:, None].repeat(1, config.observed_frames, 1)
    obs_hip = torch.randn(2, config.observed_frames, 3)
    pose, _ = model(obs_pose, obs_hip)
    observed_lengths = projection.lengths(obs_pose)  # (2, J-1)
    lengths = torch.linalg.vector_norm(projection.bones(pose), dim=-1)  # (2, N, T, J-1)
    torch.testing.assert_close(lengths, observed_lengths[:, None, None].expand_as(lengths))
    forced = model.rollout_teacher_forced(obs_pose, torch.randn(2, 4, config.pose_dim),
                                          torch.tensor([0, 2]), ratio=0.5)
    forced_lengths = torch.linalg.vector_norm(projection.bones(forced), dim=-1)
    torch.testing.assert_close(forced_lengths, observed_lengths[:, None].expand_as(forced_lengths))
    # Free poses (the paper's) are not projected.
    assert DMMGAN(dataclasses.replace(config, bone_lengths="free")).pose_module.projection is None


@pytest.mark.parametrize("masked", [False, True])
@pytest.mark.parametrize("heads", [4, 1])
def test_the_eval_encoder_equals_torchs_transformer_layers(masked: bool, heads: int) -> None:
    # In eval mode SequenceEncoder runs its layers' weights through encoder_layer, or without a
    # mask and autograd through torch's fused layer (fused_encoder_layer), in both cases
    # without nn.TransformerEncoderLayer's per-call checks; it must compute what the layers
    # compute. The reference is torch's layers with their own fast path switched off.
    from dmmgan.model import SequenceEncoder, encoder_layer, fused_encoder_layer, fused_inference

    encoder = SequenceEncoder(in_dim=6, d_model=16, max_len=7, num_layers=2, num_heads=heads,
                              feedforward_dim=32, dropout=0.1).eval()
    x = torch.randn(3, 7, 6)
    mask = torch.rand(7, 7) < 0.3 if masked else None
    if mask is not None:
        mask.fill_diagonal_(False)  # every token may attend to itself
    fastpath = torch.backends.mha.get_fastpath_enabled()
    torch.backends.mha.set_fastpath_enabled(False)
    try:
        with torch.no_grad():
            tokens = encoder.position(encoder.embed(x))
            expected = encoder.encoder(tokens, mask=mask)
            layer = encoder.encoder.layers[0]
            first = layer(tokens, src_mask=mask)
    finally:
        torch.backends.mha.set_fastpath_enabled(fastpath)
    with torch.no_grad():
        assert fused_inference("cpu")
        torch.testing.assert_close(encoder(x, mask=mask), expected, atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(encoder_layer(layer, tokens, mask), first, atol=1e-5, rtol=1e-5)
        if not masked:
            torch.testing.assert_close(fused_encoder_layer(layer, tokens), first, atol=1e-5, rtol=1e-5)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            assert not fused_inference("cpu")  # torch's fused layer has no autocast
    assert not fused_inference("cpu")  # autograd on: the operations are recorded one by one
    assert (encoder(x, mask=mask) - encoder.train()(x, mask=mask)).abs().max() > 1e-3  # dropout


def test_the_generator_bank_rolls_out_under_bf16_autocast_close_to_fp32() -> None:
    from dmmgan.model import GeneratorBank

    torch.manual_seed(0)
    bank = GeneratorBank(count=3, pose_dim=6, prior_dim=4, hidden=8)
    prior, last = torch.randn(3, 2, 4), torch.randn(3, 2, 6)
    exact = bank(prior, last, 5)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        rounded = bank(prior, last, 5)
    assert rounded.shape == exact.shape == (3, 2, 5, 6)
    torch.testing.assert_close(rounded.float(), exact, atol=0.1, rtol=0.05)
    rounded.float().sum().backward()
    assert bank.weight_hh.grad is not None and torch.isfinite(bank.weight_hh.grad).all()


def test_the_bank_keeps_its_bone_row_weights_for_predictions_until_a_tensor_they_read_changes(
        skeleton_15) -> None:
    config = tiny_config(num_joints=15, num_samples=3, parents=skeleton_15.parents,
                         share_generators=False)
    model, other = DMMGAN(config).eval(), DMMGAN(config).eval()
    stats = {"pose_mean": torch.zeros(config.pose_dim), "pose_std": torch.full((config.pose_dim,), 0.2)}
    model.use_statistics(stats)
    other.use_statistics(stats)
    bank = model.pose_module.bank
    obs_pose, obs_hip = observed(config, 2)

    model(obs_pose, obs_hip)  # with autograd on, nothing is kept
    assert bank._bone_rows is None

    def fresh() -> torch.Tensor:  # the weights computed anew
        saved, bank._bone_rows = bank._bone_rows, None
        with torch.inference_mode():
            pose, _ = model(obs_pose, obs_hip)
        bank._bone_rows = saved
        return pose

    with torch.inference_mode():
        first, _ = model(obs_pose, obs_hip)
        kept = bank._bone_rows
        second, _ = model(obs_pose, obs_hip)
    assert kept is not None and bank._bone_rows is kept
    assert torch.equal(first, second) and torch.equal(first, fresh())

    def changed(change) -> None:
        with torch.no_grad():
            change()
        with torch.inference_mode():
            pose, _ = model(obs_pose, obs_hip)
        assert bank._bone_rows is not kept and torch.equal(pose, fresh())
        assert not torch.equal(pose, first)

    changed(lambda: bank.head_bias.add_(0.1))  # an optimiser's step
    kept = bank._bone_rows
    changed(lambda: model.load_state_dict(other.state_dict()))
    kept = bank._bone_rows
    changed(lambda: model.use_statistics({**stats, "pose_std": torch.full((config.pose_dim,), 0.3)}))
    kept = bank._bone_rows
    changed(lambda: model.to(torch.float64).to(torch.float32))  # new tensors, same values
