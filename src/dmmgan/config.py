"""Typed run configuration: one dataclass per component, filled from a TOML file and flags.

A file has up to three tables, ``[model]``, ``[train]`` and ``[split]``, whose keys are the
fields of the method's config (``train.method``: :class:`~dmmgan.model.ModelConfig` for
DMMGAN, :class:`~dmmgan.dlow.DLowConfig`, :class:`~dmmgan.stpotr.STPOTRConfig`),
:class:`TrainConfig` and :class:`~dmmgan.windows.SplitConfig`. An unknown table or key is an
error. The frame counts, the number of samples, the joint count and ``use_pose_for_hip`` come
from the protocol, the skeleton and the variant, so a file may not set them.

>>> config = RunConfig.from_dict({"train": {"steps": 10}})
>>> config.train.steps, config.train.method, config.train.variant
(10, 'dmmgan', 'dmmgan')
>>> type(RunConfig.load(None, method="dlow").model).__name__
'DLowConfig'
"""

from __future__ import annotations

import dataclasses
import tomllib
import typing
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from dmmgan.losses import HORIZONS, SIMILARITY_VARIANTS
from dmmgan.methods import METHODS, MethodConfig
from dmmgan.model import ModelConfig
from dmmgan.protocols import Protocol
from dmmgan.skeleton import Skeleton, hip_joints
from dmmgan.windows import SplitConfig, speed_step

VARIANTS = ("dmmgan", "mmgan", "hip-only")
# Model config fields that the protocol, the skeleton and the variant decide.
DERIVED_MODEL_FIELDS = ("num_joints", "observed_frames", "predicted_frames", "num_samples",
                        "use_pose_for_hip", "parents", "mirror_order")
POSE_LOSSES = ("metric", "paper")
SIMILARITY_SCALES = ("joint", "uniform")
MULTIMODAL_MATCHES = ("nearest", "distinct", "explorers", "nearest-and-explorers")
CRITIC_FROM = ("all", "explorers")


class ConfigError(ValueError):
    """A configuration file or value that cannot be used."""


@dataclass
class TrainConfig:
    """The training loop's knobs. Defaults are those of session 5's DMMGAN, except for the
    budget (steps, minutes) and threads, which ``benchmarks/configs/*.toml`` set per run; the
    session-45 row (``h36m-dmmgan-v47e-2proc.toml``) also sets ``batch_size``,
    ``similarity_weight``, ``[model] dropout`` and ``hip_mirror``, and the session-31 row
    (``h36m-dmmgan-v39a-2proc.toml``) before it ``learning_rate``,
    ``ema_decay``, ``critic_samples``, ``penalty_samples``, ``similarity_samples``,
    ``similarity_epsilon``, ``floor_weight``, ``multimodal_match``, ``multimodal_weight``,
    ``multimodal_futures``, ``pose_prior_weight``, ``pose_prior_isolation``,
    ``endpoint_weight``, ``adversarial_weight``, ``augment_mirror``, ``onset_weight``,
    ``pose_loss_horizon``, ``[model] share_generators``, ``gru_hidden``, ``heading`` and
    ``hip_gru_hidden`` and ``[split] val_fraction = 0`` (docs/MODEL.md); its recipe, session
    29's ``h36m-dmmgan-v35a-2proc.toml``, also sets ``select_implausible``.

    The loss weights below are DMMGAN's; DLow and STPOTR keep theirs in their ``[model]``
    config, and use the budget, batch, learning rate, clipping and schedule from here."""

    # dmmgan, dlow or stpotr (see dmmgan.methods).
    method: str = "dmmgan"
    # DMMGAN only. dmmgan: all five losses; mmgan: no similarity loss; hip-only: the hip module
    # without the predicted-pose encoder (the paper's ablations).
    variant: str = "dmmgan"
    seed: int = 0
    # The budget: whichever of steps and minutes runs out first (minutes=0: no time limit).
    steps: int = 20_000
    minutes: float = 0.0
    batch_size: int = 64
    # Adam with beta1 = 0.5, as usual for WGAN-GP; the generator's rate decays linearly to
    # 10% over the budget (steps, or minutes where they run out first: Trainer.budget_spent),
    # which steadies the best-of-N error at the end.
    learning_rate: float = 1e-3
    critic_learning_rate: float = 2e-4
    gradient_clip: float = 1.0
    # > 0: the model that validates, predicts and is saved as best.pt is an exponential moving
    # average of the trained weights, w_avg <- ema_decay * w_avg + (1 - ema_decay) * w after
    # every step (torch.optim.swa_utils; last.pt keeps the trained weights too, to resume).
    # 0: the trained weights themselves (the paper).
    ema_decay: float = 0.0
    # Loss weights. The best-of-N MSE (normalised units) is the main signal; the others shape it.
    best_weight: float = 1.0
    # > 0: the best-of-N MSE once more, times this weight, for the sample whose last frame is
    # nearest the truth's (the FDE's choice, which may differ from Gamma, the ADE's), so that
    # the samples also learn to cover the endpoints (session 24). 0: off (the paper).
    endpoint_weight: float = 0.0
    hip_weight: float = 1.0
    # > 0: the hip MSE once more, times this weight, for the FDE's sample (as endpoint_weight
    # picks it), whose hip the metric's fde_hip scores; the hip loss above trains Gamma's hip and
    # the hip given the true pose only (session 26). 0: off (the paper).
    hip_final_weight: float = 0.0
    # The hip MSE terms (hip, hip_final): "paper", on z-scores, in which a metre of the hip's
    # height weighs about 30 times a metre of its travel forward (the height's spread is 0.06 m,
    # the travel's 0.31 m on Human3.6M); "metric", in metres (rescaled by the mean hip
    # variance, so their size stays that of a z-score MSE), as the trajectory metrics measure
    # it (session 33).
    hip_loss: str = "paper"
    # > 0: after the budget (steps, minutes), the hip module alone trains for this many minutes
    # more (train.hip_step), at hip_learning_rate, on the poses of the model that predicts (the
    # weights' moving average where there is one), frozen; the critic rests (session 33). The
    # hip module, which learns from poses that move while they train, still gains from steps
    # when the poses have stopped. 0: off (the paper trains every module to the end).
    hip_minutes: float = 0.0
    hip_learning_rate: float = 5e-4
    # How the future frames weigh in the hip MSE terms, as pose_loss_horizon for the poses.
    hip_loss_horizon: str = "uniform"
    teacher_forcing_weight: float = 0.5
    # Chance that a step of the teacher-forced roll-out of the best sample gets the ground truth.
    teacher_forcing_ratio: float = 0.5
    bone_weight: float = 0.1
    adversarial_weight: float = 0.01
    gradient_penalty_weight: float = 10.0
    # Random samples per history that the critic judges (all N is costly, above all for N = 50).
    critic_samples: int = 1
    # Of those, the ones per history at which the WGAN-GP penalty is taken (0: all of them).
    # The penalty's double backward is the costliest part of the critic's update, and it
    # regularises the critic's slope, for which one interpolate per history is enough.
    penalty_samples: int = 0
    # Where the critic's samples are drawn: "all" N samples, or "explorers", the last
    # similarity_samples (which must be set), whose bodies only the critic and the floor prior
    # judge (the likely ones have the best-of-N and pseudo-future terms too). Drawn with
    # replacement either way.
    critic_from: str = "all"
    # Similarity loss (docs/MODEL.md). "hinge" (the default): the per-joint distance between
    # the closest pair of samples, summed over frames, against similarity_epsilon * T_pred;
    # "sequence": every pair of non-best samples at least similarity_epsilon *
    # sqrt(T_pred * (J - 1)) apart as whole sequences (APD's distance); "paper": the paper's own
    # formula, which diverges. Applied for the first similarity_fraction of the budget
    # (the paper's M steps); switching it off lets the diversity collapse (docs/RESULTS.md),
    # so it stays on.
    similarity_variant: str = "hinge"
    similarity_weight: float = 1.0
    similarity_epsilon: float = 0.2
    similarity_fraction: float = 1.0
    # For "hinge" and "paper": "joint", the threshold of each joint is epsilon times that
    # joint's spread in the training poses over the mean spread (a hip joint, which moves
    # little about the root, gets a small one, a wrist a large one), so a real body can meet
    # all of them; "uniform", the paper's one epsilon for every joint, which the hips can only
    # meet by breaking the pelvis. "sequence" takes "uniform" (one threshold).
    similarity_scale: str = "joint"
    # How the future frames weigh in the similarity loss: "uniform" (the paper), "linear"
    # (frame k of T weighs 2k / (T + 1)) or "quadratic", so that samples need not part at the
    # first frame.
    similarity_horizon: str = "uniform"
    # True: the best sample Gamma is left out of the pair search, so the similarity loss
    # spreads the other N - 1 samples and never pushes Gamma away from the truth; False: the
    # paper's search over all N.
    similarity_excludes_best: bool = True
    # 0: the similarity loss spreads all N samples (the paper). k in [2, N): only the last k;
    # the first N - k are left to the data terms, as in MMGAN, and aim at the likely futures,
    # while the last k explore.
    similarity_samples: int = 0
    # "metric": the best sample Gamma is chosen by the evaluation's distance (the L2 norm of
    # the whole pose vector, summed over frames) and the pose MSE terms are in metres (rescaled
    # by the mean pose variance, so their size stays that of a z-score MSE); "paper": Gamma by
    # the summed per-joint distance and the MSE on z-scores, in which a hip coordinate weighs
    # ~250 times a wrist coordinate.
    pose_loss: str = "metric"
    # How the future frames weigh in the pose data terms (best-of-N, teacher forcing,
    # multimodal, explorer pull): "uniform" (the paper), "linear" (frame k of T weighs
    # 2k / (T + 1), mean 1), which leans them toward the last frames that FDE measures, or
    # "quadratic" (6k^2 / ((T + 1)(2T + 1)), mean 1), steeper still.
    pose_loss_horizon: str = "uniform"
    # Multimodal pseudo ground truth (as in DLow's and GSPS's multimodal losses): for each
    # training window, up to multimodal_futures futures of other training sequences whose last
    # observed pose lies within multimodal_threshold (the metric's, metres) of its own, drawn
    # from a pool of multimodal_pool random training windows; each is matched to its nearest
    # sample, which gets its MSE. This gives a data term to samples other than Gamma.
    # multimodal_match: "nearest", each future to its nearest sample (DLow's and GSPS's rule;
    # most of them pick Gamma or its neighbours); "distinct", each to a sample of its own other
    # than Gamma (the assignment of least total distance), so that up to N - 1 samples get
    # one; it needs multimodal_futures <= N - 1; "explorers", each to its nearest explorer
    # (one of the last similarity_samples samples, which must be set), so that the samples
    # the similarity loss spreads are also pulled to futures that happen; "nearest-and-explorers",
    # each pulls both its nearest sample and its nearest explorer (the mean over the 2K pulls).
    multimodal_match: str = "nearest"
    multimodal_weight: float = 0.5
    multimodal_threshold: float = 0.5
    multimodal_futures: int = 4
    multimodal_pool: int = 30_000
    # explorer_pull_weight > 0: every explorer (one of the last similarity_samples samples)
    # whose window has a pseudo future is also pulled to its nearest one, with this weight:
    # the reverse of the matching above, which pulls only the explorers that some future finds
    # nearest and leaves the others to the similarity push alone. It needs multimodal_weight
    # > 0 (the pool) and similarity_samples. 0: off.
    explorer_pull_weight: float = 0.0
    # reach_weight > 0: every sample farther from its nearest pseudo future (the mean over the
    # future frames of the L2 norm of the pose vector's difference, metres) than the 95th
    # percentile of that distance for the true training futures (Trainer.reach_margin) pays
    # the squared excess, times this weight: a future need not be one that a similar history
    # led to, but it may not go where none of them could reach. Free for the likely samples,
    # it holds the explorers to continuations of their own history instead of one far pose
    # whatever the history (session 24). It needs multimodal_weight > 0 (the pool). 0: off.
    reach_weight: float = 0.0
    # Pose prior (dmmgan.pose_prior): generated poses at four evenly spaced future frames
    # farther from their nearest pose of a bank of pose_prior_poses training poses than the
    # spread of real poses pay the squared excess (metres), times pose_prior_weight.
    pose_prior_weight: float = 8.0
    pose_prior_poses: int = 10_000
    # > 0: bank poses farther than this many margins from every other bank pose are dropped
    # from the prior (PosePrior.build): a lone pose lets a sample sit on it in every window at
    # no cost. 1.5 margins is about the realism metric's cut on Human3.6M. 0: the whole bank.
    pose_prior_isolation: float = 0.0
    # Onset prior (losses.onset_loss): every sample's change of velocity at the first predicted
    # frame beyond the 95th percentile of the true futures' pays the squared excess (metres),
    # times onset_weight, so that no future leaps away from its history.
    onset_weight: float = 8.0
    # Floor prior (losses.floor_loss): every sample's lowest joint farther from its window's
    # floor than the 95th percentile of the true futures' (at any future frame) pays the
    # squared excess (metres), times floor_weight. It is taken on the samples whose hips a
    # step rolls out anyway (the best one and the critic's critic_samples random ones), so it
    # costs nothing and reaches every sample over the steps. 0: off.
    floor_weight: float = 0.0
    # Rotating each training window about the vertical axis by a random angle.
    augment_rotation: bool = False
    # Mirroring each training window left to right with probability 1/2: x -> -x and every
    # left joint swapped with its right one (the skeleton's symmetry pairs), so that the model
    # sees each motion as the other side of the body would make it.
    augment_mirror: bool = False
    # Speed augmentation (session 32): the training sequences are also cut at each of these
    # speeds, every (frame_step * speed)-th source frame (dmmgan.windows.training_windows;
    # 0.8 and 1.2 at the dmmgan protocol), and a batch draws from all the windows alike.
    augment_speed: tuple[float, ...] = ()
    # Sensor noise (session 40): Gaussian noise of this standard deviation, in metres, added to
    # every coordinate of every observed joint of each training window (not to its future), as
    # a body tracker's jitter would, so that the model does not lean on the last observed
    # frame's exact values. 0: off.
    augment_noise: float = 0.0
    log_every: int = 50
    validate_every: int = 500
    # Model choice. 0: best.pt is the validation step of lowest pose and hip ADE + FDE. In
    # (0, 1]: only among the steps at which no sample is implausible in more than this share of
    # the validation windows at 2 s (the pose realism metric, against the training poses), so
    # that a step whose one explorer has folded is never chosen (session 25); if no step
    # qualifies, best.pt is the last step's, and the log says so.
    select_implausible: float = 0.0
    checkpoint_every: int = 250
    num_threads: int = 0  # 0: torch's default

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ConfigError(f"unknown method {self.method!r}; valid: {', '.join(METHODS)}")
        if self.variant not in VARIANTS:
            raise ConfigError(f"unknown variant {self.variant!r}; valid: {', '.join(VARIANTS)}")
        if self.method != "dmmgan" and self.variant != "dmmgan":
            raise ConfigError(f"variant {self.variant!r} is a DMMGAN ablation; method "
                              f"{self.method!r} has no variants")
        if self.similarity_variant not in SIMILARITY_VARIANTS:
            raise ConfigError(f"unknown similarity_variant {self.similarity_variant!r}; valid: "
                              f"{', '.join(SIMILARITY_VARIANTS)}")
        if self.similarity_scale not in SIMILARITY_SCALES:
            raise ConfigError(f"unknown similarity_scale {self.similarity_scale!r}; valid: "
                              f"{', '.join(SIMILARITY_SCALES)}")
        if self.similarity_horizon not in HORIZONS:
            raise ConfigError(f"unknown similarity_horizon {self.similarity_horizon!r}; valid: "
                              f"{', '.join(HORIZONS)}")
        if self.similarity_variant == "sequence" and self.similarity_scale != "uniform":
            raise ConfigError("similarity_variant 'sequence' takes one threshold for the whole "
                              "sequence: set similarity_scale = 'uniform'")
        if self.multimodal_match not in MULTIMODAL_MATCHES:
            raise ConfigError(f"unknown multimodal_match {self.multimodal_match!r}; valid: "
                              f"{', '.join(MULTIMODAL_MATCHES)}")
        if self.critic_from not in CRITIC_FROM:
            raise ConfigError(f"unknown critic_from {self.critic_from!r}; valid: {', '.join(CRITIC_FROM)}")
        if self.pose_loss_horizon not in HORIZONS:
            raise ConfigError(f"unknown pose_loss_horizon {self.pose_loss_horizon!r}; valid: "
                              f"{', '.join(HORIZONS)}")
        if self.pose_loss not in POSE_LOSSES:
            raise ConfigError(f"unknown pose_loss {self.pose_loss!r}; valid: {', '.join(POSE_LOSSES)}")
        if self.hip_loss not in POSE_LOSSES:
            raise ConfigError(f"unknown hip_loss {self.hip_loss!r}; valid: {', '.join(POSE_LOSSES)}")
        if self.hip_loss_horizon not in HORIZONS:
            raise ConfigError(f"unknown hip_loss_horizon {self.hip_loss_horizon!r}; valid: "
                              f"{', '.join(HORIZONS)}")
        for name in ("multimodal_weight", "multimodal_threshold", "pose_prior_weight",
                     "pose_prior_isolation", "onset_weight", "floor_weight", "explorer_pull_weight",
                     "reach_weight", "endpoint_weight", "hip_final_weight", "augment_noise"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"train.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("steps", "batch_size", "log_every", "validate_every", "checkpoint_every",
                     "critic_samples", "multimodal_futures", "multimodal_pool", "pose_prior_poses"):
            if getattr(self, name) < 1:
                raise ConfigError(f"train.{name} must be >= 1, got {getattr(self, name)}")
        if not 0 <= self.select_implausible <= 1:
            raise ConfigError(f"train.select_implausible must be in [0, 1], got {self.select_implausible}")
        if not 0 <= self.ema_decay < 1:
            raise ConfigError(f"train.ema_decay must be in [0, 1), got {self.ema_decay}")
        if not 0 <= self.penalty_samples <= self.critic_samples:
            raise ConfigError(f"train.penalty_samples must be in [0, critic_samples = "
                              f"{self.critic_samples}], got {self.penalty_samples}")
        if self.similarity_samples < 0:
            raise ConfigError(f"train.similarity_samples must be >= 0, got {self.similarity_samples}")
        if self.minutes < 0:
            raise ConfigError(f"train.minutes must be >= 0, got {self.minutes}")
        if self.hip_minutes < 0:
            raise ConfigError(f"train.hip_minutes must be >= 0, got {self.hip_minutes}")
        if self.hip_minutes and self.method != "dmmgan":
            raise ConfigError(f"train.hip_minutes trains DMMGAN's hip module; method "
                              f"{self.method!r} has none")
        if self.hip_learning_rate <= 0:
            raise ConfigError(f"train.hip_learning_rate must be > 0, got {self.hip_learning_rate}")
        if not 0.0 <= self.teacher_forcing_ratio <= 1.0:
            raise ConfigError(f"train.teacher_forcing_ratio must be in [0, 1], got "
                              f"{self.teacher_forcing_ratio}")

    @property
    def uses_similarity(self) -> bool:
        return self.variant != "mmgan" and self.similarity_weight > 0


@dataclass
class RunConfig:
    model: MethodConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    split: SplitConfig = field(default_factory=SplitConfig)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "RunConfig":
        unknown = set(data) - {"model", "train", "split"}
        if unknown:
            raise ConfigError(f"unknown config table(s) {sorted(unknown)}; valid: model, train, split")
        model = dict(data.get("model", {}))
        derived = set(model) & set(DERIVED_MODEL_FIELDS)
        if derived:
            raise ConfigError(f"model.{sorted(derived)[0]} is set by the protocol, skeleton or variant; "
                              "remove it from the config")
        train = _build(TrainConfig, data.get("train", {}), "train")
        return cls(model=_build(METHODS[train.method], model, "model"), train=train,
                   split=_build(SplitConfig, data.get("split", {}), "split"))

    @classmethod
    def from_resolved(cls, data: dict[str, Any]) -> "RunConfig":
        """Rebuild a config saved by :meth:`to_dict` after :meth:`resolved`."""
        model = {key: value for key, value in data.get("model", {}).items()
                 if key not in DERIVED_MODEL_FIELDS}
        return cls.from_dict({**data, "model": model})

    @classmethod
    def from_file(cls, path: str | Path) -> "RunConfig":
        return cls.load(path)

    @classmethod
    def load(cls, path: str | Path | None, **train: Any) -> "RunConfig":
        """The config of TOML file ``path`` (``None``: the defaults), with the ``[train]``
        values given as keywords (e.g. ``method``, ``variant``, ``seed``) put in before the
        ``[model]`` table is read; ``None`` keywords are ignored."""
        data: dict[str, Any] = {}
        if path is not None:
            try:
                data = tomllib.loads(Path(path).read_text())
            except tomllib.TOMLDecodeError as error:
                raise ConfigError(f"config {str(path)!r} is not valid TOML: {error}") from error
        overrides = {key: value for key, value in train.items() if value is not None}
        return cls.from_dict({**data, "train": {**data.get("train", {}), **overrides}})

    def resolved(self, protocol: Protocol, skeleton: Skeleton) -> "RunConfig":
        """The config with the protocol's and skeleton's sizes, the variant and the split
        subjects of the skeleton's dataset applied (a deterministic method has no
        ``num_samples`` field and keeps its one sample)."""
        derived = dict(num_joints=skeleton.num_joints, observed_frames=protocol.observed_frames,
                       predicted_frames=protocol.predicted_frames, num_samples=protocol.num_samples,
                       use_pose_for_hip=self.train.variant != "hip-only", parents=skeleton.parents,
                       mirror_order=skeleton.mirror_order if skeleton.symmetry else ())
        train = self.train
        if train.method == "dmmgan" and train.similarity_samples and not (
                2 + train.similarity_excludes_best <= train.similarity_samples <= protocol.num_samples):
            raise ConfigError(f"similarity_samples must be 0 (all) or in "
                              f"[{2 + train.similarity_excludes_best}, {protocol.num_samples}] for "
                              f"N = {protocol.num_samples}, got {train.similarity_samples}")
        if (train.method == "dmmgan" and train.multimodal_match == "distinct"
                and train.multimodal_weight > 0 and train.multimodal_futures > protocol.num_samples - 1):
            raise ConfigError(f"multimodal_match 'distinct' gives each future its own sample other "
                              f"than the best one: multimodal_futures must be at most "
                              f"{protocol.num_samples - 1} for N = {protocol.num_samples}, got "
                              f"{train.multimodal_futures}")
        if (train.method == "dmmgan" and train.multimodal_match in ("explorers", "nearest-and-explorers")
                and train.multimodal_weight > 0 and not train.similarity_samples):
            raise ConfigError(f"multimodal_match {train.multimodal_match!r} matches the futures to "
                              f"the explorers: set similarity_samples too")
        if train.method == "dmmgan" and train.critic_from == "explorers" and not train.similarity_samples:
            raise ConfigError("critic_from 'explorers' draws the critic's samples from the "
                              "explorers: set similarity_samples too")
        if train.method == "dmmgan" and train.explorer_pull_weight > 0 and (
                train.multimodal_weight == 0 or not train.similarity_samples):
            raise ConfigError("explorer_pull_weight pulls the explorers to the multimodal pseudo "
                              "futures: it needs multimodal_weight > 0 and similarity_samples")
        if train.method == "dmmgan" and train.reach_weight > 0 and train.multimodal_weight == 0:
            raise ConfigError("reach_weight measures each sample's distance to the multimodal "
                              "pseudo futures: it needs multimodal_weight > 0")
        for speed in train.augment_speed:
            try:
                speed_step(protocol, speed)
            except ValueError as error:
                raise ConfigError(f"train.augment_speed: {error}") from error
        if train.augment_mirror and not skeleton.symmetry:
            raise ConfigError(f"augment_mirror swaps left and right joints, and skeleton "
                              f"{skeleton.name!r} has no left/right pairs")
        if getattr(self.model, "hip_mirror", False) and not skeleton.symmetry:
            raise ConfigError(f"hip_mirror swaps left and right joints, and skeleton "
                              f"{skeleton.name!r} has no left/right pairs")
        if getattr(self.model, "heading", "world") == "facing":
            if train.augment_rotation:
                raise ConfigError("augment_rotation does nothing with heading = 'facing', which "
                                  "turns every window to face the same way: drop one of them")
            try:
                hip_joints(skeleton)
            except ValueError as error:
                raise ConfigError(f"heading 'facing' needs the hips: {error}") from error
        names = {f.name for f in dataclasses.fields(self.model)}
        model = dataclasses.replace(self.model, **{key: value for key, value in derived.items()
                                                   if key in names})
        return dataclasses.replace(self, model=model, split=self.split.resolved(skeleton))

    def to_dict(self) -> dict[str, Any]:
        return {"model": asdict(self.model), "train": asdict(self.train), "split": asdict(self.split)}

    def to_toml(self) -> str:
        """A file that :meth:`from_file` reads back; derived fields are shown as comments."""
        lines = []
        for table, values in self.to_dict().items():
            lines.append(f"[{table}]")
            for key, value in values.items():
                derived = table == "model" and key in DERIVED_MODEL_FIELDS
                lines.append(f"{'# (derived) ' if derived else ''}{key} = {_toml_value(value)}")
            lines.append("")
        return "\n".join(lines)


def _build(kind: type, values: dict[str, Any], table: str) -> Any:
    names = {f.name for f in dataclasses.fields(kind)}
    unknown = set(values) - names
    if unknown:
        raise ConfigError(f"unknown key(s) {sorted(unknown)} in [{table}]; valid: {sorted(names)}")
    hints = typing.get_type_hints(kind)
    converted = {key: _checked_value(value, hints[key], f"{table}.{key}")
                 for key, value in values.items()}
    try:
        return kind(**converted)
    except (TypeError, ValueError) as error:
        raise ConfigError(f"[{table}]: {error}") from error


def _checked_value(value: Any, hint: Any, where: str) -> Any:
    """``value`` as the field type ``hint`` wants it (a TOML list becomes a tuple), or a
    :class:`ConfigError` naming the key and the expected type. An int is accepted where a float
    is expected; a bool is never taken for a number, nor a string for a list."""
    if typing.get_origin(hint) is tuple:
        item = typing.get_args(hint)[0]
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where} must be a list of {item.__name__}, got {value!r}")
        return tuple(_checked_value(element, item, f"{where}[{index}]")
                     for index, element in enumerate(value))
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if not isinstance(value, hint) or (hint is int and isinstance(value, bool)):
        raise ConfigError(f"{where} must be {'a' if hint is not int else 'an'} "
                          f"{hint.__name__}, got {value!r} ({type(value).__name__})")
    return value


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(item) for item in value) + "]"
    if isinstance(value, str):
        return f'"{value}"'
    return repr(value)
