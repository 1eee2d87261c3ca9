"""Wall time, windows a second and peak memory of `dmmgan evaluate` at a protocol (by default
the `dlow` protocol, K = 50 samples of 100 frames), as JSON, one line per method.

Each method runs in a process of its own, so that each peak is its own. ``peak_rss_mb`` is
the process's peak resident memory during the evaluation alone (Linux's VmHWM, reset after
the data is loaded; elsewhere the whole process's ``ru_maxrss``), ``rss_before_mb`` the
resident memory before it (the data, the windows, the model). ``cpu_s`` is the CPU time of
the evaluation, which a busy machine inflates less than ``wall_s``. ``predictions_if_held_mb`` is
what all predictions ``(W, K, T_pred, J, 3)`` float32 would take: evaluation streams over
batches and never holds them (``--save-predictions`` streams them to the file).

Methods: ``zero-velocity``, ``constant-velocity``, a checkpoint's path, or ``dmmgan`` /
``dlow``: an untrained model of that method built from the config for the protocol (for
timing; no trained dlow-protocol DMMGAN may exist).

    python benchmarks/eval_memory.py --data path/to/h36m.npz [--protocol dlow] \
        [--methods zero-velocity constant-velocity dmmgan] [--windows 500] [--threads 1]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

DEFAULT_METHODS = ("zero-velocity", "constant-velocity", "dmmgan")


def _status_mb(field: str) -> float | None:
    """A field of /proc/self/status (VmRSS, VmHWM) in MB, or None off Linux."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def _reset_peak() -> bool:
    """Reset VmHWM to the current RSS (Linux: write 5 to clear_refs)."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def _predict_fn(method: str, protocol, archive, windows, config_path: str | None):
    from dmmgan.baselines import BASELINES, make_baseline

    if method in BASELINES:
        return make_baseline(method, predicted_frames=protocol.predicted_frames,
                             num_samples=protocol.num_samples), "baseline"
    import torch

    from dmmgan.predict import Predictor

    if Path(method).is_file():
        return Predictor.from_checkpoint(method).predict_numpy, "checkpoint"
    from dmmgan.config import RunConfig
    from dmmgan.methods import build_model
    from dmmgan.representation import Normalizer
    from dmmgan.windows import make_windows

    config = RunConfig.load(config_path, method=method).resolved(protocol, archive.skeleton)
    torch.manual_seed(0)
    model = build_model(config.model).eval()
    train = make_windows(archive, protocol, "train", config.split)
    subset = np.sort(np.random.default_rng(0).choice(len(train), min(len(train), 5000), replace=False))
    normalizer = Normalizer.fit(train.gather(subset), protocol.observed_frames - 1)
    del train
    predictor = Predictor(model=model, normalizer=normalizer, protocol=protocol,
                          skeleton=archive.skeleton)
    return predictor.predict_numpy, "untrained"


def measure(args: argparse.Namespace, method: str) -> dict:
    """One method's evaluation in this process."""
    from dmmgan.data import load_archive
    from dmmgan.evaluate import evaluate
    from dmmgan.protocols import get_protocol
    from dmmgan.windows import make_windows

    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    archive = load_archive(args.data)
    protocol = get_protocol(args.protocol)
    windows = make_windows(archive, protocol, args.split)
    total = len(windows)
    if args.windows and args.windows < total:  # evenly spread over the split
        chosen = np.linspace(0, total - 1, args.windows).round().astype(int)
        windows = dataclasses.replace(windows, offsets=windows.offsets[chosen],
                                      keys=[windows.keys[i] for i in chosen],
                                      starts=windows.starts[chosen])
    predict, kind = _predict_fn(method, protocol, archive, windows, args.config)
    rss_before = _status_mb("VmRSS")
    reset = _reset_peak()
    started, cpu_started = time.perf_counter(), time.process_time()
    report = evaluate(predict, windows, batch_size=args.batch_size, progress=False)
    seconds, cpu_seconds = time.perf_counter() - started, time.process_time() - cpu_started
    peak = _status_mb("VmHWM") if reset else None
    if peak is None:  # ru_maxrss: kilobytes on Linux, bytes on macOS
        scale = 1 if sys.platform == "darwin" else 1024
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * scale / 2**20
    samples, joints = report["num_samples"], archive.skeleton.num_joints
    held = len(windows) * samples * protocol.predicted_frames * joints * 3 * 4 / 2**20
    return {"method": method, "kind": kind, "protocol": protocol.name, "split": args.split,
            "windows": len(windows), "split_windows": total, "num_samples": samples,
            "batch_size": args.batch_size, "threads": args.threads or None,
            "wall_s": round(seconds, 2), "cpu_s": round(cpu_seconds, 2),
            "windows_per_s": round(len(windows) / seconds, 1),
            "rss_before_mb": None if rss_before is None else round(rss_before, 1),
            "peak_rss_mb": round(peak, 1),
            "peak_is": "evaluation (VmHWM reset)" if reset else "whole process (ru_maxrss)",
            "predictions_if_held_mb": round(held, 1),
            "ade": round(report["metrics"]["ade"], 4), "fde": round(report["metrics"]["fde"], 4)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", required=True, help="an .npz archive, or 'synthetic'")
    parser.add_argument("--protocol", default="dlow")
    parser.add_argument("--split", default="test", choices=["test", "val"])
    parser.add_argument("--methods", nargs="+", default=list(DEFAULT_METHODS))
    parser.add_argument("--config", help="the TOML of an untrained dmmgan/dlow model (default: defaults)")
    parser.add_argument("--windows", type=int, default=0,
                        help="evaluate this many windows, evenly spread (default: all)")
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (0: torch's default)")
    parser.add_argument("--one", help=argparse.SUPPRESS)  # run one method in this process
    args = parser.parse_args()
    if args.one:
        print(json.dumps(measure(args, args.one)))
        return
    for method in args.methods:
        command = [sys.executable, __file__, "--one", method, "--data", args.data,
                   "--protocol", args.protocol, "--split", args.split, "--windows", str(args.windows),
                   "--batch-size", str(args.batch_size), "--threads", str(args.threads),
                   *(["--config", args.config] if args.config else [])]
        result = subprocess.run(command, capture_output=True, text=True, env=dict(os.environ))
        if result.returncode:
            print(json.dumps({"method": method, "error": result.stderr.strip().splitlines()[-1:]}))
        else:
            print(result.stdout.strip().splitlines()[-1], flush=True)


if __name__ == "__main__":
    main()
