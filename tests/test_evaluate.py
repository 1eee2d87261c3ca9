"""The evaluation path: baselines on hand-made windows, the report, saved predictions, bad
methods, and the calibration figures of EVALUATION.md on the real file."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dmmgan import metrics
from dmmgan.baselines import constant_velocity, make_baseline, zero_velocity
from dmmgan.cli import main
from dmmgan.evaluate import MAIN_METRICS, evaluate, format_table, hip_joints, realism_reference
from dmmgan.protocols import PROTOCOLS, Protocol
from dmmgan.representation import pose_vectors
from dmmgan.skeleton import H36M_17, Skeleton
from dmmgan.windows import WindowSet, make_windows

# 2 observed and 3 predicted frames at 2 FPS, so that horizons 0.5 s, 1 s and 1.5 s are the
# predicted frames 0, 1 and 2 (2 s would be frame 3: out of range, not reported).
TINY = Protocol(name="tiny", source_fps=2.0, frame_step=1, observed_frames=2, predicted_frames=3,
                num_samples=2)

# Three joints moving on straight lines: the hip at (0.03, 0.04, 0) per frame (|v| = 0.05),
# joint 1 at the hip's velocity + (0, 0.3, 0), joint 2 at + (0, 0, 0.4). The hip-relative pose
# therefore moves 0.5 per frame (sqrt(0.3^2 + 0.4^2), 6-D).
REST = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0], [0.0, 0.2, 1.3]])
VELOCITY = np.array([[0.03, 0.04, 0.0], [0.03, 0.34, 0.0], [0.03, 0.04, 0.4]])
LINE = (REST + np.arange(5)[:, None, None] * VELOCITY).astype(np.float32)  # (5, 3, 3)
# Both joints hang from the hip: bones (1, 0) and (2, 0), and they count as the hips.
TINY_SKELETON = Skeleton(name="tiny-3", joint_names=("Hip", "LHip", "RHip"), parents=(-1, 0, 0),
                         symmetry=((1, 2),))


def _windows(*motions: np.ndarray, keys: list[str], skeleton: Skeleton | None = None) -> WindowSet:
    return WindowSet(protocol=TINY, buffer=np.concatenate(motions),
                     offsets=np.arange(len(motions)) * 5, keys=keys, starts=np.zeros(len(motions), int),
                     skeleton=skeleton)


def _predictor(name: str):
    return make_baseline(name, predicted_frames=TINY.predicted_frames, num_samples=TINY.num_samples)


def test_baselines_by_hand() -> None:
    observed = LINE[None, :2]
    still = zero_velocity(predicted_frames=3, num_samples=2)(observed)
    assert still.shape == (1, 2, 3, 3, 3)
    np.testing.assert_array_equal(still[0, 1, 2], LINE[1])
    moving = constant_velocity(predicted_frames=3, num_samples=2)(observed)
    np.testing.assert_allclose(moving[0, 0], LINE[2:], atol=1e-6)
    with pytest.raises(ValueError, match="at least 2 observed frames"):
        constant_velocity(predicted_frames=3, num_samples=2)(observed[:, 1:])
    with pytest.raises(ValueError, match="unknown baseline 'linear'; valid: zero-velocity, constant-velocity"):
        make_baseline("linear", predicted_frames=3, num_samples=2)


def test_constant_velocity_is_exact_on_a_straight_line() -> None:
    report = evaluate(_predictor("constant-velocity"), _windows(LINE, keys=["S9/Walking 1"]),
                      progress=False)
    assert report["num_windows"] == 1 and report["num_samples"] == 2
    for name in ("apd", "ade", "fde", "ade_hip", "fde_hip", "de@0.5s", "mpjpe@1.5s"):
        assert report["metrics"][name] == pytest.approx(0.0, abs=1e-5), name
    for name in ("mmade", "mmfde", "mmade_hip", "mmfde_hip"):
        # The multimodal distances use a float32 Gram matrix: exact matches come out near 1e-4.
        assert report["metrics"][name] == pytest.approx(0.0, abs=1e-3), name


def test_zero_velocity_by_hand() -> None:
    # Future frames k = 1, 2, 3 after the last observed one: pose distance 0.5 k, hip 0.05 k.
    # ADE = 0.5 * 2 = 1, FDE = 1.5; ade_hip = 0.05 * 2 = 0.1, fde_hip = 0.15.
    # Horizons: de@0.5s/1s/1.5s = 0.5, 1, 1.5; per-joint mpjpe = (0.3 k + 0.4 k) / 2 = 0.35 k.
    # The two samples are equal, so the first always has the best ADE: one effective sample.
    # The windows have no skeleton, so there are no limb figures. The lowest joints stay at
    # z = 1 (the floor), so no sample is off the floor at 1 s (2 s is out of range).
    report = evaluate(_predictor("zero-velocity"), _windows(LINE, keys=["S9/Walking 1"]),
                      progress=False)
    expected = {"apd": 0.0, "ade": 1.0, "fde": 1.5, "mmade": 1.0, "mmfde": 1.5, "ade_hip": 0.1,
                "fde_hip": 0.15, "mmade_hip": 0.1, "mmfde_hip": 0.15, "ade_hip_best": 0.1,
                "fde_hip_best": 0.15, "de@0.5s": 0.5, "de@1s": 1.0, "de@1.5s": 1.5,
                "mpjpe@0.5s": 0.35, "mpjpe@1s": 0.7, "mpjpe@1.5s": 1.05, "effective_samples": 1.0,
                "off_floor@1s": 0.0, "jump": 0.0}
    assert report["metrics"] == pytest.approx(expected, abs=1e-5)
    assert report["jump_cut"] == pytest.approx(0.5)  # the truth's first step; standing still is below it
    assert list(report["metrics"])[:len(MAIN_METRICS)] == list(MAIN_METRICS)
    assert report["useful_samples"] == [1.0, 0.0]


def test_multimodal_ground_truth_by_hand() -> None:
    # Window A: the straight line. Window B: the same observed frames 10 m away along x, then
    # standing still. Their last observed poses are equal, so each is in the other's group.
    # Zero-velocity on A: ADE 1, FDE 1.5, hips 0.1, 0.15 (see above); against B's future 0.
    #   -> mmade = (1 + 0) / 2 = 0.5, mmfde = 0.75, mmade_hip = 0.05, mmfde_hip = 0.075.
    # Zero-velocity on B is exact (all 0), and against A's future it makes A's errors: the
    # same multimodal figures. B's hip is measured from B's own last observed hip, 10 m away.
    still = np.concatenate([LINE[:2], np.repeat(LINE[1:2], 3, axis=0)]) + np.float32([10.0, 0.0, 0.0])
    report = evaluate(_predictor("zero-velocity"),
                      _windows(LINE, still, keys=["S9/Walking 1", "S11/Sitting 1"]), progress=False)
    walking, sitting = report["per_action"]["Walking"], report["per_action"]["Sitting"]
    assert walking["num_windows"] == sitting["num_windows"] == 1
    shared = {"mmade": 0.5, "mmfde": 0.75, "mmade_hip": 0.05, "mmfde_hip": 0.075}
    assert walking == pytest.approx({"num_windows": 1, **walking, "ade": 1.0, "fde": 1.5,
                                     "ade_hip": 0.1, "fde_hip": 0.15, **shared}, abs=1e-5)
    assert sitting == pytest.approx({"num_windows": 1, **sitting, "ade": 0.0, "fde": 0.0,
                                     "ade_hip": 0.0, "fde_hip": 0.0, **shared}, abs=1e-5)
    assert report["metrics"]["ade"] == pytest.approx(0.5, abs=1e-5)
    assert report["metrics"]["mmade"] == pytest.approx(0.5, abs=1e-5)
    # With a threshold of 0 each window is alone again.
    alone = evaluate(_predictor("zero-velocity"),
                     _windows(LINE, still, keys=["S9/Walking 1", "S11/Sitting 1"]),
                     progress=False, multimodal_threshold=0.0)
    assert alone["per_action"]["Walking"]["mmade"] == pytest.approx(1.0, abs=1e-5)
    assert alone["per_action"]["Sitting"]["mmade"] == pytest.approx(0.0, abs=1e-3)


def test_batches_do_not_change_the_figures() -> None:
    windows = _windows(LINE, LINE + 1, LINE * 0.5, keys=["S9/A 1", "S9/B 1", "S9/C 1"])
    predict = _predictor("zero-velocity")
    whole = evaluate(predict, windows, progress=False)
    batched = evaluate(predict, windows, progress=False, batch_size=2)
    assert batched["metrics"] == pytest.approx(whole["metrics"], abs=1e-7)


def test_limb_figures_by_hand() -> None:
    # Zero-velocity repeats the last observed pose: no stretch, no jitter.
    windows = _windows(LINE, keys=["S9/Walking 1"], skeleton=TINY_SKELETON)
    still = evaluate(_predictor("zero-velocity"), windows, progress=False)["metrics"]
    assert still["limb_stretch"] == still["limb_jitter"] == 0.0
    # Constant velocity follows the line, whose bones grow: at frame k, bone 1 is
    # |(0.1, 0.3 k, 0)| and bone 2 |(0, 0.2, 0.3 + 0.4 k)|; the reference is frame k = 1.
    frames = np.arange(1, 5)
    lengths = np.stack([np.hypot(0.1, 0.3 * frames), np.hypot(0.2, 0.3 + 0.4 * frames)], -1)  # (4, 2)
    reference, future = lengths[0], lengths[1:]
    moving = evaluate(_predictor("constant-velocity"), windows, progress=False)["metrics"]
    assert moving["limb_stretch"] == pytest.approx((np.abs(future - reference) / reference).mean(), rel=1e-5)
    assert moving["limb_jitter"] == pytest.approx((np.abs(np.diff(lengths, axis=0)) / reference).mean(), rel=1e-5)


def test_pose_realism_by_hand() -> None:
    # The reference holds LINE's canonical pose at frame 1 (the last observed one) only. TINY's
    # 1 s horizon is predicted frame 1 (LINE frame 3); 2 s is out of range (not reported).
    # Zero-velocity predicts frame 1 again: distance 0 for both samples, so realism@1s = 0.
    # The truth, LINE frame 3, is at some distance d: the cut is d, and 0 is not above it.
    windows = _windows(LINE, keys=["S9/Walking 1"], skeleton=TINY_SKELETON)
    canonical = lambda joints: metrics.canonical_poses(joints, left_hip=1, right_hip=2)
    reference = canonical(LINE[1:2])
    d = float(np.linalg.norm(canonical(LINE[3]) - reference[0]))
    still = evaluate(_predictor("zero-velocity"), windows, progress=False, realism_reference=reference)
    assert still["metrics"]["realism@1s"] == pytest.approx(0.0, abs=1e-5)
    assert still["metrics"]["implausible@1s"] == 0.0
    assert still["implausible_cut"] == {"1s": pytest.approx(d, abs=1e-5)}
    assert "implausible@2s" not in still["metrics"] and "implausible_per_sample@2s" not in still
    # Sample 1 raised by 1 m (both non-hip joints, along z, which canonicalising keeps): at
    # sqrt 2 from the reference, above the cut d. Half the samples are implausible.
    def one_raised(observed: np.ndarray) -> np.ndarray:
        offset = np.zeros((2, 1, 3, 3), np.float32)  # (N, T, J, 3)
        offset[1, :, 1:, 2] = 1.0
        return zero_velocity(predicted_frames=3, num_samples=2)(observed) + offset

    assert d < np.sqrt(2)
    raised = evaluate(one_raised, windows, progress=False, realism_reference=reference)["metrics"]
    assert raised["realism@1s"] == pytest.approx(np.sqrt(2) / 2, abs=1e-5)
    assert raised["implausible@1s"] == 0.5


def test_realism_needs_a_skeleton_and_hips() -> None:
    with pytest.raises(ValueError, match="no skeleton"):
        evaluate(_predictor("zero-velocity"), _windows(LINE, keys=["S9/Walking 1"]), progress=False,
                 realism_reference=np.zeros((1, 6), np.float32))
    with pytest.raises(ValueError, match=r"shape \(1, 48\); expected canonical poses \(R, 6\)"):
        evaluate(_predictor("zero-velocity"), _windows(LINE, keys=["S9/Walking 1"], skeleton=TINY_SKELETON),
                 progress=False, realism_reference=np.zeros((1, 48), np.float32))
    assert hip_joints(H36M_17) == (4, 1)  # LHip, RHip
    assert hip_joints(TINY_SKELETON) == (1, 2)
    armless = Skeleton(name="chain", joint_names=("Hip", "A", "B"), parents=(-1, 0, 1))
    with pytest.raises(ValueError, match="no left/right pair"):
        hip_joints(armless)


def test_one_sample_has_no_sample_shares_and_the_table_says_so() -> None:
    windows = _windows(LINE, keys=["S9/Walking 1"], skeleton=TINY_SKELETON)
    single = evaluate(make_baseline("zero-velocity", predicted_frames=3, num_samples=1), windows,
                      progress=False)
    assert "effective_samples" not in single["metrics"] and "useful_samples" not in single
    assert single["not_applicable"] == ["apd", "mmade", "mmfde", "mmade_hip", "mmfde_hip"]
    several = evaluate(_predictor("zero-velocity"), windows, progress=False)
    header, _, single_row, several_row = format_table({"single": single, "several": several}).splitlines()
    columns = header.split()
    assert columns[-6:] == ["stretch", "impl@1s", "impl@2s", "floor@2s", "jump", "eff.N"]
    cells = dict(zip(columns, single_row.split()))
    assert (cells["apd"], cells["stretch"], cells["impl@1s"], cells["eff.N"]) == ("n/a", "0.0%", "-", "n/a")
    cells = dict(zip(columns, several_row.split()))
    assert (cells["apd"], cells["stretch"], cells["impl@2s"], cells["eff.N"]) == ("0.000", "0.0%", "-", "1.00")


def test_realism_reference_samples_training_windows() -> None:
    windows = _windows(LINE, LINE + 1, LINE * 0.5, keys=["S1/A 1", "S1/B 1", "S1/C 1"],
                       skeleton=TINY_SKELETON)
    everything = realism_reference(windows)  # 3 windows of 5 frames, 6-D poses
    assert everything.shape == (15, 6) and everything.dtype == np.float32
    some = realism_reference(windows, max_poses=7, seed=1)
    assert some.shape == (7, 6)
    np.testing.assert_array_equal(some, realism_reference(windows, max_poses=7, seed=1))
    # Each reference pose is one of the windows' frames, canonicalised.
    frames = metrics.canonical_poses(windows.buffer, left_hip=1, right_hip=2)
    assert all(np.abs(frames - pose).max(-1).min() < 1e-6 for pose in some)


@pytest.mark.parametrize(
    "bad, message",
    [
        (lambda obs: np.zeros((len(obs), 2, 2, 3, 3)), r"returned shape \(1, 2, 2, 3, 3\); expected \(B, N, 3, 3, 3\) with B = 1"),
        (lambda obs: np.zeros((len(obs), 3, 3, 3)), r"returned shape \(1, 3, 3, 3\)"),
        (lambda obs: np.zeros((len(obs) + 1, 2, 3, 3, 3)), r"with B = 1"),
        (lambda obs: np.full((len(obs), 2, 3, 3, 3), np.nan), "NaN or inf"),
        (lambda obs: np.full((len(obs), 2, 3, 3, 3), np.inf), "NaN or inf"),
    ],
    ids=["frames", "rank", "batch", "nan", "inf"],
)
def test_evaluate_rejects_bad_predictions(bad, message) -> None:
    with pytest.raises(ValueError, match=message):
        evaluate(bad, _windows(LINE, keys=["S9/Walking 1"]), progress=False)


# --- the CLI report and saved predictions ----------------------------------------------------------


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("run")
    report_path, predictions_path = folder / "report.json", folder / "predictions.npz"
    main(["evaluate", "--method", "constant-velocity", "--data", "synthetic", "--protocol", "dmmgan",
          "--json", str(report_path), "--save-predictions", str(predictions_path)])
    return json.loads(report_path.read_text()), predictions_path


def test_json_report(saved_run) -> None:
    report, _ = saved_run
    assert {"method", "data", "split", "protocol", "num_windows", "num_samples", "metrics",
            "per_action"} <= set(report)
    assert report["method"] == "constant-velocity" and report["protocol"] == "dmmgan"
    assert report["num_windows"] == 660 and report["num_samples"] == 10
    horizons = [f"{name}@{seconds}s" for name in ("de", "mpjpe") for seconds in ("0.5", "1", "1.5", "2")]
    realism = [f"{name}@{seconds}s" for name in ("realism", "implausible") for seconds in ("1", "2")]
    assert set(report["metrics"]) == {*MAIN_METRICS, "ade_hip_best", "fde_hip_best", *horizons,
                                      "limb_stretch", "limb_jitter", *realism, "effective_samples",
                                      "off_floor@1s", "off_floor@2s", "jump"}
    assert set(report["per_action"]) == {"Crouching", "Mixed", "Sitting", "Waiting", "Walking", "Waving"}
    assert sum(action["num_windows"] for action in report["per_action"].values()) == 660
    for action in report["per_action"].values():
        assert set(action) == {"num_windows", *report["metrics"]} - {"effective_samples"}
    # Constant velocity's 10 samples are all the same future: the first always wins.
    assert report["useful_samples"] == [1.0] + [0.0] * 9 and report["metrics"]["effective_samples"] == 1.0
    assert len(report["implausible_per_sample@2s"]) == 10 and set(report["implausible_cut"]) == {"1s", "2s"}
    # The synthetic truth touches the floor exactly: the cut is the 2 cm floor of the cut.
    assert report["off_floor_cut"] == {"1s": pytest.approx(0.02), "2s": pytest.approx(0.02)}
    # The samples are one future: each sample's off-floor share is the whole share.
    for horizon in ("1s", "2s"):
        assert report[f"off_floor_per_sample@{horizon}"] == pytest.approx(
            [report["metrics"][f"off_floor@{horizon}"]] * 10, abs=1e-9)
    # At 10 FPS, 2 s is the last predicted frame: de@2s is the FDE.
    assert report["metrics"]["de@2s"] == pytest.approx(report["metrics"]["fde"], abs=1e-9)


def test_saved_predictions_recompute_the_report(saved_run) -> None:
    report, path = saved_run
    with np.load(path, allow_pickle=False) as saved:
        assert set(saved.files) == {"observed", "future", "predicted", "keys", "starts"}
        observed, future, predicted = saved["observed"], saved["future"], saved["predicted"]
        keys, starts = saved["keys"], saved["starts"]
    assert observed.shape == (660, 5, 17, 3) and future.shape == (660, 20, 17, 3)
    assert predicted.shape == (660, 10, 20, 17, 3) and predicted.dtype == np.float32
    from dmmgan.data import load_archive

    windows = make_windows(load_archive("synthetic"), PROTOCOLS["dmmgan"], "test")
    assert keys.tolist() == windows.keys and starts.tolist() == windows.starts.tolist()
    np.testing.assert_array_equal(np.concatenate([observed, future], axis=1), windows.gather())

    # The figures again, from the arrays alone.
    true_pose, pred_pose = pose_vectors(future), pose_vectors(predicted)
    figures = report["metrics"]
    assert metrics.ade(metrics.frame_distances(pred_pose, true_pose)).mean() == pytest.approx(figures["ade"], abs=1e-6)
    assert metrics.fde(metrics.frame_distances(pred_pose, true_pose)).mean() == pytest.approx(figures["fde"], abs=1e-6)
    assert metrics.apd(pred_pose).mean() == pytest.approx(figures["apd"], abs=1e-6)
    origin = observed[:, -1, 0]
    true_hip, pred_hip = future[:, :, 0] - origin[:, None], predicted[:, :, :, 0] - origin[:, None, None]
    hips = metrics.hip_errors(metrics.frame_distances(pred_pose, true_pose), metrics.frame_distances(pred_hip, true_hip))
    assert hips["ade_hip"].mean() == pytest.approx(figures["ade_hip"], abs=1e-6)
    assert hips["fde_hip"].mean() == pytest.approx(figures["fde_hip"], abs=1e-6)
    groups = metrics.multimodal_groups(pose_vectors(observed[:, -1]))
    assert any(len(group) > 1 for group in groups)  # the multimodal sets are not all trivial
    mmade = [metrics.multimodal_errors(pred_pose[w], pred_hip[w], true_pose[group], true_hip[group])["mmade"]
             for w, group in enumerate(groups)]
    assert np.mean(mmade) == pytest.approx(figures["mmade"], abs=1e-6)

    # Realism, from the arrays and the training split.
    bones = H36M_17.bones
    stretch = metrics.limb_stretch(predicted, metrics.bone_lengths(observed[:, -1], bones), bones)
    assert stretch.mean() == pytest.approx(figures["limb_stretch"], rel=1e-5)
    reference = realism_reference(make_windows(load_archive("synthetic"), PROTOCOLS["dmmgan"], "train"))
    assert reference.shape == (20_000, 48)
    canonical = lambda joints: metrics.canonical_poses(joints, left_hip=4, right_hip=1)
    for seconds, frame in (("1s", 9), ("2s", 19)):  # at 10 FPS
        truth = metrics.nearest_distances(canonical(future[:, frame]), reference)  # (W,)
        cut = np.percentile(truth, 95)
        assert report["implausible_cut"][seconds] == pytest.approx(cut, rel=1e-6)
        assert (truth > cut).mean() == pytest.approx(0.05, abs=1 / 660)
        nearest = metrics.nearest_distances(canonical(predicted[:, :, frame]).reshape(-1, 48),
                                            reference).reshape(660, 10)
        assert nearest.mean() == pytest.approx(figures[f"realism@{seconds}"], rel=1e-5)
        assert (nearest > cut).mean() == pytest.approx(figures[f"implausible@{seconds}"], abs=1e-9)
    np.testing.assert_allclose(report["implausible_per_sample@2s"], (nearest > cut).mean(0))


def test_no_realism_skips_the_nearest_pose_figures(tmp_path) -> None:
    path = tmp_path / "report.json"
    main(["evaluate", "--method", "zero-velocity", "--data", "synthetic", "--split", "val",
          "--no-realism", "--json", str(path)])
    report = json.loads(path.read_text())
    assert not any(name.startswith(("realism", "implausible")) for name in [*report, *report["metrics"]])
    assert report["metrics"]["limb_stretch"] == pytest.approx(0.0, abs=1e-6)


# --- the calibration on the real file ----------------------------------------------------------------

CALIBRATION = {
    "dlow": {"ade": 0.563, "fde": 0.834, "mmade": 0.651, "mmfde": 0.858, "ade_hip": 0.260, "fde_hip": 0.477},
    "dmmgan": {"ade": 0.580, "fde": 0.834, "mmade": 0.661, "mmfde": 0.858, "ade_hip": 0.269, "fde_hip": 0.476},
}


@pytest.mark.parametrize("name", ["dmmgan", "dlow"])
def test_zero_velocity_calibration_on_the_real_file(h36m_archive, name) -> None:
    protocol = PROTOCOLS[name]
    windows = make_windows(h36m_archive, protocol, "test")
    predict = zero_velocity(predicted_frames=protocol.predicted_frames, num_samples=protocol.num_samples)
    report = evaluate(predict, windows, progress=False, batch_size=256)
    assert report["num_windows"] == 4313
    assert report["metrics"]["apd"] == pytest.approx(0.0, abs=1e-6)
    assert {metric: round(report["metrics"][metric], 3) for metric in CALIBRATION[name]} == CALIBRATION[name]


@pytest.mark.parametrize("value", ["0", "-3", "2.5"])
def test_evaluate_refuses_a_batch_size_below_one(value, capsys):
    from dmmgan.cli import main

    with pytest.raises(SystemExit) as exit_info:
        main(["evaluate", "--method", "zero-velocity", "--data", "synthetic", "--batch-size", value])
    assert exit_info.value.code == 2 and "positive integer" in capsys.readouterr().err


def test_evaluate_function_refuses_a_batch_size_below_one(synthetic_archive):
    windows = make_windows(synthetic_archive, PROTOCOLS["dmmgan"], "test")
    with pytest.raises(ValueError, match="batch_size"):
        evaluate(make_baseline("zero-velocity", predicted_frames=20, num_samples=10), windows,
                 batch_size=0)


def test_evaluate_method_means_what_it_means_in_train(tiny_checkpoint, capsys):
    main(["evaluate", "--method", "dmmgan", "--checkpoint", str(tiny_checkpoint), "--no-realism"])
    assert "run" in capsys.readouterr().out  # the row is named after the run folder
    with pytest.raises(SystemExit, match="is not a dlow model"):
        main(["evaluate", "--method", "dlow", "--checkpoint", str(tiny_checkpoint), "--no-realism"])
    with pytest.raises(SystemExit, match="trained model's --checkpoint"):
        main(["evaluate", "--method", "dmmgan"])
