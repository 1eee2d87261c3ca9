"""Exporting a trained predictor for deployment: TorchScript or ONNX.

Both formats hold :class:`GlobalGenerator`: the global history ``(B, T_obs, J, 3)`` in metres
in, the global joints of the ``N`` futures ``(B, N, T_pred, J, 3)`` out, the normalisation
baked in as buffers. The batch size is free (an ONNX file may fix it instead, ``batch=``:
ONNX Runtime then folds the shape arithmetic away, which makes a batch-1 call faster);
``T_obs`` and ``J`` are fixed. Nothing else of
:class:`~dmmgan.predict.Predictor` comes along: no input checks and no filling of missing
joints, so feed it clean histories at the model's rate. Its input is float32: for world
coordinates far from the origin (UTM, about 5e6 m, where float32 steps are 0.5 m) subtract an
origin in float64 first (e.g. the last observed hip) and add it back to the output, as
:class:`~dmmgan.predict.Predictor` does. The model's time loops are unrolled
by tracing (``T_pred`` is fixed too).

A JSON description (protocol, skeleton, shapes) travels with each file: TorchScript's
``dmmgan.json`` extra file, ONNX's ``dmmgan`` metadata entry.

- TorchScript: ``torch.jit.load(path)(history)``. torch (2.13) marks TorchScript deprecated in
  favour of ``torch.export``; it still works, but ONNX is the longer-lived format.
- ONNX (opset 17, input ``history``, output ``joints``): exported by torch's TorchScript-based
  exporter (``dynamo=False``), which needs no ``onnxscript``; writing the metadata needs the
  ``onnx`` package and running the file ``onnxruntime``: ``pip install 'dmmgan[export]'``.
  :func:`onnx_session` opens it with the settings it was timed with (one thread for one
  history, sequential execution, all graph optimisations).

Both exporters are deprecated upstream, deliberately used here, so their deprecation notices
are silenced during :func:`export`.
"""

from __future__ import annotations

import copy
import json
import os
import warnings
from pathlib import Path
from typing import Any

import torch
from torch import nn

from dmmgan import __version__
from dmmgan.predict import Predictor, decode_future, encode_history
from dmmgan.representation import model_frame, turned

FORMATS = ("torchscript", "onnx")
ONNX_OPSET = 17
_STATS = ("pose_mean", "pose_std", "hip_mean", "hip_std")


class GlobalGenerator(nn.Module):
    """The generator between global coordinates: ``history (B, T_obs, J, 3)`` ->
    ``joints (B, N, T_pred, J, 3)``, metres, z up. Holds a copy of the predictor's model."""

    def __init__(self, predictor: Predictor) -> None:
        super().__init__()
        self.model = copy.deepcopy(predictor.model).cpu().eval()
        for name in _STATS:
            self.register_buffer(name, predictor.stats[name].detach().cpu().clone())
        self.facing_hips = predictor.facing_hips  # (left, right) or None: Predictor.to_model_frame

    def forward(self, history: torch.Tensor) -> torch.Tensor:
        stats = {name: getattr(self, name) for name in _STATS}
        history, turn = model_frame(history, self.facing_hips)
        pose, hip = self.model(*encode_history(history, stats))
        joints = decode_future(pose, hip, history[:, -1, 0], stats)
        return joints if turn is None else turned(joints, turn, back=True)


def describe(predictor: Predictor, batch: int | None = None) -> dict[str, Any]:
    """The JSON description stored with an exported file (of a fixed ``batch``, or a free
    one ``B``)."""
    protocol = predictor.protocol
    joints = predictor.skeleton.num_joints
    size = "B" if batch is None else batch
    return {
        "dmmgan_version": __version__,
        "protocol": protocol.to_dict(),
        "fps": protocol.fps,
        "skeleton": predictor.skeleton.to_dict(),
        "input": {"name": "history", "shape": [size, protocol.observed_frames, joints, 3],
                  "meaning": "global joint positions, metres, z up, at fps"},
        "output": {"name": "joints",
                   "shape": [size, predictor.num_samples, protocol.predicted_frames, joints, 3],
                   "meaning": "global joint positions of N futures, frame k at (k + 1) / fps "
                              "seconds after the last observed frame"},
    }


def export(predictor: Predictor, path: str | Path, format: str, *, overwrite: bool = False,
           batch: int | None = None) -> Path:
    """Write ``predictor``'s generator to ``path`` as ``format`` (``"torchscript"`` or
    ``"onnx"``); returns the path. ``batch`` fixes an ONNX file's batch size (``None``: free).
    An existing file is an error unless ``overwrite``; the file is written beside ``path`` and
    renamed into place, so a failed export leaves nothing half written and replaces nothing."""
    if format not in FORMATS:
        raise ValueError(f"unknown export format {format!r}; valid: {', '.join(FORMATS)}")
    if batch is not None:
        if format != "onnx":
            raise ValueError("only an ONNX file can fix its batch size; a TorchScript file "
                             "takes any batch")
        if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
            raise ValueError(f"batch must be a positive integer, got {batch!r}")
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{str(path)!r} already exists; choose another --out, or pass "
                              "--force to replace it")
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.partial")
    try:
        _write(predictor, partial, format, batch)
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)
    return path


def _write(predictor: Predictor, path: Path, format: str, batch: int | None) -> None:
    module = GlobalGenerator(predictor)
    protocol = predictor.protocol
    # A free batch is traced at 2, not 1, so that nothing specialises on a batch of one.
    example = torch.zeros(batch or 2, protocol.observed_frames, predictor.skeleton.num_joints, 3)
    description = json.dumps(describe(predictor, batch))
    with warnings.catch_warnings():
        # The model's shape checks become constants of the trace: true for any batch size.
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        warnings.simplefilter("ignore", DeprecationWarning)
        if format == "torchscript":
            with torch.no_grad():
                traced = torch.jit.trace(module, example)
            torch.jit.save(traced, str(path), _extra_files={"dmmgan.json": description})
        else:
            _export_onnx(module, example, path, description, free_batch=batch is None)


def _export_onnx(module: nn.Module, example: torch.Tensor, path: Path, description: str, *,
                 free_batch: bool) -> None:
    try:
        import onnx
    except ImportError as error:
        raise ValueError("ONNX export needs the onnx package: pip install 'dmmgan[export]'") from error
    torch.onnx.export(module, (example,), str(path), dynamo=False, opset_version=ONNX_OPSET,
                      input_names=["history"], output_names=["joints"],
                      dynamic_axes={"history": {0: "batch"}, "joints": {0: "batch"}} if free_batch else None)
    model = onnx.load(str(path))
    entry = model.metadata_props.add()
    entry.key, entry.value = "dmmgan", description
    onnx.save(model, str(path))


def onnx_session(path: str | Path, *, num_threads: int = 1):
    """An ``onnxruntime.InferenceSession`` for an exported ONNX file, set up for low latency:
    ``num_threads`` intra-op threads (one suits batch 1: the graph is a long chain of small
    operations, which more threads only synchronise), sequential execution, every graph
    optimisation, no spinning threads. ``session.run(None, {"history": (B, T_obs, J, 3)
    float32})[0]`` is ``joints (B, N, T_pred, J, 3)``."""
    try:
        import onnxruntime
    except ImportError as error:
        raise ValueError("running ONNX needs onnxruntime: pip install 'dmmgan[export]'") from error
    if isinstance(num_threads, bool) or not isinstance(num_threads, int) or num_threads < 1:
        raise ValueError(f"num_threads must be a positive integer, got {num_threads!r}")
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads, options.inter_op_num_threads = num_threads, 1
    options.execution_mode = onnxruntime.ExecutionMode.ORT_SEQUENTIAL
    options.graph_optimization_level = onnxruntime.GraphOptimizationLevel.ORT_ENABLE_ALL
    # Idle threads that spin steal the core from whatever else runs (another process, the
    # caller's own threads), which on a busy machine costs more than it saves.
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    return onnxruntime.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
