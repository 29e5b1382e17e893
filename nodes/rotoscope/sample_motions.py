"""The sample actor's motions on humanoid17: a procedural walk and a kick-and-punch routine.

Both are functions of time so the footage generator can render a camera that started
recording before the sync clock's frame 0. Channels follow DESIGN §3 (degrees, each joint's
'ZXY' order: columns are Z, X, Y). On humanoid17: a leg's negative X swings it forward; an
arm's Z lowers it from the T-pose (negative for the left arm) and its Y swings it forward
(negative for the left arm, positive for the right).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator

from nodes.anim.motion import Clip
from nodes.anim.skeleton import Skeleton, humanoid17

Z, X, Y = 0, 1, 2  # channel columns of the 'ZXY' order

WALK_PERIOD = 1.0  # seconds per stride (two steps): 24 frames at the sample rate
WALK_SPEED = 0.72  # metres per second along +Z
WALK_START_Z = -1.2  # root z at t = 0


def _channels(skeleton: Skeleton, n: int) -> np.ndarray:
    return np.zeros((n, len(skeleton), 3))


def walk_motion(times: np.ndarray, skeleton: Skeleton | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Root (F, 3) and channels (F, J, 3) of a walk toward +Z at the given times (seconds)."""
    sk = skeleton or humanoid17()
    t = np.asarray(times, float)
    p = 2 * np.pi * t / WALK_PERIOD
    ch = _channels(sk, t.size)
    j = sk.index
    for side, phase in (("Left", 0.0), ("Right", np.pi)):
        q = p + phase
        hip = -16.0 * np.sin(q)
        knee = 6.0 + 38.0 * np.maximum(0.0, np.cos(q)) ** 2  # flexes during the swing
        ch[:, j(f"{side}UpLeg"), X] = hip
        ch[:, j(f"{side}Leg"), X] = knee
        ch[:, j(f"{side}Foot"), X] = -0.7 * (hip + knee)  # keeps the sole near level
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
    root = np.stack([0.025 * np.cos(p),
                     0.93 - 0.018 * np.cos(2 * p),
                     WALK_START_Z + WALK_SPEED * t], axis=1)
    return root, ch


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
