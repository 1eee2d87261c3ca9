"""Does fixing an ONNX file's batch size make a batch-1 call faster? Prints one JSON object.

    .venv/bin/python benchmarks/onnx_batch.py runs/NAME/best.pt [--rounds 10] [--repeats 50]

Exports the checkpoint twice, with a free batch and with ``batch=1`` (``dmmgan export
--batch 1``), checks that both give the same futures, counts the nodes of each graph after
ONNX Runtime's optimisation, and times one call of each (1 thread, ``onnx_session``) in
interleaved rounds, so that both see the same load; ``ratio`` is free / fixed (above 1: the
fixed batch is faster).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import onnx
import onnxruntime

from dmmgan.data import load_archive
from dmmgan.export import export, onnx_session
from dmmgan.predict import Predictor


def optimised_nodes(path: Path) -> int:
    """The node count of ``path``'s graph after ONNX Runtime's optimisations."""
    options = onnxruntime.SessionOptions()
    options.graph_optimization_level = onnxruntime.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.optimized_model_filepath = str(path.with_suffix(".optimised.onnx"))
    options.log_severity_level = 3  # no warning about hardware-specific optimisations
    onnxruntime.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    return len(onnx.load(options.optimized_model_filepath).graph.node)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=50)
    args = parser.parse_args()
    predictor = Predictor.from_checkpoint(args.checkpoint)
    protocol = predictor.protocol
    motion = next(iter(load_archive("synthetic").sequences.values()))[::protocol.frame_step]
    history = {"history": motion[None, 20:20 + protocol.observed_frames].astype(np.float32)}
    with tempfile.TemporaryDirectory(prefix="dmmgan-onnx-") as folder:
        paths = {"free": export(predictor, Path(folder) / "free.onnx", "onnx"),
                 "fixed": export(predictor, Path(folder) / "fixed.onnx", "onnx", batch=1)}
        nodes = {name: optimised_nodes(path) for name, path in paths.items()}
        sessions = {name: onnx_session(path) for name, path in paths.items()}
    futures = {name: session.run(None, history)[0] for name, session in sessions.items()}
    times: dict[str, list[float]] = {name: [] for name in sessions}
    for _ in range(args.rounds):
        for name, session in sessions.items():
            for _ in range(args.repeats):
                start = time.perf_counter()
                session.run(None, history)
                times[name].append(time.perf_counter() - start)
    medians = {name: float(np.median(values)) * 1e3 for name, values in times.items()}
    print(json.dumps({
        "checkpoint": args.checkpoint, "onnxruntime": onnxruntime.__version__,
        "max_difference_m": float(np.abs(futures["free"] - futures["fixed"]).max()),
        "optimised_nodes": nodes, "median_ms": {k: round(v, 3) for k, v in medians.items()},
        "ratio": round(medians["free"] / medians["fixed"], 3),
        "calls": args.rounds * args.repeats}))


if __name__ == "__main__":
    main()
