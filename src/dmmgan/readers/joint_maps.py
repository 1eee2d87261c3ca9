"""Joint maps: a source's named joint positions -> the joints of a dmmgan skeleton (Human3.6M's 17).

A :class:`JointMap` says, for each target joint (a name of the skeleton, e.g. ``"LKnee"``),
which source joint's *position* it is. Names match without regard to case or to a namespace
prefix: ``mixamorig:LeftLeg``, ``Character1:LeftLeg`` and ``leftleg`` are all ``LeftLeg``.
Targets a map leaves out are derived by the rules below, when the skeleton has them; a target
with neither a source nor a rule is an error that names it.

Derived joints (the rules, in the order they run):

- ``Hip`` = the midpoint of ``LHip`` and ``RHip``. Human3.6M's pelvis joint lies exactly there,
  while a mocap root (``Hips``) usually sits some centimetres above the hip joints.
- ``Thorax`` = the midpoint of ``LShoulder`` and ``RShoulder`` (Human3.6M's thorax is the base
  of the neck, a few centimetres above that midpoint; the built-in maps take the source's
  ``Neck`` instead, which is that point).
- ``Spine`` = the point halfway, by length, along the chain ``Hip``, the source's spine joints
  (:attr:`JointMap.spine`, or the hierarchy's joints between the root and the thorax, which a
  BVH reader passes), ``Thorax``: the middle of the back, following its bend. With no spine
  joints, the midpoint of ``Hip`` and ``Thorax``.
- ``Nose`` = halfway from ``Thorax`` to ``Head`` (the top of the head), moved forward by a
  third of that distance, forward being ``(LShoulder - RShoulder) x (Head - Thorax)``: the
  face, in front of the neck. It turns with the shoulders, not with the head.

Built-in maps, picked by :func:`pick_joint_map` from the joint names (the first whose joints
are all there; a BVH joint's position is where its bone starts):

- ``mixamo``: ``mixamorig:`` names. ``LeftUpLeg`` is the hip joint, ``LeftLeg`` the knee,
  ``LeftFoot`` the ankle, ``LeftArm`` the shoulder (``LeftShoulder`` is the collar bone),
  ``LeftForeArm`` the elbow, ``LeftHand`` the wrist, ``Neck`` the thorax, ``HeadTop_End`` the
  top of the head.
- ``cmu``: the CMU mocap BVH conversions (``Hips``, ``LHipJoint``, ``LeftUpLeg``, ...,
  ``LowerBack``, ``Spine``, ``Spine1``, ``Neck``, ``Neck1``, ``Head``): as ``mixamo``, with
  ``Head``'s end site (``Head_End``) as the top of the head, and ``Neck1`` as the thorax:
  their ``Neck`` starts at the top of the chest, below the shoulder joints, while Human3.6M's
  thorax is some centimetres above them, as ``Neck1`` is. ``LHipJoint`` is the short bone
  from the root to the hip; its child ``LeftUpLeg`` is the hip joint.
- ``cmu-asf``: bone-named conversions of CMU's ASF/AMC files (``lfemur``, ``ltibia``,
  ``lfoot``, ``lhumerus``, ``lradius``, ``lwrist``, ``upperneck`` as the thorax, ``head``).
- ``biovision``: joint-named skeletons (``LeftHip``, ``LeftKnee``, ``LeftAnkle``,
  ``LeftShoulder``, ``LeftElbow``, ``LeftWrist``, ``Neck``, ``Head``; ``LeftCollar`` is the
  collar bone).

A user's map is a TOML file (:func:`load_joint_map`)::

    [joints]              # target = "source joint"; any target left out is derived or an error
    LHip = "thigh_l"
    LKnee = "calf_l"
    # ...
    spine = ["spine_01", "spine_02"]   # optional, top level: the spine joints, bottom up
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dmmgan.data import DataError
from dmmgan.skeleton import H36M_17, Skeleton

# How far the nose is in front of the neck-to-head-top line, as a fraction of that line's length.
_NOSE_FORWARD = 1 / 3


def normalise_name(name: str) -> str:
    """``"mixamorig:LeftLeg"`` -> ``"leftleg"``: without a namespace prefix, lower case."""
    return name.rsplit(":", 1)[-1].strip().lower()


@dataclass(frozen=True)
class JointMap:
    """``sources[target]``: the source joint names that may give ``target``, first found wins.
    ``spine``: the source's spine joints from the pelvis up (for the ``Spine`` rule)."""

    name: str
    sources: Mapping[str, tuple[str, ...]]
    spine: tuple[str, ...] = ()

    def check_targets(self, skeleton: Skeleton) -> None:
        unknown = sorted(set(self.sources) - set(skeleton.joint_names))
        if unknown:
            raise DataError(f"joint map {self.name!r} names target joint(s) {unknown}, which the "
                            f"skeleton {skeleton.name!r} does not have; valid: "
                            f"{', '.join(skeleton.joint_names)}")


def _limbs(hip: str, knee: str, ankle: str, shoulder: str, elbow: str, wrist: str,
           left: str = "Left", right: str = "Right") -> dict[str, tuple[str, ...]]:
    """The twelve limb joints of a naming scheme with ``left``/``right`` prefixes."""
    limbs = {"Hip": hip, "Knee": knee, "Foot": ankle, "Shoulder": shoulder, "Elbow": elbow,
             "Wrist": wrist}
    return {f"{side}{target}": (f"{prefix}{source}",) for side, prefix in (("L", left), ("R", right))
            for target, source in limbs.items()}


BUILTIN_MAPS: dict[str, JointMap] = {
    "mixamo": JointMap("mixamo", {**_limbs("UpLeg", "Leg", "Foot", "Arm", "ForeArm", "Hand"),
                                  "Thorax": ("Neck",), "Head": ("HeadTop_End",)}),
    "cmu": JointMap("cmu", {**_limbs("UpLeg", "Leg", "Foot", "Arm", "ForeArm", "Hand"),
                            "Thorax": ("Neck1", "Neck"), "Head": ("Head_End",)}),
    "cmu-asf": JointMap("cmu-asf", {**_limbs("femur", "tibia", "foot", "humerus", "radius", "wrist",
                                             left="l", right="r"),
                                    "Thorax": ("upperneck", "lowerneck"), "Head": ("head_End",)}),
    "biovision": JointMap("biovision", {**_limbs("Hip", "Knee", "Ankle", "Shoulder", "Elbow", "Wrist"),
                                        "Thorax": ("Neck",), "Head": ("Head_End",)}),
}


def load_joint_map(path: str | Path, *, skeleton: Skeleton = H36M_17) -> JointMap:
    """A user's joint map from a TOML file (see the module's docstring)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as error:
        raise DataError(f"joint map {str(path)!r} is not valid TOML: {error}") from error
    unknown = sorted(set(data) - {"joints", "spine"})
    if unknown or not isinstance(data.get("joints"), dict):
        raise DataError(f"joint map {str(path)!r} must have a [joints] table (target = \"source\") "
                        f"and may have a spine list; found {sorted(data)}")
    joints, spine = data["joints"], data.get("spine", [])
    bad = [target for target, source in joints.items() if not isinstance(source, str)]
    if bad or not (isinstance(spine, list) and all(isinstance(name, str) for name in spine)):
        raise DataError(f"joint map {str(path)!r}: each [joints] entry must be one source joint's "
                        f"name (a string), and spine a list of names; check {bad or ['spine']}")
    joint_map = JointMap(str(path), {target: (source,) for target, source in joints.items()},
                         spine=tuple(spine))
    joint_map.check_targets(skeleton)
    return joint_map


def resolve_name(names: Sequence[str], wanted: str) -> str | None:
    """The source name among ``names`` that ``wanted`` means (exact, else normalised), or None."""
    if wanted in names:
        return wanted
    matches = [name for name in names if normalise_name(name) == normalise_name(wanted)]
    if len(matches) > 1:
        raise DataError(f"joint {wanted!r} is ambiguous: the source has {matches}")
    return matches[0] if matches else None


def _missing_targets(joint_map: JointMap, names: Sequence[str], skeleton: Skeleton) -> list[str]:
    """Targets of ``skeleton`` that ``joint_map`` neither finds in ``names`` nor derives."""
    found = {target for target, candidates in joint_map.sources.items()
             if any(resolve_name(names, candidate) for candidate in candidates)}
    return [target for target in skeleton.joint_names if target not in found and target not in RULES]


def pick_joint_map(names: Sequence[str], *, skeleton: Skeleton = H36M_17) -> JointMap:
    """The first built-in map that finds every joint it needs among the source ``names``."""
    missing = {}
    for joint_map in BUILTIN_MAPS.values():
        missing[joint_map.name] = _missing_targets(joint_map, names, skeleton)
        if not missing[joint_map.name]:
            return joint_map
    tried = "; ".join(f"{name} lacks {', '.join(targets)}" for name, targets in missing.items())
    raise DataError(f"no built-in joint map fits the joints {', '.join(names[:12])}"
                    f"{', ...' if len(names) > 12 else ''} ({tried}); write a TOML joint map "
                    "([joints] Hip = \"...\") and pass it as joint_map= or --joint-map")


# --- rules for the joints a source lacks: arrays (T, 3) in, (T, 3) out --------------------------


def midpoint(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """``(T, 3), (T, 3) -> (T, 3)``: the point halfway between."""
    return (first + second) / 2


def point_along_chain(chain: Sequence[np.ndarray], fraction: float) -> np.ndarray:
    """The point ``fraction`` of the way, by length, along the polyline ``chain`` (K points of
    ``(T, 3)``), frame by frame -> ``(T, 3)``."""
    points = np.stack(chain, axis=1)  # (T, K, 3)
    segments = np.linalg.norm(np.diff(points, axis=1), axis=-1)  # (T, K-1)
    cumulative = np.concatenate([np.zeros((len(points), 1)), np.cumsum(segments, axis=1)], axis=1)
    target = fraction * cumulative[:, -1:]  # (T, 1)
    index = np.clip((cumulative[:, 1:] < target).sum(axis=1), 0, points.shape[1] - 2)  # (T,)
    frames = np.arange(len(points))
    start, length = cumulative[frames, index], segments[frames, index]
    weight = np.divide(target[:, 0] - start, length, out=np.zeros_like(length), where=length > 0)
    return points[frames, index] + weight[:, None] * (points[frames, index + 1] - points[frames, index])


def nose_from_head(thorax: np.ndarray, head: np.ndarray, left_shoulder: np.ndarray,
                   right_shoulder: np.ndarray) -> np.ndarray:
    """``(T, 3)`` each -> ``(T, 3)``: halfway from the thorax to the head top, a third of that
    distance forward, forward = (left shoulder - right shoulder) x (head - thorax)."""
    up = head - thorax
    forward = np.cross(left_shoulder - right_shoulder, up)
    norm = np.linalg.norm(forward, axis=-1, keepdims=True)
    forward = np.divide(forward, norm, out=np.zeros_like(forward), where=norm > 0)
    return thorax + up / 2 + _NOSE_FORWARD * np.linalg.norm(up, axis=-1, keepdims=True) * forward


def _spine(joints: dict[str, np.ndarray], spine: list[np.ndarray]) -> np.ndarray:
    return point_along_chain([joints["Hip"], *spine, joints["Thorax"]], 0.5)


# target -> (what the rule says, the targets it needs, the function of those (and the spine)).
RULES: dict[str, tuple[str, tuple[str, ...], Callable[..., np.ndarray]]] = {
    "Hip": ("midpoint of LHip and RHip", ("LHip", "RHip"),
            lambda joints, spine: midpoint(joints["LHip"], joints["RHip"])),
    "Thorax": ("midpoint of LShoulder and RShoulder", ("LShoulder", "RShoulder"),
               lambda joints, spine: midpoint(joints["LShoulder"], joints["RShoulder"])),
    "Spine": ("halfway along the spine from Hip to Thorax", ("Hip", "Thorax"), _spine),
    "Nose": ("in front of the middle of Thorax-Head", ("Thorax", "Head", "LShoulder", "RShoulder"),
             lambda joints, spine: nose_from_head(joints["Thorax"], joints["Head"],
                                                  joints["LShoulder"], joints["RShoulder"])),
}


@dataclass(frozen=True)
class MappedJoints:
    """``joints (T, J, 3)`` in the skeleton's order; ``sources[target]`` the source joint of
    each mapped target, ``derived[target]`` the rule of each derived one."""

    joints: np.ndarray
    sources: dict[str, str] = field(default_factory=dict)
    derived: dict[str, str] = field(default_factory=dict)

    def describe(self, map_name: str) -> list[str]:
        """Summary lines: what was mapped (by the map ``map_name``), and what was derived."""
        mapped = ", ".join(f"{target}={source}" for target, source in self.sources.items())
        lines = [f"joint map {map_name}: {mapped}"]
        if self.derived:
            lines.append("derived: " + "; ".join(f"{target} ({rule})" for target, rule in self.derived.items()))
        return lines


def map_joints(positions: Mapping[str, np.ndarray], joint_map: JointMap, *,
               skeleton: Skeleton = H36M_17, spine: Sequence[str] = ()) -> MappedJoints:
    """Source joint positions ``{name: (T, 3)}`` -> the ``skeleton``'s joints ``(T, J, 3)``.

    ``spine`` names the source's spine joints (bottom up) when ``joint_map.spine`` is empty.
    Raises :class:`~dmmgan.data.DataError` naming a target that is neither found nor derived.
    """
    joint_map.check_targets(skeleton)
    names = list(positions)
    joints, sources, derived = {}, {}, {}
    for target in skeleton.joint_names:
        candidates = joint_map.sources.get(target, ())
        found = next((name for name in (resolve_name(names, c) for c in candidates) if name), None)
        if found is not None:
            joints[target], sources[target] = np.asarray(positions[found], dtype=np.float64), found
        elif candidates and target not in RULES:
            raise DataError(f"joint map {joint_map.name!r} takes {skeleton.name} joint {target!r} "
                            f"from {' or '.join(map(repr, candidates))}, which the source does not "
                            f"have; its joints: {', '.join(names)}")
    spine_names = joint_map.spine or tuple(spine)
    spine_points = []
    for name in spine_names:
        resolved = resolve_name(names, name)
        if resolved is None:
            raise DataError(f"joint map {joint_map.name!r} lists spine joint {name!r}, which the "
                            f"source does not have; its joints: {', '.join(names)}")
        spine_points.append(np.asarray(positions[resolved], dtype=np.float64))
    for target, (rule, needs, function) in RULES.items():
        if target in skeleton.joint_names and target not in joints:
            lacking = [need for need in needs if need not in joints]
            if lacking:
                raise DataError(f"joint map {joint_map.name!r} gives no source for {skeleton.name} "
                                f"joint {target!r}, and its rule ({rule}) needs "
                                f"{', '.join(lacking)}, which the map does not give either")
            joints[target], derived[target] = function(joints, spine_points), rule
    lacking = [target for target in skeleton.joint_names if target not in joints]
    if lacking:
        raise DataError(f"joint map {joint_map.name!r} gives no source for {skeleton.name} "
                        f"joint(s) {', '.join(lacking)}, and no rule derives them")
    stacked = np.stack([joints[target] for target in skeleton.joint_names], axis=1)
    return MappedJoints(stacked, sources, derived)
