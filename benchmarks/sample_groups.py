"""APD within and between two groups of a checkpoint's samples, and how often each group wins.

    .venv/bin/python benchmarks/sample_groups.py --data path/to/h36m.npz runs/a/best.pt [--split val]

With ``[train] similarity_samples = k`` the first N - k samples ("likely") are left to the data
terms and the last k ("explorers") are spread by the similarity loss; ``--explorers`` overrides
k (a checkpoint without the split is reported as one group). Prints one JSON line per
checkpoint: the mean pairwise distance (APD's) within the likely samples, within the
explorers and between the two groups, the APD of all N, the best-of-N ADE and FDE of all samples
and of each group alone, each sample's share of wins, and each sample's worth: the best-of-N ADE
and FDE of the other N - 1 without it (the validation split unless --split).
"""

from __future__ import annotations

import json

import numpy as np
import torch

from dmmgan import metrics
from checkpoint_windows import checkpoint_parser, checkpoint_windows
from dmmgan.data import load_archive
from dmmgan.predict import Predictor
from dmmgan.representation import pose_vectors


def mean_distance(flat: np.ndarray, first: np.ndarray, second: np.ndarray) -> float | None:
    """The mean L2 distance between samples of group ``first`` and of group ``second`` (bool
    ``(N,)`` each; the same group: its unordered pairs), ``flat (W, N, F)``."""
    pairs = first[:, None] & second[None]
    if (first == second).all():
        pairs = np.triu(pairs, 1)
    if not pairs.any():
        return None
    rows, columns = np.nonzero(pairs)
    return float(np.linalg.norm(flat[:, rows] - flat[:, columns], axis=-1).mean())


def main() -> None:
    parser = checkpoint_parser(__doc__)
    parser.add_argument("--explorers", type=int, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    archive = load_archive(args.data)
    for path in args.checkpoints:
        _, config, windows = checkpoint_windows(archive, path, args.split)
        motion, t_obs = windows.gather(), windows.protocol.observed_frames
        predictor = Predictor.from_checkpoint(path)
        predicted = np.concatenate([predictor.predict_numpy(motion[begin:begin + 256, :t_obs])
                                    for begin in range(0, len(motion), 256)])
        pred_pose, true_pose = pose_vectors(predicted), pose_vectors(motion[:, t_obs:])  # (W, N, T, D), (W, T, D)
        num_samples = pred_pose.shape[1]
        explorers = config.train.similarity_samples if args.explorers is None else args.explorers
        likely = np.arange(num_samples) < num_samples - explorers
        flat = pred_pose.reshape(len(pred_pose), num_samples, -1)
        distance = metrics.frame_distances(pred_pose, true_pose)  # (W, N, T)
        ade, fde = distance.mean(-1), distance[..., -1]  # (W, N) each
        others = ~np.eye(num_samples, dtype=bool)  # row n: every sample but n
        print(json.dumps({
            "checkpoint": path, "split": args.split, "explorers": int((~likely).sum()),
            "apd": float(metrics.apd(pred_pose).mean()),
            "apd_likely": mean_distance(flat, likely, likely),
            "apd_explorers": mean_distance(flat, ~likely, ~likely),
            "apd_between": mean_distance(flat, likely, ~likely),
            "ade": float(ade.min(1).mean()),
            "ade_likely": float(ade[:, likely].min(1).mean()) if likely.any() else None,
            "ade_explorers": float(ade[:, ~likely].min(1).mean()) if (~likely).any() else None,
            "fde": float(fde.min(1).mean()),
            "fde_likely": float(fde[:, likely].min(1).mean()) if likely.any() else None,
            "fde_explorers": float(fde[:, ~likely].min(1).mean()) if (~likely).any() else None,
            "ade_without": [round(float(ade[:, keep].min(1).mean()), 4) for keep in others],
            "fde_without": [round(float(fde[:, keep].min(1).mean()), 4) for keep in others],
            "wins": (np.bincount(ade.argmin(1), minlength=num_samples) / len(ade)).round(4).tolist(),
        }))


if __name__ == "__main__":
    main()
