"""Skeletons: joint names, parents and left/right pairs.

Domain conventions used everywhere in dmmgan (written down once, here):

- Positions are in **metres**, the **z axis points up**, arrays are batch-first.
- A motion is an array ``(T, J, 3)`` of global joint positions; joint ``root`` (the hip or
  pelvis, index 0 of every skeleton here) carries the global trajectory.
- **Pose** means the non-root joints minus the root, frame by frame: ``(T, J - 1, 3)``.
- **Trajectory** (or *hip*) means the root position minus the root position at the last
  observed frame: ``(T, 3)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from dmmgan import metrics


@dataclass(frozen=True)
class Skeleton:
    """A kinematic tree.

    ``parents[j]`` is the parent of joint ``j`` (``-1`` for the root). ``symmetry`` lists the
    left/right joint pairs. The root must be joint 0, so that the hip-relative pose is simply
    ``joints[..., 1:, :] - joints[..., :1, :]``.

    >>> H36M_17.num_joints, H36M_17.bones[:2]
    (17, ((1, 0), (2, 1)))
    """

    name: str
    joint_names: tuple[str, ...]
    parents: tuple[int, ...]
    symmetry: tuple[tuple[int, int], ...] = ()

    def __post_init__(self) -> None:
        if len(self.joint_names) != len(self.parents):
            raise ValueError(
                f"skeleton {self.name!r}: {len(self.joint_names)} joint names but "
                f"{len(self.parents)} parents"
            )
        if not self.parents or self.parents[0] != -1 or -1 in self.parents[1:]:
            raise ValueError(f"skeleton {self.name!r}: joint 0 must be the only root (parent -1)")
        for child, parent in enumerate(self.parents[1:], start=1):
            if not 0 <= parent < child:
                raise ValueError(
                    f"skeleton {self.name!r}: joint {child} has parent {parent}; parents must "
                    "come before their children"
                )
        for left, right in self.symmetry:
            if not (0 <= left < self.num_joints and 0 <= right < self.num_joints):
                raise ValueError(f"skeleton {self.name!r}: symmetry pair {(left, right)} out of range")

    @property
    def num_joints(self) -> int:
        return len(self.parents)

    @property
    def bones(self) -> tuple[tuple[int, int], ...]:
        """``(child, parent)`` pairs, one per non-root joint."""
        return tuple((child, parent) for child, parent in enumerate(self.parents) if parent >= 0)

    @property
    def mirror_order(self) -> tuple[int, ...]:
        """The joint order of the mirror image: joint ``j`` of a body mirrored left to right is
        joint ``mirror_order[j]`` of the original, each symmetry pair swapped (the others stay).

        >>> H36M_17.mirror_order[:7]
        (0, 4, 5, 6, 1, 2, 3)
        """
        order = list(range(self.num_joints))
        for left, right in self.symmetry:
            order[left], order[right] = right, left
        return tuple(order)

    def bone_lengths(self, joints: np.ndarray) -> np.ndarray:
        """Bone lengths ``(..., J - 1)`` of global or hip-relative joints ``(..., J, 3)``."""
        return metrics.bone_lengths(np.asarray(joints), self.bones)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "joint_names": list(self.joint_names),
            "parents": list(self.parents),
            "symmetry": [list(pair) for pair in self.symmetry],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Skeleton":
        return cls(
            name=str(data["name"]),
            joint_names=tuple(data["joint_names"]),
            parents=tuple(int(p) for p in data["parents"]),
            symmetry=tuple((int(a), int(b)) for a, b in data.get("symmetry", ())),
        )


H36M_17 = Skeleton(
    name="h36m-17",
    joint_names=(
        "Hip", "RHip", "RKnee", "RFoot", "LHip", "LKnee", "LFoot", "Spine", "Thorax",
        "Nose", "Head", "LShoulder", "LElbow", "LWrist", "RShoulder", "RElbow", "RWrist",
    ),
    parents=(-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 9, 8, 11, 12, 8, 14, 15),
    symmetry=((1, 4), (2, 5), (3, 6), (11, 14), (12, 15), (13, 16)),
)

# The 17 of VideoPose3D's 32 Human3.6M joints that give H36M_17's order.
H36M_32_TO_17 = (0, 1, 2, 3, 6, 7, 8, 12, 13, 14, 15, 17, 18, 19, 25, 26, 27)

# HumanEva-I's 15 joints in the order of VideoPose3D's ``data_3d_humaneva15.npz``. Unlike
# H36M_17, the thorax (joint 1) is the parent of both arms and of the head (joint 14): there
# is no spine joint between the pelvis and the thorax.
HUMANEVA_15 = Skeleton(
    name="humaneva-15",
    joint_names=(
        "Pelvis", "Thorax", "LShoulder", "LElbow", "LWrist", "RShoulder", "RElbow", "RWrist",
        "LHip", "LKnee", "LAnkle", "RHip", "RKnee", "RAnkle", "Head",
    ),
    parents=(-1, 0, 1, 2, 3, 1, 5, 6, 0, 8, 9, 0, 11, 12, 1),
    symmetry=((2, 5), (3, 6), (4, 7), (8, 11), (9, 12), (10, 13)),
)

# The H36M_17 joints that give HUMANEVA_15's (H36M_17's "Foot" is the ankle): motion of the
# synthetic generator for HumanEva-I models, in tests and benchmarks.
H36M_17_TO_HUMANEVA_15 = (0, 8, 11, 12, 13, 14, 15, 16, 4, 5, 6, 1, 2, 3, 10)

SKELETONS = {skeleton.name: skeleton for skeleton in (H36M_17, HUMANEVA_15)}


def hip_joints(skeleton: Skeleton) -> tuple[int, int]:
    """The ``(left, right)`` hip joints: the first symmetry pair of children of the root,
    ordered by their names' ``L``/``R`` prefix when they have one."""
    for first, second in skeleton.symmetry:
        if skeleton.parents[first] == skeleton.parents[second] == 0:
            names = skeleton.joint_names[first][:1], skeleton.joint_names[second][:1]
            return (second, first) if names == ("R", "L") else (first, second)
    raise ValueError(f"skeleton {skeleton.name!r} has no left/right pair of joints attached to "
                     "the root (the hips), which the pose realism metrics and the facing frame need")
