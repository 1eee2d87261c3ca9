"""The ZED SDK body-tracking reader: keypoint formats, units, axes, missing keypoints, time and
the JSON of the SDK's export samples, checked against poses of the synthetic generator that
the tests turn into ZED keypoints themselves."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dmmgan.cli import main
from dmmgan.data import DataError, UpAxisWarning, load_archive
from dmmgan.missing import MissingJointsWarning
from dmmgan.readers.zed import (BODY_FORMATS, COORDINATE_SYSTEMS, UNITS, read_zed_json,
                                to_metres_z_up, zed_to_h36m)
from dmmgan.skeleton import H36M_17
from dmmgan.synthetic import generate_synthetic_archive

J = {name: index for index, name in enumerate(H36M_17.joint_names)}
DERIVED = {"BODY_18": ("Hip", "Spine", "Head"), "BODY_34": ("Spine", "Head"), "BODY_38": ("Head",)}

# Each system's axes as words (the SDK's documentation), in dmmgan's x right, y forward, z up.
WORDS = {"right": (1, 0, 0), "left": (-1, 0, 0), "forward": (0, 1, 0), "backward": (0, -1, 0),
         "up": (0, 0, 1), "down": (0, 0, -1)}
AXES = {
    "IMAGE": ("right", "down", "forward"),
    "LEFT_HANDED_Y_UP": ("right", "up", "forward"),
    "RIGHT_HANDED_Y_UP": ("right", "up", "backward"),
    "RIGHT_HANDED_Z_UP": ("right", "forward", "up"),
    "LEFT_HANDED_Z_UP": ("forward", "right", "up"),
    "RIGHT_HANDED_Z_UP_X_FWD": ("forward", "left", "up"),
}


def walk(fps: float = 30.0, frames: int = 60) -> np.ndarray:
    """A synthetic walk ``(T, 17, 3)`` in metres, z up, at ``fps``."""
    archive = generate_synthetic_archive(subjects=("S1",), sequences_per_subject=1,
                                         frames=frames, fps=fps)
    return archive["S1/Walking 1"].astype(np.float64)


def zed_keypoints(joints: np.ndarray, body_format: str) -> np.ndarray:
    """Plausible ZED keypoints ``(T, K, 3)`` (metres, dmmgan's axes) of H36M_17 ``joints``: the
    joints a format has are copied; the spine, ears, eyes and the rest are placed on the body
    as a person's are, not by inverting the reader's derivations."""
    hip, thorax, nose, head = (joints[:, J[name]] for name in ("Hip", "Thorax", "Nose", "Head"))
    across = joints[:, J["LShoulder"]] - joints[:, J["RShoulder"]]
    across /= np.linalg.norm(across, axis=-1, keepdims=True)
    back = thorax - nose
    back[:, 2] = 0
    back /= np.linalg.norm(back, axis=-1, keepdims=True)
    ears = thorax + 0.6 * (head - thorax) + 0.02 * back
    parts = {
        "PELVIS": hip, "NECK": thorax, "NOSE": nose,
        "NAVAL_SPINE": hip + (thorax - hip) / 3, "CHEST_SPINE": hip + 2 * (thorax - hip) / 3,
        "SPINE_1": (hip + joints[:, J["Spine"]]) / 2, "SPINE_2": joints[:, J["Spine"]],
        "SPINE_3": (joints[:, J["Spine"]] + thorax) / 2,
        "LEFT_EAR": ears + 0.075 * across, "RIGHT_EAR": ears - 0.075 * across,
        "LEFT_EYE": nose + 0.03 * across, "RIGHT_EYE": nose - 0.03 * across,
    }
    for side, letter in (("LEFT", "L"), ("RIGHT", "R")):
        parts |= {f"{side}_HIP": joints[:, J[f"{letter}Hip"]], f"{side}_KNEE": joints[:, J[f"{letter}Knee"]],
                  f"{side}_ANKLE": joints[:, J[f"{letter}Foot"]],
                  f"{side}_SHOULDER": joints[:, J[f"{letter}Shoulder"]],
                  f"{side}_ELBOW": joints[:, J[f"{letter}Elbow"]],
                  f"{side}_WRIST": joints[:, J[f"{letter}Wrist"]]}
    far = hip + 10.0  # hands, feet, clavicles, HEAD: unused; misread, they would show
    return np.stack([parts.get(name, far) for name in BODY_FORMATS[body_format].keypoints], axis=1)


def to_zed_frame(metres: np.ndarray, coordinate_system: str, units: str) -> np.ndarray:
    """dmmgan's metres, x right, y forward, z up -> the ZED system's coordinates in ``units``."""
    directions = np.array([WORDS[word] for word in AXES[coordinate_system]], dtype=np.float64)
    return metres @ directions.T / UNITS[units]


def joint_errors(result: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per joint, the largest distance (metres) over the frames, ``(17,)``."""
    return np.linalg.norm(result - truth, axis=-1).max(0)


@pytest.mark.parametrize("body_format", list(BODY_FORMATS))
@pytest.mark.parametrize("coordinate_system", list(AXES))
def test_each_format_and_coordinate_system_gives_back_the_joints(body_format, coordinate_system):
    truth = walk()
    keypoints = to_zed_frame(zed_keypoints(truth, body_format), coordinate_system, "MILLIMETER")
    (joints,), fps = zed_to_h36m(keypoints, fps=30.0, coordinate_system=coordinate_system)
    assert fps == 30.0 and joints.shape == truth.shape
    distances = np.linalg.norm(joints - truth, axis=-1)  # (T, 17)
    for name in H36M_17.joint_names:
        largest, mean = distances[:, J[name]].max(), distances[:, J[name]].mean()
        if name in DERIVED[body_format]:  # estimates: the spine bends, heads differ
            assert largest < 0.1 and mean < 0.06, (name, largest, mean)
        else:
            assert largest < 1e-6, (name, largest)
    assert distances[:, J["Head"]].min() > 1e-3  # derived, not copied: the test's ears are its own


def test_conversions_worked_by_hand():
    point = np.array([1.0, 2.0, 3.0])
    assert np.allclose(to_metres_z_up(10 * point), [0.01, 0.03, -0.02])  # IMAGE, millimetres
    by_hand = {"IMAGE": [1, 3, -2], "LEFT_HANDED_Y_UP": [1, 3, 2], "RIGHT_HANDED_Y_UP": [1, -3, 2],
               "RIGHT_HANDED_Z_UP": [1, 2, 3], "LEFT_HANDED_Z_UP": [2, 1, 3],
               "RIGHT_HANDED_Z_UP_X_FWD": [-2, 1, 3]}
    for system, expected in by_hand.items():
        assert np.allclose(to_metres_z_up(point, units="METER", coordinate_system=system), expected)
    assert np.allclose(to_metres_z_up(point, units="INCH", coordinate_system="RIGHT_HANDED_Z_UP"),
                       point * 0.0254)
    assert np.allclose(to_metres_z_up(point, units="FOOT", coordinate_system="RIGHT_HANDED_Z_UP"),
                       point * 0.3048)
    with pytest.raises(ValueError, match="unknown ZED units 'MILES'; valid: MILLIMETER, CENTIMETER"):
        to_metres_z_up(point, units="MILES")


def test_left_handed_systems_reverse_one_axis_and_right_handed_ones_rotate():
    for system, matrix in COORDINATE_SYSTEMS.items():
        assert np.allclose(matrix @ matrix.T, np.eye(3))
        assert round(np.linalg.det(matrix)) == (-1 if system.startswith("LEFT") else 1), system


def test_missing_and_low_confidence_keypoints_are_filled():
    truth = walk()
    keypoints = to_zed_frame(zed_keypoints(truth, "BODY_34"), "IMAGE", "MILLIMETER")
    confidence = np.full(keypoints.shape[:2], 90.0)
    elbow, knee, wrist = (BODY_FORMATS["BODY_34"].keypoints.index(name)
                          for name in ("LEFT_ELBOW", "RIGHT_KNEE", "RIGHT_WRIST"))
    keypoints[20:23, elbow] = 5000.0  # wrong, and flagged by its low confidence
    confidence[20:23, elbow] = 10.0
    keypoints[30, knee] = np.nan  # undetected, as the SDK marks it
    keypoints[40, wrist] = 0.0  # all zeros: missing
    with pytest.warns(MissingJointsWarning, match="filled 5 missing joint positions"):
        (joints,), _ = zed_to_h36m(keypoints, confidence, fps=30.0, confidence_threshold=50)
    errors = joint_errors(joints, truth)
    assert errors[J["LElbow"]] < 0.03 and errors[J["RKnee"]] < 0.03 and errors[J["RWrist"]] < 0.03
    with pytest.warns(MissingJointsWarning, match="filled 2 missing"):
        (unfiltered,), _ = zed_to_h36m(keypoints, confidence, fps=30.0, confidence_threshold=0)
    assert joint_errors(unfiltered, truth)[J["LElbow"]] > 1.0  # the threshold did the work


def test_frames_with_most_joints_missing_are_dropped_and_gaps_split_tracks():
    truth = walk()
    keypoints = to_zed_frame(zed_keypoints(truth, "BODY_38"), "IMAGE", "MILLIMETER")
    keypoints[10:12] = np.nan  # two frames unseen: bridged
    step = 33_333_333
    timestamps = 1_700_000_000_000_000_000 + np.arange(60, dtype=np.int64) * step
    timestamps[40:] += 30 * step  # the person is out of sight for a second
    with pytest.warns(MissingJointsWarning, match="dropped 2 frames"):
        pieces, fps = zed_to_h36m(keypoints, timestamps=timestamps)
    assert fps == 30.0 and [len(piece) for piece in pieces] == [40, 20]
    assert joint_errors(pieces[0], truth[:40])[J["Hip"]] < 0.01
    assert np.allclose(pieces[1], truth[40:], atol=0.07)


def test_jittery_timestamps_are_resampled_onto_a_uniform_grid():
    fine = walk(fps=300.0, frames=600)  # 2 s at 300 Hz; every 10th frame is on the 30 Hz grid
    rng = np.random.default_rng(0)
    index = np.clip(np.arange(0, 600, 10) + rng.integers(-1, 2, 60), 0, 599)
    index[0] = 0  # the grid starts at the first frame
    timestamps = np.round(index / 300.0 * 1e9).astype(np.int64)
    keypoints = to_zed_frame(zed_keypoints(fine[index], "BODY_38"), "IMAGE", "MILLIMETER")
    (joints,), fps = zed_to_h36m(keypoints, timestamps=timestamps)
    grid = np.arange(0, index[-1] + 1, 10)
    assert fps == 30.0 and len(joints) == len(grid)
    assert joint_errors(joints, fine[grid])[J["Hip"]] < 0.005


def test_wrong_units_and_axes_are_pointed_out():
    keypoints = to_zed_frame(zed_keypoints(walk(), "BODY_18"), "IMAGE", "METER")
    with pytest.raises(DataError, match=r"look like METER \(units='METER', --units METER\)"):
        zed_to_h36m(keypoints, fps=30.0)  # read as millimetres
    with pytest.warns(UpAxisWarning, match=r"coordinate system RIGHT_HANDED_Y_UP.*upright in IMAGE\)"):
        zed_to_h36m(keypoints, fps=30.0, units="METER", coordinate_system="RIGHT_HANDED_Y_UP")
    with pytest.raises(DataError, match="20 keypoints is no ZED body format; expected 18 "):
        zed_to_h36m(np.ones((3, 20, 3)), fps=30.0)


def _body(person: int, keypoints: np.ndarray, state, null: bool) -> dict:
    """One ``body_list`` entry as the SDK's export samples write it (the C++ one writes NaN as
    null, the Python one as NaN)."""
    points = [[None if null and math.isnan(v) else float(v) for v in point] for point in keypoints]
    return {"id": person, "unique_object_id": f"uuid-{person}", "tracking_state": state,
            "action_state": "IDLE", "confidence": 80.0, "position": points[0],
            "keypoint": points, "keypoint_confidence": [90.0] * len(points)}


def write_export(path, people: dict[int, np.ndarray], *, start_ns: int = 1_680_100_601_285_169_401,
                 null: bool = False) -> None:
    """A JSON file like the SDK's body-tracking export: one entry per frame at 30 Hz, keyed by
    milliseconds, with the first entry empty as in the samples."""
    export = {"0": {"is_new": False, "is_tracked": False, "timestamp": 0}}
    frames = max(len(keypoints) for keypoints in people.values())
    for frame in range(frames):
        timestamp = start_ns + frame * 33_333_333
        bodies = [_body(person, keypoints[frame], "OK" if person % 2 == 0 else 1, null)
                  for person, keypoints in people.items() if frame < len(keypoints)]
        export[str(timestamp // 1_000_000)] = {"is_new": frame == 0, "is_tracked": True,
                                               "timestamp": timestamp, "body_list": bodies}
    path.write_text(json.dumps(export, indent=1))


@pytest.mark.parametrize("null", [False, True])
def test_the_json_export_end_to_end(tmp_path, capsys, null):
    first, second = walk(frames=60), walk(frames=45) + np.array([2.0, 1.0, 0.0])
    system, units = "RIGHT_HANDED_Y_UP", "METER"  # what the export samples set
    people = {0: to_zed_frame(zed_keypoints(first, "BODY_38"), system, units),
              3: to_zed_frame(zed_keypoints(second, "BODY_38"), system, units)}
    people[3][5, 2] = np.nan  # undetected keypoints: SPINE_2 (the Spine) ...
    people[3][7, 16] = np.nan  # ... and LEFT_WRIST, filled
    people[0][50:] = np.nan  # person 0 leaves: frames of nothing are dropped
    path = tmp_path / "bodies.json"
    write_export(path, people, null=null)

    with pytest.warns(MissingJointsWarning):
        archive = load_archive(path, units=units, coordinate_system=system)
    assert archive.fps == 30.0 and archive.subjects == ["S9"]
    assert list(archive.sequences) == ["S9/bodies person0 1", "S9/bodies person3 1"]
    assert archive.sequences["S9/bodies person0 1"].shape == (50, 17, 3)
    for key, truth in (("S9/bodies person0 1", first[:50]), ("S9/bodies person3 1", second)):
        errors = joint_errors(archive.sequences[key], truth)
        assert errors[J["LWrist"]] < 0.03 and errors[J["Hip"]] < 1e-5, key

    with pytest.warns(MissingJointsWarning):
        main(["data", "info", str(path), "--units", units, "--coordinate-system", system])
    out = capsys.readouterr().out
    assert "95 at 30 Hz" in out and "in 2 sequences" in out and "subjects:  S9" in out
    with pytest.warns(MissingJointsWarning):
        sequences, fps = read_zed_json(path, units=units, coordinate_system=system, fps=50.0,
                                       subject="S11")
    assert fps == 50.0 and len(sequences["S11/bodies person3 1"]) == 74  # 44 / 30 s at 50 Hz


def test_json_errors_say_what_was_expected(tmp_path):
    path = tmp_path / "bodies.json"
    path.write_text("[1, 2]")
    with pytest.raises(DataError, match="holds a JSON list; a ZED body-tracking export"):
        load_archive(path)
    path.write_text(json.dumps({"0": {"timestamp": 0}}))
    with pytest.raises(DataError, match="holds no tracked bodies"):
        load_archive(path)
    path.write_text("{not json")
    with pytest.raises(DataError, match="is not readable JSON"):
        load_archive(path)
    with pytest.raises(DataError, match="option.s. units do not apply to 'synthetic', which takes no options"):
        load_archive("synthetic", units="METER")
    with pytest.raises(DataError, match="option.s. unit do not apply to .*, which takes subject, units,"):
        load_archive(path, unit="METER")


def test_timestamps_must_increase():
    keypoints = to_zed_frame(zed_keypoints(walk(frames=4), "BODY_38"), "IMAGE", "MILLIMETER")
    timestamps = np.array([10, 20, 15, 30], dtype=np.uint64) * 10**6  # pyzed's are unsigned
    with pytest.raises(DataError, match="timestamps must increase strictly, but frame 2 is not"):
        zed_to_h36m(keypoints, timestamps=timestamps)
    with pytest.raises(DataError, match="without timestamps, give the frame rate fps"):
        zed_to_h36m(keypoints)
