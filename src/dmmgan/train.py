"""Training: a small, explicit loop with a critic step and a generator step.

Each step draws a batch of training windows, runs the generator once, updates the WGAN-GP
critic on the detached samples, then updates the generator with the five losses of the
paper's "Model Training" section (best-of-N, teacher forcing, similarity, bone length and
adversarial) plus the hip trajectory's best-of-N error. A run folder holds:

- ``config.toml``: the resolved config;
- ``metrics.jsonl``: one JSON object per logged step and per validation;
- ``last.pt``: the latest checkpoint (every ``checkpoint_every`` steps, for ``--resume``);
- ``best.pt``: the checkpoint with the best validation score (pose and hip ADE + FDE).

A run killed at any moment resumes from ``last.pt`` and loses at most the steps since it; all
random states are restored, so the resumed run continues exactly as if never stopped.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from dmmgan import losses
from dmmgan.checkpoint import CheckpointError, load_checkpoint, load_state, save_checkpoint
from dmmgan.config import RunConfig
from dmmgan.data import MotionArchive
from dmmgan.evaluate import evaluate
from dmmgan.model import DMMGAN, Critic
from dmmgan.predict import Predictor
from dmmgan.protocols import Protocol
from dmmgan.representation import Normalizer
from dmmgan.windows import WindowSet, make_windows

# Windows used to fit the normalisation statistics (a seeded random subset).
NORMALIZER_WINDOWS = 20_000


@dataclass
class TrainState:
    step: int = 0
    elapsed: float = 0.0  # seconds of training so far, over all sessions
    best_score: float = math.inf

    def to_dict(self) -> dict:
        return {"step": self.step, "elapsed": self.elapsed, "best_score": self.best_score}


@dataclass
class Trainer:
    """Everything a training step needs; built fresh or from ``last.pt``."""

    config: RunConfig
    protocol: Protocol
    archive: MotionArchive
    normalizer: Normalizer
    model: DMMGAN
    critic: Critic
    generator_optimizer: torch.optim.Optimizer
    critic_optimizer: torch.optim.Optimizer
    sampler: torch.Generator
    state: TrainState

    def payload(self, *, with_training_state: bool) -> dict:
        content = {
            "kind": "dmmgan",
            "config": self.config.to_dict(),
            "protocol": self.protocol.to_dict(),
            "skeleton": self.archive.skeleton.to_dict(),
            "normalizer": {k: torch.from_numpy(v) for k, v in self.normalizer.to_arrays().items()},
            "model": self.model.state_dict(),
            "state": self.state.to_dict(),
        }
        if with_training_state:
            content["critic"] = self.critic.state_dict()
            content["optimizers"] = {"generator": self.generator_optimizer.state_dict(),
                                     "critic": self.critic_optimizer.state_dict()}
            content["rng"] = {"torch": torch.get_rng_state(), "sampler": self.sampler.get_state()}
        return content

    def __post_init__(self) -> None:
        self.predictor = Predictor(model=self.model, normalizer=self.normalizer,
                                   protocol=self.protocol, skeleton=self.archive.skeleton)


def build_trainer(config: RunConfig, protocol: Protocol, archive: MotionArchive,
                  train_windows: WindowSet) -> Trainer:
    config = config.resolved(protocol, archive.skeleton)
    torch.manual_seed(config.train.seed)
    sampler = torch.Generator().manual_seed(config.train.seed)
    subset = torch.randperm(len(train_windows), generator=sampler)[:NORMALIZER_WINDOWS].numpy()
    normalizer = Normalizer.fit(train_windows.gather(np.sort(subset)), protocol.observed_frames - 1)
    model, critic = DMMGAN(config.model), Critic(config.model)
    train = config.train
    return Trainer(
        config=config, protocol=protocol, archive=archive, normalizer=normalizer,
        model=model, critic=critic,
        generator_optimizer=torch.optim.Adam(model.parameters(), lr=train.learning_rate,
                                             betas=(0.5, 0.99)),
        critic_optimizer=torch.optim.Adam(critic.parameters(), lr=train.critic_learning_rate,
                                          betas=(0.5, 0.99)),
        sampler=sampler, state=TrainState(),
    )


def restore_trainer(path: Path, archive: MotionArchive) -> Trainer:
    """Rebuild a :class:`Trainer` from ``last.pt`` with every state as it was saved."""
    content = load_checkpoint(path)
    if "optimizers" not in content:
        raise CheckpointError(f"{str(path)!r} holds no training state to resume from")
    config = RunConfig.from_resolved(content["config"])
    protocol = Protocol.from_dict(content["protocol"])
    if content["skeleton"] != archive.skeleton.to_dict():
        raise CheckpointError(f"{str(path)!r} was trained on skeleton {content['skeleton']['name']!r}, "
                              f"not {archive.skeleton.name!r}")
    config = config.resolved(protocol, archive.skeleton)
    model, critic = DMMGAN(config.model), Critic(config.model)
    load_state(model, content["model"], what="model", path=path)
    load_state(critic, content["critic"], what="critic", path=path)
    trainer = Trainer(
        config=config, protocol=protocol, archive=archive,
        normalizer=Normalizer.from_arrays({k: v.numpy() for k, v in content["normalizer"].items()}),
        model=model, critic=critic,
        generator_optimizer=torch.optim.Adam(model.parameters()),
        critic_optimizer=torch.optim.Adam(critic.parameters()),
        sampler=torch.Generator(), state=TrainState(**content["state"]),
    )
    trainer.generator_optimizer.load_state_dict(content["optimizers"]["generator"])
    trainer.critic_optimizer.load_state_dict(content["optimizers"]["critic"])
    torch.set_rng_state(content["rng"]["torch"])
    trainer.sampler.set_state(content["rng"]["sampler"])
    return trainer


def make_batch(trainer: Trainer, windows: WindowSet) -> dict[str, torch.Tensor]:
    """A random batch, normalised: ``observed_pose (B, T_obs, P)``, ``observed_hip (B, T_obs, 3)``,
    ``future_pose (B, T_pred, P)``, ``future_hip (B, T_pred, 3)``, and ``future_joints
    (B, T_pred, J, 3)`` hip-relative in metres (root row zero)."""
    train, t_obs = trainer.config.train, trainer.protocol.observed_frames
    indices = torch.randint(len(windows), (train.batch_size,), generator=trainer.sampler).numpy()
    motion = torch.from_numpy(windows.gather(indices))  # (B, T, J, 3)
    if train.augment_rotation:
        angle = torch.rand(len(motion), generator=trainer.sampler) * 2 * math.pi
        cos, sin, zero, one = angle.cos(), angle.sin(), torch.zeros_like(angle), torch.ones_like(angle)
        rotation = torch.stack([cos, -sin, zero, sin, cos, zero, zero, zero, one], -1).view(-1, 3, 3)
        motion = torch.einsum("bij,btkj->btki", rotation, motion)
    pose, hip = trainer.predictor.encode(motion, last_observed=t_obs - 1)
    future = motion[:, t_obs:]
    return {"observed_pose": pose[:, :t_obs], "observed_hip": hip[:, :t_obs],
            "future_pose": pose[:, t_obs:], "future_hip": hip[:, t_obs:],
            "future_joints": future - future[:, :, :1]}


def training_step(trainer: Trainer, batch: dict[str, torch.Tensor]) -> dict[str, float]:
    """One critic update and one generator update. Returns the losses."""
    cfg, model, critic = trainer.config.train, trainer.model, trainer.critic
    stats = trainer.predictor.stats
    observed = torch.cat([batch["observed_pose"], batch["observed_hip"]], -1)  # (B, T_obs, P + 3)
    real = torch.cat([batch["future_pose"], batch["future_hip"]], -1)  # (B, T_pred, P + 3)
    batch_size, num_samples = real.shape[0], trainer.config.model.num_samples

    # The generator's pose samples, then hip trajectories for just the samples that the losses
    # use (the best one, a few random ones for the critic, and the ground-truth pose): 3 + k
    # instead of N roll-outs of the hip module.
    pose = model.pose_module(batch["observed_pose"])  # (B, N, T, P)
    metres = (pose * stats["pose_std"] + stats["pose_mean"]).unflatten(-1, (-1, 3))  # (B, N, T, J-1, 3)
    true_joints = batch["future_joints"]  # (B, T, J, 3)
    best = losses.best_sample_index(metres, true_joints[:, :, 1:])  # (B,)
    rows = torch.arange(batch_size)
    chosen = torch.randint(num_samples, (batch_size, cfg.critic_samples), generator=trainer.sampler)
    predicted = torch.cat([pose[rows, best][:, None], pose[rows[:, None], chosen]], 1)  # (B, 1 + k, T, P)
    if trainer.config.model.detach_pose_for_hip:
        predicted = predicted.detach()
    hip = model.predict_hip(batch["observed_hip"],
                            torch.cat([predicted, batch["future_pose"][:, None]], 1))  # (B, 2 + k, T, 3)
    fake = torch.cat([pose[rows[:, None], chosen], hip[:, 1:-1]], -1).flatten(0, 1)  # (B * k, T, P + 3)
    observed_k = observed.repeat_interleave(cfg.critic_samples, 0)
    real_k = real.repeat_interleave(cfg.critic_samples, 0)

    # Critic step (WGAN-GP).
    trainer.critic_optimizer.zero_grad(set_to_none=True)
    critic_loss = losses.critic_loss(critic(observed_k, real_k), critic(observed_k, fake.detach()))
    penalty = losses.gradient_penalty(lambda x: critic(observed_k, x), real_k, fake,
                                      generator=trainer.sampler)
    (critic_loss + cfg.gradient_penalty_weight * penalty).backward()
    trainer.critic_optimizer.step()

    # Generator step.
    trainer.generator_optimizer.zero_grad(set_to_none=True)
    terms = {
        "best": losses.best_of_n_loss(pose, batch["future_pose"], best),
        # The hip of the best sample, and the hip given the true future pose.
        "hip": losses.best_of_n_loss(hip, batch["future_hip"], torch.zeros_like(best))
        + losses.best_of_n_loss(hip, batch["future_hip"], torch.full_like(best, hip.shape[1] - 1)),
        "teacher": losses.teacher_forcing_loss(
            model.rollout_teacher_forced(batch["observed_pose"], batch["future_pose"], best,
                                         ratio=cfg.teacher_forcing_ratio, generator=trainer.sampler),
            batch["future_pose"]),
        "bone": losses.bone_length_loss(
            torch.cat([torch.zeros_like(metres[..., :1, :]), metres], -2), true_joints,
            trainer.archive.skeleton.bones),
        "adversarial": losses.generator_adversarial_loss(critic(observed_k, fake)),
    }
    weights = {"best": cfg.best_weight, "hip": cfg.hip_weight, "teacher": cfg.teacher_forcing_weight,
               "bone": cfg.bone_weight, "adversarial": cfg.adversarial_weight}
    if cfg.uses_similarity and trainer.state.step < cfg.similarity_fraction * cfg.steps:
        epsilon = cfg.similarity_epsilon * trainer.protocol.predicted_frames
        terms["similarity"] = losses.similarity_loss(metres, epsilon=epsilon,
                                                     variant=cfg.similarity_variant)
        weights["similarity"] = cfg.similarity_weight
    total = sum(weights[name] * value for name, value in terms.items())
    total.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.gradient_clip)
    fraction = trainer.state.step / cfg.steps
    for group in trainer.generator_optimizer.param_groups:
        group["lr"] = cfg.learning_rate * (1.0 - 0.9 * fraction)
    trainer.generator_optimizer.step()
    return {"loss": total.item(), "critic": critic_loss.item(), "penalty": penalty.item(),
            **{name: value.item() for name, value in terms.items()}}


def validate(trainer: Trainer, windows: WindowSet) -> dict[str, float]:
    trainer.model.eval()
    report = evaluate(trainer.predictor.predict_numpy, windows, progress=False)
    trainer.model.train()
    return report["metrics"]


def validation_score(metrics: dict[str, float]) -> float:
    """Lower is better: pose and hip ADE + FDE on the validation split."""
    return metrics["ade"] + metrics["fde"] + metrics["ade_hip"] + metrics["fde_hip"]


def train(config: RunConfig | None, *, archive: MotionArchive, protocol: Protocol,
          out: str | Path, resume: bool = False, steps: int | None = None,
          minutes: float | None = None, progress: bool = True) -> Path:
    """Train (or resume) a run in folder ``out``; returns the path of ``best.pt``.

    ``steps`` and ``minutes``, when given, replace the config's budget. With ``resume``, the
    config and protocol saved in ``out/last.pt`` are used (pass ``config=None``), and only the
    budget may change.
    """
    out = Path(out)
    last, best = out / "last.pt", out / "best.pt"
    if resume:
        if not last.is_file():
            raise FileNotFoundError(f"nothing to resume: {str(last)!r} does not exist")
        trainer = restore_trainer(last, archive)
        config, protocol = trainer.config, trainer.protocol
    elif last.exists():
        raise FileExistsError(f"{str(out)!r} already holds a run; pass --resume to continue it "
                              "or choose another --out")
    elif config is None:
        raise ValueError("a new run needs a config")
    train_windows = make_windows(archive, protocol, "train", config.split)
    val_windows = make_windows(archive, protocol, "val", config.split)
    if not resume:
        trainer = build_trainer(config, protocol, archive, train_windows)
    cfg = trainer.config.train
    cfg.steps = cfg.steps if steps is None else steps
    cfg.minutes = cfg.minutes if minutes is None else minutes
    cfg.__post_init__()
    if cfg.num_threads:
        torch.set_num_threads(cfg.num_threads)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(trainer.config.to_toml())
    log_path = out / "metrics.jsonl"
    _truncate_log(log_path, trainer.state.step)

    trainer.model.train()
    trainer.critic.train()
    started = time.monotonic() - trainer.state.elapsed
    with open(log_path, "a") as log, tqdm(total=cfg.steps, initial=trainer.state.step,
                                           desc=f"train {cfg.variant}", disable=not progress) as bar:
        while trainer.state.step < cfg.steps:
            if cfg.minutes and trainer.state.elapsed >= 60 * cfg.minutes:
                break
            values = training_step(trainer, make_batch(trainer, train_windows))
            trainer.state.step += 1
            trainer.state.elapsed = time.monotonic() - started
            step = trainer.state.step
            if step % cfg.log_every == 0 or step == 1:
                log.write(json.dumps({"step": step, "elapsed": round(trainer.state.elapsed, 2),
                                      **{k: round(v, 5) for k, v in values.items()}}) + "\n")
                log.flush()
                bar.set_postfix({k: f"{values[k]:.3f}" for k in ("best", "hip", "critic")})
            finished = step >= cfg.steps or (cfg.minutes and trainer.state.elapsed >= 60 * cfg.minutes)
            if step % cfg.validate_every == 0 or finished:
                metrics = validate(trainer, val_windows)
                score = validation_score(metrics)
                log.write(json.dumps({"step": step, "elapsed": round(trainer.state.elapsed, 2),
                                      **{f"val/{k}": round(v, 5) for k, v in metrics.items()
                                         if "@" not in k}}) + "\n")
                log.flush()
                if score < trainer.state.best_score:
                    trainer.state.best_score = score
                    save_checkpoint(best, trainer.payload(with_training_state=False))
            if step % cfg.checkpoint_every == 0 or finished:
                save_checkpoint(last, trainer.payload(with_training_state=True))
            bar.update(1)
    if not best.exists():
        save_checkpoint(best, trainer.payload(with_training_state=False))
    return best


def _truncate_log(path: Path, step: int) -> None:
    """Drop log lines after ``step``: a resumed run repeats the steps after its checkpoint."""
    if not path.exists():
        return
    kept = [line for line in path.read_text().splitlines()
            if line.strip() and json.loads(line)["step"] <= step]
    path.write_text("".join(line + "\n" for line in kept))
