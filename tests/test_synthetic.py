"""The synthetic archive: format, determinism, rigid bodies, floor contact, trajectories,
multimodal futures and speed."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest

from dmmgan.skeleton import H36M_17
from dmmgan.synthetic import SYNTHETIC_SUBJECTS, generate_synthetic_archive

FPS = 50
PAST = 25  # 0.5 s observed
HORIZON = 100  # 2 s ahead
FEET = [3, 6]


@pytest.fixture(scope="module")
def archive() -> dict[str, np.ndarray]:
    return generate_synthetic_archive()


def test_keys_shapes_and_dtypes() -> None:
    data = generate_synthetic_archive(subjects=("S1", "S5"), sequences_per_subject=7, frames=60)
    assert len(data) == 14
    for key, motion in data.items():
        assert re.fullmatch(r"S(1|5)/[A-Za-z]+ [1-9]\d*", key), key
        assert motion.shape == (60, 17, 3) and motion.dtype == np.float32
        assert np.isfinite(motion).all() and np.abs(motion).max() < 100
    s1_keys = sorted(key for key in data if key.startswith("S1/"))
    assert len({key.split("/")[1].split()[0] for key in s1_keys}) == 6  # six actions
    assert sum(key.endswith(" 2") for key in s1_keys) == 1  # the 7th sequence is a 2nd trial


def test_default_archive_covers_all_subjects(archive: dict[str, np.ndarray]) -> None:
    assert len(archive) == len(SYNTHETIC_SUBJECTS) * 6
    assert {key.split("/")[0] for key in archive} == set(SYNTHETIC_SUBJECTS)
    assert all(motion.shape == (1500, 17, 3) for motion in archive.values())


def test_same_seed_is_bit_identical_and_other_seeds_differ() -> None:
    kwargs = dict(subjects=("S1", "S9"), sequences_per_subject=3, frames=200)
    first = generate_synthetic_archive(seed=3, **kwargs)
    again = generate_synthetic_archive(seed=3, **kwargs)
    other = generate_synthetic_archive(seed=4, **kwargs)
    assert list(first) == list(again) == list(other)
    assert all(np.array_equal(first[key], again[key]) for key in first)
    assert not any(np.allclose(first[key], other[key]) for key in first)


def test_a_subject_does_not_depend_on_the_others_requested() -> None:
    both = generate_synthetic_archive(subjects=("S1", "S5"), sequences_per_subject=2, frames=50)
    alone = generate_synthetic_archive(subjects=("S5",), sequences_per_subject=2, frames=50)
    assert all(np.array_equal(alone[key], both[key]) for key in alone)


def test_rejects_empty_sequences() -> None:
    with pytest.raises(ValueError):
        generate_synthetic_archive(frames=0)


def test_metres_z_up_and_start_at_origin(archive: dict[str, np.ndarray]) -> None:
    for key, motion in archive.items():
        hip, head = motion[:, 0], motion[:, 10]
        assert np.abs(hip[0, :2]).max() < 0.05, key
        assert (head[:, 2] > hip[:, 2]).all() and (hip[:, 2] > motion[:, FEET, 2].max(1)).all(), key
        assert 1.3 < head[:, 2].max() < 2.0, key  # standing head height of a 1.5-1.9 m person
        assert motion[..., 2].min() > -0.01, key  # nothing below the floor


def test_motion_is_continuous(archive: dict[str, np.ndarray]) -> None:
    for key, motion in archive.items():
        joint_speed = np.linalg.norm(np.diff(motion, axis=0), axis=-1) * FPS
        hip_speed = np.linalg.norm(np.diff(motion[:, 0, :2], axis=0), axis=-1) * FPS
        assert joint_speed.max() < 10.0, key  # m/s: no jumps at segment boundaries
        assert hip_speed.max() < 3.0, key


def test_bone_lengths_constant_per_subject_and_differ_between_subjects(
    archive: dict[str, np.ndarray],
) -> None:
    per_subject: dict[str, list[np.ndarray]] = {}
    for key, motion in archive.items():
        lengths = H36M_17.bone_lengths(motion.astype(np.float64))  # (T, 16)
        assert lengths.std(axis=0).max() < 1e-4, key
        per_subject.setdefault(key.split("/")[0], []).append(lengths.mean(axis=0))
    bodies = []
    for subject, means in per_subject.items():
        assert np.ptp(np.stack(means), axis=0).max() < 1e-4, subject
        bodies.append(means[0])
    bodies = np.stack(bodies)  # (subjects, 16)
    legs = bodies[:, [1, 2]].sum(axis=1)  # RHip->RKnee->RFoot
    assert ((legs > 0.7) & (legs < 1.1)).all()
    for a in range(len(bodies)):
        for b in range(a):
            assert np.abs(bodies[a] - bodies[b]).max() > 0.005, (a, b)


def test_feet_rest_on_the_floor(archive: dict[str, np.ndarray]) -> None:
    for key, motion in archive.items():
        lowest_foot = motion[:, FEET, 2].min(axis=1)
        assert abs(lowest_foot.min()) < 0.1, key
        assert np.median(lowest_foot) < 0.1, key  # on the floor most of the time, not floating


def test_walking_moves_the_hip_over_the_floor(archive: dict[str, np.ndarray]) -> None:
    displacement = {
        key: np.linalg.norm(motion[:, 0, :2] - motion[0, 0, :2], axis=-1).max()
        for key, motion in archive.items()
    }
    assert max(displacement.values()) > 1.0
    walking = [key for key in archive if "/Walking" in key]
    assert all(displacement[key] > 1.0 for key in walking)
    for key in walking:
        path = np.linalg.norm(np.diff(archive[key][:, 0, :2], axis=0), axis=-1).sum()
        assert path > 5.0, key  # metres walked in 30 s


def _canonical_windows(
    data: dict[str, np.ndarray], stride: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Windows seen from the body at the last observed frame: hip there at x = y = 0, facing +x.

    Returns pasts ``(N, 2, 17, 3)`` (first and last observed frame), futures ``(N, 17, 3)``
    (``HORIZON`` frames after the last observed one) and sequence ids ``(N,)``.
    """
    pasts, futures, ids = [], [], []
    for sequence, motion in enumerate(data.values()):
        for last in range(PAST - 1, len(motion) - HORIZON, stride):
            left = motion[last, 4, :2] - motion[last, 1, :2]  # RHip -> LHip
            cos, sin = left[1], -left[0]  # facing direction, +90 degrees from "left"
            rotation = np.array([[cos, sin], [-sin, cos]]) / np.hypot(cos, sin)
            frames = motion[[last - PAST + 1, last, last + HORIZON]].astype(np.float64)
            frames[..., :2] = (frames[..., :2] - motion[last, 0, :2]) @ rotation.T
            pasts.append(frames[:2])
            futures.append(frames[2])
            ids.append(sequence)
    return np.stack(pasts), np.stack(futures), np.array(ids)


def test_similar_pasts_have_different_futures() -> None:
    """From (nearly) the same observed 0.5 s, in different sequences, the motion 2 s later
    often differs a lot: the hip is > 0.5 m apart or some joint's height differs by > 0.3 m
    (e.g. standing vs. sitting, crouching or waving). A generator whose future follows from
    its past would give similar futures here."""
    data = generate_synthetic_archive(seed=1, subjects=("S1",), sequences_per_subject=12)
    pasts, futures, ids = _canonical_windows(data, stride=10)
    flat = pasts.reshape(len(pasts), -1)
    squared = (flat**2).sum(1)
    rms = np.sqrt(np.maximum(squared[:, None] + squared[None] - 2 * flat @ flat.T, 0) / (2 * 17))
    first, second = np.nonzero(np.triu(rms < 0.05, k=1) & (ids[:, None] != ids[None]))
    moving = np.linalg.norm(pasts[:, 0, 0, :2], axis=-1) > 0.3  # hip walked > 0.3 m in 0.5 s

    hip_apart = np.linalg.norm(futures[first, 0, :2] - futures[second, 0, :2], axis=-1) > 0.5
    height_apart = np.abs(futures[first, :, 2] - futures[second, :, 2]).max(axis=-1) > 0.3
    different = hip_apart | height_apart
    assert len(first) > 1000
    assert different.mean() > 0.4
    assert hip_apart.mean() > 0.2 and height_apart.mean() > 0.2
    walking_pairs = moving[first] & moving[second]
    assert walking_pairs.sum() > 50
    assert different[walking_pairs].mean() > 0.4  # walking on, turning, stopping, ...


def test_default_archive_is_fast() -> None:
    start = time.perf_counter()
    generate_synthetic_archive()
    assert time.perf_counter() - start < 3.0
