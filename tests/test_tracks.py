"""MultiPersonPredictor: one stream per track, one batched model call per frame, forgetting."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dmmgan.missing import MissingJointsWarning
from dmmgan.streaming import StreamingPredictor
from dmmgan.tracks import MultiPersonPredictor, TrackLimitWarning

T0_NS = 1_702_550_000_000_000_000


@pytest.fixture(scope="module")
def walker(synthetic_archive) -> np.ndarray:
    """4 s of walking at 50 Hz, ``(200, 17, 3)``."""
    return synthetic_archive.sequences["S9/Walking 1"][:200]


@pytest.fixture(scope="module")
def waver(synthetic_archive) -> np.ndarray:
    """4 s of another person waving, 3 m away, ``(200, 17, 3)``."""
    return synthetic_archive.sequences["S11/Waving 1"][:200] + np.float32([3.0, 0.0, 0.0])


class _Counting:
    """A predictor that counts its calls and the histories in each (and predicts as the real one)."""

    def __init__(self, predictor) -> None:
        self.predictor, self.protocol, self.skeleton = predictor, predictor.protocol, predictor.skeleton
        self.batch_sizes: list[int] = []

    def __call__(self, history: np.ndarray, *, num_threads=None):
        self.batch_sizes.append(len(history) if history.ndim == 4 else 1)
        return self.predictor(history, num_threads=num_threads)


def test_two_people_get_one_model_call_per_frame_and_the_futures_of_their_own_streams(
        tiny_predictor, walker, waver):
    counting = _Counting(tiny_predictor)
    people = MultiPersonPredictor(counting, timestamp_unit="ns")
    alone = {"walker": StreamingPredictor(tiny_predictor, timestamp_unit="ns"),
             7: StreamingPredictor(tiny_predictor, timestamp_unit="ns")}
    rng = np.random.default_rng(0)
    times = T0_NS + np.round((np.arange(120) / 30 + rng.uniform(-0.003, 0.003, 120)) * 1e9).astype(np.int64)
    frame_of = lambda motion, time: motion[round((time - T0_NS) / 1e9 * 50)]
    predicted_frames = 0
    for index, time in enumerate(times):
        bodies = {"walker": frame_of(walker, time), 7: frame_of(waver, time)}
        calls = len(counting.batch_sizes)
        results = people.push(bodies, time)
        expected = {track: stream.push(bodies[track], time) for track, stream in alone.items()}
        assert set(results) == {track for track, result in expected.items() if result is not None}
        if results:
            predicted_frames += 1
            assert counting.batch_sizes[calls:] == [2]  # one call for both people
        for track, prediction in results.items():
            np.testing.assert_allclose(prediction.joints, expected[track].joints, atol=1e-5)
            np.testing.assert_array_equal(prediction.times, expected[track].times)
            assert prediction.joints.shape == (10, 20, 17, 3) and prediction.hip.shape == (10, 20, 3)
            assert people.last_frame_time(track) == alone[track].last_frame_time
    # Grid frames every 0.1 s over ~3.97 s, predictions from the fifth on.
    assert predicted_frames == len(counting.batch_sizes) == 36
    assert people.tracks == ["walker", 7]


def test_push_many_is_push_of_a_dict(tiny_predictor, walker, waver):
    by_dict, by_array = MultiPersonPredictor(tiny_predictor), MultiPersonPredictor(tiny_predictor)
    for index in range(21):
        first = by_dict.push({1: walker[index], 2: waver[index]}, index / 50)
        second = by_array.push_many([1, 2], np.stack([walker[index], waver[index]]), index / 50)
        assert first.keys() == second.keys()
        for track in first:
            np.testing.assert_array_equal(first[track].joints, second[track].joints)
    assert set(first) == {1, 2}
    with pytest.raises(ValueError, match=r"shape \(P, J, 3\) with P = 3"):
        by_array.push_many([1, 2, 3], np.stack([walker[21], waver[21]]), 0.42)
    with pytest.raises(ValueError, match="use push_many"):
        by_array.push(np.stack([walker[21], waver[21]]), 0.42)
    with pytest.raises(ValueError, match="distinct"):
        by_array.push_many([1, 1], np.stack([walker[21], waver[21]]), 0.42)


def test_a_new_track_mid_stream_starts_its_own_history(tiny_predictor, walker, waver):
    counting = _Counting(tiny_predictor)
    people = MultiPersonPredictor(counting)
    late = StreamingPredictor(tiny_predictor)
    for index in range(60):
        bodies = {"a": walker[index]}
        if index >= 30:  # a second person walks in at 0.6 s
            bodies["b"] = waver[index]
        results = people.push(bodies, index / 50)
        if index >= 30:
            expected = late.push(waver[index], index / 50)
            assert ("b" in results) == (expected is not None)
            if expected is not None:
                np.testing.assert_allclose(results["b"].joints, expected.joints, atol=1e-5)
        assert "a" in results if index >= 20 and index % 5 == 0 else "a" not in results
    # "b" starts its grid at 0.6 s and predicts from 1.0 s: frames 50 and 55, batched with "a".
    assert counting.batch_sizes == [1] * 6 + [2] * 2
    assert people.last_frame_time("b") == pytest.approx(1.1)


def test_silent_tracks_are_forgotten(tiny_predictor, walker, waver):
    people = MultiPersonPredictor(tiny_predictor, forget_after_seconds=1.0)
    for index in range(25):
        people.push({"a": walker[index], "b": waver[index]}, index / 50)
    assert people.tracks == ["a", "b"]
    for index in range(25, 80):  # "b" leaves after 0.48 s
        results = people.push({"a": walker[index]}, index / 50)
        assert "b" not in results
        assert ("b" in people.tracks) == (index / 50 - 24 / 50 <= 1.0 + 1e-9)
    assert people.tracks == ["a"] and people.last_frame_time("b") is None
    # Coming back, "b" starts afresh: a prediction only after 0.4 s of new history.
    returns = [people.push({"a": walker[index], "b": waver[index]}, index / 50) for index in range(80, 101)]
    assert ["b" in result for result in returns] == [False] * 20 + [True]
    people.forget("a")
    assert people.tracks == ["b"]


def test_tracks_beyond_the_cap_are_skipped_with_a_warning(tiny_predictor, walker, waver):
    people = MultiPersonPredictor(tiny_predictor, max_tracks=2, forget_after_seconds=0.2)
    offset = np.float32([0.0, 3.0, 0.0])
    with pytest.warns(TrackLimitWarning, match="max_tracks=2"):
        people.push({1: walker[0], 2: waver[0], 3: walker[0] + offset}, 0.0)
    assert people.tracks == [1, 2]
    for index in range(1, 12):  # track 2 leaves; after 0.2 s track 3 can be followed
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TrackLimitWarning)
            people.push({1: walker[index], 3: walker[index] + offset}, index / 50)
    assert people.tracks == [1, 3]


def test_a_bad_frame_of_one_person_refuses_the_whole_push(tiny_predictor, walker, waver):
    people = MultiPersonPredictor(tiny_predictor)
    people.push({1: walker[0], 2: waver[0]}, 0.0)
    with pytest.raises(ValueError, match=r"track 2: frame at t=0.02 s has shape \(15, 3\)"):
        people.push({1: walker[1], 2: waver[1, :15]}, 0.02)
    with pytest.raises(ValueError, match="track 3.*no earlier frame to fill them from"):
        people.push({1: walker[1], 3: np.where(np.arange(17)[:, None] == 4, np.nan, waver[1])}, 0.02)
    with pytest.raises(ValueError, match="timestamps must increase"):
        people.push({1: walker[1]}, 0.0)
    assert people.tracks == [1, 2]
    with pytest.warns(MissingJointsWarning):
        people.push({1: walker[1], 2: np.where(np.arange(17)[:, None] == 4, np.nan, waver[1])}, 0.02)
    results = [people.push({1: walker[index], 2: waver[index]}, index / 50) for index in range(2, 21)]
    assert set(results[-1]) == {1, 2}  # nothing refused above changed the tracks
    with pytest.raises(ValueError, match="forget_after_seconds"):
        MultiPersonPredictor(tiny_predictor, forget_after_seconds=0)
    with pytest.raises(ValueError, match="max_tracks"):
        MultiPersonPredictor(tiny_predictor, max_tracks=0)


def test_timestamps_in_another_unit_are_refused(tiny_predictor, walker):
    people = MultiPersonPredictor(tiny_predictor)  # seconds, but given nanoseconds
    for index in range(3):
        people.push({1: walker[index]}, T0_NS + index * 20_000_000)
    with pytest.raises(ValueError, match="timestamp_unit='ns'"):
        people.push({1: walker[3]}, T0_NS + 3 * 20_000_000)
