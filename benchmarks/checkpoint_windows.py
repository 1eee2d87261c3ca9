"""The windows that the benchmark scripts evaluate a checkpoint on (``validate_realism.py``,
``heading.py``, ``sample_groups.py``): its protocol, and its own split of the archive."""

from __future__ import annotations

import argparse
from dataclasses import replace
from typing import Any, Iterator

import numpy as np

from dmmgan.checkpoint import load_checkpoint
from dmmgan.config import RunConfig
from dmmgan.data import MotionArchive
from dmmgan.evaluate import realism_reference
from dmmgan.predict import Predictor
from dmmgan.protocols import Protocol
from dmmgan.windows import WindowSet, make_windows


def checkpoint_parser(doc: str) -> argparse.ArgumentParser:
    """The arguments these scripts share: ``--data``, ``--split`` ("val", the default, or
    "test") and one or more checkpoints; ``doc``'s first line describes the script."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--split", choices=("val", "test"), default="val")
    parser.add_argument("checkpoints", nargs="+")
    return parser


def checkpoint_windows(archive: MotionArchive, path: str, split: str,
                       val_fraction: float | None = None
                       ) -> tuple[dict[str, Any], RunConfig, WindowSet]:
    """The checkpoint's content, its config, and the windows of ``split`` ("val" or "test")
    under its protocol and its ``[split]`` table (a held-out validation subject included).
    With ``val_fraction``, the config's split is cut at that fraction instead, for a run that
    held nothing out and trained on those tails: its realism there, against the training
    poses of that cut (which leaves the tails out of the reference), still measures its
    bodies; its accuracy there is on frames it trained on."""
    content = load_checkpoint(path)
    config = RunConfig.from_resolved(content["config"])
    if val_fraction is not None:
        config = replace(config, split=replace(config.split, val_fraction=val_fraction))
    protocol = Protocol.from_dict(content["protocol"])
    return content, config, make_windows(archive, protocol, split, config.split)


def training_reference(archive: MotionArchive, config: RunConfig, windows: WindowSet) -> np.ndarray:
    """The realism reference of the pose metrics: canonical poses of the run's training split."""
    return realism_reference(make_windows(archive, windows.protocol, "train", config.split))


def loaded_checkpoints(archive: MotionArchive, paths: list[str], split: str, *, realism: bool = True,
                       hip_mirror: bool | None = None
                       ) -> Iterator[tuple[str, WindowSet, np.ndarray | None, Predictor]]:
    """For each checkpoint of ``paths``: the path, the windows of ``split``
    (:func:`checkpoint_windows`), the realism reference of its training split
    (:func:`training_reference`; None unless ``realism``) and its ``Predictor`` (with
    ``hip_mirror`` where given: ``Predictor.from_checkpoint``)."""
    for path in paths:
        _, config, windows = checkpoint_windows(archive, path, split)
        reference = training_reference(archive, config, windows) if realism else None
        yield path, windows, reference, Predictor.from_checkpoint(path, hip_mirror=hip_mirror)
