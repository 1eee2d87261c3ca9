"""How many chunks should a bank of separate generators roll out in? Prints JSON.

    python benchmarks/bank_chunks.py [--checkpoint runs/NAME/best.pt] [--rounds 5] [--repeats 40]

A batch-1 prediction of a model with separate generators (``share_generators = false``) reads
every generator's weights at every roll-out step (2.9 MB at N = 10, H = 128). The bank rolls
out in chunks of generators whose per-step weights fit in ``GeneratorBank.chunk_bytes``. This
times one ``Predictor`` call (batch 1, one thread) with the bank in 1, 2, 3, 5 and 10 chunks
(``chunk_bytes`` set to the weights' bytes over the count), in turns, for ``--rounds`` rounds
of ``--repeats`` calls each, and gives the median, the ratio of the one-chunk median to it
(above 1: faster than one chunk) and the largest difference of the futures from the one-chunk
ones (metres). Without ``--checkpoint`` an untrained model of the
default sizes with separate generators is timed: the cost depends on the sizes, not on the
weights.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

import numpy as np
import torch

from dmmgan.config import RunConfig
from dmmgan.model import DMMGAN
from dmmgan.predict import Predictor
from dmmgan.protocols import get_protocol
from dmmgan.representation import Normalizer
from dmmgan.skeleton import H36M_17
from dmmgan.synthetic import generate_synthetic_archive

CHUNKS = (1, 2, 3, 5, 10)


def untrained_bank_predictor() -> Predictor:
    protocol = get_protocol("dmmgan")
    config = RunConfig.from_dict({"model": {"share_generators": False}}).resolved(protocol, H36M_17)
    model = DMMGAN(config.model).eval()
    pose_dim = config.model.pose_dim
    normalizer = Normalizer(pose_mean=np.zeros(pose_dim, np.float32), pose_std=np.full(pose_dim, 0.2, np.float32),
                            hip_mean=np.zeros(3, np.float32), hip_std=np.ones(3, np.float32))
    return Predictor(model=model, normalizer=normalizer, protocol=protocol, skeleton=H36M_17)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", help="a checkpoint with separate generators")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=40)
    args = parser.parse_args()
    torch.set_num_threads(1)
    predictor = Predictor.from_checkpoint(args.checkpoint) if args.checkpoint else untrained_bank_predictor()
    bank = getattr(predictor.model.pose_module, "bank", None)
    if bank is None:
        raise SystemExit("this model shares one generator: it has no bank to chunk")
    protocol = predictor.protocol
    walk = next(iter(generate_synthetic_archive(subjects=("S9",), sequences_per_subject=1, frames=500,
                                                fps=protocol.source_fps).values()))[::protocol.frame_step]
    history = walk[:protocol.observed_frames]
    per_step = (bank.weight_hh[0].numel() + bank.head_weight[0].numel()
                + bank.weight_hh.shape[1] * bank.pose_dim) * bank.weight_hh.element_size()
    groups = bank.weight_hh.shape[0]
    sizes = {chunks: -(-per_step * groups // chunks) for chunks in CHUNKS if chunks <= groups}
    times: dict[int, list[float]] = {chunks: [] for chunks in sizes}
    futures = {}
    for _ in range(args.rounds):
        for name, size in sizes.items():
            bank.chunk_bytes = size
            futures[name] = predictor(history).joints
            for _ in range(3):
                predictor(history)
            for _ in range(args.repeats):
                start = time.perf_counter()
                predictor(history)
                times[name].append(time.perf_counter() - start)
    one = statistics.median(times[1])
    report = {"checkpoint": args.checkpoint, "machine": platform.processor() or platform.machine(),
              "torch": torch.__version__, "threads": 1, "generators": groups,
              "weights_per_step_bytes": per_step * groups, "rounds": args.rounds,
              "repeats": args.repeats, "chunks": {}}
    for name, size in sizes.items():
        median = statistics.median(times[name])
        report["chunks"][name] = {
            "chunk_bytes": size, "median_ms": round(median * 1e3, 3), "ratio": round(one / median, 3),
            "max_difference_m": float(np.abs(futures[name] - futures[1]).max())}
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
