"""The ZED SDK's body tracking (Stereolabs): its keypoints -> the 17 joints of
:data:`~dmmgan.skeleton.H36M_17`, in metres, z up.

**Keypoint orders.** The three body formats of ``sl.BODY_FORMAT`` list their keypoints in the
orders of ``sl.BODY_18_PARTS``, ``sl.BODY_34_PARTS`` and ``sl.BODY_38_PARTS``, as documented in
the SDK's Python API, ``src/pyzed/sl.pyx`` of https://github.com/stereolabs/zed-python-api
(release 5.4), and at https://www.stereolabs.com/docs/body-tracking. The Human3.6M joints come
from them as follows; where a format lacks a joint it is derived, as marked:

=========  ====================  ======================  ====================
H36M_17    BODY_18               BODY_34                 BODY_38
=========  ====================  ======================  ====================
Hip        *mid(hips)*           PELVIS                  PELVIS
Spine      *mid(Hip, NECK)*      *mid(NAVAL, CHEST)*     SPINE_2
Thorax     NECK                  NECK                    NECK
Nose       NOSE                  NOSE                    NOSE
Head       *above the ears*      *above the ears*        *above the ears*
legs       HIP, KNEE, ANKLE      HIP, KNEE, ANKLE        HIP, KNEE, ANKLE
arms       SHOULDER, ELBOW,      SHOULDER, ELBOW,        SHOULDER, ELBOW,
           WRIST                 WRIST                   WRIST
=========  ====================  ======================  ====================

- *Hip* (BODY_18, which has no pelvis): the midpoint of RIGHT_HIP and LEFT_HIP.
- *Spine*: Human3.6M's spine joint sits about halfway between the hip and the thorax
  (0.23 m of 0.48 m in :mod:`dmmgan.synthetic`'s body). BODY_18 has no spine: the midpoint of
  Hip and NECK. BODY_34's spine (PELVIS, NAVAL_SPINE, CHEST_SPINE, NECK, about equal steps)
  has no point there: the midpoint of NAVAL_SPINE and CHEST_SPINE. BODY_38's SPINE_2 is the
  middle of its five spine points.
- *Head*: Human3.6M's head joint is the top of the head, which no ZED format has (BODY_34's
  HEAD sits below its NOSE). It is extrapolated along the neck: ``ears + 0.7 (ears - NECK)``,
  ``ears`` the midpoint of LEFT_EAR and RIGHT_EAR: the top of an adult's head is about 13 cm
  above the ears, which are about 19 cm above the top of the sternum (ZED's NECK).
- Human3.6M's feet ("RFoot", "LFoot") are the ankles.

Derived joints are estimates (within a few centimetres on a typical body); the others are
the ZED keypoints themselves.

**Units and axes.** The SDK writes positions in ``InitParameters.coordinate_units``
(``MILLIMETER`` by default; ``CENTIMETER``, ``METER``, ``INCH``, ``FOOT``) along the axes of
``InitParameters.coordinate_system`` (``IMAGE`` by default). Neither is stored in its output,
so say which were set (the SDK's JSON export samples set ``RIGHT_HANDED_Y_UP``, and the
Python one ``METER``). Positions are converted to metres and to dmmgan's frame: x right,
y forward (away from the camera), z up, that is ``RIGHT_HANDED_Z_UP``. Each axis keeps its
direction in the world, so a body is never mirrored. A left-handed system's conversion
therefore reverses one axis compared with its right-handed twin: ``LEFT_HANDED_Y_UP``'s z
points forward where ``RIGHT_HANDED_Y_UP``'s points backward, and ``LEFT_HANDED_Z_UP``'s y
points right where ``RIGHT_HANDED_Z_UP_X_FWD``'s points left. Up is the camera's up in the
camera frame (``REFERENCE_FRAME.CAMERA``): tilt the camera and the body tilts; the world
frame (``REFERENCE_FRAME.WORLD``, with positional tracking) is aligned with gravity.

**Missing keypoints.** A keypoint that is NaN or inf (the SDK's mark for one it could not
detect; null in the JSON of its C++ sample), exactly ``(0, 0, 0)``, or whose confidence
(0-100) is below ``confidence_threshold`` or not finite is missing; so are the joints derived
from it. Frames with more than half of the 17 joints missing are dropped, as are bodies whose
``tracking_state`` is ``SEARCHING`` or ``TERMINATE`` (the SDK no longer sees them). The
remaining missing joints are filled by :func:`dmmgan.missing.fill_missing_joints`, with a
:class:`~dmmgan.missing.MissingJointsWarning`.

**Time.** ZED timestamps are nanoseconds. A track is resampled onto a uniform grid at ``fps``,
by default the recording's rate (one over the median interval between frames); a gap longer
than ``max_gap_seconds`` (the person out of sight) splits it into pieces, shorter gaps are
interpolated.

**The JSON file** is what the SDK's "JSON export" body-tracking samples write
(``body tracking/export/JSON export`` in https://github.com/stereolabs/zed-sdk): an object
keyed by the frame's time in milliseconds, whose values hold ``timestamp`` (nanoseconds) and
``body_list``, a list of bodies with ``id`` (the tracked person), ``keypoint`` ``(K, 3)``,
``keypoint_confidence`` ``(K,)`` and ``tracking_state``. Entries without bodies are skipped.
Each person (``id``) becomes its own sequences ``"<subject>/<file stem> person<id> <piece>"``.

>>> body_format_of(34).name, body_format_of(34).keypoints[:3]
('BODY_34', ('PELVIS', 'NAVAL_SPINE', 'CHEST_SPINE'))
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dmmgan.data import DataError, UpAxisWarning
from dmmgan.missing import MissingJointsWarning, fill_missing_joints
from dmmgan.resample import median_rate, resample_uniform
from dmmgan.skeleton import H36M_17

UNITS = {"MILLIMETER": 1e-3, "CENTIMETER": 1e-2, "METER": 1.0, "INCH": 0.0254, "FOOT": 0.3048}

_RIGHT, _FORWARD, _UP = np.eye(3)  # dmmgan's frame: x right, y forward, z up
# The directions of each system's x, y and z axes in dmmgan's frame (the SDK's
# COORDINATE_SYSTEM documentation): rows of a matrix M, dmmgan = source @ M.
COORDINATE_SYSTEMS = {
    "IMAGE": np.array([_RIGHT, -_UP, _FORWARD]),  # y down, z forward (OpenCV)
    "LEFT_HANDED_Y_UP": np.array([_RIGHT, _UP, _FORWARD]),  # Unity
    "RIGHT_HANDED_Y_UP": np.array([_RIGHT, _UP, -_FORWARD]),  # z backward (OpenGL)
    "RIGHT_HANDED_Z_UP": np.array([_RIGHT, _FORWARD, _UP]),  # dmmgan's own (3ds Max)
    "LEFT_HANDED_Z_UP": np.array([_FORWARD, _RIGHT, _UP]),  # Unreal Engine
    "RIGHT_HANDED_Z_UP_X_FWD": np.array([_FORWARD, -_RIGHT, _UP]),  # ROS (REP 103)
}

# sl.BODY_18_PARTS, sl.BODY_34_PARTS and sl.BODY_38_PARTS, in keypoint order.
BODY_18_PARTS = (
    "NOSE", "NECK", "RIGHT_SHOULDER", "RIGHT_ELBOW", "RIGHT_WRIST", "LEFT_SHOULDER",
    "LEFT_ELBOW", "LEFT_WRIST", "RIGHT_HIP", "RIGHT_KNEE", "RIGHT_ANKLE", "LEFT_HIP",
    "LEFT_KNEE", "LEFT_ANKLE", "RIGHT_EYE", "LEFT_EYE", "RIGHT_EAR", "LEFT_EAR",
)
BODY_34_PARTS = (
    "PELVIS", "NAVAL_SPINE", "CHEST_SPINE", "NECK", "LEFT_CLAVICLE", "LEFT_SHOULDER",
    "LEFT_ELBOW", "LEFT_WRIST", "LEFT_HAND", "LEFT_HANDTIP", "LEFT_THUMB", "RIGHT_CLAVICLE",
    "RIGHT_SHOULDER", "RIGHT_ELBOW", "RIGHT_WRIST", "RIGHT_HAND", "RIGHT_HANDTIP",
    "RIGHT_THUMB", "LEFT_HIP", "LEFT_KNEE", "LEFT_ANKLE", "LEFT_FOOT", "RIGHT_HIP",
    "RIGHT_KNEE", "RIGHT_ANKLE", "RIGHT_FOOT", "HEAD", "NOSE", "LEFT_EYE", "LEFT_EAR",
    "RIGHT_EYE", "RIGHT_EAR", "LEFT_HEEL", "RIGHT_HEEL",
)
BODY_38_PARTS = (
    "PELVIS", "SPINE_1", "SPINE_2", "SPINE_3", "NECK", "NOSE", "LEFT_EYE", "RIGHT_EYE",
    "LEFT_EAR", "RIGHT_EAR", "LEFT_CLAVICLE", "RIGHT_CLAVICLE", "LEFT_SHOULDER",
    "RIGHT_SHOULDER", "LEFT_ELBOW", "RIGHT_ELBOW", "LEFT_WRIST", "RIGHT_WRIST", "LEFT_HIP",
    "RIGHT_HIP", "LEFT_KNEE", "RIGHT_KNEE", "LEFT_ANKLE", "RIGHT_ANKLE", "LEFT_BIG_TOE",
    "RIGHT_BIG_TOE", "LEFT_SMALL_TOE", "RIGHT_SMALL_TOE", "LEFT_HEEL", "RIGHT_HEEL",
    "LEFT_HAND_THUMB_4", "RIGHT_HAND_THUMB_4", "LEFT_HAND_INDEX_1", "RIGHT_HAND_INDEX_1",
    "LEFT_HAND_MIDDLE_4", "RIGHT_HAND_MIDDLE_4", "LEFT_HAND_PINKY_1", "RIGHT_HAND_PINKY_1",
)

# The top of the head above the ears, as a fraction of the ears' height above ZED's NECK.
HEAD_ABOVE_EARS = 0.7
# Median bone lengths (metres) outside this range are no human body: wrong units.
_PLAUSIBLE_BONE_METRES = (0.03, 1.0)
_LOST_TRACKING_STATES = {"SEARCHING", "TERMINATE", 2, 3}  # sl.OBJECT_TRACKING_STATE


@dataclass(frozen=True)
class BodyFormat:
    """A ZED body format: its keypoint names in order, and for each H36M_17 joint but Head the
    keypoints whose mean it is (one keypoint: the joint itself; ``"Hip"`` and ``"Thorax"``
    stand for those joints, derived first)."""

    name: str
    keypoints: tuple[str, ...]
    joints: dict[str, tuple[str, ...]]


def _limbs(**extra: tuple[str, ...]) -> dict[str, tuple[str, ...]]:
    joints = {}
    for side, letter in (("RIGHT", "R"), ("LEFT", "L")):
        joints |= {f"{letter}Hip": (f"{side}_HIP",), f"{letter}Knee": (f"{side}_KNEE",),
                   f"{letter}Foot": (f"{side}_ANKLE",), f"{letter}Shoulder": (f"{side}_SHOULDER",),
                   f"{letter}Elbow": (f"{side}_ELBOW",), f"{letter}Wrist": (f"{side}_WRIST",)}
    return joints | {"Thorax": ("NECK",), "Nose": ("NOSE",)} | extra


BODY_FORMATS = {
    "BODY_18": BodyFormat("BODY_18", BODY_18_PARTS,
                          _limbs(Hip=("RIGHT_HIP", "LEFT_HIP"), Spine=("Hip", "Thorax"))),
    "BODY_34": BodyFormat("BODY_34", BODY_34_PARTS,
                          _limbs(Hip=("PELVIS",), Spine=("NAVAL_SPINE", "CHEST_SPINE"))),
    "BODY_38": BodyFormat("BODY_38", BODY_38_PARTS, _limbs(Hip=("PELVIS",), Spine=("SPINE_2",))),
}
_FORMAT_OF_COUNT = {len(body.keypoints): body for body in BODY_FORMATS.values()}


def body_format_of(num_keypoints: int) -> BodyFormat:
    """The ZED body format with ``num_keypoints`` keypoints (18, 34 or 38)."""
    if num_keypoints not in _FORMAT_OF_COUNT:
        raise DataError(f"{num_keypoints} keypoints is no ZED body format; expected "
                        + ", ".join(f"{count} ({body.name})" for count, body in _FORMAT_OF_COUNT.items()))
    return _FORMAT_OF_COUNT[num_keypoints]


def to_h36m(keypoints: np.ndarray, body: BodyFormat) -> np.ndarray:
    """ZED keypoints ``(..., K, 3)`` of ``body`` -> H36M_17 joints ``(..., 17, 3)``, by the
    module's table (NaN keypoints give NaN joints)."""
    index = {name: i for i, name in enumerate(body.keypoints)}
    named: dict[str, np.ndarray] = {}
    for joint in ("Hip", "Thorax", *body.joints):  # Hip and Thorax first: Spine may use them
        if joint not in named:
            named[joint] = np.mean([named[part] if part in named else keypoints[..., index[part], :]
                                    for part in body.joints[joint]], axis=0)
    ears = (keypoints[..., index["LEFT_EAR"], :] + keypoints[..., index["RIGHT_EAR"], :]) / 2
    named["Head"] = ears + HEAD_ABOVE_EARS * (ears - keypoints[..., index["NECK"], :])
    return np.stack([named[joint] for joint in H36M_17.joint_names], axis=-2)


def to_metres_z_up(positions: np.ndarray, *, units: str = "MILLIMETER",
                   coordinate_system: str = "IMAGE") -> np.ndarray:
    """Positions ``(..., 3)`` in the SDK's ``units`` and ``coordinate_system`` -> metres in
    dmmgan's frame (x right, y forward, z up).

    >>> to_metres_z_up(np.array([10.0, 20.0, 30.0]))  # IMAGE: 2 cm down, 3 cm ahead
    array([ 0.01,  0.03, -0.02])
    """
    return _option(units, UNITS, "units") * np.asarray(positions, dtype=np.float64) @ _option(
        coordinate_system, COORDINATE_SYSTEMS, "coordinate_system")


def _option(name: str, table: dict, what: str):
    if name not in table:
        raise ValueError(f"unknown ZED {what} {name!r}; valid: {', '.join(table)}")
    return table[name]


def zed_to_h36m(keypoints: np.ndarray, confidence: np.ndarray | None = None,
                timestamps: np.ndarray | None = None, *, fps: float | None = None,
                units: str = "MILLIMETER", coordinate_system: str = "IMAGE",
                confidence_threshold: float = 0.0, max_gap_seconds: float = 0.5,
                name: str = "ZED body") -> tuple[list[np.ndarray], float]:
    """One tracked body's ``keypoints (T, K, 3)`` (K = 18, 34 or 38), with optional
    ``confidence (T, K)`` (0-100) and ``timestamps (T,)`` in nanoseconds -> its pieces, each
    ``(T_i, 17, 3)`` H36M_17 joints in metres, z up, at one uniform rate, and that rate.

    Without ``timestamps`` the frames are taken to be uniform at ``fps`` (then required); with
    them, the pieces are resampled at ``fps``, by default the timestamps' median rate. See the
    module's docstring for the units, axes, missing keypoints and gaps. ``name`` starts the
    error messages.
    """
    keypoints = np.asarray(keypoints, dtype=np.float64)
    if keypoints.ndim != 3 or keypoints.shape[2] != 3:
        raise DataError(f"{name}: keypoints have shape {keypoints.shape}; expected (T, K, 3)")
    body = body_format_of(keypoints.shape[1])
    if confidence is not None:
        confidence = np.asarray(confidence, dtype=np.float64)
        if confidence.shape != keypoints.shape[:2]:
            raise DataError(f"{name}: confidence has shape {confidence.shape}; expected "
                            f"{keypoints.shape[:2]} (T, K) for keypoints {keypoints.shape}")
    if timestamps is None:
        if fps is None:
            raise DataError(f"{name}: without timestamps, give the frame rate fps")
        seconds = np.arange(len(keypoints)) / fps
    else:
        seconds = _seconds(np.asarray(timestamps), len(keypoints), name)
    if len(keypoints) == 0:
        raise DataError(f"{name}: no frames")
    if not (np.diff(seconds) > 0).all():
        frame = int(np.flatnonzero(np.diff(seconds) <= 0)[0]) + 1
        raise DataError(f"{name}: timestamps must increase strictly, but frame {frame} is not "
                        f"after frame {frame - 1}")
    try:
        rate = fps if fps is not None else median_rate(seconds)
    except ValueError as error:
        raise DataError(f"{name}: {error}") from error

    missing = ~np.isfinite(keypoints).all(-1) | (keypoints == 0).all(-1)  # (T, K)
    if confidence is not None:
        missing |= ~(np.isfinite(confidence) & (confidence >= confidence_threshold))
    keypoints = np.where(missing[..., None], np.nan, keypoints)
    metres = to_metres_z_up(keypoints, units=units, coordinate_system=coordinate_system)
    joints = to_h36m(metres, body)  # (T, 17, 3)
    _check_units(joints, units, name)
    _check_up(joints, coordinate_system, name)

    missing_joints = np.isnan(joints).any(-1)  # (T, 17)
    seen = missing_joints.sum(1) <= H36M_17.num_joints / 2
    joints, seconds = joints[seen], seconds[seen]
    pieces = []
    for start, stop in _pieces(seconds, max_gap_seconds):
        if stop - start < 2:
            continue  # a lone frame between gaps: a flicker of the tracker, not motion
        try:
            filled = fill_missing_joints(joints[start:stop], name=name)
        except ValueError as error:
            raise DataError(f"{error} ({body.name}; a joint is missing when its keypoints "
                            "are NaN, zero or below the confidence threshold)") from error
        pieces.append(resample_uniform(seconds[start:stop], filled, rate))
    if not pieces:
        raise DataError(f"{name}: no two frames in a row with at least half of the 17 joints "
                        f"seen ({int((~seen).sum())} of {len(seen)} frames had more missing)")
    filled = int(missing_joints[seen].sum())
    if filled or not seen.all():
        warnings.warn(f"{name}: filled {filled} missing joint positions and dropped "
                      f"{int((~seen).sum())} frames with more than half of the joints missing",
                      MissingJointsWarning, stacklevel=2)
    return pieces, rate


def _seconds(timestamps: np.ndarray, frames: int, name: str) -> np.ndarray:
    """Nanosecond ``timestamps (T,)`` -> seconds since the first ``(T,)``, in float64."""
    if timestamps.shape != (frames,):
        raise DataError(f"{name}: timestamps have shape {timestamps.shape}; expected ({frames},)")
    if np.issubdtype(timestamps.dtype, np.integer):  # pyzed's are unsigned: no wrapping
        timestamps = timestamps.astype(np.int64)
        return (timestamps - timestamps[:1]).astype(np.float64) * 1e-9
    timestamps = timestamps.astype(np.float64)
    if not np.isfinite(timestamps).all():
        raise DataError(f"{name}: timestamps must be finite nanoseconds")
    return (timestamps - timestamps[:1]) * 1e-9


def _pieces(seconds: np.ndarray, max_gap_seconds: float) -> list[tuple[int, int]]:
    """``(start, stop)`` frame ranges of ``seconds (T,)`` between gaps > ``max_gap_seconds``."""
    cuts = np.flatnonzero(np.diff(seconds) > max_gap_seconds) + 1
    bounds = [0, *cuts.tolist(), len(seconds)]
    return list(zip(bounds[:-1], bounds[1:]))


def _check_units(joints: np.ndarray, units: str, name: str) -> None:
    """A human's median bone is about 0.25 m: anything far off means other units."""
    lengths = H36M_17.bone_lengths(joints)
    if not np.isfinite(lengths).any():
        return
    median = float(np.nanmedian(lengths))
    low, high = _PLAUSIBLE_BONE_METRES
    if low <= median <= high:
        return
    raw = median / UNITS[units]
    likely = min(UNITS, key=lambda unit: abs(math.log(raw * UNITS[unit] / 0.25)))
    raise DataError(f"{name}: read as {units}, the median bone is {median:.3g} m, which is no "
                    f"human body; the positions look like {likely} (units={likely!r}, "
                    f"--units {likely})")


def _check_up(joints: np.ndarray, coordinate_system: str, name: str) -> None:
    """Warn when the hip-to-thorax direction is more than 60 degrees off z: most likely the
    coordinate system is not the one the SDK was set to."""
    spine = joints[:, 8] - joints[:, 0]  # Thorax - Hip, (T, 3)
    spine = spine[np.isfinite(spine).all(1)]
    if not len(spine):
        return
    up = np.median(spine, axis=0)
    up = up / max(float(np.linalg.norm(up)), 1e-9)
    if up[2] >= 0.5:
        return
    as_recorded = up @ COORDINATE_SYSTEMS[coordinate_system].T  # back to the SDK's axes
    upright = [system for system, matrix in COORDINATE_SYSTEMS.items()
               if (as_recorded @ matrix)[2] >= 0.5]
    hint = (f"it is upright in {' or '.join(upright)}" if upright
            else f"valid: {', '.join(COORDINATE_SYSTEMS)}")
    warnings.warn(f"{name}: read in coordinate system {coordinate_system}, the body's up "
                  f"direction is ({up[0]:.2f}, {up[1]:.2f}, {up[2]:.2f}), not z; was the SDK set "
                  f"to another one ({hint})? In the camera frame a tilted camera tilts the body",
                  UpAxisWarning, stacklevel=3)


def read_zed_json(path: str | Path, *, subject: str = "S9", fps: float | None = None,
                  units: str = "MILLIMETER", coordinate_system: str = "IMAGE",
                  confidence_threshold: float = 0.0,
                  max_gap_seconds: float = 0.5) -> tuple[dict[str, np.ndarray], float]:
    """The JSON of the SDK's body-tracking export samples -> ``({key: (T, 17, 3)}, fps)``, one
    or more sequences per tracked person, keyed ``"<subject>/<file stem> person<id> <piece>"``
    (by default the test subject S9, so that ``evaluate`` and ``data info`` count them as
    test data). ``fps``: the rate to resample to (default: the recording's). See the module's
    docstring for the rest."""
    path = Path(path)
    try:
        with open(path, encoding="utf-8") as file:
            frames = json.load(file)  # Python's json reads the NaN of the Python sample too
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise DataError(f"{str(path)!r} is not readable JSON ({error})") from error
    if not isinstance(frames, dict):
        raise DataError(f"{str(path)!r} holds a JSON {type(frames).__name__}; a ZED body-tracking "
                        "export is an object keyed by time, each entry with a 'body_list'")
    tracks: dict[int, dict[str, list]] = {}
    times = []
    for key, entry in frames.items():
        bodies = entry.get("body_list") if isinstance(entry, dict) else None
        if not bodies:
            continue  # the samples' first entry, and frames without anyone
        timestamp = _entry_timestamp(path, key, entry)
        times.append(timestamp)
        for position, body in enumerate(bodies):
            where = f"{str(path)!r}, entry {key!r}, body {position}"
            if not isinstance(body, dict) or "keypoint" not in body or "id" not in body:
                raise DataError(f"{where}: a body needs 'id' and 'keypoint'")
            if body.get("tracking_state") in _LOST_TRACKING_STATES:
                continue
            keypoints = np.array(body["keypoint"], dtype=np.float64)  # null -> NaN
            confidence = np.array(body.get("keypoint_confidence", np.ones(len(keypoints))),
                                  dtype=np.float64)
            if keypoints.ndim != 2 or keypoints.shape[1] != 3 or confidence.shape != keypoints.shape[:1]:
                raise DataError(f"{where}: 'keypoint' has shape {keypoints.shape} and "
                                f"'keypoint_confidence' {confidence.shape}; expected (K, 3) and (K,)")
            track = tracks.setdefault(int(body["id"]), {"keypoints": [], "confidence": [], "times": []})
            track["keypoints"].append(keypoints)
            track["confidence"].append(confidence)
            track["times"].append(timestamp)
    if not tracks:
        raise DataError(f"{str(path)!r} holds no tracked bodies (no entry with a non-empty "
                        "'body_list' of a ZED body-tracking export)")
    if fps is None:
        try:
            unique = np.unique(np.array(times, dtype=np.int64))
            fps = median_rate((unique - unique[0]) * 1e-9)
        except ValueError as error:
            raise DataError(f"{str(path)!r}: {error}") from error
    sequences = {}
    for person, track in sorted(tracks.items()):
        counts = {len(keypoints) for keypoints in track["keypoints"]}
        if len(counts) > 1:
            raise DataError(f"{str(path)!r}: person {person} has frames of {sorted(counts)} "
                            "keypoints; one recording has one body format")
        order = np.argsort(track["times"], kind="stable")
        pieces, _ = zed_to_h36m(
            np.stack(track["keypoints"])[order], np.stack(track["confidence"])[order],
            np.array(track["times"], dtype=np.int64)[order], fps=fps, units=units,
            coordinate_system=coordinate_system, confidence_threshold=confidence_threshold,
            max_gap_seconds=max_gap_seconds, name=f"{str(path)!r}, person {person}")
        for number, piece in enumerate(pieces, start=1):
            sequences[f"{subject}/{path.stem} person{person} {number}"] = piece
    return sequences, fps


def _entry_timestamp(path: Path, key: str, entry: dict) -> int:
    """The entry's ``timestamp`` in nanoseconds, else its key in milliseconds."""
    value = entry.get("timestamp")
    try:
        return int(value) if value is not None else int(key) * 1_000_000
    except (TypeError, ValueError):
        raise DataError(f"{str(path)!r}, entry {key!r}: no 'timestamp' in nanoseconds, and the "
                        "key is not a time in milliseconds") from None
