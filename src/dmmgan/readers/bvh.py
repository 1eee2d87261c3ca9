"""BVH motion capture -> the flat archive: ``{"Subject/Action trial": (T, J, 3)}`` metres, z up.

A small reader of our own: of the maintained BVH libraries on PyPI, ``pybvh`` (0.9) refuses
position channels on joints other than the root, and ``bvhio`` (1.5) pins exact versions of
its two dependencies (``pyglm==2.8.2``, ``spatial-transform==1.3.3``) and poses the skeleton
frame by frame in Python; forward kinematics over all frames at once is a few lines of numpy.

What is read, and how:

- **Hierarchy**: ``ROOT``/``JOINT`` blocks with an ``OFFSET`` and ``CHANNELS`` in any order
  (``Xposition`` ... ``Zrotation``, position channels on any joint), and ``End Site`` blocks,
  which become joints named ``<parent>_End`` (``Head_End``: the top of the head).
- **Forward kinematics**: a joint's local transform is a translation, then its rotation
  channels composed in the order they are listed (``Zrotation Xrotation Yrotation`` is
  ``Rz @ Rx @ Ry``, degrees). The translation is the ``OFFSET``, with each axis that has a
  position channel replaced by that channel's value (a root's ``Xposition`` is where it is).
- **Rate**: ``1 / Frame Time``, or the whole rate within 0.01% of it (``0.008333`` is 120 Hz).
- **Up axis**: found from the body (the top of the head above the feet), or given (``up=``);
  the motion is then turned so that it is z, by a proper rotation (no mirroring): y up is
  ``(x, y, z) -> (x, -z, y)``.
- **Units**: ``scale`` metres per unit, or ``units`` one of :data:`UNITS` (``cmu`` is the CMU
  conversions' 1/0.45 inch); without either, the unit is guessed from the body's height, with
  a :class:`UnitGuessWarning`.
- **Joints**: the 17 Human3.6M joints through a joint map (:mod:`dmmgan.readers.joint_maps`):
  picked from the joint names, or given (a built-in map's name, a TOML file, a ``JointMap``).
- **Key**: ``"<subject>/<file stem>"``, the subject being the stem unless given, so
  ``walk 2.bvh`` is ``"walk 2/walk 2"`` (subject ``walk 2``, action ``walk``, trial 2) and
  ``subject="S9"`` makes it ``"S9/walk 2"``, a test subject of the Human3.6M splits.
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dmmgan.data import DataError, MotionArchive
from dmmgan.readers.joint_maps import (BUILTIN_MAPS, JointMap, load_joint_map, map_joints,
                                       pick_joint_map, resolve_name)
from dmmgan.resample import resample_sequence
from dmmgan.skeleton import H36M_17, Skeleton

# Metres per unit of the length units BVH files come in.
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu": 0.0254 / 0.45}
UP_AXES = ("x", "y", "z", "-x", "-y", "-z")
# Proper rotations (det +1) that turn each up axis to +z: (x, y, z) -> rows @ (x, y, z).
_TO_Z_UP = {
    "z": ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
    "-z": ((1, 0, 0), (0, -1, 0), (0, 0, -1)),
    "y": ((1, 0, 0), (0, 0, -1), (0, 1, 0)),
    "-y": ((1, 0, 0), (0, 0, 1), (0, -1, 0)),
    "x": ((0, 0, -1), (0, 1, 0), (1, 0, 0)),
    "-x": ((0, 0, 1), (0, 1, 0), (-1, 0, 0)),
}
# Ankle to knee to hip, pelvis to thorax to the top of the head: about 0.94 of a person's height
# (the ankle is some 8 cm above the floor). A guessed unit must make the person this tall (m).
_CHAIN_OF_HEIGHT = 0.94
_TYPICAL_HEIGHT, _PLAUSIBLE_HEIGHTS = 1.7, (1.2, 2.2)
_AXES = {"x": 0, "y": 1, "z": 2}


class UnitGuessWarning(UserWarning):
    """A BVH file's length unit was guessed from the body's height."""


class ReferenceFrameWarning(UserWarning):
    """A BVH file's first frame was a reference pose (a jump to the motion), and was dropped."""


# A first frame whose pose (from the root) is over this many metres from the second's, and over
# _REFERENCE_RATIO times the motion's largest later steps, is a reference pose, not motion: the
# CMU conversions start with one (legs straight, arms out), 0.6 m from the walk that follows.
_REFERENCE_JUMP = 0.1
_REFERENCE_RATIO = 5.0


@dataclass(frozen=True)
class BvhFile:
    """A parsed BVH file. Joints (end sites included) come parents first: ``parents[j]`` is
    ``-1`` for the root. ``channels[j]`` names joint ``j``'s channels, whose values are
    ``motion[:, first_channel[j] + k]``; ``motion`` is ``(T, C)``."""

    path: str
    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray  # (J, 3), file units
    channels: tuple[tuple[str, ...], ...]
    first_channel: tuple[int, ...]
    frame_time: float
    motion: np.ndarray  # (T, C)

    @property
    def fps(self) -> float:
        """``1 / frame_time``, or the whole rate within 0.01% of it (``0.008333`` is 120 Hz)."""
        rate = round(1 / self.frame_time)
        return float(rate) if rate > 0 and abs(rate * self.frame_time - 1) < 1e-4 else 1 / self.frame_time

    def ancestors(self, name: str) -> list[str]:
        """The joints above ``name`` in the hierarchy, the root first."""
        index, above = self.names.index(name), []
        while self.parents[index] >= 0:
            index = self.parents[index]
            above.append(self.names[index])
        return above[::-1]


def parse_bvh(path: str | Path) -> BvhFile:
    """Read a BVH file's hierarchy and motion, or raise :class:`~dmmgan.data.DataError` saying
    what is wrong and on which line."""
    path = Path(path)
    lines = path.read_text(errors="replace").splitlines()
    names, parents, offsets, channels, first_channel = [], [], [], [], []
    stack: list[int] = []
    pending: int | None = None  # the joint whose '{' comes next
    channel_count, number = 0, 0

    def fail(message: str) -> DataError:
        return DataError(f"{str(path)!r} line {number}: {message}")

    for number, line in enumerate(lines, start=1):
        words = line.split()
        if not words:
            continue
        keyword = words[0].upper()
        if keyword == "HIERARCHY":
            continue
        if keyword in ("ROOT", "JOINT") or (keyword == "END" and len(words) > 1 and words[1].upper() == "SITE"):
            if keyword == "ROOT" and names:
                raise fail("a second ROOT; dmmgan reads one skeleton per file")
            if keyword != "ROOT" and not stack:
                raise fail(f"{words[0]} outside a joint's braces")
            if keyword == "END":
                name = f"{names[stack[-1]]}_End"
                name = name if name not in names else f"{name}_Site"
            else:
                name = " ".join(word for word in words[1:] if word != "{")
                if not name:
                    raise fail(f"{words[0]} without a name")
                if name in names:
                    raise fail(f"joint {name!r} is named twice")
            names.append(name)
            parents.append(stack[-1] if stack else -1)
            offsets.append(None)
            channels.append(())
            first_channel.append(channel_count)
            pending = len(names) - 1
            if words[-1] == "{":
                stack.append(pending)
                pending = None
        elif keyword == "{":
            if pending is None:
                raise fail("'{' without a ROOT, JOINT or End Site before it")
            stack.append(pending)
            pending = None
        elif keyword == "}":
            if not stack:
                raise fail("'}' without a matching '{'")
            if offsets[stack[-1]] is None:
                raise fail(f"joint {names[stack[-1]]!r} has no OFFSET")
            stack.pop()
        elif keyword == "OFFSET":
            if not stack:
                raise fail("OFFSET outside a joint")
            try:
                offsets[stack[-1]] = [float(value) for value in words[1:4]]
            except ValueError:
                raise fail(f"OFFSET needs three numbers, got {' '.join(words[1:])!r}") from None
            if len(words) != 4:
                raise fail(f"OFFSET needs three numbers, got {' '.join(words[1:])!r}")
        elif keyword == "CHANNELS":
            if not stack:
                raise fail("CHANNELS outside a joint")
            listed = tuple(words[2:])
            if not words[1:2] or not words[1].isdigit() or int(words[1]) != len(listed):
                raise fail(f"CHANNELS says {words[1:2]} but lists {len(listed)} channels")
            for channel in listed:
                if not re.fullmatch(r"[XYZ](position|rotation)", channel, flags=re.IGNORECASE):
                    raise fail(f"unknown channel {channel!r}; expected Xposition ... Zrotation")
            channels[stack[-1]] = tuple(channel[0].lower() + channel[1:].lower() for channel in listed)
            first_channel[stack[-1]] = channel_count
            channel_count += len(listed)
        elif keyword == "MOTION":
            break
        else:
            raise fail(f"unexpected {words[0]!r} in the HIERARCHY section")
    else:
        raise DataError(f"{str(path)!r} has no MOTION section; is it a BVH file?")
    if not names:
        raise DataError(f"{str(path)!r} has no ROOT joint before MOTION; is it a BVH file?")
    if stack or pending is not None:
        raise fail("the hierarchy's braces are not closed before MOTION")
    header = {}
    for key in ("Frames", "Frame Time"):
        number += 1
        while number <= len(lines) and not lines[number - 1].strip():
            number += 1
        if number > len(lines) or not lines[number - 1].strip().startswith(key + ":"):
            raise fail(f"expected '{key}:' after MOTION")
        header[key] = lines[number - 1].split(":", 1)[1].strip()
    try:
        frames, frame_time = int(header["Frames"]), float(header["Frame Time"])
    except ValueError:
        raise fail(f"bad Frames ({header['Frames']!r}) or Frame Time ({header['Frame Time']!r})") from None
    if frames < 1 or not (math.isfinite(frame_time) and frame_time > 0):
        raise fail(f"Frames must be >= 1 and Frame Time a positive number of seconds; got "
                   f"{frames} and {frame_time}")
    try:
        values = np.array(" ".join(lines[number:]).split(), dtype=np.float64)
    except ValueError as error:
        raise DataError(f"{str(path)!r}: the motion data holds something other than numbers "
                        f"({error})") from None
    if values.size != frames * channel_count:
        raise DataError(f"{str(path)!r}: Frames says {frames} frames of {channel_count} channels "
                        f"({frames * channel_count} numbers), but the motion data has {values.size}")
    return BvhFile(path=str(path), names=tuple(names), parents=tuple(parents),
                   offsets=np.array(offsets, dtype=np.float64), channels=tuple(channels),
                   first_channel=tuple(first_channel), frame_time=frame_time,
                   motion=values.reshape(frames, channel_count))


def _axis_rotations(axis: str, degrees: np.ndarray) -> np.ndarray:
    """Rotations ``(T, 3, 3)`` about ``axis`` ("x", "y" or "z") by ``degrees (T,)``."""
    radians = np.radians(degrees)
    cos, sin = np.cos(radians), np.sin(radians)
    matrices = np.zeros((len(degrees), 3, 3))
    first, second = [(1, 2), (2, 0), (0, 1)][_AXES[axis]]  # the plane the rotation turns
    matrices[:, _AXES[axis], _AXES[axis]] = 1.0
    matrices[:, first, first], matrices[:, first, second] = cos, -sin
    matrices[:, second, first], matrices[:, second, second] = sin, cos
    return matrices


def forward_kinematics(bvh: BvhFile) -> np.ndarray:
    """Global positions ``(T, J, 3)`` of every joint and end site, in the file's units and axes."""
    frames = len(bvh.motion)
    positions = np.zeros((frames, len(bvh.names), 3))
    rotations = np.zeros((frames, len(bvh.names), 3, 3))
    for joint, parent in enumerate(bvh.parents):
        translation = np.repeat(bvh.offsets[joint][None], frames, axis=0)  # (T, 3)
        rotation = np.broadcast_to(np.eye(3), (frames, 3, 3))
        for k, channel in enumerate(bvh.channels[joint]):
            values = bvh.motion[:, bvh.first_channel[joint] + k]
            if channel.endswith("position"):
                translation[:, _AXES[channel[0]]] = values
            else:
                rotation = rotation @ _axis_rotations(channel[0], values)
        if parent < 0:
            positions[:, joint], rotations[:, joint] = translation, rotation
        else:
            positions[:, joint] = positions[:, parent] + np.einsum(
                "tij,tj->ti", rotations[:, parent], translation)
            rotations[:, joint] = rotations[:, parent] @ rotation
    return positions


def up_rotation(up: str) -> np.ndarray:
    """The proper rotation ``(3, 3)`` (det +1) that turns the ``up`` axis to +z."""
    if up not in _TO_Z_UP:
        raise ValueError(f"unknown up axis {up!r}; valid: {', '.join(UP_AXES)}")
    return np.array(_TO_Z_UP[up], dtype=np.float64)


def _require(skeleton: Skeleton, names: Sequence[str], what: str, option: str) -> None:
    lacking = [name for name in names if name not in skeleton.joint_names]
    if lacking:
        raise DataError(f"skeleton {skeleton.name!r} has no joint(s) {', '.join(lacking)}, which "
                        f"finding {what} needs; give {option}")


def detect_up(joints: np.ndarray, skeleton: Skeleton) -> str:
    """The signed axis (``"y"``, ``"-z"``, ...) along which the top of the head is furthest
    above the feet, over the frames of ``joints (T, J, 3)``."""
    _require(skeleton, ("LFoot", "RFoot", "Head"), "the up axis", "up=")
    names = skeleton.joint_names
    feet = (joints[:, names.index("LFoot")] + joints[:, names.index("RFoot")]) / 2
    body = np.median(joints[:, names.index("Head")] - feet, axis=0)  # (3,)
    axis = int(np.argmax(np.abs(body)))
    return ("-" if body[axis] < 0 else "") + "xyz"[axis]


def body_chain_length(joints: np.ndarray, skeleton: Skeleton) -> float:
    """Median over frames of ankle-knee-hip + pelvis-thorax-head top (left leg), in the
    joints' units: about :data:`_CHAIN_OF_HEIGHT` of the person's height."""
    _require(skeleton, ("LFoot", "LKnee", "LHip", "Hip", "Thorax", "Head"), "the length unit",
             "units= or scale=")
    index = skeleton.joint_names.index
    chain = [index(name) for name in ("LFoot", "LKnee", "LHip", "Hip", "Thorax", "Head")]
    lengths = np.linalg.norm(np.diff(joints[:, chain], axis=1), axis=-1)  # (T, 5)
    lengths[:, 2] = 0.0  # LHip -> Hip goes sideways, not up
    return float(np.median(lengths.sum(axis=1)))


def guess_scale(chain_length: float, source: str) -> tuple[str, float]:
    """``(unit, metres per unit)``: of :data:`UNITS`, the one that makes a body whose
    :func:`body_chain_length` is ``chain_length`` closest to 1.7 m tall (by ratio)."""
    heights = {unit: chain_length * scale / _CHAIN_OF_HEIGHT for unit, scale in UNITS.items()}
    unit = min(heights, key=lambda name: abs(math.log(heights[name] / _TYPICAL_HEIGHT)))
    low, high = _PLAUSIBLE_HEIGHTS
    if not low <= heights[unit] <= high:
        raise DataError(f"{source}: cannot guess the length unit: the body is "
                        f"{chain_length:g} units from ankle to head top, which makes no person "
                        f"{low:g}-{high:g} m tall in any of {', '.join(UNITS)}; give units= or "
                        "scale= (metres per unit; --units or --scale)")
    return unit, UNITS[unit]


def _joint_map(joint_map: str | Path | JointMap | None, names: Sequence[str],
               skeleton: Skeleton) -> tuple[JointMap, str]:
    if isinstance(joint_map, JointMap):
        return joint_map, "given"
    if joint_map is None:
        return pick_joint_map(names, skeleton=skeleton), "picked from the joint names"
    if str(joint_map) in BUILTIN_MAPS:
        return BUILTIN_MAPS[str(joint_map)], "given"
    if not Path(joint_map).is_file():
        raise DataError(f"joint map {str(joint_map)!r} is neither a built-in map "
                        f"({', '.join(BUILTIN_MAPS)}) nor a TOML file")
    return load_joint_map(joint_map, skeleton=skeleton), "from the file"


@dataclass(frozen=True)
class BvhMotion:
    """One BVH file read: ``joints (T, J, 3)`` metres, z up, at ``fps``; ``notes``: how."""

    key: str
    joints: np.ndarray
    fps: float
    notes: tuple[str, ...]


def read_bvh(path: str | Path, *, skeleton: Skeleton = H36M_17,
             joint_map: str | Path | JointMap | None = None, units: str | None = None,
             scale: float | None = None, up: str | None = None, subject: str | None = None) -> BvhMotion:
    """One BVH file -> its sequence of the ``skeleton``'s joints in metres, z up.

    ``joint_map``: a built-in map's name, a TOML file or a :class:`JointMap` (default: picked
    from the joint names); ``units`` or ``scale`` (metres per unit; default: guessed from the
    body's height, with a :class:`UnitGuessWarning`); ``up``: the file's up axis, one of
    :data:`UP_AXES` (default: found from the body); ``subject``: the key's subject (default:
    the file's stem).
    """
    if units is not None and scale is not None:
        raise ValueError("give units= or scale=, not both")
    if units is not None and units not in UNITS:
        raise ValueError(f"unknown units {units!r}; valid: {', '.join(UNITS)}")
    if scale is not None and not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be a positive number of metres per unit, got {scale!r}")
    if up is not None and up not in UP_AXES:
        raise ValueError(f"unknown up axis {up!r}; valid: {', '.join(UP_AXES)}")
    bvh = parse_bvh(path)
    source = repr(bvh.path)
    positions = forward_kinematics(bvh)
    chosen, how = _joint_map(joint_map, bvh.names, skeleton)
    thorax = next(filter(None, (resolve_name(bvh.names, name)
                                for name in chosen.sources.get("Thorax", ()))), None)
    spine = bvh.ancestors(thorax) if thorax else []  # the root and the back, for the Spine rule
    mapped = map_joints({name: positions[:, j] for j, name in enumerate(bvh.names)}, chosen,
                        skeleton=skeleton, spine=spine)
    joints = mapped.joints
    detected = up is None
    up = detect_up(joints, skeleton) if detected else up
    joints = joints @ up_rotation(up).T
    if scale is not None:
        unit_note = f"units: {scale:g} m per unit (given)"
    elif units is not None:
        scale = UNITS[units]
        unit_note = f"units: {units} ({scale:.6g} m per unit, given)"
    else:
        chain = body_chain_length(joints, skeleton)
        units, scale = guess_scale(chain, source)
        height = chain * scale / _CHAIN_OF_HEIGHT
        unit_note = (f"units: {units} ({scale:.6g} m per unit), guessed from the body's height "
                     f"({height:.2f} m)")
        warnings.warn(f"{source}: the length unit was guessed as {units} ({scale:.6g} m per unit), "
                      f"which makes the person {height:.2f} m tall; give units= or scale= "
                      "(--units, --scale) to say so", UnitGuessWarning, stacklevel=2)
    joints = joints * scale
    stem = Path(path).stem
    turned = "" if up == "z" else ", turned to z up"
    notes = [f"up axis: {up} ({'found from the body' if detected else 'given'}){turned}",
             unit_note, *mapped.describe(f"{chosen.name} ({how})")]
    jump = reference_first_frame(joints)
    if jump is not None:
        joints = joints[1:]
        dropped = (f"frame 0 dropped: a reference pose, {jump[0]:.2f} m from frame 1 "
                   f"(the motion's steps are at most {jump[1]:.2f} m)")
        notes.append(dropped)
        warnings.warn(f"{source}: {dropped}", ReferenceFrameWarning, stacklevel=2)
    return BvhMotion(key=f"{subject or stem}/{stem}", joints=joints.astype(np.float32),
                     fps=bvh.fps, notes=tuple(notes))


def reference_first_frame(joints: np.ndarray) -> tuple[float, float] | None:
    """``(jump, step)`` when the first frame of ``joints (T, J, 3)`` (metres, joint 0 the root)
    is a reference pose rather than motion, else None: ``jump``, the largest distance of a
    joint (from the root) between frames 0 and 1, is over 0.1 m and over 5 times ``step``, the
    99th percentile of the later frames' largest steps. Needs 3 frames or more."""
    if len(joints) < 3:
        return None
    pose = joints - joints[:, :1]
    steps = np.linalg.norm(np.diff(pose, axis=0), axis=-1).max(axis=-1)  # (T - 1,)
    jump, step = float(steps[0]), float(np.percentile(steps[1:], 99))
    return (jump, step) if jump > _REFERENCE_JUMP and jump > _REFERENCE_RATIO * step else None


def bvh_files(path: str | Path) -> list[Path]:
    """``path`` itself, or the ``.bvh`` files under the folder ``path`` (sorted)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"BVH source {str(path)!r} does not exist")
    if not path.is_dir():
        return [path]
    files = sorted(file for file in path.rglob("*") if file.suffix.lower() == ".bvh" and file.is_file())
    if not files:
        raise DataError(f"folder {str(path)!r} holds no .bvh files")
    return files


def read_bvh_archive(source: str | Path, *, skeleton: Skeleton = H36M_17,
                     fps: float | None = None, **options) -> MotionArchive:
    """A BVH file, or a folder of them, -> a :class:`~dmmgan.data.MotionArchive` at the files'
    rate (files at different rates are resampled to the highest). ``fps``, when given, must be
    the files' rate. ``options``: those of :func:`read_bvh`."""
    files = bvh_files(source)
    motions = [read_bvh(file, skeleton=skeleton, **options) for file in files]
    keys = [motion.key for motion in motions]
    duplicates = sorted({key for key in keys if keys.count(key) > 1})
    if duplicates:
        raise DataError(f"BVH files in {str(source)!r} give the same key(s) {duplicates}: their "
                        "file names must differ (the key is subject/stem)")
    rate = max(motion.fps for motion in motions)
    if fps is not None and not math.isclose(fps, rate):
        raise DataError(f"{str(source)!r} is at {rate:g} Hz (its Frame Time), not {fps:g} Hz; "
                        "leave fps= out for a BVH source")
    sequences = {motion.key: resample_sequence(motion.joints, motion.fps, rate) for motion in motions}
    names = ", ".join(file.name for file in files[:5]) + (", ..." if len(files) > 5 else "")
    notes = [f"{len(files)} BVH file{'s' if len(files) > 1 else ''} ({names}) at {rate:g} Hz"]
    if any(motion.fps != rate for motion in motions):
        notes.append(f"resampled to {rate:g} Hz: the files at "
                     + ", ".join(sorted({f"{motion.fps:g}" for motion in motions if motion.fps != rate}))
                     + " Hz")
    notes.extend(dict.fromkeys(note for motion in motions for note in motion.notes))
    return MotionArchive(sequences=sequences, fps=rate, skeleton=skeleton, source=str(source),
                         notes=tuple(notes))
