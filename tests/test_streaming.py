"""StreamingPredictor: resampling to the model's rate, history, gaps, missing joints, bad frames."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dmmgan.missing import MissingJointsWarning
from dmmgan.streaming import StreamClock, StreamingPredictor

T0 = 1_700_000_000.0  # a Unix-epoch clock, as trackers give


@pytest.fixture(scope="module")
def motion(synthetic_archive) -> np.ndarray:
    """4 s of walking at 50 Hz, ``(200, 17, 3)``."""
    return synthetic_archive.sequences["S9/Walking 1"][:200]


def _resampled(frames: np.ndarray, times: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``frames (T, J, 3)`` received at ``times`` onto ``grid``."""
    flat = frames.reshape(len(frames), -1)
    return np.stack([np.interp(grid, times, column) for column in flat.T], -1).reshape(
        len(grid), *frames.shape[1:])


def test_a_50hz_stream_predicts_every_fifth_frame_like_the_predictor(tiny_predictor, motion):
    stream = StreamingPredictor(tiny_predictor)
    assert stream.last_frame_time is None
    predicted_at = []
    buffer = np.empty_like(motion[0])  # a tracker that reuses one output array
    for index, frame in enumerate(motion[:60]):
        buffer[:] = frame
        prediction = stream.push(buffer, T0 + index / 50)
        if prediction is None:
            continue
        predicted_at.append(index)
        assert stream.last_frame_time == pytest.approx(T0 + index / 50, abs=1e-6)
        expected = tiny_predictor(motion[index - 20:index + 1:5])
        np.testing.assert_allclose(prediction.joints, expected.joints, atol=1e-5)
        np.testing.assert_array_equal(prediction.times, np.arange(1, 21) / 10)
    # Model frames at 0, 0.1, ... s; the fifth one (0.4 s) is frame 20 at 50 Hz.
    assert predicted_at == list(range(20, 60, 5))


def test_a_jittery_30hz_stream_is_resampled_by_linear_interpolation(tiny_predictor, motion):
    rng = np.random.default_rng(0)
    times = np.arange(0, 3.9, 1 / 30) + rng.uniform(-0.004, 0.004, size=117)
    # What a 30 Hz tracker sees: the 50 Hz motion interpolated at its timestamps.
    frames = _resampled(motion, np.arange(len(motion)) / 50, times).astype(np.float32)
    stream = StreamingPredictor(tiny_predictor)
    predictions = 0
    for index, (time, frame) in enumerate(zip(times, frames)):
        prediction = stream.push(frame, T0 + time)
        if prediction is None:
            continue
        predictions += 1
        newest = stream.last_frame_time - T0
        assert time - 0.1 < newest <= time + 1e-6
        grid = newest + np.arange(-4, 1) * 0.1
        expected = _resampled(frames[:index + 1], times[:index + 1], grid)
        np.testing.assert_allclose(prediction.joints, tiny_predictor(expected).joints, atol=1e-4)
    # Grid frames every 0.1 s over ~3.87 s: 39 of them, predictions from the fifth on.
    grid_frames = int((times[-1] - times[0]) / 0.1 + 1e-6) + 1
    assert predictions == grid_frames - 4


def test_a_slow_stream_fills_several_model_frames_per_push(tiny_predictor, motion):
    stream = StreamingPredictor(tiny_predictor)
    frames = motion[::10]  # 5 Hz: each push completes two model frames
    assert stream.push(frames[0], 0.0) is None
    assert stream.push(frames[1], 0.2) is None
    prediction = stream.push(frames[2], 0.4)
    assert prediction is not None and stream.last_frame_time == pytest.approx(0.4)
    history = np.stack([frames[0], (frames[0] + frames[1]) / 2, frames[1],
                        (frames[1] + frames[2]) / 2, frames[2]])
    np.testing.assert_allclose(prediction.joints, tiny_predictor(history).joints, atol=1e-5)


def test_a_gap_longer_than_max_gap_resets_the_history(tiny_predictor, motion):
    stream = StreamingPredictor(tiny_predictor, max_gap_seconds=0.5)
    for index in range(25):  # predictions from 0.4 s on
        stream.push(motion[index], index / 50)
    assert stream.push(motion[25], 0.5) is not None
    # 0.6 s without frames: the history is dropped and the grid restarts at 1.1 s.
    assert stream.push(motion[55], 1.1) is None
    assert stream.last_frame_time == pytest.approx(1.1)
    results = [stream.push(motion[55 + k], 1.1 + k / 50) for k in range(1, 21)]
    assert all(result is None for result in results[:-1]) and results[-1] is not None
    assert stream.last_frame_time == pytest.approx(1.5)
    # A gap within the limit is bridged by interpolation, without a reset.
    assert stream.push(motion[100], 1.9) is not None
    assert stream.last_frame_time == pytest.approx(1.9)
    stream.reset()
    assert stream.last_frame_time is None and stream.push(motion[101], 2.0) is None


class _Recording:
    """A predictor that records the histories it is given (and predicts as the real one)."""

    def __init__(self, predictor) -> None:
        self.predictor, self.protocol, self.skeleton = predictor, predictor.protocol, predictor.skeleton
        self.histories: list[np.ndarray] = []

    def __call__(self, history: np.ndarray, *, num_threads=None):
        self.histories.append(history)
        return self.predictor(history, num_threads=num_threads)


def test_missing_joints_are_filled_from_the_previous_frame_with_one_warning(tiny_predictor, motion):
    recording = _Recording(tiny_predictor)
    stream = StreamingPredictor(recording)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for index in range(21):
            frame = motion[index].copy()
            if index in (10, 20):  # two model-rate frames lose a foot and a wrist
                frame[[3, 13]] = np.nan
            prediction = stream.push(frame, index / 50)
    assert [w.category for w in caught] == [MissingJointsWarning]
    assert prediction is not None and np.isfinite(prediction.joints).all()
    history = recording.histories[-1]
    expected = motion[0:21:5]
    # Frame 20's joints: frame 19's, shifted by how much the body moved in 20 ms.
    shift = (motion[20] - motion[19]).mean(0, where=~np.isin(np.arange(17), [3, 13])[:, None])
    np.testing.assert_allclose(history[4, [3, 13]], motion[19, [3, 13]] + shift, atol=1e-6)
    np.testing.assert_allclose(history, expected, atol=0.02)  # close to what was lost


def test_bad_frames_are_refused_and_leave_the_stream_as_it_was(tiny_predictor, motion):
    stream = StreamingPredictor(tiny_predictor)
    first = motion[0].copy()
    first[5] = np.nan
    with pytest.raises(ValueError, match="no earlier frame to fill them from"):
        stream.push(first, 0.0)
    assert stream.push(motion[0], 0.0) is None
    with pytest.raises(ValueError, match=r"shape \(15, 3\); expected \(17, 3\)"):
        stream.push(motion[1, :15], 0.02)
    with pytest.raises(ValueError, match="timestamps must increase"):
        stream.push(motion[1], 0.0)
    with pytest.raises(ValueError, match="timestamps must increase"):
        stream.push(motion[1], -0.5)
    with pytest.raises(ValueError, match="finite"):
        stream.push(motion[1], float("nan"))
    with pytest.raises(ValueError, match="millimetres"):
        stream.push(motion[1] * 1000, 0.02)
    with pytest.raises(ValueError, match="17 of 17 joints NaN"):
        stream.push(np.full((17, 3), np.nan), 0.02)
    with pytest.raises(ValueError, match="9 of 17 joints NaN"):
        stream.push(np.where(np.arange(17)[:, None] < 9, np.nan, motion[1]), 0.02)
    with pytest.raises(ValueError, match="inf"):
        stream.push(np.where(np.arange(17)[:, None] == 2, np.inf, motion[1]), 0.02)
    after_gap = motion[1].copy()
    after_gap[4] = np.nan
    with pytest.raises(ValueError, match="follows a gap"):
        stream.push(after_gap, 5.0)
    results = [stream.push(motion[index], index / 50) for index in range(1, 21)]
    assert results[-1] is not None  # nothing refused above changed the stream
    with pytest.raises(ValueError, match="max_gap_seconds"):
        StreamingPredictor(tiny_predictor, max_gap_seconds=0)


def test_a_missing_timestamp_is_a_value_error(tiny_predictor, synthetic_archive):
    stream = StreamingPredictor(tiny_predictor)
    with pytest.raises(ValueError, match="timestamp must be a number"):
        stream.push(synthetic_archive.sequences["S9/Walking 1"][0], None)


ZED_EPOCH_NS = 1_702_550_000_123_456_789  # a ZED camera's clock: nanoseconds since the epoch


@pytest.mark.parametrize("unit, scale", [("s", 1), ("ms", 1_000), ("us", 1_000_000),
                                         ("ns", 1_000_000_000)])
def test_every_timestamp_unit_predicts_as_seconds_do(tiny_predictor, motion, unit, scale):
    # A jittery 50 Hz clock far from zero: float seconds, or integer ms, us or ns since the epoch.
    offsets = np.arange(60) / 50 + np.random.default_rng(1).uniform(-0.002, 0.002, 60)
    base = T0 if unit == "s" else ZED_EPOCH_NS // (1_000_000_000 // scale)
    timestamps = [base + (offset if unit == "s" else round(offset * scale)) for offset in offsets]
    reference = StreamingPredictor(tiny_predictor)  # the same clock, in seconds from zero
    stream = StreamingPredictor(tiny_predictor, timestamp_unit=unit)
    predictions = 0
    for frame, timestamp in zip(motion, timestamps):
        expected = reference.push(frame, (timestamp - base) / scale)
        prediction = stream.push(frame, timestamp)
        assert (prediction is None) == (expected is None)
        if prediction is not None:
            predictions += 1
            np.testing.assert_allclose(prediction.joints, expected.joints, atol=1e-6)
            # In seconds on the caller's clock, whatever the unit.
            assert stream.last_frame_time == pytest.approx(base / scale + reference.last_frame_time,
                                                           abs=1e-6)
    assert predictions == 8


def test_nanosecond_epoch_timestamps_keep_their_precision():
    clock = StreamClock(unit="ns", max_gap_seconds=0.5)
    assert clock.seconds(ZED_EPOCH_NS) == 0.0
    # Exact: the integer difference, then one division. Dividing first, in float64, is off
    # by about 1e-7 s at 1.7e9 s.
    assert clock.seconds(ZED_EPOCH_NS + 33_333_333) == 33_333_333 / 1e9
    assert clock.seconds(np.int64(ZED_EPOCH_NS + 66_666_667)) == 66_666_667 / 1e9
    assert float(ZED_EPOCH_NS + 33_333_333) / 1e9 - ZED_EPOCH_NS / 1e9 != 33_333_333 / 1e9
    assert clock.to_caller(0.5) == pytest.approx(ZED_EPOCH_NS / 1e9 + 0.5, abs=1e-6)


@pytest.mark.parametrize("given, unit, interval, likely", [
    ("s", "s", 33_333_333, "ns"),  # a ZED clock read as seconds
    ("s", "s", 33, "ms"),
    ("s", "s", 33_333, "us"),
    ("ms", "ms", 33_333_333, "ns"),
    ("ms", "ms", 0.033, "s"),  # seconds read as milliseconds: 30,000 frames a second
])
def test_timestamps_in_another_unit_are_refused_with_the_likely_unit(
        tiny_predictor, motion, given, unit, interval, likely):
    stream = StreamingPredictor(tiny_predictor, timestamp_unit=unit)
    start = 1_700_000_000_000 if interval >= 1 else 1_700_000_000.0
    for index in range(3):
        assert stream.push(motion[index], start + index * interval) is None
    with pytest.raises(ValueError, match=f"timestamp_unit={likely!r}"):
        stream.push(motion[3], start + 3 * interval)
    # The refused frame changed nothing: the next try is refused the same way.
    with pytest.raises(ValueError, match=f"look like {likely}"):
        stream.push(motion[3], start + 3 * interval)


def test_a_tracker_slower_than_max_gap_is_refused_not_silently_dropped(tiny_predictor, motion):
    stream = StreamingPredictor(tiny_predictor, max_gap_seconds=0.5)
    for index in range(3):
        stream.push(motion[index], index * 1.0)  # 1 Hz: every frame would reset the stream
    with pytest.raises(ValueError, match="raise max_gap_seconds"):
        stream.push(motion[3], 3.0)
    slow = StreamingPredictor(tiny_predictor, max_gap_seconds=1.5)  # that tracker, allowed
    results = [slow.push(motion[index], index * 1.0) for index in range(5)]
    assert results[-1] is not None


def test_one_long_gap_at_the_start_is_not_refused(tiny_predictor, motion):
    stream = StreamingPredictor(tiny_predictor)
    stream.push(motion[0], 0.0)
    stream.push(motion[1], 5.0)  # a gap, then a 50 Hz tracker
    results = [stream.push(motion[index], 5.0 + (index - 1) / 50) for index in range(2, 40)]
    assert results[19] is not None
    # Once the spacing was plausible, later gaps are resets, never refusals.
    for index in range(4):
        assert stream.push(motion[40 + index], 10.0 + index) is None


def test_bad_units_and_timestamps_are_value_errors(tiny_predictor, motion):
    with pytest.raises(ValueError, match="timestamp_unit must be one of 's', 'ms', 'us', 'ns'"):
        StreamingPredictor(tiny_predictor, timestamp_unit="seconds")
    stream = StreamingPredictor(tiny_predictor, timestamp_unit="ns")
    with pytest.raises(ValueError, match="number of nanoseconds"):
        stream.push(motion[0], "1702550000123456789")
    with pytest.raises(ValueError, match="number of nanoseconds"):
        stream.push(motion[0], True)
