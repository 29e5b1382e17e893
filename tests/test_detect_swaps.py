"""Left/right swap resolution on synthetic detections: a figure walked through four
calibrated cameras, its landmarks projected exactly, then mislabelled in some views and
frames the way BlazePose does (arms or legs, one view; or every view at once)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from nodes.anim.camera import orbit_camera
from nodes.anim.motion import forward_kinematics
from nodes.anim.rig import CameraRig
from nodes.anim.skeleton import humanoid17
from nodes.rotoscope.detections import (
    ARM_GROUP,
    LEG_GROUP,
    Detections,
    ViewDetections,
    mirror_group,
)
from nodes.rotoscope.lr_swaps import resolve_swaps
from nodes.rotoscope.pose_detector import INDEX

F = 30


def _landmarks_3d() -> np.ndarray:
    """(F, 33, 3) a humanoid17 figure walking toward +Z, arms and legs swinging."""
    sk = humanoid17()
    t = np.arange(F) / 10.0
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (F, len(sk), 1))
    swing = 0.5 * np.sin(2 * np.pi * t)
    for name, sign in (("LeftUpLeg", 1), ("RightUpLeg", -1), ("LeftArm", -1), ("RightArm", 1)):
        axis = "x" if "Leg" in name else "y"
        quats[:, sk.index(name)] = Rotation.from_euler(axis, (sign * swing)[:, None]).as_quat()
    quats[:, sk.index("Hips")] = Rotation.from_euler("y", (0.4 * t)[:, None]).as_quat()  # turns
    root = np.column_stack([np.zeros(F), np.full(F, 0.95), 0.8 * t])
    j, tips = forward_kinematics(sk, root, quats, with_tips=True)
    out = np.zeros((F, 33, 3))
    at = {n: j[:, sk.index(n)] for n in sk.names}
    head = at["Head"]
    fwd = Rotation.from_euler("y", (0.4 * t)[:, None]).apply([0.0, 0.0, 1.0])
    left = Rotation.from_euler("y", (0.4 * t)[:, None]).apply([1.0, 0.0, 0.0])
    for side, s in (("left", "Left"), ("right", "Right")):
        sgn = 1.0 if side == "left" else -1.0
        out[:, INDEX[f"{side}_shoulder"]] = at[f"{s}Arm"]
        out[:, INDEX[f"{side}_elbow"]] = at[f"{s}ForeArm"]
        out[:, INDEX[f"{side}_wrist"]] = at[f"{s}Hand"]
        for f in ("pinky", "index", "thumb"):
            out[:, INDEX[f"{side}_{f}"]] = tips[:, sk.index(f"{s}Hand")]
        out[:, INDEX[f"{side}_hip"]] = at[f"{s}UpLeg"]
        out[:, INDEX[f"{side}_knee"]] = at[f"{s}Leg"]
        out[:, INDEX[f"{side}_ankle"]] = at[f"{s}Foot"]
        out[:, INDEX[f"{side}_heel"]] = at[f"{s}Foot"] - 0.05 * fwd
        out[:, INDEX[f"{side}_foot_index"]] = tips[:, sk.index(f"{s}Foot")]
        for f in ("eye_inner", "eye", "eye_outer"):
            out[:, INDEX[f"{side}_{f}"]] = head + 0.08 * fwd + 0.03 * sgn * left
        out[:, INDEX[f"{side}_ear"]] = head + 0.07 * sgn * left
        out[:, INDEX[f"mouth_{side}"]] = head + 0.08 * fwd - [0, 0.05, 0] + 0.02 * sgn * left
    out[:, INDEX["nose"]] = head + 0.1 * fwd
    return out


def _rig() -> CameraRig:
    cams = tuple(orbit_camera(f"cam{i}", a, 5.0, 0.3, 50.0, (720, 1280), (0.0, 1.0, 1.2))
                 for i, a in enumerate((0, 80, 160, 250)))
    return CameraRig("calibrated", cams)


def _detections(rig: CameraRig, P: np.ndarray) -> Detections:
    views = {}
    rng = np.random.default_rng(3)
    for cam in rig.cameras:
        px = cam.project(P) + rng.normal(0, 1.0, (F, 33, 2))  # a pixel of detector noise
        views[cam.name] = ViewDetections(cam.name, "", cam.size, 60.0, np.arange(F), px,
                                         np.full((F, 33), 0.95))
    return Detections(views)


def _swap(d: Detections, view: str, frames, group) -> Detections:
    v = d.views[view]
    pts = v.points.copy()
    pts[frames] = mirror_group(pts[frames], group)
    return d.with_views({**d.views, view: ViewDetections(v.name, v.source, v.size, v.fps,
                                                         v.frames, pts, v.conf)})


def test_swaps_in_one_view_are_found_across_views():
    rig = _rig()
    clean = _detections(rig, _landmarks_3d())
    bad = _swap(clean, "cam1", [4, 5, 6, 20], ARM_GROUP)
    bad = _swap(bad, "cam3", [10, 11], LEG_GROUP)
    fixed, rep = resolve_swaps(bad, rig)
    assert rep["swaps_fixed"] == 6
    assert rep["per_view"]["cam1"] == {"arms": 4, "legs": 0}
    assert rep["per_view"]["cam3"] == {"arms": 0, "legs": 2}
    for v in rig.names:
        assert np.allclose(fixed.views[v].points, clean.views[v].points)


def test_every_view_swapped_at_once_is_told_by_handedness():
    rig = _rig()
    clean = _detections(rig, _landmarks_3d())
    bad = clean
    for v in rig.names:  # reprojects perfectly: only the figure's handedness tells
        bad = _swap(bad, v, [7, 8, 9], ARM_GROUP)
        bad = _swap(bad, v, [7, 8, 9], LEG_GROUP)
    fixed, rep = resolve_swaps(bad, rig)
    assert rep["swaps_fixed"] == 4 * 3 * 2
    for v in rig.names:
        assert np.allclose(fixed.views[v].points, clean.views[v].points)


def test_without_a_rig_swaps_are_resolved_over_time():
    rig = _rig()
    clean = _detections(rig, _landmarks_3d())
    bad = _swap(clean, "cam0", [12, 13], ARM_GROUP)
    fixed, rep = resolve_swaps(bad, None)
    assert rep["method"] == "time only"
    assert rep["per_view"]["cam0"]["arms"] == 2
    assert np.allclose(fixed.views["cam0"].points, clean.views["cam0"].points)


def test_a_clean_detection_is_left_alone():
    rig = _rig()
    clean = _detections(rig, _landmarks_3d())
    fixed, rep = resolve_swaps(clean, rig)
    assert rep["swaps_fixed"] == 0


def test_a_detection_that_leaps_to_someone_else_is_flagged():
    from nodes.rotoscope.detect_pose import detection_jumps

    rig = _rig()
    v = _detections(rig, _landmarks_3d()).views["cam0"]
    pts = v.points.copy()
    pts[12:15] += [300.0, 0.0]  # three frames on a person 300 px to the right
    jumped = ViewDetections(v.name, v.source, v.size, v.fps, v.frames, pts, v.conf)
    assert detection_jumps(jumped) == [12, 15]  # leaving the actor, and coming back
    assert detection_jumps(v) == []
    assert detection_jumps(jumped, offset=2) == [10, 13]  # reported in sync frames
