"""Metrics on hand-made arrays whose values are worked out by hand in the comments."""

from __future__ import annotations

import numpy as np
import pytest

from dmmgan.metrics import (
    _pairwise_frame_distances,
    ade,
    apd,
    best_sample_shares,
    bone_lengths,
    canonical_poses,
    effective_samples,
    fde,
    floor_height,
    FLOOR_TOLERANCE,
    floor_cut,
    floor_offsets,
    onset_steps,
    frame_distances,
    hip_errors,
    horizon_errors,
    implausible_share,
    limb_jitter,
    limb_stretch,
    multimodal_errors,
    multimodal_groups,
    nearest_distances,
)
from dmmgan.skeleton import H36M_17


def test_frame_distances() -> None:
    true = np.array([[[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]])  # (W=1, T=2, D=3)
    pred = np.array([[[[3.0, 4.0, 0.0], [1.0, 1.0, 1.0]]]])  # (1, N=1, 2, 3)
    assert frame_distances(pred, true).tolist() == [[[5.0, 0.0]]]


def test_apd_by_hand() -> None:
    # Window 0: three samples (T=2, D=3) a = 0, b with 3 and 4, c with 12:
    # |a-b| = 5, |a-c| = 12, |b-c| = sqrt(9 + 16 + 144) = 13 -> mean 10.
    # Window 1: three identical samples -> 0.
    pred = np.zeros((2, 3, 2, 3))
    pred[0, 1, 0, 0], pred[0, 1, 1, 1] = 3.0, 4.0
    pred[0, 2, 0, 2] = 12.0
    pred[1] = 7.25
    np.testing.assert_allclose(apd(pred), [10.0, 0.0], atol=1e-6)


def test_apd_uses_whole_flattened_sequences_not_per_frame_means() -> None:
    # Two samples differing by 3 in frame 0 and 4 in frame 1: the whole-sequence distance is
    # sqrt(9 + 16) = 5, not the per-frame mean (3 + 4) / 2 = 3.5.
    pred = np.zeros((1, 2, 2, 3))
    pred[0, 1, 0, 0], pred[0, 1, 1, 0] = 3.0, 4.0
    np.testing.assert_allclose(apd(pred), [5.0])


def test_apd_of_one_sample_is_zero() -> None:
    pred = np.random.default_rng(0).normal(size=(3, 1, 2, 6))
    result = apd(pred)
    assert result.shape == (3,) and result.tolist() == [0.0, 0.0, 0.0]


def test_apd_matches_a_direct_computation() -> None:
    pred = np.random.default_rng(1).normal(size=(2, 4, 5, 6))
    flat = pred.reshape(2, 4, -1)
    pairs = [(i, j) for i in range(4) for j in range(i + 1, 4)]
    expected = [np.mean([np.linalg.norm(flat[w, i] - flat[w, j]) for i, j in pairs]) for w in range(2)]
    np.testing.assert_allclose(apd(pred), expected, rtol=1e-6)  # float32


# W=1, N=2, T=2, D=3; the truth is [[1,1,1], [2,2,2]] and each sample is truth + offsets:
#   sample 0: offsets [1,0,0], [3,4,0] -> distances 1, 5 -> ADE 3, FDE 5
#   sample 1: offsets [0,4,0], [0,0,4] -> distances 4, 4 -> ADE 4, FDE 4
# So ADE = 3 (sample 0) and FDE = 4 (sample 1): the two pick different samples.
TRUE_POSE = np.array([[[1.0, 1.0, 1.0], [2.0, 2.0, 2.0]]])
PRED_POSE = TRUE_POSE[:, None] + np.array([[[[1.0, 0.0, 0.0], [3.0, 4.0, 0.0]],
                                            [[0.0, 4.0, 0.0], [0.0, 0.0, 4.0]]]])
# Hip (truth 0): sample 0 at distances 3.5, 0.5 -> mean 2, final 0.5;
#                sample 1 at distances 0, 1     -> mean 0.5, final 1.
TRUE_HIP = np.zeros((1, 2, 3))
PRED_HIP = np.array([[[[0.0, 3.5, 0.0], [0.0, 0.0, 0.5]],
                      [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]]])


def test_ade_and_fde_by_hand() -> None:
    assert ade(frame_distances(PRED_POSE, TRUE_POSE)).tolist() == [3.0]
    assert fde(frame_distances(PRED_POSE, TRUE_POSE)).tolist() == [4.0]


def test_hip_errors_select_the_sample_by_pose() -> None:
    # ade_hip: sample 0 (best pose ADE) -> 2. fde_hip: sample 1 (best pose FDE) -> 1.
    # The hip's own best-of-N: min(2, 0.5) = 0.5 and min(0.5, 1) = 0.5.
    errors = hip_errors(frame_distances(PRED_POSE, TRUE_POSE), frame_distances(PRED_HIP, TRUE_HIP))
    assert {name: value.tolist() for name, value in errors.items()} == {
        "ade_hip": [2.0], "fde_hip": [1.0], "ade_hip_best": [0.5], "fde_hip_best": [0.5]}


def test_metrics_are_per_window() -> None:
    # Window 1 is window 0 with its samples swapped and its hip shifted by (0, 0, 10) in both
    # the truth and the samples: the same values, selected at other sample indices.
    pred_pose = np.concatenate([PRED_POSE, PRED_POSE[:, ::-1]])
    true_pose = np.concatenate([TRUE_POSE, TRUE_POSE])
    pred_hip = np.concatenate([PRED_HIP, PRED_HIP[:, ::-1] + [0.0, 0.0, 10.0]])
    true_hip = np.concatenate([TRUE_HIP, TRUE_HIP + [0.0, 0.0, 10.0]])
    assert ade(frame_distances(pred_pose, true_pose)).tolist() == [3.0, 3.0]
    assert fde(frame_distances(pred_pose, true_pose)).tolist() == [4.0, 4.0]
    errors = hip_errors(frame_distances(pred_pose, true_pose), frame_distances(pred_hip, true_hip))
    assert errors["ade_hip"].tolist() == [2.0, 2.0]
    assert errors["fde_hip"].tolist() == [1.0, 1.0]


def test_horizon_errors_by_hand() -> None:
    # D = 6 (two joints), truth 0, W=1, N=2, T=2.
    #   sample 0: frame 0 = [3,4,0 | 0,0,0] (6-D distance 5, joints 5 and 0), frame 1 = 0 -> ADE 2.5
    #   sample 1: frame 0 = [0,0,2 | 0,0,2] (distance 2 sqrt 2, joints 2 and 2), frame 1 has
    #             distance 3 -> ADE (2.83 + 3) / 2 = 2.91
    # Frame 0: de = min(5, 2 sqrt 2) = 2 sqrt 2; mpjpe of sample 0 (best ADE) = (5 + 0) / 2 = 2.5.
    # Frame 1: de = min(0, 3) = 0; mpjpe of sample 0 = 0.
    true = np.zeros((1, 2, 6))
    pred = np.zeros((1, 2, 2, 6))
    pred[0, 0, 0, :3] = [3.0, 4.0, 0.0]
    pred[0, 1, 0] = [0.0, 0.0, 2.0, 0.0, 0.0, 2.0]
    pred[0, 1, 1, 2] = 3.0
    at_0 = horizon_errors(pred, true, frame_distances(pred, true), 0)
    np.testing.assert_allclose(at_0["de"], [2 * np.sqrt(2)])
    np.testing.assert_allclose(at_0["mpjpe"], [2.5])
    at_1 = horizon_errors(pred, true, frame_distances(pred, true), 1)
    assert at_1["de"].tolist() == [0.0] and at_1["mpjpe"].tolist() == [0.0]


def test_multimodal_groups_by_hand() -> None:
    # Poses (D=3) at x = 0, 0.4 and 1.0: distances 0.4 (0-1), 0.6 (1-2), 1.0 (0-2).
    poses = np.array([[0.0, 0.0, 0.0], [0.4, 0.0, 0.0], [1.0, 0.0, 0.0]])
    assert [g.tolist() for g in multimodal_groups(poses)] == [[0, 1], [0, 1], [2]]
    assert [g.tolist() for g in multimodal_groups(poses, 0.7)] == [[0, 1], [0, 1, 2], [1, 2]]
    assert [g.tolist() for g in multimodal_groups(poses, 2.0)] == [[0, 1, 2]] * 3
    # A window is in its own group even when nothing is closer than the threshold.
    assert [g.tolist() for g in multimodal_groups(poses, 0.0)] == [[0], [1], [2]]


def test_multimodal_errors_by_hand() -> None:
    # N=2 samples, M=2 members, T=2, D=3 (pose) and 3 (hip).
    # Pose: s0 = [0, 0], s1 = [2, 2] (x only); m0 = [0, 1.5], m1 = [2, 2].
    #   vs m0: s0 distances [0, 1.5] (ADE .75, FDE 1.5); s1 [2, .5] (ADE 1.25, FDE .5)
    #          -> best ADE .75 by s0, best FDE .5 by s1
    #   vs m1: s0 [2, 2]; s1 [0, 0] -> best ADE 0 and FDE 0, both by s1
    #   mmade = (.75 + 0) / 2 = .375; mmfde = (.5 + 0) / 2 = .25
    # Hip: h0 = 0, h1 = [0, (0, 0, 4)]; s0 = [(0, 2, 0), (0, 3, 0)], s1 = [0, (0, 0, 4)].
    #   s0 vs h0: [2, 3] (mean 2.5, final 3);  s0 vs h1: [2, 5] (mean 3.5, final 5)
    #   s1 vs h0: [0, 4] (mean 2, final 4);    s1 vs h1: [0, 0]
    #   mmade_hip: m0 takes s0 (2.5), m1 takes s1 (0) -> 1.25
    #   mmfde_hip: m0 takes s1 (4),   m1 takes s1 (0) -> 2.0
    pred_pose = np.zeros((2, 2, 3))
    pred_pose[1, :, 0] = 2.0
    group_pose = np.zeros((2, 2, 3))
    group_pose[0, 1, 0] = 1.5
    group_pose[1, :, 0] = 2.0
    pred_hip = np.array([[[0.0, 2.0, 0.0], [0.0, 3.0, 0.0]], [[0.0, 0.0, 0.0], [0.0, 0.0, 4.0]]])
    group_hip = np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], [[0.0, 0.0, 0.0], [0.0, 0.0, 4.0]]])
    errors = multimodal_errors(pred_pose, pred_hip, group_pose, group_hip)
    assert set(errors) == {"mmade", "mmfde", "mmade_hip", "mmfde_hip"}
    assert errors == pytest.approx({"mmade": 0.375, "mmfde": 0.25, "mmade_hip": 1.25,
                                    "mmfde_hip": 2.0}, abs=1e-6)


def test_multimodal_errors_of_a_group_of_one_equal_the_plain_metrics() -> None:
    rng = np.random.default_rng(3)
    pred_pose, true_pose = rng.normal(size=(1, 4, 3, 6)), rng.normal(size=(1, 3, 6))
    pred_hip, true_hip = rng.normal(size=(1, 4, 3, 3)), rng.normal(size=(1, 3, 3))
    errors = multimodal_errors(pred_pose[0], pred_hip[0], true_pose, true_hip)
    hips = hip_errors(frame_distances(pred_pose, true_pose), frame_distances(pred_hip, true_hip))
    np.testing.assert_allclose(errors["mmade"], ade(frame_distances(pred_pose, true_pose))[0], atol=1e-5)
    np.testing.assert_allclose(errors["mmfde"], fde(frame_distances(pred_pose, true_pose))[0], atol=1e-5)
    np.testing.assert_allclose(errors["mmade_hip"], hips["ade_hip"][0], atol=1e-5)
    np.testing.assert_allclose(errors["mmfde_hip"], hips["fde_hip"][0], atol=1e-5)


def test_pairwise_frame_distances_match_a_direct_norm() -> None:
    rng = np.random.default_rng(4)
    a = rng.normal(scale=0.3, size=(10, 20, 48)) + 0.5
    b = rng.normal(scale=0.3, size=(7, 20, 48)) + 0.5
    direct = np.linalg.norm(a[:, None] - b[None], axis=-1)  # (N, M, T)
    result = _pairwise_frame_distances(a, b)
    assert result.shape == (10, 7, 20)
    np.testing.assert_allclose(result, direct, atol=1e-5)


# --- realism -----------------------------------------------------------------------------------------

# A chain of three joints: root at 0, joint 1 at (1, 0, 0), joint 2 at (1, 2, 0).
# Bones (1, 0) of length 1 and (2, 1) of length 2.
CHAIN = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 2.0, 0.0]])
CHAIN_BONES = ((1, 0), (2, 1))


def test_bone_lengths_by_hand() -> None:
    assert bone_lengths(CHAIN, CHAIN_BONES).tolist() == [1.0, 2.0]
    assert bone_lengths(np.stack([CHAIN, 2 * CHAIN]), CHAIN_BONES).tolist() == [[1.0, 2.0], [2.0, 4.0]]


def test_a_constant_pose_has_no_stretch_nor_jitter() -> None:
    pred = np.broadcast_to(CHAIN, (2, 3, 4, 3, 3)) + np.array([5.0, -1.0, 0.5])  # (W, N, T, J, 3)
    reference = np.array([[1.0, 2.0], [1.0, 2.0]])
    assert limb_stretch(pred, reference, CHAIN_BONES).tolist() == [0.0, 0.0]
    assert limb_jitter(pred, reference, CHAIN_BONES).tolist() == [0.0, 0.0]


def test_one_limb_stretched_by_ten_percent_in_one_frame() -> None:
    # Window 0, N = 1, T = 4 frames, E = 2 bones: bone (2, 1) is 2.2 long in frame 1 only.
    #   stretch: |2.2 - 2| / 2 = 0.1 once among 4 x 2 terms -> 0.1 / 8 = 0.0125
    #   jitter: frame 1 changes by +0.2 and frame 2 by -0.2 (0.1 each, relative) -> 0.2 / 8 = 0.025
    # Window 1: the same stretch in the last frame: stretch 0.0125, jitter 0.1 / 8 = 0.0125.
    pred = np.tile(CHAIN, (2, 1, 4, 1, 1))  # (W=2, N=1, T=4, J=3, 3)
    pred[0, 0, 1, 2] = [1.0, 2.2, 0.0]
    pred[1, 0, 3, 2] = [1.0, 2.2, 0.0]
    reference = np.array([[1.0, 2.0], [1.0, 2.0]])
    np.testing.assert_allclose(limb_stretch(pred, reference, CHAIN_BONES), [0.0125, 0.0125], atol=1e-7)
    np.testing.assert_allclose(limb_jitter(pred, reference, CHAIN_BONES), [0.025, 0.0125], atol=1e-7)


def test_jitter_starts_from_the_reference() -> None:
    # The whole future 10% longer than at the last observed frame: a jump of 0.1 in frame 0
    # (one of T = 4 frames) and no change after -> jitter 0.1 / 4; stretch 0.1.
    pred = np.tile(1.1 * CHAIN, (1, 1, 4, 1, 1))
    reference = np.array([[1.0, 2.0]])
    np.testing.assert_allclose(limb_stretch(pred, reference, CHAIN_BONES), [0.1], atol=1e-7)
    np.testing.assert_allclose(limb_jitter(pred, reference, CHAIN_BONES), [0.025], atol=1e-7)


def _turned(joints: np.ndarray, angle: float) -> np.ndarray:
    cos, sin = np.cos(angle), np.sin(angle)
    return joints @ np.array([[cos, sin, 0.0], [-sin, cos, 0.0], [0.0, 0.0, 1.0]])


LEFT_HIP, RIGHT_HIP = 4, 1  # H36M_17's LHip and RHip


def test_canonical_poses_ignore_where_the_body_stands_and_faces() -> None:
    joints = np.random.default_rng(5).normal(scale=0.3, size=(6, 17, 3))
    canonical = canonical_poses(joints, left_hip=LEFT_HIP, right_hip=RIGHT_HIP)
    assert canonical.shape == (6, 48)
    for angle, shift in ((0.7, [1.0, -2.0, 0.3]), (-2.5, [0.0, 0.0, 0.0]), (np.pi, [-4.0, 3.0, -1.0])):
        moved = canonical_poses(_turned(joints, angle) + shift, left_hip=LEFT_HIP, right_hip=RIGHT_HIP)
        np.testing.assert_allclose(moved, canonical, atol=1e-9)
    # The hips' left -> right axis lies along +x on the floor; heights are kept.
    pose = canonical.reshape(6, 16, 3)
    across = pose[:, RIGHT_HIP - 1] - pose[:, LEFT_HIP - 1]
    np.testing.assert_allclose(across[:, 1], 0.0, atol=1e-9)
    assert (across[:, 0] > 0).all()
    np.testing.assert_allclose(pose[..., 2], (joints[:, 1:] - joints[:, :1])[..., 2])


def test_a_tilted_pose_is_not_canonicalised_away() -> None:
    # Only turns about the vertical are removed: tilting the body changes its canonical pose.
    joints = np.random.default_rng(6).normal(scale=0.3, size=(17, 3))
    tilt = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(0.5), -np.sin(0.5)], [0.0, np.sin(0.5), np.cos(0.5)]])
    canonical = canonical_poses(joints, left_hip=LEFT_HIP, right_hip=RIGHT_HIP)
    assert np.abs(canonical_poses(joints @ tilt, left_hip=LEFT_HIP, right_hip=RIGHT_HIP) - canonical).max() > 0.05


def test_nearest_distances_match_a_brute_force_loop() -> None:
    rng = np.random.default_rng(7)
    queries = rng.normal(scale=0.3, size=(150, 48)) + 0.2
    reference = rng.normal(scale=0.3, size=(90, 48))
    reference[:5] = queries[:5] + 0.01  # a few near matches
    expected = [min(np.linalg.norm(query - row) for row in reference) for query in queries]
    for chunk in (1, 64, 1000):
        result = nearest_distances(queries, reference, chunk=chunk)
        assert result.shape == (150,)
        np.testing.assert_allclose(result, expected, atol=1e-5)
    assert nearest_distances(queries[:0], reference).shape == (0,)


def test_a_random_body_is_implausible_beside_real_poses(sequences_for) -> None:
    # Real-looking motion: a rest pose with a few centimetres of smooth wiggle. The reference
    # holds one sequence's poses; the "ground truth" is another sequence's, turned and moved.
    motion = sequences_for(H36M_17, lengths={"S1/Walking 1": 400, "S9/Walking 1": 200})
    canonical = lambda joints: canonical_poses(joints, left_hip=LEFT_HIP, right_hip=RIGHT_HIP)
    reference = canonical(motion["S1/Walking 1"])
    truth = canonical(_turned(motion["S9/Walking 1"], 1.0) + [3.0, 1.0, 0.0])
    true_distances = nearest_distances(truth, reference)
    cut = float(np.percentile(true_distances, 95))
    assert cut < 0.2
    np.testing.assert_allclose(implausible_share(true_distances[None], cut), [0.05], atol=0.006)
    # Gaussian joints (0.3 m spread) around a hip: no body at all.
    noise = np.random.default_rng(8).normal(scale=0.3, size=(4, 10, 17, 3))  # (W, N, J, 3)
    noise_distances = nearest_distances(canonical(noise).reshape(40, 48), reference).reshape(4, 10)
    assert noise_distances.min() > 3 * cut
    assert implausible_share(noise_distances, cut).tolist() == [1.0] * 4


def test_implausible_share_by_hand() -> None:
    distances = np.array([[0.1, 0.3, 0.5, 0.2], [0.0, 0.0, 0.0, 0.0]])
    assert implausible_share(distances, 0.25).tolist() == [0.5, 0.0]
    assert implausible_share(distances, 0.2).tolist() == [0.5, 0.0]  # strictly farther


def test_best_sample_shares_and_effective_samples_by_hand() -> None:
    # W = 4 windows, N = 3 samples, T = 2. Best ADE by sample: 0, 0, 2 and a tie of 1 and 2
    # (argmin: 1) -> shares [2, 1, 1] / 4. Effective: exp(-(0.5 ln 0.5 + 2 * 0.25 ln 0.25))
    # = exp(1.5 ln 2) = 2 sqrt 2.
    distances = np.array([
        [[0.1, 0.1], [0.5, 0.5], [0.9, 0.9]],
        [[0.2, 0.0], [0.3, 0.3], [0.2, 0.2]],
        [[1.0, 1.0], [1.0, 1.0], [0.0, 1.0]],
        [[0.4, 0.4], [0.1, 0.3], [0.3, 0.1]],
    ])
    shares = best_sample_shares(distances)
    assert shares.tolist() == [0.5, 0.25, 0.25] and shares.sum() == 1.0
    assert effective_samples(shares) == pytest.approx(2 * np.sqrt(2))


def test_effective_samples_of_one_winner_and_of_equal_winners() -> None:
    assert effective_samples(np.array([0.0, 1.0, 0.0, 0.0])) == pytest.approx(1.0)
    assert effective_samples(np.full(10, 0.1)) == pytest.approx(10.0)
    distances = np.random.default_rng(9).uniform(size=(50, 7, 3))
    assert best_sample_shares(distances).sum() == pytest.approx(1.0)


def test_floor_offsets_see_a_floating_or_sinking_body() -> None:
    observed = np.zeros((1, 3, 2, 3))
    observed[..., 1, 2] = 1.0  # a foot on the floor (z = 0), a head at 1 m
    np.testing.assert_allclose(floor_height(observed), [0.0])
    future = np.zeros((1, 3, 2, 3))  # three samples
    future[0, 0, :, 2] = [0.0, 1.0]  # standing
    future[0, 1, :, 2] = [0.4, 1.4]  # floating 0.4 m up
    future[0, 2, :, 2] = [-0.2, 0.8]  # sunk 0.2 m
    offsets = floor_offsets(future, floor_height(observed))
    np.testing.assert_allclose(offsets, [[0.0, 0.4, 0.2]])
    np.testing.assert_allclose(implausible_share(offsets, 0.1), [2 / 3])


def test_floor_cut_is_the_truths_percentile_and_never_below_two_centimetres() -> None:
    # Synthetic feet touch the floor exactly: a cut of 0 m would count any hover.
    assert floor_cut(np.zeros((20, 3))) == pytest.approx(FLOOR_TOLERANCE) and FLOOR_TOLERANCE == 0.02
    offsets = np.linspace(0.0, 0.1, 101)  # 0 to 10 cm: its 95th percentile is 9.5 cm
    assert floor_cut(offsets) == pytest.approx(0.095)
    assert floor_cut(offsets, 50.0) == pytest.approx(0.05)


def test_onset_steps_measure_the_first_predicted_step() -> None:
    last = np.zeros((1, 4))  # one window, a 4-D pose vector
    pred = np.zeros((1, 2, 3, 4))  # two samples, three frames
    pred[0, 1, 0] = [0.3, 0.4, 0.0, 0.0]  # the second sample leaps 0.5 m at once
    pred[0, :, 1:] = 5.0  # later frames do not count
    np.testing.assert_allclose(onset_steps(pred, last), [[0.0, 0.5]])
