"""Filling missing (NaN) joints: the rule of dmmgan.missing, and the Predictor's use of it."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dmmgan.missing import MissingJointsWarning, fill_missing_joints


def _walk(frames: int = 5, joints: int = 17) -> np.ndarray:
    """``(frames, joints, 3)``: a fixed random body translated 0.1 m along x per frame."""
    body = np.random.default_rng(0).uniform(-0.5, 0.5, size=(joints, 3))
    return body + np.arange(frames)[:, None, None] * np.array([0.1, 0.0, 0.0])


def test_inner_gaps_are_interpolated_and_ends_move_with_the_body():
    motion = _walk()
    holes = motion.copy()
    holes[1:3, 4] = np.nan  # inside: interpolated between frames 0 and 3
    holes[0, 7, 2] = np.nan  # one coordinate missing: the joint counts as missing
    holes[3:, 9] = np.nan  # at the end: frame 2's position, shifted with the body
    filled = fill_missing_joints(holes)
    np.testing.assert_allclose(filled, motion, atol=1e-12)
    assert np.isnan(holes).any()  # the input is left alone


def test_complete_frames_come_back_unchanged():
    motion = _walk()
    assert fill_missing_joints(motion) is motion


@pytest.mark.parametrize("where, message", [
    ((2, slice(0, 9)), "frame 2 has 9 of 17 joints NaN"),
    ((slice(None), 3), "joint 3 is NaN .* in all 5 frames"),
])
def test_unfillable_frames_are_refused(where, message):
    motion = _walk()
    motion[where] = np.nan
    with pytest.raises(ValueError, match=message):
        fill_missing_joints(motion, "history")


def test_the_predictor_fills_a_few_missing_joints_with_a_warning(tiny_predictor, synthetic_archive):
    history = synthetic_archive.sequences["S9/Walking 1"][:25:5]
    holes = history.copy()
    holes[2, [3, 16]] = np.nan
    holes[4, 10] = np.nan
    with pytest.warns(MissingJointsWarning, match="filled from the neighbouring frames"):
        prediction = tiny_predictor(np.stack([holes, history]))
    filled = fill_missing_joints(holes)
    np.testing.assert_allclose(filled, history, atol=0.1)  # 0.1 s apart, while walking
    np.testing.assert_allclose(prediction.joints[0], tiny_predictor(filled).joints, atol=1e-5)
    np.testing.assert_allclose(prediction.joints[1], tiny_predictor(history).joints, atol=1e-5)
    everywhere = np.where(np.arange(17)[None, :, None] == 3, np.nan, history)
    with warnings.catch_warnings():
        warnings.simplefilter("error", MissingJointsWarning)  # no "were filled" before the error
        with pytest.raises(ValueError, match="history: joint 3 is NaN"):
            tiny_predictor(everywhere)
        with pytest.raises(ValueError, match="history: joint 3 is NaN"):
            tiny_predictor(np.repeat(everywhere, 5, axis=0), fps=50, smoothing=0.4)
    with pytest.raises(ValueError, match="history item 1: frame 0 has 17 of 17 joints NaN"):
        tiny_predictor(np.stack([history, np.where(np.arange(5)[:, None, None] == 0, np.nan, history)]))
