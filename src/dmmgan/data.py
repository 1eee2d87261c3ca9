"""Motion archives: reading, validating and describing sequences of 3D joint positions.

These sources are read (:data:`SUPPORTED_FORMATS`):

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
- **BVH motion capture**: a ``.bvh`` file, or a folder of them, through
  :mod:`dmmgan.readers.bvh` (forward kinematics, the 17 joints by a joint map, metres, z up)
  at the file's rate.
- **A CSV file** (``.csv``) of joint positions, one row a frame (:mod:`dmmgan.readers.csv`).
- **The ZED SDK's body tracking** as its JSON export samples write it (``.json``;
  :mod:`dmmgan.readers.zed`).

``"synthetic"`` instead of a path gives the embedded synthetic archive.
"""

from __future__ import annotations

import os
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


SUPPORTED_FORMATS = (
    "the flat motion archive (an .npz of (T, J, 3) arrays keyed 'Subject/Action trial')",
    "VideoPose3D's data_3d_h36m.npz or data_3d_humaneva15.npz",
    "BVH motion capture (a .bvh file or a folder of them)",
    "a .csv of joint positions (columns <joint>_x, _y, _z and an optional time)",
    "the .json of the ZED SDK's body tracking export",
    "'synthetic'",
)
# VideoPose3D's files: joints per frame -> (skeleton, frames per second).
_VIDEOPOSE3D = {32: (H36M_17, 50.0), 15: (HUMANEVA_15, 60.0)}
# The options of each reader (a folder is read as BVH files).
_READER_OPTIONS = {
    ".bvh": ("joint_map", "units", "scale", "up", "subject"),
    ".csv": ("subject",),
    ".json": ("subject", "units", "coordinate_system", "confidence_threshold"),
}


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
    """Validated sequences ``{key: (T, J, 3) float32}`` at ``fps``, in metres, z up.
    ``notes``: how a reader made them (units, joint map, derived joints), for summaries."""

    sequences: dict[str, np.ndarray]
    fps: float
    skeleton: Skeleton
    source: str
    notes: tuple[str, ...] = ()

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



def save_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> Path:
    """Write ``arrays`` to the ``.npz`` at ``path`` atomically: a hidden ``.partial`` file in the
    same folder, then a rename, so a failed write leaves nothing half written and replaces
    nothing."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.partial")
    try:
        with open(partial, "wb") as file:  # a file object: np.savez adds no second suffix
            np.savez(file, **arrays)
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)
    return path

def _natural(text: str) -> tuple:
    return tuple(int(part) if part.isdigit() else part for part in re.split(r"(\d+)", text))


def load_archive(source: str | Path, *, skeleton: Skeleton | None = None, fps: float | None = None,
                 synthetic_seed: int = 0, **options) -> MotionArchive:
    """Read a motion archive from ``source``: a path (see :data:`SUPPORTED_FORMATS`), or
    ``"synthetic"``.

    ``skeleton`` defaults to the format's: a VideoPose3D file's by its joint count (which
    refuses another), else :data:`~dmmgan.skeleton.H36M_17`. ``fps`` is the frame rate of a
    source that does not record it (a VideoPose3D file's is known; an .npz, "synthetic":
    50 by default; a .csv without a time column: required). A BVH file's rate is its own, and
    a timestamped source (a .csv with a time column, ZED's .json) is resampled to ``fps``, by
    default the rate of its timestamps. ``options`` go to the format's reader, and one that
    the format does not take is an error:

    - BVH (:func:`dmmgan.readers.bvh.read_bvh`): ``joint_map``, ``units``, ``scale``, ``up``,
      ``subject`` (by default the file's name);
    - CSV (:func:`dmmgan.readers.csv.read_csv_motion`): ``subject`` (by default S9);
    - ZED's .json (:func:`dmmgan.readers.zed.read_zed_json`): ``subject``, ``units``,
      ``coordinate_system``, ``confidence_threshold``.

    >>> archive = load_archive("synthetic")
    >>> archive.skeleton.num_joints, archive.fps
    (17, 50.0)
    """
    path = Path(source)
    suffix = ".bvh" if path.is_dir() and str(source) != SYNTHETIC else path.suffix.lower()
    options = {name: value for name, value in options.items() if value is not None}
    unknown = sorted(set(options) - set(_READER_OPTIONS.get(suffix, ())))
    if unknown:
        takes = ", ".join(_READER_OPTIONS.get(suffix, ())) or "no options"
        raise DataError(f"option(s) {', '.join(unknown)} do not apply to {str(source)!r}, which "
                        f"takes {takes}")
    if suffix == ".bvh":
        from dmmgan.readers.bvh import read_bvh_archive

        return read_bvh_archive(path, skeleton=skeleton or H36M_17, fps=fps, **options)
    if str(source) == SYNTHETIC:
        from dmmgan.synthetic import generate_synthetic_archive

        fps = 50.0 if fps is None else fps
        sequences = generate_synthetic_archive(seed=synthetic_seed, fps=fps)
        return MotionArchive(sequences=sequences, fps=fps, skeleton=skeleton or H36M_17,
                             source=SYNTHETIC)
    if not path.is_file():
        raise FileNotFoundError(f"motion archive {str(path)!r} does not exist")
    if suffix == ".csv":
        from dmmgan.readers.csv import read_csv_motion

        skeleton = skeleton or H36M_17
        sequences, fps = read_csv_motion(path, skeleton=skeleton, fps=fps, **options)
        return MotionArchive(sequences=sequences, fps=fps, skeleton=skeleton, source=str(path))
    if suffix == ".json":
        from dmmgan.readers.zed import read_zed_json

        skeleton = skeleton or H36M_17
        if skeleton != H36M_17:
            raise DataError(f"{str(path)!r}: ZED body tracking is read as the {H36M_17.name!r} "
                            f"skeleton, not {skeleton.name!r}")
        sequences, fps = read_zed_json(path, fps=fps, **options)
        return MotionArchive(sequences=sequences, fps=fps, skeleton=skeleton, source=str(path))
    if not zipfile.is_zipfile(path):
        with open(path, "rb") as file:
            npy = file.read(6) == b"\x93NUMPY"
        what = ("holds a single array, not an .npz archive of sequences keyed 'Subject/Action "
                "trial'" if npy else "is not an .npz archive")
        raise DataError(f"{str(path)!r} {what}; supported: {'; '.join(SUPPORTED_FORMATS)}")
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
                        f"{'; '.join(SUPPORTED_FORMATS)}") from error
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
