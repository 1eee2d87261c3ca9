"""Step time and windows a second of a training run, from its ``metrics.jsonl``, as JSON.

The loss lines carry the elapsed training time; the step time is the median over the
intervals between them, skipping those that hold a validation (``val/`` lines), so that it
is the time of training steps alone. With ``--report``, the figures of a ``dmmgan evaluate
--json`` report are added, and with ``--hip-mirror-report`` those of the same checkpoint's
report with ``--hip-mirror on``.

    python benchmarks/train_speed.py runs/NAME [--report runs/NAME/test.json]
        [--hip-mirror-report runs/NAME/test-hip-mirror.json] [--device cuda]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tomllib
from pathlib import Path

from dmmgan.checkpoint import load_checkpoint

FIGURES = ("apd", "ade", "fde", "mmade", "mmfde", "ade_hip", "fde_hip", "mmade_hip", "mmfde_hip",
           "limb_stretch", "implausible@2s", "off_floor@2s", "effective_samples")


def speed(run: Path) -> dict:
    lines = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines() if line.strip()]
    validated = {line["step"] for line in lines if any(key.startswith("val/") for key in line)}
    logged = [line for line in lines if "loss" in line]
    per_step = [(b["elapsed"] - a["elapsed"]) / (b["step"] - a["step"])
                for a, b in zip(logged, logged[1:])
                if b["step"] > a["step"] and not any(a["step"] <= s < b["step"] for s in validated)]
    state = load_checkpoint(run / "last.pt")["state"]
    if per_step:
        step_seconds, basis = statistics.median(per_step), f"median of {len(per_step)} log intervals"
    else:  # a short run: the whole time, validation included
        step_seconds, basis = state["elapsed"] / state["step"], "elapsed / steps, validation included"
    batch = tomllib.loads((run / "config.toml").read_text())["train"]["batch_size"]
    return {"run": str(run), "steps": state["step"], "elapsed_s": round(state["elapsed"], 2),
            "step_ms": round(1000 * step_seconds, 2), "windows_per_s": round(batch / step_seconds, 1),
            "batch_size": batch, "step_time_from": basis, "processes": state.get("processes", 1),
            "precision": state.get("precision", "fp32")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path, help="a run folder (holds metrics.jsonl, config.toml)")
    parser.add_argument("--report", type=Path, help="a dmmgan evaluate --json report")
    parser.add_argument("--hip-mirror-report", type=Path,
                        help="the same run's report with --hip-mirror on (figures_hip_mirror)")
    parser.add_argument("--device", help="the device it ran on, for the record (cuda: its name)")
    args = parser.parse_args()
    result = speed(args.run)
    if args.device:
        result["device"] = args.device
        if args.device.startswith("cuda"):
            import torch

            result["gpu"] = torch.cuda.get_device_name(torch.device(args.device))
    for key, path in (("figures", args.report), ("figures_hip_mirror", args.hip_mirror_report)):
        if path:
            report = json.loads(path.read_text())
            result["test_windows"] = report["num_windows"]
            result[key] = {name: report["metrics"][name] for name in FIGURES if name in report["metrics"]}
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
