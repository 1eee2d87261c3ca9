"""What would a narrower hip GRU save? Batch-1 latency of untrained models of the row's sizes.

    .venv/bin/python benchmarks/hip_width.py [--widths 128 64] [--rounds 5] [--repeats 200]

Builds one untrained DMMGAN per ``hip_gru_hidden`` width, with the sizes of
``benchmarks/configs/h36m-dmmgan-v10d-2proc.toml`` otherwise (ten generators of width 64, the
facing frame), and times one ``Predictor`` call (N = 10, 2 s ahead, one thread) on a synthetic
history; the models take turns, ``--rounds`` times. Latency depends on the sizes, not on the
weights, so no training is needed to see the saving. Prints JSON: each width's median.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from dmmgan.config import RunConfig
from dmmgan.data import load_archive
from dmmgan.methods import build_model
from dmmgan.model import ModelConfig
from dmmgan.predict import Predictor
from dmmgan.protocols import get_protocol
from dmmgan.representation import Normalizer
from dmmgan.windows import make_windows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--widths", type=int, nargs="+", default=[128, 64])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args()
    torch.set_num_threads(1)
    archive, protocol = load_archive("synthetic"), get_protocol("dmmgan")
    windows = make_windows(archive, protocol, "test")
    normalizer = Normalizer.fit(windows.gather(), protocol.observed_frames - 1)
    history = windows.gather(np.array([5]))[0, :protocol.observed_frames]
    predictors = {}
    for width in args.widths:
        torch.manual_seed(0)
        sizes = ModelConfig(share_generators=False, gru_hidden=64, hip_gru_hidden=width, heading="facing")
        model = build_model(RunConfig(model=sizes).resolved(protocol, archive.skeleton).model).eval()
        predictors[width] = Predictor(model=model, normalizer=normalizer, protocol=protocol,
                                      skeleton=archive.skeleton, num_threads=1)
        for _ in range(50):  # warm-up
            predictors[width](history)
    times: dict[int, list[float]] = {width: [] for width in args.widths}
    for _ in range(args.rounds):
        for width, predictor in predictors.items():
            for _ in range(args.repeats):
                start = time.perf_counter()
                predictor(history)
                times[width].append(time.perf_counter() - start)
    print(json.dumps({"predictor_1_thread_median_ms": {
        f"hip_gru_hidden={width}": round(float(np.median(values)) * 1e3, 3) for width, values in times.items()}}))


if __name__ == "__main__":
    main()
