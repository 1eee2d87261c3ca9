"""Which poses of the pose prior's bank a checkpoint's samples sit on, and which bank poses are alone.

    .venv/bin/python benchmarks/prior_bank.py --data path/to/h36m.npz runs/a/best.pt [--split val]
        [--isolation 1.5]

The pose prior (``dmmgan.pose_prior``) charges a generated pose only for its distance to the
nearest pose of its bank beyond a margin, so a sample may sit on any bank pose for free, a lone
one too. For each checkpoint, this rebuilds the bank that its run trained with (its own
``pose_prior_poses`` and ``pose_prior_isolation``) and prints one JSON line: the bank's
nearest-other-pose distances (percentiles, and how many poses lie alone beyond 1, 1.5 and 2
margins), then per sample, at the four future frames that the prior sees: the share of its
poses beyond the margin, the share within the margin of a pose that is alone beyond
``--isolation`` margins of every other pose of that bank (a lone pose), how many distinct bank poses it uses
and the share of the commonest; and at the last frame its implausible share by the realism
metric (``evaluate``'s reference and cut), for comparison.
"""

from __future__ import annotations

import json

import numpy as np
import torch

from checkpoint_windows import checkpoint_parser, checkpoint_windows, training_reference
from dmmgan import metrics
from dmmgan.data import load_archive
from dmmgan.pose_prior import PosePrior, isolated_rows, nearest_other_distances, nearest_rows
from dmmgan.predict import Predictor
from dmmgan.skeleton import hip_joints
from dmmgan.windows import make_windows


def main() -> None:
    parser = checkpoint_parser(__doc__)
    parser.add_argument("--isolation", type=float, default=1.5,
                        help="margins beyond which a bank pose counts as alone (default 1.5)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    archive = load_archive(args.data)
    for path in args.checkpoints:
        _, config, windows = checkpoint_windows(archive, path, args.split)
        train = make_windows(archive, windows.protocol, "train", config.split)
        whole = PosePrior.build(train, size=config.train.pose_prior_poses)
        used = PosePrior.build(train, size=config.train.pose_prior_poses,
                               isolation=config.train.pose_prior_isolation)
        bank, margin = used.bank.numpy(), used.margin
        others = nearest_other_distances(whole.bank.numpy())
        lone = bank[isolated_rows(bank, args.isolation * margin)]  # lone in the bank it used
        motion, t_obs = windows.gather(), windows.protocol.observed_frames
        predictor = Predictor.from_checkpoint(path)
        predicted = np.concatenate([predictor.predict_numpy(motion[begin:begin + 256, :t_obs])
                                    for begin in range(0, len(motion), 256)])  # (W, N, T, J, 3)
        left, right = hip_joints(windows.skeleton)
        frames = predicted.shape[2]
        every = max(frames // 4, 1)  # the prior's four frames, as in dmmgan.train
        canonical = metrics.canonical_poses(predicted[:, :, every - 1::every], left_hip=left,
                                            right_hip=right)  # (W, N, 4, D)
        reference = training_reference(archive, config, windows)
        truth = metrics.canonical_poses(motion[:, -1], left_hip=left, right_hip=right)
        cut = float(np.percentile(metrics.nearest_distances(truth, reference), 95))
        samples = []
        for n in range(canonical.shape[1]):
            poses = canonical[:, n].reshape(-1, canonical.shape[-1])
            rows = nearest_rows(torch.from_numpy(poses.astype(np.float32)), used.bank).numpy()
            distance = np.linalg.norm(poses - bank[rows], axis=-1)
            near_lone = (metrics.nearest_distances(poses, lone) <= margin if len(lone)
                         else np.zeros(len(poses), bool))
            counts = np.bincount(rows)
            last = metrics.nearest_distances(canonical[:, n, -1], reference)
            samples.append({"beyond_margin": round(float((distance > margin).mean()), 3),
                            "near_lone_pose": round(float(near_lone.mean()), 3),
                            "distinct_bank_poses": int((counts > 0).sum()),
                            "commonest_share": round(float(counts.max() / len(rows)), 3),
                            "implausible_last_frame": round(float((last > cut).mean()), 3)})
        print(json.dumps({
            "checkpoint": path, "split": args.split, "bank": len(bank), "margin": round(margin, 4),
            "isolation": config.train.pose_prior_isolation, "metric_cut": round(cut, 4),
            "nearest_other_percentiles": {str(q): round(float(np.percentile(others, q)), 3)
                                          for q in (50, 95, 99, 99.9)},
            "alone_beyond": {str(k): int((others > k * margin).sum()) for k in (1, 1.5, 2)},
            "samples": samples}))


if __name__ == "__main__":
    main()
