"""How much of a checkpoint's trajectory error is its hip module's, and how much its poses'.

    .venv/bin/python benchmarks/hip_given_pose.py --data path/to/h36m.npz runs/a/best.pt [--split val]

The trajectory metrics (``ade_hip``, ``fde_hip``) take the hip of the sample whose pose is best,
so a hip module that is right for every pose it is given still scores the error of the poses it
was given. For a DMMGAN checkpoint whose hip module reads the pose (not HipOnly), this prints one
JSON line per checkpoint with, in metres (the validation split unless ``--split``):

- ``ade_hip`` / ``fde_hip``: the metric's, the hip of the best pose sample (by ADE / by FDE);
- ``ade_hip_best`` / ``fde_hip_best``: the hip's own best of the N;
- ``ade_hip_true_pose`` / ``fde_hip_true_pose``: the hip module fed the true future pose;
- ``zero_velocity`` and ``constant_velocity``: both figures of the hip standing still, and of
  the hip going on at its last observed velocity.
"""

from __future__ import annotations

import json

import numpy as np
import torch

from checkpoint_windows import checkpoint_parser, checkpoint_windows
from dmmgan import metrics
from dmmgan.data import load_archive
from dmmgan.predict import Predictor


def hip_figures(predictor: Predictor, windows: np.ndarray, t_obs: int) -> dict[str, np.ndarray]:
    """Per-window trajectory errors ``{name: (W,)}`` of ``windows (W, T_obs + T_pred, J, 3)``."""
    stats = predictor.stats
    motion = torch.from_numpy(windows.astype(np.float32))
    motion, _ = predictor.to_model_frame(motion, last_observed=t_obs - 1)  # distances do not turn
    pose, hip = predictor.encode(motion, last_observed=t_obs - 1)
    with torch.inference_mode():
        pred_pose, pred_hip = predictor.model(pose[:, :t_obs], hip[:, :t_obs])  # (W, N, T, P), (W, N, T, 3)
        true_pose_hip = predictor.model.predict_hip(hip[:, :t_obs], pose[:, None, t_obs:])  # (W, 1, T, 3)

    def pose_metres(x: torch.Tensor) -> np.ndarray:
        return (x * stats["pose_std"] + stats["pose_mean"]).numpy()

    def hip_metres(x: torch.Tensor) -> np.ndarray:
        return (x * stats["hip_std"] + stats["hip_mean"]).numpy()

    true_pose, true_hip = pose_metres(pose[:, t_obs:]), hip_metres(hip[:, t_obs:])  # (W, T, P), (W, T, 3)
    observed_hip = hip_metres(hip[:, :t_obs])
    steps = np.arange(1, true_hip.shape[1] + 1)[None, :, None]
    baselines = {
        "zero_velocity": np.zeros_like(true_hip),
        "constant_velocity": (observed_hip[:, -1] - observed_hip[:, -2])[:, None] * steps,
    }
    figures = metrics.hip_errors(metrics.frame_distances(pose_metres(pred_pose), true_pose),
                                 metrics.frame_distances(hip_metres(pred_hip), true_hip))
    given = metrics.frame_distances(hip_metres(true_pose_hip), true_hip)[:, 0]  # (W, T)
    figures |= {"ade_hip_true_pose": given.mean(-1), "fde_hip_true_pose": given[:, -1]}
    for name, trajectory in baselines.items():
        distance = metrics.frame_distances(trajectory[:, None], true_hip)[:, 0]  # (W, T)
        figures |= {f"ade_{name}": distance.mean(-1), f"fde_{name}": distance[:, -1]}
    return figures


def main() -> None:
    parser = checkpoint_parser(__doc__)
    args = parser.parse_args()
    torch.set_num_threads(1)
    archive = load_archive(args.data)
    for path in args.checkpoints:
        _, config, windows = checkpoint_windows(archive, path, args.split)
        predictor = Predictor.from_checkpoint(path)
        if config.train.method != "dmmgan" or not predictor.model.config.use_pose_for_hip:
            raise SystemExit(f"{path}: not a DMMGAN whose hip module reads the pose")
        motion, t_obs = windows.gather(), windows.protocol.observed_frames
        chunks = [hip_figures(predictor, motion[begin:begin + 256], t_obs)
                  for begin in range(0, len(motion), 256)]
        print(json.dumps({"checkpoint": path, "split": args.split, "windows": len(motion),
                          **{name: round(float(np.concatenate([c[name] for c in chunks]).mean()), 4)
                             for name in chunks[0]}}))


if __name__ == "__main__":
    main()
