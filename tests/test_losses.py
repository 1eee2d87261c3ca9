"""Losses on hand-made tensors whose values are worked out by hand in the comments."""

from __future__ import annotations

import math

import pytest
import torch

from dmmgan.losses import (
    best_of_n_loss,
    best_sample_index,
    bone_length_loss,
    critic_loss,
    generator_adversarial_loss,
    gradient_penalty,
    horizon_weights,
    multimodal_loss,
    pose_distance_per_sample,
    similarity_loss,
    teacher_forcing_loss,
)
from dmmgan.skeleton import H36M_17


def _samples(*poses: list[list[float]]) -> torch.Tensor:
    """One batch item, T = 1: each pose is a list of joints -> (1, N, 1, J', 3)."""
    return torch.tensor(poses, dtype=torch.float64)[None, :, None]


def test_pose_distance_sums_euclidean_over_time_and_joints() -> None:
    target = torch.zeros(1, 2, 2, 3, dtype=torch.float64)  # (B, T, J', 3)
    pred = torch.zeros(1, 2, 2, 2, 3, dtype=torch.float64)  # (B, N, T, J', 3)
    pred[0, 0, 0, 0] = torch.tensor([3.0, 4.0, 0.0])  # 5
    pred[0, 0, 1, 1] = torch.tensor([0.0, 0.0, 2.0])  # 2
    pred[0, 1, 1, 0] = torch.tensor([1.0, 2.0, 2.0])  # 3
    assert pose_distance_per_sample(pred, target).tolist() == [[7.0, 3.0]]


def test_best_of_n_picks_the_closest_sample_and_its_mse() -> None:
    # Item 0: distances 3, 1, 2 -> sample 1. Item 1: distances 1, 2, 0.5 -> sample 2.
    pred = torch.cat(
        [
            _samples([[3.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]], [[0.0, 0.0, -2.0]]),
            _samples([[1.0, 0.0, 0.0]], [[0.0, 2.0, 0.0]], [[0.0, 0.0, 0.5]]),
        ]
    )
    target = torch.zeros(2, 1, 1, 3, dtype=torch.float64)
    index = best_sample_index(pred, target)
    assert index.tolist() == [1, 2]
    # Selected errors (0, 1, 0) and (0, 0, 0.5): mean of squares = (1 + 0.25) / 6.
    loss = best_of_n_loss(pred.flatten(3), target.flatten(2), index)
    assert loss.item() == pytest.approx(1.25 / 6)


def test_teacher_forcing_loss_is_mse() -> None:
    predicted = torch.tensor([[[1.0, 2.0], [3.0, 4.0]]])
    target = torch.tensor([[[1.0, 0.0], [3.0, 2.0]]])
    assert teacher_forcing_loss(predicted, target).item() == pytest.approx(8.0 / 4)


# Three samples, two joints, one frame. D(0, 1) = 1, D(0, 2) = 3 + 4 = 7,
# D(1, 2) = sqrt(10) + 4: the closest pair is (0, 1) with distJoints = (1, 0).
SIMILAR = [
    [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
    [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
    [[0.0, 3.0, 0.0], [0.0, 0.0, 4.0]],
]


@pytest.mark.parametrize(
    ("variant", "epsilon", "expected"),
    [
        ("paper", 0.5, -0.5),  # distPenalize = (1, 0): -(1^2 + 0) / 2
        ("paper", 2.0, 0.0),  # both joints closer than epsilon: nothing penalised
        ("hinge", 0.5, 0.125),  # (relu(-0.5)^2 + relu(0.5)^2) / 2
        ("hinge", 2.0, 2.5),  # (1^2 + 2^2) / 2
    ],
)
def test_similarity_loss_values_on_the_closest_pair(
    variant: str, epsilon: float, expected: float
) -> None:
    for order in ([0, 1, 2], [2, 0, 1], [1, 2, 0]):  # the pair is found wherever it sits
        pred = _samples(*(SIMILAR[i] for i in order))
        loss = similarity_loss(pred, epsilon=epsilon, variant=variant)
        assert loss.item() == pytest.approx(expected)


def test_similarity_loss_sums_over_time_and_averages_over_batch() -> None:
    # Samples k * (1, 1, 1) at both of T = 2 frames, one joint: every pair's distJoints is
    # at least 2 sqrt(3) ~ 3.46 (pair (0, 1) or (1, 2)).
    steps = torch.arange(3, dtype=torch.float64)[:, None, None, None].expand(3, 2, 1, 3)
    far = steps[None]  # (1, 3, 2, 1, 3)
    assert similarity_loss(far, epsilon=3.0, variant="hinge").item() == 0.0
    expected = (4.0 - 2 * math.sqrt(3)) ** 2
    assert similarity_loss(far, epsilon=4.0, variant="hinge").item() == pytest.approx(expected)
    # A second, collapsed item (all samples equal) adds epsilon^2 = 16; the mean is taken.
    batch = torch.cat([far, torch.zeros_like(far)])
    loss = similarity_loss(batch, epsilon=4.0, variant="hinge")
    assert loss.item() == pytest.approx((expected + 16) / 2)
    assert similarity_loss(far, epsilon=3.0, variant="paper").item() == pytest.approx(-12.0)


def test_hinge_similarity_gradient_pushes_the_closest_pair_apart() -> None:
    pred = _samples(*SIMILAR).requires_grad_(True)
    similarity_loss(pred, epsilon=2.0, variant="hinge").backward()
    # Descending moves sample 1's first joint away from sample 0's along +x.
    assert pred.grad[0, 1, 0, 0, 0] < 0 < pred.grad[0, 0, 0, 0, 0]
    assert torch.all(pred.grad[0, 2] == 0)


def test_similarity_loss_rejects_bad_arguments() -> None:
    pred = _samples(*SIMILAR)
    with pytest.raises(ValueError, match="paper.*hinge.*sequence"):
        similarity_loss(pred, epsilon=1.0, variant="mse")
    with pytest.raises(ValueError, match="at least 2 samples"):
        similarity_loss(pred[:, :1], epsilon=1.0)


def test_bone_length_loss_is_zero_on_the_ground_truth() -> None:
    torch.manual_seed(0)
    target = torch.randn(2, 4, H36M_17.num_joints, 3)
    target[:, :, 0] = 0.0  # hip-relative, root at zero
    pred = target[:, None].expand(-1, 3, -1, -1, -1)
    assert bone_length_loss(pred, target, H36M_17.bones).item() == pytest.approx(0.0, abs=1e-10)


def test_bone_length_loss_on_a_scaled_chain() -> None:
    # Chain 0 -> 1 -> 2 over T = 2 frames: bone (1, 0) has lengths 1 and 3 (mean 2), bone
    # (2, 1) has length 2 in both frames (mean 2).
    target = torch.tensor(
        [[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 2.0, 0.0]],
         [[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [3.0, 2.0, 0.0]]],
        dtype=torch.float64,
    )[None]  # (1, 2, 3, 3)
    # Two samples, scaled by 1.5 and 0.5: errors (1, 1) and (-1, -1) -> 2 + 2 = 4.
    pred = torch.stack([1.5 * target, 0.5 * target], dim=1)
    assert bone_length_loss(pred, target, [(1, 0), (2, 1)]).item() == pytest.approx(4.0)
    # Batch mean: a second, exact item halves it.
    pred2 = torch.cat([pred, target[:, None].expand(-1, 2, -1, -1, -1)])
    loss = bone_length_loss(pred2, torch.cat([target, target]), [(1, 0), (2, 1)])
    assert loss.item() == pytest.approx(2.0)


def test_critic_and_generator_losses() -> None:
    real, fake = torch.tensor([1.0, 3.0]), torch.tensor([0.0, 2.0])
    assert critic_loss(real, fake).item() == pytest.approx(1.0 - 2.0)
    assert generator_adversarial_loss(fake).item() == pytest.approx(-1.0)


def test_gradient_penalty_of_a_linear_critic() -> None:
    # f(x) = <w, x> has gradient w everywhere: penalty (||w|| - 1)^2 = (3 - 1)^2 = 4, and
    # d penalty / d w = 2 (||w|| - 1) w / ||w||.
    w = torch.tensor([[1.0, 2.0, 2.0]], dtype=torch.float64, requires_grad=True)  # (T=1, D=3)
    real = torch.randn(5, 1, 3, dtype=torch.float64)
    fake = torch.randn(5, 1, 3, dtype=torch.float64)
    penalty = gradient_penalty(lambda x: (x * w).sum(dim=(1, 2)), real, fake)
    assert penalty.item() == pytest.approx(4.0)
    penalty.backward()
    assert torch.allclose(w.grad, 2 * (3 - 1) * w.detach() / 3)


def test_gradient_penalty_interpolates_per_item() -> None:
    # f(x) = ||x||^2 / 2 has gradient x: the penalty is the mean of (||x_bar|| - 1)^2.
    real = torch.randn(4, 2, 3, dtype=torch.float64)
    fake = torch.randn(4, 2, 3, dtype=torch.float64)
    penalty = gradient_penalty(
        lambda x: 0.5 * x.pow(2).sum(dim=(1, 2)),
        real,
        fake,
        generator=torch.Generator().manual_seed(7),
    )
    alpha = torch.rand(4, generator=torch.Generator().manual_seed(7), dtype=torch.float64)
    alpha = alpha[:, None, None]
    mixed = alpha * real + (1 - alpha) * fake
    expected = (mixed.flatten(1).norm(dim=1) - 1).pow(2).mean()
    assert penalty.item() == pytest.approx(expected.item())


def test_gaussian_kl_by_hand() -> None:
    from dmmgan.losses import gaussian_kl

    # KL(N(0, 1) || N(0, 1)) = 0; KL(N(mu, s^2) || N(0, 1)) = 0.5 (mu^2 + s^2 - 1 - log s^2).
    assert gaussian_kl(torch.zeros(2, 3), torch.zeros(2, 3)).tolist() == [0.0, 0.0]
    mean = torch.tensor([[1.0, -2.0]])
    log_variance = torch.tensor([[0.0, math.log(4.0)]])
    expected = 0.5 * (1.0 + 0.0) + 0.5 * (4.0 + 4.0 - 1.0 - math.log(4.0))
    assert gaussian_kl(mean, log_variance).item() == pytest.approx(expected)
    # It agrees with torch.distributions.
    normal = torch.distributions.Normal(mean, (0.5 * log_variance).exp())
    prior = torch.distributions.Normal(torch.zeros(1, 2), torch.ones(1, 2))
    assert gaussian_kl(mean, log_variance).item() == pytest.approx(
        torch.distributions.kl_divergence(normal, prior).sum().item())


def test_diversity_energy_by_hand() -> None:
    from dmmgan.losses import diversity_energy

    # Three one-frame samples at 0, 3 and 4 (along different axes): pair distances 3, 4, 5.
    samples = torch.tensor([[[[0.0, 0.0]], [[3.0, 0.0]], [[0.0, 4.0]]]])  # (1, 3, 1, 2)
    expected = (math.exp(-3 / 2) + math.exp(-4 / 2) + math.exp(-5 / 2)) / 3
    assert diversity_energy(samples, scale=2.0).item() == pytest.approx(expected, rel=1e-5)
    # Identical samples: energy 1, and a finite gradient.
    same = torch.ones(2, 4, 3, 5, requires_grad=True)
    energy = diversity_energy(same, scale=1.0)
    assert energy.item() == pytest.approx(1.0, abs=1e-3)
    energy.backward()
    assert torch.isfinite(same.grad).all()


def test_diversity_energy_gradient_pushes_samples_apart() -> None:
    from dmmgan.losses import diversity_energy

    samples = torch.tensor([[[[0.0]], [[1.0]]]], requires_grad=True)  # (1, 2, 1, 1)
    diversity_energy(samples, scale=1.0).backward()
    assert samples.grad[0, 0, 0, 0] > 0 > samples.grad[0, 1, 0, 0]  # descent separates them
    with pytest.raises(ValueError, match="at least 2 samples"):
        diversity_energy(torch.zeros(1, 1, 2, 3), scale=1.0)
    with pytest.raises(ValueError, match="scale > 0"):
        diversity_energy(torch.zeros(1, 2, 2, 3), scale=0.0)


def test_sequence_sse_broadcasts_over_samples() -> None:
    from dmmgan.losses import sequence_sse

    target = torch.zeros(2, 3, 4)
    pred = torch.ones(2, 5, 3, 4)
    assert sequence_sse(pred, target).shape == (2, 5)
    assert torch.all(sequence_sse(pred, target) == 12.0)


def test_metric_distance_is_the_summed_frame_norm() -> None:
    from dmmgan.losses import metric_distance

    pred = torch.zeros(1, 2, 3, 4)
    pred[0, 1, :, 0] = 3.0
    pred[0, 1, :, 1] = 4.0  # 5 from zero in every frame
    target = torch.zeros(1, 3, 4)
    torch.testing.assert_close(metric_distance(pred, target[:, None]), torch.tensor([[0.0, 15.0]]))


def test_pairwise_metric_distance_equals_the_broadcast_metric_distance() -> None:
    from dmmgan.losses import metric_distance, pairwise_metric_distance

    generator = torch.Generator().manual_seed(0)
    pred = torch.randn(3, 10, 20, 48, generator=generator)  # (B, N, T, D)
    target = torch.randn(3, 32, 20, 48, generator=generator)  # (B, K, T, D)
    pairwise = pairwise_metric_distance(pred, target)
    assert pairwise.shape == (3, 32, 10)
    torch.testing.assert_close(pairwise, metric_distance(pred[:, None], target[:, :, None]))
    # Hand-made: a target 5 m from sample 1 in each of its 2 frames, on sample 0.
    pred, target = torch.zeros(1, 2, 2, 2), torch.zeros(1, 1, 2, 2)
    pred[0, 1] = torch.tensor([3.0, 4.0])
    assert pairwise_metric_distance(pred, target).tolist() == [[[0.0, 10.0]]]


def test_weighted_mse_weighs_features() -> None:
    from dmmgan.losses import weighted_mse

    pred, target = torch.ones(2, 3, 2), torch.zeros(2, 3, 2)
    torch.testing.assert_close(weighted_mse(pred, target), torch.tensor(1.0))
    torch.testing.assert_close(weighted_mse(pred, target, torch.tensor([0.0, 4.0])), torch.tensor(2.0))


def test_multimodal_loss_matches_each_future_to_its_nearest_sample() -> None:
    from dmmgan.losses import metric_distance, multimodal_loss, nearest_matches

    pred = torch.stack([torch.zeros(2, 3), torch.full((2, 3), 10.0)])[None].requires_grad_(True)  # (1, 2, T=2, D=3)
    futures = torch.stack([torch.full((2, 3), 1.0), torch.full((2, 3), 9.0), torch.full((2, 3), 50.0)])[None]
    valid = torch.tensor([[True, True, False]])  # the third is no neighbour
    distance = metric_distance(pred[:, None], futures[:, :, None])  # (1, K, N)
    loss = multimodal_loss(pred, futures, valid, match=nearest_matches(distance))
    torch.testing.assert_close(loss, torch.tensor(1.0))  # (1^2 + 1^2) / 2
    loss.backward()
    assert (pred.grad[0, 0] < 0).all() and (pred.grad[0, 1] > 0).all()  # both pulled to their match
    none = multimodal_loss(pred, futures, torch.zeros(1, 3, dtype=torch.bool),
                           match=nearest_matches(distance))
    assert none.item() == 0.0


def test_reach_loss_charges_only_samples_beyond_the_margin_of_every_valid_future() -> None:
    from dmmgan.losses import reach_distances, reach_loss

    # One coordinate, two frames. Window 0: samples at 0, 1 and 5; futures at 0.5, 4 and 100
    # (invalid). Window 1: no valid future.
    pred = torch.tensor([0.0, 1.0, 5.0]).reshape(1, 3, 1, 1).repeat(2, 1, 2, 1).requires_grad_(True)  # (2, 3, T=2, D=1)
    futures = torch.tensor([0.5, 4.0, 100.0]).reshape(1, 3, 1, 1).repeat(2, 1, 2, 1)  # (2, K=3, 2, 1)
    valid = torch.tensor([[True, True, False], [False, False, False]])
    torch.testing.assert_close(reach_distances(pred, futures, valid)[0], torch.tensor([0.5, 0.5, 1.0]))
    # Margin 0.6: only sample 2 (1.0 from the future at 4) pays, 0.4 squared, over 3 samples.
    loss = reach_loss(pred, futures, valid, margin=0.6)
    torch.testing.assert_close(loss, torch.tensor(0.4 ** 2 / 3))
    loss.backward()
    assert pred.grad[0, 2].gt(0).all()  # a step down the gradient moves it towards 4
    assert pred.grad[0, :2].eq(0).all() and pred.grad[1].eq(0).all()
    assert reach_loss(pred, futures, valid, margin=1.0).item() == 0.0
    assert reach_loss(pred, futures, torch.zeros_like(valid), margin=0.1).item() == 0.0


def test_nearest_futures_pull_every_sample_to_its_nearest_valid_future() -> None:
    from dmmgan.losses import multimodal_loss, nearest_futures

    # Window 0: samples at 0, 1, 2, 3 (one coordinate), futures at 0.9, 2.6 and 1.9 (invalid).
    # Window 1: no valid future.
    distance = (torch.tensor([0.9, 2.6, 1.9])[:, None] - torch.arange(4.0)[None]).abs()
    distance = torch.stack([distance, distance])  # (2, K=3, N=4)
    valid = torch.tensor([[True, True, False], [False, False, False]])
    nearest = nearest_futures(distance, valid)
    assert nearest[0].tolist() == [0, 0, 1, 1]  # sample 2 is nearest the invalid one, so 2.6
    # The explorers 2 and 3 pulled to their futures; window 1 has none and costs nothing.
    pred = torch.arange(4.0).reshape(1, 4, 1, 1).repeat(2, 1, 1, 1).requires_grad_(True)  # (2, 4, T=1, D=1)
    futures = torch.tensor([0.9, 2.6, 1.9]).reshape(1, 3, 1, 1).repeat(2, 1, 1, 1)
    explorers = torch.tensor([2, 3]).expand(2, 2)
    pulled = futures[torch.arange(2)[:, None], nearest[:, 2:]]  # (2, 2, 1, 1)
    has = valid.any(dim=1, keepdim=True).expand(2, 2)
    loss = multimodal_loss(pred, pulled, has, match=explorers)
    torch.testing.assert_close(loss, torch.tensor((0.6 ** 2 + 0.4 ** 2) / 2))
    loss.backward()
    assert pred.grad[0, 2, 0, 0] < 0 < pred.grad[0, 3, 0, 0]  # towards 2.6, from below and above
    assert (pred.grad[0, :2] == 0).all() and (pred.grad[1] == 0).all()


def test_distinct_matches_give_each_future_its_own_sample_other_than_the_best() -> None:
    from dmmgan.losses import distinct_matches, nearest_matches

    # Samples at 0, 1, 2, 3 (one coordinate); futures at 0.9, 1.1 and 5 (invalid).
    distance = (torch.tensor([0.9, 1.1, 5.0])[:, None] - torch.arange(4.0)[None]).abs()[None]  # (1, 3, 4)
    valid = torch.tensor([[True, True, False]])
    assert nearest_matches(distance).tolist() == [[1, 1, 3]]  # both valid ones pick sample 1
    # Among the explorers 2 and 3 only: the two near 1 go to 2, the far one to 3.
    explorers = torch.tensor([False, False, True, True])
    assert nearest_matches(distance, explorers).tolist() == [[2, 2, 3]]
    assert distinct_matches(distance, valid).tolist() == [[0, 1, 3]]  # least total: 0.9 + 0.1
    # Sample 1 is the best one: the two futures go to 0 and 2.
    assert distinct_matches(distance, valid, exclude=torch.tensor([1])).tolist() == [[0, 2, 3]]
    # Two items, each with its own best sample: no sample is matched twice, the best never.
    distance = torch.rand(2, 3, 4, generator=torch.Generator().manual_seed(0))
    match = distinct_matches(distance, torch.ones(2, 3, dtype=torch.bool), exclude=torch.tensor([0, 3]))
    for row, best in zip(match.tolist(), (0, 3)):
        assert len(set(row)) == 3 and best not in row
    with pytest.raises(ValueError, match="cannot each get"):
        distinct_matches(torch.rand(1, 4, 4), torch.ones(1, 4, dtype=torch.bool), exclude=torch.tensor([0]))


def test_similarity_loss_takes_one_threshold_per_joint() -> None:
    pred = torch.zeros(1, 2, 1, 2, 3)
    pred[0, 1, 0, :, 0] = 1.0  # both joints 1 apart
    per_joint = similarity_loss(pred, epsilon=torch.tensor([0.5, 3.0]), variant="hinge")
    torch.testing.assert_close(per_joint, torch.tensor((0.0 + 2.0 ** 2) / 2))


def test_similarity_loss_can_leave_the_best_sample_out() -> None:
    pred = torch.zeros(1, 3, 1, 1, 3)
    pred[0, 1, 0, 0, 0] = 0.1  # samples 0 and 1 are the closest pair
    pred[0, 2, 0, 0, 0] = 1.0
    pred.requires_grad_(True)
    loss = similarity_loss(pred, epsilon=2.0, variant="hinge", exclude=torch.tensor([0]))
    torch.testing.assert_close(loss, torch.tensor((2.0 - 0.9) ** 2))  # the pair (1, 2)
    loss.backward()
    assert pred.grad[0, 0].abs().sum() == 0 and pred.grad[0, 1].abs().sum() > 0
    with pytest.raises(ValueError, match="at least 2 samples of each item left in"):
        similarity_loss(pred[:, :2], epsilon=1.0, variant="hinge", exclude=torch.tensor([0]))


@pytest.mark.parametrize("variant", ["hinge", "sequence"])
def test_similarity_loss_leaves_masked_samples_alone(variant) -> None:
    # Four samples along x at 0, 0.1, 1 and 3; item 0 masks samples 0 and 1 (the closest
    # pair), item 1 masks sample 2 only. Masked samples get no gradient.
    pred = torch.tensor([0.0, 0.1, 1.0, 3.0]).view(1, 4, 1, 1, 1) * torch.tensor([1.0, 0.0, 0.0])
    pred = pred.expand(2, 4, 1, 1, 3).clone().requires_grad_(True)
    mask = torch.tensor([[True, True, False, False], [False, False, True, False]])
    loss = similarity_loss(pred, epsilon=2.5, variant=variant, exclude=mask)
    loss.backward()
    assert pred.grad[0, :2].abs().max() == 0 and pred.grad[1, 2].abs().max() == 0
    assert pred.grad[0, 2:].abs().max() > 0 and pred.grad[1, :2].abs().max() > 0
    if variant == "hinge":  # item 0: the pair (2, 3), 2 apart; item 1: the pair (0, 1)
        torch.testing.assert_close(loss, torch.tensor(((2.5 - 2.0) ** 2 + (2.5 - 0.1) ** 2) / 2))
    with pytest.raises(ValueError, match="exclude mask must have shape"):
        similarity_loss(pred, epsilon=1.0, variant=variant, exclude=mask[:, :3])


def test_horizon_weights_grow_with_the_frame_and_have_mean_one() -> None:
    torch.testing.assert_close(horizon_weights(3, "uniform"), torch.ones(3))
    linear = horizon_weights(3, "linear")
    torch.testing.assert_close(linear, torch.tensor([0.5, 1.0, 1.5]))  # 2k / (T + 1)
    quadratic = horizon_weights(3, "quadratic")  # 6k^2 / ((T + 1)(2T + 1)) = k^2 * 6 / 28
    torch.testing.assert_close(quadratic, torch.tensor([6.0, 24.0, 54.0]) / 28.0)
    for horizon in ("linear", "quadratic"):
        assert horizon_weights(20, horizon).mean().item() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="uniform.*linear.*quadratic"):
        horizon_weights(3, "cubic")


def test_frame_weights_move_the_similarity_to_the_far_frames() -> None:
    # Two samples, one joint, T = 2: 1 apart at the first frame, 0 at the second. With the
    # linear weights (2/3, 4/3) the weighted distance is 2/3 instead of 1.
    pred = torch.zeros(1, 2, 2, 1, 3, dtype=torch.float64)
    pred[0, 1, 0, 0, 0] = 1.0
    weights = horizon_weights(2, "linear")
    uniform = similarity_loss(pred, epsilon=2.0, variant="hinge")
    linear = similarity_loss(pred, epsilon=2.0, variant="hinge", frame_weights=weights)
    assert uniform.item() == pytest.approx((2.0 - 1.0) ** 2)
    assert linear.item() == pytest.approx((2.0 - 2.0 / 3.0) ** 2)


def test_frame_weights_of_the_pose_data_terms_weigh_each_frame_and_feature() -> None:
    # One window, T = 2 frames, D = 2 features: errors 1 at the first frame, 2 at the second,
    # in the first feature only. Linear frame weights (2/3, 4/3) times feature weights (1, 3)
    # give mean((2/3 * 1 * 1, 0, 4/3 * 1 * 4, 0)) = (2/3 + 16/3) / 4 = 1.5.
    target = torch.zeros(1, 2, 2, dtype=torch.float64)
    pred = target.clone()[:, None].repeat(1, 3, 1, 1)  # (B, N, T, D)
    pred[0, 1, :, 0] = torch.tensor([1.0, 2.0], dtype=torch.float64)
    weights = horizon_weights(2, "linear").double()[:, None] * torch.tensor([1.0, 3.0], dtype=torch.float64)
    assert weights.shape == (2, 2)
    assert best_of_n_loss(pred, target, torch.tensor([1]), weights).item() == pytest.approx(1.5)
    assert best_of_n_loss(pred, target, torch.tensor([1])).item() == pytest.approx(5.0 / 4.0)
    loss = multimodal_loss(pred, target[:, None], torch.tensor([[True]]), match=torch.tensor([[1]]),
                           weights=weights)
    assert loss.item() == pytest.approx(1.5)


def test_sequence_similarity_is_a_hinge_on_every_pair_of_whole_sequences() -> None:
    # Three samples, T = 2 frames, one joint, along x at 0, 1 and 3 at both frames: the
    # sequence distances are sqrt(2) * (1, 3, 2) for the pairs (0, 1), (0, 2), (1, 2).
    pred = torch.zeros(1, 3, 2, 1, 3, dtype=torch.float64)
    pred[0, 1, :, 0, 0] = 1.0
    pred[0, 2, :, 0, 0] = 3.0
    root2 = math.sqrt(2.0)
    loss = similarity_loss(pred, epsilon=4.0, variant="sequence")
    expected = ((4 - root2) ** 2 + max(4 - 3 * root2, 0) ** 2 + (4 - 2 * root2) ** 2) / 3
    assert loss.item() == pytest.approx(expected, rel=1e-6)
    assert similarity_loss(pred, epsilon=1.0, variant="sequence").item() == pytest.approx(0.0, abs=1e-9)
    # Leaving sample 0 out keeps the pair (1, 2) only, and sample 0 gets no gradient.
    pred.requires_grad_(True)
    left_out = similarity_loss(pred, epsilon=4.0, variant="sequence", exclude=torch.tensor([0]))
    assert left_out.item() == pytest.approx((4 - 2 * root2) ** 2, rel=1e-6)
    left_out.backward()
    assert pred.grad[0, 0].abs().max() < 1e-9
    assert pred.grad[0, 1, 0, 0, 0] > 0 > pred.grad[0, 2, 0, 0, 0]  # descent pushes them apart
    with pytest.raises(ValueError, match="one epsilon"):
        similarity_loss(pred, epsilon=torch.tensor([1.0, 2.0]), variant="sequence")


def test_floor_loss_costs_nothing_on_the_floor_and_pulls_a_floating_body_down() -> None:
    from dmmgan.losses import floor_loss

    # One item, two samples, one frame, two non-root joints; the floor 0.9 m below the hip.
    floor = torch.tensor([-0.9])
    pose_height = torch.tensor([[[[-0.9, -0.5]], [[-0.5, -0.3]]]], requires_grad=True)  # (1, 2, 1, 2)
    hip_height = torch.zeros(1, 2, 1, requires_grad=True)
    loss = floor_loss(hip_height, pose_height, floor, margin=0.1)
    # Sample 0 stands on the floor; sample 1's lowest joint is 0.4 m above it: (0.4 - 0.1)^2 / 2.
    torch.testing.assert_close(loss, torch.tensor(0.3 ** 2 / 2))
    loss.backward()
    assert pose_height.grad[0, 0].abs().max() == 0 and hip_height.grad[0, 0].abs().max() == 0
    assert pose_height.grad[0, 1, 0, 0] > 0 and hip_height.grad[0, 1, 0] > 0  # descent lowers both
    assert pose_height.grad[0, 1, 0, 1] == 0  # only the lowest joint is pulled
    # A body whose joints are all above its hip (lying, upside down) rests on its hip; sinking
    # into the floor costs as much as floating above it.
    assert floor_loss(torch.tensor([[[-0.9]]]), torch.tensor([[[[0.2, 0.1]]]]), floor, margin=0.1).item() == 0.0
    sunk = floor_loss(torch.zeros(1, 1, 1), torch.tensor([[[[-1.3, -0.5]]]]), floor, margin=0.1)
    assert sunk.item() == pytest.approx(0.3 ** 2)
