"""A small procedural walk on humanoid17 for the 2D-rotoscoping and path tests.

The feet follow prescribed ground paths (planted exactly during stance, an arc in swing)
and the legs reach them by two-link IK in the sagittal plane, so every rotation is about
X (planar in the side view). The root advances with a non-constant speed and bobs.
Imported by the other tests (tests/ is on sys.path); its own tests check the walk.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from nodes.anim import Clip, Pose, humanoid17, quats_to_euler, unwrap_degrees
from nodes.anim.trace import TraceKey
from nodes.rotoscope.sample_motions import leg_ik
from nodes.rotoscope.single_view import PLANES

STRIDE = 1.2  # metres per cycle (two steps)
STANCE = 0.6  # fraction of the cycle a foot is planted
THIGH, SHIN = 0.43, 0.42
ANKLE_H = 0.06  # ankle height of a planted flat foot (toe tip on the floor)


def root_forward(phase: np.ndarray, stride: float = STRIDE) -> np.ndarray:
    # Two speed peaks per cycle (one per step): the body falls forward onto each foot.
    return stride * phase + 0.015 * np.sin(4 * np.pi * phase)


def root_height(phase: np.ndarray) -> np.ndarray:
    return 0.82 + 0.015 * np.cos(4 * np.pi * (phase - 0.3))


def foot_track(phase: np.ndarray, offset: float, stride: float) -> tuple[np.ndarray, np.ndarray]:
    """(forward z, ankle height) of a foot whose stance starts at cycle phase `offset`."""
    local = phase - offset
    cycle = np.floor(local)
    tau = local - cycle  # 0..1 within this foot's own cycle
    plant = root_forward(offset + cycle + STANCE / 2, stride)  # under the body mid-stance
    swing = np.clip((tau - STANCE) / (1 - STANCE), 0.0, 1.0)
    ease = 0.5 - 0.5 * np.cos(np.pi * swing)
    z = plant + stride * ease
    lift = np.where(tau > STANCE, 0.08 * np.sin(np.pi * swing), 0.0)
    return z, ANKLE_H + lift


def planted(phase: np.ndarray, offset: float) -> np.ndarray:
    return ((phase - offset) % 1.0) <= STANCE + 1e-9


def leg_angles(hip: np.ndarray, ankle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World X-rotations (thigh, shin) reaching the ankle, knee forward."""
    return leg_ik(hip, ankle, THIGH, SHIN)


def rx(angles: np.ndarray) -> Rotation:
    return Rotation.from_rotvec(np.outer(angles, [1.0, 0.0, 0.0]))


def walk_world(phase: np.ndarray, stride: float = STRIDE) -> tuple[np.ndarray, list[Rotation]]:
    """Root positions (F, 3) and world rotations per joint (list of J Rotations over F)."""
    skel = humanoid17()
    F = len(phase)
    root = np.stack([np.zeros(F), root_height(phase), root_forward(phase, stride)], axis=1)
    ident = Rotation.from_quat(np.tile([0, 0, 0, 1.0], (F, 1)))
    world = [ident] * len(skel)
    for side, offset, sign in (("Left", 0.0, 1.0), ("Right", 0.5, -1.0)):
        hip = root + skel.offsets[skel.index(f"{side}UpLeg")]
        z, h = foot_track(phase, offset, stride)
        ankle = np.stack([hip[:, 0], h, z], axis=1)
        thigh, shin = leg_angles(hip, ankle)
        world[skel.index(f"{side}UpLeg")] = rx(thigh)
        world[skel.index(f"{side}Leg")] = rx(shin)
        world[skel.index(f"{side}Foot")] = ident  # flat foot
        swing = np.radians(20.0) * np.sin(2 * np.pi * (phase - offset)) * -1.0
        down = Rotation.from_euler("z", -90.0 * sign, degrees=True)  # T-pose arm hangs
        arm = rx(swing) * down
        fore = rx(swing - np.radians(15.0)) * down
        world[skel.index(f"{side}Arm")] = arm
        world[skel.index(f"{side}ForeArm")] = fore
        world[skel.index(f"{side}Hand")] = fore
    return root, world


def local_quats(world: list[Rotation]) -> np.ndarray:
    skel = humanoid17()
    F = len(world[0])
    quats = np.empty((F, len(skel), 4))
    for i, j in enumerate(skel.joints):
        rel = world[i] if j.parent < 0 else world[j.parent].inv() * world[i]
        quats[:, i] = rel.as_quat()
    return quats


def walk_clip(cycles: float = 1.0, period: int = 30, fps: float = 30.0,
              stride: float = STRIDE) -> Clip:
    """`cycles` gait cycles of `period` frames, closed: the last frame repeats frame 0's
    pose one stride on."""
    n = int(round(cycles * period))
    phase = np.arange(n + 1) / period
    root, world = walk_world(phase, stride)
    quats = local_quats(world)
    skel = humanoid17()
    return Clip(skel, fps, root, unwrap_degrees(quats_to_euler(skel, quats)))


def walk_poses(frames: np.ndarray, period: int = 30) -> dict[int, Pose]:
    skel = humanoid17()
    phase = np.asarray(frames, float) / period
    root, world = walk_world(phase)
    quats = local_quats(world)
    return {int(f): Pose(skel, int(f), root[n], quats[n]) for n, f in enumerate(frames)}


def side_trace_key(pose: Pose, px_per_m: float = 200.0, centre=(640.0, 360.0),
                   view: str = "side", centred: bool = True) -> TraceKey:
    """Orthographic single-view trace of a pose: joint->tip segments and the root mark.

    The world origin projects to `centre`. `centred`: the figure is drawn centred on the
    page (a keyframe drawing): its forward travel is taken out of the picture."""
    skel = pose.skeleton
    plane = PLANES["side" if view.startswith("side") else "front"]
    pos, tips = pose_points(pose)
    shift = (pose.root @ plane.e_u) * plane.e_u if centred else np.zeros(3)

    def px(p: np.ndarray) -> np.ndarray:
        return np.asarray(centre) + px_per_m * plane.to_pixels(p - shift)

    segs = {n: np.array([px(pos[skel.index(n)]), px(tips[skel.index(n)])]) for n in skel.links}
    return TraceKey(frame=pose.frame, segments={view: segs}, root={view: px(pose.root)})


def pose_points(pose: Pose) -> tuple[np.ndarray, np.ndarray]:
    from nodes.anim import forward_kinematics

    pos, tips = forward_kinematics(pose.skeleton, pose.root[None], pose.quats[None],
                                   with_tips=True)
    return pos[0], tips[0]


# --------------------------------------------------------------------------- tests
def test_walk_plants_feet_and_reaches_them():
    clip = walk_clip(2.0)
    skel = clip.skeleton
    pos, tips = clip.positions(), None
    phase = np.arange(clip.n_frames) / 30
    for side, offset in (("Left", 0.0), ("Right", 0.5)):
        z, h = foot_track(phase, offset, STRIDE)
        ankle = pos[:, skel.index(f"{side}Foot")]
        np.testing.assert_allclose(ankle[:, 2], z, atol=1e-9)  # IK reaches the target
        np.testing.assert_allclose(ankle[:, 1], h, atol=1e-9)
        stance = planted(phase, offset)
        # a planted foot does not move between consecutive stance frames
        both = stance[1:] & stance[:-1]
        assert np.abs(np.diff(ankle[:, 2]))[both].max() < 1e-9
    assert tips is None


def test_walk_cycle_is_closed_and_speed_varies():
    clip = walk_clip(1.0)
    np.testing.assert_allclose(clip.channels[-1], clip.channels[0], atol=1e-6)
    assert abs(clip.root[-1, 2] - clip.root[0, 2] - STRIDE) < 1e-12
    speed = np.diff(clip.root[:, 2])
    assert speed.min() > 0 and speed.max() / speed.min() > 1.2
