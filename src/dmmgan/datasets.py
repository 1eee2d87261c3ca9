"""The benchmark datasets and their defaults: which subjects train and test, which takes are
left out, and which protocol a run uses when none is named.

An archive's dataset is told by its skeleton: :data:`~dmmgan.skeleton.HUMANEVA_15` is
HumanEva-I; every other skeleton (Human3.6M's, the synthetic data's, a user's own) gets the
Human3.6M defaults, so a user's archive with other subjects names them in ``[split]``.

>>> from dmmgan.skeleton import HUMANEVA_15
>>> dataset_for(HUMANEVA_15).test_subjects
('Validate-S1', 'Validate-S2', 'Validate-S3')
"""

from __future__ import annotations

from dataclasses import dataclass

from dmmgan.skeleton import H36M_17, HUMANEVA_15, Skeleton


@dataclass(frozen=True)
class Dataset:
    """A benchmark's defaults for the archives of its skeleton."""

    name: str
    train_subjects: tuple[str, ...]
    test_subjects: tuple[str, ...]
    # The protocol of `dmmgan train` and `dmmgan evaluate` without --protocol.
    protocol: str
    # Sequence keys that no split uses (known-bad takes).
    excluded: tuple[str, ...] = ()


HUMAN36M = Dataset(name="Human3.6M", train_subjects=("S1", "S5", "S6", "S7", "S8"),
                   test_subjects=("S9", "S11"), protocol="dmmgan")

# VideoPose3D's subjects "Train/S1" ... "Validate/S3" are named "Train-S1" ... here, because
# "/" separates the subject from the action in a key (dmmgan.data.parse_key). As in DLow, the
# three takes whose head position is wrong are left out of training and testing.
HUMANEVA_I = Dataset(
    name="HumanEva-I",
    train_subjects=("Train-S1", "Train-S2", "Train-S3"),
    test_subjects=("Validate-S1", "Validate-S2", "Validate-S3"),
    protocol="humaneva",
    excluded=("Train-S3/Walking 1 chunk0", "Train-S3/Walking 1 chunk2",
              "Validate-S3/Walking 1 chunk4"),
)

DATASETS = {H36M_17.name: HUMAN36M, HUMANEVA_15.name: HUMANEVA_I}


def dataset_for(skeleton: Skeleton) -> Dataset:
    """The dataset whose defaults apply to archives of ``skeleton`` (Human3.6M's for a
    skeleton of no known dataset)."""
    return DATASETS.get(skeleton.name, HUMAN36M)
