"""Smoothing a tracker's jitter: the local fit, and the predictor's and streams' option."""

from __future__ import annotations

import numpy as np
import pytest

from dmmgan.resample import local_fit, smooth_history
from dmmgan.streaming import StreamingPredictor
from dmmgan.tracks import MultiPersonPredictor


@pytest.fixture(scope="module")
def motion(synthetic_archive) -> np.ndarray:
    """4 s of walking at 50 Hz, ``(200, 17, 3)``."""
    return synthetic_archive.sequences["S9/Walking 1"][:200].astype(np.float64)


def test_a_quadratic_in_time_comes_back_unchanged_at_any_times() -> None:
    rng = np.random.default_rng(0)
    times = np.sort(rng.uniform(0, 2, size=60))  # dropped frames, jittered stamps
    curve = 0.3 + 1.1 * times - 0.7 * times ** 2
    at = np.array([times[0], 0.5, 1.234, times[-1]])
    fitted = local_fit(times, curve, at, width=0.4)
    np.testing.assert_allclose(fitted, 0.3 + 1.1 * at - 0.7 * at ** 2, atol=1e-9)
    # A line cannot follow the curvature: the degree is what keeps it.
    assert np.abs(local_fit(times, curve, at, width=0.4, degree=1) - (0.3 + 1.1 * at - 0.7 * at ** 2)).max() > 1e-3


def test_jitter_shrinks_by_the_fits_noise_gain() -> None:
    rng = np.random.default_rng(1)
    times = np.arange(100) / 50.0
    noise = rng.standard_normal((100, 4000))  # 4,000 independent coordinates
    middle = local_fit(times, noise, times[[50]], width=0.4)
    newest = local_fit(times, noise, times[[-1]], width=0.4)
    # Savitzky-Golay's gains for 21 centred and 11 one-sided frames, degree 2.
    assert middle.std() == pytest.approx(0.33, abs=0.02)
    assert newest.std() == pytest.approx(0.76, abs=0.03)


def test_a_sparse_window_takes_the_nearest_frames_and_lowers_the_degree() -> None:
    times = np.array([0.0, 0.5, 1.0])
    values = np.array([[0.0], [1.0], [4.0]])  # t^2 * 4
    # No frame within 0.05 s of 0.75: the three nearest are fitted, and a parabola through
    # them is 4 t^2.
    np.testing.assert_allclose(local_fit(times, values, [0.75], width=0.1), [[2.25]], atol=1e-9)
    # Two frames in all: the line through them.
    np.testing.assert_allclose(local_fit(times[:2], values[:2], [0.25], width=0.1), [[0.5]], atol=1e-9)


@pytest.mark.parametrize("width", [0, -0.1, float("nan"), float("inf"), "0.4"])
def test_a_bad_width_is_refused(width) -> None:
    with pytest.raises(ValueError, match="smoothing width"):
        local_fit(np.arange(5.0), np.zeros(5), [1.0], width=width)


def test_smooth_history_ends_at_the_last_frame_and_refuses_a_short_history(motion) -> None:
    history = motion[None, :41]  # 0.8 s at 50 Hz
    smoothed = smooth_history(history, 50.0, 10.0, 5, width=0.4)
    assert smoothed.shape == (1, 5, 17, 3)
    # The model frames at 0.4 to 0.8 s: on the clean walk the fit stays within 2 cm of them.
    assert np.abs(smoothed - history[:, 20::5]).max() < 0.02
    with pytest.raises(ValueError, match="the model needs 0.4 s"):
        smooth_history(motion[None, :10], 50.0, 10.0, 5, width=0.4)


def test_the_predictor_smooths_a_jittery_history(tiny_predictor, motion) -> None:
    rng = np.random.default_rng(2)
    clean = motion[:41]
    noisy = clean + 0.02 * rng.standard_normal(clean.shape)
    smoothed = tiny_predictor(noisy, fps=50, smoothing=0.4)
    expected = tiny_predictor(smooth_history(noisy[None], 50.0, 10.0, 5, width=0.4)[0])
    np.testing.assert_allclose(smoothed.joints, expected.joints, atol=1e-5)
    # Closer to the clean history's futures than the jittery one's are.
    truth = tiny_predictor(clean, fps=50).joints
    assert (np.abs(smoothed.joints - truth).mean()
            < np.abs(tiny_predictor(noisy, fps=50).joints - truth).mean())
    with pytest.raises(ValueError, match="smoothing must be a positive number"):
        tiny_predictor(noisy, fps=50, smoothing=-1.0)
    # Bad frames are named as they are given, not as the fit would have spread them.
    spiked = noisy.copy()
    spiked[30, 4, 1] = np.inf
    with pytest.raises(ValueError, match="history has 1 NaN or inf values"):
        tiny_predictor(spiked, fps=50, smoothing=0.4)
    with pytest.raises(ValueError, match="millimetres"):
        tiny_predictor(noisy * 1000, fps=50, smoothing=0.4)


def test_a_50hz_stream_smooths_like_the_predictor(tiny_predictor, motion) -> None:
    rng = np.random.default_rng(3)
    noisy = (motion[:80] + 0.02 * rng.standard_normal(motion[:80].shape)).astype(np.float32)
    stream = StreamingPredictor(tiny_predictor, smoothing=0.4)
    plain = StreamingPredictor(tiny_predictor)
    predicted = 0
    for index, frame in enumerate(noisy):
        prediction = stream.push(frame, index / 50)
        unsmoothed = plain.push(frame, index / 50)
        if prediction is None:
            assert unsmoothed is None
            continue
        predicted += 1
        expected = tiny_predictor(noisy[:index + 1], fps=50, smoothing=0.4)
        np.testing.assert_allclose(prediction.joints, expected.joints, atol=1e-4)
        assert np.abs(prediction.joints - unsmoothed.joints).max() > 1e-4
    assert predicted == 12  # grid frames 4 to 15 (0.4 to 1.5 s)
    # Only the frames that the windows reach are kept: 0.2 s before the oldest grid frame, the
    # 0.4 s of grid, and those since the newest grid frame (0.9 to 1.58 s here).
    assert len(stream._frames._received) == 35


def test_several_people_are_smoothed_like_one_stream(tiny_predictor, motion) -> None:
    rng = np.random.default_rng(4)
    noisy = (motion[:40] + 0.02 * rng.standard_normal(motion[:40].shape)).astype(np.float32)
    people = MultiPersonPredictor(tiny_predictor, smoothing=0.4)
    alone = StreamingPredictor(tiny_predictor, smoothing=0.4)
    for index, frame in enumerate(noisy):
        together = people.push({"a": frame, "b": frame + np.float32(1.0)}, index / 50)
        single = alone.push(frame, index / 50)
        if single is not None:
            np.testing.assert_allclose(together["a"].joints, single.joints, atol=1e-5)


@pytest.mark.parametrize("smoothing", [0, -1, float("nan"), True])
def test_a_stream_refuses_a_bad_smoothing(tiny_predictor, smoothing) -> None:
    with pytest.raises(ValueError, match="smoothing must be a positive number"):
        StreamingPredictor(tiny_predictor, smoothing=smoothing)
