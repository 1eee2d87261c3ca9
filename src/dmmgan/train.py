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
- ``best.pt``: the checkpoint with the best validation score (pose and hip ADE + FDE), among
  the steps whose every sample is plausible enough where ``train.select_implausible`` is set;
  with no validation (``[split] val_fraction = 0`` and no ``val_subjects``), the last step's;

A run killed at any moment resumes from ``last.pt`` and loses at most the steps since it; all
random states are restored, so the resumed run continues exactly as if never stopped.

A run trains on one device (``device``: CPU or one GPU, :mod:`dmmgan.devices`), in float32 or
with bfloat16 autocast (``precision``), in one process or in K processes started by torchrun
that split each global batch (:mod:`dmmgan.distributed`). Every random draw of a step is made
for the whole global batch by :func:`batch_draw`, so K processes see the same windows, noise
and interpolations as one.
"""

from __future__ import annotations

import functools
import json
import math
import os
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn
from tqdm.auto import tqdm

from dmmgan import losses
from dmmgan.allocator import keep_freed_memory
from dmmgan.checkpoint import CheckpointError, load_checkpoint, load_state, save_checkpoint
from dmmgan.config import RunConfig, TrainConfig
from dmmgan.data import MotionArchive
from dmmgan.devices import autocast, check_precision, resolve_device
from dmmgan.distributed import (Processes, average_gradients, average_values, barrier,
                                broadcast_modules, broadcast_value, gather, mean_count)
from dmmgan.evaluate import evaluate, realism_frames, realism_reference
from dmmgan.methods import build_model
from dmmgan.metrics import floor_cut, floor_height, floor_offsets
from dmmgan.model import Critic
from dmmgan.multimodal import MultimodalPool
from dmmgan.pose_prior import PosePrior
from dmmgan.predict import Predictor, encode_history
from dmmgan.protocols import Protocol
from dmmgan.representation import Normalizer, facing_hips, model_frame, pose_vectors
from dmmgan.windows import WindowSet, make_windows, training_windows

# Windows used to fit the normalisation statistics (a seeded random subset).
NORMALIZER_WINDOWS = 20_000


@dataclass
class TrainState:
    step: int = 0
    elapsed: float = 0.0  # seconds of training so far, over all sessions
    best_score: float = math.inf
    processes: int = 1  # a resumed run needs as many
    device: str = "cpu"  # the device kind and precision it ran with, for the record
    precision: str = "fp32"
    hip_from: float | None = None  # the elapsed seconds at which the hip stage began

    def to_dict(self) -> dict:
        return {"step": self.step, "elapsed": self.elapsed, "best_score": self.best_score,
                "processes": self.processes, "device": self.device, "precision": self.precision,
                "hip_from": self.hip_from}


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
    device: torch.device = torch.device("cpu")
    precision: str = "fp32"
    processes: Processes = field(default_factory=Processes)

    def autocast(self):
        """The context of the forward passes and losses (:func:`dmmgan.devices.autocast`)."""
        return autocast(self.device, self.precision)

    def budget_spent(self) -> float:
        """The share of the budget spent, in ``[0, 1]``: the steps done over ``train.steps``,
        or the minutes over ``train.minutes`` where those run out first. The learning rate's
        decay and the similarity loss's first M steps follow it, so that they end with the
        run on a machine slower than planned too (a run stopped by its minutes at 87% of its
        steps had kept twice its final rate, session 19). DLow's two stages are counted in
        steps: its sampler needs the finished CVAE."""
        cfg = self.config.train
        spent = self.state.step / cfg.steps
        if cfg.minutes:
            spent = max(spent, self.state.elapsed / (60 * cfg.minutes))
        return min(spent, 1.0)

    @property
    def predicting(self) -> torch.nn.Module:
        """The module whose weights validate, predict and are saved as the checkpoint's
        ``model``: the moving average of the trained weights where ``train.ema_decay > 0``,
        else the trained model itself."""
        return self.model if self.average is None else self.average.module

    def update_average(self) -> None:
        """Fold the trained weights into their moving average, after every step (or nothing
        without ``train.ema_decay``)."""
        if self.average is not None:
            self.average.update_parameters(self.model)

    def load_weights(self, content: dict, path: Path | str) -> None:
        """Load a checkpoint's weights: the trained ones into :attr:`model` (its
        ``trained_model`` where the run kept an average, else its ``model``) and, with
        ``train.ema_decay``, its ``model`` and ``average_count`` into :attr:`average`."""
        averaged = "trained_model" in content
        if self.average is not None and not averaged:
            raise CheckpointError(f"{str(path)!r} holds no trained weights beside their average, "
                                  "which a run with train.ema_decay needs to go on")
        load_state(self.model, content["trained_model" if averaged else "model"], what="model",
                   path=path)
        if self.average is not None:
            load_state(self.average.module, content["model"], what="averaged model", path=path)
            self.average.n_averaged.fill_(content["average_count"])

    def local_rng(self) -> dict[str, torch.Tensor]:
        """This process's global random states: torch's CPU one, and CUDA's on a GPU."""
        states = {"torch": torch.get_rng_state()}
        if self.device.type == "cuda":
            states["cuda"] = torch.cuda.get_rng_state(self.device)
        return states

    def payload(self, *, with_training_state: bool,
                rng_states: list[dict[str, torch.Tensor]] | None = None) -> dict:
        """The checkpoint's content; ``rng_states`` are every process's :meth:`local_rng`
        (gathered by the caller, as only rank 0 writes), by default this one's."""
        content = {
            "kind": self.config.train.method,
            "config": self.config.to_dict(),
            "protocol": self.protocol.to_dict(),
            "skeleton": self.archive.skeleton.to_dict(),
            "normalizer": {k: torch.from_numpy(v) for k, v in self.normalizer.to_arrays().items()},
            "model": self.predicting.state_dict(),
            "state": self.state.to_dict(),
            "data": {"source": self.archive.source, "fingerprint": self.train_windows.fingerprint},
        }
        if with_training_state:
            if self.average is not None:  # the weights the optimizer trains, to resume them
                content["trained_model"] = self.model.state_dict()
                content["average_count"] = int(self.average.n_averaged)
            if self.critic is not None:
                content["critic"] = self.critic.state_dict()
            content["optimizers"] = {name: optimizer.state_dict()
                                     for name, optimizer in self.optimizers.items()}
            ranks = rng_states or [self.local_rng()]
            content["rng"] = {**ranks[0], "sampler": self.sampler.get_state()}
            if len(ranks) > 1:
                content["rng"]["ranks"] = ranks[1:]  # ranks 1, 2, ...
        return content

    def __post_init__(self) -> None:
        predictor = functools.partial(Predictor, normalizer=self.normalizer, protocol=self.protocol,
                                      skeleton=self.archive.skeleton, device=self.device)
        self.predictor = predictor(model=self.model)  # which gives the model its normalisation
        decay = self.config.train.ema_decay
        self.average = None
        if decay > 0:  # a copy of the model, normalisation included, whose weights follow it
            self.average = AveragedModel(self.model, multi_avg_fn=get_ema_multi_avg_fn(decay)).eval()
            self.predictor = predictor(model=self.average.module)
        if self.critic is not None:
            self.critic.to(self.device)
        cfg = self.config.train
        statistics = {name: torch.from_numpy(value) for name, value in self.normalizer.to_arrays().items()}
        # DMMGAN's pseudo ground truth and pose prior, derived from the data and the seed (not
        # saved: a resumed run rebuilds them identically).
        dmmgan = cfg.method == "dmmgan"
        self.pool = self.prior = self.reach_margin = None
        if dmmgan and cfg.multimodal_weight > 0:
            self.pool = MultimodalPool.build(
                self.train_windows, lambda motion, last: encode_history(motion, statistics, last),
                frame=lambda motion, last: self.predictor.to_model_frame(motion, last)[0],
                size=cfg.multimodal_pool, threshold=cfg.multimodal_threshold,
                count=cfg.multimodal_futures, seed=cfg.seed)
            if cfg.reach_weight > 0:
                self.reach_margin = reach_margin(self.pool, statistics, seed=cfg.seed)
            self.pool = self.pool.to(self.device)
        if dmmgan and cfg.pose_prior_weight > 0:
            self.prior = PosePrior.build(self.train_windows, size=cfg.pose_prior_poses,
                                         isolation=cfg.pose_prior_isolation).to(self.device)
        self.onset_margin = (onset_margin(self.train_windows, seed=cfg.seed)
                             if dmmgan and cfg.onset_weight > 0 else None)
        self.floor_margin = (floor_margin(self.train_windows, seed=cfg.seed)
                             if dmmgan and cfg.floor_weight > 0 else None)


def _networks(config: RunConfig, device: torch.device) -> tuple[
        torch.nn.Module, Critic | None, dict[str, torch.optim.Optimizer]]:
    """A resolved config's model, critic (DMMGAN only) and optimizers, freshly initialised
    (on the CPU's generator, so the same on any device), on ``device``."""
    train, model = config.train, build_model(config.model).to(device)
    if train.method == "dmmgan":
        critic = Critic(config.model).to(device)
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


def _seed_process(seed: int, processes: Processes) -> None:
    """Give each process but rank 0 its own stream of torch's global generator (dropout), after
    the weights were drawn from the run's seed; rank 0 goes on as one process would."""
    if processes.rank > 0:
        torch.manual_seed(seed + 1_000_003 * processes.rank)


def build_trainer(config: RunConfig, protocol: Protocol, archive: MotionArchive,
                  train_windows: WindowSet, *, device: str | torch.device = "cpu",
                  precision: str = "fp32", processes: Processes = Processes()) -> Trainer:
    """A fresh trainer. Every process builds the same one from the seed: the weights, the
    normalisation and the run's ``sampler``."""
    config = config.resolved(protocol, archive.skeleton)
    device = resolve_device(device)
    processes.rows(config.train.batch_size)  # a batch that does not split is an error now
    torch.manual_seed(config.train.seed)
    sampler = torch.Generator().manual_seed(config.train.seed)
    subset = torch.randperm(len(train_windows), generator=sampler)[:NORMALIZER_WINDOWS].numpy()
    last = protocol.observed_frames - 1
    hips = facing_hips(config.model, archive.skeleton)
    fitted, _ = model_frame(torch.from_numpy(train_windows.gather(np.sort(subset))), hips, last)
    normalizer = Normalizer.fit(fitted.numpy(), last)
    model, critic, optimizers = _networks(config, device)
    _seed_process(config.train.seed, processes)
    state = TrainState(processes=processes.world_size, device=device.type,
                       precision=check_precision(precision))
    return Trainer(config=config, protocol=protocol, archive=archive, normalizer=normalizer,
                   model=model, critic=critic, optimizers=optimizers, sampler=sampler,
                   state=state, train_windows=train_windows, device=device,
                   precision=precision, processes=processes)


def restore_trainer(path: Path, archive: MotionArchive, *, device: str | torch.device = "cpu",
                    precision: str = "fp32", processes: Processes = Processes()) -> Trainer:
    """Rebuild a :class:`Trainer` from ``last.pt`` with every state as it was saved. A run
    resumes with as many processes as it was started with; on another device kind or
    precision it continues, but not bit for bit as it would have."""
    content = load_checkpoint(path)
    device = resolve_device(device)
    if "optimizers" not in content:
        raise CheckpointError(f"{str(path)!r} holds no training state to resume from")
    saved_state = TrainState(**content["state"])
    if saved_state.processes != processes.world_size:
        raise CheckpointError(
            f"{str(path)!r} is a run of {saved_state.processes} process(es), and this resume has "
            f"{processes.world_size}; resume it with --nproc {saved_state.processes} (or torchrun "
            f"--nproc_per_node {saved_state.processes}): each process's random state is saved")
    if (saved_state.device, saved_state.precision) != (device.type, check_precision(precision)):
        warnings.warn(f"{str(path)!r} ran on {saved_state.device} in {saved_state.precision} and "
                      f"resumes on {device.type} in {precision}: it continues, but not exactly as "
                      "it would have", RuntimeWarning, stacklevel=2)
    config = RunConfig.from_resolved(content["config"])
    protocol = Protocol.from_dict(content["protocol"])
    if content["skeleton"] != archive.skeleton.to_dict():
        raise CheckpointError(f"{str(path)!r} was trained on skeleton {content['skeleton']['name']!r}, "
                              f"not {archive.skeleton.name!r}")
    config = config.resolved(protocol, archive.skeleton)
    train_windows = training_windows(archive, protocol, config.split, config.train.augment_speed)
    saved = content.get("data")  # older checkpoints have none
    if saved is not None and saved["fingerprint"] != train_windows.fingerprint:
        raise CheckpointError(f"{str(path)!r} was trained on {saved['source']!r}, and the training "
                              f"split of {archive.source!r} differs from it; resume with the "
                              "--data it started with")
    model, critic, optimizers = _networks(config, device)  # on the device before Adam's states load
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
        sampler=torch.Generator(), state=saved_state, train_windows=train_windows,
        device=device, precision=precision, processes=processes,
    )
    trainer.load_weights(content, path)
    trainer.state.device, trainer.state.precision = device.type, precision
    rng = content["rng"] if processes.rank == 0 else content["rng"]["ranks"][processes.rank - 1]
    torch.set_rng_state(rng["torch"])
    if "cuda" in rng and device.type == "cuda":
        torch.cuda.set_rng_state(rng["cuda"], device)
    trainer.sampler.set_state(content["rng"]["sampler"])
    return trainer


def batch_draw(trainer: Trainer, sample: Callable[[tuple[int, ...]], torch.Tensor],
               *shape: int) -> torch.Tensor:
    """``sample((B, *shape))`` for the whole global batch of ``B = train.batch_size`` rows,
    from ``trainer.sampler`` (the same in every process), of which this process keeps its rows
    ``(B / K, *shape)``, on its device. E.g. ``lambda size: torch.rand(size,
    generator=trainer.sampler)``."""
    rows = trainer.processes.rows(trainer.config.train.batch_size)
    return sample((trainer.config.train.batch_size, *shape))[rows].to(trainer.device)


def _uniform(trainer: Trainer, *shape: int) -> torch.Tensor:
    """U(0, 1) draws ``(B / K, *shape)`` of :func:`batch_draw`."""
    return batch_draw(trainer, lambda size: torch.rand(size, generator=trainer.sampler), *shape)


def make_batch(trainer: Trainer, windows: WindowSet) -> dict[str, torch.Tensor]:
    """A random batch, normalised: ``observed_pose (B, T_obs, P)``, ``observed_hip (B, T_obs, 3)``,
    ``future_pose (B, T_pred, P)``, ``future_hip (B, T_pred, 3)``, ``future_joints
    (B, T_pred, J, 3)`` hip-relative in metres (root row zero), the windows' indices
    ``window (B,)`` and their floors ``floor (B,)``, metres relative to the last observed hip.
    ``B`` is this process's share of ``train.batch_size`` (all of it in one process)."""
    train, t_obs = trainer.config.train, trainer.protocol.observed_frames
    indices = batch_draw(trainer, lambda size: torch.randint(len(windows), size,
                                                             generator=trainer.sampler))
    gathered = windows.gather(indices.cpu().numpy())  # (B, T, J, 3)
    # Each window's floor as the floor@Hs metric has it, below the last observed hip; a turn
    # about the vertical (augment_rotation) or a mirror image (augment_mirror) leaves heights
    # as they are.
    floor = floor_height(gathered[:, :t_obs]) - gathered[:, t_obs - 1, 0, 2]  # (B,)
    motion = torch.from_numpy(gathered).to(trainer.device)
    if train.augment_mirror:  # x -> -x with left and right swapped, in half of the windows
        flip = _uniform(trainer) < 0.5  # (B,)
        order = list(trainer.archive.skeleton.mirror_order)
        mirrored = motion[:, :, order] * motion.new_tensor([-1.0, 1.0, 1.0])
        motion = torch.where(flip[:, None, None, None], mirrored, motion)
    if train.augment_rotation:
        angle = _uniform(trainer) * 2 * math.pi
        cos, sin, zero, one = angle.cos(), angle.sin(), torch.zeros_like(angle), torch.ones_like(angle)
        rotation = torch.stack([cos, -sin, zero, sin, cos, zero, zero, zero, one], -1).view(-1, 3, 3)
        motion = torch.einsum("bij,btkj->btki", rotation, motion)
    if train.augment_noise > 0:  # tracker jitter on the observed frames only
        noise = batch_draw(trainer, lambda size: torch.randn(size, generator=trainer.sampler),
                           t_obs, *motion.shape[2:])  # (B, T_obs, J, 3)
        motion = torch.cat([motion[:, :t_obs] + train.augment_noise * noise.to(motion.dtype),
                            motion[:, t_obs:]], 1)
    motion, _ = trainer.predictor.to_model_frame(motion, last_observed=t_obs - 1)
    pose, hip = trainer.predictor.encode(motion, last_observed=t_obs - 1)
    future = motion[:, t_obs:]
    return {"observed_pose": pose[:, :t_obs], "observed_hip": hip[:, :t_obs],
            "future_pose": pose[:, t_obs:], "future_hip": hip[:, t_obs:],
            "future_joints": future - future[:, :, :1], "window": indices,
            "floor": torch.from_numpy(floor).to(trainer.device, torch.float32)}


def _update(trainer: Trainer, name: str, terms: dict[str, torch.Tensor], weights: dict[str, float],
            fraction: float, rate: float | None = None) -> dict[str, float]:
    """Backpropagate ``sum(weights * terms)``, average the gradients over the processes, and
    step optimizer ``name`` at ``rate``, by default the learning rate decayed linearly to 10% at
    ``fraction = 1`` of its budget. Returns this process's losses."""
    cfg, optimizer = trainer.config.train, trainer.optimizers[name]
    total = sum(weights[key] * value for key, value in terms.items())
    total.backward()
    parameters = [p for group in optimizer.param_groups for p in group["params"]]
    average_gradients(parameters, trainer.processes)
    torch.nn.utils.clip_grad_norm_(parameters, cfg.gradient_clip)
    for group in optimizer.param_groups:
        group["lr"] = cfg.learning_rate * (1.0 - 0.9 * fraction) if rate is None else rate
    optimizer.step()
    return {"loss": total.item(), **{key: value.item() for key, value in terms.items()}}


def dmmgan_step(trainer: Trainer, batch: dict[str, torch.Tensor]) -> dict[str, float]:
    """One critic update and one generator update. Returns the losses."""
    cfg, model, critic = trainer.config.train, trainer.model, trainer.critic
    stats = trainer.predictor.stats
    observed = torch.cat([batch["observed_pose"], batch["observed_hip"]], -1)  # (B, T_obs, P + 3)
    real = torch.cat([batch["future_pose"], batch["future_hip"]], -1)  # (B, T_pred, P + 3)
    batch_size = real.shape[0]

    with trainer.autocast():
        # The generator's pose samples, then hip trajectories for just the samples that the
        # losses use (the best one, a few random ones for the critic, the FDE's sample under
        # hip_final_weight, and the ground-truth pose): 2 + k (+ 1) instead of N + 1 roll-outs
        # of the hip module.
        pose = model.pose_module(batch["observed_pose"], batch["observed_hip"]).float()  # (B, N, T, P)
        metres = pose * stats["pose_std"] + stats["pose_mean"]  # (B, N, T, P)
        true_joints = batch["future_joints"]  # (B, T, J, 3)
        best, final = best_and_final(cfg, metres, true_joints)  # (B,), (B,)
        weights = data_weights(stats["pose_std"], cfg.pose_loss, cfg.pose_loss_horizon,
                               pose.shape[2])  # (T, P), (P,) or None
        hip_weights = data_weights(stats["hip_std"], cfg.hip_loss, cfg.hip_loss_horizon,
                                   pose.shape[2])  # (T, 3), (3,) or None
        rows = torch.arange(batch_size, device=pose.device)
        chosen = critic_choices(trainer)  # (B, k)
        k = chosen.shape[1]
        # Gamma, the critic's k, the FDE's sample where hip_final_weight asks for its hip (f = 1,
        # else 0), and the true pose.
        predicted = [pose[rows, best][:, None], pose[rows[:, None], chosen]]
        if cfg.hip_final_weight > 0:
            predicted.append(pose[rows, final][:, None])
        predicted = torch.cat(predicted, 1)  # (B, 1 + k + f, T, P)
        if trainer.config.model.detach_pose_for_hip:
            predicted = predicted.detach()
        hip = model.predict_hip(batch["observed_hip"],
                                torch.cat([predicted, batch["future_pose"][:, None]], 1)).float()  # (B, 2 + k + f, T, 3)
        fake = torch.cat([pose[rows[:, None], chosen], hip[:, 1:1 + k]], -1).flatten(0, 1)  # (B * k, T, P + 3)
        observed_k = observed.repeat_interleave(cfg.critic_samples, 0)

        # Critic step (WGAN-GP). Each real future is scored once (the mean is that of k
        # copies); the penalty is taken at the first penalty_samples of each history's k.
        critic_loss = losses.critic_loss(critic(observed, real).float(),
                                         critic(observed_k, fake.detach()).float())
        k_penalty = cfg.penalty_samples or cfg.critic_samples
        observed_p = observed.repeat_interleave(k_penalty, 0)
        penalty = losses.gradient_penalty(
            lambda x: critic(observed_p, x).float(), real.repeat_interleave(k_penalty, 0),
            fake.unflatten(0, (batch_size, -1))[:, :k_penalty].flatten(0, 1),
            alpha=_uniform(trainer, k_penalty).flatten())
    trainer.optimizers["critic"].zero_grad(set_to_none=True)
    (critic_loss + cfg.gradient_penalty_weight * penalty).backward()
    average_gradients(critic.parameters(), trainer.processes)
    trainer.optimizers["critic"].step()

    # Generator step.
    trainer.optimizers["generator"].zero_grad(set_to_none=True)
    with trainer.autocast():
        teacher_draws = _uniform(trainer, trainer.protocol.predicted_frames - 1)
        terms = {
            "best": losses.best_of_n_loss(pose, batch["future_pose"], best, weights),
            # The hip of the best sample, and the hip given the true future pose.
            "hip": losses.best_of_n_loss(hip, batch["future_hip"], torch.zeros_like(best), hip_weights)
            + losses.best_of_n_loss(hip, batch["future_hip"], torch.full_like(best, hip.shape[1] - 1),
                                    hip_weights),
            "teacher": losses.teacher_forcing_loss(
                model.rollout_teacher_forced(batch["observed_pose"], batch["future_pose"], best,
                                             ratio=cfg.teacher_forcing_ratio,
                                             draws=teacher_draws,
                                             observed_hip=batch["observed_hip"]).float(),
                batch["future_pose"], weights),
            "bone": losses.bone_length_loss(
                torch.cat([torch.zeros_like(metres[..., :3]), metres], -1).unflatten(-1, (-1, 3)),
                true_joints, trainer.archive.skeleton.bones),
            "adversarial": losses.generator_adversarial_loss(critic(observed_k, fake).float()),
        }
        factors = {"best": cfg.best_weight, "hip": cfg.hip_weight, "teacher": cfg.teacher_forcing_weight,
                   "bone": cfg.bone_weight, "adversarial": cfg.adversarial_weight}
        if cfg.endpoint_weight > 0:
            terms["endpoint"] = losses.best_of_n_loss(pose, batch["future_pose"], final, weights)
            factors["endpoint"] = cfg.endpoint_weight
        if cfg.hip_final_weight > 0:
            terms["hip_final"] = losses.best_of_n_loss(hip, batch["future_hip"],
                                                       torch.full_like(best, hip.shape[1] - 2),
                                                       hip_weights)
            factors["hip_final"] = cfg.hip_final_weight
        if trainer.pool is not None:
            last_pose = batch["observed_pose"][:, -1] * stats["pose_std"] + stats["pose_mean"]  # (B, P)
            futures, valid = trainer.pool.neighbours(
                last_pose, batch["window"], scores=_uniform(trainer, len(trainer.pool.last_pose)))
            targets = futures * stats["pose_std"] + stats["pose_mean"]  # (B, K, T, P) metres
            with torch.no_grad():
                distance = losses.pairwise_metric_distance(metres, targets)  # (B, K, N)
                match = multimodal_matches(trainer, distance, valid, best)  # (B, K * pulls)
            if trainer.reach_margin is not None:
                reach_count = (mean_count(valid.any(dim=1).sum() * metres.shape[1], trainer.processes)
                               if trainer.processes.distributed else None)
                terms["reach"] = losses.reach_loss(metres, targets, valid,
                                                   margin=trainer.reach_margin, count=reach_count)
                factors["reach"] = cfg.reach_weight
            if cfg.explorer_pull_weight > 0:
                # Every explorer of a window with a pseudo future, pulled to its nearest one.
                explorers = torch.nonzero(explorer_samples(trainer, pose.device)).squeeze(1)  # (E,)
                nearest = losses.nearest_futures(distance, valid)[:, explorers]  # (B, E)
                pulled = futures[rows[:, None], nearest]  # (B, E, T, P)
                has = valid.any(dim=1, keepdim=True).expand_as(nearest)  # (B, E)
                pull_count = (mean_count(has.sum(), trainer.processes)
                              if trainer.processes.distributed else None)
                terms["explorer_pull"] = losses.multimodal_loss(
                    pose, pulled, has, match=explorers.expand_as(nearest), weights=weights,
                    count=pull_count)
                factors["explorer_pull"] = cfg.explorer_pull_weight
            pulls = match.shape[1] // futures.shape[1]  # samples each future pulls
            futures, valid = futures.repeat(1, pulls, 1, 1), valid.repeat(1, pulls)
            # The mean over the whole batch's valid futures, in every process.
            count = mean_count(valid.sum(), trainer.processes) if trainer.processes.distributed else None
            terms["multimodal"] = losses.multimodal_loss(pose, futures, valid, match=match,
                                                         weights=weights, count=count)
            factors["multimodal"] = cfg.multimodal_weight
        if trainer.prior is not None:
            every = max(metres.shape[2] // 4, 1)  # four evenly spaced frames, the last one included
            terms["prior"] = trainer.prior.loss(metres[:, :, every - 1::every])
            factors["prior"] = cfg.pose_prior_weight
        if trainer.onset_margin is not None:
            observed = batch["observed_pose"][:, -2:] * stats["pose_std"] + stats["pose_mean"]  # (B, 2, P)
            terms["onset"] = losses.onset_loss(metres[:, :, 0], observed[:, 1], observed[:, 0],
                                               margin=trainer.onset_margin)
            factors["onset"] = cfg.onset_weight
        if trainer.floor_margin is not None:
            # The samples whose hips the step rolled out: the best one and the critic's random
            # ones, so that over the steps every sample's body, and the hip module, learn it.
            hip_height = hip[:, :1 + k, :, 2] * stats["hip_std"][2] + stats["hip_mean"][2]  # (B, 1 + k, T)
            pose_height = torch.cat([metres[rows, best][:, None], metres[rows[:, None], chosen]], 1)[..., 2::3]
            terms["floor"] = losses.floor_loss(hip_height, pose_height, batch["floor"],
                                               margin=trainer.floor_margin)
            factors["floor"] = cfg.floor_weight
        if cfg.uses_similarity and trainer.budget_spent() < cfg.similarity_fraction:
            terms["similarity"] = losses.similarity_loss(
                metres.unflatten(-1, (-1, 3)), epsilon=similarity_thresholds(trainer),
                variant=cfg.similarity_variant, exclude=similarity_excluded(trainer, best),
                frame_weights=losses.horizon_weights(metres.shape[2], cfg.similarity_horizon,
                                                     device=metres.device))
            factors["similarity"] = cfg.similarity_weight
        terms = {key: value.float() for key, value in terms.items()}
    values = _update(trainer, "generator", terms, factors, trainer.budget_spent())
    return {**values, "critic": critic_loss.item(), "penalty": penalty.item()}


def best_and_final(cfg: TrainConfig, metres: torch.Tensor,
                   true_joints: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Gamma, the sample nearest the truth (by the metric's distance under ``pose_loss =
    "metric"``, else the paper's summed per-joint distance), and the FDE's sample, nearest at
    the last frame: ``(B,)`` long each, of ``metres (B, N, T, P)`` and ``true_joints (B, T, J,
    3)``, hip-relative (root row zero)."""
    true_metres = true_joints[:, :, 1:].flatten(2)  # (B, T, P)
    with torch.no_grad():
        if cfg.pose_loss == "metric":
            best = losses.metric_distance(metres, true_metres[:, None]).argmin(dim=1)
        else:
            best = losses.best_sample_index(metres.unflatten(-1, (-1, 3)), true_joints[:, :, 1:])
        return best, losses.final_sample_index(metres, true_metres)


def hip_step(trainer: Trainer, batch: dict[str, torch.Tensor]) -> dict[str, float]:
    """The hip stage (``train.hip_minutes``): one update of the hip module alone, on the poses
    of the model that predicts, frozen, at ``train.hip_learning_rate``; the critic rests. The
    hip terms are the main stage's: Gamma's hip and the hip given the true future pose (and the
    FDE's sample's under ``hip_final_weight``), and the floor prior on the hips of Gamma and of
    ``critic_samples`` random samples, as the main stage has it, so that every sample's hip
    keeps its body on the floor. Returns the losses."""
    cfg, model, stats = trainer.config.train, trainer.model, trainer.predictor.stats
    if trainer.average is not None:
        # The trained poses become the averaged ones and stay so (the average of a constant).
        model.pose_module.load_state_dict(trainer.average.module.pose_module.state_dict())
    model.pose_module.eval()  # the poses as the model predicts them, without dropout
    trainer.optimizers["generator"].zero_grad(set_to_none=True)
    with trainer.autocast():
        with torch.no_grad():
            pose = model.pose_module(batch["observed_pose"], batch["observed_hip"]).float()  # (B, N, T, P)
        metres = pose * stats["pose_std"] + stats["pose_mean"]  # (B, N, T, P)
        best, final = best_and_final(cfg, metres, batch["future_joints"])  # (B,), (B,)
        rows = torch.arange(pose.shape[0], device=pose.device)
        chosen = critic_choices(trainer)  # (B, k)
        k = chosen.shape[1]
        predicted = [pose[rows, best][:, None], pose[rows[:, None], chosen],
                     *([pose[rows, final][:, None]] if cfg.hip_final_weight > 0 else []),
                     batch["future_pose"][:, None]]
        hip = model.predict_hip(batch["observed_hip"], torch.cat(predicted, 1)).float()  # (B, 2 + k + f, T, 3)
        weights = data_weights(stats["hip_std"], cfg.hip_loss, cfg.hip_loss_horizon, pose.shape[2])
        last = torch.full_like(best, hip.shape[1] - 1)
        terms = {"hip": losses.best_of_n_loss(hip, batch["future_hip"], torch.zeros_like(best), weights)
                 + losses.best_of_n_loss(hip, batch["future_hip"], last, weights)}
        factors = {"hip": cfg.hip_weight}
        if cfg.hip_final_weight > 0:
            terms["hip_final"] = losses.best_of_n_loss(hip, batch["future_hip"], last - 1, weights)
            factors["hip_final"] = cfg.hip_final_weight
        if trainer.floor_margin is not None:
            hip_height = hip[:, :1 + k, :, 2] * stats["hip_std"][2] + stats["hip_mean"][2]  # (B, 1 + k, T)
            pose_height = torch.cat([metres[rows, best][:, None], metres[rows[:, None], chosen]], 1)[..., 2::3]
            terms["floor"] = losses.floor_loss(hip_height, pose_height, batch["floor"],
                                               margin=trainer.floor_margin)
            factors["floor"] = cfg.floor_weight
        terms = {key: value.float() for key, value in terms.items()}
    return _update(trainer, "generator", terms, factors, 1.0, rate=cfg.hip_learning_rate)


def training_stage(trainer: Trainer) -> str | None:
    """The stage the next step belongs to: ``"main"``, every module within ``train.steps`` and
    ``train.minutes``; then ``"hip"``, the hip module alone for ``train.hip_minutes``; or None
    where training is done."""
    cfg, state = trainer.config.train, trainer.state
    main_left = state.step < cfg.steps and not (cfg.minutes and state.elapsed >= 60 * cfg.minutes)
    if main_left and state.hip_from is None:
        return "main"
    start = state.elapsed if state.hip_from is None else state.hip_from
    return "hip" if cfg.hip_minutes and state.elapsed < start + 60 * cfg.hip_minutes else None


def data_weights(std: torch.Tensor, loss: str, horizon: str, frames: int) -> torch.Tensor | None:
    """The weights of an MSE on z-scores whose features have spread ``std (D,)``: ``"metric"``
    makes it an MSE in metres (rescaled by the mean variance), ``"paper"`` leaves the z-scores
    (None); a ``horizon`` other than ``"uniform"`` weighs the frames too. Returns ``(D,)``,
    ``(frames, D)`` or None."""
    variance = std.pow(2)
    weights = variance / variance.mean() if loss == "metric" else None  # (D,)
    if horizon != "uniform":
        steps = losses.horizon_weights(frames, horizon, device=std.device)[:, None]  # (T, 1)
        weights = steps if weights is None else steps * weights  # (T, D)
    return weights


def critic_choices(trainer: Trainer) -> torch.Tensor:
    """The samples ``(B / K, k)`` long that the critic judges this step, ``k =
    critic_samples`` per window, uniform over all N samples or over the explorers
    (``critic_from``), with replacement."""
    cfg, num_samples = trainer.config.train, trainer.config.model.num_samples
    first = first_explorer(trainer) if cfg.critic_from == "explorers" else 0
    return first + batch_draw(trainer, lambda size: torch.randint(num_samples - first, size,
                                                                  generator=trainer.sampler),
                              cfg.critic_samples)


def floor_margin(windows: WindowSet, *, seed: int, size: int = 20_000) -> float:
    """The 95th percentile of the true futures' lowest-joint distance from the floor, over every
    future frame of up to ``size`` random windows (:func:`dmmgan.metrics.floor_offsets`), and at
    least the metric's 2 cm (:func:`dmmgan.metrics.floor_cut`)."""
    chosen = np.sort(np.random.default_rng(seed).permutation(len(windows))[:size])
    motion = windows.gather(chosen)
    t_obs = windows.protocol.observed_frames
    offsets = floor_offsets(motion[:, t_obs:], floor_height(motion[:, :t_obs]))
    return floor_cut(offsets)


def onset_margin(windows: WindowSet, *, seed: int, size: int = 20_000) -> float:
    """The 95th percentile of the true futures' change of velocity at their first frame
    (:func:`dmmgan.losses.onset_accelerations`, metres), over up to ``size`` random windows."""
    chosen = np.random.default_rng(seed).permutation(len(windows))[:size]
    t_obs = windows.protocol.observed_frames
    poses = torch.from_numpy(pose_vectors(windows.gather(np.sort(chosen))[:, t_obs - 2:t_obs + 1]))
    change = losses.onset_accelerations(poses[:, 2], poses[:, 1], poses[:, 0])
    return float(np.percentile(change.numpy(), 95))


def reach_margin(pool: MultimodalPool, statistics: dict[str, torch.Tensor], *, seed: int,
                 size: int = 2_000) -> float:
    """The 95th percentile of the true futures' distance to their nearest pseudo future
    (:func:`dmmgan.losses.reach_distances`, metres): ``size`` random windows of the pool, each
    against pseudo futures drawn as a step draws them (up to ``count`` of other sequences),
    those with none left out."""
    generator = torch.Generator().manual_seed(seed)
    rows = torch.randperm(len(pool.last_pose), generator=generator)[:size]
    futures, valid = pool.neighbours_of(pool.last_pose[rows], pool.sequence[rows], generator)
    std, mean = statistics["pose_std"], statistics["pose_mean"]
    distance = losses.reach_distances(pool.future[rows][:, None] * std + mean, futures * std + mean,
                                      valid)[:, 0]  # (size,)
    return float(np.percentile(distance[valid.any(dim=1)].numpy(), 95))


def multimodal_matches(trainer: Trainer, distance: torch.Tensor, valid: torch.Tensor,
                       best: torch.Tensor) -> torch.Tensor:
    """The samples that the pseudo futures pull, by the config's rule, from ``distance (B, K,
    N)``, ``valid (B, K)`` bool and the best samples ``best (B,)``: ``(B, K)`` long, future
    ``k``'s sample; ``(B, 2K)`` for "nearest-and-explorers", its nearest sample at ``k`` and its
    nearest explorer at ``K + k``."""
    cfg = trainer.config.train
    if cfg.multimodal_match == "distinct":
        return losses.distinct_matches(distance, valid, exclude=best)
    nearest = losses.nearest_matches(distance)
    if cfg.multimodal_match == "nearest":
        return nearest
    explorers = losses.nearest_matches(distance, explorer_samples(trainer, distance.device))
    return explorers if cfg.multimodal_match == "explorers" else torch.cat([nearest, explorers], 1)


def explorer_samples(trainer: Trainer, device: torch.device) -> torch.Tensor:
    """``(N,)`` bool: the samples the similarity loss spreads, the last ``similarity_samples``
    (all N when it is 0)."""
    return torch.arange(trainer.config.model.num_samples, device=device) >= first_explorer(trainer)


def first_explorer(trainer: Trainer) -> int:
    """The index of the first explorer: ``N - similarity_samples`` (0 when it is 0)."""
    cfg, num_samples = trainer.config.train, trainer.config.model.num_samples
    return num_samples - (cfg.similarity_samples or num_samples)


def similarity_excluded(trainer: Trainer, best: torch.Tensor) -> torch.Tensor | None:
    """The samples ``(B, N)`` bool that the similarity loss leaves alone: those that are not
    explorers (:func:`explorer_samples`), and the best one ``best (B,)`` unless the config says
    otherwise; ``None`` when none is."""
    cfg = trainer.config.train
    spared = ~explorer_samples(trainer, best.device)  # (N,)
    if not spared.any() and not cfg.similarity_excludes_best:
        return None
    mask = spared.expand(len(best), -1).clone()
    if cfg.similarity_excludes_best:
        mask[torch.arange(len(best), device=best.device), best] = True
    return mask


def similarity_thresholds(trainer: Trainer) -> float | torch.Tensor:
    """The similarity loss's epsilon on the paper's sum over frames: one value, or one per joint
    ``(J - 1,)`` scaled by each joint's spread in the training poses (``similarity_scale``).
    For the ``"sequence"`` variant, the whole-sequence distance of two futures whose every
    joint is ``similarity_epsilon`` apart at every frame: ``epsilon * sqrt(T_pred * (J - 1))``."""
    cfg = trainer.config.train
    if cfg.similarity_variant == "sequence":
        joints = trainer.predictor.stats["pose_std"].numel() // 3
        return cfg.similarity_epsilon * (trainer.protocol.predicted_frames * joints) ** 0.5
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
    boundary = vae_steps(trainer)
    stage_1 = step < boundary
    model.vae.requires_grad_(stage_1)
    optimizer = "vae" if stage_1 else "sampler"
    trainer.optimizers[optimizer].zero_grad(set_to_none=True)
    with trainer.autocast():
        observed = model.frames(batch["observed_pose"], batch["observed_hip"])  # (B, T_obs, F)
        future = model.frames(batch["future_pose"], batch["future_hip"])  # (B, T_pred, F)
        history = model.vae.encode_history(observed)  # h_x: (B, H)
        noise = batch_draw(trainer, lambda size: torch.randn(size, generator=trainer.sampler),
                           cfg.latent_dim)  # (B, Z)
        if stage_1:
            mean, log_variance = model.vae.encode_posterior(history, future)  # (B, Z)
            z = mean + (0.5 * log_variance).exp() * noise
            reconstruction = model.vae.decode(history, z, observed[:, -1]).float()  # (B, T_pred, F)
            terms = {"reconstruction": losses.sequence_sse(reconstruction, future).mean(),
                     "kl": losses.gaussian_kl(mean.float(), log_variance.float()).mean()}
            weights, fraction = {"reconstruction": 1.0, "kl": cfg.kl_weight}, step / boundary
        else:
            codes, mean, log_variance = model.latent_codes(history, noise)  # (B, K, Z)
            samples = model.decode_samples(history, codes, observed[:, -1]).float()  # (B, K, T_pred, F)
            # The energy's scale is per feature: the distance of two sequences over sqrt(T_pred F).
            scale = cfg.diversity_scale * math.sqrt(future[0].numel())
            terms = {"reconstruction": losses.sequence_sse(samples, future).min(dim=1).values.mean(),
                     "diversity": losses.diversity_energy(samples, scale=scale),
                     "kl": losses.gaussian_kl(mean.float(), log_variance.float()).mean()}
            weights = {"reconstruction": 1.0, "diversity": cfg.diversity_weight,
                       "kl": cfg.sampler_kl_weight}
            fraction = (step - boundary) / max(trainer.config.train.steps - boundary, 1)
    return _update(trainer, optimizer, terms, weights, fraction)


def stpotr_step(trainer: Trainer, batch: dict[str, torch.Tensor]) -> dict[str, float]:
    """One update of the STPOTR-style predictor on the MSE of its one future. Returns the losses."""
    trainer.optimizers["model"].zero_grad(set_to_none=True)
    with trainer.autocast():
        pose, hip = trainer.model(batch["observed_pose"], batch["observed_hip"])  # (B, 1, T, P), (B, 1, T, 3)
        terms = {"pose": F.mse_loss(pose[:, 0].float(), batch["future_pose"]),
                 "hip": F.mse_loss(hip[:, 0].float(), batch["future_hip"])}
    return _update(trainer, "model", terms, {"pose": 1.0, "hip": trainer.config.model.hip_weight},
                   trainer.budget_spent())


STEPS = {"dmmgan": dmmgan_step, "dlow": dlow_step, "stpotr": stpotr_step}


def first_scored_step(trainer: Trainer) -> int:
    """Validation and ``best.pt`` consider the steps after this one: DLow's CVAE stage has no
    trained sampler yet, so its futures say nothing about the final model."""
    return vae_steps(trainer) if trainer.config.train.method == "dlow" else 0


def validate(trainer: Trainer, windows: WindowSet,
             reference: np.ndarray | None = None) -> dict[str, Any]:
    """The :func:`~dmmgan.evaluate.evaluate` report of the predicting model on ``windows``,
    with the pose realism metrics against ``reference (R, D)`` (canonical training poses,
    :func:`~dmmgan.evaluate.realism_reference`) where one is given."""
    trainer.model.eval()
    report = evaluate(trainer.predictor.predict_numpy, windows, progress=False,
                      realism_reference=reference)
    trainer.model.train()
    return report


def validation_score(metrics: dict[str, float]) -> float:
    """Lower is better: pose and hip ADE + FDE on the validation split."""
    return metrics["ade"] + metrics["fde"] + metrics["ade_hip"] + metrics["fde_hip"]


def worst_implausible(report: dict[str, Any]) -> float:
    """The largest share of the windows in which one sample is implausible at 2 s: the least
    plausible sample's ``implausible_per_sample@2s`` of an :func:`~dmmgan.evaluate.evaluate`
    report with pose realism."""
    if "implausible_per_sample@2s" not in report:
        raise ValueError("the report has no implausible_per_sample@2s: evaluate with a "
                         "realism_reference, on a protocol that predicts 2 s ahead")
    return max(report["implausible_per_sample@2s"])


def may_be_best(report: dict[str, Any], select_implausible: float) -> bool:
    """Whether a validation step may become ``best.pt`` under ``train.select_implausible``:
    always at 0; otherwise when no sample is implausible in more than that share of windows."""
    return select_implausible == 0 or worst_implausible(report) <= select_implausible


# What a run folder holds; a new run refuses a folder that holds any of them.
RUN_ARTEFACTS = ("last.pt", "best.pt", "main.pt", "metrics.jsonl", "config.toml")


def train(config: RunConfig | None, *, archive: MotionArchive, protocol: Protocol,
          out: str | Path, resume: bool = False, steps: int | None = None,
          minutes: float | None = None, hip_minutes: float | None = None, progress: bool = True,
          overwrite: bool = False, device: str | torch.device = "cpu",
          precision: str = "fp32") -> Path:
    """Train (or resume) a run in folder ``out``; returns the path of ``best.pt``.

    ``steps``, ``minutes`` and ``hip_minutes``, when given, replace the config's budget (a
    finished run resumed with more ``hip_minutes`` goes on with its hip stage). With ``resume``, the
    config and protocol saved in ``out/last.pt`` are used (pass ``config=None``), and only the
    budget may change. A new run refuses a folder with an earlier run's files unless
    ``overwrite``, which deletes them first. Training stops with a :class:`FloatingPointError`
    at the first non-finite loss, before anything of that step is saved.

    ``device`` (``cpu``, ``cuda``, ``auto``) and ``precision`` (``fp32``, ``bf16``) are
    :mod:`dmmgan.devices`'. Started by torchrun (its environment variables set), this is one of
    K processes of a distributed run (:mod:`dmmgan.distributed`): on CUDA each takes GPU
    ``LOCAL_RANK``, and only rank 0 writes to ``out``.
    """
    processes = Processes.from_environment()
    device = resolve_device(device)
    if processes.distributed and device.type == "cuda":  # one GPU per process
        if processes.local_rank >= torch.cuda.device_count():
            raise ValueError(f"process {processes.local_rank} of this machine needs GPU "
                             f"{processes.local_rank}, but {torch.cuda.device_count()} are "
                             "visible; start at most as many processes as GPUs")
        device = torch.device("cuda", processes.local_rank)
    joined = processes.start(device)
    try:
        return _train(config, archive=archive, protocol=protocol, out=Path(out), resume=resume,
                      steps=steps, minutes=minutes, hip_minutes=hip_minutes,
                      progress=progress and processes.is_main,
                      overwrite=overwrite, device=device, precision=check_precision(precision),
                      processes=processes)
    finally:
        if joined:
            processes.stop()


def _train(config: RunConfig | None, *, archive: MotionArchive, protocol: Protocol, out: Path,
           resume: bool, steps: int | None, minutes: float | None, hip_minutes: float | None,
           progress: bool,
           overwrite: bool, device: torch.device, precision: str, processes: Processes) -> Path:
    last, best = out / "last.pt", out / "best.pt"
    main = processes.is_main
    earlier = [name for name in RUN_ARTEFACTS if (out / name).exists()]
    if resume:
        if not last.is_file():
            raise FileNotFoundError(f"nothing to resume: {str(last)!r} does not exist")
        trainer = restore_trainer(last, archive, device=device, precision=precision,
                                  processes=processes)
        config, protocol = trainer.config, trainer.protocol
    elif earlier and not overwrite:
        raise FileExistsError(f"{str(out)!r} already holds a run ({', '.join(earlier)}); pass "
                              "--resume to continue it, --overwrite to start afresh, or choose "
                              "another --out")
    elif config is None:
        raise ValueError("a new run needs a config")
    else:
        trainer = build_trainer(config, protocol, archive,
                                training_windows(archive, protocol, config.split,
                                                 config.train.augment_speed),
                                device=device, precision=precision, processes=processes)
    validates = trainer.config.split.validates
    _check_model_choice(trainer.config.train, trainer.protocol, validates)  # before --overwrite deletes
    broadcast_modules([trainer.model, trainer.critic], processes)
    barrier(processes)  # every process has read the folder before rank 0 changes it
    if main:
        _check_writable(out)
        if overwrite and not resume:
            for name in earlier:
                (out / name).unlink()
    train_windows = trainer.train_windows
    val_windows = make_windows(archive, protocol, "val", trainer.config.split) if validates else None
    cfg = trainer.config.train
    cfg.steps = cfg.steps if steps is None else steps
    cfg.minutes = cfg.minutes if minutes is None else minutes
    cfg.hip_minutes = cfg.hip_minutes if hip_minutes is None else hip_minutes
    cfg.__post_init__()
    # The training poses that the realism-aware model choice measures against (rank 0 validates).
    reference = realism_reference(train_windows) if cfg.select_implausible and main else None
    if cfg.num_threads:
        torch.set_num_threads(cfg.num_threads)
    keep_freed_memory()
    log_path = out / "metrics.jsonl"
    if main:
        (out / "config.toml").write_text(trainer.config.to_toml())
        _truncate_log(log_path, trainer.state.step)

    trainer.model.train()
    if trainer.critic is not None:
        trainer.critic.train()
    step_fn = STEPS[cfg.method]
    started = time.monotonic() - trainer.state.elapsed
    with (open(log_path, "a") if main else open(os.devnull, "w")) as log, tqdm(
            total=cfg.steps, initial=trainer.state.step,
            desc=f"train {cfg.variant if cfg.method == 'dmmgan' else cfg.method}",
            disable=not progress) as bar:
        while (stage := training_stage(trainer)) is not None:
            if stage == "hip" and trainer.state.hip_from is None:
                trainer.state.hip_from = trainer.state.elapsed
                if main:  # the model as the main stage left it, to set beside the stage's
                    save_checkpoint(out / "main.pt", trainer.payload(with_training_state=False))
            values = (step_fn if stage == "main" else hip_step)(trainer, make_batch(trainer, train_windows))
            # The whole batch's losses in every process, so all stop together on a bad one.
            values = average_values(values, processes, device)
            if not all(math.isfinite(value) for value in values.values()):
                raise FloatingPointError(
                    f"training diverged at step {trainer.state.step + 1}: the losses "
                    f"{ {k: v for k, v in values.items() if not math.isfinite(v)} } are not "
                    f"finite. Nothing of this step was saved; {str(last)!r} holds the last good "
                    "state. Lower train.learning_rate or gradient_clip, then start again")
            trainer.update_average()
            trainer.state.step += 1
            # Rank 0's clock in every process, so all agree on when the minutes run out.
            trainer.state.elapsed = broadcast_value(time.monotonic() - started, processes, device)
            step = trainer.state.step
            if step % cfg.log_every == 0 or step == 1:
                log.write(json.dumps({"step": step, "elapsed": round(trainer.state.elapsed, 2),
                                      **{k: round(v, 5) for k, v in values.items()}}) + "\n")
                log.flush()
                bar.set_postfix({k: f"{v:.3f}" for k, v in list(values.items())[1:4]})
            finished = training_stage(trainer) is None
            if (main and validates and (step % cfg.validate_every == 0 or finished)
                    and step > first_scored_step(trainer)):
                report = validate(trainer, val_windows, reference)
                metrics = report["metrics"]
                score = validation_score(metrics)
                realism = {} if reference is None else {
                    "val/implausible@2s": round(metrics["implausible@2s"], 5),
                    "val/implausible_worst@2s": round(worst_implausible(report), 5)}
                log.write(json.dumps({"step": step, "elapsed": round(trainer.state.elapsed, 2),
                                      **{f"val/{k}": round(v, 5) for k, v in metrics.items()
                                         if "@" not in k}, **realism}) + "\n")
                log.flush()
                if score < trainer.state.best_score and may_be_best(report, cfg.select_implausible):
                    trainer.state.best_score = score
                    save_checkpoint(best, trainer.payload(with_training_state=False))
            if step % cfg.checkpoint_every == 0 or finished:
                rng_states = gather(trainer.local_rng(), processes)
                if main:
                    save_checkpoint(last, trainer.payload(with_training_state=True,
                                                          rng_states=rng_states))
            bar.update(1)
    if main and (not best.exists() or not validates):  # without validation: the last step's
        if cfg.select_implausible:
            warnings.warn(f"at every validation step one sample was implausible in more than "
                          f"train.select_implausible = {cfg.select_implausible} of the windows "
                          f"at 2 s; {str(best)!r} is the last step's model")
        save_checkpoint(best, trainer.payload(with_training_state=False))
    barrier(processes)  # best.pt exists when any process returns
    return best


def _check_model_choice(cfg: TrainConfig, protocol: Protocol, validates: bool) -> None:
    """Refuse a ``select_implausible`` that cannot work: with no validation split, or with a
    protocol that does not predict 2 s ahead."""
    if not cfg.select_implausible:
        return
    if not validates:
        raise ValueError("train.select_implausible chooses best.pt on validation, and this "
                         "split holds none out ([split] val_fraction = 0, no val_subjects): "
                         "set it to 0, or keep a validation split")
    if 2.0 not in realism_frames(protocol):
        raise ValueError(f"train.select_implausible needs a protocol that predicts 2 s "
                         f"ahead; this one predicts {protocol.predicted_frames} "
                         f"frames at {protocol.fps:g} fps")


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
