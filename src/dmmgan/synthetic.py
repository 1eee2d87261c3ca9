"""Synthetic Human3.6M-like motion: the embedded default dataset.

:func:`generate_synthetic_archive` builds an archive shaped like the real Human3.6M one —
``{"S1/Walking 1": (frames, 17, 3) float32, ...}`` of global joint positions of the
:data:`~dmmgan.skeleton.H36M_17` skeleton, in metres, z up, floor at z = 0, hip near
``(0, 0)`` at frame 0 — so that a fresh machine with no real data can train and test.

How a sequence is made:

- **Bodies.** Every subject has its own rest skeleton: a person about 1.7 m tall scaled by
  0.85–1.15, with a further ±7 % per bone (the same on the left and right). Joint positions
  come from rigid forward kinematics of per-joint rotations, so bone lengths are exactly
  constant over time.
- **Behaviours.** A sequence is a chain of segments of 0.6–2.5 s, each one behaviour drawn at
  random, blended into the next over 0.3 s:

  ``walk`` (straight), ``turn_left`` / ``turn_right`` (walking along a curve), ``stand``,
  ``wave_left`` / ``wave_right`` (raise one arm and wave, then lower it), ``crouch`` (squat
  to pick something up and rise again), ``sit_down``, ``seated`` and ``stand_up``.

  Upright behaviours follow one another freely; after ``sit_down`` only ``seated`` and
  ``stand_up`` can follow, until the person stands up. The next behaviour and its
  parameters (speed, turn rate, duration, pose details) are drawn independently of the
  past, so one observed past has many possible futures.
- **Actions.** Each sequence has an action (``Walking``, ``Waving``, ``Sitting``,
  ``Crouching``, ``Waiting``, ``Mixed``) that only biases how often each behaviour is drawn.
  Sequence ``i`` of a subject gets action ``i % 6`` and trial number ``i // 6 + 1``.
- **Trajectory.** The hip is placed so that the lower foot touches the floor and the
  stance foot (the lower one) stays put, up to a few centimetres from evening out the hip
  speed over a step: walking, turning, sitting down and crouching move the hip over the
  floor as the legs do.

The archive depends only on ``seed`` (and the arguments): the same seed gives bit-identical
arrays; each subject's body and sequences depend on the seed and the subject's name, not
on the other subjects asked for.

>>> from dmmgan.synthetic import generate_synthetic_archive
>>> archive = generate_synthetic_archive(seed=0, subjects=("S1",), sequences_per_subject=2,
...                                      frames=100)
>>> sorted(archive)
['S1/Walking 1', 'S1/Waving 1']
>>> archive["S1/Walking 1"].shape, archive["S1/Walking 1"].dtype
((100, 17, 3), dtype('float32'))
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence

import numpy as np

from dmmgan.skeleton import H36M_17

SYNTHETIC_SUBJECTS = ("S1", "S5", "S6", "S7", "S8", "S9", "S11")

# Rest pose of a 1.7 m person: each joint's offset (metres) from its parent, in the body
# frame x forward, y left, z up, arms hanging down. (17, 3), H36M_17 order.
_REST_OFFSETS = np.array(
    [
        [0.0, 0.0, 0.0],  # Hip (root)
        [0.0, -0.13, 0.0],  # RHip
        [0.0, 0.0, -0.45],  # RKnee
        [0.0, 0.0, -0.44],  # RFoot (ankle)
        [0.0, 0.13, 0.0],  # LHip
        [0.0, 0.0, -0.45],  # LKnee
        [0.0, 0.0, -0.44],  # LFoot (ankle)
        [0.0, 0.0, 0.23],  # Spine
        [0.0, 0.0, 0.25],  # Thorax
        [0.08, 0.0, 0.11],  # Nose
        [-0.03, 0.0, 0.12],  # Head
        [0.0, 0.16, -0.02],  # LShoulder
        [0.0, 0.0, -0.28],  # LElbow
        [0.0, 0.0, -0.25],  # LWrist
        [0.0, -0.16, -0.02],  # RShoulder
        [0.0, 0.0, -0.28],  # RElbow
        [0.0, 0.0, -0.25],  # RWrist
    ]
)
_ANKLE_HEIGHT = 0.05  # metres between the floor and the ankle ("foot") joint of a foot on it
_STANCE_SOFTNESS = 0.003  # metres: how sharply the lower foot is chosen as the stance foot
_HIP_SMOOTHING_SECONDS = 0.2  # window evening out the hip speed over a step
_BLEND_SECONDS = 0.3
_SEGMENT_SECONDS = (0.6, 2.5)

# Degrees of freedom: (name, joint, Euler axis (0: x, 1: y, 2: z), sign). A joint's rotation
# moves its children; positive values are anatomical: flexion brings a limb forward (the
# knee bends backward), abduction moves it away from the body, spine pitch bends forward.
_DOFS = (
    ("pelvis_yaw", 0, 2, 1.0),
    ("spine_pitch", 7, 1, 1.0),
    ("spine_yaw", 7, 2, 1.0),
    ("head_pitch", 9, 1, 1.0),
    ("r_hip_flex", 1, 1, -1.0),
    ("r_hip_abd", 1, 0, -1.0),
    ("r_knee", 2, 1, 1.0),
    ("l_hip_flex", 4, 1, -1.0),
    ("l_hip_abd", 4, 0, 1.0),
    ("l_knee", 5, 1, 1.0),
    ("l_shoulder_flex", 11, 1, -1.0),
    ("l_shoulder_abd", 11, 0, 1.0),
    ("l_elbow", 12, 1, -1.0),
    ("r_shoulder_flex", 14, 1, -1.0),
    ("r_shoulder_abd", 14, 0, -1.0),
    ("r_elbow", 15, 1, -1.0),
)
_D = len(_DOFS)
_DOF = {name: i for i, (name, *_) in enumerate(_DOFS)}
_DOF_JOINT = np.array([joint for _, joint, _, _ in _DOFS])
_DOF_AXIS = np.array([axis for _, _, axis, _ in _DOFS])
_DOF_SIGN = np.array([sign for *_, sign in _DOFS])

# Control channels, blended between segments: the D posture angles, then these.
_GAIT, _GAIT_FREQ, _YAW_RATE, _WAVE_LEFT, _WAVE_RIGHT = range(_D, _D + 5)
_NUM_CONTROLS = _D + 5


def _pose(**angles: float) -> np.ndarray:
    """A posture ``(D,)`` from named angles in radians (the others 0)."""
    pose = np.zeros(_D)
    for name, value in angles.items():
        pose[_DOF[name]] = value
    return pose


def _fourier_fit(keys: Sequence[tuple[float, float]], harmonics: int = 5) -> np.ndarray:
    """Complex Fourier coefficients ``(harmonics + 1,)`` of the smoothed period-1 curve
    through ``(phase, value)`` keys."""
    phase = np.arange(256) / 256
    key_phase, key_value = np.array(keys).T
    samples = np.interp(phase, key_phase, key_value, period=1.0)
    return np.fft.rfft(samples)[: harmonics + 1] / len(phase)


_STAND = _pose(r_knee=0.05, l_knee=0.05, l_shoulder_abd=0.12, r_shoulder_abd=0.12, l_elbow=0.15,
               r_elbow=0.15)
_SIT = _pose(
    spine_pitch=0.1, r_hip_flex=1.5, l_hip_flex=1.5, r_hip_abd=0.12, l_hip_abd=0.12,
    r_knee=1.45, l_knee=1.45, l_shoulder_flex=0.35, r_shoulder_flex=0.35,
    l_shoulder_abd=0.15, r_shoulder_abd=0.15, l_elbow=0.9, r_elbow=0.9,
)
_CROUCH = _pose(
    spine_pitch=0.55, head_pitch=0.3, r_hip_flex=1.7, l_hip_flex=1.7, r_hip_abd=0.2,
    l_hip_abd=0.2, r_knee=2.3, l_knee=2.3, l_shoulder_flex=1.0, r_shoulder_flex=1.0,
    l_shoulder_abd=0.15, r_shoulder_abd=0.15, l_elbow=0.2, r_elbow=0.2,
)
# Walking: hip flexion and knee flexion over one gait cycle of the right leg (the left leg
# is half a cycle later), keyed at (cycle fraction, radians), 0 = heel strike. The foot
# swings forward above the floor and the lower foot is always the one moving backward.
_HIP_CURVE = _fourier_fit(((0.0, 0.4), (0.5, -0.2), (0.58, -0.22), (0.9, 0.45)))
_KNEE_CURVE = _fourier_fit(
    ((0.0, 0.05), (0.12, 0.15), (0.45, 0.1), (0.62, 0.7), (0.74, 1.05), (0.97, 0.03))
)
_WAVE_POSE = {
    "wave_left": _STAND + _pose(l_shoulder_abd=2.4, l_shoulder_flex=-0.3, l_elbow=0.4),
    "wave_right": _STAND + _pose(r_shoulder_abd=2.4, r_shoulder_flex=-0.3, r_elbow=0.4),
}

_BEHAVIOURS = (
    "walk", "turn_left", "turn_right", "stand", "wave_left", "wave_right", "crouch",
    "sit_down", "seated", "stand_up",
)
_SEATED_BEHAVIOURS = np.array([name in ("seated", "stand_up") for name in _BEHAVIOURS])
# How often each action draws each behaviour (relative weights, in _BEHAVIOURS order).
_ACTIONS = {
    #            walk  left right stand wave_l wave_r crouch sit_dn seated stand_up
    "Walking": (6.0, 2.0, 2.0, 1.0, 0.2, 0.2, 0.2, 0.2, 1.0, 2.0),
    "Waving": (1.5, 0.5, 0.5, 2.0, 3.0, 3.0, 0.3, 0.3, 1.0, 1.0),
    "Sitting": (1.0, 0.5, 0.5, 1.0, 0.3, 0.3, 0.3, 3.0, 3.0, 1.0),
    "Crouching": (1.5, 0.7, 0.7, 1.0, 0.3, 0.3, 3.0, 0.3, 1.0, 2.0),
    "Waiting": (1.0, 0.5, 0.5, 4.0, 0.5, 0.5, 0.5, 0.5, 2.0, 1.0),
    "Mixed": (1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0),
}
_ACTION_NAMES = tuple(_ACTIONS)


def generate_synthetic_archive(
    *,
    seed: int = 0,
    subjects: Sequence[str] = SYNTHETIC_SUBJECTS,
    sequences_per_subject: int = 6,
    frames: int = 1500,
    fps: float = 50.0,
) -> dict[str, np.ndarray]:
    """Returns {"S1/Walking 1": (frames, 17, 3) float32, ...} in metres, z up, global coordinates.

    ``seed`` is a non-negative integer. Keys are ``"<subject>/<action> <trial>"``; sequence
    ``i`` of each subject has action ``i % 6`` of (Walking, Waving, Sitting, Crouching,
    Waiting, Mixed) and trial ``i // 6 + 1``.
    """
    if frames < 1 or fps <= 0:
        raise ValueError(f"need frames >= 1 and fps > 0, got frames={frames}, fps={fps}")
    archive = {}
    for subject in subjects:
        subject_key = zlib.crc32(subject.encode())
        offsets = _subject_offsets(np.random.default_rng([seed, subject_key]))
        for index in range(sequences_per_subject):
            action = _ACTION_NAMES[index % len(_ACTION_NAMES)]
            rng = np.random.default_rng([seed, subject_key, index])
            key = f"{subject}/{action} {index // len(_ACTION_NAMES) + 1}"
            archive[key] = _sequence(rng, _ACTIONS[action], offsets, frames, fps)
    return archive


def _subject_offsets(rng: np.random.Generator) -> np.ndarray:
    """One subject's bone offsets ``(17, 3)``: an overall scale and a left/right-symmetric
    factor per bone."""
    factors = rng.uniform(0.93, 1.07, size=H36M_17.num_joints)
    for left, right in H36M_17.symmetry:
        factors[right] = factors[left]
    return _REST_OFFSETS * rng.uniform(0.85, 1.15) * factors[:, None]


def _sequence(
    rng: np.random.Generator, weights: Sequence[float], offsets: np.ndarray, frames: int,
    fps: float,
) -> np.ndarray:
    """Global joint positions ``(frames, 17, 3)`` float32 of one random sequence, drawing
    behaviours with relative ``weights`` (in ``_BEHAVIOURS`` order) on bones ``offsets``."""
    controls = _controls(rng, np.asarray(weights), frames, fps)
    dofs = controls[:, :_D] + _gait(controls, fps) + _wave(controls, fps)
    dofs += _idle(rng, frames, fps)
    heading = rng.uniform(-np.pi, np.pi) + np.cumsum(controls[:, _YAW_RATE]) / fps
    dofs[:, _DOF["pelvis_yaw"]] += heading
    angles = np.zeros((frames, H36M_17.num_joints, 3))
    angles[:, _DOF_JOINT, _DOF_AXIS] = dofs * _DOF_SIGN
    relative = _forward_kinematics(angles, offsets)
    return (relative + _root_trajectory(relative, fps)[:, None, :]).astype(np.float32)


def _controls(rng: np.random.Generator, weights: np.ndarray, frames: int, fps: float) -> np.ndarray:
    """Control channels ``(frames, _NUM_CONTROLS)`` of a chain of random behaviour segments,
    each blended into the next over ``_BLEND_SECONDS``."""
    blend = max(1, round(_BLEND_SECONDS * fps))
    fade_in = _smoothstep(np.arange(blend) / blend)[:, None]
    seated = False
    pieces, tail, total = [], None, 0
    while total < frames:
        allowed = _SEATED_BEHAVIOURS == seated
        probabilities = weights * allowed / (weights * allowed).sum()
        name = _BEHAVIOURS[rng.choice(len(_BEHAVIOURS), p=probabilities)]
        seated = name in ("sit_down", "seated")
        n = max(blend + 1, round(rng.uniform(*_SEGMENT_SECONDS) * fps))
        track = _segment(name, rng, n, n + blend, fps)
        if tail is not None:
            track[:blend] = tail + fade_in * (track[:blend] - tail)
        pieces.append(track[:n])
        tail = track[n:]
        total += n
    return np.concatenate(pieces)[:frames]


def _segment(name: str, rng: np.random.Generator, n: int, length: int, fps: float) -> np.ndarray:
    """Controls ``(length, _NUM_CONTROLS)`` of one behaviour lasting ``n`` frames; the
    ``length - n`` frames after it carry on its end state, for blending into the next one."""
    t = np.arange(length) / fps
    duration = n / fps
    track = np.zeros((length, _NUM_CONTROLS))
    track[:, _GAIT_FREQ] = rng.uniform(0.8, 1.0)  # gait cycles (two steps) per second
    jitter = rng.normal(0.0, 0.04, size=_D)
    start, target, progress = _STAND, _STAND, np.zeros(length)
    if name in ("walk", "turn_left", "turn_right"):
        track[:, _GAIT] = rng.uniform(0.7, 1.1)
        yaw_rates = {"walk": (-0.1, 0.1), "turn_left": (0.5, 1.2), "turn_right": (-1.2, -0.5)}
        track[:, _YAW_RATE] = rng.uniform(*yaw_rates[name])  # rad/s
        start = target = _STAND + _pose(spine_pitch=0.08)
    elif name in ("wave_left", "wave_right"):
        target, progress = _WAVE_POSE[name], _bump(t, duration, 0.4)
        track[:, _WAVE_LEFT if name == "wave_left" else _WAVE_RIGHT] = progress
    elif name == "crouch":
        target, progress = _CROUCH, _bump(t, duration, min(0.7, duration / 3))
    elif name in ("sit_down", "stand_up"):
        start, target = (_STAND, _SIT) if name == "sit_down" else (_SIT, _STAND)
        progress = _smoothstep(t / min(duration, rng.uniform(0.8, 1.2)))
    elif name == "seated":
        start = target = _SIT
    track[:, :_D] = start + progress[:, None] * (target - start) + jitter
    if name in ("sit_down", "stand_up"):  # lean forward while moving between the poses
        track[:, _DOF["spine_pitch"]] += 0.45 * np.sin(np.pi * progress)
    return track


def _smoothstep(x: np.ndarray) -> np.ndarray:
    """Smooth 0 -> 1 ramp of ``x`` clipped to [0, 1]."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _bump(t: np.ndarray, duration: float, ramp: float) -> np.ndarray:
    """Smoothly 0 -> 1 over ``ramp`` seconds, hold, then 1 -> 0 by ``duration`` seconds."""
    return _smoothstep(t / ramp) * _smoothstep((duration - t) / ramp)


def _gait(controls: np.ndarray, fps: float) -> np.ndarray:
    """Walking oscillation of the posture angles ``(T, D)``, scaled by the gait channel."""
    right = np.cumsum(controls[:, _GAIT_FREQ]) / fps  # gait cycles; 0 = right heel strike
    left = right + 0.5
    right_hip, left_hip = _fourier_eval(_HIP_CURVE, right), _fourier_eval(_HIP_CURVE, left)
    gait = np.zeros((len(controls), _D))
    gait[:, _DOF["r_hip_flex"]] = right_hip
    gait[:, _DOF["l_hip_flex"]] = left_hip
    gait[:, _DOF["r_knee"]] = _fourier_eval(_KNEE_CURVE, right)
    gait[:, _DOF["l_knee"]] = _fourier_eval(_KNEE_CURVE, left)
    gait[:, _DOF["r_shoulder_flex"]] = 0.6 * left_hip  # arms swing with the opposite leg
    gait[:, _DOF["l_shoulder_flex"]] = 0.6 * right_hip
    gait[:, _DOF["pelvis_yaw"]] = 0.12 * (right_hip - left_hip)
    gait[:, _DOF["spine_yaw"]] = -0.15 * (right_hip - left_hip)
    return gait * controls[:, _GAIT, None]


def _fourier_eval(coefficients: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """The curve of :func:`_fourier_fit` at ``phase`` (any shape, in cycles)."""
    k = np.arange(len(coefficients))
    terms = np.where(k == 0, 1.0, 2.0) * coefficients * np.exp(2j * np.pi * k * phase[..., None])
    return terms.real.sum(axis=-1)


def _wave(controls: np.ndarray, fps: float) -> np.ndarray:
    """Hand-waving oscillation (about 2 Hz) of the raised arm(s) ``(T, D)``."""
    oscillation = np.sin(2 * np.pi * 2.0 * np.arange(len(controls)) / fps)
    wave = np.zeros((len(controls), _D))
    for side, channel in (("l", _WAVE_LEFT), ("r", _WAVE_RIGHT)):
        wave[:, _DOF[f"{side}_shoulder_abd"]] = 0.3 * oscillation * controls[:, channel]
        wave[:, _DOF[f"{side}_elbow"]] = 0.35 * (1 + oscillation) * controls[:, channel]
    return wave


def _idle(rng: np.random.Generator, frames: int, fps: float) -> np.ndarray:
    """Slow random sway of every posture angle ``(frames, D)``: three sinusoids each."""
    t = np.arange(frames)[:, None, None] / fps
    frequency = rng.uniform(0.1, 0.6, size=(3, _D))
    phase = rng.uniform(0.0, 2 * np.pi, size=(3, _D))
    amplitude = rng.uniform(0.005, 0.03, size=(3, _D))
    return (amplitude * np.sin(2 * np.pi * frequency * t + phase)).sum(axis=1)


def _forward_kinematics(angles: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Joint positions ``(T, J, 3)`` relative to the root from local Euler angles ``(T, J, 3)``
    (about x, y, z; rotation ``Rz @ Ry @ Rx``) and bone offsets ``(J, 3)``."""
    local = _euler_to_matrix(angles)
    positions = np.zeros(angles.shape)
    rotations = [local[:, 0]]
    for joint, parent in enumerate(H36M_17.parents[1:], start=1):
        positions[:, joint] = positions[:, parent] + rotations[parent] @ offsets[joint]
        rotations.append(rotations[parent] @ local[:, joint])
    return positions


def _euler_to_matrix(angles: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` ``Rz @ Ry @ Rx`` from angles ``(..., 3)`` about x, y, z."""
    cx, cy, cz = np.moveaxis(np.cos(angles), -1, 0)
    sx, sy, sz = np.moveaxis(np.sin(angles), -1, 0)
    return np.stack(
        [
            np.stack([cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx], axis=-1),
            np.stack([sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx], axis=-1),
            np.stack([-sy, cy * sx, cy * cx], axis=-1),
        ],
        axis=-2,
    )


def _root_trajectory(relative: np.ndarray, fps: float) -> np.ndarray:
    """Global hip positions ``(T, 3)`` for root-relative joints ``(T, J, 3)``: the lower foot
    rests on the floor and the stance foot (softly, the lower one) does not slide, up to a
    smoothing of the hip speed over ``_HIP_SMOOTHING_SECONDS``; the hip starts at x = y = 0."""
    feet = relative[:, [3, 6]]  # RFoot, LFoot
    right_weight = 0.5 * (1 - np.tanh((feet[:, 0, 2] - feet[:, 1, 2]) / (2 * _STANCE_SOFTNESS)))
    stance_weights = np.stack([right_weight, 1 - right_weight], axis=1)[:, :, None]
    foot_steps = np.diff(feet[:, :, :2], axis=0, prepend=feet[:1, :, :2])
    hip_steps = -(stance_weights * foot_steps).sum(axis=1)
    hip_xy = np.cumsum(_moving_average(hip_steps, _HIP_SMOOTHING_SECONDS * fps), axis=0)
    hip_z = _ANKLE_HEIGHT - feet[:, :, 2].min(axis=1)
    return np.concatenate([hip_xy - hip_xy[0], hip_z[:, None]], axis=1)


def _moving_average(values: np.ndarray, width: float) -> np.ndarray:
    """``values`` ``(T, C)`` smoothed over time by a Hann window about ``width`` frames wide."""
    width = max(1, round(width))
    window = np.hanning(width + 2)[1:-1]
    padded = np.pad(values, ((width // 2, (width - 1) // 2), (0, 0)), mode="edge")
    return np.stack(
        [np.convolve(column, window / window.sum(), mode="valid") for column in padded.T], axis=1
    )
