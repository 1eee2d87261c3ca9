"""How far each sample of a checkpoint goes from every future that a similar training history led to.

    .venv/bin/python benchmarks/reach.py --data path/to/h36m.npz runs/a/best.pt [--split val]

For each window of the split, the multimodal pool of the checkpoint's run (rebuilt from its
config and seed, as ``dmmgan train`` builds it) gives up to ``multimodal_futures`` futures of
training windows whose last observed pose is within ``multimodal_threshold`` of the window's
own. Each sample's distance to the nearest of them (``losses.reach_distances``: the mean over
the future frames of the pose vector's L2 norm, metres, in the model's frame) says whether some
real continuation of a similar history goes where that sample goes. Prints one JSON line per
checkpoint: the run's reach margin (``train.reach_margin``, the 95th percentile of that distance
for true training futures), then for the split's true futures and for every sample the median
distance and the share beyond the margin.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import torch

from checkpoint_windows import checkpoint_parser, checkpoint_windows
from dmmgan import losses
from dmmgan.data import load_archive
from dmmgan.predict import Predictor
from dmmgan.representation import pose_vectors
from dmmgan.train import build_trainer
from dmmgan.windows import make_windows


def main() -> None:
    parser = checkpoint_parser(__doc__)
    args = parser.parse_args()
    torch.set_num_threads(1)
    archive = load_archive(args.data)
    for path in args.checkpoints:
        _, config, windows = checkpoint_windows(archive, path, args.split)
        if config.train.multimodal_weight == 0:
            raise SystemExit(f"{path} trained without the multimodal pool (multimodal_weight = 0)")
        # reach_weight on, so that the trainer measures the margin; nothing is trained.
        config = replace(config, train=replace(config.train, reach_weight=config.train.reach_weight or 1.0))
        protocol = windows.protocol
        trainer = build_trainer(config, protocol, archive,
                                make_windows(archive, protocol, "train", config.split))
        predictor, t_obs = Predictor.from_checkpoint(path), protocol.observed_frames
        motion = torch.from_numpy(windows.gather())  # (W, T, J, 3)
        predicted = torch.from_numpy(np.concatenate(
            [predictor.predict_numpy(motion[begin:begin + 256, :t_obs].numpy())
             for begin in range(0, len(motion), 256)]))  # (W, N, T_pred, J, 3)

        def model_poses(whole: torch.Tensor) -> torch.Tensor:
            """``(W, T, J, 3)`` global -> ``(W, T, P)`` metres, in the model's frame."""
            turned = predictor.to_model_frame(whole, t_obs - 1)[0]
            return torch.from_numpy(pose_vectors(turned.numpy())).float()

        observed_and_truth = model_poses(motion)  # (W, T, P)
        truth, last = observed_and_truth[:, t_obs:], observed_and_truth[:, t_obs - 1]
        samples = torch.stack([model_poses(torch.cat([motion[:, :t_obs], predicted[:, n]], 1))[:, t_obs:]
                               for n in range(predicted.shape[1])], 1)  # (W, N, T_pred, P)
        stats = {key: torch.from_numpy(value) for key, value in trainer.normalizer.to_arrays().items()}
        # Another split's windows share no sequence with the pool's: -1 excludes none.
        futures, valid = trainer.pool.neighbours_of(
            last, torch.full((len(last),), -1), torch.Generator().manual_seed(config.train.seed))
        futures = futures * stats["pose_std"] + stats["pose_mean"]  # (W, K, T_pred, P)
        has = valid.any(dim=1)
        margin = trainer.reach_margin

        def summary(distance: torch.Tensor) -> dict[str, float]:
            distance = distance[has]
            return {"median": round(float(distance.median()), 3),
                    "beyond_margin": round(float((distance > margin).float().mean()), 3)}

        with torch.no_grad():
            per_sample = losses.reach_distances(samples, futures, valid)  # (W, N)
            print(json.dumps({
                "checkpoint": path, "split": args.split, "margin": round(margin, 4),
                "windows": len(motion), "with_pseudo_futures": int(has.sum()),
                "truth": summary(losses.reach_distances(truth[:, None], futures, valid)[:, 0]),
                "samples": [summary(per_sample[:, n]) for n in range(per_sample.shape[1])]}))


if __name__ == "__main__":
    main()
