"""Pictures: the animation's frames, the summary grid, the metrics plot and their commands."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from matplotlib import animation
from PIL import Image

from dmmgan import viz
from dmmgan.cli import main
from dmmgan.viz import (ANIMATION_INCHES, METRICS_INCHES, PANEL_INCHES, grid_shape, load_reports,
                        plot_metrics, predict_scene, save_motion)


@pytest.fixture(scope="module")
def scene(tiny_predictor, synthetic_archive) -> viz.Scene:
    motion = synthetic_archive.sequences["S9/Walking 1"][100:225:5]  # 25 frames at 10 FPS
    return predict_scene(tiny_predictor, motion, "S9/Walking 1 from frame 100")


@pytest.fixture(scope="module")
def archive_path(synthetic_archive, tmp_path_factory) -> str:
    """A two-sequence flat archive (one train, one test sequence): quicker to load."""
    path = tmp_path_factory.mktemp("data") / "small.npz"
    np.savez(path, **{key: synthetic_archive.sequences[key] for key in ("S1/Walking 1", "S9/Walking 1")})
    return str(path)


def _report(ade: float, apd: float, slope: float) -> dict:
    horizons = {f"de@{s:g}s": slope * s for s in (0.5, 1.0, 1.5, 2.0)}
    return {"protocol": "dmmgan", "num_windows": 3, "metrics": {"apd": apd, "ade": ade, **horizons}}


def test_the_gif_has_one_frame_per_model_frame_at_the_models_rate(scene, tmp_path):
    path = save_motion(scene, tmp_path / "motion.gif", dpi=40)
    with Image.open(path) as image:
        assert image.n_frames == 5 + 20 == scene.num_frames
        assert image.size == (round(ANIMATION_INCHES[0] * 40), round(ANIMATION_INCHES[1] * 40))
        assert image.info["duration"] == 100  # 10 FPS
        image.seek(0)
        first = np.asarray(image.convert("RGB"))
        image.seek(image.n_frames - 1)
        last = np.asarray(image.convert("RGB"))
    assert (first != last).any() and (first < 100).any()  # something dark is drawn


def test_the_png_shows_every_sample_and_the_top_view(scene, tmp_path):
    assert grid_shape(12) == (3, 4)  # ground truth, 10 samples, top view
    path = save_motion(scene, tmp_path / "final.png", dpi=30)
    rows, columns = grid_shape(len(scene.predicted) + 2)
    with Image.open(path) as image:
        assert image.size == (round(columns * PANEL_INCHES * 30), round(rows * PANEL_INCHES * 30))
        pixels = np.asarray(image.convert("RGB")).astype(int)
    colours = {tuple(pixel) for pixel in pixels.reshape(-1, 3)[::7]}
    assert len(colours) > 50  # ten sample colours, black, greys: not a blank canvas


def test_mp4_needs_ffmpeg_and_other_suffixes_are_refused(scene, tmp_path, monkeypatch):
    with pytest.raises(ValueError, match=r"\.gif, \.mp4 or \.png"):
        save_motion(scene, tmp_path / "motion.avi")
    with monkeypatch.context() as patch:
        patch.setattr(animation.writers, "is_available", lambda name: False)
        with pytest.raises(ValueError, match="needs ffmpeg"):
            save_motion(scene, tmp_path / "motion.mp4")
    if shutil.which("ffmpeg") is None:
        pytest.skip("ffmpeg is not installed: writing a real .mp4 is not tested")
    assert save_motion(scene, tmp_path / "motion.mp4", dpi=40).stat().st_size > 0


def test_the_visualize_command_draws_a_window_or_a_sequence(tiny_checkpoint, archive_path,
                                                            tmp_path, capsys):
    command = ["visualize", "--checkpoint", str(tiny_checkpoint), "--data", archive_path]
    out = tmp_path / "window.png"
    main([*command, "--window", "3", "--out", str(out)])
    assert out.is_file() and f"wrote {out}" in capsys.readouterr().out
    gif = tmp_path / "sequence.gif"
    main([*command, "--key", "S9/Walking 1", "--start", "7", "--out", str(gif)])
    with Image.open(gif) as image:
        assert image.n_frames == 25
    for extra in (["--key", "S9/Dancing 1"], ["--key", "S9/Walking 1", "--start", "1450"],
                  ["--window", "100000"]):
        with pytest.raises(SystemExit):
            main([*command, "--out", str(out), *extra])
    assert "no sequence 'S9/Dancing 1'" in capsys.readouterr().err


def test_reports_of_evaluate_and_demo_are_read_and_plotted(tmp_path, capsys):
    evaluated = tmp_path / "dmmgan.json"
    evaluated.write_text(json.dumps({"method": "dmmgan", **_report(0.5, 2.0, 0.3)}))
    demo = tmp_path / "results.json"
    demo.write_text(json.dumps({"zero-velocity": _report(0.6, 0.0, 0.4),
                                "dmmgan": _report(0.55, 1.5, 0.35)}))
    reports = load_reports([evaluated, demo])
    assert list(reports) == ["dmmgan", "zero-velocity", "dmmgan (results)"]
    path = plot_metrics(reports, tmp_path / "plots" / "metrics.png", dpi=50)
    with Image.open(path) as image:
        assert image.size == (round(METRICS_INCHES[0] * 50), round(METRICS_INCHES[1] * 50))

    out = tmp_path / "cli.png"
    main(["plot-metrics", str(evaluated), str(demo), "--out", str(out)])
    with Image.open(out) as image:
        assert image.size == (round(METRICS_INCHES[0] * 100), round(METRICS_INCHES[1] * 100))
    (tmp_path / "other.json").write_text(json.dumps({"steps": 3}))
    with pytest.raises(SystemExit):
        main(["plot-metrics", str(tmp_path / "other.json"), "--out", str(out)])
    assert "holds no evaluation report" in capsys.readouterr().err


def test_evaluate_and_visualize_cut_validation_by_the_checkpoint_split(
        synthetic_archive, tiny_config_path, tmp_path, capsys):
    """A run that held subject S8 out for validation is evaluated and drawn on S8's windows,
    not on the tails of the default split, which it trained on."""
    from dmmgan.config import RunConfig
    from dmmgan.protocols import get_protocol
    from dmmgan.train import train
    from dmmgan.windows import SplitConfig, make_windows

    tiny_config_path.write_text(tiny_config_path.read_text()
                                + '\n[split]\nval_subjects = ["S8"]\nval_fraction = 0.0\n')
    protocol = get_protocol("dmmgan")
    best = train(RunConfig.from_file(tiny_config_path), archive=synthetic_archive,
                 protocol=protocol, out=tmp_path / "run", progress=False)
    held_out = make_windows(synthetic_archive, protocol, "val",
                            SplitConfig(val_subjects=("S8",), val_fraction=0.0))
    assert set(key.split("/")[0] for key in held_out.keys) == {"S8"}
    assert len(held_out) != len(make_windows(synthetic_archive, protocol, "val"))

    report = tmp_path / "val.json"
    main(["evaluate", "--checkpoint", str(best), "--data", "synthetic", "--split", "val",
          "--no-realism", "--json", str(report)])
    assert json.loads(report.read_text())["num_windows"] == len(held_out)
    assert "subject(s) S8 held out" in capsys.readouterr().out

    picture = tmp_path / "last.png"
    main(["visualize", "--checkpoint", str(best), "--data", "synthetic", "--split", "val",
          "--window", str(len(held_out) - 1), "--out", str(picture)])
    assert picture.is_file()
    with pytest.raises(SystemExit):  # one past the held-out subject's windows
        main(["visualize", "--checkpoint", str(best), "--data", "synthetic", "--split", "val",
              "--window", str(len(held_out)), "--out", str(picture)])
