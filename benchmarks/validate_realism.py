"""Evaluate checkpoints on the validation split with the realism metrics (model choice, A/B runs).

    .venv/bin/python benchmarks/validate_realism.py --data path/to/h36m.npz runs/a/best.pt runs/b/best.pt

Prints one JSON line per checkpoint: its step and the main, realism and sample-share figures on
the validation split (never the test split), with the training split as the realism reference.
"""

from __future__ import annotations

import argparse
import json

import torch

from checkpoint_windows import checkpoint_windows, training_reference
from dmmgan.data import load_archive
from dmmgan.evaluate import evaluate
from dmmgan.predict import Predictor


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--val-fraction", type=float, default=None,
                        help="cut validation as the tails of this fraction of each training "
                             "sequence instead of the checkpoint's own split: for a run that "
                             "trained on every frame ([split] val_fraction = 0), whose realism "
                             "there still measures its bodies (its accuracy there is on seen frames)")
    parser.add_argument("checkpoints", nargs="+")
    args = parser.parse_args()
    torch.set_num_threads(1)
    archive = load_archive(args.data)
    for path in args.checkpoints:
        content, config, windows = checkpoint_windows(archive, path, "val", args.val_fraction)
        report = evaluate(Predictor.from_checkpoint(path).predict_numpy, windows, progress=False,
                          realism_reference=training_reference(archive, config, windows))
        keep = ("apd", "ade", "fde", "mmade", "mmfde", "ade_hip", "fde_hip", "limb_stretch",
                "implausible@1s", "implausible@2s", "off_floor@1s", "off_floor@2s", "jump", "effective_samples")
        print(json.dumps({"checkpoint": path, "step": content["state"]["step"],
                          **{k: round(report["metrics"][k], 4) for k in keep if k in report["metrics"]},
                          "useful_samples": [round(x, 3) for x in report.get("useful_samples", [])],
                          **{key: [round(x, 3) for x in report.get(key, [])]
                             for key in ("implausible_per_sample@2s", "off_floor_per_sample@2s")}}))


if __name__ == "__main__":
    main()
