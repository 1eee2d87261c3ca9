"""What an explorer's slot is worth as a second guess near a likely sample instead.

    .venv/bin/python benchmarks/explorer_swap.py --data path/to/h36m.npz runs/a/best.pt \\
        --swap 6:0 [--swap 7:3 ...] [--sigma 0 --sigma 0.5 ...] [--split val]

A DMMGAN checkpoint's sample ``SLOT`` (for example an explorer that seldom wins) is replaced
by generator ``SOURCE``'s roll-out from its own prior plus Gaussian noise of ``sigma`` times
each prior coordinate's spread over the batch and the samples (``sigma = 0``: an exact copy of
sample ``SOURCE``, which measures the slot's worth). The hip module then runs on the new poses
as it would on the model's. Evaluated on the checkpoint's validation split unless ``--split``,
once as it is and once per ``--sigma`` with every ``--swap`` applied together; prints one JSON
line each.
"""

from __future__ import annotations

import json
import types

import torch

from checkpoint_windows import checkpoint_parser, loaded_checkpoints
from dmmgan.data import load_archive
from dmmgan.evaluate import evaluate

KEEP = ("apd", "ade", "fde", "mmade", "mmfde", "ade_hip", "fde_hip", "implausible@2s", "off_floor@2s")


def swapped_forward(module, plain, swaps: list[tuple[int, int]], sigma: float, seed: int):
    """``PoseModule.forward`` (``plain``, the module's own) with each ``(slot, source)`` of
    ``swaps`` applied: the module rolled out a second time from its priors plus noise, and
    sample ``source`` of that roll-out put in ``slot``."""
    draws = torch.Generator().manual_seed(seed)
    priors = module.priors

    def noisy_priors(observed_pose, observed_hip=None):  # -> (B, N, Z)
        z = priors(observed_pose, observed_hip)
        return z + sigma * z.std(dim=(0, 1), keepdim=True) * torch.randn(z.shape, generator=draws)

    def forward(self, observed_pose, observed_hip=None):  # (B, T_obs, P) -> (B, N, T_pred, P)
        futures = plain(observed_pose, observed_hip).clone()
        self.priors = noisy_priors
        try:
            rollouts = plain(observed_pose, observed_hip)
        finally:
            del self.priors
        for slot, source in swaps:
            futures[:, slot] = rollouts[:, source]
        return futures

    return types.MethodType(forward, module)


def main() -> None:
    parser = checkpoint_parser(__doc__)
    parser.add_argument("--swap", action="append", required=True, metavar="SLOT:SOURCE")
    parser.add_argument("--sigma", type=float, action="append", help="default: 0 and 0.5")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    swaps = [tuple(int(part) for part in swap.split(":")) for swap in args.swap]
    torch.set_num_threads(1)
    archive = load_archive(args.data)
    for path, windows, reference, predictor in loaded_checkpoints(archive, args.checkpoints, args.split):
        module = predictor.model.pose_module
        if not hasattr(module, "bank"):
            parser.error(f"{path}: the swap needs separate generators (share_generators = false)")
        plain = module.forward
        for sigma in [None, *(args.sigma or [0.0, 0.5])]:
            module.forward = (plain if sigma is None
                              else swapped_forward(module, plain, swaps, sigma, args.seed))
            report = evaluate(predictor.predict_numpy, windows, progress=False,
                              realism_reference=reference)
            print(json.dumps({"checkpoint": path, "split": args.split,
                              "swaps": [] if sigma is None else swaps, "sigma": sigma,
                              **{k: round(report["metrics"][k], 4) for k in KEEP},
                              "useful_samples": [round(x, 3) for x in report["useful_samples"]]}),
                  flush=True)
        module.forward = plain


if __name__ == "__main__":
    main()
