"""Continue a trained run for a few steps under changed settings: an A/B from one starting point.

    .venv/bin/python benchmarks/finetune_ab.py --data path/to/h36m.npz runs/NAME/last.pt \\
        --steps 800 --out runs/ab-NAME.pt [--set onset_weight=64 ...] [--learning-rate 1e-4]
        [--draw-seed S] [--ema 0.99 --ema 0.998 ...] [--train-only hip]

Loads the model, critic and optimizer states of ``last.pt`` (any process count) into a trainer
of its own config with the ``[train]`` overrides of ``--set KEY=VALUE``, takes ``--steps`` steps
on one process at the run's whole batch and a constant learning rate (the end of the run's
schedule by default), and writes ``--out``, a checkpoint like ``best.pt`` for
``validate_realism.py``. Two arms started from the same file at the same time, one with and one
without an override, differ only by it (and by their random draws), which two separately
trained runs of an hour do not (session 17: 0.01 m of validation ADE between two runs of one
config). ``--ema DECAY`` (repeatable) also keeps an exponential moving average of the model's
weights over the arm's steps and writes it beside ``--out`` as ``OUT-emaDECAY.pt``: the raw and
the averaged weights of one trajectory, side by side. ``--train-only hip`` takes the hip stage's
steps instead (``train.hip_minutes``): the pose module stays as it is. Prints JSON: the arm, its settings and
its seconds a step.
"""

from __future__ import annotations

import argparse
import json
import time
import tomllib
from pathlib import Path

import torch
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

from dmmgan.allocator import keep_freed_memory
from dmmgan.checkpoint import load_checkpoint, load_state, save_checkpoint
from dmmgan.config import RunConfig
from dmmgan.data import load_archive
from dmmgan.protocols import Protocol
from dmmgan.train import build_trainer, dmmgan_step, hip_step, make_batch
from dmmgan.windows import make_windows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("--data", required=True)
    parser.add_argument("--steps", type=int, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a [train] setting, as TOML (repeatable)")
    parser.add_argument("--learning-rate", type=float,
                        help="the generator's constant rate (default: 0.1 x the config's)")
    parser.add_argument("--draw-seed", type=int,
                        help="reseed the batches' and the steps' random draws (default: the "
                             "config's seed; the normaliser and the pools keep it)")
    parser.add_argument("--train-only", choices=("hip",),
                        help="take hip-stage steps (dmmgan.train.hip_step, at the rate of "
                             "--learning-rate): only the hip module learns, on the poses of the "
                             "checkpoint's model (its average, where the run kept one), and the "
                             "arm keeps no moving average of its own")
    parser.add_argument("--ema", type=float, action="append", default=[], metavar="DECAY",
                        help="also write the weights' moving average at this decay (repeatable)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    keep_freed_memory()
    content = load_checkpoint(args.checkpoint)
    archive = load_archive(args.data)
    overrides = tomllib.loads("\n".join(args.set))
    config = RunConfig.from_resolved(content["config"])
    for key, value in overrides.items():
        if not hasattr(config.train, key):
            raise SystemExit(f"unknown [train] setting {key!r}")
        setattr(config.train, key, value)
    rate = args.learning_rate or 0.1 * config.train.learning_rate
    # A constant rate: the schedule's fraction stays 0 with a budget far beyond these steps.
    config.train.learning_rate, config.train.steps, config.train.num_threads = rate, 10 ** 9, 1
    if args.train_only:
        config.train.ema_decay, config.train.hip_learning_rate = 0.0, rate
    config.train.__post_init__()
    protocol = Protocol.from_dict(content["protocol"])
    windows = make_windows(archive, protocol, "train", config.split)
    trainer = build_trainer(config, protocol, archive, windows)
    saved_stats = content["normalizer"]
    if any(not torch.allclose(torch.as_tensor(trainer.normalizer.to_arrays()[k]), v)
           for k, v in saved_stats.items()):
        raise SystemExit("the rebuilt normaliser differs from the checkpoint's")
    if args.train_only:  # the model that predicts
        load_state(trainer.model, content["model"], what="model", path=args.checkpoint)
    else:
        trainer.load_weights(content, args.checkpoint)
    load_state(trainer.critic, content["critic"], what="critic", path=args.checkpoint)
    for name, optimizer in trainer.optimizers.items():
        optimizer.load_state_dict(content["optimizers"][name])
    # A loaded state brings its saved rate; the critic's is never scheduled, so set it here
    # (the generator's is set at every step), or --set critic_learning_rate would do nothing.
    for group in trainer.optimizers["critic"].param_groups:
        group["lr"] = config.train.critic_learning_rate
    if args.draw_seed is not None:
        trainer.sampler.manual_seed(args.draw_seed)
        torch.manual_seed(args.draw_seed)
    trainer.model.train()
    trainer.critic.train()
    averages = {decay: AveragedModel(trainer.model, multi_avg_fn=get_ema_multi_avg_fn(decay))
                for decay in args.ema}
    step = hip_step if args.train_only else dmmgan_step
    start = time.monotonic()
    for _ in range(args.steps):
        step(trainer, make_batch(trainer, windows))
        trainer.update_average()
        trainer.state.step += 1
        for average in averages.values():
            average.update_parameters(trainer.model)
    seconds = (time.monotonic() - start) / args.steps
    trainer.state.step = content["state"]["step"] + args.steps
    trainer.model.eval()
    save_checkpoint(args.out, trainer.payload(with_training_state=False))
    for decay, average in averages.items():
        trainer.predicting.load_state_dict(average.module.state_dict())
        save_checkpoint(args.out.with_name(f"{args.out.stem}-ema{decay:g}.pt"),
                        trainer.payload(with_training_state=False))
    print(json.dumps({"from": args.checkpoint, "out": str(args.out), "steps": args.steps,
                      "learning_rate": rate, "overrides": overrides, "draw_seed": args.draw_seed,
                      "train_only": args.train_only,
                      "seconds_a_step": round(seconds, 3)}))


if __name__ == "__main__":
    main()
