"""What rolling out at a lower rate costs by itself: the truth, kept at the model's rate and
interpolated back to the protocol's, scored as a one-sample prediction.

    .venv/bin/python benchmarks/interpolation_error.py --data path/to/h36m.npz \
        [--model dlow-10fps --target dlow --split test]

Prints JSON: the pose and hip ADE / FDE (metres, as in EVALUATION.md) of the natural cubic
spline of :class:`dmmgan.rates.RateAdapter`, and of linear interpolation beside it. A perfect
model at the lower rate can do no better than these errors.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from dmmgan.data import load_archive
from dmmgan.metrics import ade, fde, frame_distances
from dmmgan.protocols import get_protocol
from dmmgan.rates import RateAdapter
from dmmgan.representation import pose_vectors, split_motion
from dmmgan.windows import make_windows


def linear(adapter: RateAdapter, history: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """Linear interpolation from the last observed frame through the kept future frames."""
    knots = np.concatenate([history[:, None, -1:], kept], axis=2)  # (B, 1, 1 + T_model, J, 3)
    times = np.arange(1, adapter.target.predicted_frames + 1) / adapter.step
    before = np.floor(times - 1e-9).astype(int)
    weight = (times - before)[None, None, :, None, None]
    return (1 - weight) * knots[:, :, before] + weight * knots[:, :, before + 1]


def scores(predicted: np.ndarray, motion: np.ndarray, observed_frames: int) -> dict[str, float]:
    """``predicted (W, 1, T_pred, J, 3)`` against the windows ``motion (W, T, J, 3)``."""
    true_hip, _, origin = split_motion(motion, observed_frames - 1)
    pred_hip = predicted[..., 0, :] - origin[:, None, None]
    pose = frame_distances(pose_vectors(predicted), pose_vectors(motion[:, observed_frames:]))
    hip = frame_distances(pred_hip, true_hip[:, observed_frames:])
    return {"ade": float(ade(pose).mean()), "fde": float(fde(pose).mean()),
            "ade_hip": float(ade(hip).mean()), "fde_hip": float(fde(hip).mean())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--model", default="dlow-10fps")
    parser.add_argument("--target", default="dlow")
    parser.add_argument("--split", default="test")
    args = parser.parse_args()
    began = time.perf_counter()
    adapter = RateAdapter(model=get_protocol(args.model), target=get_protocol(args.target))
    windows = make_windows(load_archive(args.data), adapter.target, args.split)
    motion = windows.gather().astype(np.float64)
    t_obs = adapter.target.observed_frames
    history, future = motion[:, :t_obs], motion[:, t_obs:]
    kept = future[:, None, adapter.step - 1::adapter.step]  # (W, 1, T_model, J, 3)
    print(json.dumps({
        "model": args.model, "target": args.target, "split": args.split, "windows": len(windows),
        "spline": scores(adapter.future(history, kept), motion, t_obs),
        "linear": scores(linear(adapter, history, kept), motion, t_obs),
        "seconds": round(time.perf_counter() - began, 1)}, indent=2))


if __name__ == "__main__":
    main()
