"""How fast each subject moves: the mean change of the pose and of the hip from one frame to
the next, at the protocol's rate, and how far each moves over a prediction's horizon.

    .venv/bin/python benchmarks/subject_speeds.py --data path/to/h36m.npz [--protocol dmmgan]

For every sequence, subsampled to the protocol's rate (phase 0), the 48-D hip-relative pose
distance (``dmmgan.representation.pose_vectors``, metres) and the hip's 3-D distance between
consecutive frames; per subject, their mean and median over all of its frames, and
zero velocity's FDE of the pose and of the hip over the windows that the test split would cut
from that subject (``docs/EVALUATION.md``: a start every ``T_obs`` frames). Prints one JSON
line. Session 32 used it to ask whether new people move at speeds of their own, the case for
``[train] augment_speed``; session 40, whether a held-out training subject (S8) is as hard to
extrapolate as the test subjects.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict

import numpy as np

from dmmgan.data import load_archive, parse_key
from dmmgan.protocols import get_protocol
from dmmgan.representation import pose_vectors
from dmmgan.resample import resample_sequence


def frame_changes(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``joints (T, J, 3)`` -> the pose's and the hip's change from frame to frame, ``(T - 1,)``
    each, metres."""
    pose, hip = pose_vectors(joints), joints[:, 0]
    return (np.linalg.norm(np.diff(pose, axis=0), axis=-1),
            np.linalg.norm(np.diff(hip, axis=0), axis=-1))


def zero_velocity_finals(joints: np.ndarray, observed: int, predicted: int
                         ) -> tuple[np.ndarray, np.ndarray]:
    """``joints (T, J, 3)`` at the model's rate -> zero velocity's final pose and hip errors
    ``(W,)`` each (metres), over the windows starting at ``0, observed, 2 * observed, ...``
    while ``start + observed + predicted < T``."""
    last = np.arange(observed - 1, len(joints) - predicted - 1, observed)  # the last observed
    pose = pose_vectors(joints)
    return (np.linalg.norm(pose[last + predicted] - pose[last], axis=-1),
            np.linalg.norm(joints[last + predicted, 0] - joints[last, 0], axis=-1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--protocol", default="dmmgan")
    args = parser.parse_args()
    archive, protocol = load_archive(args.data), get_protocol(args.protocol)
    pose, hip, final_pose, final_hip = (defaultdict(list) for _ in range(4))
    for key, joints in archive.sequences.items():
        subject = parse_key(key)[0]
        frames = resample_sequence(joints, archive.fps, protocol.source_fps)[::protocol.frame_step]
        if len(frames) < 2:
            continue
        pose_change, hip_change = frame_changes(frames)
        pose[subject].append(pose_change)
        hip[subject].append(hip_change)
        final = zero_velocity_finals(frames, protocol.observed_frames, protocol.predicted_frames)
        final_pose[subject].append(final[0])
        final_hip[subject].append(final[1])
    report = {}
    for subject in sorted(pose):
        p, h = np.concatenate(pose[subject]), np.concatenate(hip[subject])
        report[subject] = {"pose_mean": round(float(p.mean()), 4), "pose_median": round(float(np.median(p)), 4),
                           "hip_mean": round(float(h.mean()), 4), "hip_median": round(float(np.median(h)), 4),
                           "frames": int(len(p)),
                           "zero_velocity_fde": round(float(np.concatenate(final_pose[subject]).mean()), 4),
                           "zero_velocity_fde_hip": round(float(np.concatenate(final_hip[subject]).mean()), 4),
                           "windows": int(sum(len(f) for f in final_pose[subject]))}
    print(json.dumps({"data": args.data, "protocol": protocol.name, "fps": protocol.fps,
                      "subjects": report}))


if __name__ == "__main__":
    main()
