"""BVH files: forward kinematics against hand-computed positions, joint maps (built-in and a
user's TOML), units, up axes, `data convert` / `data info`, and resampling to the protocols."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from dmmgan.cli import main
from dmmgan.data import DataError, UpAxisWarning, load_archive, validate_joints
from dmmgan.protocols import PROTOCOLS
from dmmgan.readers.bvh import (UNITS, UP_AXES, ReferenceFrameWarning, UnitGuessWarning,
                                forward_kinematics, guess_scale, parse_bvh, read_bvh,
                                reference_first_frame, up_rotation)
from dmmgan.readers.joint_maps import load_joint_map, point_along_chain
from dmmgan.skeleton import H36M_17
from dmmgan.windows import SplitConfig, make_windows

CMU_METRES = UNITS["cmu"]
# The file axes of a z-up body point (x left, -y forward, z up) in a y-up file (z forward).
TO_Y_UP = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], dtype=float)

# A body in metres, z up, facing -y with its left towards +x: (name, parent, offset). The
# CMU conversions' names; the root is 0.95 m above the floor at the origin.
CMU_BODY = [
    ("Hips", None, (0, 0, 0)),
    ("LHipJoint", "Hips", (0, 0, 0)), ("LeftUpLeg", "LHipJoint", (0.10, 0, -0.08)),
    ("LeftLeg", "LeftUpLeg", (0, 0, -0.44)), ("LeftFoot", "LeftLeg", (0, 0, -0.42)),
    ("LeftToeBase", "LeftFoot", (0, -0.12, -0.05)), ("LeftToeBase_End", "LeftToeBase", (0, -0.05, 0)),
    ("RHipJoint", "Hips", (0, 0, 0)), ("RightUpLeg", "RHipJoint", (-0.10, 0, -0.08)),
    ("RightLeg", "RightUpLeg", (0, 0, -0.44)), ("RightFoot", "RightLeg", (0, 0, -0.42)),
    ("RightToeBase", "RightFoot", (0, -0.12, -0.05)), ("RightToeBase_End", "RightToeBase", (0, -0.05, 0)),
    ("LowerBack", "Hips", (0, 0, 0)), ("Spine", "LowerBack", (0, 0, 0.10)),
    ("Spine1", "Spine", (0, 0, 0.15)), ("Neck", "Spine1", (0, 0, 0.20)),
    ("Neck1", "Neck", (0, 0, 0.05)), ("Head", "Neck1", (0, 0, 0.05)), ("Head_End", "Head", (0, 0, 0.16)),
    ("LeftShoulder", "Spine1", (0.02, 0, 0.17)), ("LeftArm", "LeftShoulder", (0.15, 0, 0)),
    ("LeftForeArm", "LeftArm", (0.28, 0, 0)), ("LeftHand", "LeftForeArm", (0.25, 0, 0)),
    ("LeftHand_End", "LeftHand", (0.10, 0, 0)),
    ("RightShoulder", "Spine1", (-0.02, 0, 0.17)), ("RightArm", "RightShoulder", (-0.15, 0, 0)),
    ("RightForeArm", "RightArm", (-0.28, 0, 0)), ("RightHand", "RightForeArm", (-0.25, 0, 0)),
    ("RightHand_End", "RightHand", (-0.10, 0, 0)),
]
# Where each H36M joint of CMU_BODY is, from the root, at rest (hand-computed from the offsets).
CMU_REST = {
    "Hip": (0, 0, -0.08), "LHip": (0.10, 0, -0.08), "LKnee": (0.10, 0, -0.52), "LFoot": (0.10, 0, -0.94),
    "RHip": (-0.10, 0, -0.08), "RKnee": (-0.10, 0, -0.52), "RFoot": (-0.10, 0, -0.94),
    # Thorax: Neck1 (CMU's Neck is at the top of the chest, below the shoulder joints).
    # Spine: halfway along Hip (-0.08) .. Thorax (0.50), 0.58 m: 0.21 m up from the root.
    "Spine": (0, 0, 0.21), "Thorax": (0, 0, 0.50),
    # Nose: halfway from the thorax to the head top (0.21 m), a third of that forward (-y).
    "Nose": (0, -0.07, 0.605), "Head": (0, 0, 0.71),
    "LShoulder": (0.17, 0, 0.42), "LElbow": (0.45, 0, 0.42), "LWrist": (0.70, 0, 0.42),
    "RShoulder": (-0.17, 0, 0.42), "RElbow": (-0.45, 0, 0.42), "RWrist": (-0.70, 0, 0.42),
}
ROTATIONS = ("Zrotation", "Xrotation", "Yrotation")


def _one_neck_joint(body: list) -> list:
    """``body`` without Neck1: its Neck 5 cm higher (where Neck1 was), at the thorax."""
    one = []
    for name, parent, offset in body:
        if name == "Neck1":
            continue
        one.append((name, "Neck" if parent == "Neck1" else parent,
                    (0, 0, 0.25) if name == "Neck" else offset))
    return one


def _mixamo_body() -> list:
    """CMU_BODY renamed as Mixamo names it: no hip or lower-back bones, three spine joints."""
    renamed = {"Spine": "Spine1", "Spine1": "Spine2", "LowerBack": "Spine", "Head_End": "HeadTop_End"}
    body = []
    for name, parent, offset in _one_neck_joint(CMU_BODY):
        if name in ("LHipJoint", "RHipJoint"):
            continue
        parent = {"LHipJoint": "Hips", "RHipJoint": "Hips"}.get(parent, parent)
        body.append((f"mixamorig:{renamed.get(name, name)}",
                     parent and f"mixamorig:{renamed.get(parent, parent)}", offset))
    body.append(("mixamorig:HeadTop_End_End", "mixamorig:HeadTop_End", (0, 0, 0.02)))
    return body


def write_bvh(path: Path, body: list, root_positions: np.ndarray, *, unit: float = 1.0,
              y_up: bool = True, fps: float = 120.0, rotations: dict | None = None) -> Path:
    """A BVH file of ``body`` (metres, z up) in ``unit`` metres per unit, y up or z up. The
    root moves along ``root_positions (T, 3)`` (metres, z up); ``rotations[name]`` gives a
    joint's (T, 3) channel values (degrees, in ROTATIONS' order); others stay at rest."""
    axes = TO_Y_UP if y_up else np.eye(3)
    children = {}
    for name, parent, offset in body:
        children.setdefault(parent, []).append((name, offset))
    leaves = {name for name, _, _ in body if name not in children}
    order, lines = [], ["HIERARCHY"]

    def emit(name: str, offset, depth: int) -> None:
        pad = "  " * depth
        file_offset = axes @ np.asarray(offset, dtype=float) / unit
        is_root, is_end = depth == 0, name in leaves and name.endswith("_End")
        lines.append(pad + ("End Site" if is_end else f"{'ROOT' if is_root else 'JOINT'} {name}"))
        lines.append(pad + "{")
        lines.append(pad + "  OFFSET " + " ".join(f"{value:.6f}" for value in file_offset))
        if not is_end:
            channels = (["Xposition", "Yposition", "Zposition"] if is_root else []) + list(ROTATIONS)
            lines.append(pad + f"  CHANNELS {len(channels)} " + " ".join(channels))
            order.append(name)
        for child, child_offset in children.get(name, []):
            emit(child, child_offset, depth + 1)
        lines.append(pad + "}")

    (root, offset), = children[None]
    emit(root, offset, 0)
    frames = len(root_positions)
    columns = []
    for name in order:
        if name == root:
            columns.append(root_positions @ axes.T / unit)
        columns.append((rotations or {}).get(name, np.zeros((frames, 3))))
    motion = np.concatenate(columns, axis=1)
    lines += ["MOTION", f"Frames: {frames}", f"Frame Time: {1 / fps:.6f}"]
    lines += [" ".join(f"{value:.6f}" for value in row) for row in motion]
    path.write_text("\n".join(lines) + "\n")
    return path


def _walk(frames: int, fps: float = 120.0, speed: float = 1.2) -> np.ndarray:
    """Root positions (T, 3): walking forward (-y) at ``speed`` m/s, 0.95 m above the floor."""
    t = np.arange(frames) / fps
    return np.stack([np.zeros_like(t), -speed * t, np.full_like(t, 0.95)], axis=1)


def _expected_rest(root: np.ndarray) -> np.ndarray:
    """(T, 17, 3): CMU_REST carried along ``root (T, 3)``."""
    rest = np.array([CMU_REST[name] for name in H36M_17.joint_names], dtype=float)
    return root[:, None] + rest


# --- forward kinematics ---------------------------------------------------------------------------

TWO_JOINTS = """HIERARCHY
ROOT Root
{{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition {root_rotations}
  JOINT A
  {{
    OFFSET 0 10 0
    CHANNELS {a_channels}
    End Site
    {{
      OFFSET 0 0 5
    }}
  }}
}}
MOTION
Frames: 1
Frame Time: 0.0333333
{values}
"""


@pytest.mark.parametrize("order, expected", [
    # Rz(90) @ Rx(90): (0, 10, 0) -> (0, 0, 10); (0, 0, 5) -> (5, 0, 0).
    ("Zrotation Xrotation Yrotation", [(1, 2, 3), (1, 2, 13), (6, 2, 13)]),
    # Rx(90) @ Rz(90): (0, 10, 0) -> (-10, 0, 0); (0, 0, 5) -> (0, -5, 0).
    ("Xrotation Yrotation Zrotation", [(1, 2, 3), (-9, 2, 3), (-9, -3, 3)]),
])
def test_forward_kinematics_against_hand_computed_positions(tmp_path, order, expected) -> None:
    angles = {"Zrotation": 90, "Xrotation": 90, "Yrotation": 0}
    values = "1 2 3 " + " ".join(str(angles[name]) for name in order.split()) + " 0 0 0"
    path = tmp_path / "two.bvh"
    path.write_text(TWO_JOINTS.format(root_rotations=order, a_channels="3 Zrotation Xrotation Yrotation",
                                      values=values))
    bvh = parse_bvh(path)
    assert bvh.names == ("Root", "A", "A_End") and bvh.parents == (-1, 0, 1) and bvh.fps == 30.0
    np.testing.assert_allclose(forward_kinematics(bvh)[0], expected, atol=1e-9)


def test_position_channels_on_a_child_and_interleaved_channels(tmp_path) -> None:
    # A's Yposition (4) replaces its offset's y; its Xrotation of 90 turns its end site:
    # A = (1, 2, 3) + Rz(90) Rx(90) (0, 4, 0) = (1, 2, 7); end = A + Rz Rx Rx (0, 0, 5) = A + (0, 0, -5).
    path = tmp_path / "positions.bvh"
    path.write_text(TWO_JOINTS.format(root_rotations="Zrotation Xrotation Yrotation",
                                      a_channels="2 Yposition Xrotation",
                                      values="1 2 3 90 90 0 4 90"))
    np.testing.assert_allclose(forward_kinematics(parse_bvh(path))[0],
                               [(1, 2, 3), (1, 2, 7), (1, 2, 2)], atol=1e-9)


def test_malformed_files_name_the_problem(tmp_path) -> None:
    good = TWO_JOINTS.format(root_rotations="Zrotation Xrotation Yrotation",
                             a_channels="3 Zrotation Xrotation Yrotation", values="1 2 3 0 0 0 0 0 0")
    cases = {
        "short.bvh": (good.replace("0 0 0 0 0 0\n", "0 0\n"), r"9 channels \(9 numbers\).*has 5"),
        "channel.bvh": (good.replace("Xposition", "Wposition"), "line 5: unknown channel 'Wposition'"),
        "nomotion.bvh": (good.split("MOTION")[0], "no MOTION section"),
        "braces.bvh": (good.replace("  }\n}\n", "  }\n"), "braces are not closed"),
        "time.bvh": (good.replace("0.0333333", "-1"), "Frame Time a positive"),
    }
    for name, (text, message) in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(DataError, match=message):
            parse_bvh(tmp_path / name)


def test_up_rotations_are_proper_and_turn_the_up_axis_to_z() -> None:
    for up in UP_AXES:
        rotation = up_rotation(up)
        np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(rotation) == pytest.approx(1.0)  # a rotation, not a mirror
        axis = np.zeros(3)
        axis["xyz".index(up[-1])] = -1.0 if up.startswith("-") else 1.0
        np.testing.assert_allclose(rotation @ axis, [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(up_rotation("y") @ [1.0, 2.0, 3.0], [1, -3, 2])  # (x, -z, y)


# --- joint maps ------------------------------------------------------------------------------------


@pytest.mark.parametrize("y_up", [True, False])
def test_a_cmu_file_maps_to_the_17_joints_in_metres_z_up(tmp_path, y_up) -> None:
    root = _walk(30)
    path = write_bvh(tmp_path / "01_01.bvh", CMU_BODY, root, unit=CMU_METRES, y_up=y_up)
    motion = read_bvh(path, units="cmu")
    assert motion.key == "01_01/01_01" and motion.fps == 120.0
    np.testing.assert_allclose(motion.joints, _expected_rest(root), atol=1e-5)
    notes = "\n".join(motion.notes)
    assert f"up axis: {'y' if y_up else 'z'} (found from the body)" in notes
    assert "joint map cmu (picked from the joint names)" in notes and "LKnee=LeftLeg" in notes
    assert "LHip=LeftUpLeg" in notes and "Head=Head_End" in notes and "Thorax=Neck1," in notes
    assert "Hip (midpoint of LHip and RHip)" in notes and "Nose (" in notes and "Spine (" in notes


def test_a_mixamo_file_maps_through_its_prefixed_names(tmp_path) -> None:
    root = _walk(10)
    path = write_bvh(tmp_path / "jump.bvh", _mixamo_body(), root, unit=0.01)
    motion = read_bvh(path, units="cm", subject="S9")
    assert motion.key == "S9/jump"
    np.testing.assert_allclose(motion.joints, _expected_rest(root), atol=1e-5)
    assert "joint map mixamo (picked from the joint names)" in motion.notes[2]
    assert "Head=mixamorig:HeadTop_End" in motion.notes[2] and "Thorax=mixamorig:Neck," in motion.notes[2]


def test_derived_joints_follow_a_bent_knee_and_spine(tmp_path) -> None:
    # In the second frame the knee bends 90 degrees about the file's x axis (the shin turns
    # backwards: +y, z up), and so does the back at the joint Spine (the chest leans forward, -y).
    root = _walk(2)
    rotations = {"LeftLeg": np.array([[0, 0, 0], [0, 90, 0]], dtype=float),
                 "Spine": np.array([[0, 0, 0], [0, 90, 0]], dtype=float)}
    path = write_bvh(tmp_path / "bend.bvh", CMU_BODY, root, unit=CMU_METRES, rotations=rotations)
    joints = read_bvh(path, units="cmu", up="y").joints[1] - root[1]
    names = H36M_17.joint_names
    np.testing.assert_allclose(joints[names.index("LFoot")], [0.10, 0.42, -0.52], atol=1e-5)
    # Spine at 0.10 m up; above it the back lies forward: Spine1 0.15 m, Neck1 0.40 m forward.
    np.testing.assert_allclose(joints[names.index("Thorax")], [0, -0.40, 0.10], atol=1e-5)
    # The chain Hip (-0.08 m) .. Spine (0.10 m) is 0.18 m of its 0.58 m; halfway (0.29 m) is
    # 0.11 m along the forward part, not the straight midpoint of Hip and Thorax (0, -0.2, 0.01).
    np.testing.assert_allclose(joints[names.index("Spine")], [0, -0.11, 0.10], atol=1e-5)


def test_point_along_chain_follows_the_bends() -> None:
    chain = [np.array([[0.0, 0, 0]]), np.array([[0.0, 0, 1]]), np.array([[1.0, 0, 1]])]
    np.testing.assert_allclose(point_along_chain(chain, 0.5), [[0, 0, 1]])
    np.testing.assert_allclose(point_along_chain(chain, 0.75), [[0.5, 0, 1]])
    np.testing.assert_allclose(point_along_chain(chain, 0.25), [[0, 0, 0.5]])


UNREAL_NAMES = {"Hips": "pelvis", "LeftUpLeg": "thigh_l", "LeftLeg": "calf_l", "LeftFoot": "foot_l",
                "RightUpLeg": "thigh_r", "RightLeg": "calf_r", "RightFoot": "foot_r",
                "Spine": "spine_01", "Spine1": "spine_02", "Neck1": "neck_02", "Head": "head",
                "LeftArm": "upperarm_l", "LeftForeArm": "lowerarm_l", "LeftHand": "hand_l",
                "RightArm": "upperarm_r", "RightForeArm": "lowerarm_r", "RightHand": "hand_r"}
USER_MAP = """
spine = ["spine_01", "spine_02", "Neck"]
[joints]
LHip = "thigh_l"
LKnee = "calf_l"
LFoot = "foot_l"
RHip = "thigh_r"
RKnee = "calf_r"
RFoot = "foot_r"
Thorax = "neck_02"
Head = "head_End"
LShoulder = "upperarm_l"
LElbow = "lowerarm_l"
LWrist = "hand_l"
RShoulder = "upperarm_r"
RElbow = "lowerarm_r"
RWrist = "hand_r"
"""


def _renamed(body: list, names: dict[str, str]) -> list:
    """``body`` with its joints renamed by ``names`` (an end site follows its joint)."""
    def rename(name):
        if name is None:
            return None
        joint = name.removesuffix("_End")
        return names.get(joint, joint) + name[len(joint):]
    return [(rename(name), rename(parent), offset) for name, parent, offset in body]


def _renamed_body() -> list:
    return _renamed(CMU_BODY, UNREAL_NAMES)


ASF_NAMES = {"Hips": "root", "LeftUpLeg": "lfemur", "LeftLeg": "ltibia", "LeftFoot": "lfoot",
             "RightUpLeg": "rfemur", "RightLeg": "rtibia", "RightFoot": "rfoot", "Neck": "lowerneck",
             "Neck1": "upperneck",
             "Head": "head", "LeftArm": "lhumerus", "LeftForeArm": "lradius", "LeftHand": "lwrist",
             "RightArm": "rhumerus", "RightForeArm": "rradius", "RightHand": "rwrist"}
# Joint-named: LeftShoulder is the shoulder joint here, the collar bone being LeftCollar.
BIOVISION_NAMES = {"LeftUpLeg": "LeftHip", "LeftLeg": "LeftKnee", "LeftFoot": "LeftAnkle",
                   "RightUpLeg": "RightHip", "RightLeg": "RightKnee", "RightFoot": "RightAnkle",
                   "LeftShoulder": "LeftCollar", "LeftArm": "LeftShoulder", "LeftForeArm": "LeftElbow",
                   "LeftHand": "LeftWrist", "RightShoulder": "RightCollar", "RightArm": "RightShoulder",
                   "RightForeArm": "RightElbow", "RightHand": "RightWrist"}


@pytest.mark.parametrize("body, names, picked", [(CMU_BODY, ASF_NAMES, "cmu-asf"),
                                               (_one_neck_joint(CMU_BODY), BIOVISION_NAMES, "biovision")])
def test_the_other_built_in_maps_are_picked_from_the_names(tmp_path, body, names, picked) -> None:
    root = _walk(3)
    motion = read_bvh(write_bvh(tmp_path / "x.bvh", _renamed(body, names), root, unit=0.01), units="cm")
    assert f"joint map {picked} (picked from the joint names)" in motion.notes[2]
    np.testing.assert_allclose(motion.joints, _expected_rest(root), atol=1e-5)


def test_the_rate_is_a_whole_rate_only_when_the_frame_time_is_one(tmp_path) -> None:
    text = TWO_JOINTS.format(root_rotations="Zrotation Xrotation Yrotation",
                             a_channels="3 Zrotation Xrotation Yrotation", values="1 2 3 0 0 0 0 0 0")
    for written, fps in [("0.008333", 120.0), ("0.016667", 60.0), ("0.04", 25.0), ("0.03", 100 / 3)]:
        (tmp_path / "rate.bvh").write_text(text.replace("0.0333333", written))
        assert parse_bvh(tmp_path / "rate.bvh").fps == pytest.approx(fps, rel=1e-12)


def test_a_users_toml_joint_map(tmp_path) -> None:
    root = _walk(5)
    path = write_bvh(tmp_path / "take.bvh", _renamed_body(), root, unit=0.01)
    (tmp_path / "rig.toml").write_text(USER_MAP)
    motion = read_bvh(path, joint_map=tmp_path / "rig.toml", units="cm")
    np.testing.assert_allclose(motion.joints, _expected_rest(root), atol=1e-5)
    assert f"joint map {tmp_path / 'rig.toml'} (from the file)" in motion.notes[2]
    with pytest.raises(DataError, match="no built-in joint map fits.*--joint-map"):
        read_bvh(path, units="cm")


def test_joint_map_errors_name_the_joint(tmp_path) -> None:
    path = write_bvh(tmp_path / "take.bvh", _renamed_body(), _walk(5), unit=0.01)
    (tmp_path / "typo.toml").write_text(USER_MAP + 'Pelvis = "pelvis"\n')
    with pytest.raises(DataError, match=r"target joint\(s\) \['Pelvis'\].*valid: Hip, RHip"):
        load_joint_map(tmp_path / "typo.toml")
    (tmp_path / "nowrist.toml").write_text(USER_MAP.replace('LWrist = "hand_l"\n', ""))
    with pytest.raises(DataError, match=r"no source for h36m-17 joint\(s\) LWrist"):
        read_bvh(path, joint_map=tmp_path / "nowrist.toml", units="cm")
    (tmp_path / "wrong.toml").write_text(USER_MAP.replace('"hand_l"', '"hand_left"'))
    with pytest.raises(DataError, match="joint 'LWrist' from 'hand_left', which the source does not have"):
        read_bvh(path, joint_map=tmp_path / "wrong.toml", units="cm")
    (tmp_path / "nohead.toml").write_text(USER_MAP.replace('Head = "head_End"\n', ""))
    with pytest.raises(DataError, match="'Nose'.*needs Head"):
        read_bvh(path, joint_map=tmp_path / "nohead.toml", units="cm")
    (tmp_path / "extra.toml").write_text("[joints]\n[options]\n")
    with pytest.raises(DataError, match=r"must have a \[joints\] table"):
        load_joint_map(tmp_path / "extra.toml")


# --- units ----------------------------------------------------------------------------------------


def test_unit_conventions_and_the_height_guess(tmp_path) -> None:
    assert UNITS["cmu"] == pytest.approx(0.0254 / 0.45) and UNITS["inch"] == 0.0254
    assert UNITS["cm"] == 0.01 and UNITS["mm"] == 0.001 and UNITS["m"] == 1.0
    # The body's ankle-to-head-top chain is 1.65 m, about 0.94 of a 1.76 m person.
    for unit, scale in UNITS.items():
        assert guess_scale(1.65 / scale, "x") == (unit, scale)
    with pytest.raises(DataError, match="cannot guess the length unit.*units= or scale="):
        guess_scale(1.65 / 0.2, "x")  # 0.2 m per unit: no convention makes a person of it
    root = _walk(5)
    path = write_bvh(tmp_path / "walk.bvh", CMU_BODY, root, unit=CMU_METRES)
    with pytest.warns(UnitGuessWarning, match=r"guessed as cmu .*1\.76 m tall"):
        guessed = read_bvh(path)
    np.testing.assert_allclose(guessed.joints, _expected_rest(root), atol=1e-5)
    assert "guessed from the body's height (1.76 m)" in guessed.notes[1]
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnitGuessWarning)
        given = read_bvh(path, scale=CMU_METRES)
    np.testing.assert_allclose(given.joints, guessed.joints, atol=1e-9)
    with pytest.raises(ValueError, match="units= or scale=, not both"):
        read_bvh(path, units="cm", scale=0.01)
    with pytest.raises(ValueError, match="unknown units 'feet'; valid: m, cm, mm, inch, cmu"):
        read_bvh(path, units="feet")


# --- the archive, the command line, resampling ----------------------------------------------------


def test_a_reference_pose_in_frame_0_is_dropped_with_a_warning(tmp_path) -> None:
    # The CMU conversions start with a reference pose: here the left arm is swung 80 degrees
    # in frame 0 only (the wrist 0.68 m from where the walk has it), then the body walks.
    root = _walk(40)
    arm = np.zeros((40, 3))
    arm[0, 0] = 80.0
    path = write_bvh(tmp_path / "07_01.bvh", CMU_BODY, root, unit=CMU_METRES,
                     rotations={"LeftArm": arm})
    with pytest.warns(ReferenceFrameWarning, match=r"frame 0 dropped: a reference pose, 0\.68 m"):
        motion = read_bvh(path, units="cmu")
    assert motion.joints.shape == (39, 17, 3)
    np.testing.assert_allclose(motion.joints, _expected_rest(root[1:]), atol=1e-5)
    assert any(note.startswith("frame 0 dropped: a reference pose") for note in motion.notes)
    # The same swing is motion when the arm keeps swinging as fast: every frame is kept.
    arm[::2, 0] = 80.0
    path = write_bvh(tmp_path / "swing.bvh", CMU_BODY, root, unit=CMU_METRES,
                     rotations={"LeftArm": arm})
    with warnings.catch_warnings():
        warnings.simplefilter("error", ReferenceFrameWarning)
        assert read_bvh(path, units="cmu").joints.shape == (40, 17, 3)
    # A first step of 5 cm, as walking at 120 Hz is (or a still body), is not a reference pose.
    still = np.zeros((10, 17, 3))
    assert reference_first_frame(still) is None and reference_first_frame(still[:2]) is None
    still[0, 5, 0] += 0.05
    assert reference_first_frame(still) is None
    still[0, 5, 0] += 0.10
    assert reference_first_frame(still) == pytest.approx((0.15, 0.0))


def test_load_archive_reads_a_bvh_at_its_rate_and_windows_resample_it(tmp_path) -> None:
    fps, seconds = 120.0, 6
    root = _walk(int(fps * seconds), fps=fps)
    path = write_bvh(tmp_path / "walk.bvh", CMU_BODY, root, unit=CMU_METRES, fps=fps)
    archive = load_archive(path, units="cmu", subject="S9")
    assert archive.fps == 120.0 and list(archive.sequences) == ["S9/walk"]
    assert archive.sequences["S9/walk"].shape == (720, 17, 3)
    for protocol in PROTOCOLS.values():
        windows = make_windows(archive, protocol, "test")
        # 720 frames at 120 Hz span 5.99 s: 300 frames at 50 Hz, 360 at 60 Hz (humaneva).
        assert windows.buffer.shape[0] == {50.0: 300, 60.0: 360}[protocol.source_fps] // protocol.frame_step
        # The root walks at 1.2 m/s along -y: at source frame s it is at -1.2 s / source_fps.
        hip = windows.gather()[:, :, 0]  # (W, T, 3)
        times = ((windows.starts[:, None] + np.arange(protocol.window_frames) * protocol.frame_step)
                 / protocol.source_fps)
        np.testing.assert_allclose(hip[..., 1], -1.2 * times, atol=1e-5)
        np.testing.assert_allclose(hip[..., 2], 0.95 - 0.08, atol=1e-5)
    with pytest.raises(DataError, match="at 120 Hz .*not 50 Hz"):
        load_archive(path, units="cmu", fps=50)


def test_a_folder_of_bvh_files(tmp_path) -> None:
    (tmp_path / "sub").mkdir()
    write_bvh(tmp_path / "a.bvh", CMU_BODY, _walk(240), unit=CMU_METRES)
    write_bvh(tmp_path / "sub" / "b.bvh", CMU_BODY, _walk(120, fps=60), unit=CMU_METRES, fps=60)
    archive = load_archive(tmp_path, units="cmu", subject="S1")
    assert archive.fps == 120.0 and sorted(archive.sequences) == ["S1/a", "S1/b"]
    assert len(archive.sequences["S1/b"]) == 239  # 119 / 60 s at 60 Hz, resampled to 120 Hz
    assert "resampled to 120 Hz: the files at 60 Hz" in archive.notes
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError, match="holds no .bvh files"):
        load_archive(tmp_path / "empty")


def test_data_convert_and_info_end_to_end(tmp_path, capsys) -> None:
    path = write_bvh(tmp_path / "my walk 1.bvh", CMU_BODY, _walk(600), unit=CMU_METRES)
    out = tmp_path / "archive.npz"
    with pytest.warns(UnitGuessWarning):
        main(["data", "convert", str(path), "--out", str(out), "--subject", "S9"])
    printed = capsys.readouterr().out
    assert "1 sequences, 600 frames at 120 Hz, 17 joints (h36m-17)" in printed
    assert "units: cmu (0.0564444 m per unit), guessed from the body's height (1.76 m)" in printed
    assert "joint map cmu (picked from the joint names): Hip" not in printed  # Hip is derived
    assert "derived: Hip (midpoint of LHip and RHip)" in printed
    assert f"wrote {out}: 1 sequences, 250 frames at 50 Hz" in printed
    with np.load(out, allow_pickle=False) as archive:
        assert archive.files == ["S9/my walk 1"] and archive["S9/my walk 1"].shape == (250, 17, 3)
    archive = load_archive(out)
    assert archive.fps == 50.0 and archive.skeleton == H36M_17
    with warnings.catch_warnings():
        warnings.simplefilter("error", UpAxisWarning)
        joints = validate_joints("converted", archive.sequences["S9/my walk 1"], H36M_17)
    assert 1.6 < joints[0, :, 2].max() - joints[0, :, 2].min() + 0.08 < 1.9  # a person, z up, metres
    with pytest.raises(SystemExit, match="exists; pass --force"):
        main(["data", "convert", str(path), "--out", str(out), "--units", "cmu"])
    main(["data", "convert", str(path), "--out", str(out), "--units", "cmu", "--fps", "25", "--force"])
    assert "wrote" in capsys.readouterr().out
    assert len(load_archive(out, fps=25).sequences["my walk 1/my walk 1"]) == 125
    main(["data", "info", str(path), "--units", "cmu"])
    printed = capsys.readouterr().out
    assert "frames:    600 at 120 Hz (5.0 s) in 1 sequences" in printed
    assert "read:      units: cmu" in printed
    assert "windows:   none: the subjects my walk 1 are in neither" in printed
    main(["data", "info", str(path), "--units", "cmu", "--subject", "S9"])
    assert "windows:   dmmgan (10 FPS, 5->20, N=10): train 0; val 0; test 5" in capsys.readouterr().out


def test_an_unknown_format_lists_the_supported_ones(tmp_path) -> None:
    path = tmp_path / "walk.c3d"
    path.write_bytes(b"\x02\x50not a zip")
    with pytest.raises(DataError, match="not an .npz archive; supported: .*; BVH motion capture"):
        load_archive(path)
    with pytest.raises(ValueError, match="option.s. units do not apply to 'synthetic'"):
        load_archive("synthetic", units="cm")
    assert SplitConfig().resolved(H36M_17).test_subjects == ("S9", "S11") and math.isclose(UNITS["cmu"], 0.056444, rel_tol=1e-4)
