"""What ``[model] hip_mirror`` is worth to a trained checkpoint, off against on.

    .venv/bin/python benchmarks/mirror_average.py --data path/to/h36m.npz runs/a/best.pt [...] [--split val]

``hip_mirror`` changes prediction only (training is the same), so any checkpoint of ``heading =
"facing"`` on a skeleton with left/right pairs can be evaluated with it off and on. Each is
evaluated on its validation split unless ``--split``, once as it was trained and once with the
option flipped; one JSON line each (``dmmgan evaluate --hip-mirror on|off`` gives one of
them). Session 41's first version of this script (commit 4816591) also measured the mean taken
on the heights too, and the mean of whole samples.
"""

from __future__ import annotations

import json

import torch

from checkpoint_windows import checkpoint_parser, loaded_checkpoints
from dmmgan.data import load_archive
from dmmgan.evaluate import evaluate
from dmmgan.predict import Predictor

KEEP = ("apd", "ade", "fde", "mmade", "mmfde", "ade_hip", "fde_hip", "implausible@2s",
        "off_floor@2s", "limb_stretch")


def main() -> None:
    parser = checkpoint_parser(__doc__)
    args = parser.parse_args()
    torch.set_num_threads(1)
    archive = load_archive(args.data)
    for path, windows, reference, predictor in loaded_checkpoints(archive, args.checkpoints, args.split):
        flipped = not getattr(predictor.model.config, "hip_mirror", False)
        for predictor in (predictor, Predictor.from_checkpoint(path, hip_mirror=flipped)):
            report = evaluate(predictor.predict_numpy, windows, progress=False,
                              realism_reference=reference)
            print(json.dumps({"checkpoint": path, "split": args.split,
                              "hip_mirror": predictor.model.config.hip_mirror,
                              **{k: round(report["metrics"][k], 4) for k in KEEP},
                              "useful_samples": [round(x, 3) for x in report["useful_samples"]]}),
                  flush=True)


if __name__ == "__main__":
    main()
