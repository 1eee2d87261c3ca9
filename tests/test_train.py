"""Training: checkpoints, resume after SIGKILL, configs, and bad checkpoints."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from dmmgan.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from dmmgan.config import ConfigError, RunConfig
from dmmgan.predict import Predictor
from dmmgan.protocols import get_protocol
from dmmgan.skeleton import H36M_17, HUMANEVA_15
from dmmgan.train import may_be_best, train, worst_implausible
from dmmgan.windows import SplitConfig, make_windows

def _train_cli(out: Path, config: Path | None, steps: int, *extra: str) -> subprocess.Popen:
    command = [sys.executable, "-m", "dmmgan.cli", "train", "--data", "synthetic", "--out", str(out),
               *(["--config", str(config)] if config else []), "--steps", str(steps), *extra]
    return subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _weights(path: Path) -> dict[str, torch.Tensor]:
    return load_checkpoint(path)["model"]


def test_checkpoint_round_trip_gives_identical_outputs(tmp_path, tiny_config_path, synthetic_archive):
    config = RunConfig.from_file(tiny_config_path)
    config.train.steps = 3
    best = train(config, archive=synthetic_archive, protocol=get_protocol("dmmgan"), out=tmp_path / "run",
                 progress=False)
    predictor = Predictor.from_checkpoint(best)
    history = synthetic_archive.sequences["S9/Walking 1"][:25:5]  # 5 frames at 10 FPS
    first, second = predictor(history), Predictor.from_checkpoint(best)(history)
    assert first.joints.shape == (10, 20, 17, 3)
    np.testing.assert_array_equal(first.joints, second.joints)
    content = load_checkpoint(best)
    for key in ("config", "protocol", "skeleton", "normalizer", "package_version", "state"):
        assert key in content
    assert content["protocol"]["name"] == "dmmgan"
    assert (tmp_path / "run" / "config.toml").is_file()
    saved = RunConfig.from_file(tmp_path / "run" / "config.toml")
    assert saved.train.steps == 3 and saved.model.gru_hidden == 16


def test_resume_after_sigkill_matches_an_uninterrupted_run(tmp_path, tiny_config_path):
    steps = 16
    reference = _train_cli(tmp_path / "reference", tiny_config_path, steps)
    assert reference.wait(timeout=300) == 0, reference.stderr.read()

    out = tmp_path / "killed"
    process = _train_cli(out, tiny_config_path, steps)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        if (out / "last.pt").exists() and load_checkpoint(out / "last.pt")["state"]["step"] >= 4:
            break
        if process.poll() is not None:
            pytest.fail(f"training ended before it could be killed: {process.stderr.read()}")
        time.sleep(0.05)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    killed_at = load_checkpoint(out / "last.pt")["state"]["step"]
    assert 4 <= killed_at < steps

    # A plain restart refuses to overwrite the run; --resume continues it.
    again = _train_cli(out, tiny_config_path, steps)
    assert again.wait(timeout=300) != 0 and "--resume" in again.stderr.read()
    changed = _train_cli(out, tiny_config_path, steps, "--resume")
    assert changed.wait(timeout=300) != 0 and "keeps its saved config" in changed.stderr.read()
    resumed = _train_cli(out, None, steps, "--resume")
    assert resumed.wait(timeout=300) == 0, resumed.stderr.read()

    assert load_checkpoint(out / "last.pt")["state"]["step"] == steps
    final, expected = _weights(out / "last.pt"), _weights(tmp_path / "reference" / "last.pt")
    for name in expected:
        torch.testing.assert_close(final[name], expected[name], rtol=0, atol=0, msg=name)
    logged = [line for line in (out / "metrics.jsonl").read_text().splitlines() if '"loss"' in line]
    assert len(logged) == steps  # the steps after the checkpoint were dropped, then redone


def test_corrupt_and_mismatched_checkpoints_get_clear_errors(tmp_path, tiny_config_path, synthetic_archive):
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="corrupt or not a dmmgan checkpoint"):
        Predictor.from_checkpoint(garbage)
    with pytest.raises(CheckpointError, match="does not exist"):
        Predictor.from_checkpoint(tmp_path / "missing.pt")

    config = RunConfig.from_file(tiny_config_path)
    config.train.steps = 2
    best = train(config, archive=synthetic_archive, protocol=get_protocol("dmmgan"), out=tmp_path / "run",
                 progress=False)
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(best.read_bytes()[: best.stat().st_size // 2])
    with pytest.raises(CheckpointError, match="corrupt"):
        Predictor.from_checkpoint(truncated)

    content = load_checkpoint(best)
    content["config"]["model"]["gru_hidden"] = 32  # the weights were trained with 16
    mismatched = tmp_path / "mismatched.pt"
    save_checkpoint(mismatched, {k: v for k, v in content.items() if not k.startswith("format")})
    with pytest.raises(CheckpointError, match="do not match its config"):
        Predictor.from_checkpoint(mismatched)

    torch.save({"weights": torch.zeros(3)}, tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="not a dmmgan checkpoint"):
        Predictor.from_checkpoint(tmp_path / "foreign.pt")


def test_configs_reject_unknown_and_derived_keys(tmp_path):
    with pytest.raises(ConfigError, match="unknown key"):
        RunConfig.from_dict({"train": {"stepz": 3}})
    with pytest.raises(ConfigError, match="unknown config table"):
        RunConfig.from_dict({"optimiser": {}})
    with pytest.raises(ConfigError, match="set by the protocol"):
        RunConfig.from_dict({"model": {"num_samples": 5}})
    with pytest.raises(ConfigError, match="unknown variant"):
        RunConfig.from_dict({"train": {"variant": "gan"}})
    with pytest.raises(ConfigError, match="unknown pose_loss_horizon"):
        RunConfig.from_dict({"train": {"pose_loss_horizon": "late"}})
    for decay in (-0.1, 1.0):
        with pytest.raises(ConfigError, match=r"ema_decay must be in \[0, 1\)"):
            RunConfig.from_dict({"train": {"ema_decay": decay}})
    with pytest.raises(ConfigError, match="unknown similarity_horizon"):
        RunConfig.from_dict({"train": {"similarity_horizon": "late"}})
    with pytest.raises(ConfigError, match="similarity_scale = 'uniform'"):
        RunConfig.from_dict({"train": {"similarity_variant": "sequence"}})
    with pytest.raises(ConfigError, match="unknown multimodal_match"):
        RunConfig.from_dict({"train": {"multimodal_match": "closest"}})
    explorers = RunConfig.from_dict({"train": {"similarity_samples": 2}})
    with pytest.raises(ConfigError, match=r"similarity_samples must be 0 \(all\) or in \[3, 10\]"):
        explorers.resolved(get_protocol("dmmgan"), H36M_17)
    lonely = RunConfig.from_dict({"train": {"multimodal_match": "explorers"}})
    with pytest.raises(ConfigError, match="set similarity_samples too"):
        lonely.resolved(get_protocol("dmmgan"), H36M_17)
    for pull in ({"explorer_pull_weight": 1.0},
                 {"explorer_pull_weight": 1.0, "similarity_samples": 5, "multimodal_weight": 0.0}):
        with pytest.raises(ConfigError, match="needs multimodal_weight > 0 and similarity_samples"):
            RunConfig.from_dict({"train": pull}).resolved(get_protocol("dmmgan"), H36M_17)
    with pytest.raises(ConfigError, match="explorer_pull_weight must be >= 0"):
        RunConfig.from_dict({"train": {"explorer_pull_weight": -1.0}})
    with pytest.raises(ConfigError, match="endpoint_weight must be >= 0"):
        RunConfig.from_dict({"train": {"endpoint_weight": -0.5}})
    with pytest.raises(ConfigError, match="reach_weight must be >= 0"):
        RunConfig.from_dict({"train": {"reach_weight": -1.0}})
    with pytest.raises(ConfigError, match="reach_weight .* needs multimodal_weight > 0"):
        RunConfig.from_dict({"train": {"reach_weight": 8.0, "multimodal_weight": 0.0}}).resolved(
            get_protocol("dmmgan"), H36M_17)
    with pytest.raises(ConfigError, match="pose_prior_isolation must be >= 0"):
        RunConfig.from_dict({"train": {"pose_prior_isolation": -1.5}})
    distinct = RunConfig.from_dict({"train": {"multimodal_match": "distinct", "multimodal_futures": 10}})
    with pytest.raises(ConfigError, match="multimodal_futures must be at most 9 for N = 10"):
        distinct.resolved(get_protocol("dmmgan"), H36M_17)
    bad = tmp_path / "bad.toml"
    bad.write_text("[train\nsteps = 3")
    with pytest.raises(ConfigError, match="not valid TOML"):
        RunConfig.from_file(bad)
    config = RunConfig.from_dict({"train": {"steps": 7}, "model": {"d_model": 64}})
    saved = tmp_path / "saved.toml"
    saved.write_text(config.to_toml())
    assert RunConfig.from_file(saved) == config


def test_predictor_rejects_bad_histories(tmp_path, tiny_config_path, synthetic_archive):
    config = RunConfig.from_file(tiny_config_path)
    config.train.steps = 1
    predictor = Predictor.from_checkpoint(
        train(config, archive=synthetic_archive, protocol=get_protocol("dmmgan"), out=tmp_path / "run",
              progress=False))
    history = synthetic_archive.sequences["S9/Walking 1"][:25:5]
    with pytest.raises(ValueError, match="needs the last 5"):
        predictor(history[:3])
    with pytest.raises(ValueError, match="shape"):
        predictor(history[:, :15])
    with pytest.raises(ValueError, match="NaN"):
        predictor(np.where(np.arange(17)[None, :, None] == 3, np.nan, history))
    with pytest.raises(ValueError, match="millimetres"):
        predictor(history * 1000)
    assert predictor(history, num_samples=3).joints.shape == (3, 20, 17, 3)
    with pytest.raises(ValueError, match="num_samples"):
        predictor(history, num_samples=11)
    batch = predictor(np.stack([history, history]))
    assert batch.joints.shape == (2, 10, 20, 17, 3) and batch.hip.shape == (2, 10, 20, 3)
    np.testing.assert_allclose(batch.times, np.arange(1, 21) / 10)


def test_training_batches_are_relative_to_the_last_observed_frame(synthetic_archive):
    from dmmgan.train import build_trainer, make_batch
    from dmmgan.windows import make_windows

    protocol = get_protocol("dmmgan")
    windows = make_windows(synthetic_archive, protocol, "train")
    trainer = build_trainer(RunConfig(), protocol, synthetic_archive, windows)
    batch = make_batch(trainer, windows)
    stats = trainer.predictor.stats
    hip = torch.cat([batch["observed_hip"], batch["future_hip"]], 1) * stats["hip_std"] + stats["hip_mean"]
    torch.testing.assert_close(hip[:, protocol.observed_frames - 1], torch.zeros(len(hip), 3),
                               atol=1e-5, rtol=0)
    assert hip[:, -1].norm(dim=-1).max() > 0.1  # the future moves away from that origin


def test_a_facing_model_trains_on_windows_in_their_facing_frame(synthetic_archive):
    from dmmgan.model import ModelConfig
    from dmmgan.train import build_trainer, make_batch
    from dmmgan.windows import make_windows

    protocol = get_protocol("dmmgan")
    windows = make_windows(synthetic_archive, protocol, "train")
    config = RunConfig(model=ModelConfig(heading="facing"))
    trainer = build_trainer(config, protocol, synthetic_archive, windows)
    batch = make_batch(trainer, windows)
    stats = trainer.predictor.stats
    last = (batch["observed_pose"][:, -1] * stats["pose_std"] + stats["pose_mean"]).unflatten(-1, (-1, 3))
    across = last[:, 0] - last[:, 3]  # RHip - LHip (pose rows drop the root)
    torch.testing.assert_close(across[:, 1], torch.zeros(len(across)), atol=1e-4, rtol=0)
    assert (across[:, 0] > 0.05).all()
    # The pool's futures and last poses are in the same frame.
    pool_last = trainer.pool.last_pose.unflatten(-1, (-1, 3))
    torch.testing.assert_close(pool_last[:, 0, 1] - pool_last[:, 3, 1], torch.zeros(len(pool_last)),
                               atol=1e-4, rtol=0)


def test_mirror_augmentation_mirrors_half_of_the_windows(synthetic_archive):
    from dmmgan.model import ModelConfig
    from dmmgan.train import build_trainer, make_batch
    from dmmgan.config import TrainConfig
    from dmmgan.windows import make_windows

    protocol = get_protocol("dmmgan")
    windows = make_windows(synthetic_archive, protocol, "train")
    plain = make_batch(build_trainer(RunConfig(), protocol, synthetic_archive, windows), windows)
    mirror = RunConfig(train=TrainConfig(augment_mirror=True))
    batch = make_batch(build_trainer(mirror, protocol, synthetic_archive, windows), windows)
    assert torch.equal(batch["window"], plain["window"])  # the same windows, drawn first
    order = list(synthetic_archive.skeleton.mirror_order)
    assert order[:7] == [0, 4, 5, 6, 1, 2, 3]
    original, mirrored = plain["future_joints"], plain["future_joints"][:, :, order] * torch.tensor([-1.0, 1, 1])
    same = (batch["future_joints"] - original).flatten(1).abs().amax(1) < 1e-5
    flipped = (batch["future_joints"] - mirrored).flatten(1).abs().amax(1) < 1e-5
    assert (same ^ flipped).all()  # every window is the original or its mirror image
    assert 0.25 < flipped.float().mean() < 0.75
    torch.testing.assert_close(batch["floor"], plain["floor"])  # heights unchanged
    # In the facing frame a mirrored window faces the same way as every other one.
    facing = RunConfig(model=ModelConfig(heading="facing"), train=TrainConfig(augment_mirror=True))
    trainer = build_trainer(facing, protocol, synthetic_archive, windows)
    batch = make_batch(trainer, windows)
    stats = trainer.predictor.stats
    last = (batch["observed_pose"][:, -1] * stats["pose_std"] + stats["pose_mean"]).unflatten(-1, (-1, 3))
    assert (last[:, 0, 0] - last[:, 3, 0] > 0.05).all()  # RHip - LHip along +x


def test_noise_augmentation_jitters_the_observed_frames_only(synthetic_archive):
    from dmmgan.config import TrainConfig
    from dmmgan.train import build_trainer, make_batch
    from dmmgan.windows import make_windows

    protocol = get_protocol("dmmgan")
    windows = make_windows(synthetic_archive, protocol, "train")
    plain_trainer = build_trainer(RunConfig(), protocol, synthetic_archive, windows)
    plain = make_batch(plain_trainer, windows)
    noisy = RunConfig(train=TrainConfig(augment_noise=0.02))
    batch = make_batch(build_trainer(noisy, protocol, synthetic_archive, windows), windows)
    assert torch.equal(batch["window"], plain["window"])  # the same windows, drawn first
    stats = plain_trainer.predictor.stats
    metres = lambda b: b["observed_pose"] * stats["pose_std"] + stats["pose_mean"]  # (B, T_obs, P)
    jitter = (metres(batch) - metres(plain)).flatten()
    # Hip-relative joints carry the noise of the joint and of the hip: sqrt(2) * 0.02 m.
    assert 0.024 < jitter.std().item() < 0.033 and jitter.mean().abs() < 0.003
    # The futures are the same motion, seen from the (jittered) last observed hip.
    torch.testing.assert_close(batch["future_joints"], plain["future_joints"])
    torch.testing.assert_close(batch["future_hip"] - batch["future_hip"][:, :1],
                               plain["future_hip"] - plain["future_hip"][:, :1])
    for bad in (-0.01, float("nan")):
        with pytest.raises(ConfigError, match="augment_noise"):
            TrainConfig(augment_noise=bad)


def test_mirror_augmentation_needs_left_and_right(synthetic_archive):
    from dmmgan.config import TrainConfig
    from dmmgan.skeleton import Skeleton

    asymmetric = Skeleton(name="chain", joint_names=("a", "b", "c"), parents=(-1, 0, 1))
    config = RunConfig(train=TrainConfig(augment_mirror=True))
    with pytest.raises(ConfigError, match="no left/right pairs"):
        config.resolved(get_protocol("dmmgan"), asymmetric)


def test_speed_augmentation_adds_the_sequences_cut_at_other_speeds(tmp_path, tiny_config_path,
                                                                   synthetic_archive):
    from dmmgan.config import TrainConfig
    from dmmgan.windows import training_windows

    protocol = get_protocol("dmmgan")
    plain = make_windows(synthetic_archive, protocol, "train")
    both = training_windows(synthetic_archive, protocol, SplitConfig(), (0.8, 1.2))
    slow, fast = (make_windows(synthetic_archive, dataclasses.replace(protocol, frame_step=step), "train")
                  for step in (4, 6))
    assert len(both) == len(plain) + len(slow) + len(fast) and len(slow) > len(plain) > len(fast)
    np.testing.assert_array_equal(both.gather(np.arange(len(plain))), plain.gather())
    for index, step in ((len(plain) + 5, 4), (len(both) - 1, 6), (len(plain) + len(slow) + 3, 6)):
        key, start = both.keys[index], both.starts[index]
        source = synthetic_archive.sequences[key]
        np.testing.assert_array_equal(both.gather([index])[0],
                                      source[start:start + step * protocol.window_frames:step])
    assert both.fingerprint != plain.fingerprint
    for speed in (1.0, 1.1, 0.0):  # steps 5 (the protocol's own), 5.5 and 0
        with pytest.raises(ConfigError, match="augment_speed.*whole number"):
            RunConfig(train=TrainConfig(augment_speed=(speed,))).resolved(protocol, synthetic_archive.skeleton)
    # A run trains on them all, and resumes on the same windows.
    config = RunConfig.from_file(tiny_config_path)
    config.train.augment_speed = (0.8, 1.2)
    out = tmp_path / "run"
    train(config, archive=synthetic_archive, protocol=protocol, out=out, steps=1, progress=False)
    assert load_checkpoint(out / "last.pt")["data"]["fingerprint"] == both.fingerprint
    train(None, archive=synthetic_archive, protocol=protocol, out=out, steps=2, resume=True,
          progress=False)
    assert load_checkpoint(out / "last.pt")["state"]["step"] == 2


def test_multimodal_pool_gives_close_futures_of_other_sequences(synthetic_archive):
    from dmmgan.multimodal import MultimodalPool, sequence_ids
    from dmmgan.representation import pose_vectors
    from dmmgan.train import build_trainer
    from dmmgan.windows import make_windows

    protocol = get_protocol("dmmgan")
    windows = make_windows(synthetic_archive, protocol, "train")
    trainer = build_trainer(RunConfig(), protocol, synthetic_archive, windows)
    pool = MultimodalPool.build(windows, trainer.predictor.encode, size=2000, threshold=0.5,
                                count=4, seed=0)
    assert len(pool.last_pose) == 2000
    chosen = torch.arange(0, len(windows), len(windows) // 32)[:32]
    motion = windows.gather(chosen.numpy())
    last_pose = torch.from_numpy(pose_vectors(motion[:, protocol.observed_frames - 1]))
    futures, valid = pool.neighbours(last_pose, chosen, torch.Generator().manual_seed(0))
    assert futures.shape == (32, 4, protocol.predicted_frames, 48) and valid.shape == (32, 4)
    assert valid.any(), "the synthetic subjects share poses, so some windows have neighbours"
    # Each valid future is the future of a pool window within the threshold, of another sequence.
    own = sequence_ids(windows)[chosen.numpy()]
    for row, column in zip(*np.nonzero(valid.numpy())):
        match = (pool.future == futures[row, column]).flatten(1).all(1).nonzero()[:, 0]
        assert len(match) >= 1
        index = match[0]
        assert torch.linalg.vector_norm(pool.last_pose[index] - last_pose[row]) < 0.5
        assert pool.sequence[index].item() != own[row]


def test_dmmgan_step_uses_the_multimodal_term_and_keeps_bone_lengths(synthetic_archive):
    from dmmgan.train import build_trainer, dmmgan_step, make_batch
    from dmmgan.windows import make_windows

    protocol = get_protocol("dmmgan")
    windows = make_windows(synthetic_archive, protocol, "train")
    config = RunConfig.from_dict({"train": {"batch_size": 8, "multimodal_pool": 2000}})
    trainer = build_trainer(config, protocol, synthetic_archive, windows)
    values = dmmgan_step(trainer, make_batch(trainer, windows))
    assert {"best", "multimodal", "prior", "similarity", "bone", "adversarial"} <= set(values)
    assert all(np.isfinite(value) for value in values.values())
    assert values["bone"] < 1e-8  # lengths are correct by construction
    sequence = RunConfig.from_dict({"train": {"batch_size": 8, "multimodal_pool": 2000, "similarity_variant": "sequence",
                                              "similarity_scale": "uniform", "similarity_horizon": "linear",
                                              "pose_loss_horizon": "linear", "onset_weight": 8.0}})
    trainer = build_trainer(sequence, protocol, synthetic_archive, windows)
    assert 0 < trainer.onset_margin < 1
    values = dmmgan_step(trainer, make_batch(trainer, windows))
    assert np.isfinite(values["similarity"]) and values["similarity"] > 0 and np.isfinite(values["onset"])
    paper = RunConfig.from_dict({"train": {"batch_size": 8, "multimodal_weight": 0.0, "pose_prior_weight": 0.0,
                                           "pose_loss": "paper", "similarity_scale": "uniform"},
                                 "model": {"bone_lengths": "free"}})
    trainer = build_trainer(paper, protocol, synthetic_archive, windows)
    assert trainer.pool is None
    values = dmmgan_step(trainer, make_batch(trainer, windows))
    assert "multimodal" not in values and values["bone"] > 0


def test_similarity_samples_and_distinct_matches_in_a_step(synthetic_archive):
    from dmmgan.train import build_trainer, dmmgan_step, make_batch, multimodal_matches, similarity_excluded
    from dmmgan.windows import make_windows

    protocol = get_protocol("dmmgan")
    windows = make_windows(synthetic_archive, protocol, "train")
    config = RunConfig.from_dict({"train": {"batch_size": 8, "multimodal_pool": 2000, "similarity_samples": 4,
                                            "multimodal_match": "distinct", "multimodal_futures": 9}})
    trainer = build_trainer(config, protocol, synthetic_archive, windows)
    best = torch.tensor([0, 9, 7, 2, 6, 6, 1, 8])
    mask = similarity_excluded(trainer, best)
    assert mask[:, :6].all() and mask.sum(1).tolist() == [6, 7, 7, 6, 7, 7, 6, 7]
    assert mask[torch.arange(8), best].all()
    values = dmmgan_step(trainer, make_batch(trainer, windows))
    assert all(np.isfinite(value) for value in values.values()) and values["multimodal"] > 0
    assert "floor" not in values  # off by default
    trainer.config.train.multimodal_match = "explorers"
    distance = torch.rand(8, 3, 10)
    match = multimodal_matches(trainer, distance, torch.ones(8, 3, dtype=torch.bool), best)
    assert (match >= 6).all() and torch.equal(match, distance[..., 6:].argmin(-1) + 6)
    values = dmmgan_step(trainer, make_batch(trainer, windows))
    assert np.isfinite(values["multimodal"]) and values["multimodal"] > 0
    trainer.config.train.multimodal_match = "nearest-and-explorers"
    both = multimodal_matches(trainer, distance, torch.ones(8, 3, dtype=torch.bool), best)
    assert both.shape == (8, 6) and torch.equal(both[:, 3:], match)
    assert torch.equal(both[:, :3], distance.argmin(-1))
    values = dmmgan_step(trainer, make_batch(trainer, windows))
    assert np.isfinite(values["multimodal"]) and values["multimodal"] > 0
    trainer.config.train.explorer_pull_weight = 1.0
    values = dmmgan_step(trainer, make_batch(trainer, windows))
    assert np.isfinite(values["explorer_pull"]) and values["explorer_pull"] > 0
    trainer.config.train.similarity_excludes_best = False
    assert similarity_excluded(trainer, best).sum().item() == 8 * 6
    trainer.config.train.similarity_samples = 0
    assert similarity_excluded(trainer, best) is None


def test_floor_prior_in_a_step(synthetic_archive):
    from dmmgan.metrics import floor_height
    from dmmgan.train import build_trainer, dmmgan_step, floor_margin, make_batch
    from dmmgan.windows import make_windows

    protocol = get_protocol("dmmgan")
    windows = make_windows(synthetic_archive, protocol, "train")
    t_obs = protocol.observed_frames
    # The synthetic bodies keep their feet on the floor exactly: the margin is the 2 cm minimum.
    assert floor_margin(windows, seed=0) == pytest.approx(0.02)
    config = RunConfig.from_dict({"train": {"batch_size": 8, "multimodal_pool": 2000, "floor_weight": 8.0}})
    trainer = build_trainer(config, protocol, synthetic_archive, windows)
    batch = make_batch(trainer, windows)
    motion = windows.gather(batch["window"].numpy())
    np.testing.assert_allclose(batch["floor"].numpy(),
                               floor_height(motion[:, :t_obs]) - motion[:, t_obs - 1, 0, 2], atol=1e-6)
    assert batch["floor"].shape == (8,) and (batch["floor"] < -0.2).all()  # the floor is below the hip
    values = dmmgan_step(trainer, batch)
    assert np.isfinite(values["floor"]) and values["floor"] >= 0


def test_endpoint_term_trains_the_sample_nearest_at_the_last_frame(synthetic_archive):
    from dmmgan import losses
    from dmmgan.train import build_trainer, dmmgan_step, make_batch
    from dmmgan.windows import make_windows

    protocol = get_protocol("dmmgan")
    windows = make_windows(synthetic_archive, protocol, "train")
    config = RunConfig.from_dict({"train": {"batch_size": 8, "multimodal_pool": 2000, "endpoint_weight": 1.0}})
    trainer = build_trainer(config, protocol, synthetic_archive, windows)
    values = dmmgan_step(trainer, make_batch(trainer, windows))
    assert np.isfinite(values["endpoint"]) and values["endpoint"] > 0
    off = build_trainer(RunConfig.from_dict({"train": {"batch_size": 8, "multimodal_pool": 2000}}),
                        protocol, synthetic_archive, windows)
    assert "endpoint" not in dmmgan_step(off, make_batch(off, windows))
    # The FDE's choice and the ADE's differ where a sample ends nearest but strays on the way.
    truth = torch.zeros(2, 3, 2)  # (B, T=3, D=2)
    samples = torch.tensor([[0.1, 0.1, 0.1], [0.0, 2.0, 0.0], [0.3, 0.3, 0.05]])[None, :, :, None]
    samples = torch.cat([samples, -samples.flip(1)]).expand(-1, -1, -1, 2)  # (2, N=3, 3, 2)
    assert losses.metric_distance(samples, truth[:, None]).argmin(1).tolist() == [0, 2]
    assert losses.final_sample_index(samples, truth).tolist() == [1, 1]


def test_hip_final_term_adds_the_fde_samples_hip_and_leaves_the_other_terms(synthetic_archive):
    from dmmgan.train import build_trainer, dmmgan_step, make_batch
    from dmmgan.windows import make_windows

    protocol = get_protocol("dmmgan")
    windows = make_windows(synthetic_archive, protocol, "train")
    runs = {}
    for weight in (0.0, 1e-9):
        # Without dropout, whose masks would take other draws for the extra roll-out.
        config = RunConfig.from_dict({"model": {"dropout": 0.0},
                                      "train": {"batch_size": 8, "multimodal_pool": 2000,
                                                "critic_samples": 2, "floor_weight": 1.0,
                                                "hip_final_weight": weight}})
        trainer = build_trainer(config, protocol, synthetic_archive, windows)
        runs[weight] = dmmgan_step(trainer, make_batch(trainer, windows))
    assert "hip_final" not in runs[0.0]
    assert np.isfinite(runs[1e-9]["hip_final"]) and runs[1e-9]["hip_final"] > 0
    # The extra roll-out leaves the critic's samples, the floor's and Gamma's hip as they were.
    for name in ("critic", "penalty", "adversarial", "floor", "hip", "best"):
        assert runs[1e-9][name] == pytest.approx(runs[0.0][name], rel=1e-4, abs=1e-6), name
    with pytest.raises(ConfigError, match="hip_final_weight must be >= 0"):
        RunConfig.from_dict({"train": {"hip_final_weight": -1.0}})


def test_hip_loss_in_metres_weighs_each_coordinate_by_its_variance(synthetic_archive):
    from dmmgan.train import build_trainer, data_weights, dmmgan_step, make_batch
    from dmmgan.windows import make_windows

    std = torch.tensor([0.2, 0.3, 0.05])
    assert data_weights(std, "paper", "uniform", 4) is None
    metric = data_weights(std, "metric", "uniform", 4)  # (3,)
    torch.testing.assert_close(metric, std.pow(2) / std.pow(2).mean())
    assert metric.mean().item() == pytest.approx(1.0)
    linear = data_weights(std, "metric", "linear", 4)  # (4, 3): frame k of 4 weighs 2k / 5
    torch.testing.assert_close(linear, torch.tensor([0.4, 0.8, 1.2, 1.6])[:, None] * metric)
    # In a step: the same draws, the hip term changes and the pose terms do not.
    protocol = get_protocol("dmmgan")
    windows = make_windows(synthetic_archive, protocol, "train")
    runs = {}
    for loss in ("paper", "metric"):
        config = RunConfig.from_dict({"model": {"dropout": 0.0},
                                      "train": {"batch_size": 8, "multimodal_pool": 2000,
                                                "hip_loss": loss}})
        trainer = build_trainer(config, protocol, synthetic_archive, windows)
        runs[loss] = dmmgan_step(trainer, make_batch(trainer, windows))
    assert runs["metric"]["hip"] != pytest.approx(runs["paper"]["hip"], rel=1e-3)
    for name in ("best", "teacher", "critic"):
        assert runs["metric"][name] == pytest.approx(runs["paper"][name], rel=1e-5), name
    with pytest.raises(ConfigError, match="unknown hip_loss "):
        RunConfig.from_dict({"train": {"hip_loss": "metres"}})
    with pytest.raises(ConfigError, match="unknown hip_loss_horizon"):
        RunConfig.from_dict({"train": {"hip_loss_horizon": "late"}})


def test_the_hip_stage_trains_the_hip_module_alone_after_the_budget(tmp_path, tiny_config_path,
                                                                    synthetic_archive):
    from dmmgan.train import TrainState, Trainer, training_stage

    config = RunConfig.from_file(tiny_config_path)
    config.train.ema_decay, config.train.hip_minutes, config.train.floor_weight = 0.9, 0.01, 1.0
    out = tmp_path / "run"
    train(config, archive=synthetic_archive, protocol=get_protocol("dmmgan"), out=out, steps=2,
          progress=False)
    logged = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    main_rows = [row for row in logged if "critic" in row]
    hip_rows = [row for row in logged if "critic" not in row and "hip" in row]
    assert [row["step"] for row in main_rows] == [1, 2]
    # 0.6 s of hip-only steps after step 2: their losses are the hip terms and the floor's.
    assert hip_rows and all(row["step"] > 2 for row in hip_rows)
    assert set(hip_rows[0]) == {"step", "elapsed", "loss", "hip", "floor"}
    last = load_checkpoint(out / "last.pt")
    state = last["state"]
    assert state["step"] == hip_rows[-1]["step"]
    assert state["hip_from"] == pytest.approx(main_rows[-1]["elapsed"], abs=0.01)
    assert state["elapsed"] >= state["hip_from"] + 0.6
    # main.pt is step 2's model, the one the stage began from: its hip module is not the stage's.
    before = load_checkpoint(out / "main.pt")
    assert before["state"]["step"] == 2 and before["state"]["hip_from"] == state["hip_from"]
    assert any(not torch.equal(before["model"][name], value) for name, value in last["model"].items()
               if name.startswith("hip_module."))
    for name, value in last["model"].items():
        if name.startswith("pose_module."):
            torch.testing.assert_close(before["model"][name], value, msg=name)
    # The poses of step 2's average are the trained poses now, and the critic did not move.
    from dmmgan.train import restore_trainer
    trainer = restore_trainer(out / "last.pt", synthetic_archive)
    for (name, trained), averaged in zip(trainer.model.pose_module.state_dict().items(),
                                         trainer.average.module.pose_module.state_dict().values()):
        torch.testing.assert_close(trained, averaged, msg=name)
    assert training_stage(trainer) is None
    # Resumed with a longer stage, the finished run goes on with it, from where it stopped.
    train(None, archive=synthetic_archive, protocol=get_protocol("dmmgan"), out=out, resume=True,
          hip_minutes=0.02, progress=False)
    resumed = load_checkpoint(out / "last.pt")["state"]
    assert resumed["hip_from"] == state["hip_from"] and resumed["step"] > state["step"]
    assert resumed["elapsed"] >= state["hip_from"] + 1.2
    # The stages by the clock and the step count.
    trainer.state = TrainState(step=1, elapsed=0.0)
    assert training_stage(trainer) == "main"
    trainer.state = TrainState(step=2, elapsed=5.0)
    assert training_stage(trainer) == "hip"  # it begins now
    trainer.state = TrainState(step=9, elapsed=4.5, hip_from=4.0)
    assert training_stage(trainer) == "hip"
    trainer.state = TrainState(step=9, elapsed=4.7, hip_from=4.0)
    assert training_stage(trainer) is None  # 0.6 s of the stage are spent
    trainer.config.train.hip_minutes = 0.0
    trainer.state = TrainState(step=2, elapsed=5.0)
    assert training_stage(trainer) is None
    with pytest.raises(ConfigError, match="hip_minutes trains DMMGAN's hip module"):
        RunConfig.from_dict({"train": {"method": "dlow", "hip_minutes": 1.0}})
    with pytest.raises(ConfigError, match="hip_learning_rate must be > 0"):
        RunConfig.from_dict({"train": {"hip_learning_rate": 0.0}})


def test_the_cli_resumes_a_finished_run_with_a_hip_stage_and_refuses_a_negative_one(tmp_path, tiny_config_path,
                                                                                   capsys):
    from dmmgan.cli import main

    out = tmp_path / "run"
    base = ["train", "--data", "synthetic", "--out", str(out)]
    main([*base, "--config", str(tiny_config_path), "--steps", "2"])
    before = load_checkpoint(out / "last.pt")["state"]
    assert before["step"] == 2 and before["hip_from"] is None
    with pytest.raises(SystemExit) as refused:
        main([*base, "--resume", "--hip-minutes", "-1"])
    assert refused.value.code != 0 and "hip_minutes must be >= 0" in capsys.readouterr().err
    main([*base, "--resume", "--hip-minutes", "0.005"])  # 0.3 s of the hip stage
    after = load_checkpoint(out / "last.pt")["state"]
    assert after["step"] > 2 and after["hip_from"] is not None
    # The stage began on resume: main.pt is step 2's model. A new run over the folder removes it.
    assert load_checkpoint(out / "main.pt")["state"]["step"] == 2
    main([*base, "--config", str(tiny_config_path), "--steps", "1", "--overwrite"])
    assert not (out / "main.pt").exists()


def test_a_hip_step_moves_the_hip_module_only(synthetic_archive):
    from dmmgan.train import build_trainer, hip_step, make_batch

    protocol = get_protocol("dmmgan")
    windows = make_windows(synthetic_archive, protocol, "train")
    config = RunConfig.from_dict({"train": {"batch_size": 8, "multimodal_pool": 2000,
                                            "hip_final_weight": 1.0}})
    trainer = build_trainer(config, protocol, synthetic_archive, windows)
    before = {name: value.clone() for name, value in trainer.model.state_dict().items()}
    critic = {name: value.clone() for name, value in trainer.critic.state_dict().items()}
    values = hip_step(trainer, make_batch(trainer, windows))
    assert set(values) == {"loss", "hip", "hip_final"} and values["hip"] > 0
    moved = {name.split(".")[0] for name, value in trainer.model.state_dict().items()
             if not torch.equal(value, before[name])}
    assert moved == {"hip_module"}
    assert all(torch.equal(value, critic[name]) for name, value in trainer.critic.state_dict().items())
    assert trainer.optimizers["generator"].param_groups[0]["lr"] == config.train.hip_learning_rate


def test_reach_prior_in_a_step_spares_most_true_futures(synthetic_archive):
    from dmmgan.losses import reach_distances
    from dmmgan.representation import pose_vectors
    from dmmgan.train import build_trainer, dmmgan_step, make_batch
    from dmmgan.windows import make_windows

    protocol = get_protocol("dmmgan")
    windows = make_windows(synthetic_archive, protocol, "train")
    config = RunConfig.from_dict({"train": {"batch_size": 8, "multimodal_pool": 2000, "reach_weight": 8.0}})
    trainer = build_trainer(config, protocol, synthetic_archive, windows)
    assert 0 < trainer.reach_margin < 2
    values = dmmgan_step(trainer, make_batch(trainer, windows))
    assert np.isfinite(values["reach"]) and values["reach"] >= 0
    # The margin is the true futures' 95th percentile: other windows' true futures, against
    # pseudo futures drawn as a step draws them, are beyond it about 5% of the time.
    chosen = torch.from_numpy(np.random.default_rng(1).choice(len(windows), 400, replace=False))
    motion = torch.from_numpy(windows.gather(chosen.numpy()))
    motion = trainer.predictor.to_model_frame(motion, protocol.observed_frames - 1)[0]
    poses = torch.from_numpy(pose_vectors(motion.numpy()))  # (400, T, P) metres
    futures, valid = trainer.pool.neighbours(poses[:, protocol.observed_frames - 1], chosen,
                                             torch.Generator().manual_seed(1))
    stats = {k: torch.from_numpy(v) for k, v in trainer.normalizer.to_arrays().items()}
    distance = reach_distances(poses[:, None, protocol.observed_frames:],
                               futures * stats["pose_std"] + stats["pose_mean"], valid)[:, 0]
    has = valid.any(dim=1)
    assert has.sum() > 100
    assert 0.005 < (distance[has] > trainer.reach_margin).float().mean() < 0.15
    trainer.config.train.reach_weight = 0.0
    assert "reach" in dmmgan_step(trainer, make_batch(trainer, windows))  # the margin is built once
    off = build_trainer(RunConfig.from_dict({"train": {"batch_size": 8, "multimodal_pool": 2000}}),
                        protocol, synthetic_archive, windows)
    assert off.reach_margin is None and "reach" not in dmmgan_step(off, make_batch(off, windows))


def test_pose_prior_costs_nothing_for_real_poses_and_pulls_broken_ones(synthetic_archive):
    from dmmgan.metrics import canonical_poses
    from dmmgan.pose_prior import PosePrior, canonical_pose_tensor
    from dmmgan.windows import make_windows

    windows = make_windows(synthetic_archive, get_protocol("dmmgan"), "train")
    prior = PosePrior.build(windows, size=3000)
    assert prior.bank.shape == (3000, 48) and prior.margin > 0
    joints = windows.gather(np.arange(0, len(windows), 997))[:, -1]  # (M, J, 3) real poses
    np.testing.assert_allclose(
        canonical_pose_tensor(torch.from_numpy(joints[:, 1:] - joints[:, :1]), left_hip=3, right_hip=0),
        canonical_poses(joints, left_hip=4, right_hip=1), atol=1e-5)
    real = torch.from_numpy((joints[:, 1:] - joints[:, :1]).reshape(len(joints), -1))
    assert prior.loss(real).item() < 0.01 * prior.margin ** 2
    broken = (real + 0.3 * torch.randn(real.shape, generator=torch.Generator().manual_seed(0))).requires_grad_(True)
    loss = prior.loss(broken)
    assert loss.item() > 0.01
    loss.backward()
    with torch.no_grad():  # a small step down the gradient makes the bodies more plausible
        assert prior.loss(broken - 0.5 * broken.grad / broken.grad.norm() * len(broken) ** 0.5 * 0.1) < loss


def test_isolated_rows_are_the_bank_poses_with_no_neighbour_within_the_radius() -> None:
    from dmmgan.pose_prior import isolated_rows, nearest_other_distances

    cluster = 1.0 + 0.01 * np.random.default_rng(0).standard_normal((50, 48))
    lone = np.full((1, 48), 2.0)  # 0.99 * sqrt(48) = 6.9 from the cluster
    bank = np.concatenate([cluster[:20], lone, cluster[20:]])
    assert isolated_rows(bank, 1.0).tolist() == [False] * 20 + [True] + [False] * 30
    pairs = np.linalg.norm(bank[:, None] - bank[None], axis=-1) + np.diag(np.full(len(bank), np.inf))
    np.testing.assert_allclose(nearest_other_distances(bank, chunk=16), pairs.min(1), rtol=1e-4)
    assert not isolated_rows(bank, 10.0).any() and isolated_rows(bank, 1e-6).all()


def test_the_prior_drops_lone_bank_poses_only_with_isolation(synthetic_archive):
    from dmmgan.pose_prior import PosePrior, isolated_rows
    from dmmgan.windows import make_windows

    windows = make_windows(synthetic_archive, get_protocol("dmmgan"), "train")
    whole = PosePrior.build(windows, size=2000)
    kept = PosePrior.build(windows, size=2000, isolation=1.5)
    assert kept.margin == whole.margin
    lone = isolated_rows(whole.bank.numpy(), 1.5 * whole.margin)
    torch.testing.assert_close(kept.bank, whole.bank[torch.from_numpy(~lone)])
    # Why: a far-off pose in the bank is free for a sample that sits on it.
    far = whole.bank[:1] + 3.0
    planted = PosePrior(bank=torch.cat([whole.bank, far]), margin=whole.margin,
                        left_hip=whole.left_hip, right_hip=whole.right_hip)
    assert isolated_rows(planted.bank.numpy(), 1.5 * planted.margin)[-1]
    assert planted.loss(far).item() == 0.0 and whole.loss(far).item() > 1.0


def test_nearest_rows_finds_the_same_rows_as_cdist() -> None:
    from dmmgan.pose_prior import nearest_rows

    generator = torch.Generator().manual_seed(0)
    bank = 0.3 * torch.randn(1000, 48, generator=generator) + 1.0  # off the origin, as poses are
    queries = 0.3 * torch.randn(300, 48, generator=generator) + 1.0
    found = nearest_rows(queries, bank, chunk=64)
    assert found.tolist() == torch.cdist(queries, bank).argmin(dim=1).tolist()
    assert nearest_rows(queries[:0], bank).shape == (0,)


def test_a_new_run_refuses_a_folder_with_an_earlier_run(tmp_path, tiny_config_path, synthetic_archive):
    out = tmp_path / "run"
    out.mkdir()
    (out / "best.pt").write_bytes(b"a trained model")
    (out / "metrics.jsonl").write_text('{"step": 1}\n')
    config, protocol = RunConfig.from_file(tiny_config_path), get_protocol("dmmgan")
    with pytest.raises(FileExistsError, match="--overwrite"):
        train(config, archive=synthetic_archive, protocol=protocol, out=out, progress=False)
    assert (out / "best.pt").read_bytes() == b"a trained model"
    assert (out / "metrics.jsonl").read_text() == '{"step": 1}\n'
    best = train(config, archive=synthetic_archive, protocol=protocol, out=out, progress=False,
                 overwrite=True)
    assert load_checkpoint(best)["state"]["step"] == 2


def test_an_unwritable_run_folder_fails_before_the_first_step(tmp_path, tiny_config_path, synthetic_archive):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(PermissionError, match="cannot write the run folder"):
        train(RunConfig.from_file(tiny_config_path), archive=synthetic_archive,
              protocol=get_protocol("dmmgan"), out=blocker / "run", progress=False)


def test_training_stops_at_the_first_non_finite_loss(tmp_path, tiny_config_path, synthetic_archive,
                                                     monkeypatch):
    from dmmgan import train as training

    real_step = training.STEPS["dmmgan"]

    def diverging(trainer, batch):
        values = real_step(trainer, batch)
        return {**values, "loss": float("nan")} if trainer.state.step >= 2 else values

    monkeypatch.setitem(training.STEPS, "dmmgan", diverging)
    out = tmp_path / "run"
    with pytest.raises(FloatingPointError, match="diverged at step 3"):
        train(RunConfig.from_file(tiny_config_path), archive=synthetic_archive,
              protocol=get_protocol("dmmgan"), out=out, steps=6, progress=False)
    saved = load_checkpoint(out / "last.pt")
    assert saved["state"]["step"] == 2  # checkpoint_every = 2: the good state, not overwritten
    assert all(torch.isfinite(value).all() for value in saved["model"].values())


def test_the_moving_average_of_the_weights_predicts_and_resumes(tmp_path, tiny_config_path,
                                                                synthetic_archive):
    def run(out: Path, steps: int, resume: bool = False, decay: float = 0.75) -> dict:
        config = None
        if not resume:
            config = RunConfig.from_file(tiny_config_path)
            config.train.ema_decay = decay
        train(config, archive=synthetic_archive, protocol=get_protocol("dmmgan"), out=out,
              steps=steps, resume=resume, progress=False)
        return load_checkpoint(out / "last.pt")

    whole, plain = run(tmp_path / "whole", 2), run(tmp_path / "plain", 2, decay=0.0)
    assert "trained_model" not in plain  # without the average, the checkpoints are as before
    first = run(tmp_path / "split", 1)
    resumed = run(tmp_path / "split", 2, resume=True)
    assert first["average_count"] == 1 and whole["average_count"] == resumed["average_count"] == 2
    for name, trained in whole["trained_model"].items():
        # The average starts as the first step's weights, then w_avg <- 0.75 w_avg + 0.25 w.
        assert torch.equal(first["model"][name], first["trained_model"][name]), name
        torch.testing.assert_close(whole["model"][name],
                                   0.75 * first["trained_model"][name] + 0.25 * trained, msg=name)
        assert torch.equal(trained, plain["model"][name]), name  # the average does not train
        torch.testing.assert_close(resumed["trained_model"][name], trained, msg=name)
        torch.testing.assert_close(resumed["model"][name], whole["model"][name], msg=name)
    assert any(not torch.equal(whole["model"][name], trained)
               for name, trained in whole["trained_model"].items())
    # best.pt and the predictor hold the average; a run that lost its trained weights cannot resume.
    best = load_checkpoint(tmp_path / "whole" / "best.pt")
    assert "trained_model" not in best
    predictor = Predictor.from_checkpoint(tmp_path / "whole" / "best.pt")
    for name, value in predictor.model.state_dict().items():
        assert torch.equal(value, best["model"][name]), name
    del whole["trained_model"]
    save_checkpoint(tmp_path / "lost" / "last.pt", whole)
    with pytest.raises(CheckpointError, match="holds no trained weights"):
        train(None, archive=synthetic_archive, protocol=get_protocol("dmmgan"), out=tmp_path / "lost",
              steps=3, resume=True, progress=False)


def test_model_choice_passes_over_steps_with_an_implausible_sample() -> None:
    report = {"implausible_per_sample@2s": [0.0, 0.02, 0.2]}
    assert worst_implausible(report) == 0.2
    assert may_be_best(report, 0.0)  # off: every step may be chosen
    assert may_be_best(report, 0.25) and may_be_best(report, 0.2)
    assert not may_be_best(report, 0.05)  # one sample folds in 20% of the windows
    with pytest.raises(ValueError, match="implausible_per_sample@2s"):
        may_be_best({"metrics": {}}, 0.05)


@pytest.mark.parametrize("bound", [1.0, 1e-6])
def test_best_pt_is_the_best_step_whose_samples_are_all_plausible(tmp_path, tiny_config_path,
                                                                   synthetic_archive, bound):
    config = RunConfig.from_file(tiny_config_path)
    config.train.validate_every, config.train.select_implausible = 1, bound
    out = tmp_path / "run"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        train(config, archive=synthetic_archive, protocol=get_protocol("dmmgan"), out=out,
              steps=3, progress=False)
    logged = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    checks = [row for row in logged if "val/ade" in row]
    assert [row["step"] for row in checks] == [1, 2, 3]
    for row in checks:
        assert 0 <= row["val/implausible@2s"] <= row["val/implausible_worst@2s"] <= 1
    allowed = [row for row in checks if row["val/implausible_worst@2s"] <= bound]
    best_step = load_checkpoint(out / "best.pt")["state"]["step"]
    if allowed:
        score = lambda row: sum(row[f"val/{k}"] for k in ("ade", "fde", "ade_hip", "fde_hip"))
        assert best_step == min(allowed, key=score)["step"]
    else:  # no step qualified: the last one, and a warning that says so
        assert best_step == 3
        assert any("select_implausible" in str(w.message) for w in caught)
    if bound == 1.0:
        assert len(allowed) == 3
    else:  # an untrained model's samples are not all plausible in every window
        assert not allowed


def test_a_run_with_no_validation_trains_on_every_frame_and_keeps_its_last_step(
        tmp_path, tiny_config_path, synthetic_archive):
    assert SplitConfig().validates and SplitConfig(val_fraction=0.0, val_subjects=("S8",)).validates
    config = RunConfig.from_file(tiny_config_path)
    config.split = SplitConfig(val_fraction=0.0)
    assert not config.split.validates
    config.train.validate_every = 1
    out = tmp_path / "run"
    train(config, archive=synthetic_archive, protocol=get_protocol("dmmgan"), out=out, steps=3,
          progress=False)
    logged = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert logged and not any("val/ade" in row for row in logged)
    best, last = load_checkpoint(out / "best.pt"), load_checkpoint(out / "last.pt")
    assert best["state"]["step"] == last["state"]["step"] == 3
    every_frame = make_windows(synthetic_archive, get_protocol("dmmgan"), "train", config.split)
    assert len(every_frame) > len(make_windows(synthetic_archive, get_protocol("dmmgan"), "train"))
    assert best["data"]["fingerprint"] == every_frame.fingerprint  # the tails trained too
    for name, value in last["model"].items():
        assert torch.equal(best["model"][name], value), name
    # Resumed with a hip stage, best.pt becomes the stage's last step.
    train(None, archive=synthetic_archive, protocol=get_protocol("dmmgan"), out=out, resume=True,
          hip_minutes=0.01, progress=False)
    best, last = load_checkpoint(out / "best.pt"), load_checkpoint(out / "last.pt")
    assert best["state"]["step"] == last["state"]["step"] > 3
    staged = best["state"]["step"]
    config.train.select_implausible = 0.05  # chooses on validation, which there is none of
    with pytest.raises(ValueError, match="holds none out"):
        train(config, archive=synthetic_archive, protocol=get_protocol("dmmgan"), out=out,
              steps=1, progress=False, overwrite=True)
    assert load_checkpoint(out / "best.pt")["state"]["step"] == staged  # refused before --overwrite deleted


def test_model_choice_by_realism_needs_a_protocol_that_reaches_2_s(tmp_path, tiny_config_path,
                                                                  synthetic_archive):
    config = RunConfig.from_file(tiny_config_path)
    config.train.select_implausible = 0.05
    short = dataclasses.replace(get_protocol("dmmgan"), predicted_frames=10)  # 1 s
    with pytest.raises(ValueError, match="predicts 2 s"):
        train(config, archive=synthetic_archive, protocol=short, out=tmp_path / "run",
              steps=1, progress=False)


def test_a_checkpoint_with_damaged_bytes_is_refused(tmp_path, tiny_checkpoint):
    content = load_checkpoint(tiny_checkpoint)
    weight = next(value for value in content["model"].values() if value.numel() >= 16)
    data = bytearray(tiny_checkpoint.read_bytes())
    where = data.find(weight.numpy().tobytes()[:64])
    assert where > 0, "torch stores tensors uncompressed"
    data[where:where + 64] = bytes(reversed(data[where:where + 64]))
    damaged = tmp_path / "damaged.pt"
    damaged.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="checksum"):
        load_checkpoint(damaged)
    with pytest.raises(CheckpointError, match="checksum"):
        Predictor.from_checkpoint(damaged)


@pytest.mark.parametrize("offset", [[5e5, 5.4e6, 0.0], [1e7, -1e7, 10.0]])
def test_far_world_coordinates_keep_millimetre_precision(tiny_predictor, synthetic_archive, offset):
    history = synthetic_archive.sequences["S9/Walking 1"][:25:5].astype(np.float64)
    near = tiny_predictor(history)
    far = tiny_predictor(history + np.array(offset))
    assert np.abs(far.pose - near.pose).max() < 1e-3
    assert np.abs(far.joints - np.array(offset) - near.joints).max() < 1e-3


@pytest.mark.parametrize(("table", "key", "value", "expected"), [
    ("train", "augment_rotation", "no", "train.augment_rotation must be a bool"),
    ("split", "train_subjects", "S11", "split.train_subjects must be a list of str"),
    ("train", "steps", "20", "train.steps must be an int"),
    ("train", "learning_rate", "fast", "train.learning_rate must be a float"),
    ("train", "batch_size", 8.5, "train.batch_size must be an int"),
    ("train", "steps", True, "train.steps must be an int"),
    ("model", "d_model", 12.0, "model.d_model must be an int"),
])
def test_config_values_are_type_checked(table, key, value, expected):
    with pytest.raises(ConfigError, match=expected.replace(".", r"\.")):
        RunConfig.from_dict({table: {key: value}})


def test_config_takes_an_int_for_a_float_and_a_list_for_a_tuple():
    config = RunConfig.from_dict({"train": {"learning_rate": 1}, "split": {"train_subjects": ["S1", "S5"]}})
    assert config.train.learning_rate == 1.0 and isinstance(config.train.learning_rate, float)
    assert config.split.train_subjects == ("S1", "S5")


def test_resume_refuses_other_training_data(tmp_path, tiny_config_path, synthetic_archive):
    import dataclasses

    out = tmp_path / "run"
    protocol = get_protocol("dmmgan")
    train(RunConfig.from_file(tiny_config_path), archive=synthetic_archive, protocol=protocol,
          out=out, progress=False)
    moved = {key: value + np.float32(0.01) if key.startswith("S1/") else value
             for key, value in synthetic_archive.sequences.items()}
    other = dataclasses.replace(synthetic_archive, sequences=moved, source="other.npz")
    with pytest.raises(CheckpointError, match="trained on 'synthetic'.*--data it started with"):
        train(None, archive=other, protocol=protocol, out=out, resume=True, steps=4, progress=False)
    # The same data resumes.
    train(None, archive=synthetic_archive, protocol=protocol, out=out, resume=True, steps=4,
          progress=False)
    assert load_checkpoint(out / "last.pt")["state"]["step"] == 4


def test_predictor_resamples_a_history_at_another_rate(tiny_predictor, synthetic_archive):
    walk = synthetic_archive.sequences["S9/Walking 1"]  # 50 Hz
    at_model_rate = tiny_predictor(walk[:25:5])  # 10 FPS, frames 0, 5, ..., 20
    at_50hz = tiny_predictor(walk[:21], fps=50)  # the same 0.4 s at 50 Hz
    np.testing.assert_allclose(at_50hz.joints, at_model_rate.joints, atol=1e-5)
    with pytest.raises(ValueError, match="needs 0.4 s"):
        tiny_predictor(walk[:15], fps=50)
    with pytest.raises(ValueError, match="fps="):
        tiny_predictor(walk[:3:5])
    with pytest.raises(ValueError, match="fps must be"):
        tiny_predictor(walk[:21], fps=0)


def test_torch_in_gives_torch_out(tiny_predictor, synthetic_archive):
    history = synthetic_archive.sequences["S9/Walking 1"][:25:5]
    from_numpy = tiny_predictor(history)
    from_torch = tiny_predictor(torch.from_numpy(history.astype(np.float64)))
    assert isinstance(from_torch.joints, torch.Tensor) and from_torch.joints.dtype == torch.float64
    assert from_torch.joints.device == torch.device("cpu") and isinstance(from_numpy.joints, np.ndarray)
    np.testing.assert_allclose(from_torch.joints.numpy(), from_numpy.joints, atol=1e-5)
    assert isinstance(from_torch.hip, torch.Tensor) and isinstance(from_torch.pose, torch.Tensor)


def test_penalty_samples_take_the_penalty_at_fewer_samples(synthetic_archive):
    from dmmgan.train import build_trainer, dmmgan_step, make_batch
    from dmmgan.windows import make_windows

    with pytest.raises(ConfigError, match="penalty_samples"):
        RunConfig.from_dict({"train": {"critic_samples": 3, "penalty_samples": 4}})
    protocol = get_protocol("dmmgan")
    windows = make_windows(synthetic_archive, protocol, "train")

    def step(penalty_samples: int) -> dict[str, float]:
        torch.manual_seed(0)
        config = RunConfig.from_dict({"train": {"batch_size": 8, "critic_samples": 3,
                                                "penalty_samples": penalty_samples}})
        trainer = build_trainer(config, protocol, synthetic_archive, windows)
        return dmmgan_step(trainer, make_batch(trainer, windows))

    every, all_three, first = step(0), step(3), step(1)
    assert every == all_three  # 0 means all of critic_samples
    # The same batch, samples and critic: the critic's scores agree, its penalty does not.
    assert first["critic"] == pytest.approx(every["critic"], abs=1e-6)
    assert np.isfinite(first["penalty"]) and first["penalty"] != every["penalty"]


def test_critic_from_the_explorers(synthetic_archive):
    from dmmgan.train import build_trainer, critic_choices, dmmgan_step, make_batch
    from dmmgan.windows import make_windows

    with pytest.raises(ConfigError, match="critic_from"):
        RunConfig.from_dict({"train": {"critic_from": "likely"}})
    protocol = get_protocol("dmmgan")
    windows = make_windows(synthetic_archive, protocol, "train")
    with pytest.raises(ConfigError, match="similarity_samples"):
        RunConfig.from_dict({"train": {"critic_from": "explorers"}}).resolved(protocol, synthetic_archive.skeleton)
    config = RunConfig.from_dict({"train": {"batch_size": 64, "critic_samples": 3, "penalty_samples": 1,
                                            "similarity_samples": 4, "critic_from": "explorers"}})
    trainer = build_trainer(config, protocol, synthetic_archive, windows)
    chosen = torch.cat([critic_choices(trainer) for _ in range(5)])
    assert chosen.shape == (5 * 64, 3)
    assert set(chosen.unique().tolist()) == {6, 7, 8, 9}  # the last 4 of N = 10, each drawn
    trainer.config.train.critic_from = "all"
    assert set(torch.cat([critic_choices(trainer) for _ in range(5)]).unique().tolist()) == set(range(10))
    trainer.config.train.critic_from = "explorers"
    values = dmmgan_step(trainer, make_batch(trainer, windows))
    assert np.isfinite(values["critic"]) and np.isfinite(values["penalty"])


SHIPPED_CONFIGS = sorted((Path(__file__).parents[1] / "benchmarks" / "configs").glob("*.toml"))


@pytest.mark.parametrize("path", SHIPPED_CONFIGS, ids=[path.stem for path in SHIPPED_CONFIGS])
def test_every_shipped_config_loads_and_resolves(path):
    # The protocol each is trained under (benchmarks/h36m_results.sh), read from its name.
    protocol, skeleton = "dmmgan", H36M_17
    if "humaneva" in path.stem:
        protocol, skeleton = "humaneva", HUMANEVA_15
    elif "dlow-protocol" in path.stem:
        protocol = "dlow"
    elif "dlow10" in path.stem:
        protocol = "dlow-10fps"
    protocol = get_protocol(protocol)
    config = RunConfig.load(path).resolved(protocol, skeleton)
    # A deterministic method (STPOTR) keeps its one sample; the others take the protocol's N.
    samples = getattr(config.model, "num_samples", 1)
    assert config.train.steps > 0 and samples in (1, protocol.num_samples)
    assert (samples == 1) == (config.train.method == "stpotr")


def test_freed_memory_is_kept_where_the_c_library_is_glibc() -> None:
    import platform

    from dmmgan.allocator import keep_freed_memory

    if platform.libc_ver()[0] != "glibc":
        pytest.skip("mallopt's thresholds are glibc's; elsewhere keep_freed_memory does nothing")
    assert keep_freed_memory() is True
