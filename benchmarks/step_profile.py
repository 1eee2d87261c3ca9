"""Where a DMMGAN training step spends its time: the parts of ``dmmgan_step``, timed apart.

    .venv/bin/python benchmarks/step_profile.py --data path/to/h36m.npz [--threads 1] [--repeats 7]
        [--batch-size B ...] [--config benchmarks/configs/NAME.toml ...]

Prints JSON: the median seconds of the whole step and of each part (forward and backward),
with glibc's default allocator settings, and then the whole step again once freed memory is
kept for reuse as ``dmmgan train`` keeps it (``step_kept_memory``,
:func:`dmmgan.allocator.keep_freed_memory`, which cannot be undone within a process), for each
``--config`` (by default the default config and the paper's,
``benchmarks/configs/h36m-dmmgan-paper.toml``), at its batch size or at each ``--batch-size``
(repeatable; one process's share of a ``--nproc K`` run is ``batch_size / K``), keyed
``NAME@B`` when more than one is given.
"""

from __future__ import annotations

import argparse
import copy
import json
import statistics
import time
from pathlib import Path

import torch

from dmmgan import losses
from dmmgan.allocator import keep_freed_memory
from dmmgan.config import RunConfig
from dmmgan.data import load_archive
from dmmgan.protocols import get_protocol
from dmmgan.train import build_trainer, dmmgan_step, make_batch
from dmmgan.windows import make_windows

PAPER = Path(__file__).parent / "configs" / "h36m-dmmgan-paper.toml"


def median_seconds(run, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return round(statistics.median(times), 4)


def profile(config: RunConfig, archive, windows, repeats: int) -> dict[str, float]:
    protocol = windows.protocol
    trainer = build_trainer(config, protocol, archive, windows)
    for _ in range(2):  # warm-up
        dmmgan_step(trainer, make_batch(trainer, windows))
    batch = make_batch(trainer, windows)
    model, critic = trainer.model, trainer.critic
    best = torch.zeros(len(batch["window"]), dtype=torch.long)
    poses = model.pose_module(batch["observed_pose"], batch["observed_hip"]).detach()[:, :3]
    observed = torch.randn(len(best), protocol.observed_frames, config.model.motion_dim
                           if hasattr(config.model, "motion_dim") else 51)
    future = torch.randn(len(best), protocol.predicted_frames, observed.shape[-1], requires_grad=True)
    parts = {
        "step": lambda: dmmgan_step(trainer, make_batch(trainer, windows)),
        "pose_module": lambda: model.pose_module(batch["observed_pose"],
                                                 batch["observed_hip"]).sum().backward(),
        "teacher_forcing": lambda: model.rollout_teacher_forced(
            batch["observed_pose"], batch["future_pose"], best, ratio=0.5,
            observed_hip=batch["observed_hip"]).sum().backward(),
        "hip_module_3_sequences": lambda: model.predict_hip(batch["observed_hip"], poses).sum().backward(),
        "critic": lambda: critic(observed, future).sum().backward(),
        "gradient_penalty": lambda: losses.gradient_penalty(
            lambda x: critic(observed, x), future, future + 1).backward(),
    }
    if trainer.prior is not None:
        metres = poses.requires_grad_(True) * trainer.predictor.stats["pose_std"] + trainer.predictor.stats["pose_mean"]
        parts["pose_prior"] = lambda: trainer.prior.loss(metres[:, :, 4::5]).backward(retain_graph=True)
    return {name: median_seconds(run, repeats) for name, run in parts.items()}


def profile_kept_memory(config: RunConfig, archive, windows, repeats: int) -> float:
    """The median whole step once :func:`keep_freed_memory` has run."""
    trainer = build_trainer(config, windows.protocol, archive, windows)
    for _ in range(2):  # warm-up
        dmmgan_step(trainer, make_batch(trainer, windows))
    return median_seconds(lambda: dmmgan_step(trainer, make_batch(trainer, windows)), repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="synthetic")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--batch-size", type=int, action="append",
                        help="windows a step (repeatable; default: the config's)")
    parser.add_argument("--config", type=Path, action="append",
                        help="a config to profile (repeatable; default: the defaults and the paper's)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    archive = load_archive(args.data)
    windows = make_windows(archive, get_protocol("dmmgan"), "train")
    result = {"threads": args.threads, "data": args.data, "batch_size": args.batch_size}
    configs = ([(path.stem, RunConfig.load(path)) for path in args.config] if args.config
               else [("default", RunConfig()), ("paper", RunConfig.load(PAPER))])
    sizes = args.batch_size or [None]
    configs = [(name if len(sizes) == 1 else f"{name}@{size}", copy.deepcopy(config), size)
               for name, config in configs for size in sizes]
    for name, config, size in configs:
        config.train.num_threads = args.threads
        if size:
            config.train.batch_size = size
        result[name] = profile(config.resolved(windows.protocol, archive.skeleton), archive,
                               windows, args.repeats)
    if keep_freed_memory():
        for name, config, _ in configs:
            result[name]["step_kept_memory"] = profile_kept_memory(
                config.resolved(windows.protocol, archive.skeleton), archive, windows, args.repeats)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
