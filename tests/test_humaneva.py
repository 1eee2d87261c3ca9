"""HumanEva-I: VideoPose3D's data_3d_humaneva15.npz, the 15-joint skeleton, the humaneva
protocol, and every command on it, on a small file of that format that the test writes."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from dmmgan.cli import main
from dmmgan.data import DataError, load_archive
from dmmgan.evaluate import hip_joints
from dmmgan.predict import Predictor
from dmmgan.protocols import get_protocol
from dmmgan.skeleton import H36M_17, H36M_17_TO_HUMANEVA_15, HUMANEVA_15
from dmmgan.streaming import StreamingPredictor
from dmmgan.synthetic import generate_synthetic_archive
from dmmgan.viz import Scene, predict_scene, save_motion
from dmmgan.windows import SplitConfig, make_windows

pytestmark = [pytest.mark.usefixtures("single_thread"),
              pytest.mark.filterwarnings("ignore:`torch.jit.load` is deprecated:DeprecationWarning")]

HUMANEVA = get_protocol("humaneva")

# HumanEva's joints from the synthetic generator's H36M_17 ones: Pelvis <- Hip, Thorax, the
# arms, the legs (H36M's "Foot" is the ankle) and Head.
FROM_H36M_17 = H36M_17_TO_HUMANEVA_15

# (VideoPose3D subject, action, frames at 60 Hz). Excluded: the three takes with a wrong head;
# too short for a 75-frame window (which needs T > 75): the 70- and 75-frame ones.
TAKES = (
    ("Train/S1", "Walking 1 chunk0", 1200),
    ("Train/S1", "Gestures 1 chunk1", 70),
    ("Train/S2", "Jog 1 chunk0", 300),
    ("Train/S3", "Box 1 chunk0", 200),
    ("Train/S3", "Walking 1 chunk0", 300),
    ("Train/S3", "Walking 1 chunk2", 300),
    ("Validate/S1", "Walking 1 chunk0", 300),
    ("Validate/S2", "Jog 1 chunk0", 165),
    ("Validate/S3", "Walking 1 chunk4", 300),
    ("Validate/S3", "ThrowCatch 1 chunk0", 75),
)
# Windows by hand. Test: starts 0, 15, ... while s + 75 < T: 300 -> 15, 165 -> 6. Train: the
# first 90% (1080, 270, 180 frames) at every frame: 1005 + 195 + 105. Validation, cut as the
# test: the last 10% of Walking (120 frames): 0, 15, 30; the others' tails are too short.
TEST_WINDOWS, TRAIN_WINDOWS, VAL_WINDOWS = 15 + 6, 1005 + 195 + 105, 3

TINY_MODELS = {
    "dmmgan": dict(d_model=16, num_heads=2, num_layers=1, feedforward_dim=16, prior_dim=8,
                   gru_hidden=16, hip_d_model=8, hip_gru_hidden=8, critic_d_model=16),
    "dlow": dict(encoder_hidden=16, decoder_hidden=16, latent_dim=4, mlp_hidden=16),
    "stpotr": dict(d_model=16, joint_dim=4, num_heads=2, num_layers=1, feedforward_dim=16,
                   hip_d_model=8, dropout=0.0),
}
TINY_TRAIN = dict(steps=2, batch_size=4, validate_every=2, num_threads=1, multimodal_pool=200,
                  pose_prior_poses=200)


def humaneva_positions() -> dict[str, dict[str, np.ndarray]]:
    """``{subject: {action: (T, 15, 3)}}`` as in VideoPose3D's file: synthetic 60 Hz motion
    mapped to HumanEva's joints, one generator subject per take."""
    positions: dict[str, dict[str, np.ndarray]] = {}
    for index, (subject, action, frames) in enumerate(TAKES):
        motion = generate_synthetic_archive(seed=index, subjects=(f"S{index}",),
                                            sequences_per_subject=1, frames=frames, fps=60.0)
        positions.setdefault(subject, {})[action] = next(iter(motion.values()))[:, FROM_H36M_17]
    return positions


@pytest.fixture(scope="module")
def humaneva_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small ``data_3d_humaneva15.npz``: a pickled dict in an .npz, as VideoPose3D writes it."""
    path = tmp_path_factory.mktemp("humaneva") / "data_3d_humaneva15.npz"
    np.savez(path, positions_3d=np.array(humaneva_positions(), dtype=object))
    return path


@pytest.fixture(scope="module")
def archive(humaneva_path: Path):
    return load_archive(humaneva_path)


def _config(tmp_path: Path, method: str) -> Path:
    """A TOML file of a tiny model of ``method`` trained for two steps."""
    table = lambda values: "".join(f"{key} = {json.dumps(value)}\n" for key, value in values.items())
    path = tmp_path / f"{method}.toml"
    path.write_text(f"[model]\n{table(TINY_MODELS[method])}[train]\n{table(TINY_TRAIN)}")
    return path


# --- the skeleton, the reader and the keys ---------------------------------------------------------


def test_the_skeleton_is_videopose3ds() -> None:
    assert HUMANEVA_15.parents == (-1, 0, 1, 2, 3, 1, 5, 6, 0, 8, 9, 0, 11, 12, 1)
    assert [left for left, _ in HUMANEVA_15.symmetry] == [2, 3, 4, 8, 9, 10]
    assert [right for _, right in HUMANEVA_15.symmetry] == [5, 6, 7, 11, 12, 13]
    names = HUMANEVA_15.joint_names
    assert names[0] == "Pelvis" and names[1] == "Thorax" and names[14] == "Head"
    # The thorax carries both shoulders and the head; the pelvis carries the thorax and hips.
    assert [child for child, parent in HUMANEVA_15.bones if parent == 1] == [2, 5, 14]
    assert [child for child, parent in HUMANEVA_15.bones if parent == 0] == [1, 8, 11]
    assert all(names[left][0] == "L" and names[right][0] == "R" for left, right in HUMANEVA_15.symmetry)
    assert hip_joints(HUMANEVA_15) == (8, 11)  # LHip, RHip: the facing of the realism metrics
    renamed = {"Pelvis": "Hip", "LAnkle": "LFoot", "RAnkle": "RFoot"}
    assert ([H36M_17.joint_names[joint] for joint in FROM_H36M_17]
            == [renamed.get(name, name) for name in names])
    # The tree is H36M_17's without the spine (7) and the nose (9), whose children hang from
    # their parents, the hip (0) and the thorax (8).
    dropped = {7: 0, 9: 8}
    for child, parent in HUMANEVA_15.bones:
        h36m_parent = H36M_17.parents[FROM_H36M_17[child]]
        assert FROM_H36M_17[parent] == dropped.get(h36m_parent, h36m_parent)


def test_the_reader_takes_skeleton_rate_and_keys_from_the_file(humaneva_path, archive) -> None:
    positions = humaneva_positions()
    assert archive.skeleton == HUMANEVA_15 and archive.fps == 60.0
    assert len(archive.sequences) == len(TAKES)
    np.testing.assert_array_equal(archive.sequences["Train-S1/Walking 1 chunk0"],
                                  positions["Train/S1"]["Walking 1 chunk0"])
    assert archive.subjects == ["Train-S1", "Train-S2", "Train-S3",
                                "Validate-S1", "Validate-S2", "Validate-S3"]
    # The chunk is part of the trial: the actions are HumanEva's.
    assert archive.actions == ["Box", "Gestures", "Jog", "ThrowCatch", "Walking"]
    # A flat archive of the same sequences reads back the same (the keys round-trip).
    flat = humaneva_path.with_name("flat.npz")
    np.savez(flat, **archive.sequences)
    again = load_archive(flat, skeleton=HUMANEVA_15, fps=60.0)
    assert again.subjects == archive.subjects and again.actions == archive.actions


def test_reader_errors(tmp_path, humaneva_path) -> None:
    with pytest.raises(DataError, match="skeleton 'humaneva-15' .15 joints.*'h36m-17' has 17"):
        load_archive(humaneva_path, skeleton=H36M_17)
    with pytest.raises(DataError, match="60 Hz motion, not 50 Hz"):
        load_archive(humaneva_path, fps=50.0)
    walk = humaneva_positions()["Train/S1"]["Walking 1 chunk0"]
    mixed = tmp_path / "mixed.npz"
    h36m_32 = np.zeros((len(walk), 32, 3))
    h36m_32[:, [0, 1, 2, 3, 6, 7, 8, 12, 13, 14, 15, 17, 18, 19, 25, 26, 27]] = walk[:, [0] * 17]
    np.savez(mixed, positions_3d=np.array({"S1": {"Walking": h36m_32}, "Train/S1": {"Jog 1": walk}},
                                          dtype=object))
    with pytest.raises(DataError, match=r"mixes sequences of \[15, 32\] joints"):
        load_archive(mixed)
    odd = tmp_path / "odd.npz"
    np.savez(odd, positions_3d=np.array({"Train/S1": {"Jog 1": walk[:, :14]}}, dtype=object))
    with pytest.raises(DataError, match=r"'Train-S1/Jog 1'.*\(1200, 14, 3\); VideoPose3D files hold "
                                        r"\(T, 32, 3\) or \(T, 15, 3\)"):
        load_archive(odd)


# --- the protocol's windows ------------------------------------------------------------------------


def test_humaneva_windows(archive) -> None:
    assert (HUMANEVA.fps, HUMANEVA.observed_frames, HUMANEVA.predicted_frames,
            HUMANEVA.num_samples) == (60.0, 15, 60, 50)
    test = make_windows(archive, HUMANEVA, "test")
    assert len(test) == TEST_WINDOWS
    assert test.excluded == ["Validate-S3/Walking 1 chunk4"]
    assert test.skipped == ["Validate-S3/ThrowCatch 1 chunk0"]  # 75 frames: no s with s + 75 < 75
    walking = [start for key, start in zip(test.keys, test.starts) if key == "Validate-S1/Walking 1 chunk0"]
    assert walking == list(range(0, 225, 15))  # every 15 frames, the last at 210 (210 + 75 < 300)
    assert test.gather().shape == (TEST_WINDOWS, 75, 15, 3)
    train, val = make_windows(archive, HUMANEVA, "train"), make_windows(archive, HUMANEVA, "val")
    assert len(train) == TRAIN_WINDOWS and len(val) == VAL_WINDOWS
    assert sorted(train.excluded) == ["Train-S3/Walking 1 chunk0", "Train-S3/Walking 1 chunk2"]
    assert train.skipped == ["Train-S1/Gestures 1 chunk1"]
    assert not {key.split("/")[0] for key in train.keys} & {key.split("/")[0] for key in test.keys}
    # An explicit split replaces the dataset's subjects (the excluded takes stay out).
    own = SplitConfig(train_subjects=("Train-S1",),
                      test_subjects=("Train-S2", "Train-S3", "Validate-S1", "Validate-S2", "Validate-S3"))
    assert len(make_windows(archive, HUMANEVA, "train", own)) == 1005


def test_data_info(humaneva_path, capsys) -> None:
    main(["data", "info", str(humaneva_path)])
    out = capsys.readouterr().out
    assert "skeleton:  humaneva-15 (15 joints)" in out
    assert "3,210 at 60 Hz" in out and "10 sequences" in out
    assert ("split:     HumanEva-I's: train Train-S1, Train-S2, Train-S3; "
            "test Validate-S1, Validate-S2, Validate-S3") in out
    assert ("humaneva (60 FPS, 15->60, N=50): train 1,305 (1 sequences too short, 2 takes "
            "excluded); val 3 (3 sequences too short, 2 takes excluded); test 21 (1 sequences "
            "too short, 1 takes excluded)") in out
    assert "dmmgan (10 FPS, 5->20, N=10): train " in out  # resampled to 50 Hz


# --- every command and method on the 15 joints ------------------------------------------------------


@pytest.mark.parametrize("method, variant", [("dmmgan", "dmmgan"), ("dmmgan", "mmgan"),
                                             ("dmmgan", "hip-only"), ("dlow", None), ("stpotr", None)])
def test_train_and_evaluate_each_method(method, variant, humaneva_path, tmp_path, capsys) -> None:
    out = tmp_path / "run"
    main(["train", "--data", str(humaneva_path), "--out", str(out), "--method", method,
          "--config", str(_config(tmp_path, method)), *(["--variant", variant] if variant else [])])
    predictor = Predictor.from_checkpoint(out / "best.pt")
    assert predictor.protocol.name == "humaneva" and predictor.skeleton == HUMANEVA_15
    saved = (out / "config.toml").read_text()
    assert 'train_subjects = ["Train-S1", "Train-S2", "Train-S3"]' in saved
    report_path = tmp_path / "report.json"
    main(["evaluate", "--checkpoint", str(out / "best.pt"), "--data", str(humaneva_path),
          "--json", str(report_path)])
    report = json.loads(report_path.read_text())
    assert report["protocol"] == "humaneva" and report["num_windows"] == TEST_WINDOWS
    assert report["num_samples"] == (1 if method == "stpotr" else 50)
    metrics = report["metrics"]
    assert all(np.isfinite(value) for value in metrics.values())
    assert {"ade", "fde", "ade_hip", "limb_stretch", "implausible@1s", "off_floor@1s",
            "de@0.5s", "de@1s"} <= set(metrics)
    assert "de@1.5s" not in metrics  # the protocol predicts 1 s
    # The hip-relative pose of 14 joints: 42 numbers per frame.
    history = load_archive(humaneva_path).sequences["Validate-S1/Walking 1 chunk0"][:15]
    prediction = predictor(history)
    assert prediction.joints.shape == (predictor.num_samples, 60, 15, 3)
    assert predictor.encode(torch.from_numpy(history[None]))[0].shape == (1, 15, 42)
    np.testing.assert_allclose(prediction.times[[29, 59]], [0.5, 1.0])


def test_baselines_visualize_export_and_streaming(humaneva_path, tmp_path, capsys) -> None:
    main(["evaluate", "--method", "zero-velocity", "--data", str(humaneva_path),
          "--json", str(tmp_path / "zv.json")])
    zero = json.loads((tmp_path / "zv.json").read_text())
    assert zero["protocol"] == "humaneva" and zero["num_windows"] == TEST_WINDOWS
    assert zero["metrics"]["apd"] == pytest.approx(0.0, abs=1e-6)

    out = tmp_path / "run"
    main(["train", "--data", str(humaneva_path), "--out", str(out),
          "--config", str(_config(tmp_path, "dmmgan"))])
    checkpoint = str(out / "best.pt")
    picture = tmp_path / "futures.png"
    main(["visualize", "--checkpoint", checkpoint, "--data", str(humaneva_path), "--window", "3",
          "--out", str(picture)])
    with Image.open(picture) as image:
        assert image.size[0] > 1000  # 51 panels of final poses and the top view
    predictor = Predictor.from_checkpoint(checkpoint)
    # An animation of three samples over a few frames (all 50 over 75 frames take half a minute).
    motion = load_archive(humaneva_path).sequences["Validate-S2/Jog 1 chunk0"][:75]
    scene = predict_scene(predictor, motion)
    short = Scene(observed=scene.observed[-2:], future=scene.future[:3],
                  predicted=scene.predicted[:3, :3], skeleton=scene.skeleton, fps=scene.fps)
    with Image.open(save_motion(short, tmp_path / "jog.gif")) as gif:
        assert gif.n_frames == 5

    test = make_windows(load_archive(humaneva_path), HUMANEVA, "test")
    histories = test.gather(np.array([0, 7, 20]))[:, :15]  # (3, T_obs, J, 3) = (3, 15, 15, 3)
    scripted = tmp_path / "model.pt"
    main(["export", "--checkpoint", checkpoint, "--format", "torchscript", "--out", str(scripted)])
    assert "history (B, 15, 15, 3) -> joints (B, 50, 60, 15, 3)" in capsys.readouterr().out
    loaded = torch.jit.load(str(scripted))
    with torch.inference_mode():
        np.testing.assert_allclose(loaded(torch.from_numpy(histories)).numpy(),
                                   predictor.predict_numpy(histories), atol=1e-4, rtol=0)
    if importlib.util.find_spec("onnxruntime") is not None and importlib.util.find_spec("onnx") is not None:
        import onnxruntime

        onnx_path = tmp_path / "model.onnx"
        main(["export", "--checkpoint", checkpoint, "--format", "onnx", "--out", str(onnx_path)])
        session = onnxruntime.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
        (joints,) = session.run(None, {"history": histories.astype(np.float32)})
        np.testing.assert_allclose(joints, predictor.predict_numpy(histories), atol=1e-4, rtol=0)

    # A 60 Hz stream predicts at every frame once 15 frames are in, as the predictor does.
    walk = load_archive(humaneva_path).sequences["Validate-S1/Walking 1 chunk0"]
    stream = StreamingPredictor(predictor)
    predictions = [stream.push(frame, index / 60.0) for index, frame in enumerate(walk[:20])]
    assert [prediction is None for prediction in predictions] == [True] * 14 + [False] * 6
    np.testing.assert_allclose(predictions[-1].joints, predictor(walk[5:20]).joints, atol=1e-4, rtol=0)
