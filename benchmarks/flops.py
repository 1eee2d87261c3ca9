"""How much arithmetic is one prediction, and how fast can this machine do it? Prints JSON.

    python benchmarks/flops.py [--checkpoint runs/NAME/best.pt | --config benchmarks/configs/X.toml]
                               [--protocol dmmgan] [--repeats 15]

- ``flops``: the floating-point operations of one window's forward (N futures of pose and
  hip), counted by ``torch.utils.flop_counter.FlopCounterMode`` (a multiply-add is 2; the
  element-wise operations, gates and norms, are not counted, and neither is the attention's
  ``scaled_dot_product_attention``, about 2 MFLOP a window at N = 10: a lower bound), in total
  and by module. The encoder layers are counted op by op (``dmmgan.model.encoder_layer``, the
  arithmetic of the fused kernel that inference runs, which the counter cannot see into).
- ``matrix_rate``: this machine's float32 rate in one large product (``torch.mm`` of two
  2048 x 2048 matrices, the fastest of the sizes 512 to 2048 here), the best of ``--repeats``
  (a ceiling; on this shared machine the median swings by up to 1.7 times), at 1 thread and at
  every core: what the best-fed kernel reaches, an upper bound for the model's small products.
- ``achieved``: the model's own rate, ``Predictor.predict_numpy`` (the path of ``dmmgan
  evaluate``, input checks and conversions included) at batch 1 on 1 thread and at batch 256
  on every core, median over ``--repeats``.
- ``bounds``: what the counted arithmetic allows at the matrix rate: the least time of one
  prediction on 1 thread, and the most windows a second on every core; and the rate that
  issue 13's targets (1.5 ms a prediction, 5,000 windows a second) would need.

Without ``--checkpoint`` the model is an untrained one of ``--config``'s sizes (default: the
default ``ModelConfig``): the counts and the times depend on the sizes, not on the weights.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from dmmgan.predict import Predictor
from dmmgan.synthetic import generate_synthetic_archive
from latency import timed, untrained_predictor

TARGET_LATENCY_MS = 1.5  # issue 13: the exported model, batch 1, N = 10, 1 thread
TARGET_WINDOWS_PER_S = 5000  # issue 13: batched, both cores
BATCH = 256


def histories(predictor: Predictor, count: int) -> np.ndarray:
    """``(count, T_obs, J, 3)`` observed windows of a synthetic walk at the model's rate."""
    protocol = predictor.protocol
    source = generate_synthetic_archive(subjects=("S9",), sequences_per_subject=1, frames=3000,
                                        fps=protocol.source_fps)
    motion = next(iter(source.values()))[::protocol.frame_step]
    starts = np.arange(count) % (len(motion) - protocol.observed_frames)
    return np.stack([motion[start:start + protocol.observed_frames] for start in starts])


def counted_flops(predictor: Predictor, observed: np.ndarray) -> dict:
    """The forward's operations per window, in total and by module (``observed (B, T_obs, J,
    3)``). Autograd on keeps the encoder layers op by op (``fused_inference`` is off)."""
    history = torch.as_tensor(observed, dtype=torch.float32)
    with torch.enable_grad(), FlopCounterMode(display=False, depth=3) as counter:
        model_history, _ = predictor.to_model_frame(history)
        predictor.model(*predictor.encode(model_history))
    total = counter.get_total_flops()
    modules = {name: sum(counts.values()) / len(observed)
               for name, counts in counter.get_flop_counts().items()
               if name not in ("Global", "DMMGAN") and sum(counts.values()) > 0.005 * total}
    return {"per_window": total / len(observed), "by_module": modules}


def matrix_rate(threads: int, repeats: int) -> float:
    """FLOP/s of the fastest of ``repeats`` 2048 x 2048 float32 products at ``threads``."""
    torch.set_num_threads(threads)
    a, b = torch.randn(2048, 2048), torch.randn(2048, 2048)
    return 2 * 2048 ** 3 / min(timed(lambda: a @ b, repeats, warmup=1))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--checkpoint", help="a trained model (default: an untrained one)")
    source.add_argument("--config", help="the run config whose [model] sizes to build")
    parser.add_argument("--protocol", default="dmmgan", help="for an untrained model")
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args(argv)
    cores = os.cpu_count() or 1
    predictor = (Predictor.from_checkpoint(args.checkpoint) if args.checkpoint
                 else untrained_predictor(args.protocol, args.config))
    observed = histories(predictor, BATCH)
    flops = counted_flops(predictor, observed[:16])
    per_window = flops["per_window"]
    rates = {"1_thread": matrix_rate(1, args.repeats), f"{cores}_threads": matrix_rate(cores, args.repeats)}
    one = statistics.median(timed(lambda: predictor.predict_numpy(observed[:1], num_threads=1),
                                  10 * args.repeats, warmup=1))
    many = statistics.median(timed(lambda: predictor.predict_numpy(observed, num_threads=cores),
                                   args.repeats, warmup=1))
    giga = 1e9
    report = {
        "model": args.checkpoint or args.config or "default ModelConfig (untrained)",
        "num_samples": predictor.num_samples,
        "machine": {"processor": platform.processor() or platform.machine(), "cores": cores,
                    "torch": torch.__version__},
        "flops": {"per_window_mflop": per_window / 1e6,
                  "by_module_mflop": {k: v / 1e6 for k, v in flops["by_module"].items()}},
        "matrix_rate_gflops": {k: v / giga for k, v in rates.items()},
        "achieved": {
            "batch_1_1_thread_ms": 1e3 * one,
            "batch_1_1_thread_gflops": per_window / one / giga,
            f"batch_{BATCH}_{cores}_threads_windows_per_s": BATCH / many,
            f"batch_{BATCH}_{cores}_threads_gflops": BATCH * per_window / many / giga,
        },
        "bounds": {
            "least_ms_1_thread": 1e3 * per_window / rates["1_thread"],
            f"most_windows_per_s_{cores}_threads": rates[f"{cores}_threads"] / per_window,
            f"gflops_needed_for_{TARGET_LATENCY_MS}_ms": per_window / (TARGET_LATENCY_MS / 1e3) / giga,
            f"gflops_needed_for_{TARGET_WINDOWS_PER_S}_windows_per_s":
                per_window * TARGET_WINDOWS_PER_S / giga,
        },
    }
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
