"""How fast is one prediction? Prints a JSON report of CPU latencies and throughputs.

    python benchmarks/latency.py [--checkpoint runs/demo/best.pt] [--baseline ../main/src]
                                 [--baseline-checkpoint runs/OTHER/best.pt]
                                 [--baseline-hip-mirror on|off]
                                 [--repeats 200] [--rounds 5] [--no-busy] [--no-throughput]

Every figure is measured in a worker process started for the code under test (this checkout's
``src``), and, with ``--baseline``, in a second worker for other code (another checkout's
``src``, e.g. the ``main`` branch). The workers take turns, ``--rounds`` times for each figure,
so both see the same load on a shared machine (``--baseline-checkpoint`` gives the second
worker another checkpoint, to time two models side by side; ``--baseline-hip-mirror`` turns its
predictor's ``hip_mirror`` on or off, to time what averaging the hip with its mirror costs); a figure is the median over all its calls,
and ``ratio`` is baseline / current (above 1: the current code is faster). The workers run
without ``OMP_NUM_THREADS``, so "default" means torch's own thread count.

Measured (batch 1 unless stated):

- ``predictor``: one ``Predictor.__call__`` (N futures of pose and hip, T_pred frames ahead,
  input checks included), at the default settings and at 1 thread
  (``torch.set_num_threads(1)``);
- ``streaming_push``: one ``StreamingPredictor.push`` of a frame that completes a model
  frame and so triggers a prediction (1 thread);
- ``torchscript`` and ``onnxruntime``: one forward of the exported generator (1 thread; ONNX
  only where onnxruntime is installed, with ``dmmgan.export.onnx_session`` where the code has
  it); ``onnxruntime_batch_1``: the same of an ONNX file whose batch is fixed at 1
  (``export(..., batch=1)``, where the code has it);
- ``busy``: ``predictor`` at the default settings and at 1 thread while another process
  keeps one core busy (a Python busy loop), unless ``--no-busy``;
- ``throughput``: histories per second through ``Predictor.predict_numpy`` (the path of
  ``dmmgan evaluate``) at batches of 64 (its default ``--batch-size``), 256 and 1024, at torch's
  default thread count.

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
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

SOURCE = Path(__file__).resolve().parent.parent / "src"
WARMUP = 3
LATENCIES = ("predictor_default", "predictor_1_thread", "streaming_push", "torchscript",
             "onnxruntime", "onnxruntime_batch_1")
BATCHES = (64, 256, 1024)


# --- the worker: one process, one version of the code -------------------------------------

class Worker:
    """What one worker times. Its calls use only what every version of dmmgan has."""

    def __init__(self, checkpoint: str | None, protocol_name: str,
                 hip_mirror: str | None = None) -> None:
        import torch

        from dmmgan.export import export
        from dmmgan.predict import Predictor
        from dmmgan.synthetic import generate_synthetic_archive

        self.torch = torch
        self.default_threads = torch.get_num_threads()
        # hip_mirror is passed only when asked for: older code has no such argument.
        options = {} if hip_mirror is None else {"hip_mirror": hip_mirror == "on"}
        self.predictor = (Predictor.from_checkpoint(checkpoint, **options) if checkpoint
                          else untrained_predictor(protocol_name))
        protocol = self.predictor.protocol
        # A realistic motion at the model's rate (the values do not change the timings).
        source = generate_synthetic_archive(subjects=("S9",), sequences_per_subject=1, frames=3000,
                                            fps=protocol.source_fps)
        self.motion = next(iter(source.values()))[::protocol.frame_step]
        if self.predictor.skeleton.num_joints == 15:  # a HumanEva-I model
            from dmmgan.skeleton import H36M_17_TO_HUMANEVA_15

            self.motion = self.motion[:, list(H36M_17_TO_HUMANEVA_15)]
        self.history = self.motion[:protocol.observed_frames]
        starts = np.arange(max(BATCHES)) % (len(self.motion) - protocol.observed_frames)
        self.batch = np.stack([self.motion[start:start + protocol.observed_frames] for start in starts])
        with tempfile.TemporaryDirectory(prefix="dmmgan-latency-") as folder:
            self.scripted = torch.jit.load(str(export(self.predictor, Path(folder) / "model.pt",
                                                      "torchscript")))
            self.onnx = self.onnx_batch_1 = None
            try:
                import onnxruntime  # noqa: F401
            except ImportError:
                pass
            else:
                self.onnx = self._onnx_session(export(self.predictor, Path(folder) / "model.onnx", "onnx"))
                try:  # a file of a fixed batch of 1, where the code can write one
                    fixed = export(self.predictor, Path(folder) / "one.onnx", "onnx", batch=1)
                    self.onnx_batch_1 = self._onnx_session(fixed)
                except TypeError:
                    pass
        self.history_tensor = torch.from_numpy(np.ascontiguousarray(self.history[None]))
        self.stream = streaming_call(self.predictor, self.motion)

    @staticmethod
    def _onnx_session(path: Path):
        import onnxruntime

        from dmmgan import export as exporting

        if hasattr(exporting, "onnx_session"):
            return exporting.onnx_session(path, num_threads=1)
        options = onnxruntime.SessionOptions()  # what the code without onnx_session timed
        options.intra_op_num_threads, options.inter_op_num_threads = 1, 1
        return onnxruntime.InferenceSession(path.read_bytes(), options,
                                            providers=["CPUExecutionProvider"])

    def describe(self) -> dict:
        import torch

        protocol = self.predictor.protocol
        try:
            import onnxruntime
            onnx_version = onnxruntime.__version__
        except ImportError:
            onnx_version = None
        return {"protocol": protocol.name, "fps": protocol.fps,
                "observed_frames": protocol.observed_frames,
                "predicted_frames": protocol.predicted_frames,
                "horizon_seconds": protocol.predicted_frames / protocol.fps,
                "num_samples": self.predictor.num_samples,
                "parameters": sum(p.numel() for p in self.predictor.model.parameters()),
                "torch": torch.__version__, "onnxruntime": onnx_version,
                "default_threads": self.default_threads}

    def call(self, name: str) -> Callable[[], object] | None:
        """The call that ``name`` times, with torch's thread count set for it."""
        threads = self.default_threads if name in ("predictor_default",) or name.startswith("batch_") else 1
        self.torch.set_num_threads(threads)
        if name in ("predictor_default", "predictor_1_thread"):
            return lambda: self.predictor(self.history)
        if name == "streaming_push":
            return self.stream
        if name == "torchscript":
            def scripted() -> object:
                with self.torch.inference_mode():
                    return self.scripted(self.history_tensor)
            return scripted
        if name in ("onnxruntime", "onnxruntime_batch_1"):
            session = self.onnx if name == "onnxruntime" else self.onnx_batch_1
            if session is None:
                return None
            feed = {"history": self.history[None].astype(np.float32)}
            return lambda: session.run(None, feed)
        if name.startswith("batch_"):
            size = int(name.removeprefix("batch_"))
            return lambda: self.predictor.predict_numpy(self.batch[:size])
        raise ValueError(f"unknown measurement {name!r}")

    def serve(self) -> None:
        """Answer one JSON line per request on stdin: ``{"name", "repeats"}`` -> the seconds
        of each timed call (``null`` when the measurement is not available)."""
        print(json.dumps(self.describe()), flush=True)
        for line in sys.stdin:
            request = json.loads(line)
            call = self.call(request["name"])
            warmup = 1 if request["name"].startswith("batch_") else WARMUP
            times = None if call is None else timed(call, request["repeats"], warmup, request["seconds"])
            print(json.dumps(times), flush=True)


def untrained_predictor(protocol_name: str, config: str | None = None):
    """A predictor of the sizes of TOML file ``config`` (default: the default ``ModelConfig``)
    with random weights and identity normalisation."""
    from dmmgan.config import RunConfig
    from dmmgan.model import DMMGAN
    from dmmgan.predict import Predictor
    from dmmgan.protocols import get_protocol
    from dmmgan.representation import Normalizer
    from dmmgan.skeleton import H36M_17, HUMANEVA_15

    protocol = get_protocol(protocol_name)
    skeleton = HUMANEVA_15 if protocol_name == "humaneva" else H36M_17
    model = DMMGAN(RunConfig.load(config).resolved(protocol, skeleton).model).eval()
    pose_dim = (skeleton.num_joints - 1) * 3
    normalizer = Normalizer(pose_mean=np.zeros(pose_dim, np.float32),
                            pose_std=np.ones(pose_dim, np.float32),
                            hip_mean=np.zeros(3, np.float32), hip_std=np.ones(3, np.float32))
    return Predictor(model=model, normalizer=normalizer, protocol=protocol, skeleton=skeleton)


def timed(call: Callable[[], object], repeats: int, warmup: int = WARMUP,
          seconds: float = float("inf")) -> list[float]:
    """Wall-clock seconds of ``repeats`` calls, after ``warmup`` untimed ones; fewer (at least
    3) when they take more than ``seconds`` in all."""
    for _ in range(warmup):
        call()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
        if len(times) >= 3 and sum(times) > seconds:
            break
    return times


def streaming_call(predictor, motion: np.ndarray) -> Callable[[], object]:
    """A push that triggers a prediction each call: frames one model period apart."""
    from dmmgan.streaming import StreamingPredictor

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


# --- the parent: starts the workers, takes turns, summarises -----------------------------

class WorkerProcess:
    def __init__(self, source: Path, args: argparse.Namespace, checkpoint: str | None,
                 hip_mirror: str | None = None) -> None:
        env = {name: value for name, value in os.environ.items()
               if name not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
        env["PYTHONPATH"] = str(source)
        command = [sys.executable, __file__, "--worker", "--protocol", args.protocol]
        if checkpoint:
            command += ["--checkpoint", checkpoint]
        if hip_mirror:
            command += ["--hip-mirror", hip_mirror]
        self.source, self.checkpoint = str(source), checkpoint
        self.hip_mirror = hip_mirror or "the checkpoint's"
        self.process = subprocess.Popen(command, env=env, stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, text=True)
        self.description = self._reply()

    def _reply(self):
        line = self.process.stdout.readline()
        if not line:
            raise RuntimeError(f"the worker for {self.source} stopped (see its error above)")
        return json.loads(line)

    def measure(self, name: str, repeats: int, seconds: float) -> list[float] | None:
        request = {"name": name, "repeats": repeats, "seconds": seconds}
        self.process.stdin.write(json.dumps(request) + "\n")
        self.process.stdin.flush()
        return self._reply()

    def close(self) -> None:
        self.process.stdin.close()
        self.process.wait(timeout=60)


class BusyCore:
    """Another process that keeps one core busy while it is open."""

    def __enter__(self) -> "BusyCore":
        self.process = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        time.sleep(0.5)
        return self

    def __exit__(self, *exc) -> None:
        self.process.terminate()
        self.process.wait(timeout=10)


def latency_summary(times: list[float], budget_ms: float) -> dict[str, float]:
    median = 1000 * statistics.median(times)
    return {"median_ms": round(median, 3), "p99_ms": round(1000 * float(np.percentile(times, 99)), 3),
            "budget_ratio": round(median / budget_ms, 4), "calls": len(times)}


def compare(workers: dict[str, WorkerProcess], names: list[str], repeats: int, rounds: int,
            summarise: Callable[[str, list[float]], dict], seconds: float) -> dict[str, dict]:
    """``{name: {worker: summary, "ratio": baseline / current}}``, the workers taking turns;
    each turn stops after ``seconds`` of calls."""
    report: dict[str, dict] = {}
    for name in names:
        print(f"timing {name}", file=sys.stderr, flush=True)
        times: dict[str, list[float] | None] = {label: [] for label in workers}
        for _ in range(rounds):
            for label, worker in workers.items():
                chunk = worker.measure(name, max(1, repeats // rounds), seconds)
                times[label] = None if chunk is None or times[label] is None else times[label] + chunk
        entry = {label: summarise(name, value) if value else None for label, value in times.items()}
        print(f"  {name}: {json.dumps(entry)}", file=sys.stderr, flush=True)
        if entry.get("baseline") and entry.get("current"):
            key = "median_ms" if "median_ms" in entry["current"] else "windows_per_second"
            current, baseline = entry["current"][key], entry["baseline"][key]
            entry["ratio"] = round(baseline / current if key == "median_ms" else current / baseline, 3)
        report[name] = entry
    return report


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", help="default: an untrained model of the default sizes")
    parser.add_argument("--protocol", default="dmmgan", help="without --checkpoint")
    parser.add_argument("--baseline", type=Path,
                        help="another checkout's src folder to time beside this one's, e.g. ../main/src")
    parser.add_argument("--baseline-checkpoint",
                        help="another checkpoint to time beside --checkpoint (with --baseline's code, "
                             "else this checkout's)")
    parser.add_argument("--baseline-hip-mirror", choices=("on", "off"),
                        help="the second worker's hip_mirror (a checkpoint whose model has it)")
    parser.add_argument("--repeats", type=int, default=200, help="timed calls per latency")
    parser.add_argument("--rounds", type=int, default=5, help="turns the workers take per figure")
    parser.add_argument("--seconds", type=float, default=4.0,
                        help="the most a worker's turn at one figure takes (at least 3 calls)")
    parser.add_argument("--no-busy", action="store_true", help="skip the busy-core latencies")
    parser.add_argument("--no-throughput", action="store_true", help="skip the batched throughputs")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--hip-mirror", choices=("on", "off"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        Worker(args.checkpoint, args.protocol, args.hip_mirror).serve()
        return
    if args.baseline_hip_mirror and not (args.baseline_checkpoint or args.checkpoint):
        parser.error("--baseline-hip-mirror needs --checkpoint or --baseline-checkpoint")

    workers = {"current": WorkerProcess(SOURCE, args, args.checkpoint)}
    if args.baseline or args.baseline_checkpoint or args.baseline_hip_mirror:
        workers["baseline"] = WorkerProcess((args.baseline or SOURCE).resolve(), args,
                                            args.baseline_checkpoint or args.checkpoint,
                                            args.baseline_hip_mirror)
    try:
        description = workers["current"].description
        budget_ms = 1000.0 / description["fps"]

        def as_latency(name: str, times: list[float]) -> dict:
            return latency_summary(times, budget_ms)

        def as_throughput(name: str, times: list[float]) -> dict:
            size = int(name.removeprefix("batch_"))
            return {"windows_per_second": round(size / statistics.median(times), 1),
                    "median_ms": round(1000 * statistics.median(times), 2), "calls": len(times)}

        latency = compare(workers, list(LATENCIES), args.repeats, args.rounds, as_latency,
                          args.seconds)
        busy = None
        if not args.no_busy:
            with BusyCore():
                busy = compare(workers, ["predictor_default", "predictor_1_thread"],
                               args.repeats, args.rounds, as_latency, args.seconds)
        throughput = None
        if not args.no_throughput:
            throughput = compare(workers, [f"batch_{size}" for size in BATCHES],
                                 max(args.rounds, args.repeats // 20), args.rounds, as_throughput,
                                 args.seconds)
    finally:
        for worker in workers.values():
            worker.close()

    report = {
        "model": {"checkpoint": args.checkpoint,
                  "weights": "trained" if args.checkpoint else
                             "untrained, default ModelConfig (latency depends on sizes, not weights)",
                  **{key: value for key, value in description.items()
                     if key not in ("torch", "onnxruntime", "default_threads")}},
        "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(),
                    "python": sys.version.split()[0], "torch": description["torch"],
                    "onnxruntime": description["onnxruntime"],
                    "torch_default_threads": description["default_threads"],
                    "load_average_after": [round(value, 2) for value in os.getloadavg()]},
        "code": {label: worker.source for label, worker in workers.items()},
        "checkpoints": {label: worker.checkpoint for label, worker in workers.items()},
        "hip_mirror": {label: worker.hip_mirror for label, worker in workers.items()},
        "repeats": args.repeats, "rounds": args.rounds,
        "note": ("medians over all calls of the interleaved rounds; ratio = baseline / current "
                 "latency, or current / baseline throughput (above 1: current is faster); "
                 "p99 of few calls is close to the maximum; batch 1 unless stated"),
        "frame_budget_ms": budget_ms,
        "latency": latency,
        "latency_one_core_busy": busy,
        "throughput_default_threads": throughput,
    }
    if busy is not None:
        report["busy_over_idle_default"] = {
            label: round(busy["predictor_default"][label]["median_ms"]
                         / latency["predictor_default"][label]["median_ms"], 3)
            for label in workers}
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
