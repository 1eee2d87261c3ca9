"""Cutting archives into observed/predicted windows, and the train/validation/test splits.

An archive at another rate than the protocol's source rate (``protocol.source_fps``, 50 Hz) is
first resampled to it by linear interpolation (:func:`dmmgan.resample.resample_sequence`).
Test windows follow ``EVALUATION.md``: for each test sequence (subsampled to the protocol's
rate, phase 0), windows start at ``s = 0, t_obs, 2 t_obs, ...`` while
``s + t_obs + t_pred < T``. Training windows start every ``train_stride`` model frames and,
when the protocol subsamples, use every phase of the subsampling. Validation takes the last
``val_fraction`` of each training sequence, so it never touches the test subjects nor overlaps
the training frames. The subjects of each split and the takes left out default to those of
the archive's dataset (:mod:`dmmgan.datasets`). :func:`training_windows` may add the training
sequences cut again at other speeds (``[train] augment_speed``).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from dmmgan.data import DataError, MotionArchive, parse_key
from dmmgan.datasets import dataset_for
from dmmgan.protocols import Protocol
from dmmgan.resample import resample_sequence
from dmmgan.skeleton import Skeleton

SPLITS = ("train", "val", "test")


@dataclass(frozen=True)
class SplitConfig:
    """Which subjects train and test, and how training and validation windows are cut."""

    # Empty: the subjects of the archive's dataset (dmmgan.datasets), for example S1, S5, S6,
    # S7 and S8 against S9 and S11 for Human3.6M; see resolved().
    train_subjects: tuple[str, ...] = ()
    test_subjects: tuple[str, ...] = ()
    # The tail of each training sequence held out for validation (hyper-parameters, model
    # selection). 10% keeps ~90% of the training motion while giving ~1,000 validation windows.
    # 0 with no val_subjects: no validation, every training frame trains (a final model whose
    # recipe was chosen on validation before; best.pt is then the last step's).
    val_fraction: float = 0.1
    # Training subjects held out whole for validation (for example ("S8",)): their sequences
    # give validation windows only, so that model choice sees a person it never trained on.
    # The other training subjects still give the tails of val_fraction (0: none).
    val_subjects: tuple[str, ...] = ()
    train_stride: int = 1

    def __post_init__(self) -> None:
        overlap = set(self.train_subjects) & set(self.test_subjects)
        if overlap:
            raise ValueError(f"subjects {sorted(overlap)} are in both the train and test splits")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in [0, 1), got {self.val_fraction}")
        if self.train_stride < 1:
            raise ValueError(f"train_stride must be >= 1, got {self.train_stride}")

    @property
    def validates(self) -> bool:
        """Whether this split holds anything out for validation."""
        return self.val_fraction > 0 or bool(self.val_subjects)

    def resolved(self, skeleton: Skeleton) -> "SplitConfig":
        """This split with the empty subject lists filled in from the dataset of ``skeleton``."""
        dataset = dataset_for(skeleton)
        resolved = replace(self, train_subjects=self.train_subjects or dataset.train_subjects,
                           test_subjects=self.test_subjects or dataset.test_subjects)
        unknown = set(self.val_subjects) - set(resolved.train_subjects)
        if unknown:
            raise ValueError(f"validation subjects {sorted(unknown)} are not training subjects "
                             f"{list(resolved.train_subjects)}")
        if set(self.val_subjects) == set(resolved.train_subjects):
            raise ValueError("every training subject is held out for validation: nothing is left to train on")
        return resolved


@dataclass
class WindowSet:
    """Windows of one split, stored as offsets into one concatenated frame buffer.

    ``buffer`` is ``(F, J, 3)``: every (subsampled) sequence end to end. Window ``i`` is
    ``buffer[offsets[i] : offsets[i] + window_frames]``. ``keys[i]`` and ``starts[i]`` give its
    sequence and its first frame in the source sequence at ``protocol.source_fps`` (an archive
    at another rate is resampled to it first). ``skipped``
    are the split's sequences too short for a window, ``excluded`` its takes that the dataset
    leaves out. ``skeleton`` is the archive's (:func:`make_windows` sets it); the realism
    metrics of evaluation need it.
    """

    protocol: Protocol
    buffer: np.ndarray
    offsets: np.ndarray
    keys: list[str]
    starts: np.ndarray
    skipped: list[str] = field(default_factory=list)
    skeleton: Skeleton | None = None
    excluded: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.offsets)

    @property
    def actions(self) -> list[str]:
        return [parse_key(key)[1] for key in self.keys]

    @cached_property
    def fingerprint(self) -> str:
        """SHA-256 of the frames and window offsets: the same data cut the same way gives the
        same value (a resumed run checks that it trains on what it started on)."""
        digest = hashlib.sha256(np.ascontiguousarray(self.buffer, dtype=np.float32).tobytes())
        digest.update(np.ascontiguousarray(self.offsets, dtype=np.int64).tobytes())
        return digest.hexdigest()

    def gather(self, indices: np.ndarray | slice | None = None) -> np.ndarray:
        """Windows ``(W, T_obs + T_pred, J, 3)`` for ``indices`` (all when ``None``)."""
        offsets = self.offsets if indices is None else self.offsets[indices]
        frames = offsets[:, None] + np.arange(self.protocol.window_frames)
        return self.buffer[frames]


def split_of(key: str, config: SplitConfig) -> str:
    """``"train"`` or ``"test"``: the split of sequence ``key`` under a resolved ``config``
    (:meth:`SplitConfig.resolved`)."""
    subject, _ = parse_key(key)
    if subject in config.train_subjects:
        return "train"
    if subject in config.test_subjects:
        return "test"
    raise DataError(
        f"sequence {key!r} has subject {subject!r}, which is in neither the train subjects "
        f"{list(config.train_subjects)} nor the test subjects {list(config.test_subjects)}"
    )


def make_windows(archive: MotionArchive, protocol: Protocol, split: str,
                 config: SplitConfig = SplitConfig()) -> WindowSet:
    """Cut the ``split`` ("train", "val" or "test") of ``archive`` into windows, leaving out
    the takes that the archive's dataset excludes."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; valid: {', '.join(SPLITS)}")
    config = config.resolved(archive.skeleton)
    left_out = dataset_for(archive.skeleton).excluded
    step, length = protocol.frame_step, protocol.window_frames
    pieces, offsets, keys, starts, skipped, excluded = [], [], [], [], [], []
    total = 0
    for key, joints in archive.sequences.items():
        sequence_split = split_of(key, config)
        joints = resample_sequence(joints, archive.fps, protocol.source_fps)
        if (sequence_split == "test") != (split == "test"):
            continue
        if key in left_out:
            excluded.append(key)
            continue
        first, last = 0, len(joints)
        held_out = parse_key(key)[0] in config.val_subjects
        if split == "train" and held_out:
            continue
        if split != "test" and not held_out:
            boundary = len(joints) - int(round(config.val_fraction * len(joints)))
            if split == "val" and boundary == len(joints):
                continue  # val_fraction = 0: no tail of this sequence
            first, last = (0, boundary) if split == "train" else (boundary, len(joints))
        phases = range(step) if split == "train" else (0,)
        stride = config.train_stride if split == "train" else protocol.observed_frames
        found = False
        for phase in phases:
            frames = joints[first + phase:last:step]
            # The rule of EVALUATION.md: s + t_obs + t_pred < T (strict).
            window_starts = np.arange(0, len(frames) - length, stride)
            if len(window_starts) == 0:
                continue
            found = True
            pieces.append(frames)
            offsets.append(total + window_starts)
            starts.append(first + phase + window_starts * step)
            keys.extend([key] * len(window_starts))
            total += len(frames)
        if not found:
            skipped.append(key)
    if not pieces:
        wanted = config.test_subjects if split == "test" else config.train_subjects
        hint = (f" (validation uses the last {config.val_fraction:g} of each training sequence: "
                "raise [split] val_fraction)" if split == "val" and skipped else "")
        raise DataError(
            f"no {split} windows of {length} frames in {archive.source!r} for protocol "
            f"{protocol.name!r}: {len(skipped)} sequences of the {split} subjects "
            f"{', '.join(wanted)} are too short{hint}; the archive's subjects are "
            f"{', '.join(sorted({parse_key(key)[0] for key in archive.sequences}))}"
        )
    return WindowSet(
        protocol=protocol,
        buffer=np.concatenate(pieces),
        offsets=np.concatenate(offsets),
        keys=keys,
        starts=np.concatenate(starts),
        skipped=skipped,
        skeleton=archive.skeleton,
        excluded=excluded,
    )


def speed_step(protocol: Protocol, speed: float) -> int:
    """The source-frame step that plays ``protocol``'s windows ``speed`` times as fast: every
    ``frame_step * speed``-th source frame, which must be a whole number other than
    ``frame_step`` (0.8 and 1.2 at the ``dmmgan`` protocol's step of 5: steps 4 and 6)."""
    step = protocol.frame_step * speed
    if speed <= 0 or abs(step - round(step)) > 1e-6 or round(step) == protocol.frame_step:
        raise ValueError(f"a speed of {speed!r} would take every {step:g}-th source frame at "
                         f"protocol {protocol.name!r} (frame step {protocol.frame_step}): a speed "
                         "must make it a whole number other than the step itself")
    return int(round(step))


def training_windows(archive: MotionArchive, protocol: Protocol, config: SplitConfig = SplitConfig(),
                     speeds: tuple[float, ...] = ()) -> WindowSet:
    """The ``"train"`` windows of :func:`make_windows`, followed by the same sequences cut
    again at each of ``speeds`` (:func:`speed_step`; 1.2: the same 25 frames span 1.2 times as
    long, so the person moves 1.2 times as fast), each variant with all of its windows. People
    move at speeds of their own (on Human3.6M the subjects' mean pose change per frame differs
    by up to 44%), but on a held-out subject [0.8, 1.2] cost 0.014 m of FDE (docs/MODEL.md,
    session 32)."""
    sets = [make_windows(archive, protocol, "train", config)]
    sets += [make_windows(archive, replace(protocol, frame_step=speed_step(protocol, speed)),
                          "train", config) for speed in speeds]
    if len(sets) == 1:
        return sets[0]
    shifts = np.cumsum([0] + [len(item.buffer) for item in sets[:-1]])
    return replace(sets[0], buffer=np.concatenate([item.buffer for item in sets]),
                   offsets=np.concatenate([item.offsets + shift for item, shift in zip(sets, shifts)]),
                   keys=[key for item in sets for key in item.keys],
                   starts=np.concatenate([item.starts for item in sets]))
