"""What ``Predictor(..., smoothing=)`` is worth when a tracker's jitter reaches the history at
its own rate.

    .venv/bin/python benchmarks/smoothing.py --data path/to/h36m.npz [--noise 0 --noise 0.02 ...]
        [--width 0.4 ...] [--degree 2] [--seed 0] runs/a/best.pt [...]

``benchmarks/noisy_input.py`` adds its noise to the model's own frames (10 FPS), where there is
nothing to average. Here each validation window's history is taken at the archive's source
rate (50 Hz for Human3.6M) instead, with enough frames before it for the widest window,
Gaussian noise of ``--noise`` metres is added to every coordinate of every source frame (the
same draw for every checkpoint and width), and the history is brought to the model's rate
twice: as ``Predictor(history, fps=...)`` does by default (the source frames on the model's
grid, taken as they are) and with ``smoothing=`` each ``--width`` (seconds;
:func:`dmmgan.resample.smooth_history`, a local polynomial fit of ``--degree``). The futures
are scored against the clean truth. One JSON line per checkpoint, noise level and width
(``width`` 0: no smoothing). Windows that start less than the widest half-window after their
sequence's first frame repeat that first frame before it.
"""

from __future__ import annotations

import json
import math

import numpy as np
import torch

from checkpoint_windows import checkpoint_parser, loaded_checkpoints
from dmmgan.data import load_archive
from dmmgan.evaluate import evaluate
from dmmgan.resample import SMOOTHING_DEGREE, resample_sequence, smooth_history
from dmmgan.windows import WindowSet

KEEP = ("ade", "fde", "mmade", "mmfde", "ade_hip", "fde_hip")


def source_histories(archive, windows: WindowSet, before: int) -> np.ndarray:
    """Each window's observed frames at the protocol's source rate, with ``before`` more frames
    ahead of them -> ``(W, before + 1 + (T_obs - 1) * frame_step, J, 3)`` float64."""
    protocol = windows.protocol
    span = (protocol.observed_frames - 1) * protocol.frame_step
    histories = []
    for key, start in zip(windows.keys, windows.starts):
        joints = resample_sequence(archive.sequences[key], archive.fps, protocol.source_fps)
        first = int(start) - before
        piece = joints[max(first, 0):int(start) + span + 1]
        if first < 0:
            piece = np.concatenate([np.repeat(piece[:1], -first, axis=0), piece])
        histories.append(piece)
    return np.stack(histories).astype(np.float64)


def main() -> None:
    parser = checkpoint_parser(__doc__)
    parser.add_argument("--noise", type=float, action="append",
                        help="metres of noise on each source frame (repeatable; default 0 and 0.02)")
    parser.add_argument("--width", type=float, action="append",
                        help="seconds of the local fit (repeatable; default 0.4)")
    parser.add_argument("--degree", type=int, default=SMOOTHING_DEGREE)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    levels, widths = args.noise or [0.0, 0.02], args.width or [0.4]
    if any(not sigma >= 0 for sigma in levels) or any(not width > 0 for width in widths):
        parser.error("--noise must be >= 0 and --width > 0")
    torch.set_num_threads(1)
    archive = load_archive(args.data)
    for path, windows, _, predictor in loaded_checkpoints(archive, args.checkpoints, args.split,
                                                         realism=False):
        protocol = windows.protocol
        before = math.ceil(max(widths) / 2 * protocol.source_fps)
        clean = source_histories(archive, windows, before)
        on_grid = np.arange(clean.shape[1] - 1 - (protocol.observed_frames - 1) * protocol.frame_step,
                            clean.shape[1], protocol.frame_step)
        for sigma in levels:
            noisy = clean + sigma * np.random.default_rng(args.seed).standard_normal(clean.shape)
            for width in (0.0, *widths):
                histories = (noisy[:, on_grid] if width == 0 else
                             smooth_history(noisy, protocol.source_fps, protocol.fps,
                                            protocol.observed_frames, width=width, degree=args.degree))
                position = {"next": 0}

                def predict(observed: np.ndarray) -> np.ndarray:
                    # evaluate() asks for the windows in order: serve the same windows' noisy
                    # (or smoothed) source histories, checked against the clean ones asked for.
                    start = position["next"]
                    position["next"] += len(observed)
                    if not np.allclose(observed, clean[start:start + len(observed), on_grid], atol=1e-4):
                        raise RuntimeError("evaluate() asked for the windows out of order")
                    return predictor.predict_numpy(histories[start:start + len(observed)])

                report = evaluate(predict, windows, progress=False)
                print(json.dumps({"checkpoint": path, "split": args.split, "noise": sigma,
                                  "width": width, "degree": args.degree if width else None,
                                  **{k: round(report["metrics"][k], 4) for k in KEEP}}), flush=True)


if __name__ == "__main__":
    main()
