"""Motion archives: reading, validating and describing sequences of 3D joint positions.

Two file formats are read:

- **The flat motion archive**: an ``.npz`` with one ``(T, J, 3)`` float array per sequence,
  keyed ``"Subject/Action trial"`` (for example ``"S9/Walking 1"``), in metres, z up. It is read
  with ``allow_pickle=False``.
- **VideoPose3D's** ``data_3d_h36m.npz`` and ``data_3d_humaneva15.npz``:
  ``positions_3d[subject][action]`` arrays in metres, z up. Their object arrays need pickle,
  so pickle is allowed for this one known format only (recognised by its ``positions_3d``
  entry). Only open such files from a source you trust. The joint count tells the two apart:
  ``(T, 32, 3)`` is Human3.6M at 50 Hz, whose 17 joints of
  :data:`~dmmgan.skeleton.H36M_32_TO_17` are selected; ``(T, 15, 3)`` is HumanEva-I at 60 Hz
  (:data:`~dmmgan.skeleton.HUMANEVA_15`), whose subjects ``"Train/S1"`` ... become
  ``"Train-S1"`` ..., since ``/`` separates subject and action in a key:
  ``"Train-S1/Walking 1 chunk0"``.

``"synthetic"`` instead of a path gives the embedded synthetic archive.
"""

from __future__ import annotations

import re
import warnings
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dmmgan.skeleton import H36M_17, H36M_32_TO_17, HUMANEVA_15, Skeleton

SYNTHETIC = "synthetic"
# The trial may carry VideoPose3D's " chunkN" of a HumanEva-I take cut at invalid frames.
_KEY = re.compile(r"^(?P<subject>[^/]+)/(?P<action>.+?)(?:\s+(?P<trial>\d+(?:\s+chunk\d+)?))?$")
# Bone lengths of a human in metres are well below this; in millimetres they are far above.
_MAX_MEDIAN_BONE_METRES = 1.5
# A bone shorter than this (median over the frames) is no bone: constant or rounded data.
_MIN_BONE_METRES = 1e-3


SUPPORTED_FORMATS = ("the flat motion archive (an .npz of (T, J, 3) arrays keyed 'Subject/Action "
                     "trial'), VideoPose3D's data_3d_h36m.npz or data_3d_humaneva15.npz, or "
                     "'synthetic'")
# VideoPose3D's files: joints per frame -> (skeleton, frames per second).
_VIDEOPOSE3D = {32: (H36M_17, 50.0), 15: (HUMANEVA_15, 60.0)}


class UpAxisWarning(UserWarning):
    """The motion's bodies look upright along another axis than z."""


class DataError(ValueError):
    """Bad motion data. The message names the sequence and says what was expected."""


def parse_key(key: str) -> tuple[str, str]:
    """``"S9/Walking 1"`` -> ``("S9", "Walking")``; ``"Train-S1/Jog 1 chunk2"`` ->
    ``("Train-S1", "Jog")``."""
    match = _KEY.match(key)
    if match is None:
        raise DataError(f"sequence key {key!r} is not of the form 'Subject/Action trial'")
    return match["subject"], match["action"]


def validate_sequence(key: str, joints: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """Check one sequence ``(T, J, 3)`` and return it as float32, or raise :class:`DataError`."""
    parse_key(key)
    return validate_joints(f"sequence {key!r}", joints, skeleton)


def validate_joints(name: str, joints: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """Check joint positions ``(T, J, 3)`` and return them as float32 (float64 stays float64,
    for world coordinates far from the origin), or raise :class:`DataError`, whose message
    starts with ``name`` (for example ``"sequence 'S9/Walking 1'"``): the shape, real finite
    numbers, and metres rather than millimetres."""
    joints = np.asarray(joints)
    if joints.ndim != 3 or joints.shape[1:] != (skeleton.num_joints, 3):
        raise DataError(
            f"{name} has shape {joints.shape}; expected (T, {skeleton.num_joints}, 3) "
            f"for skeleton {skeleton.name!r}"
        )
    if not (np.issubdtype(joints.dtype, np.floating) or np.issubdtype(joints.dtype, np.integer)):
        raise DataError(f"{name} has dtype {joints.dtype}; expected real numbers (floats)")
    if joints.dtype != np.float64:
        joints = joints.astype(np.float32, copy=False)
    bad = ~np.isfinite(joints)
    if bad.any():
        frame = int(np.argwhere(bad)[0, 0])
        raise DataError(f"{name} has {int(bad.sum())} NaN or inf values (first at frame {frame})")
    if len(joints):
        lengths = skeleton.bone_lengths(joints)  # (T, E)
        median_bone = float(np.median(lengths))
        if median_bone > _MAX_MEDIAN_BONE_METRES:
            unit, factor = ("millimetres", 1000) if median_bone > 50 else ("centimetres", 100)
            raise DataError(
                f"{name} has a median bone length of {median_bone:.1f}; this looks like "
                f"{unit}, but dmmgan expects metres (divide by {factor})"
            )
        short = np.median(lengths, axis=0) < _MIN_BONE_METRES
        if short.any():
            child, parent = skeleton.bones[int(np.argmax(short))]
            raise DataError(
                f"{name} has {int(short.sum())} bone(s) of zero length, first "
                f"{skeleton.joint_names[parent]}->{skeleton.joint_names[child]}: constant, "
                "all-zero or rounded coordinates are not a body (dmmgan expects metres as floats)"
            )
        _warn_if_not_z_up(name, joints)
    return joints


def _warn_if_not_z_up(name: str, joints: np.ndarray) -> None:
    """Warn when the body's extent about the root is larger along x or y than along z: an
    upright body is tallest along its up axis, and dmmgan expects z up (a person lying down
    also triggers this, hence a warning, not an error)."""
    relative = joints - joints[:, :1]
    extent = np.median(relative.max(axis=1) - relative.min(axis=1), axis=0)  # (3,) metres
    tallest = int(np.argmax(extent))
    if tallest != 2 and extent[tallest] > 1.5 * extent[2]:
        axis = "xy"[tallest]
        fix = "(x, y, z) -> (x, -z, y)" if axis == "y" else "(x, y, z) -> (-z, y, x)"
        warnings.warn(f"{name}: the body looks upright along {axis}, but dmmgan expects z up; "
                      f"turn the data {fix}", UpAxisWarning, stacklevel=3)


@dataclass(frozen=True)
class MotionArchive:
    """Validated sequences ``{key: (T, J, 3) float32}`` at ``fps``, in metres, z up."""

    sequences: dict[str, np.ndarray]
    fps: float
    skeleton: Skeleton
    source: str

    def __post_init__(self) -> None:
        validated = {key: validate_sequence(key, joints, self.skeleton)
                     for key, joints in self.sequences.items()}
        object.__setattr__(self, "sequences", validated)

    @property
    def subjects(self) -> list[str]:
        return sorted({parse_key(key)[0] for key in self.sequences}, key=_natural)

    @property
    def actions(self) -> list[str]:
        return sorted({parse_key(key)[1] for key in self.sequences})

    @property
    def num_frames(self) -> int:
        return sum(len(joints) for joints in self.sequences.values())


def _natural(text: str) -> tuple:
    return tuple(int(part) if part.isdigit() else part for part in re.split(r"(\d+)", text))


def load_archive(source: str | Path, *, skeleton: Skeleton | None = None, fps: float | None = None,
                 synthetic_seed: int = 0) -> MotionArchive:
    """Read a motion archive from ``source``: a path, or ``"synthetic"``.

    ``skeleton`` and ``fps`` default to the format's: a VideoPose3D file's by its joint count,
    else :data:`~dmmgan.skeleton.H36M_17` at 50 Hz. A VideoPose3D file refuses others.

    >>> archive = load_archive("synthetic")
    >>> archive.skeleton.num_joints, archive.fps
    (17, 50.0)
    """
    if str(source) == SYNTHETIC:
        from dmmgan.synthetic import generate_synthetic_archive

        fps = 50.0 if fps is None else fps
        sequences = generate_synthetic_archive(seed=synthetic_seed, fps=fps)
        return MotionArchive(sequences=sequences, fps=fps, skeleton=skeleton or H36M_17,
                             source=SYNTHETIC)
    path = Path(source)
    if not path.is_file():
        raise FileNotFoundError(f"motion archive {str(path)!r} does not exist")
    if not zipfile.is_zipfile(path):
        with open(path, "rb") as file:
            npy = file.read(6) == b"\x93NUMPY"
        what = ("holds a single array, not an .npz archive of sequences keyed 'Subject/Action "
                "trial'" if npy else "is not an .npz archive")
        raise DataError(f"{str(path)!r} {what}; supported: {SUPPORTED_FORMATS}")
    try:
        with np.load(path, allow_pickle=False) as archive:
            if "positions_3d" in archive.files:
                sequences, skeleton, fps = _read_videopose3d(path, skeleton, fps)
            else:
                sequences = {key: archive[key] for key in archive.files}
    except DataError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
        # numpy's advice to allow pickle does not apply: only VideoPose3D's file is unpickled.
        reason = ("it holds pickled (object) arrays, which dmmgan does not unpickle"
                  if "allow_pickle" in str(error) else str(error))
        raise DataError(f"{str(path)!r} is not a readable motion archive ({reason}); supported: "
                        f"{SUPPORTED_FORMATS}") from error
    if not sequences:
        raise DataError(f"{str(path)!r} holds no sequences")
    return MotionArchive(sequences=sequences, fps=50.0 if fps is None else fps,
                         skeleton=skeleton or H36M_17, source=str(path))


def _read_videopose3d(path: Path, skeleton: Skeleton | None, fps: float | None
                      ) -> tuple[dict[str, np.ndarray], Skeleton, float]:
    """VideoPose3D's ``positions_3d[subject][action]`` -> flat sequences, their skeleton and
    rate: ``(T, 32, 3)`` Human3.6M (the 17 joints selected, 50 Hz) or ``(T, 15, 3)``
    HumanEva-I (60 Hz). ``skeleton`` and ``fps``, when given, must be the file's."""
    # Pickle is allowed here only: this known format stores a dict of dicts in an object array.
    with np.load(path, allow_pickle=True) as archive:
        positions = archive["positions_3d"].item()
    expected = " or ".join(f"(T, {count}, 3)" for count in _VIDEOPOSE3D)
    sequences, counts = {}, set()
    for subject, actions in positions.items():
        for action, joints in actions.items():
            key = f"{subject.replace('/', '-')}/{action}"
            joints = np.asarray(joints)
            if joints.ndim != 3 or joints.shape[-1] != 3 or joints.shape[1] not in _VIDEOPOSE3D:
                raise DataError(
                    f"sequence {key!r} in {str(path)!r} has shape {joints.shape}; VideoPose3D "
                    f"files hold {expected} (Human3.6M or HumanEva-I)"
                )
            counts.add(joints.shape[1])
            sequences[key] = joints[:, list(H36M_32_TO_17)] if joints.shape[1] == 32 else joints
    if len(counts) > 1:
        raise DataError(f"{str(path)!r} mixes sequences of {sorted(counts)} joints; a VideoPose3D "
                        "file holds one dataset")
    own_skeleton, own_fps = _VIDEOPOSE3D[counts.pop()] if counts else (H36M_17, 50.0)
    if skeleton is not None and skeleton != own_skeleton:
        raise DataError(
            f"{str(path)!r} is a VideoPose3D file of skeleton {own_skeleton.name!r} "
            f"({own_skeleton.num_joints} joints), but the skeleton {skeleton.name!r} has "
            f"{skeleton.num_joints} joints"
        )
    if fps is not None and fps != own_fps:
        raise DataError(f"{str(path)!r} is a VideoPose3D file of {own_fps:g} Hz motion, not "
                        f"{fps:g} Hz")
    return sequences, own_skeleton, own_fps
