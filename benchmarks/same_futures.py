"""Whether two versions of the code give a checkpoint the same futures (a speed-up must not
change the predictions: within 1e-5 m, issue 13).

    .venv/bin/python benchmarks/same_futures.py --data path/to/h36m.npz --baseline OLD/src \
        runs/a/best.pt [--split test]

``OLD`` is a checkout of the code before the change (``git worktree add OLD COMMIT``). Each
version predicts the windows of the split (``Predictor.predict_numpy``, one thread) in a process
of its own; this prints one JSON line per checkpoint with the largest and the median distance
between the two versions' joints, in metres.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from checkpoint_windows import checkpoint_parser, checkpoint_windows
from dmmgan.data import load_archive


def predict(data: str, checkpoint: str, split: str, out: str) -> None:
    """Save the futures ``(W, N, T_pred, J, 3)`` of ``checkpoint`` on ``split`` to ``out``."""
    import torch

    from dmmgan.predict import Predictor

    torch.set_num_threads(1)
    _, _, windows = checkpoint_windows(load_archive(data), checkpoint, split)
    predictor = Predictor.from_checkpoint(checkpoint)
    observed = windows.gather()[:, :windows.protocol.observed_frames]
    np.save(out, predictor.predict_numpy(observed, num_threads=1))


def main() -> None:
    parser = checkpoint_parser(__doc__)
    parser.add_argument("--baseline", required=True, help="the src folder of the code before")
    parser.add_argument("--predict-to", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.predict_to:
        predict(args.data, args.checkpoints[0], args.split, args.predict_to)
        return
    here = Path(__file__).resolve().parent
    current = str(Path(__import__("dmmgan").__file__).resolve().parent.parent)
    with tempfile.TemporaryDirectory() as folder:
        for checkpoint in args.checkpoints:
            futures = {}
            for label, source in (("baseline", args.baseline), ("current", current)):
                out = os.path.join(folder, f"{label}.npy")
                environment = dict(os.environ, PYTHONPATH=os.pathsep.join([source, str(here)]))
                subprocess.run([sys.executable, __file__, "--data", args.data, "--split", args.split,
                                "--baseline", args.baseline, "--predict-to", out, checkpoint],
                               check=True, env=environment)
                futures[label] = np.load(out)
            distance = np.linalg.norm(futures["current"] - futures["baseline"], axis=-1)
            print(json.dumps({"checkpoint": checkpoint, "split": args.split,
                              "windows": len(distance), "baseline": args.baseline,
                              "max_m": float(distance.max()), "median_m": float(np.median(distance))}))


if __name__ == "__main__":
    main()
