"""A model at a lower rate run under a protocol at a higher one (dmmgan.rates)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dmmgan.cli import main
from dmmgan.protocols import Protocol, get_protocol
from dmmgan.rates import RateAdapter

pytestmark = pytest.mark.usefixtures("single_thread")

DLOW_10FPS = RateAdapter(model=get_protocol("dlow-10fps"), target=get_protocol("dlow"))


def _motion(times: np.ndarray, function) -> np.ndarray:
    """``(1, T, 2, 3)``: two joints whose every coordinate follows ``function(seconds)``."""
    return np.broadcast_to(function(times)[None, :, None, None], (1, len(times), 2, 3)).copy()


@pytest.mark.parametrize("function, tolerance", [(lambda t: 0.3 + 1.2 * t, 1e-9),
                                                 (lambda t: 0.2 * np.sin(2.0 * t), 1e-3)])
def test_the_spline_recovers_motion_from_the_model_rate(function, tolerance) -> None:
    times = np.arange(-24, 101) / 50.0  # the dlow window, 0 = the last observed frame
    motion = _motion(times, function)
    history, future = motion[:, :25], motion[:, 25:]
    kept = future[:, None, 4::5]  # what a perfect 10 FPS model predicts: (1, 1, 20, 2, 3)
    upsampled = DLOW_10FPS.future(history, kept)
    assert upsampled.shape == (1, 1, 100, 2, 3)
    assert np.abs(upsampled[0, 0] - future[0]).max() < tolerance
    # The spline passes through its knots: the model's own frames come back exactly.
    assert np.allclose(upsampled[:, :, 4::5], kept, atol=1e-12)


def test_the_model_reads_every_fifth_frame_ending_at_the_last() -> None:
    history = np.arange(25.0)[None, :, None, None] * np.ones((2, 1, 3, 3))
    assert DLOW_10FPS.observed(history)[0, :, 0, 0].tolist() == [4, 9, 14, 19, 24]


def test_wrap_runs_a_model_protocol_predictor_under_the_target() -> None:
    calls = []

    def predict(observed: np.ndarray) -> np.ndarray:  # (B, 5, J, 3) -> (B, 50, 20, J, 3)
        calls.append(observed.shape)
        return np.repeat(observed[:, None, -1:], 50, axis=1).repeat(20, axis=2)

    history = np.random.default_rng(0).normal(size=(3, 25, 4, 3))
    predicted = DLOW_10FPS.wrap(predict)(history)
    assert calls == [(3, 5, 4, 3)]
    assert predicted.shape == (3, 50, 100, 4, 3)


@pytest.mark.parametrize("model, target, message", [
    (get_protocol("dmmgan"), get_protocol("dlow"), "N = 10 and 50 differ"),
    (Protocol(name="m", source_fps=50.0, frame_step=5, observed_frames=5, predicted_frames=10,
              num_samples=50), get_protocol("dlow"), "horizons 1 s and 2 s differ"),
    (Protocol(name="m", source_fps=50.0, frame_step=2, observed_frames=5, predicted_frames=50,
              num_samples=10), get_protocol("dmmgan"), "25 FPS does not divide 10 FPS"),
    (Protocol(name="m", source_fps=50.0, frame_step=5, observed_frames=10, predicted_frames=20,
              num_samples=50), get_protocol("dlow"), "longer history"),
])
def test_incompatible_protocols_are_refused(model, target, message) -> None:
    with pytest.raises(ValueError, match=message):
        RateAdapter(model=model, target=target)


def test_a_dlow_10fps_checkpoint_is_evaluated_under_dlow(tmp_path, tiny_config_path, capsys) -> None:
    run = tmp_path / "run"
    main(["train", "--data", "synthetic", "--protocol", "dlow-10fps", "--out", str(run),
          "--config", str(tiny_config_path)])
    report = tmp_path / "dlow.json"
    predictions = tmp_path / "dlow.npz"
    main(["evaluate", "--checkpoint", str(run / "best.pt"), "--data", "synthetic", "--protocol",
          "dlow", "--json", str(report), "--save-predictions", str(predictions), "--no-realism"])
    figures = json.loads(report.read_text())
    assert figures["protocol"] == "dlow" and figures["num_samples"] == 50
    with np.load(predictions) as saved:
        assert saved["predicted"].shape[1:3] == (50, 100)
        assert saved["observed"].shape[1] == 25
    with pytest.raises(SystemExit, match="cannot be evaluated under 'dmmgan'"):
        main(["evaluate", "--checkpoint", str(run / "best.pt"), "--data", "synthetic",
              "--protocol", "dmmgan", "--no-realism"])
