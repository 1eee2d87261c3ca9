"""What averaging a prediction with the prediction of the mirrored history is worth.

    .venv/bin/python benchmarks/mirror_average.py --data path/to/h36m.npz runs/a/best.pt [--split val]

A model trained with ``augment_mirror`` has seen each motion and its mirror image, but is not
mirror-symmetric by construction. For a checkpoint of ``heading = "facing"`` this evaluates,
on its validation split unless ``--split``, three ways to predict (one JSON line each):

- ``plain``: the model as it is;
- ``hip``: each sample's poses as they are, and its hip trajectory the mean of the hip module's
  trajectory for those poses and of its trajectory for the mirror image of the history and of
  those poses, mirrored back (the pairing of sample and trajectory is kept);
- ``hip-xy``: the same with the mean taken on the floor plane only, each height as the model
  has it;
- ``all``: sample ``k`` the mean of the model's sample ``k`` and of its sample ``k`` for the
  mirrored history, mirrored back (poses and hips).
"""

from __future__ import annotations

import json

import numpy as np
import torch

from checkpoint_windows import checkpoint_parser, loaded_checkpoints
from dmmgan.data import load_archive
from dmmgan.evaluate import evaluate
from dmmgan.predict import Predictor
from dmmgan.representation import turned

KEEP = ("apd", "ade", "fde", "mmade", "mmfde", "ade_hip", "fde_hip", "implausible@2s",
        "off_floor@2s", "limb_stretch")


def mirrored(joints: torch.Tensor, order: list[int]) -> torch.Tensor:
    """``joints (..., J, 3)`` in a facing frame -> their mirror image across its x = 0 plane,
    left and right swapped. A body in the facing frame stays in it."""
    return joints[..., order, :] * joints.new_tensor([-1.0, 1.0, 1.0])


def mirror_predict(predictor: Predictor, mode: str):
    """A ``predict_numpy``-like function ``observed (B, T_obs, J, 3) -> (B, N, T_pred, J, 3)``
    that averages with the mirror image as ``mode`` ("hip", "hip-xy" or "all") says."""
    model, stats = predictor.model, predictor.stats
    order = list(predictor.skeleton.mirror_order)

    @torch.inference_mode()
    def predict(observed: np.ndarray) -> np.ndarray:
        observed = np.asarray(observed, dtype=np.float64)
        origin = observed[:, -1:, :1]  # (B, 1, 1, 3)
        history = torch.as_tensor((observed - origin).astype(np.float32))
        history, turn = predictor.to_model_frame(history)
        pose, hip = model(*predictor.encode(history))
        local = predictor.decode(pose, hip, history[:, -1, 0])  # (B, N, T_pred, J, 3)
        mirror_history = mirrored(history, order)
        mirror_pose, mirror_hip = predictor.encode(mirror_history)
        if mode in ("hip", "hip-xy"):
            mirror_future = mirrored(local, order)
            future_pose = (mirror_future[..., 1:, :] - mirror_future[..., :1, :]).flatten(-2)
            future_pose = (future_pose - stats["pose_mean"]) / stats["pose_std"]
            other = model.predict_hip(mirror_hip, future_pose)  # (B, N, T_pred, 3)
            other = other * stats["hip_std"] + stats["hip_mean"]
            other = other * other.new_tensor([-1.0, 1.0, 1.0])
            shift = (other - local[..., 0, :]) / 2  # (B, N, T_pred, 3)
            if mode == "hip-xy":  # the height as the model has it
                shift = shift * shift.new_tensor([1.0, 1.0, 0.0])
            local = local + shift[..., None, :]
        else:
            other = predictor.decode(*model(mirror_pose, mirror_hip), mirror_history[:, -1, 0])
            local = (local + mirrored(other, order)) / 2
        if turn is not None:
            local = turned(local, turn, back=True)
        return local.numpy() + origin[:, None]

    return predict


def main() -> None:
    parser = checkpoint_parser(__doc__)
    parser.add_argument("--mode", action="append", choices=("plain", "hip", "hip-xy", "all"),
                        help="default: all four")
    args = parser.parse_args()
    torch.set_num_threads(1)
    archive = load_archive(args.data)
    for path, windows, reference, predictor in loaded_checkpoints(archive, args.checkpoints, args.split):
        if predictor.facing_hips is None:
            parser.error(f"{path}: the mirror image needs a model of heading = 'facing'")
        for mode in args.mode or ("plain", "hip", "hip-xy", "all"):
            predict = predictor.predict_numpy if mode == "plain" else mirror_predict(predictor, mode)
            report = evaluate(predict, windows, progress=False, realism_reference=reference)
            print(json.dumps({"checkpoint": path, "split": args.split, "mode": mode,
                              **{k: round(report["metrics"][k], 4) for k in KEEP},
                              "useful_samples": [round(x, 3) for x in report["useful_samples"]]}),
                  flush=True)


if __name__ == "__main__":
    main()
