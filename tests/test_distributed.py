"""Data-parallel training: two CPU processes (gloo) match one process with the same global
batch, resume, and refuse another number of processes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from dmmgan.checkpoint import CheckpointError, load_checkpoint
from dmmgan.config import RunConfig
from dmmgan.distributed import Processes
from dmmgan.protocols import get_protocol
from dmmgan.train import train

pytestmark = pytest.mark.usefixtures("single_thread")

# No dropout (its masks depend on each process's share of the batch) and small banks (fast);
# tracker noise, whose draws each process takes from the whole batch's (train.batch_draw).
CONFIG = """
[model]
d_model = 16
num_heads = 2
num_layers = 1
feedforward_dim = 16
prior_dim = 8
gru_hidden = 16
hip_d_model = 8
hip_gru_hidden = 8
critic_d_model = 16
critic_layers = 1
dropout = 0.0

[train]
batch_size = 8
log_every = 1
validate_every = 100
checkpoint_every = 2
num_threads = 1
multimodal_pool = 2000
pose_prior_poses = 1000
augment_noise = 0.01
"""


def _train_two_processes(out: Path, config: Path | None, steps: int, *extra: str) -> None:
    command = [sys.executable, "-m", "dmmgan", "train", "--data", "synthetic", "--out", str(out),
               *(["--config", str(config)] if config else []), "--steps", str(steps),
               "--nproc", "2", *extra]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]


def _losses(run: Path) -> list[dict]:
    lines = (run / "metrics.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines if '"loss"' in line]


def test_two_processes_resume_and_match_one_process(tmp_path, synthetic_archive):
    config_path = tmp_path / "run.toml"
    config_path.write_text(CONFIG)
    steps, protocol = 4, get_protocol("dmmgan")
    # One process, stopped after half the budget, then resumed (bit for bit as if never
    # stopped: tests/test_train.py); the learning rate decays over the budget of each session.
    single = tmp_path / "single"
    train(RunConfig.from_file(config_path), archive=synthetic_archive, protocol=protocol,
          out=single, steps=steps // 2, progress=False)
    train(None, archive=synthetic_archive, protocol=protocol, out=single, resume=True,
          steps=steps, progress=False)
    # Two processes, interrupted after half the budget, then resumed with two processes.
    double = tmp_path / "double"
    _train_two_processes(double, config_path, steps // 2)
    halfway = load_checkpoint(double / "last.pt")
    assert halfway["state"]["step"] == steps // 2 and halfway["state"]["processes"] == 2
    # Each process's own global random state is saved (rank 1's beside rank 0's).
    assert len(halfway["rng"]["ranks"]) == 1
    assert not torch.equal(halfway["rng"]["ranks"][0]["torch"], halfway["rng"]["torch"])

    with pytest.raises(CheckpointError, match="--nproc 2"):
        train(None, archive=synthetic_archive, protocol=protocol, out=double,
              resume=True, steps=steps, progress=False)
    _train_two_processes(double, None, steps, "--resume")

    one, two = load_checkpoint(single / "last.pt"), load_checkpoint(double / "last.pt")
    assert two["state"]["step"] == steps
    moved = max((one["model"][name] - halfway["model"][name]).abs().max().item()
                for name in one["model"])
    assert moved > 1e-3  # the last two steps changed the weights far more than the tolerance
    for part in ("model", "critic"):
        for name, expected in one[part].items():
            # Adam turns rounding-size gradient differences into up to lr-size steps in a few
            # weights; 1e-4 is a tenth of one step of the learning rate 1e-3.
            torch.testing.assert_close(two[part][name], expected, rtol=0, atol=1e-4, msg=name)
    assert one["state"]["processes"] == 1
    # The logs are the whole batch's losses, one line per step, written by rank 0 only.
    single_log, double_log = _losses(single), _losses(double)
    assert [line["step"] for line in double_log] == list(range(1, steps + 1))
    for a, b in zip(single_log, double_log):
        assert b["best"] == pytest.approx(a["best"], rel=1e-3)
        assert b["critic"] == pytest.approx(a["critic"], rel=1e-2, abs=1e-3)


def test_batch_shares_and_environment(monkeypatch):
    assert Processes(rank=1, world_size=2).rows(8) == slice(4, 8)
    assert Processes().rows(7) == slice(0, 7)
    with pytest.raises(ValueError, match="multiple of 3"):
        Processes(rank=0, world_size=3).rows(8)
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    assert Processes.from_environment() == Processes()
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setenv("RANK", "1")
    monkeypatch.setenv("LOCAL_RANK", "x")
    with pytest.raises(ValueError, match="LOCAL_RANK"):
        Processes.from_environment()
    monkeypatch.setenv("LOCAL_RANK", "1")
    assert Processes.from_environment() == Processes(rank=1, world_size=2, local_rank=1)


def test_a_batch_that_does_not_split_is_refused_before_training(tmp_path, synthetic_archive):
    from dmmgan.train import build_trainer
    from dmmgan.windows import make_windows

    config = RunConfig.from_dict({"train": {"batch_size": 9, "multimodal_weight": 0.0,
                                            "pose_prior_weight": 0.0}})
    protocol = get_protocol("dmmgan")
    windows = make_windows(synthetic_archive, protocol, "train")
    with pytest.raises(ValueError, match="does not split evenly over 2 processes"):
        build_trainer(config, protocol, synthetic_archive, windows,
                      processes=Processes(rank=0, world_size=2))
