"""The sample actor's motions on humanoid17: a procedural walk and a kick-and-punch routine.

Both are functions of time so the footage generator can render a camera that started
recording before the sync clock's frame 0. Channels follow docs/design.md §5
"Rotations" (degrees, each joint's 'ZXY' order: columns are Z, X, Y). On humanoid17: a
leg's negative X swings it forward; an arm's Z lowers it from the T-pose (negative for the
left arm) and its Y swings it forward (negative for the left arm, positive for the right).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator
from scipy.spatial.transform import Rotation

from nodes.anim.motion import Clip, euler_to_quats, quats_to_euler, unwrap_degrees
from nodes.anim.skeleton import Skeleton, humanoid17

Z, X, Y = 0, 1, 2  # channel columns of the 'ZXY' order

WALK_PERIOD = 1.0  # seconds per stride (two steps): 24 frames at the sample rate
WALK_SPEED = 0.72  # metres per second along +Z
WALK_START_Z = -1.2  # root z at t = 0


def _channels(skeleton: Skeleton, n: int) -> np.ndarray:
    return np.zeros((n, len(skeleton), 3))


STANCE = 0.6  # fraction of a stride each foot is planted
ANKLE_H = 0.06  # ankle height of a flat foot whose toe touches the floor (humanoid17)


def _root_forward(phase: np.ndarray) -> np.ndarray:
    # Two speed peaks per stride: the body falls forward onto each foot.
    stride = WALK_SPEED * WALK_PERIOD
    return WALK_START_Z + stride * phase + 0.012 * np.sin(4 * np.pi * phase)


def _foot_track(phase: np.ndarray, offset: float) -> tuple[np.ndarray, np.ndarray]:
    """(forward z, ankle height) of a foot whose stance starts at stride phase `offset`:
    planted exactly during stance, an eased arc in swing."""
    stride = WALK_SPEED * WALK_PERIOD
    local = phase - offset
    cycle = np.floor(local)
    tau = local - cycle
    plant = _root_forward(offset + cycle + STANCE / 2)  # under the body at mid-stance
    swing = np.clip((tau - STANCE) / (1 - STANCE), 0.0, 1.0)
    z = plant + stride * (0.5 - 0.5 * np.cos(np.pi * swing))
    lift = np.where(tau > STANCE, 0.07 * np.sin(np.pi * swing), 0.0)
    return z, ANKLE_H + lift


def _rx(angles: np.ndarray) -> Rotation:
    return Rotation.from_rotvec(np.outer(angles, [1.0, 0.0, 0.0]))


def leg_ik(hip: np.ndarray, ankle: np.ndarray, thigh: float, shin: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """World X-rotations (thigh, shin) of a two-link leg reaching the ankle, knee forward."""
    d = ankle - hip
    dist = np.linalg.norm(d[:, 1:], axis=1)
    toward = np.arctan2(-d[:, 2], -d[:, 1])
    a = np.arccos(np.clip((thigh**2 + dist**2 - shin**2) / (2 * thigh * dist), -1, 1))
    b = np.arccos(np.clip((shin**2 + dist**2 - thigh**2) / (2 * shin * dist), -1, 1))
    return toward - a, toward + b


def walk_motion(times: np.ndarray, skeleton: Skeleton | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Root (F, 3) and channels (F, J, 3) of a walk toward +Z at the given times (seconds).

    The upper body swings sinusoidally; the feet are planted exactly during stance and the
    legs reach them by two-link IK, so support-foot methods (V(t), footholds) see real
    contacts rather than sliding feet."""
    sk = skeleton or humanoid17()
    t = np.asarray(times, float)
    phase = t / WALK_PERIOD
    p = 2 * np.pi * phase
    ch = _channels(sk, t.size)
    j = sk.index
    ch[:, j("LeftArm"), Z] = -72.0
    ch[:, j("RightArm"), Z] = 72.0
    ch[:, j("LeftArm"), Y] = 18.0 * np.sin(p)  # arms swing against the legs
    ch[:, j("RightArm"), Y] = 18.0 * np.sin(p)
    ch[:, j("LeftForeArm"), Y] = -12.0 - 8.0 * np.maximum(0.0, -np.sin(p))
    ch[:, j("RightForeArm"), Y] = 12.0 + 8.0 * np.maximum(0.0, np.sin(p))
    ch[:, j("Hips"), Y] = 6.0 * np.sin(p)
    ch[:, j("Hips"), Z] = 2.5 * np.cos(p)
    ch[:, j("Chest"), Y] = -9.0 * np.sin(p)  # counter-twist of the shoulders
    ch[:, j("Spine"), X] = 4.0  # slight forward lean
    ch[:, j("Neck"), X] = -4.0
    root = np.stack([0.02 * np.cos(p), 0.90 + 0.012 * np.cos(4 * np.pi * (phase - 0.3)),
                     _root_forward(phase)], axis=1)
    quats = euler_to_quats(sk, ch)
    hips = Rotation.from_quat(quats[:, j("Hips")])
    for side, offset in (("Left", 0.0), ("Right", 0.5)):
        up, low, foot = j(f"{side}UpLeg"), j(f"{side}Leg"), j(f"{side}Foot")
        hip = root + hips.apply(sk.offsets[up])
        z, h = _foot_track(phase, offset)
        ankle = np.stack([hip[:, 0], h, z], axis=1)
        thigh, shin = leg_ik(hip, ankle, float(np.linalg.norm(sk.offsets[low])),
                              float(np.linalg.norm(sk.offsets[foot])))
        quats[:, up] = (hips.inv() * _rx(thigh)).as_quat()
        quats[:, low] = (_rx(thigh).inv() * _rx(shin)).as_quat()
        quats[:, foot] = _rx(shin).inv().as_quat()  # the foot stays flat
    return root, unwrap_degrees(quats_to_euler(sk, quats))


# Kick-and-punch key poses: time (s) -> {joint: (Z, X, Y)}; root height offset per key.
_GUARD = {"LeftArm": (-62.0, 0.0, -42.0), "LeftForeArm": (0.0, 0.0, -115.0),
          "RightArm": (62.0, 0.0, 42.0), "RightForeArm": (0.0, 0.0, 115.0),
          "LeftUpLeg": (0.0, -8.0, 0.0), "RightUpLeg": (0.0, 10.0, 0.0),
          "LeftLeg": (0.0, 12.0, 0.0), "RightLeg": (0.0, 12.0, 0.0),
          "LeftFoot": (0.0, -4.0, 0.0), "RightFoot": (0.0, -18.0, 0.0),
          "Spine": (0.0, 5.0, 0.0)}


def _key(**changes: tuple[float, float, float]) -> dict[str, tuple[float, float, float]]:
    return {**_GUARD, **changes}


_KICK_PUNCH_KEYS: list[tuple[float, dict, float]] = [
    (0.00, _key(), 0.0),
    (0.30, _key(), -0.02),
    (0.55, _key(RightUpLeg=(0.0, -70.0, 0.0), RightLeg=(0.0, 95.0, 0.0),
                Spine=(0.0, -6.0, 0.0)), 0.0),  # chamber the kick
    (0.75, _key(RightUpLeg=(0.0, -85.0, 0.0), RightLeg=(0.0, 5.0, 0.0),
                RightFoot=(0.0, 30.0, 0.0), Spine=(0.0, -12.0, 0.0)), 0.0),  # snap
    (0.95, _key(RightUpLeg=(0.0, -55.0, 0.0), RightLeg=(0.0, 90.0, 0.0)), 0.0),
    (1.20, _key(), -0.02),
    (1.45, _key(LeftArm=(-5.0, 0.0, -88.0), LeftForeArm=(0.0, 0.0, -3.0),
                Chest=(0.0, 0.0, -25.0), Hips=(0.0, 0.0, -8.0)), -0.03),  # left jab
    (1.65, _key(Chest=(0.0, 0.0, 10.0)), -0.02),
    (1.90, _key(RightArm=(5.0, 0.0, 88.0), RightForeArm=(0.0, 0.0, 3.0),
                Chest=(0.0, 0.0, 30.0), Hips=(0.0, 0.0, 10.0)), -0.03),  # right cross
    (2.20, _key(), -0.01),
    (2.60, _key(), 0.0),
]


def kick_punch_motion(times: np.ndarray, skeleton: Skeleton | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """A guard stance, a right front kick, a left jab and a right cross, in place at the origin."""
    sk = skeleton or humanoid17()
    key_t = np.array([k[0] for k in _KICK_PUNCH_KEYS])
    keys = np.zeros((len(key_t), len(sk), 3))
    for i, (_, pose, _) in enumerate(_KICK_PUNCH_KEYS):
        for name, zxy in pose.items():
            keys[i, sk.index(name)] = zxy
    # PCHIP: passes through every key without overshooting between them.
    t = np.clip(np.asarray(times, float), key_t[0], key_t[-1])
    ch = PchipInterpolator(key_t, keys, axis=0)(t)
    dy = PchipInterpolator(key_t, [k[2] for k in _KICK_PUNCH_KEYS])(t)
    root = np.stack([np.zeros_like(t), 0.92 + dy, np.zeros_like(t)], axis=1)
    return root, ch


def _clip(motion, fps: float, seconds: float, start_frame: int, skeleton: Skeleton | None) -> Clip:
    sk = skeleton or humanoid17()
    frames = np.arange(int(round(fps * seconds))) + start_frame
    root, ch = motion(frames / fps, sk)
    return Clip(sk, float(fps), root, ch)


def walk_clip(fps: float = 24.0, seconds: float = 2.5, start_frame: int = 0,
              skeleton: Skeleton | None = None) -> Clip:
    """The sample walk sampled at `fps`; frame 0 of the clip is `start_frame` of the walk."""
    return _clip(walk_motion, fps, seconds, start_frame, skeleton)


def kick_punch_clip(fps: float = 24.0, seconds: float = 2.5, start_frame: int = 0,
                    skeleton: Skeleton | None = None) -> Clip:
    return _clip(kick_punch_motion, fps, seconds, start_frame, skeleton)


MOTIONS = {"walk": walk_motion, "kick_punch": kick_punch_motion}
