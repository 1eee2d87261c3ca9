"""predict_archive and `dmmgan predict`: the futures of every window of a recording."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from dmmgan.cli import main
from dmmgan.data import DataError, MotionArchive, load_archive
from dmmgan.futures import ground_truth, predict_archive, save_futures, window_ends
from dmmgan.protocols import get_protocol
from dmmgan.windows import make_windows

DMMGAN = get_protocol("dmmgan")


@pytest.fixture(scope="module")
def small_archive(synthetic_archive) -> MotionArchive:
    """Two 50 Hz sequences of 6 s and 3.02 s."""
    return MotionArchive(sequences={"S9/Walking 1": synthetic_archive.sequences["S9/Walking 1"][:300],
                                    "S11/Waving 1": synthetic_archive.sequences["S11/Waving 1"][:152]},
                         fps=50.0, skeleton=synthetic_archive.skeleton, source="small")


@pytest.fixture
def archive_path(small_archive, tmp_path) -> str:
    path = tmp_path / "recording.npz"
    np.savez(path, **small_archive.sequences)
    return str(path)


def test_window_ends_tile_the_recording_from_the_first_whole_history():
    # 0.4 s of history at 50 Hz: 20 frames behind the last one; a window every 0.5 s.
    np.testing.assert_array_equal(window_ends(100, 50.0, DMMGAN), [20, 45, 70, 95])
    np.testing.assert_array_equal(window_ends(100, 50.0, DMMGAN, every=1.0), [20, 70])
    np.testing.assert_array_equal(window_ends(100, 50.0, DMMGAN, at=1.0), [50])
    np.testing.assert_array_equal(window_ends(100, 50.0, DMMGAN, at=1.011), [50])  # at or before
    assert len(window_ends(100, 50.0, DMMGAN, at=0.3)) == 0  # too little history
    assert len(window_ends(100, 50.0, DMMGAN, at=2.0)) == 0  # past the last frame (1.98 s)
    assert len(window_ends(20, 50.0, DMMGAN)) == 0
    # 24 FPS: 0.4 s is 9.6 frames, so the first window ends at frame 10 (0.417 s).
    np.testing.assert_array_equal(window_ends(48, 24.0, DMMGAN), [10, 22, 34, 46])
    with pytest.raises(ValueError, match="every must be a positive"):
        window_ends(100, 50.0, DMMGAN, every=0.0)
    with pytest.raises(ValueError, match="not both"):
        window_ends(100, 50.0, DMMGAN, every=1.0, at=1.0)


def test_the_windows_are_the_test_windows_and_their_futures_the_predictors(
        tiny_predictor, small_archive):
    futures = predict_archive(tiny_predictor, small_archive, keys=["S9/Walking 1"])
    windows = make_windows(small_archive, DMMGAN, "test")
    walking = [index for index, key in enumerate(windows.keys) if key == "S9/Walking 1"]
    # Test windows need the 2 s of truth after them; these go on to the recording's end.
    assert len(futures) == 12 > len(walking)
    np.testing.assert_allclose(futures.observed[:len(walking)],
                               windows.gather(np.array(walking))[:, :DMMGAN.observed_frames], atol=1e-6)
    np.testing.assert_allclose(futures.times, (20 + 25 * np.arange(12)) / 50)
    np.testing.assert_allclose(futures.start_times, futures.times - 0.4)
    assert futures.predicted.shape == (12, 10, 20, 17, 3)
    np.testing.assert_allclose(futures.predicted, tiny_predictor(futures.observed).joints, atol=1e-6)


def test_a_30hz_recording_is_resampled_to_the_models_rate(tiny_predictor, small_archive):
    times30 = np.arange(0, 5.9, 1 / 30)
    walk = small_archive.sequences["S9/Walking 1"]
    flat = walk.reshape(len(walk), -1)
    at30 = np.stack([np.interp(times30, np.arange(len(walk)) / 50, column) for column in flat.T],
                    -1).reshape(len(times30), 17, 3).astype(np.float32)
    archive = MotionArchive(sequences={"S9/Walking 1": at30}, fps=30.0,
                            skeleton=small_archive.skeleton, source="30 Hz")
    futures = predict_archive(tiny_predictor, archive, at=2.0)
    assert futures.keys == ["S9/Walking 1"] and futures.times[0] == pytest.approx(2.0)
    # 10 FPS from 30 Hz: every third frame, ending at frame 60 (2.0 s).
    np.testing.assert_allclose(futures.observed[0], at30[48:61:3], atol=1e-6)
    np.testing.assert_allclose(futures.observed[0], walk[80:101:5], atol=2e-3)


def test_smoothed_futures_are_the_predictors_of_the_recordings_frames(tiny_predictor, small_archive):
    walk = small_archive.sequences["S9/Walking 1"]
    noisy = walk + np.random.default_rng(0).normal(0, 0.02, walk.shape).astype(np.float32)
    archive = MotionArchive(sequences={"S9/Walking 1": noisy}, fps=50.0,
                            skeleton=small_archive.skeleton, source="jittery")
    futures = predict_archive(tiny_predictor, archive, every=1.0, smoothing=0.4)
    # The first window ends at 0.4 s, with no frame before 0 s; the others reach 0.2 s further back.
    assert futures.times.tolist() == pytest.approx([0.4, 1.4, 2.4, 3.4, 4.4, 5.4])
    for index, end in [(0, 20), (3, 170)]:
        expected = tiny_predictor(noisy[max(end - 30, 0):end + 1], fps=50, smoothing=0.4)
        np.testing.assert_allclose(futures.predicted[index], expected.joints, atol=1e-4)  # float32 in between
    plain = predict_archive(tiny_predictor, archive, every=1.0)
    np.testing.assert_allclose(plain.observed[3], noisy[150:171:5], atol=1e-6)
    assert np.abs(futures.observed - plain.observed).max() > 0.005
    with pytest.raises(ValueError, match="smoothing must be a positive number"):
        predict_archive(tiny_predictor, archive, every=1.0, smoothing=float("nan"))


def test_no_window_is_a_clear_error(tiny_predictor, small_archive):
    with pytest.raises(DataError, match=r"no window at 9 s .* the sequences last 'S9/Walking 1' 5.98 s"):
        predict_archive(tiny_predictor, small_archive, at=9.0)
    with pytest.raises(DataError, match="no sequence 'S1/Walking 1'"):
        predict_archive(tiny_predictor, small_archive, keys=["S1/Walking 1"])


def test_the_ground_truth_is_there_until_the_recording_ends(small_archive, synthetic_archive):
    truth = ground_truth(small_archive, "S9/Walking 1", 1.4, DMMGAN)
    np.testing.assert_allclose(truth, small_archive.sequences["S9/Walking 1"][75:171:5], atol=1e-6)
    assert ground_truth(small_archive, "S9/Walking 1", 4.0, DMMGAN) is None  # ends at 5.98 s


def test_dmmgan_predict_writes_the_futures_and_draws_a_window(tiny_checkpoint, tiny_predictor,
                                                               archive_path, tmp_path, capsys):
    out, gif = tmp_path / "out" / "futures.npz", tmp_path / "window.gif"
    main(["predict", archive_path, "--checkpoint", str(tiny_checkpoint), "--out", str(out),
          "--every", "1", "--gif", str(gif)])
    assert "wrote" in capsys.readouterr().out
    with np.load(out) as saved:  # no pickle needed
        assert sorted(saved.files) == ["fps", "keys", "observed", "predicted", "protocol",
                                       "source_fps", "start_times", "times"]
        # 6 s: windows ending at 0.4, 1.4, ... 5.4 s; 3.02 s: at 0.4, 1.4, 2.4 s.
        assert list(saved["keys"]) == ["S9/Walking 1"] * 6 + ["S11/Waving 1"] * 3
        np.testing.assert_allclose(saved["times"], [0.4, 1.4, 2.4, 3.4, 4.4, 5.4, 0.4, 1.4, 2.4])
        assert saved["predicted"].shape == (9, 10, 20, 17, 3)
        np.testing.assert_allclose(saved["predicted"], tiny_predictor(saved["observed"]).joints,
                                   atol=1e-6)
        assert json.loads(str(saved["protocol"]))["name"] == "dmmgan"
        assert float(saved["source_fps"]) == 50.0 and float(saved["fps"]) == 10.0
    assert [path.name for path in out.parent.iterdir()] == ["futures.npz"]  # no partial file
    with Image.open(gif) as image:
        assert image.n_frames == 25


def test_dmmgan_predict_smooths_with_smoothing(tiny_checkpoint, tiny_predictor, archive_path,
                                              tmp_path):
    out = tmp_path / "smoothed.npz"
    main(["predict", archive_path, "--checkpoint", str(tiny_checkpoint), "--out", str(out),
          "--every", "1", "--key", "S9/Walking 1", "--smoothing", "0.4"])
    expected = predict_archive(tiny_predictor, load_archive(archive_path), every=1.0,
                               keys=["S9/Walking 1"], smoothing=0.4)
    with np.load(out) as saved:
        np.testing.assert_allclose(saved["observed"], expected.observed, atol=1e-6)
        np.testing.assert_allclose(saved["predicted"], expected.predicted, atol=1e-6)


def test_dmmgan_predict_at_the_end_draws_without_ground_truth(tiny_checkpoint, archive_path,
                                                              tmp_path, capsys):
    out, gif = tmp_path / "futures.npz", tmp_path / "end.gif"
    main(["predict", archive_path, "--checkpoint", str(tiny_checkpoint), "--out", str(out),
          "--at", "5.9", "--key", "S9/Walking 1", "--gif", str(gif)])
    with np.load(out) as saved:
        assert saved["times"].tolist() == [5.9]
    with Image.open(gif) as image:
        assert image.n_frames == 25
    with pytest.raises(SystemExit) as exit_:
        main(["predict", archive_path, "--checkpoint", str(tiny_checkpoint), "--out", str(out),
              "--at", "5.9", "--key", "S9/Walking 1", "--gif", str(tmp_path / "end.png")])
    assert exit_.value.code == 1 and "ground truth" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:
        main(["predict", archive_path, "--checkpoint", str(tiny_checkpoint), "--out", str(out),
              "--at", "1", "--every", "1"])
    assert exit_.value.code == 2  # argparse: not both


def test_save_futures_refuses_other_suffixes(tiny_predictor, small_archive, tmp_path):
    futures = predict_archive(tiny_predictor, small_archive, at=1.0)
    with pytest.raises(ValueError, match="an .npz file"):
        save_futures(futures, tmp_path / "futures.npy")
