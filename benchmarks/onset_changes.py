"""How sharply does each sample's motion change where the future begins? Prints JSON.

    .venv/bin/python benchmarks/onset_changes.py --data path/to/h36m.npz runs/NAME/best.pt ...
        [--split val|test]

For every window of the split and every sample, the change of velocity at the first predicted
frame, ``|x_1 - 2 x_0 + x_-1|`` over the whole hip-relative pose vector in metres
(:func:`dmmgan.losses.onset_accelerations`, the quantity the onset prior penalises), beside the
same for the true future. Reported per sample: the share of windows above the onset prior's
margin (the 95th percentile of true training futures, :func:`dmmgan.train.onset_margin`; the
truth of the split scores about 5%) and the median; and the same share for the sample that the
metric selects in each window.
"""

from __future__ import annotations

import json

import numpy as np
import torch

from checkpoint_windows import checkpoint_parser, checkpoint_windows
from dmmgan import losses
from dmmgan.data import load_archive
from dmmgan.predict import Predictor
from dmmgan.train import onset_margin
from dmmgan.windows import make_windows


def pose_rows(joints: np.ndarray) -> torch.Tensor:
    """Global joints ``(..., J, 3)`` -> hip-relative pose vectors ``(..., 3 (J - 1))``, float32."""
    relative = joints[..., 1:, :] - joints[..., :1, :]
    return torch.from_numpy(relative.reshape(*joints.shape[:-2], -1).astype(np.float32))


def onset_report(predictor: Predictor, windows, margin: float) -> dict:
    """The figures above for one checkpoint's ``predictor`` on ``windows``."""
    t_obs = predictor.protocol.observed_frames
    motion = windows.gather(np.arange(len(windows)))  # (W, T, J, 3)
    pred = predictor.predict_numpy(motion[:, :t_obs])  # (W, N, T_pred, J, 3)
    last, previous = pose_rows(motion[:, t_obs - 1]), pose_rows(motion[:, t_obs - 2])  # (W, P)
    samples = losses.onset_accelerations(pose_rows(pred[:, :, 0]), last[:, None],
                                         previous[:, None]).numpy()  # (W, N)
    truth = losses.onset_accelerations(pose_rows(motion[:, t_obs]), last, previous).numpy()  # (W,)
    distance = losses.metric_distance(pose_rows(pred), pose_rows(motion[:, None, t_obs:]))  # (W, N)
    selected = samples[np.arange(len(samples)), distance.argmin(1).numpy()]
    return {
        "windows": len(windows), "margin_m": round(margin, 4),
        "truth_above_margin": round(float((truth > margin).mean()), 4),
        "truth_median_m": round(float(np.median(truth)), 4),
        "above_margin_per_sample": [round(float(x), 4) for x in (samples > margin).mean(0)],
        "median_per_sample_m": [round(float(x), 4) for x in np.median(samples, 0)],
        "selected_sample_above_margin": round(float((selected > margin).mean()), 4),
    }


def main() -> None:
    args = checkpoint_parser(__doc__).parse_args()
    archive = load_archive(args.data)
    for path in args.checkpoints:
        _, config, windows = checkpoint_windows(archive, path, args.split)
        train_windows = make_windows(archive, windows.protocol, "train", config.split)
        report = onset_report(Predictor.from_checkpoint(path), windows,
                              onset_margin(train_windows, seed=config.train.seed))
        print(json.dumps({"checkpoint": path, "split": args.split, **report}))


if __name__ == "__main__":
    main()
