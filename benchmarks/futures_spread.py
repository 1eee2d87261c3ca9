"""How far apart the real continuations of one pose are: the APD that the data itself gives.

    .venv/bin/python benchmarks/futures_spread.py --data path/to/h36m.npz [--threshold 0.5]

For each validation window (the tails of the training sequences), the training windows whose
pose at the last observed frame is within ``--threshold`` metres (the 48-D hip-relative pose
distance; 0.5 is the multimodal metrics' grouping, EVALUATION.md) of its own, and the APD
(``dmmgan.metrics.apd``) of up to ``--futures`` of their futures, drawn at random: the
diversity of N futures drawn from the data's own continuations of that pose. Only the last
pose conditions them, not the whole history, so this is if anything more spread than the
futures of one history. Prints one JSON line: the mean and median over the windows that have
at least two neighbours, their count, and the median number of neighbours. The training
windows are subsampled (``--pool``) to keep the distance matrix small.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from dmmgan.data import load_archive
from dmmgan.metrics import apd
from dmmgan.protocols import get_protocol
from dmmgan.representation import pose_vectors
from dmmgan.windows import make_windows


def neighbour_futures_apd(last_pose: np.ndarray, pool_last_pose: np.ndarray,
                          pool_future: np.ndarray, threshold: float, futures: int,
                          rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``last_pose (W, D)``, ``pool_last_pose (R, D)``, ``pool_future (R, T, D)`` -> the APD of
    each window's neighbours' futures ``(W,)`` (NaN with fewer than two neighbours) and the
    number of neighbours ``(W,)``."""
    spreads, counts = np.full(len(last_pose), np.nan), np.zeros(len(last_pose), dtype=int)
    for i, pose in enumerate(last_pose):
        near = np.flatnonzero(np.linalg.norm(pool_last_pose - pose, axis=-1) < threshold)
        counts[i] = len(near)
        if len(near) >= 2:
            chosen = rng.permutation(near)[:futures]
            spreads[i] = apd(pool_future[chosen][None])[0]
    return spreads, counts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--protocol", default="dmmgan")
    parser.add_argument("--threshold", type=float, default=0.5)
    parser.add_argument("--futures", type=int, default=50)
    parser.add_argument("--pool", type=int, default=40_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    archive, protocol = load_archive(args.data), get_protocol(args.protocol)
    rng = np.random.default_rng(args.seed)
    train, val = make_windows(archive, protocol, "train"), make_windows(archive, protocol, "val")
    t_obs = protocol.observed_frames
    pool = train.gather(np.sort(rng.choice(len(train), min(len(train), args.pool), replace=False)))
    windows = val.gather()
    spreads, counts = neighbour_futures_apd(
        pose_vectors(windows[:, t_obs - 1]), pose_vectors(pool[:, t_obs - 1]),
        pose_vectors(pool[:, t_obs:]), args.threshold, args.futures, rng)
    found = ~np.isnan(spreads)
    print(json.dumps({"protocol": protocol.name, "threshold": args.threshold,
                      "val_windows": len(windows), "pool": len(pool),
                      "windows_with_neighbours": int(found.sum()),
                      "median_neighbours": float(np.median(counts)),
                      "apd_mean": round(float(spreads[found].mean()), 3),
                      "apd_median": round(float(np.median(spreads[found])), 3)}))


if __name__ == "__main__":
    main()
