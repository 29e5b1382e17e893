"""Motion cases beyond walks, generated from the shared clips (never tuned on): the sample
kick-and-punch, mirrored, re-timed and turning walks, a kick exaggerated from a walk's
leg swing, a synthetic jump and a spin, on every skeleton family the shared files give
(CMU 31 joints with MotionBuilder names: walk_05_01, and the same skeleton under CMU's ASF
names; Daz/Poser 43 joints: walk_02_01; rotograph's humanoid17).

Every case is ground truth at keyframes: root positions (K, 3) and local joint rotations
(K, J, 4) on a traceable skeleton, keyframe numbers on a 120 fps timeline (the files'
rate), one keyframe every `step` frames. The generators only use the rest pose's geometry
(+Y up, facing +Z, the figure's left at +X, every local rest frame the identity), so they
work on any skeleton in rotograph's frame, not only on these three.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
from mocap_walks import CLIPS, MOCAP
from scipy.interpolate import CubicSpline, PchipInterpolator
from scipy.spatial.transform import Rotation, Slerp

from nodes.anim.bvh import read_bvh
from nodes.anim.motion import euler_to_quats
from nodes.anim.skeleton import Skeleton, humanoid17
from nodes.rotoscope.sample_motions import kick_punch_motion
from nodes.rotoscope.skeleton import traceable_mapping

FPS = 120.0  # the shared files' rate; every case's keyframe numbers are on this timeline
STEP = 12  # frames between keyframes (10 keyframes a second)
FAMILIES = {"walk_05_01": "cmu31", "walk_02_01": "daz43"}


@dataclass(frozen=True, eq=False)
class MotionCase:
    name: str
    family: str  # skeleton family: cmu31, daz43, humanoid17
    kind: str  # walk, mirrored, retimed, turn, kick, jump, spin, kick_punch
    skeleton: Skeleton
    frames: np.ndarray  # (K,) keyframe numbers at FPS
    roots: np.ndarray  # (K, 3) metres
    quats: np.ndarray  # (K, J, 4) local rotations, scipy (x, y, z, w)
    source: str = ""  # the shared clip it was made from ("" for humanoid17's own motion)

    def head(self, n: int) -> MotionCase:
        """The first n keyframes (small clips for fast tests)."""
        return replace(self, frames=self.frames[:n], roots=self.roots[:n], quats=self.quats[:n])


@dataclass(frozen=True, eq=False)
class _Dense:
    """A source clip at every frame (FPS), for re-timing and keyframe sampling."""

    skeleton: Skeleton
    roots: np.ndarray  # (F, 3)
    quats: np.ndarray  # (F, J, 4)


@lru_cache(maxsize=4)
def _source(name: str) -> _Dense:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the files' unit/up guesses are reported, not news
        sk, clip = read_bvh(MOCAP / f"{name}.bvh", scale=CLIPS[name])
    sk, clip, _ = traceable_mapping(sk, clip)
    roots = clip.root.copy()
    # the path centred on the cameras' focal point (as tests/mocap_walks does)
    roots[:, [0, 2]] -= (roots[:, [0, 2]].max(0) + roots[:, [0, 2]].min(0)) / 2
    return _Dense(sk, roots, clip.quats.copy())


def _keyed(name: str, family: str, kind: str, d: _Dense, step: int, source: str = ""
           ) -> MotionCase:
    idx = np.arange(0, len(d.roots), step)
    return MotionCase(name, family, kind, d.skeleton, idx, d.roots[idx], d.quats[idx], source)


# --- left/right ------------------------------------------------------------------

# (pattern, replacement) both ways: Left/Right anywhere, a leading L/R or l/r before a
# capital (CMU's LHipJoint, Daz's lShldr) or, ASF style, before anything (lfemur); a
# candidate counts only if the skeleton has it on the other side (no "rowerback")
_SIDE_SWAPS = ((r"Left", "Right"), (r"Right", "Left"), (r"left", "right"), (r"right", "left"),
               (r"^L(?=[A-Z])", "R"), (r"^R(?=[A-Z])", "L"),
               (r"^l(?=[A-Z])", "r"), (r"^r(?=[A-Z])", "l"),
               (r"^l(?=[a-z])", "r"), (r"^r(?=[a-z])", "l"))  # ASF: lfemur/rfemur


def _partner_names(name: str) -> list[str]:
    others = (re.sub(pat, rep, name, count=1) for pat, rep in _SIDE_SWAPS)
    return [o for o in others if o != name]


def mirror_partners(sk: Skeleton) -> np.ndarray:
    """(J,) index of each joint's left/right partner (itself on the midline), by name:
    Left/Right, left/right, a leading L/R or l/r before a capital (LHipJoint, lShldr).
    A named partner must sit on the other side at rest (the middles of the two links at x
    of opposite sign)."""
    out = np.arange(len(sk))
    # side at rest: the x of the link's middle (CMU's shoulders start together just off
    # the midline; its LHipJoint starts at the root and ends at the left hip)
    x = (sk.rest_positions[:, 0] + sk.rest_tips[:, 0]) / 2
    for i, n in enumerate(sk.names):
        for other in _partner_names(n):
            if other in sk and x[i] * x[sk.index(other)] < 0:
                out[i] = sk.index(other)
                break
    if not np.array_equal(out[out], np.arange(len(sk))):
        raise ValueError(f"{sk.name}: left/right partners are not one-to-one")
    return out


def mirror_quats(quats: np.ndarray, partners: np.ndarray) -> np.ndarray:
    """Local rotations of the motion reflected through the figure's midline (x -> -x):
    M R M with M = diag(-1, 1, 1) is the quaternion (x, -y, -z, w), taken from the
    partner joint (every local rest frame is the identity, so the reflection of a joint's
    rotation is the same formula in every frame)."""
    q = quats[..., partners, :].copy()
    q[..., 1:3] *= -1.0
    return q


def mirrored(case: MotionCase) -> MotionCase:
    roots = case.roots * [-1.0, 1.0, 1.0]
    return replace(case, name=f"{case.name}_mirrored", kind="mirrored", roots=roots,
                   quats=mirror_quats(case.quats, mirror_partners(case.skeleton)))


# --- re-timing -------------------------------------------------------------------

def retimed(name: str, speed: tuple[float, float], step: int = STEP) -> MotionCase:
    """The source walk replayed at a speed going linearly from speed[0] to speed[1] times
    the original, resampled at every output frame (quaternions by Slerp, the root by a
    cubic spline); output frames off the source's grid, so interpolation really happens."""
    d = _source(name)
    F = len(d.roots)
    t_src = np.arange(F) / FPS
    s0, s1 = speed
    dur = t_src[-1]
    # source time s(t) = s0 t + (s1 - s0) t² / (2 T), with T chosen so s(T) = dur
    a = (s1 - s0) / 2
    T = dur / (s0 + a)  # s(T) = (s0 + a) T = dur: the output ends where the source does
    t = np.arange(int(T * FPS) + 1) / FPS
    s = np.clip(s0 * t + a * t ** 2 / T, 0, dur)
    quats = np.empty((len(t),) + d.quats.shape[1:])
    for j in range(d.quats.shape[1]):
        quats[:, j] = Slerp(t_src, Rotation.from_quat(d.quats[:, j]))(s).as_quat()
    roots = CubicSpline(t_src, d.roots, axis=0)(s)
    label = f"x{s0:g}" if s0 == s1 else f"x{s0:g}-{s1:g}"
    return _keyed(f"{name}_{label}", FAMILIES[name], "retimed",
                  _Dense(d.skeleton, roots, quats), step, name)


# --- limbs by rest geometry ---------------------------------------------------------

def leg_joints(sk: Skeleton, side: float) -> tuple[int, int, int]:
    """(hip, knee, ankle) traced joints of the leg on one side (+1 left, -1 right): the
    longest downward link chain below the root whose start is on that side."""
    down = sk.tip_offsets[:, 1] < -0.5 * np.linalg.norm(sk.tip_offsets, axis=1)
    long = np.linalg.norm(sk.tip_offsets, axis=1) >= 0.25
    x = sk.rest_positions[:, 0]
    hips = [i for i in sk.link_indices if down[i] and long[i] and side * x[i] > 0
            and not (down[sk.parents[i]] and long[sk.parents[i]])]
    if not hips:
        raise ValueError(f"{sk.name}: no leg found on side {side:+g}")
    hip = max(hips, key=lambda i: sk.rest_positions[i, 1])
    knee = sk.joints[hip].tip
    ankle = sk.joints[knee].tip if knee is not None else None
    if knee is None or ankle is None:
        raise ValueError(f"{sk.name}: the leg at {sk.names[hip]} has no knee and ankle")
    return hip, knee, ankle


def _arm_joints(sk: Skeleton, side: float) -> int:
    """The upper-arm joint on one side: the highest long link whose start is off the
    midline by more than 10 cm (the shoulder), its tip further out or below."""
    L = np.linalg.norm(sk.tip_offsets, axis=1)
    x = sk.rest_positions[:, 0]
    arms = [i for i in sk.link_indices if L[i] >= 0.2 and side * x[i] > 0.1]
    if not arms:
        raise ValueError(f"{sk.name}: no arm found on side {side:+g}")
    return max(arms, key=lambda i: sk.rest_positions[i, 1])


def _pre_rotate(quats: np.ndarray, joint: int, rotvec: np.ndarray) -> None:
    """Turn a joint's limb by `rotvec` (K, 3) about axes of its parent's frame at the joint."""
    quats[:, joint] = (Rotation.from_rotvec(rotvec) * Rotation.from_quat(quats[:, joint])).as_quat()


# --- kick exaggerated from a walk ---------------------------------------------------

def exaggerated_kick(name: str, side: float = -1.0, factor: float = 2.5, rise: float = 0.10,
                     step: int = STEP) -> MotionCase:
    """A walk's leg swing turned into a kick: around the swing where that hip is most
    flexed, the hip's and knee's rotations from rest are scaled (rotation vector x factor,
    fading in and out over 0.6 s) and the root rises by `rise` metres (a hop)."""
    d = _source(name)
    sk = d.skeleton
    hip, knee, _ = leg_joints(sk, side)
    # forward swing of the foot: the thigh's tip in front of its joint, in the hip frame
    fwd = Rotation.from_quat(d.quats[:, hip]).apply(sk.tip_offsets[hip])[:, 2]
    F = len(d.roots)
    margin = int(0.5 * FPS)
    peak = margin + int(np.argmax(fwd[margin:F - margin]))
    t = (np.arange(F) - peak) / FPS
    bump = np.where(np.abs(t) < 0.3, 0.5 + 0.5 * np.cos(np.pi * t / 0.3), 0.0)
    quats = d.quats.copy()
    for j in (hip, knee):
        rv = Rotation.from_quat(quats[:, j]).as_rotvec()
        quats[:, j] = Rotation.from_rotvec(rv * (1 + (factor - 1) * bump)[:, None]).as_quat()
    roots = d.roots + np.outer(rise * bump, [0.0, 1.0, 0.0])
    label = "right" if side < 0 else "left"
    return _keyed(f"{name}_kick_{label}", FAMILIES[name], "kick",
                  _Dense(sk, roots, quats), step, name)


# --- synthetic jump --------------------------------------------------------------------

# time (s): hip flex, knee flex, ankle flex, arm swing (deg, + = forward/up), root dy (m)
_JUMP_KEYS = np.array([
    [0.00, 0.0, 0.0, 0.0, 0.0, 0.00],
    [0.35, 45.0, 80.0, 25.0, -45.0, -0.18],  # crouch, arms back
    [0.55, -5.0, 2.0, -25.0, 150.0, 0.05],  # take-off: legs extend, arms up
    [0.80, 35.0, 70.0, 0.0, 120.0, 0.40],  # top of the flight, knees tucked
    [1.05, 5.0, 10.0, -15.0, 60.0, 0.02],  # touch-down
    [1.30, 50.0, 90.0, 30.0, 10.0, -0.20],  # landing crouch
    [1.70, 0.0, 0.0, 0.0, 0.0, 0.00],
])


def jump(name: str, step: int = STEP) -> MotionCase:
    """A standing jump on the source's skeleton: its mean standing pose (the walk's
    rotations averaged, heading kept) with crouch, take-off, tucked flight, landing:
    hips/knees/ankles flexed about the figure's left-right axis, both arms swinging, the
    root dropping and rising (PCHIP through the key poses: no overshoot)."""
    d = _source(name)
    sk = d.skeleton
    F = int(_JUMP_KEYS[-1, 0] * FPS) + 1
    t = np.arange(F) / FPS
    curves = PchipInterpolator(_JUMP_KEYS[:, 0], _JUMP_KEYS[:, 1:], axis=0)(t)
    base = np.array([Rotation.from_quat(d.quats[:, j]).mean().as_quat()
                     for j in range(len(sk))])
    quats = np.repeat(base[None], F, axis=0)
    x_axis = np.array([1.0, 0.0, 0.0])
    for side in (1.0, -1.0):
        hip, knee, ankle = leg_joints(sk, side)
        # local rest frames are the identity: -X swings a hanging limb forward
        _pre_rotate(quats, hip, np.outer(-np.deg2rad(curves[:, 0]), x_axis))
        _pre_rotate(quats, knee, np.outer(np.deg2rad(curves[:, 1]), x_axis))
        _pre_rotate(quats, ankle, np.outer(-np.deg2rad(curves[:, 2]), x_axis))
        arm = _arm_joints(sk, side)
        _pre_rotate(quats, arm, np.outer(-np.deg2rad(curves[:, 3]), x_axis))
    roots = np.repeat(d.roots.mean(axis=0)[None], F, axis=0)
    roots[:, 1] += curves[:, 4]
    roots[:, 2] += np.linspace(-0.3, 0.3, F)  # a little forward travel
    return _keyed(f"{name}_jump", FAMILIES[name], "jump", _Dense(sk, roots, quats), step, name)


# --- turning walk and spin ------------------------------------------------------------

def _yawed(quats: np.ndarray, yaw_deg: np.ndarray) -> np.ndarray:
    """Root rotations turned by `yaw_deg` (F,) about the world vertical."""
    out = quats.copy()
    out[:, 0] = (Rotation.from_euler("y", np.asarray(yaw_deg)[:, None], degrees=True)
                 * Rotation.from_quat(quats[:, 0])).as_quat()
    return out


def turning(name: str, degrees: float = 180.0, step: int = STEP) -> MotionCase:
    """The walk bent into an arc: heading and direction of travel turn steadily by
    `degrees` over the clip (each frame's horizontal step rotated by the heading so far,
    the feet planted as in the source, only turned)."""
    d = _source(name)
    F = len(d.roots)
    yaw = np.linspace(0.0, degrees, F)
    steps = np.diff(d.roots, axis=0)
    steps = Rotation.from_euler("y", yaw[1:, None], degrees=True).apply(steps)
    roots = np.vstack([d.roots[:1], d.roots[:1] + np.cumsum(steps, axis=0)])
    roots[:, [0, 2]] -= (roots[:, [0, 2]].max(0) + roots[:, [0, 2]].min(0)) / 2
    return _keyed(f"{name}_turn{degrees:g}", FAMILIES[name], "turn",
                  _Dense(d.skeleton, roots, _yawed(d.quats, yaw)), step, name)


# time (s): turn (deg), hip flex, knee flex of the lifted leg, arm swing (deg)
_SPIN_KEYS = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [0.4, -30.0, 10.0, 20.0, 60.0],  # wind up the other way, arms forward
    [0.7, 60.0, 45.0, 100.0, 80.0],  # push off: the leg lifts (passé)
    [1.3, 400.0, 45.0, 100.0, 80.0],  # a full turn and more
    [1.7, 420.0, 0.0, 0.0, 10.0],  # the leg comes down
    [2.0, 420.0, 0.0, 0.0, 0.0],
])


def spin(name: str, step: int = STEP) -> MotionCase:
    """A pirouette on the source's skeleton: its mean standing pose turning about the
    vertical by more than a full turn in under a second (36° or more between keyframes),
    one leg lifted, arms forward (PCHIP through the key poses)."""
    d = _source(name)
    sk = d.skeleton
    F = int(_SPIN_KEYS[-1, 0] * FPS) + 1
    t = np.arange(F) / FPS
    curves = PchipInterpolator(_SPIN_KEYS[:, 0], _SPIN_KEYS[:, 1:], axis=0)(t)
    base = np.array([Rotation.from_quat(d.quats[:, j]).mean().as_quat()
                     for j in range(len(sk))])
    quats = np.repeat(base[None], F, axis=0)
    x_axis = np.array([1.0, 0.0, 0.0])
    hip, knee, _ = leg_joints(sk, -1.0)
    _pre_rotate(quats, hip, np.outer(-np.deg2rad(curves[:, 1]), x_axis))
    _pre_rotate(quats, knee, np.outer(np.deg2rad(curves[:, 2]), x_axis))
    for side in (1.0, -1.0):
        _pre_rotate(quats, _arm_joints(sk, side), np.outer(-np.deg2rad(curves[:, 3]), x_axis))
    roots = np.repeat(d.roots.mean(axis=0)[None], F, axis=0)
    return _keyed(f"{name}_spin", FAMILIES[name], "spin",
                  _Dense(sk, roots, _yawed(quats, curves[:, 0])), step, name)


# --- the sample kick-and-punch -------------------------------------------------------------

def kick_punch(step: int = STEP // 2, speed: float = 1.0) -> MotionCase:
    """rotograph's sample guard / front kick / jab / cross (nodes.rotoscope.sample_motions)
    on humanoid17, played `speed` times as fast; a keyframe every 6 frames by default, so
    the snap of the kick (0.75 s) is a keyframe at speed 1."""
    sk = humanoid17()
    t = np.arange(int(2.6 / speed * FPS) + 1) / FPS
    root, ch = kick_punch_motion(t * speed, sk)
    d = _Dense(sk, root, euler_to_quats(sk, ch))
    name = "kick_punch" if speed == 1 else f"kick_punch_x{speed:g}"
    return _keyed(name, "humanoid17", "kick_punch", d, step)


# CMU's MotionBuilder-style names -> its ASF names (the same 31-joint skeleton as the
# CMU .asf/.amc files name it): a third naming family for anything that goes by names
ASF_NAMES = {
    "Hips": "root", "LowerBack": "lowerback", "Spine": "upperback", "Spine1": "thorax",
    "Neck": "lowerneck", "Neck1": "upperneck", "Head": "head",
    **{f"{S}{a}": f"{s}{b}" for S, s in (("Left", "l"), ("Right", "r")) for a, b in (
        ("UpLeg", "femur"), ("Leg", "tibia"), ("Foot", "foot"), ("ToeBase", "toes"),
        ("Shoulder", "clavicle"), ("Arm", "humerus"), ("ForeArm", "radius"),
        ("Hand", "wrist"), ("FingerBase", "hand"), ("HandIndex1", "fingers"))},
    "LHipJoint": "lhipjoint", "RHipJoint": "rhipjoint", "LThumb": "lthumb",
    "RThumb": "rthumb",
}


def renamed(case: MotionCase, names: dict[str, str], family: str) -> MotionCase:
    """The case on its skeleton with joints renamed (geometry and motion unchanged)."""
    sk = case.skeleton
    missing = [n for n in sk.names if n not in names]
    if missing:
        raise ValueError(f"{sk.name}: no new name for {missing}")
    joints = tuple(replace(j, name=names[j.name]) for j in sk.joints)
    new = Skeleton(f"{sk.name}_{family}", joints, sk.unit_scale)
    return replace(case, name=f"{case.name}_{family}", family=family, skeleton=new)


def walk(name: str, step: int = STEP) -> MotionCase:
    return _keyed(name, FAMILIES[name], "walk", _source(name), step, name)


@lru_cache(maxsize=2)
def all_cases(quick: bool = False) -> tuple[MotionCase, ...]:
    """Every case (quick: one per kind of motion and family); built once per process."""
    if quick:
        return (kick_punch(), mirrored(walk("walk_02_01")),
                exaggerated_kick("walk_05_01"), jump("walk_02_01"))
    return (walk("walk_05_01"), walk("walk_02_01"),
            kick_punch(), kick_punch(speed=2.0), mirrored(kick_punch()),
            mirrored(walk("walk_05_01")), mirrored(walk("walk_02_01")),
            retimed("walk_05_01", (1.75, 1.75)), retimed("walk_02_01", (1.0, 2.5)),
            exaggerated_kick("walk_05_01", side=-1.0), exaggerated_kick("walk_02_01", side=1.0),
            renamed(exaggerated_kick("walk_05_01", side=1.0), ASF_NAMES, "cmu31_asf"),
            jump("walk_05_01"), jump("walk_02_01"),
            turning("walk_02_01", 180.0), spin("walk_05_01"))
