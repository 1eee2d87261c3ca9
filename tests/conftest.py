"""Shared fixtures: the real Human3.6M file (optional), a tiny 15-joint skeleton, and tiny
synthetic archives for any skeleton."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from dmmgan.skeleton import Skeleton

H36M_ENV = "DMMGAN_H36M"

# A 15-joint body: legs 1-6, spine 7-8, head 9 and nose 14, arms 10-13 (no wrists).
SKELETON_15 = Skeleton(
    name="tiny-15",
    joint_names=("Hip", "RHip", "RKnee", "RFoot", "LHip", "LKnee", "LFoot", "Spine", "Thorax",
                 "Head", "LShoulder", "LElbow", "RShoulder", "RElbow", "Nose"),
    parents=(-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 8, 10, 8, 12, 9),
    symmetry=((1, 4), (2, 5), (3, 6), (10, 12), (11, 13)),
)

SequencesFn = Callable[..., dict[str, np.ndarray]]


@pytest.fixture(scope="module")
def single_thread():
    """Tiny models: one thread avoids OpenMP spin-waits on a shared, busy CPU. A module uses
    it with ``pytestmark = pytest.mark.usefixtures("single_thread")``."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="session")
def h36m_path() -> Path:
    """The real flat Human3.6M archive named by ``$DMMGAN_H36M``; the test is skipped without it."""
    value = os.environ.get(H36M_ENV)
    if not value or not Path(value).is_file():
        pytest.skip("set DMMGAN_H36M to the Human3.6M .npz (the flat motion archive) to run this test")
    return Path(value)


@pytest.fixture(scope="session")
def h36m_archive(h36m_path: Path):
    from dmmgan.data import load_archive

    return load_archive(h36m_path)


@pytest.fixture
def skeleton_15() -> Skeleton:
    return SKELETON_15


def _rest_pose(skeleton: Skeleton, rng: np.random.Generator) -> np.ndarray:
    """``(J, 3)``: each joint 0.1-0.4 m from its parent, hip 0.9 m above the floor."""
    rest = np.zeros((skeleton.num_joints, 3))
    rest[0] = [0.0, 0.0, 0.9]
    for child, parent in skeleton.bones:
        direction = rng.normal(size=3)
        rest[child] = rest[parent] + rng.uniform(0.1, 0.4) * direction / np.linalg.norm(direction)
    return rest


def make_sequences(skeleton: Skeleton, *, lengths: dict[str, int], seed: int = 0) -> dict[str, np.ndarray]:
    """``{key: (T, J, 3) float32}`` of smooth motion in metres: a rest pose plus a few centimetres
    of smooth wiggle per joint, carried along a smooth random-walk hip trajectory."""
    rng = np.random.default_rng(seed)
    rest = _rest_pose(skeleton, rng)
    sequences = {}
    for key, frames in lengths.items():
        acceleration = rng.normal(scale=2e-4, size=(frames, 3))
        acceleration[:, 2] = 0.0
        trajectory = np.cumsum(np.cumsum(acceleration, axis=0), axis=0)  # (T, 3)
        t = np.arange(frames)[:, None, None] / 50.0
        phase = rng.uniform(0, 2 * np.pi, size=(1, skeleton.num_joints, 3))
        wiggle = 0.03 * np.sin(2 * np.pi * 0.7 * t + phase)
        wiggle[:, 0] = 0.0
        sequences[key] = (rest + wiggle + trajectory[:, None]).astype(np.float32)
    return sequences


@pytest.fixture
def sequences_for() -> SequencesFn:
    """``sequences_for(skeleton, lengths={"S1/Walking 1": 300, ...}, seed=0)`` -> a tiny archive dict."""
    return make_sequences



# A model small enough to train in well under a second a step; the fixtures below share one.
TINY_CONFIG = """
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

[train]
steps = 2
batch_size = 8
log_every = 1
validate_every = 4
checkpoint_every = 2
num_threads = 1
"""


@pytest.fixture
def tiny_config_path(tmp_path: Path) -> Path:
    """A TOML file with :data:`TINY_CONFIG`, for runs through the command line."""
    path = tmp_path / "tiny.toml"
    path.write_text(TINY_CONFIG)
    return path


@pytest.fixture(scope="session")
def synthetic_archive():
    """The embedded synthetic archive (Human3.6M-like, 17 joints, 50 Hz)."""
    from dmmgan.data import load_archive

    return load_archive("synthetic")


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory: pytest.TempPathFactory, synthetic_archive) -> Path:
    """``best.pt`` of a tiny DMMGAN trained for two steps on the synthetic data (dmmgan protocol)."""
    from dmmgan.config import RunConfig
    from dmmgan.protocols import get_protocol
    from dmmgan.train import train

    folder = tmp_path_factory.mktemp("tiny-run")
    (folder / "tiny.toml").write_text(TINY_CONFIG)
    return train(RunConfig.from_file(folder / "tiny.toml"), archive=synthetic_archive,
                 protocol=get_protocol("dmmgan"), out=folder / "run", progress=False)


@pytest.fixture(scope="session")
def tiny_facing_checkpoint(tmp_path_factory: pytest.TempPathFactory, synthetic_archive) -> Path:
    """As :func:`tiny_checkpoint`, with ``heading = "facing"`` (the model works in each
    window's facing frame) and ``share_generators = false`` (N generators of their own,
    :class:`~dmmgan.model.GeneratorBank`), as the shipped row is built."""
    from dmmgan.config import RunConfig
    from dmmgan.protocols import get_protocol
    from dmmgan.train import train

    folder = tmp_path_factory.mktemp("tiny-facing-run")
    (folder / "tiny.toml").write_text(TINY_CONFIG.replace(
        "[model]\n", '[model]\nheading = "facing"\nshare_generators = false\n'))
    return train(RunConfig.from_file(folder / "tiny.toml"), archive=synthetic_archive,
                 protocol=get_protocol("dmmgan"), out=folder / "run", progress=False)


@pytest.fixture(scope="session")
def tiny_mirror_checkpoint(tmp_path_factory: pytest.TempPathFactory, synthetic_archive) -> Path:
    """As :func:`tiny_facing_checkpoint`, with ``hip_mirror = true`` (each hip trajectory
    averaged with its mirror image's at prediction)."""
    from dmmgan.config import RunConfig
    from dmmgan.protocols import get_protocol
    from dmmgan.train import train

    folder = tmp_path_factory.mktemp("tiny-mirror-run")
    (folder / "tiny.toml").write_text(TINY_CONFIG.replace(
        "[model]\n", '[model]\nheading = "facing"\nshare_generators = false\nhip_mirror = true\n'))
    return train(RunConfig.from_file(folder / "tiny.toml"), archive=synthetic_archive,
                 protocol=get_protocol("dmmgan"), out=folder / "run", progress=False)


@pytest.fixture(scope="session")
def tiny_predictor(tiny_checkpoint: Path):
    """A :class:`~dmmgan.predict.Predictor` of :func:`tiny_checkpoint`."""
    from dmmgan.predict import Predictor

    return Predictor.from_checkpoint(tiny_checkpoint)
