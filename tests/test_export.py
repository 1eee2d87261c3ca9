"""Exported generators (TorchScript, ONNX) give the eager predictor's futures."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest
import torch

from dmmgan.cli import main
from dmmgan.export import export, onnx_session
from dmmgan.predict import Predictor
from dmmgan.protocols import get_protocol
from dmmgan.windows import make_windows

# torch.jit.load is deprecated in torch 2.13, but TorchScript is what this test loads.
pytestmark = pytest.mark.filterwarnings("ignore:`torch.jit.load` is deprecated:DeprecationWarning")

# Exported and eager outputs agree to float32 round-off (about 1e-6 m); the bound is 0.1 mm.
ATOL_METRES = 1e-4


@pytest.fixture(scope="module")
def histories(synthetic_archive) -> np.ndarray:
    """Three test histories ``(3, T_obs, 17, 3)``."""
    windows = make_windows(synthetic_archive, get_protocol("dmmgan"), "test")
    return windows.gather(np.array([0, 40, 80]))[:, :get_protocol("dmmgan").observed_frames]


@pytest.fixture(scope="module", params=["world", "facing", "mirror"])
def eager(request, tiny_predictor, tiny_facing_checkpoint, tiny_mirror_checkpoint) -> Predictor:
    """The tiny predictor in the world frame, one in each window's facing frame, and one
    that also averages each hip with its mirror image's (``hip_mirror``)."""
    if request.param == "world":
        return tiny_predictor
    return Predictor.from_checkpoint(tiny_facing_checkpoint if request.param == "facing"
                                     else tiny_mirror_checkpoint)


def test_torchscript_matches_the_eager_model_for_any_batch(eager, histories, tmp_path):
    path = export(eager, tmp_path / "model.pt", "torchscript")
    extra = {"dmmgan.json": ""}
    loaded = torch.jit.load(str(path), _extra_files=extra)
    description = json.loads(extra["dmmgan.json"])
    assert description["fps"] == 10 and description["input"]["shape"] == ["B", 5, 17, 3]
    assert description["skeleton"]["name"] == "h36m-17"
    expected = eager.predict_numpy(histories)
    with torch.inference_mode():
        for batch in (histories, histories[:1]):
            joints = loaded(torch.from_numpy(batch)).numpy()
            assert joints.shape == (len(batch), 10, 20, 17, 3)
            np.testing.assert_allclose(joints, expected[:len(batch)], atol=ATOL_METRES, rtol=0)


@pytest.mark.skipif(importlib.util.find_spec("onnxruntime") is None
                    or importlib.util.find_spec("onnx") is None,
                    reason="onnx and onnxruntime are not installed (pip install 'dmmgan[export]')")
def test_onnx_matches_the_eager_model_for_any_batch(eager, histories, tmp_path):
    import onnx
    import onnxruntime

    path = export(eager, tmp_path / "model.onnx", "onnx")
    metadata = {entry.key: entry.value for entry in onnx.load(str(path)).metadata_props}
    assert json.loads(metadata["dmmgan"])["output"]["shape"] == ["B", 10, 20, 17, 3]
    expected = eager.predict_numpy(histories)
    plain = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    for session in (plain, onnx_session(path)):  # onnx_session: all graph optimisations
        assert [i.name for i in session.get_inputs()] == ["history"]
        for batch in (histories, histories[:1]):
            (joints,) = session.run(None, {"history": batch.astype(np.float32)})
            np.testing.assert_allclose(joints, expected[:len(batch)], atol=ATOL_METRES, rtol=0)
    with pytest.raises(ValueError, match="num_threads"):
        onnx_session(path, num_threads=0)


@pytest.mark.skipif(importlib.util.find_spec("onnxruntime") is None
                    or importlib.util.find_spec("onnx") is None,
                    reason="onnx and onnxruntime are not installed (pip install 'dmmgan[export]')")
def test_an_onnx_file_of_a_fixed_batch_gives_the_same_futures(eager, histories, tmp_path):
    import onnx
    import onnxruntime

    path = export(eager, tmp_path / "one.onnx", "onnx", batch=1)
    model = onnx.load(str(path))
    metadata = {entry.key: entry.value for entry in model.metadata_props}
    assert json.loads(metadata["dmmgan"])["input"]["shape"] == [1, 5, 17, 3]
    assert [d.dim_value for d in model.graph.input[0].type.tensor_type.shape.dim] == [1, 5, 17, 3]
    session = onnx_session(path)
    (joints,) = session.run(None, {"history": histories[:1].astype(np.float32)})
    np.testing.assert_allclose(joints, eager.predict_numpy(histories[:1]), atol=ATOL_METRES, rtol=0)
    with pytest.raises(onnxruntime.capi.onnxruntime_pybind11_state.InvalidArgument):
        session.run(None, {"history": histories.astype(np.float32)})  # 3 histories, not 1
    for wrong, message in ((0, "positive integer"), (2.0, "positive integer")):
        with pytest.raises(ValueError, match=message):
            export(eager, tmp_path / "bad.onnx", "onnx", batch=wrong)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="only an ONNX file can fix its batch"):
        export(eager, tmp_path / "model.pt", "torchscript", batch=1)


def test_the_export_command_writes_the_file(tiny_checkpoint, tmp_path, capsys):
    out = tmp_path / "deploy" / "model.pt"
    main(["export", "--checkpoint", str(tiny_checkpoint), "--format", "torchscript", "--out", str(out)])
    assert out.is_file() and "history (B, 5, 17, 3) -> joints (B, 10, 20, 17, 3)" in capsys.readouterr().out
    if importlib.util.find_spec("onnx") is not None:
        one = tmp_path / "deploy" / "one.onnx"
        main(["export", "--checkpoint", str(tiny_checkpoint), "--format", "onnx", "--batch", "1",
              "--out", str(one)])
        assert one.is_file() and "history (1, 5, 17, 3) -> joints (1, 10, 20, 17, 3)" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["export", "--checkpoint", str(tiny_checkpoint), "--format", "tflite", "--out", str(out)])
    with pytest.raises(ValueError, match="unknown export format"):
        export(None, out, "tflite")  # type: ignore[arg-type]


def test_export_never_replaces_a_file_without_force(tiny_checkpoint, tmp_path, capsys):
    checkpoint = tmp_path / "best.pt"
    checkpoint.write_bytes(tiny_checkpoint.read_bytes())
    before = checkpoint.read_bytes()
    # --out naming the checkpoint itself would destroy the trained model.
    with pytest.raises(SystemExit) as exit_info:
        main(["export", "--checkpoint", str(checkpoint), "--format", "torchscript", "--out", str(checkpoint)])
    assert exit_info.value.code == 1 and "--force" in capsys.readouterr().err
    assert checkpoint.read_bytes() == before
    out = tmp_path / "model.pt"
    out.write_text("an older export")
    with pytest.raises(SystemExit):
        main(["export", "--checkpoint", str(checkpoint), "--format", "torchscript", "--out", str(out)])
    assert out.read_text() == "an older export"
    main(["export", "--checkpoint", str(checkpoint), "--format", "torchscript", "--out", str(out), "--force"])
    assert torch.jit.load(str(out)) is not None
    assert [path.name for path in tmp_path.iterdir() if path.name.endswith(".partial")] == []
