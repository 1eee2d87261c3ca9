"""How much a checkpoint's figures depend on which way the person faces in the world frame.

    .venv/bin/python benchmarks/heading.py --data path/to/h36m.npz runs/a/best.pt [--split val]

A robot's sensor has no preferred yaw, but a model trained on one lab's motion may lean on the
facing directions it saw. Each history is turned about the vertical axis by an angle, the model
predicts, and its futures are turned back (``turned``): the figures are then those of the
whole split turned by that angle, because every metric is unchanged by one turn of the
prediction and the truth together. Prints one JSON line per checkpoint and angle, on the
validation split unless ``--split`` says otherwise.
"""

from __future__ import annotations

import json
import time
from typing import Callable

import numpy as np
import torch

from checkpoint_windows import checkpoint_parser, loaded_checkpoints
from dmmgan.data import load_archive
from dmmgan.evaluate import evaluate

KEEP = ("apd", "ade", "fde", "mmade", "mmfde", "ade_hip", "fde_hip", "implausible@2s", "off_floor@2s")


def yaw(degrees: float) -> np.ndarray:
    """The ``(3, 3)`` turn about the vertical (z) axis by ``degrees``."""
    angle = np.deg2rad(degrees)
    cos, sin = np.cos(angle), np.sin(angle)
    return np.array([[cos, -sin, 0.0], [sin, cos, 0.0], [0.0, 0.0, 1.0]])


def turned(predict: Callable[[np.ndarray], np.ndarray], degrees: float) -> Callable[[np.ndarray], np.ndarray]:
    """``predict`` seen in a world turned by ``degrees``: observed ``(B, T, J, 3)`` is turned,
    predicted, and the futures ``(B, N, T_pred, J, 3)`` are turned back."""
    rotation = yaw(degrees)

    def predict_turned(observed: np.ndarray) -> np.ndarray:
        return predict(observed @ rotation.T) @ rotation

    return predict_turned


def main() -> None:
    parser = checkpoint_parser(__doc__)
    parser.add_argument("--angles", type=float, nargs="+", default=[0.0, 90.0, 180.0, 270.0])
    args = parser.parse_args()
    torch.set_num_threads(1)
    archive = load_archive(args.data)
    for path, windows, reference, predictor in loaded_checkpoints(archive, args.checkpoints, args.split):
        for degrees in args.angles:
            start = time.perf_counter()
            report = evaluate(turned(predictor.predict_numpy, degrees), windows, progress=False,
                              realism_reference=reference)
            print(json.dumps({"checkpoint": path, "split": args.split, "degrees": degrees,
                              **{k: round(report["metrics"][k], 4) for k in KEEP if k in report["metrics"]},
                              "seconds": round(time.perf_counter() - start, 1)}), flush=True)


if __name__ == "__main__":
    main()
