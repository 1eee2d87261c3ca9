"""How checkpoints hold up when their history comes from a jittery body tracker.

    .venv/bin/python benchmarks/noisy_input.py --data path/to/h36m.npz [--noise 0 --noise 0.02 ...]
        [--seed 0] [--hip-mirror on|off] runs/a/best.pt runs/b/best.pt

Evaluates each checkpoint on its own validation split (``checkpoint_windows``, never the test
split) once per ``--noise`` level: Gaussian noise of that standard deviation (metres) is added
to every coordinate of every observed joint, the same draw for every checkpoint at a level, and
the futures are scored against the clean truth. ``--hip-mirror`` turns each checkpoint's
``hip_mirror`` on or off (default: as it was trained). Prints one JSON line per checkpoint and
level.
"""

from __future__ import annotations

import json

import numpy as np
import torch

from checkpoint_windows import checkpoint_parser, loaded_checkpoints
from dmmgan.data import load_archive
from dmmgan.evaluate import evaluate

KEEP = ("apd", "ade", "fde", "mmade", "mmfde", "ade_hip", "fde_hip", "limb_jitter")


def jittered(predict, sigma: float, seed: int):
    """``predict`` of histories ``(B, T_obs, J, 3)`` with noise of ``sigma`` metres added; the
    draws follow the calls' order, so every checkpoint sees the same noise."""
    generator = np.random.default_rng(seed)

    def noisy(history: np.ndarray) -> np.ndarray:
        noise = generator.standard_normal(history.shape).astype(history.dtype)
        return predict(history + sigma * noise)

    return noisy


def main() -> None:
    parser = checkpoint_parser(__doc__)
    parser.add_argument("--noise", type=float, action="append",
                        help="metres of noise (repeatable; default 0, 0.01 and 0.02)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--hip-mirror", choices=("on", "off"))
    args = parser.parse_args()
    levels = args.noise or [0.0, 0.01, 0.02]
    if any(not sigma >= 0 for sigma in levels):
        parser.error(f"--noise must be >= 0, got {levels}")
    torch.set_num_threads(1)
    archive = load_archive(args.data)
    hip_mirror = None if args.hip_mirror is None else args.hip_mirror == "on"
    for path, windows, _, predictor in loaded_checkpoints(archive, args.checkpoints, args.split,
                                                         realism=False, hip_mirror=hip_mirror):
        for sigma in levels:
            report = evaluate(jittered(predictor.predict_numpy, sigma, args.seed), windows,
                              progress=False)
            print(json.dumps({"checkpoint": path, "split": args.split, "noise": sigma,
                              "hip_mirror": getattr(predictor.model.config, "hip_mirror", None),
                              **{k: round(report["metrics"][k], 4) for k in KEEP
                                 if k in report["metrics"]}}), flush=True)


if __name__ == "__main__":
    main()
