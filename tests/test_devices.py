"""--device and --precision: device choice, clear errors, and bfloat16 autocast on the CPU."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from dmmgan.checkpoint import load_checkpoint
from dmmgan.cli import main
from dmmgan.config import RunConfig
from dmmgan.devices import autocast, resolve_device
from dmmgan.evaluate import evaluate
from dmmgan.predict import Predictor
from dmmgan.protocols import get_protocol
from dmmgan.train import train
from dmmgan.windows import make_windows

pytestmark = pytest.mark.usefixtures("single_thread")


def test_devices_resolve_or_say_why_not(monkeypatch):
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device(torch.device("cpu")) == torch.device("cpu")
    with pytest.raises(ValueError, match="unknown device 'gpu'"):
        resolve_device("gpu")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("auto") == torch.device("cpu")
    with pytest.raises(ValueError, match="'cuda' was asked for, but .*--device cpu"):
        resolve_device("cuda")
    with pytest.raises(ValueError, match="'cuda:1' was asked for"):
        resolve_device("cuda:1")
    with pytest.raises(ValueError, match="unknown precision 'fp16'"):
        autocast(torch.device("cpu"), "fp16")


def test_cli_refuses_a_missing_gpu_before_any_work(monkeypatch, capsys, tmp_path):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(SystemExit) as raised:
        main(["train", "--out", str(tmp_path / "run"), "--device", "cuda", "--steps", "1"])
    assert raised.value.code == 1
    assert "'cuda' was asked for" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_predictor_takes_a_device(tiny_checkpoint):
    predictor = Predictor.from_checkpoint(tiny_checkpoint, device="auto")
    assert predictor.device.type == ("cuda" if torch.cuda.is_available() else "cpu")
    assert all(value.device.type == predictor.device.type for value in predictor.stats.values())


def test_bf16_autocast_trains_and_evaluates_close_to_fp32(tmp_path, tiny_config_path, synthetic_archive):
    """bfloat16 on the CPU runs the same steps and evaluation, a few per cent off fp32's."""
    protocol = get_protocol("dmmgan")
    runs = {}
    for precision in ("fp32", "bf16"):
        config = RunConfig.from_file(tiny_config_path)
        config.train.steps = 3
        config.train.multimodal_pool, config.train.pose_prior_poses = 2000, 1000
        runs[precision] = train(config, archive=synthetic_archive, protocol=protocol,
                                out=tmp_path / precision, progress=False, precision=precision)
    assert load_checkpoint(runs["bf16"])["state"]["precision"] == "bf16"
    fp32, bf16 = (load_checkpoint(runs[name])["model"] for name in ("fp32", "bf16"))
    assert all(value.dtype == torch.float32 for value in bf16.values())  # weights stay float32
    assert any(not torch.equal(fp32[name], bf16[name]) for name in fp32)
    # Step 1 starts from the same weights: its losses differ by bfloat16's rounding only.
    first = {name: json.loads((tmp_path / name / "metrics.jsonl").read_text().splitlines()[0])
             for name in runs}
    for term in ("best", "hip", "teacher", "bone", "critic", "penalty"):
        assert first["bf16"][term] == pytest.approx(first["fp32"][term], rel=0.05, abs=1e-3), term

    windows = make_windows(synthetic_archive, protocol, "test")
    predictor = Predictor.from_checkpoint(runs["fp32"])
    exact = evaluate(predictor.predict_numpy, windows, progress=False)["metrics"]

    def predict_bf16(observed: np.ndarray) -> np.ndarray:
        with autocast(torch.device("cpu"), "bf16"):
            return predictor.predict_numpy(observed)

    rounded = evaluate(predict_bf16, windows, progress=False)["metrics"]
    for name in ("ade", "fde", "ade_hip", "fde_hip", "apd"):
        assert rounded[name] == pytest.approx(exact[name], rel=0.05), name
    assert rounded["ade"] != exact["ade"]  # bfloat16 did run


def test_a_facing_model_predicts_under_bf16_autocast(tiny_facing_checkpoint, synthetic_archive):
    """The facing frame's turn back is a product too: under autocast it rounds to bfloat16,
    and the futures still come back as float32 NumPy arrays near fp32's."""
    windows = make_windows(synthetic_archive, get_protocol("dmmgan"), "test")
    observed = windows.gather(np.arange(8))[:, :windows.protocol.observed_frames]
    predictor = Predictor.from_checkpoint(tiny_facing_checkpoint)
    exact = predictor.predict_numpy(observed)
    with autocast(torch.device("cpu"), "bf16"):
        rounded = predictor.predict_numpy(observed)
    assert rounded.dtype == exact.dtype == np.float64 and np.isfinite(rounded).all()
    offset = np.linalg.norm(rounded - exact, axis=-1)  # (B, N, T, J) metres
    assert 0 < offset.mean() < 0.1  # rounded (bfloat16 did run), and far under a body's size
