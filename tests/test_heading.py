"""The facing frame (``heading = "facing"``): futures that do not depend on the world's yaw."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from dmmgan.config import ConfigError, RunConfig, TrainConfig
from dmmgan.model import ModelConfig
from dmmgan.predict import Predictor
from dmmgan.protocols import get_protocol
from dmmgan.representation import NormalisedMirror, facing_turn, model_frame, turned
from dmmgan.skeleton import H36M_17
from dmmgan.windows import make_windows


def yaw(degrees: float) -> np.ndarray:
    angle = np.deg2rad(degrees)
    return np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])


def test_the_turn_takes_the_hips_onto_x_and_back():
    # Root, left hip, right hip: left -> right along -y, as for a person facing -x.
    joints = torch.tensor([[[5.0, 0.0, 1.0], [5.0, 0.1, 1.0], [5.0, -0.1, 1.0]]])
    turn = facing_turn(joints, left_hip=1, right_hip=2)
    facing = turned(joints, turn)
    torch.testing.assert_close(facing[0, 2] - facing[0, 1], torch.tensor([0.2, 0.0, 0.0]))
    torch.testing.assert_close(facing[..., 2], joints[..., 2])  # heights stay
    torch.testing.assert_close(turned(facing, turn, back=True), joints)
    assert torch.allclose(turn[0] @ turn[0].T, torch.eye(3), atol=1e-6)


def test_hips_one_above_the_other_give_no_turn():
    joints = torch.tensor([[[0.0, 0.0, 1.0], [0.0, 0.0, 1.1], [0.0, 0.0, 0.9]]])
    torch.testing.assert_close(facing_turn(joints, left_hip=1, right_hip=2), torch.eye(3)[None])


def test_a_world_model_keeps_the_motion():
    motion = torch.randn(2, 4, 17, 3)
    same, turn = model_frame(motion, None)
    assert same is motion and turn is None


def test_heading_is_checked(synthetic_archive):
    with pytest.raises(ValueError, match="heading"):
        ModelConfig(heading="north")
    facing = RunConfig(model=ModelConfig(heading="facing"), train=TrainConfig(augment_rotation=True))
    with pytest.raises(ConfigError, match="augment_rotation does nothing"):
        facing.resolved(get_protocol("dmmgan"), synthetic_archive.skeleton)
    hipless = replace(synthetic_archive.skeleton, symmetry=())
    with pytest.raises(ConfigError, match="heading 'facing' needs the hips"):
        RunConfig(model=ModelConfig(heading="facing")).resolved(get_protocol("dmmgan"), hipless)


@pytest.fixture(scope="module")
def histories(synthetic_archive) -> np.ndarray:
    """Four test histories ``(4, T_obs, 17, 3)``."""
    protocol = get_protocol("dmmgan")
    windows = make_windows(synthetic_archive, protocol, "test")
    return windows.gather(np.array([0, 30, 60, 90]))[:, :protocol.observed_frames].astype(np.float64)


def turned_prediction(predictor: Predictor, histories: np.ndarray, degrees: float) -> np.ndarray:
    """The futures of ``histories`` turned by ``degrees`` about the vertical, turned back."""
    rotation = yaw(degrees)
    return predictor.predict_numpy(histories @ rotation.T) @ rotation


def test_a_facing_model_predicts_the_same_futures_whichever_way_the_world_turns(
        tiny_facing_checkpoint, tiny_predictor, histories):
    facing = Predictor.from_checkpoint(tiny_facing_checkpoint)
    assert facing.facing_hips == (4, 1)  # LHip, RHip
    expected = facing.predict_numpy(histories)
    for degrees in (90.0, 180.0, 33.0):
        np.testing.assert_allclose(turned_prediction(facing, histories, degrees), expected, atol=1e-4, rtol=0)
    # The world-frame model of the same size does depend on the turn.
    world = tiny_predictor.predict_numpy(histories)
    assert np.abs(turned_prediction(tiny_predictor, histories, 90.0) - world).max() > 1e-2


def test_the_mirror_map_mirrors_normalised_features():
    generator = torch.Generator().manual_seed(0)
    stats = {"pose_mean": torch.randn(48, generator=generator),
             "pose_std": torch.rand(48, generator=generator) + 0.5,
             "hip_mean": torch.randn(3, generator=generator),
             "hip_std": torch.rand(3, generator=generator) + 0.5}
    mirror = NormalisedMirror.build(stats, H36M_17.mirror_order)
    joints = torch.randn(2, 5, 17, 3, generator=generator)  # (B, T, J, 3), the root at the hip
    flipped = joints[..., list(H36M_17.mirror_order), :] * torch.tensor([-1.0, 1.0, 1.0])

    def normalised(joints):  # -> pose (B, T, 48), hip (B, T, 3)
        pose = (joints[..., 1:, :] - joints[..., :1, :]).flatten(-2)
        return ((pose - stats["pose_mean"]) / stats["pose_std"],
                (joints[..., 0, :] - stats["hip_mean"]) / stats["hip_std"])

    pose, hip = normalised(joints)
    mirrored_pose, mirrored_hip = normalised(flipped)
    torch.testing.assert_close(mirror.pose(pose), mirrored_pose)
    torch.testing.assert_close(mirror.hip(hip), mirrored_hip)
    torch.testing.assert_close(mirror.pose(mirror.pose(pose)), pose)  # its own inverse
    torch.testing.assert_close(mirror.hip(mirror.hip(hip)), hip)


def test_hip_mirror_gives_a_mirror_symmetric_hip_on_the_floor_plane(tiny_mirror_checkpoint):
    model = Predictor.from_checkpoint(tiny_mirror_checkpoint).model
    generator = torch.Generator().manual_seed(1)
    observed_hip = torch.randn(3, 5, 3, generator=generator)
    future_pose = torch.randn(3, 10, 20, 48, generator=generator)
    mirror = model.mirror

    def hip(observed_hip, future_pose):
        with torch.inference_mode():
            return model._mirror_mean(observed_hip, future_pose)

    mean = hip(observed_hip, future_pose)
    plain = model.hip_module(observed_hip, future_pose).detach()
    assert (mean[..., :2] - plain[..., :2]).abs().max() > 1e-3  # the mirror image was read
    torch.testing.assert_close(mean[..., 2], plain[..., 2])  # the heights are the module's
    # The trajectory of the mirrored window is the mirror image of the window's, on x and y.
    mirrored = mirror.hip(hip(mirror.hip(observed_hip), mirror.pose(future_pose)))
    torch.testing.assert_close(mirrored[..., :2], mean[..., :2], atol=1e-5, rtol=0)


def test_hip_mirror_changes_prediction_only(tiny_mirror_checkpoint):
    model = Predictor.from_checkpoint(tiny_mirror_checkpoint).model
    generator = torch.Generator().manual_seed(2)
    observed_pose, observed_hip = torch.randn(2, 5, 48, generator=generator), torch.randn(2, 5, 3, generator=generator)

    def hip(hip_mirror: bool, training: bool) -> torch.Tensor:
        model.config.hip_mirror = hip_mirror
        model.train(training)
        torch.manual_seed(3)  # the same dropout in training
        with torch.inference_mode():
            return model(observed_pose, observed_hip)[1]

    torch.testing.assert_close(hip(True, training=True), hip(False, training=True))
    assert (hip(True, training=False) - hip(False, training=False)).abs().max() > 1e-3


def test_hip_mirror_is_checked(synthetic_archive):
    with pytest.raises(ValueError, match="hip_mirror .* needs heading = 'facing'"):
        ModelConfig(hip_mirror=True)
    one_sided = replace(synthetic_archive.skeleton, symmetry=())
    with pytest.raises(ConfigError, match="hip_mirror swaps left and right"):
        RunConfig(model=ModelConfig(heading="facing", hip_mirror=True)).resolved(
            get_protocol("dmmgan"), one_sided)
    from dmmgan.model import DMMGAN

    with pytest.raises(ValueError, match="left/right pairs"):
        DMMGAN(ModelConfig(heading="facing", hip_mirror=True))  # mirror_order not derived
    model = DMMGAN(ModelConfig(heading="facing", hip_mirror=True,
                               mirror_order=H36M_17.mirror_order)).eval()
    with pytest.raises(RuntimeError, match="use_statistics"):
        model(torch.zeros(1, 5, 48), torch.zeros(1, 5, 3))


# torch.jit.load is deprecated in torch 2.13, but TorchScript is what the export writes.
@pytest.mark.filterwarnings("ignore:`torch.jit.load` is deprecated:DeprecationWarning")
def test_hip_mirror_is_turned_on_for_a_trained_checkpoint(tiny_facing_checkpoint, tiny_checkpoint,
                                                          histories, tmp_path, capsys):
    plain = Predictor.from_checkpoint(tiny_facing_checkpoint)
    mirrored = Predictor.from_checkpoint(tiny_facing_checkpoint, hip_mirror=True)
    assert not plain.model.config.hip_mirror and mirrored.model.config.hip_mirror
    before, after = plain.predict_numpy(histories), mirrored.predict_numpy(histories)
    pose = lambda joints: joints - joints[..., :1, :]  # noqa: E731
    np.testing.assert_allclose(pose(after), pose(before), atol=1e-5, rtol=0)  # the same poses
    np.testing.assert_allclose(after[..., 0, 2], before[..., 0, 2], atol=1e-5, rtol=0)  # heights
    assert np.abs(after[..., 0, :2] - before[..., 0, :2]).max() > 1e-3
    with pytest.raises(ValueError, match="needs heading = 'facing'"):
        Predictor.from_checkpoint(tiny_checkpoint, hip_mirror=True)
    from dmmgan.cli import main

    hips = {}
    for switch in ("on", "off"):
        main(["evaluate", "--checkpoint", str(tiny_facing_checkpoint), "--hip-mirror", switch,
              "--no-realism", "--json", str(tmp_path / f"{switch}.json")])
        hips[switch] = json.loads((tmp_path / f"{switch}.json").read_text())["metrics"]["ade_hip"]
    assert hips["on"] != hips["off"]
    # The other commands that read a checkpoint take it too: an export predicts with it.
    main(["export", "--checkpoint", str(tiny_facing_checkpoint), "--format", "torchscript",
          "--out", str(tmp_path / "mirror.pt"), "--hip-mirror", "on"])
    exported = torch.jit.load(str(tmp_path / "mirror.pt"))
    with torch.inference_mode():
        joints = exported(torch.from_numpy(histories.astype(np.float32))).numpy()
    np.testing.assert_allclose(joints, after, atol=1e-4, rtol=0)
    with pytest.raises(SystemExit) as stop:
        main(["evaluate", "--checkpoint", str(tiny_checkpoint), "--hip-mirror", "on", "--no-realism"])
    assert stop.value.code == 1 and "needs heading = 'facing'" in capsys.readouterr().err
