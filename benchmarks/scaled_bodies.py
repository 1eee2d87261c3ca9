"""Realism and accuracy of a checkpoint on bodies smaller and larger than the training subjects.

    .venv/bin/python benchmarks/scaled_bodies.py --checkpoint runs/h36m-mmgan-v3/best.pt \\
        --data path/to/h36m.npz [--scales 0.8 1.0 1.2] [--max-windows 1000]

Each test window is scaled as a whole, global positions too (a person ``scale`` times the size,
moving ``scale`` times as far), and evaluated with the one evaluation path of
:func:`dmmgan.evaluate.evaluate`. Prints one JSON line per scale.

- **Realism is measured against the training poses scaled by the same factor**: the
  implausible share asks whether a predicted pose is near some training pose, and a pose
  scaled by 0.8 is far from every unscaled one however natural it is. Canonical poses are
  linear in the joints, so scaling the reference poses equals taking them from a scaled
  training set. The implausible and floor cuts are the scaled truth's 95th percentiles, as
  always. ``limb_stretch`` compares with the window's own observed bone lengths.
- **Accuracy**: ADE and FDE are in metres of the scaled body; ``ade_per_scale`` and
  ``fde_per_scale`` divide them by the scale, so that an error that grows only with the size of
  the body reads the same at every scale.
- ``--size-normalised`` measures a remedy: each history is scaled about its last hip to the
  training subjects' mean size (the sum of the bone lengths) before the model, and the futures
  are scaled back. The model is not changed.
- ``--max-windows`` evaluates an evenly spaced subset of the test windows (all by default); the
  multimodal metrics (MMADE, MMFDE) group similar windows within the windows evaluated, so
  they depend on the subset.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np
import torch

from dmmgan import metrics
from dmmgan.baselines import PredictFn
from dmmgan.checkpoint import load_checkpoint
from dmmgan.config import RunConfig
from dmmgan.data import load_archive
from dmmgan.evaluate import evaluate, realism_reference
from dmmgan.predict import Predictor
from dmmgan.windows import WindowSet, make_windows

KEEP = ("apd", "ade", "fde", "mmade", "mmfde", "ade_hip", "fde_hip", "limb_stretch", "limb_jitter",
        "implausible@1s", "implausible@2s", "off_floor@1s", "off_floor@2s", "jump", "effective_samples")


def subset(windows: WindowSet, count: int) -> WindowSet:
    """``count`` evenly spaced windows of ``windows`` (all when ``count`` is 0 or more than it has)."""
    if not 0 < count < len(windows):
        return windows
    chosen = np.linspace(0, len(windows) - 1, count).round().astype(int)
    return dataclasses.replace(windows, offsets=windows.offsets[chosen],
                               keys=[windows.keys[index] for index in chosen],
                               starts=windows.starts[chosen])


def scaled(windows: WindowSet, scale: float) -> WindowSet:
    """``windows`` with every frame scaled by ``scale`` about the world origin."""
    return dataclasses.replace(windows, buffer=(windows.buffer * scale).astype(np.float32))


def size_normalised(predict: PredictFn, reference_size: float, bones: list[tuple[int, int]]) -> PredictFn:
    """``predict`` on histories scaled about their last hip to ``reference_size`` (metres, the
    summed bone lengths), the futures scaled back: ``(B, T_obs, J, 3) -> (B, N, T_pred, J, 3)``."""
    def scaled_predict(observed: np.ndarray) -> np.ndarray:
        size = metrics.bone_lengths(observed, bones).sum(-1).mean(-1)  # (B,)
        factor = (reference_size / size)[:, None, None, None]  # (B, 1, 1, 1)
        centre = observed[:, -1:, :1]  # (B, 1, 1, 3): the last observed hip
        predicted = predict((observed - centre) * factor + centre)
        return (predicted - centre[:, None]) / factor[:, None] + centre[:, None]
    return scaled_predict


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--data", required=True)
    parser.add_argument("--scales", type=float, nargs="+", default=[0.8, 1.0, 1.2])
    parser.add_argument("--max-windows", type=int, default=0,
                        help="an evenly spaced subset of the test windows (0: all)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--size-normalised", action="store_true",
                        help="scale each history to the training subjects' size, and back")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    content = load_checkpoint(args.checkpoint)
    predictor = Predictor.from_checkpoint(args.checkpoint)
    split = RunConfig.from_resolved(content["config"]).split
    archive = load_archive(args.data)
    protocol = predictor.protocol
    test = subset(make_windows(archive, protocol, "test", split), args.max_windows)
    train = make_windows(archive, protocol, "train", split)
    reference = realism_reference(train)  # (R, D)
    predict = predictor.predict_numpy
    if args.size_normalised:
        bones = list(predictor.skeleton.bones)
        size = float(metrics.bone_lengths(train.buffer[::10], bones).sum(-1).mean())
        predict = size_normalised(predict, size, bones)
    for scale in args.scales:
        began = time.perf_counter()
        report = evaluate(predict, scaled(test, scale), progress=False,
                          realism_reference=(reference * scale).astype(np.float32))
        figures = report["metrics"]
        print(json.dumps({
            "scale": scale, "size_normalised": args.size_normalised,
            "num_windows": report["num_windows"],
            **{name: round(figures[name], 4) for name in KEEP if name in figures},
            "ade_per_scale": round(figures["ade"] / scale, 4),
            "fde_per_scale": round(figures["fde"] / scale, 4),
            "seconds": round(time.perf_counter() - began, 1)}), flush=True)


if __name__ == "__main__":
    main()
