"""How fast is one prediction? Prints a JSON report of CPU latencies and throughputs.

    python benchmarks/latency.py [--checkpoint runs/demo/best.pt] [--repeats 200]

Measured, for each thread count of ``--threads``:

- ``predictor``: one ``Predictor.__call__`` (batch 1: N futures of pose and hip, T_pred frames
  ahead, input checks included), median and p99 in milliseconds;
- ``streaming_push``: one ``StreamingPredictor.push`` of a frame that completes a model frame
  and so triggers a prediction;
- ``torchscript`` and ``onnxruntime``: one forward of the exported generator at batch 1 (ONNX
  only where onnxruntime is installed);
- ``throughput``: predictions (histories) per second through ``Predictor.__call__`` at
  batches of 64 and 256.

Each latency is set beside the frame budget of the model's rate (100 ms at 10 FPS) as
``budget_ratio = median / budget``. Without ``--checkpoint`` an untrained model of the default
``ModelConfig`` for the protocol is timed: latency depends on the sizes, not on the weights.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from dmmgan.config import RunConfig
from dmmgan.export import export
from dmmgan.model import DMMGAN
from dmmgan.predict import Predictor
from dmmgan.protocols import get_protocol
from dmmgan.representation import Normalizer
from dmmgan.skeleton import H36M_17, H36M_17_TO_HUMANEVA_15, HUMANEVA_15
from dmmgan.streaming import StreamingPredictor
from dmmgan.synthetic import generate_synthetic_archive

WARMUP = 5


def untrained_predictor(protocol_name: str) -> Predictor:
    """A predictor of the default sizes with random weights and identity normalisation."""
    protocol = get_protocol(protocol_name)
    skeleton = HUMANEVA_15 if protocol_name == "humaneva" else H36M_17
    model = DMMGAN(RunConfig().resolved(protocol, skeleton).model).eval()
    pose_dim = (skeleton.num_joints - 1) * 3
    normalizer = Normalizer(pose_mean=np.zeros(pose_dim, np.float32),
                            pose_std=np.ones(pose_dim, np.float32),
                            hip_mean=np.zeros(3, np.float32), hip_std=np.ones(3, np.float32))
    return Predictor(model=model, normalizer=normalizer, protocol=protocol, skeleton=skeleton)


def timed(call: Callable[[], object], repeats: int) -> list[float]:
    """Wall-clock seconds of ``repeats`` calls, after a few untimed ones."""
    for _ in range(WARMUP):
        call()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return times


def summary(times: list[float], budget_ms: float) -> dict[str, float]:
    median = 1000 * statistics.median(times)
    return {"median_ms": round(median, 3), "p99_ms": round(1000 * float(np.percentile(times, 99)), 3),
            "budget_ratio": round(median / budget_ms, 4)}


def streaming_call(predictor: Predictor, motion: np.ndarray) -> Callable[[], object]:
    """A push that triggers a prediction each call: frames one model period apart."""
    stream = StreamingPredictor(predictor)
    period = 1.0 / predictor.protocol.fps
    state = {"index": 0}
    for _ in range(predictor.protocol.observed_frames - 1):
        stream.push(motion[state["index"] % len(motion)], state["index"] * period)
        state["index"] += 1

    def push() -> object:
        index = state["index"]
        state["index"] += 1
        prediction = stream.push(motion[index % len(motion)], index * period)
        assert prediction is not None
        return prediction

    return push


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", help="default: an untrained model of the default sizes")
    parser.add_argument("--protocol", default="dmmgan", help="without --checkpoint")
    parser.add_argument("--repeats", type=int, default=200, help="timed calls per latency")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args(argv)

    predictor = (Predictor.from_checkpoint(args.checkpoint) if args.checkpoint
                 else untrained_predictor(args.protocol))
    protocol = predictor.protocol
    budget_ms = 1000.0 / protocol.fps
    # A realistic motion at the model's rate (the values do not change the timings).
    source = generate_synthetic_archive(subjects=("S9",), sequences_per_subject=1, frames=600,
                                        fps=protocol.source_fps)
    motion = next(iter(source.values()))[::protocol.frame_step]
    if predictor.skeleton.num_joints == HUMANEVA_15.num_joints:
        motion = motion[:, list(H36M_17_TO_HUMANEVA_15)]
    history = motion[:protocol.observed_frames]
    starts = np.arange(256) % (len(motion) - protocol.observed_frames)
    batch = np.stack([motion[start:start + protocol.observed_frames] for start in starts])

    try:
        import onnxruntime
    except ImportError:
        onnxruntime = None
    with tempfile.TemporaryDirectory(prefix="dmmgan-latency-") as folder:
        scripted = torch.jit.load(str(export(predictor, Path(folder) / "model.pt", "torchscript")))
        onnx_bytes = (export(predictor, Path(folder) / "model.onnx", "onnx").read_bytes()
                      if onnxruntime else None)
    history_tensor = torch.from_numpy(np.ascontiguousarray(history[None]))

    results: dict[str, dict] = {}
    throughput: dict[str, dict] = {}
    for threads in args.threads:
        torch.set_num_threads(threads)
        key = f"{threads}_thread{'s' if threads > 1 else ''}"
        entry = {
            "predictor": summary(timed(lambda: predictor(history), args.repeats), budget_ms),
            "streaming_push": summary(timed(streaming_call(predictor, motion), args.repeats), budget_ms),
        }
        with torch.inference_mode():
            entry["torchscript"] = summary(timed(lambda: scripted(history_tensor), args.repeats),
                                           budget_ms)
        if onnx_bytes is not None:
            options = onnxruntime.SessionOptions()
            options.intra_op_num_threads, options.inter_op_num_threads = threads, 1
            session = onnxruntime.InferenceSession(onnx_bytes, options,
                                                   providers=["CPUExecutionProvider"])
            feed = {"history": history[None].astype(np.float32)}
            entry["onnxruntime"] = summary(timed(lambda: session.run(None, feed), args.repeats),
                                           budget_ms)
        results[key] = entry
        throughput[key] = {}
        for size in (64, 256):
            times = timed(lambda: predictor(batch[:size]), max(3, args.repeats // 20))
            throughput[key][f"batch_{size}"] = round(size / statistics.median(times), 1)

    report = {
        "model": {
            "checkpoint": args.checkpoint,
            "weights": "trained" if args.checkpoint else
                       "untrained, default ModelConfig (latency depends on sizes, not weights)",
            "protocol": protocol.name, "fps": protocol.fps,
            "observed_frames": protocol.observed_frames,
            "predicted_frames": protocol.predicted_frames,
            "horizon_seconds": protocol.predicted_frames / protocol.fps,
            "num_samples": protocol.num_samples,
            "parameters": sum(p.numel() for p in predictor.model.parameters()),
        },
        "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(),
                    "python": sys.version.split()[0], "torch": torch.__version__,
                    "onnxruntime": onnxruntime.__version__ if onnxruntime else None},
        "repeats": args.repeats,
        "note": "p99 of few repeats is close to the maximum; batch 1 unless stated",
        "frame_budget_ms": budget_ms,
        "latency": results,
        "throughput_predictions_per_second": throughput,
    }
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
