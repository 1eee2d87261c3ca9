"""Training: one small, explicit loop for every method, with one step function per method.

Each step draws a batch of training windows and updates the method's networks:

- DMMGAN (:func:`dmmgan_step`): the generator runs once, the WGAN-GP critic is updated on the
  detached samples, then the generator with the five losses of the paper's "Model Training"
  section (best-of-N, teacher forcing, similarity, bone length and adversarial) plus the hip
  trajectory's best-of-N error;
- Adapted DLow (:func:`dlow_step`): the CVAE for the first ``vae_fraction`` of the budget,
  then the sampler with the CVAE frozen (validation and ``best.pt`` start with the sampler);
- STPOTR-style (:func:`stpotr_step`): the MSE of its one future.

A run folder holds:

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
import torch.nn.functional as F
from tqdm.auto import tqdm

from dmmgan import losses
from dmmgan.checkpoint import CheckpointError, load_checkpoint, load_state, save_checkpoint
from dmmgan.config import RunConfig
from dmmgan.data import MotionArchive
from dmmgan.evaluate import evaluate
from dmmgan.methods import build_model
from dmmgan.model import Critic
from dmmgan.multimodal import MultimodalPool
from dmmgan.pose_prior import PosePrior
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
    model: torch.nn.Module
    critic: Critic | None  # DMMGAN's only
    optimizers: dict[str, torch.optim.Optimizer]
    sampler: torch.Generator
    state: TrainState
    train_windows: WindowSet

    def payload(self, *, with_training_state: bool) -> dict:
        content = {
            "kind": self.config.train.method,
            "config": self.config.to_dict(),
            "protocol": self.protocol.to_dict(),
            "skeleton": self.archive.skeleton.to_dict(),
            "normalizer": {k: torch.from_numpy(v) for k, v in self.normalizer.to_arrays().items()},
            "model": self.model.state_dict(),
            "state": self.state.to_dict(),
            "data": {"source": self.archive.source, "fingerprint": self.train_windows.fingerprint},
        }
        if with_training_state:
            if self.critic is not None:
                content["critic"] = self.critic.state_dict()
            content["optimizers"] = {name: optimizer.state_dict()
                                     for name, optimizer in self.optimizers.items()}
            content["rng"] = {"torch": torch.get_rng_state(), "sampler": self.sampler.get_state()}
        return content

    def __post_init__(self) -> None:
        self.predictor = Predictor(model=self.model, normalizer=self.normalizer,
                                   protocol=self.protocol, skeleton=self.archive.skeleton)
        cfg = self.config.train
        # DMMGAN's pseudo ground truth and pose prior, derived from the data and the seed (not
        # saved: a resumed run rebuilds them identically).
        dmmgan = cfg.method == "dmmgan"
        self.pool = self.prior = None
        if dmmgan and cfg.multimodal_weight > 0:
            self.pool = MultimodalPool.build(
                self.train_windows, self.predictor.encode, size=cfg.multimodal_pool,
                threshold=cfg.multimodal_threshold, count=cfg.multimodal_futures, seed=cfg.seed)
        if dmmgan and cfg.pose_prior_weight > 0:
            self.prior = PosePrior.build(self.train_windows, size=cfg.pose_prior_poses)


def _networks(config: RunConfig) -> tuple[torch.nn.Module, Critic | None,
                                           dict[str, torch.optim.Optimizer]]:
    """A resolved config's model, critic (DMMGAN only) and optimizers, freshly initialised."""
    train, model = config.train, build_model(config.model)
    if train.method == "dmmgan":
        critic = Critic(config.model)
        # Adam with beta1 = 0.5, as usual for WGAN-GP.
        return model, critic, {
            "generator": torch.optim.Adam(model.parameters(), lr=train.learning_rate, betas=(0.5, 0.99)),
            "critic": torch.optim.Adam(critic.parameters(), lr=train.critic_learning_rate,
                                       betas=(0.5, 0.99))}
    if train.method == "dlow":
        return model, None, {"vae": torch.optim.Adam(model.vae.parameters(), lr=train.learning_rate),
                             "sampler": torch.optim.Adam(model.sampler.parameters(),
                                                         lr=train.learning_rate)}
    return model, None, {"model": torch.optim.Adam(model.parameters(), lr=train.learning_rate)}


def build_trainer(config: RunConfig, protocol: Protocol, archive: MotionArchive,
                  train_windows: WindowSet) -> Trainer:
    config = config.resolved(protocol, archive.skeleton)
    torch.manual_seed(config.train.seed)
    sampler = torch.Generator().manual_seed(config.train.seed)
    subset = torch.randperm(len(train_windows), generator=sampler)[:NORMALIZER_WINDOWS].numpy()
    normalizer = Normalizer.fit(train_windows.gather(np.sort(subset)), protocol.observed_frames - 1)
    model, critic, optimizers = _networks(config)
    return Trainer(config=config, protocol=protocol, archive=archive, normalizer=normalizer,
                   model=model, critic=critic, optimizers=optimizers, sampler=sampler,
                   state=TrainState(), train_windows=train_windows)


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
    train_windows = make_windows(archive, protocol, "train", config.split)
    saved = content.get("data")  # older checkpoints have none
    if saved is not None and saved["fingerprint"] != train_windows.fingerprint:
        raise CheckpointError(f"{str(path)!r} was trained on {saved['source']!r}, and the training "
                              f"split of {archive.source!r} differs from it; resume with the "
                              "--data it started with")
    model, critic, optimizers = _networks(config)
    load_state(model, content["model"], what="model", path=path)
    if critic is not None:
        load_state(critic, content["critic"], what="critic", path=path)
    if set(content["optimizers"]) != set(optimizers):
        raise CheckpointError(f"{str(path)!r} holds optimizers {sorted(content['optimizers'])}, "
                              f"but method {config.train.method!r} has {sorted(optimizers)}")
    for name, optimizer in optimizers.items():
        optimizer.load_state_dict(content["optimizers"][name])
    trainer = Trainer(
        config=config, protocol=protocol, archive=archive,
        normalizer=Normalizer.from_arrays({k: v.numpy() for k, v in content["normalizer"].items()}),
        model=model, critic=critic, optimizers=optimizers,
        sampler=torch.Generator(), state=TrainState(**content["state"]),
        train_windows=train_windows,
    )
    torch.set_rng_state(content["rng"]["torch"])
    trainer.sampler.set_state(content["rng"]["sampler"])
    return trainer


def make_batch(trainer: Trainer, windows: WindowSet) -> dict[str, torch.Tensor]:
    """A random batch, normalised: ``observed_pose (B, T_obs, P)``, ``observed_hip (B, T_obs, 3)``,
    ``future_pose (B, T_pred, P)``, ``future_hip (B, T_pred, 3)``, ``future_joints
    (B, T_pred, J, 3)`` hip-relative in metres (root row zero), and the windows' indices
    ``window (B,)``."""
    train, t_obs = trainer.config.train, trainer.protocol.observed_frames
    indices = torch.randint(len(windows), (train.batch_size,), generator=trainer.sampler)
    motion = torch.from_numpy(windows.gather(indices.numpy()))  # (B, T, J, 3)
    if train.augment_rotation:
        angle = torch.rand(len(motion), generator=trainer.sampler) * 2 * math.pi
        cos, sin, zero, one = angle.cos(), angle.sin(), torch.zeros_like(angle), torch.ones_like(angle)
        rotation = torch.stack([cos, -sin, zero, sin, cos, zero, zero, zero, one], -1).view(-1, 3, 3)
        motion = torch.einsum("bij,btkj->btki", rotation, motion)
    pose, hip = trainer.predictor.encode(motion, last_observed=t_obs - 1)
    future = motion[:, t_obs:]
    return {"observed_pose": pose[:, :t_obs], "observed_hip": hip[:, :t_obs],
            "future_pose": pose[:, t_obs:], "future_hip": hip[:, t_obs:],
            "future_joints": future - future[:, :, :1], "window": indices}


def _update(trainer: Trainer, name: str, terms: dict[str, torch.Tensor], weights: dict[str, float],
            fraction: float) -> dict[str, float]:
    """Backpropagate ``sum(weights * terms)`` and step optimizer ``name`` at the learning rate
    decayed linearly to 10% at ``fraction = 1`` of its budget. Returns the losses."""
    cfg, optimizer = trainer.config.train, trainer.optimizers[name]
    total = sum(weights[key] * value for key, value in terms.items())
    total.backward()
    parameters = [p for group in optimizer.param_groups for p in group["params"]]
    torch.nn.utils.clip_grad_norm_(parameters, cfg.gradient_clip)
    for group in optimizer.param_groups:
        group["lr"] = cfg.learning_rate * (1.0 - 0.9 * fraction)
    optimizer.step()
    return {"loss": total.item(), **{key: value.item() for key, value in terms.items()}}


def dmmgan_step(trainer: Trainer, batch: dict[str, torch.Tensor]) -> dict[str, float]:
    """One critic update and one generator update. Returns the losses."""
    cfg, model, critic = trainer.config.train, trainer.model, trainer.critic
    stats = trainer.predictor.stats
    observed = torch.cat([batch["observed_pose"], batch["observed_hip"]], -1)  # (B, T_obs, P + 3)
    real = torch.cat([batch["future_pose"], batch["future_hip"]], -1)  # (B, T_pred, P + 3)
    batch_size, num_samples = real.shape[0], trainer.config.model.num_samples

    # The generator's pose samples, then hip trajectories for just the samples that the losses
    # use (the best one, a few random ones for the critic, and the ground-truth pose): 2 + k
    # instead of N + 1 roll-outs of the hip module.
    pose = model.pose_module(batch["observed_pose"])  # (B, N, T, P)
    metres = pose * stats["pose_std"] + stats["pose_mean"]  # (B, N, T, P)
    true_joints = batch["future_joints"]  # (B, T, J, 3)
    true_metres = true_joints[:, :, 1:].flatten(2)  # (B, T, P)
    with torch.no_grad():
        if cfg.pose_loss == "metric":
            best = losses.metric_distance(metres, true_metres[:, None]).argmin(dim=1)  # (B,)
        else:
            best = losses.best_sample_index(metres.unflatten(-1, (-1, 3)), true_joints[:, :, 1:])
    # Per-feature weights of the pose MSE terms: metres (rescaled) or z-scores (None).
    variance = stats["pose_std"].pow(2)
    weights = variance / variance.mean() if cfg.pose_loss == "metric" else None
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
    trainer.optimizers["critic"].zero_grad(set_to_none=True)
    critic_loss = losses.critic_loss(critic(observed_k, real_k), critic(observed_k, fake.detach()))
    penalty = losses.gradient_penalty(lambda x: critic(observed_k, x), real_k, fake,
                                      generator=trainer.sampler)
    (critic_loss + cfg.gradient_penalty_weight * penalty).backward()
    trainer.optimizers["critic"].step()

    # Generator step.
    trainer.optimizers["generator"].zero_grad(set_to_none=True)
    terms = {
        "best": losses.best_of_n_loss(pose, batch["future_pose"], best, weights),
        # The hip of the best sample, and the hip given the true future pose.
        "hip": losses.best_of_n_loss(hip, batch["future_hip"], torch.zeros_like(best))
        + losses.best_of_n_loss(hip, batch["future_hip"], torch.full_like(best, hip.shape[1] - 1)),
        "teacher": losses.teacher_forcing_loss(
            model.rollout_teacher_forced(batch["observed_pose"], batch["future_pose"], best,
                                         ratio=cfg.teacher_forcing_ratio, generator=trainer.sampler),
            batch["future_pose"], weights),
        "bone": losses.bone_length_loss(
            torch.cat([torch.zeros_like(metres[..., :3]), metres], -1).unflatten(-1, (-1, 3)),
            true_joints, trainer.archive.skeleton.bones),
        "adversarial": losses.generator_adversarial_loss(critic(observed_k, fake)),
    }
    factors = {"best": cfg.best_weight, "hip": cfg.hip_weight, "teacher": cfg.teacher_forcing_weight,
               "bone": cfg.bone_weight, "adversarial": cfg.adversarial_weight}
    if trainer.pool is not None:
        last_pose = batch["observed_pose"][:, -1] * stats["pose_std"] + stats["pose_mean"]  # (B, P)
        futures, valid = trainer.pool.neighbours(last_pose, batch["window"], trainer.sampler)
        with torch.no_grad():
            distance = losses.metric_distance(
                metres[:, None], (futures * stats["pose_std"] + stats["pose_mean"])[:, :, None])
        terms["multimodal"] = losses.multimodal_loss(pose, futures, valid, distance=distance,
                                                     weights=weights)
        factors["multimodal"] = cfg.multimodal_weight
    if trainer.prior is not None:
        every = max(metres.shape[2] // 4, 1)  # four evenly spaced frames, the last one included
        terms["prior"] = trainer.prior.loss(metres[:, :, every - 1::every])
        factors["prior"] = cfg.pose_prior_weight
    if cfg.uses_similarity and trainer.state.step < cfg.similarity_fraction * cfg.steps:
        terms["similarity"] = losses.similarity_loss(
            metres.unflatten(-1, (-1, 3)), epsilon=similarity_thresholds(trainer),
            variant=cfg.similarity_variant, exclude=best if cfg.similarity_excludes_best else None)
        factors["similarity"] = cfg.similarity_weight
    values = _update(trainer, "generator", terms, factors, trainer.state.step / cfg.steps)
    return {**values, "critic": critic_loss.item(), "penalty": penalty.item()}


def similarity_thresholds(trainer: Trainer) -> float | torch.Tensor:
    """The similarity loss's epsilon on the paper's sum over frames: one value, or one per joint
    ``(J - 1,)`` scaled by each joint's spread in the training poses (``similarity_scale``)."""
    cfg = trainer.config.train
    epsilon = cfg.similarity_epsilon * trainer.protocol.predicted_frames
    if cfg.similarity_scale == "uniform":
        return epsilon
    spread = torch.linalg.vector_norm(trainer.predictor.stats["pose_std"].view(-1, 3), dim=-1)
    return epsilon * spread / spread.mean()


def vae_steps(trainer: Trainer) -> int:
    """DLow: the number of steps of stage 1 (the CVAE) in the current budget."""
    return round(trainer.config.model.vae_fraction * trainer.config.train.steps)


def dlow_step(trainer: Trainer, batch: dict[str, torch.Tensor]) -> dict[str, float]:
    """Stage 1: one CVAE update; stage 2: one sampler update, the CVAE frozen. Returns the losses."""
    model, cfg, step = trainer.model, trainer.config.model, trainer.state.step
    observed = model.frames(batch["observed_pose"], batch["observed_hip"])  # (B, T_obs, F)
    future = model.frames(batch["future_pose"], batch["future_hip"])  # (B, T_pred, F)
    boundary = vae_steps(trainer)
    stage_1 = step < boundary
    model.vae.requires_grad_(stage_1)
    optimizer = "vae" if stage_1 else "sampler"
    trainer.optimizers[optimizer].zero_grad(set_to_none=True)
    history = model.vae.encode_history(observed)  # h_x: (B, H)
    noise = torch.randn(len(history), cfg.latent_dim, generator=trainer.sampler)
    if stage_1:
        mean, log_variance = model.vae.encode_posterior(history, future)  # (B, Z)
        z = mean + (0.5 * log_variance).exp() * noise
        reconstruction = model.vae.decode(history, z, observed[:, -1])  # (B, T_pred, F)
        terms = {"reconstruction": losses.sequence_sse(reconstruction, future).mean(),
                 "kl": losses.gaussian_kl(mean, log_variance).mean()}
        return _update(trainer, optimizer, terms, {"reconstruction": 1.0, "kl": cfg.kl_weight},
                       step / boundary)
    codes, mean, log_variance = model.latent_codes(history, noise)  # (B, K, Z)
    samples = model.decode_samples(history, codes, observed[:, -1])  # (B, K, T_pred, F)
    # The energy's scale is per feature: the distance of two sequences over sqrt(T_pred F).
    scale = cfg.diversity_scale * math.sqrt(future[0].numel())
    terms = {"reconstruction": losses.sequence_sse(samples, future).min(dim=1).values.mean(),
             "diversity": losses.diversity_energy(samples, scale=scale),
             "kl": losses.gaussian_kl(mean, log_variance).mean()}
    weights = {"reconstruction": 1.0, "diversity": cfg.diversity_weight, "kl": cfg.sampler_kl_weight}
    return _update(trainer, optimizer, terms, weights,
                   (step - boundary) / max(trainer.config.train.steps - boundary, 1))


def stpotr_step(trainer: Trainer, batch: dict[str, torch.Tensor]) -> dict[str, float]:
    """One update of the STPOTR-style predictor on the MSE of its one future. Returns the losses."""
    trainer.optimizers["model"].zero_grad(set_to_none=True)
    pose, hip = trainer.model(batch["observed_pose"], batch["observed_hip"])  # (B, 1, T, P), (B, 1, T, 3)
    terms = {"pose": F.mse_loss(pose[:, 0], batch["future_pose"]),
             "hip": F.mse_loss(hip[:, 0], batch["future_hip"])}
    return _update(trainer, "model", terms, {"pose": 1.0, "hip": trainer.config.model.hip_weight},
                   trainer.state.step / trainer.config.train.steps)


STEPS = {"dmmgan": dmmgan_step, "dlow": dlow_step, "stpotr": stpotr_step}


def first_scored_step(trainer: Trainer) -> int:
    """Validation and ``best.pt`` consider the steps after this one: DLow's CVAE stage has no
    trained sampler yet, so its futures say nothing about the final model."""
    return vae_steps(trainer) if trainer.config.train.method == "dlow" else 0


def validate(trainer: Trainer, windows: WindowSet) -> dict[str, float]:
    trainer.model.eval()
    report = evaluate(trainer.predictor.predict_numpy, windows, progress=False)
    trainer.model.train()
    return report["metrics"]


def validation_score(metrics: dict[str, float]) -> float:
    """Lower is better: pose and hip ADE + FDE on the validation split."""
    return metrics["ade"] + metrics["fde"] + metrics["ade_hip"] + metrics["fde_hip"]


# What a run folder holds; a new run refuses a folder that holds any of them.
RUN_ARTEFACTS = ("last.pt", "best.pt", "metrics.jsonl", "config.toml")


def train(config: RunConfig | None, *, archive: MotionArchive, protocol: Protocol,
          out: str | Path, resume: bool = False, steps: int | None = None,
          minutes: float | None = None, progress: bool = True, overwrite: bool = False) -> Path:
    """Train (or resume) a run in folder ``out``; returns the path of ``best.pt``.

    ``steps`` and ``minutes``, when given, replace the config's budget. With ``resume``, the
    config and protocol saved in ``out/last.pt`` are used (pass ``config=None``), and only the
    budget may change. A new run refuses a folder with an earlier run's files unless
    ``overwrite``, which deletes them first. Training stops with a :class:`FloatingPointError`
    at the first non-finite loss, before anything of that step is saved.
    """
    out = Path(out)
    last, best = out / "last.pt", out / "best.pt"
    earlier = [name for name in RUN_ARTEFACTS if (out / name).exists()]
    if resume:
        if not last.is_file():
            raise FileNotFoundError(f"nothing to resume: {str(last)!r} does not exist")
        trainer = restore_trainer(last, archive)
        config, protocol = trainer.config, trainer.protocol
    elif earlier and not overwrite:
        raise FileExistsError(f"{str(out)!r} already holds a run ({', '.join(earlier)}); pass "
                              "--resume to continue it, --overwrite to start afresh, or choose "
                              "another --out")
    elif config is None:
        raise ValueError("a new run needs a config")
    else:
        trainer = build_trainer(config, protocol, archive,
                                make_windows(archive, protocol, "train", config.split))
    _check_writable(out)
    if overwrite and not resume:
        for name in earlier:
            (out / name).unlink()
    train_windows = trainer.train_windows
    val_windows = make_windows(archive, protocol, "val", trainer.config.split)
    cfg = trainer.config.train
    cfg.steps = cfg.steps if steps is None else steps
    cfg.minutes = cfg.minutes if minutes is None else minutes
    cfg.__post_init__()
    if cfg.num_threads:
        torch.set_num_threads(cfg.num_threads)
    (out / "config.toml").write_text(trainer.config.to_toml())
    log_path = out / "metrics.jsonl"
    _truncate_log(log_path, trainer.state.step)

    trainer.model.train()
    if trainer.critic is not None:
        trainer.critic.train()
    step_fn = STEPS[cfg.method]
    started = time.monotonic() - trainer.state.elapsed
    with open(log_path, "a") as log, tqdm(total=cfg.steps, initial=trainer.state.step,
                                           desc=f"train {cfg.variant if cfg.method == 'dmmgan' else cfg.method}",
                                           disable=not progress) as bar:
        while trainer.state.step < cfg.steps:
            if cfg.minutes and trainer.state.elapsed >= 60 * cfg.minutes:
                break
            values = step_fn(trainer, make_batch(trainer, train_windows))
            if not all(math.isfinite(value) for value in values.values()):
                raise FloatingPointError(
                    f"training diverged at step {trainer.state.step + 1}: the losses "
                    f"{ {k: v for k, v in values.items() if not math.isfinite(v)} } are not "
                    f"finite. Nothing of this step was saved; {str(last)!r} holds the last good "
                    "state. Lower train.learning_rate or gradient_clip, then start again")
            trainer.state.step += 1
            trainer.state.elapsed = time.monotonic() - started
            step = trainer.state.step
            if step % cfg.log_every == 0 or step == 1:
                log.write(json.dumps({"step": step, "elapsed": round(trainer.state.elapsed, 2),
                                      **{k: round(v, 5) for k, v in values.items()}}) + "\n")
                log.flush()
                bar.set_postfix({k: f"{v:.3f}" for k, v in list(values.items())[1:4]})
            finished = step >= cfg.steps or (cfg.minutes and trainer.state.elapsed >= 60 * cfg.minutes)
            if (step % cfg.validate_every == 0 or finished) and step > first_scored_step(trainer):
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


def _check_writable(out: Path) -> None:
    """Fail before the first step, not at the first checkpoint, if ``out`` cannot be written."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as error:
        raise PermissionError(f"cannot write the run folder {str(out)!r}: {error}") from error


def _truncate_log(path: Path, step: int) -> None:
    """Drop log lines after ``step``: a resumed run repeats the steps after its checkpoint."""
    if not path.exists():
        return
    kept = [line for line in path.read_text().splitlines()
            if line.strip() and json.loads(line)["step"] <= step]
    path.write_text("".join(line + "\n" for line in kept))
