"""Reading and validating archives, cutting windows, the representation, and `dmmgan data info`."""

from __future__ import annotations

from dataclasses import replace

import re
from pathlib import Path

import numpy as np
import pytest

from dmmgan.baselines import zero_velocity
from dmmgan.cli import main
from dmmgan.data import DataError, MotionArchive, load_archive, parse_key
from dmmgan.evaluate import evaluate
from dmmgan.protocols import PROTOCOLS
from dmmgan.representation import Normalizer, join_motion, pose_vectors, split_motion
from dmmgan.skeleton import H36M_17, H36M_32_TO_17
from dmmgan.windows import SplitConfig, make_windows

DLOW, DMMGAN = PROTOCOLS["dlow"], PROTOCOLS["dmmgan"]


def _save(path: Path, sequences: dict[str, np.ndarray]) -> Path:
    np.savez(path, **sequences)
    return path


# --- the flat archive -------------------------------------------------------------------------


def test_flat_archive_round_trip(tmp_path, sequences_for) -> None:
    sequences = sequences_for(H36M_17, lengths={"S1/Walking 1": 30, "S1/Walking 2": 20,
                                                "S11/SittingDown 1": 10, "S9/Eating": 5})
    path = _save(tmp_path / "archive.npz", sequences)
    archive = load_archive(path)
    assert archive.source == str(path) and archive.fps == 50.0 and archive.skeleton == H36M_17
    assert sorted(archive.sequences) == sorted(sequences)
    for key, joints in sequences.items():
        assert archive.sequences[key].dtype == np.float32
        np.testing.assert_array_equal(archive.sequences[key], joints)
    assert archive.subjects == ["S1", "S9", "S11"]  # natural order: S9 before S11
    assert archive.actions == ["Eating", "SittingDown", "Walking"]  # trial numbers dropped
    assert archive.num_frames == 30 + 20 + 10 + 5


def test_parse_key() -> None:
    assert parse_key("S9/Walking 1") == ("S9", "Walking")
    assert parse_key("S11/SittingDown 2") == ("S11", "SittingDown")
    assert parse_key("S1/WalkDog") == ("S1", "WalkDog")


def test_flat_archive_is_read_without_pickle(tmp_path) -> None:
    # An object array in a flat archive must be refused, not unpickled.
    path = tmp_path / "pickled.npz"
    np.savez(path, **{"S1/Walking 1": np.array([{"evil": 1}], dtype=object)})
    with pytest.raises(DataError, match="not a readable motion archive .it holds pickled"):
        load_archive(path)


def test_videopose3d_format_selects_the_17_joints(tmp_path) -> None:
    rng = np.random.default_rng(0)
    walking = rng.uniform(-0.5, 0.5, size=(12, 32, 3)).astype(np.float32)
    eating = rng.uniform(-0.5, 0.5, size=(7, 32, 3)).astype(np.float32)
    positions = {"S1": {"Walking": walking}, "S9": {"Eating 1": eating}}
    path = tmp_path / "data_3d_h36m.npz"
    np.savez(path, positions_3d=np.array(positions, dtype=object))
    archive = load_archive(path)
    assert sorted(archive.sequences) == ["S1/Walking", "S9/Eating 1"]
    selected = [0, 1, 2, 3, 6, 7, 8, 12, 13, 14, 15, 17, 18, 19, 25, 26, 27]
    assert list(H36M_32_TO_17) == selected
    np.testing.assert_array_equal(archive.sequences["S1/Walking"], walking[:, selected])
    np.testing.assert_array_equal(archive.sequences["S9/Eating 1"], eating[:, selected])
    assert archive.subjects == ["S1", "S9"] and archive.num_frames == 19


def test_videopose3d_format_errors(tmp_path, skeleton_15) -> None:
    path = tmp_path / "data_3d_h36m.npz"
    np.savez(path, positions_3d=np.array({"S1": {"Walking": np.zeros((4, 32, 3))}}, dtype=object))
    with pytest.raises(DataError, match="15 joints"):
        load_archive(path, skeleton=skeleton_15)
    np.savez(path, positions_3d=np.array({"S1": {"Walking": np.zeros((4, 17, 3))}}, dtype=object))
    with pytest.raises(DataError, match=re.escape("'S1/Walking'") + r".*\(4, 17, 3\)"):
        load_archive(path)


# --- bad data: the message names the sequence ----------------------------------------------------


@pytest.mark.parametrize(
    "corrupt, message",
    [
        (lambda j: j.reshape(len(j), -1), r"shape \(40, 51\); expected \(T, 17, 3\)"),  # wrong rank
        (lambda j: j[:, :16], r"shape \(40, 16, 3\); expected \(T, 17, 3\)"),  # wrong joint count
        (lambda j: np.where(np.arange(len(j))[:, None, None] == 7, np.nan, j),
         r"51 NaN or inf values \(first at frame 7\)"),
        (lambda j: np.where((np.arange(len(j)) == 3)[:, None, None] & (np.arange(17) == 2)[:, None],
                            np.inf, j),
         r"3 NaN or inf values \(first at frame 3\)"),
        (lambda j: j * 1000, "millimetres"),
    ],
    ids=["rank", "joints", "nan", "inf", "millimetres"],
)
def test_bad_sequences_are_named(tmp_path, sequences_for, corrupt, message) -> None:
    sequences = sequences_for(H36M_17, lengths={"S1/Walking 1": 40, "S1/Eating 1": 40})
    sequences["S1/Eating 1"] = corrupt(sequences["S1/Eating 1"])
    path = _save(tmp_path / "bad.npz", sequences)
    with pytest.raises(DataError, match=re.escape("sequence 'S1/Eating 1'") + ".*" + message):
        load_archive(path)


def test_metres_pass_the_unit_check(sequences_for) -> None:
    # The same motion as the millimetre case, in metres, is accepted.
    sequences = sequences_for(H36M_17, lengths={"S1/Eating 1": 40})
    MotionArchive(sequences=sequences, fps=50.0, skeleton=H36M_17, source="memory")


def test_bad_key(tmp_path, sequences_for) -> None:
    sequences = sequences_for(H36M_17, lengths={"Walking 1": 10})
    path = _save(tmp_path / "bad.npz", sequences)
    with pytest.raises(DataError, match=re.escape("'Walking 1' is not of the form 'Subject/Action trial'")):
        load_archive(path)


def test_unknown_subject_is_named_by_make_windows(sequences_for) -> None:
    sequences = sequences_for(H36M_17, lengths={"S9/Walking 1": 200, "S99/Walking 1": 200})
    archive = MotionArchive(sequences=sequences, fps=50.0, skeleton=H36M_17, source="memory")
    for split in ("train", "val", "test"):
        with pytest.raises(DataError, match=re.escape("sequence 'S99/Walking 1' has subject 'S99'")):
            make_windows(archive, DLOW, split)


def test_missing_file(tmp_path) -> None:
    path = tmp_path / "nowhere.npz"
    with pytest.raises(FileNotFoundError, match=re.escape(str(path))):
        load_archive(path)


def test_text_file_is_not_an_archive(tmp_path) -> None:
    path = tmp_path / "notes.npz"
    path.write_text("these are not motions\n")
    with pytest.raises(DataError, match=re.escape(f"{str(path)!r} is not an .npz archive; supported:")):
        load_archive(path)


def test_npy_file_is_not_an_archive(tmp_path) -> None:
    path = tmp_path / "motion.npy"
    np.save(path, np.zeros((3, 17, 3), dtype=np.float32))
    with pytest.raises(DataError, match="single array, not an .npz archive"):
        load_archive(path)


def test_corrupt_zip_is_not_an_archive(tmp_path) -> None:
    path = tmp_path / "broken.npz"
    path.write_bytes(b"PK\x03\x04" + b"\x00" * 40)
    with pytest.raises(DataError, match="is not an .npz archive"):
        load_archive(path)


def test_empty_archive(tmp_path) -> None:
    path = tmp_path / "empty.npz"
    np.savez(path)
    with pytest.raises(DataError, match="holds no sequences"):
        load_archive(path)


def test_an_archive_at_another_rate_is_resampled(sequences_for) -> None:
    sequences = sequences_for(H36M_17, lengths={"S9/Walking 1": 300})
    archive = MotionArchive(sequences=sequences, fps=25.0, skeleton=H36M_17, source="memory")
    windows = make_windows(archive, DLOW, "test")
    joints = sequences["S9/Walking 1"]
    assert len(windows.buffer) == 599  # 299 / 25 s at 50 Hz
    np.testing.assert_allclose(windows.buffer[::2], joints, atol=1e-6)  # the 25 Hz frames
    np.testing.assert_allclose(windows.buffer[1::2], (joints[:-1] + joints[1:]) / 2, atol=1e-6)
    assert len(windows) == len(make_windows(MotionArchive(
        sequences={"S9/Walking 1": windows.buffer}, fps=50.0, skeleton=H36M_17, source="memory"),
        DLOW, "test"))


# --- windows -------------------------------------------------------------------------------------

# Test windows need s + 125 < T (source frames) under both protocols:
#   T = 250: s in {0, 25, 50, 75, 100}        -> 5 windows (s = 125 gives 250, not < 250);
#   T = 251: s in {0, ..., 125}               -> 6 windows;
#   T = 126: s = 0                            -> 1 window;
#   T = 125: none                             -> skipped.
# For dmmgan, T = 250 subsamples to 50 frames: s' in {0, 5, 10, 15, 20} (s' + 25 < 50), i.e. the
# same source starts 0, 25, ..., 100; T = 251 -> 51 frames -> s' up to 25; T = 126 -> 26 frames.
_TEST_LENGTHS = {"S9/Walking 1": 250, "S9/Eating 1": 125, "S11/Walking 1": 251, "S11/Eating 1": 126}
_TEST_STARTS = {"S9/Walking 1": [0, 25, 50, 75, 100], "S11/Walking 1": [0, 25, 50, 75, 100, 125],
                "S11/Eating 1": [0]}


@pytest.fixture
def test_archive(sequences_for) -> MotionArchive:
    sequences = sequences_for(H36M_17, lengths={"S1/Walking 1": 300, **_TEST_LENGTHS})
    return MotionArchive(sequences=sequences, fps=50.0, skeleton=H36M_17, source="memory")


@pytest.mark.parametrize("protocol", [DLOW, DMMGAN], ids=lambda p: p.name)
def test_test_windows_by_hand(test_archive, protocol) -> None:
    windows = make_windows(test_archive, protocol, "test")
    assert len(windows) == 12
    assert windows.skipped == ["S9/Eating 1"]
    expected_keys = [key for key, starts in _TEST_STARTS.items() for _ in starts]
    assert windows.keys == expected_keys
    assert windows.starts.tolist() == [s for starts in _TEST_STARTS.values() for s in starts]
    assert windows.actions == ["Walking"] * 11 + ["Eating"]
    motion = windows.gather()
    assert motion.shape == (12, protocol.window_frames, 17, 3)
    step = protocol.frame_step
    for i, (key, start) in enumerate(zip(windows.keys, windows.starts)):
        source = test_archive.sequences[key]
        np.testing.assert_array_equal(motion[i], source[start:start + 125:step])
    np.testing.assert_array_equal(windows.gather(np.array([2, 0])), motion[[2, 0]])


def test_no_windows_at_all(sequences_for) -> None:
    sequences = sequences_for(H36M_17, lengths={"S9/Walking 1": 125, "S1/Walking 1": 300})
    archive = MotionArchive(sequences=sequences, fps=50.0, skeleton=H36M_17, source="memory")
    with pytest.raises(DataError, match="no test windows of 125 frames.*1 sequences of the test subjects S9, S11 are too short"):
        make_windows(archive, DLOW, "test")


@pytest.fixture
def train_archive(sequences_for) -> MotionArchive:
    sequences = sequences_for(H36M_17, lengths={"S1/Walking 1": 1500, "S5/Eating 1": 1500,
                                                "S9/Walking 1": 300})
    return MotionArchive(sequences=sequences, fps=50.0, skeleton=H36M_17, source="memory")


@pytest.mark.parametrize("protocol", [DLOW, DMMGAN], ids=lambda p: p.name)
def test_train_and_val_windows_by_hand(train_archive, protocol) -> None:
    # val_fraction 0.1 of 1500 frames: train is frames [0, 1350), val [1350, 1500).
    train = make_windows(train_archive, protocol, "train")
    val = make_windows(train_archive, protocol, "val")
    assert set(train.keys) == set(val.keys) == {"S1/Walking 1", "S5/Eating 1"}
    # dlow: 1350 - 125 = 1225 starts. dmmgan: each phase p has 270 frames of [p, 1350) -> 245
    # starts, times 5 phases = 1225 as well.
    assert len(train) == 2 * 1225
    # val: 150 source frames (30 at 10 FPS) give one window, at frame 1350, in both protocols.
    assert len(val) == 2 and val.starts.tolist() == [1350, 1350]
    span = (protocol.window_frames - 1) * protocol.frame_step  # source frames a window spans
    for key in ("S1/Walking 1", "S5/Eating 1"):
        mine = np.array(train.keys) == key
        assert (train.starts[mine] + span).max() < 1350 <= val.starts[np.array(val.keys) == key].min()
    # Every gathered training window is exactly the source frames its start says.
    motion = train.gather(np.arange(0, len(train), 97))
    for window, i in zip(motion, range(0, len(train), 97)):
        start = train.starts[i]
        np.testing.assert_array_equal(
            window, train_archive.sequences[train.keys[i]][start:start + span + 1:protocol.frame_step])


def test_a_held_out_subject_validates_whole(train_archive) -> None:
    # S5 held out: all of its 1500 frames are validation (1500 - 125 = 1375 frames of starts,
    # one window per 25 at 50 Hz), none are training; S1 keeps its tail only with val_fraction.
    split = SplitConfig(val_subjects=("S5",))
    train = make_windows(train_archive, DLOW, "train", split)
    val = make_windows(train_archive, DLOW, "val", split)
    assert set(train.keys) == {"S1/Walking 1"} and len(train) == 1225
    s5 = np.array(val.keys) == "S5/Eating 1"
    assert val.starts[s5].tolist() == list(range(0, 1375, 25))
    assert val.starts[~s5].tolist() == [1350]
    only = make_windows(train_archive, DLOW, "val", replace(split, val_fraction=0.0))
    assert set(only.keys) == {"S5/Eating 1"}
    assert len(make_windows(train_archive, DLOW, "train", replace(split, val_fraction=0.0))) == 1375
    with pytest.raises(ValueError, match="not training subjects"):
        make_windows(train_archive, DLOW, "val", SplitConfig(val_subjects=("S9",)))
    with pytest.raises(ValueError, match="nothing is left to train on"):
        make_windows(train_archive, DLOW, "val", SplitConfig(train_subjects=("S1", "S5"),
                                                             val_subjects=("S1", "S5")))


def test_dmmgan_train_windows_use_all_five_phases(train_archive) -> None:
    train = make_windows(train_archive, DMMGAN, "train")
    mine = np.array(train.keys) == "S1/Walking 1"
    starts = train.starts[mine]
    assert sorted(set(starts % 5)) == [0, 1, 2, 3, 4]
    assert all((starts % 5 == phase).sum() == 245 for phase in range(5))
    # With train_stride 1 the starts are every source frame 0 .. 5 * 244 + 4.
    assert sorted(starts.tolist()) == list(range(5 * 245))
    # The test split uses phase 0 only.
    assert set(make_windows(train_archive, DMMGAN, "test").starts % 5) == {0}


def test_train_stride(train_archive) -> None:
    config = SplitConfig(train_stride=10)
    train = make_windows(train_archive, DLOW, "train", config)
    # arange(0, 1225, 10) -> 123 starts per sequence
    assert len(train) == 2 * 123 and train.starts[:3].tolist() == [0, 10, 20]


def test_split_config_rejects_bad_values() -> None:
    with pytest.raises(ValueError, match="both the train and test"):
        SplitConfig(train_subjects=("S1", "S9"), test_subjects=("S9", "S11"))
    with pytest.raises(ValueError, match="both the train and test"):  # with Human3.6M's S9, S11
        SplitConfig(train_subjects=("S1", "S9")).resolved(H36M_17)
    with pytest.raises(ValueError, match="val_fraction"):
        SplitConfig(val_fraction=1.0)
    with pytest.raises(ValueError, match="train_stride"):
        SplitConfig(train_stride=0)


# --- a 15-joint skeleton, end to end -------------------------------------------------------------


def test_pipeline_on_a_15_joint_skeleton(tmp_path, skeleton_15, sequences_for) -> None:
    lengths = {"S1/Walking 1": 400, "S5/Sitting 1": 400, "S9/Walking 1": 300, "S11/Sitting 1": 200}
    path = _save(tmp_path / "tiny15.npz", sequences_for(skeleton_15, lengths=lengths))
    archive = load_archive(path, skeleton=skeleton_15)
    assert archive.skeleton.num_joints == 15
    windows = make_windows(archive, DMMGAN, "test")
    # 300 -> 60 frames -> s' in 0..30 step 5 (7); 200 -> 40 frames -> 0, 5, 10 (3).
    assert len(windows) == 10
    assert windows.gather().shape == (10, 25, 15, 3)
    predict = zero_velocity(predicted_frames=DMMGAN.predicted_frames, num_samples=DMMGAN.num_samples)
    report = evaluate(predict, windows, progress=False)
    assert report["num_windows"] == 10 and report["num_samples"] == 10
    assert set(report["per_action"]) == {"Walking", "Sitting"}
    # Zero-velocity ADE by hand: the pose (14 joints, 42-D) is held at the last observed frame.
    motion = windows.gather()
    pose = pose_vectors(motion)  # (W, 25, 42)
    expected_ade = np.linalg.norm(pose[:, 5:] - pose[:, 4:5], axis=-1).mean(-1).mean()
    assert report["metrics"]["ade"] == pytest.approx(expected_ade, rel=1e-5)
    assert report["metrics"]["apd"] == pytest.approx(0.0, abs=1e-6)
    assert all(np.isfinite(value) for value in report["metrics"].values())


# --- representation ------------------------------------------------------------------------------


def test_split_and_join_motion_round_trip() -> None:
    rng = np.random.default_rng(1)
    joints = rng.normal(size=(2, 7, 15, 3))
    hip, pose, origin = split_motion(joints, last_observed=3)
    assert hip.shape == (2, 7, 3) and pose.shape == (2, 7, 14, 3) and origin.shape == (2, 3)
    np.testing.assert_array_equal(origin, joints[:, 3, 0])
    np.testing.assert_allclose(hip[:, 3], 0.0)
    np.testing.assert_allclose(hip[1, 5], joints[1, 5, 0] - joints[1, 3, 0])
    np.testing.assert_allclose(pose[0, 2, 4], joints[0, 2, 5] - joints[0, 2, 0])
    np.testing.assert_allclose(join_motion(hip, pose, origin), joints, atol=1e-12)


def test_pose_vectors() -> None:
    joints = np.array([[[1.0, 2.0, 3.0], [2.0, 2.0, 3.0], [1.0, 5.0, 7.0]]])  # (1, 3, 3)
    assert pose_vectors(joints).tolist() == [[1.0, 0.0, 0.0, 0.0, 3.0, 4.0]]


def test_normalizer_fit_gives_zero_mean_unit_std(tmp_path) -> None:
    rng = np.random.default_rng(2)
    scale = rng.uniform(0.1, 2.0, size=(1, 1, 15, 3))
    windows = (rng.normal(size=(40, 6, 15, 3)) * scale + 3.0).astype(np.float32)
    normalizer = Normalizer.fit(windows, last_observed=2)
    assert normalizer.pose_mean.shape == normalizer.pose_std.shape == (42,)
    assert normalizer.hip_mean.shape == normalizer.hip_std.shape == (3,)
    hip, pose, _ = split_motion(windows.astype(np.float64), 2)
    pose_z = (pose.reshape(-1, 42) - normalizer.pose_mean) / normalizer.pose_std
    hip_z = (hip.reshape(-1, 3) - normalizer.hip_mean) / normalizer.hip_std
    for z in (pose_z, hip_z):
        np.testing.assert_allclose(z.mean(0), 0.0, atol=1e-5)
        np.testing.assert_allclose(z.std(0), 1.0, atol=1e-5)
    # A constant feature gets min_std, not a division by zero.
    still = np.ones((3, 4, 15, 3), dtype=np.float32)
    assert Normalizer.fit(still, last_observed=1).pose_std.tolist() == pytest.approx([1e-3] * 42)

    path = tmp_path / "normalizer.npz"
    np.savez(path, **normalizer.to_arrays())
    with np.load(path, allow_pickle=False) as arrays:
        again = Normalizer.from_arrays(dict(arrays))
    for name, value in normalizer.to_arrays().items():
        assert getattr(again, name).dtype == np.float32
        np.testing.assert_array_equal(getattr(again, name), value)


# --- the synthetic archive and `dmmgan data info` ------------------------------------------------


def test_synthetic_archive() -> None:
    archive = load_archive("synthetic")
    assert archive.source == "synthetic" and archive.skeleton == H36M_17 and archive.fps == 50.0
    assert archive.subjects == ["S1", "S5", "S6", "S7", "S8", "S9", "S11"]
    assert archive.actions == ["Crouching", "Mixed", "Sitting", "Waiting", "Walking", "Waving"]
    assert len(archive.sequences) == 42 and archive.num_frames == 42 * 1500
    # 12 test sequences of 1500 frames: starts 0, 25, ..., 1350 (1350 + 125 < 1500) = 55 each.
    assert len(make_windows(archive, DMMGAN, "test")) == len(make_windows(archive, DLOW, "test")) == 660


def test_cli_data_info_synthetic(capsys) -> None:
    main(["data", "info", "synthetic"])
    out = capsys.readouterr().out
    assert "subjects:  S1, S5, S6, S7, S8, S9, S11" in out
    assert "63,000 at 50 Hz" in out and "42 sequences" in out
    assert "dmmgan (10 FPS, 5->20, N=10): train 36,750; val 30; test 660" in out
    assert "dlow (50 FPS, 25->100, N=50): train 36,750; val 30; test 660" in out


def test_cli_reports_bad_data(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["data", "info", str(tmp_path / "nowhere.npz")])
    assert exit_info.value.code == 1  # a failure; 2 is for usage errors
    assert "dmmgan: error:" in capsys.readouterr().err


# --- the real file -------------------------------------------------------------------------------


@pytest.mark.parametrize("protocol", [DLOW, DMMGAN], ids=lambda p: p.name)
def test_real_file_has_4313_test_windows(h36m_archive, protocol) -> None:
    windows = make_windows(h36m_archive, protocol, "test")
    assert len(windows) == 4313
    assert {key.split("/")[0] for key in windows.keys} == {"S9", "S11"}


def test_degenerate_and_y_up_bodies(synthetic_archive):
    import warnings

    from dmmgan.data import DataError, UpAxisWarning, validate_joints
    from dmmgan.skeleton import H36M_17

    walk = synthetic_archive.sequences["S9/Walking 1"][:50]
    for bad in (np.zeros_like(walk), np.broadcast_to(walk[:, :1], walk.shape), np.round(walk)):
        with pytest.raises(DataError, match="zero length"):
            validate_joints("sequence 'x'", bad, H36M_17)
    with pytest.raises(DataError, match="real numbers"):
        validate_joints("sequence 'x'", walk.astype(np.complex64), H36M_17)
    y_up = np.stack([walk[..., 0], walk[..., 2], -walk[..., 1]], axis=-1)
    with pytest.warns(UpAxisWarning, match=r"upright along y.*\(x, y, z\) -> \(x, -z, y\)"):
        validate_joints("sequence 'x'", y_up, H36M_17)
    restored = np.stack([y_up[..., 0], -y_up[..., 2], y_up[..., 1]], axis=-1)  # the advised fix
    with warnings.catch_warnings():
        warnings.simplefilter("error", UpAxisWarning)
        np.testing.assert_allclose(validate_joints("sequence 'x'", restored, H36M_17), walk, atol=1e-6)


def test_clear_messages_for_foreign_files_units_and_subjects(tmp_path, synthetic_archive, capsys) -> None:
    from dmmgan.data import DataError, load_archive, validate_joints
    from dmmgan.skeleton import H36M_17

    c3d = tmp_path / "walk.c3d"
    c3d.write_text("HEADER")
    with pytest.raises(DataError, match="not an .npz archive; supported: the flat motion archive"):
        load_archive(c3d)
    bvh = tmp_path / "walk.bvh"
    bvh.write_text("HIERARCHY\nROOT Hips\n")
    with pytest.raises(DataError, match="walk.bvh' has no MOTION section"):
        load_archive(bvh)
    walk = synthetic_archive.sequences["S9/Walking 1"][:20]
    with pytest.raises(DataError, match=r"centimetres.*divide by 100\)"):
        validate_joints("sequence 'x'", walk * 100, H36M_17)
    with pytest.raises(DataError, match=r"millimetres.*divide by 1000\)"):
        validate_joints("sequence 'x'", walk * 1000, H36M_17)
    only_train = tmp_path / "train-only.npz"
    np.savez(only_train, **{key: value for key, value in synthetic_archive.sequences.items()
                            if key.startswith("S1/")})
    from dmmgan.protocols import get_protocol
    from dmmgan.windows import make_windows

    with pytest.raises(DataError, match="test subjects S9, S11 .*the archive's subjects are S1"):
        make_windows(load_archive(only_train), get_protocol("dmmgan"), "test")
    unknown = tmp_path / "unknown.npz"
    np.savez(unknown, **{"S42/Walking 1": synthetic_archive.sequences["S9/Walking 1"]})
    main(["data", "info", str(unknown)])  # one's own recording: no windows, and why
    assert "windows:   none: the subjects S42 are in neither the train" in capsys.readouterr().out
    mixed = tmp_path / "mixed.npz"
    np.savez(mixed, **{"S42/Walking 1": synthetic_archive.sequences["S9/Walking 1"],
                       "S9/Walking 1": synthetic_archive.sequences["S9/Walking 1"]})
    with pytest.raises(SystemExit) as exit_info:
        main(["data", "info", str(mixed)])
    assert exit_info.value.code == 1 and "S42" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0 and "dmmgan 0." in capsys.readouterr().out


def test_the_public_api_is_importable_from_the_package() -> None:
    import dmmgan
    from dmmgan import Predictor, StreamingPredictor, load_archive

    assert Predictor.__module__ == "dmmgan.predict" and callable(load_archive)
    assert StreamingPredictor.__name__ == "StreamingPredictor"
    with pytest.raises(AttributeError):
        dmmgan.nothing_here


def test_file_system_errors_are_one_line(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["train", "--config", str(tmp_path), "--out", str(tmp_path / "run"), "--steps", "1"])
    error = capsys.readouterr().err
    assert exit_info.value.code == 1 and error.startswith("dmmgan: error:") and "Traceback" not in error
    assert len(error.strip().splitlines()) == 1
