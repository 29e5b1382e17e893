"""Single-view solve: stick figures traced in one picture plane (thesis ch. 4)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_path_walk import pose_points, side_trace_key, walk_poses

from nodes.anim import HAND_SET, REST, SOLVED, Pose, humanoid17
from nodes.anim.camera import Camera
from nodes.anim.rig import CameraRig
from nodes.anim.trace import TraceKey
from nodes.rotoscope.single_view import (
    PLANES,
    ViewPlane,
    base_rotation,
    camera_plane,
    pixel_scale,
    solve_single_view,
    solve_single_view_poses,
)


def rot_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles (radians) between quaternion sets."""
    return (Rotation.from_quat(a).inv() * Rotation.from_quat(b)).magnitude()


def test_side_view_walk_is_recovered_exactly():
    poses = walk_poses(np.arange(0, 31, 3))
    for pose in poses.values():
        key = side_trace_key(pose)
        solved = solve_single_view(key, pose.skeleton, "side")
        assert rot_angle(solved.pose.quats, pose.quats).max() < 1e-9
        assert not solved.missing
        assert max(solved.residual_deg.values()) < 1e-9
        assert set(solved.pose.provenance.values()) == {SOLVED}
        assert solved.scale == pytest.approx(1 / 200.0)


def test_angles_are_incremental_down_the_tree():
    pose = walk_poses(np.array([7]))[7]
    solved = solve_single_view(side_trace_key(pose), pose.skeleton, "side")
    skel = pose.skeleton
    pos, tips = pose_points(pose)

    def world_angle(link: str) -> float:  # in the side plane, from straight down
        d = tips[skel.index(link)] - pos[skel.index(link)]
        return float(np.degrees(np.arctan2(-d[2], -d[1])))

    knee = world_angle("LeftLeg") - world_angle("LeftUpLeg")
    assert solved.angles["LeftLeg"] == pytest.approx(knee, abs=1e-9)
    assert solved.angles["LeftUpLeg"] == pytest.approx(world_angle("LeftUpLeg"), abs=1e-9)
    assert abs(knee) > 1.0  # the knee really is bent at this frame


def test_root_from_the_mark_with_a_floor_line():
    pose = walk_poses(np.array([12]))[12]
    key = side_trace_key(pose, centred=False)
    # World y = 0 projects to row 360 and z = 0 to column 640 (image 1280 x 720).
    solved = solve_single_view(key, pose.skeleton, "side", floor_v=360.0,
                               image_size=(1280, 720))
    np.testing.assert_allclose(solved.pose.root, pose.root, atol=1e-9)
    rest = solve_single_view(key, pose.skeleton, "side", place_root=False)
    np.testing.assert_allclose(rest.pose.root, pose.skeleton.rest_positions[0])


def test_missing_link_stays_at_rest_and_twist_is_hand_set():
    pose = walk_poses(np.array([3]))[3]
    key = side_trace_key(pose)
    segs = {k: v for k, v in key.segments["side"].items() if k != "LeftHand"}
    key = TraceKey(frame=3, segments={"side": segs}, twist={"Chest": 30.0}, root=key.root)
    solved = solve_single_view(key, pose.skeleton, "side")
    skel = pose.skeleton
    assert solved.missing == ["LeftHand"]
    assert solved.pose.provenance["LeftHand"] == REST
    np.testing.assert_allclose(solved.pose.quats[skel.index("LeftHand")], [0, 0, 0, 1],
                               atol=1e-12)
    assert solved.pose.provenance["Chest"] == HAND_SET
    chest = Rotation.from_quat(solved.pose.quats[skel.index("Chest")])
    np.testing.assert_allclose(chest.as_rotvec(), [0, np.radians(30.0), 0], atol=1e-9)
    # The twist turns the chest about its own axis; its children still match the trace.
    pos, tips = pose_points(solved.pose)
    ref_pos, ref_tips = pose_points(pose)
    arm = skel.index("LeftArm")
    d, ref = tips[arm] - pos[arm], ref_tips[arm] - ref_pos[arm]
    # atan2 of |a×b| and a·b: exact near zero, where arccos of a rounded cosine (1 + 1 ulp) is NaN
    assert np.degrees(np.arctan2(np.linalg.norm(np.cross(d, ref)), d @ ref)) < 1e-6


def planar_pose(axis: np.ndarray, rng: np.random.Generator, second: np.ndarray | None = None,
                plane: str | ViewPlane = "front") -> Pose:
    """A pose whose every link is R_second(Γ) R_axis(Θ) B in world terms."""
    skel = humanoid17()
    world = []
    quats = np.empty((len(skel), 4))
    vp = PLANES[plane] if isinstance(plane, str) else plane
    for i, j in enumerate(skel.joints):
        base = base_rotation(skel.tip_offsets[i], vp)
        r = Rotation.from_rotvec(rng.uniform(-1.0, 1.0) * axis)
        if second is not None:
            r = Rotation.from_rotvec(rng.uniform(-0.6, 0.6) * second) * r
        w = r * base
        world.append(w)
        quats[i] = (w if j.parent < 0 else world[j.parent].inv() * w).as_quat()
    return Pose(skel, 0, skel.rest_positions[0].copy(), quats)


def test_front_view_planar_pose_is_recovered():
    pose = planar_pose(PLANES["front"].normal, np.random.default_rng(3))
    key = side_trace_key(pose, view="front", centred=False)
    solved = solve_single_view(key, pose.skeleton, "front")
    assert rot_angle(solved.pose.quats, pose.quats).max() < 1e-9


def test_second_window_adds_the_other_axis():
    side, front = PLANES["side"], PLANES["front"]
    rng = np.random.default_rng(11)
    for _ in range(5):
        pose = planar_pose(side.normal, rng, second=front.normal, plane="side")
        ks = side_trace_key(pose, view="side", centred=False)
        kf = side_trace_key(pose, view="front", centred=False)
        key = TraceKey(frame=0, segments={"side": ks.segments["side"],
                                          "front": kf.segments["front"]})
        one = solve_single_view(key, pose.skeleton, "side")
        two = solve_single_view(key, pose.skeleton, "side", second_view="front")
        # Every link's direction now matches in 3D; with one window it cannot.
        pos, tips = pose_points(pose)
        for solved, tol in ((two, 1e-9), (one, None)):
            p, t = pose_points(solved.pose)
            d = (t - p)[pose.skeleton.link_indices]
            ref = (tips - pos)[pose.skeleton.link_indices]
            err = np.degrees(np.arctan2(np.linalg.norm(np.cross(d, ref), axis=1),
                                        np.einsum("ij,ij->i", d, ref))).max()
            if tol is not None:
                assert err < 1e-6
            else:
                assert err > 1.0
        assert max(two.residual_deg.values()) < 1e-6


def test_pixel_scale_and_errors():
    pose = walk_poses(np.array([0]))[0]
    key = side_trace_key(pose, px_per_m=150.0)
    assert pixel_scale(key, "side", pose.skeleton) == pytest.approx(1 / 150.0)
    with pytest.raises(ValueError, match="no segments in view"):
        solve_single_view(key, pose.skeleton, "front")
    with pytest.raises(ValueError, match="picture plane"):
        bad = TraceKey(frame=0, segments={"cam3": key.segments["side"]})
        solve_single_view(bad, pose.skeleton, "cam3")
    with pytest.raises(ValueError, match="right angles"):
        solve_single_view(key, pose.skeleton, "side", second_view="side2")


def _camera(name: str, turn: Rotation) -> Camera:
    """A camera 4 m from the origin, looking at it, its axes turned by `turn` from the
    side camera's (looking +X, image u = +Z, v = -Y)."""
    R = (turn * Rotation.from_matrix(np.array([[0.0, 0, 1], [0, -1, 0], [1, 0, 0]]).T)
         ).as_matrix().T
    K = np.array([[1400.0, 0, 960], [0, 1400, 540], [0, 0, 1]])
    return Camera(name, K, R, np.array([0.0, 0.0, 4.0]), (1920, 1080))


def _plane_trace(pose: Pose, view: str, plane: ViewPlane, px_per_m: float = 200.0
                 ) -> TraceKey:
    pos, tips = pose_points(pose)
    skel = pose.skeleton

    def px(p: np.ndarray) -> np.ndarray:
        return np.array([640.0, 360.0]) + px_per_m * plane.to_pixels(p)

    segs = {n: np.array([px(pos[skel.index(n)]), px(tips[skel.index(n)])]) for n in skel.links}
    return TraceKey(frame=pose.frame, segments={view: segs}, root={view: px(pose.root)})


def test_a_calibrated_camera_at_any_angle_gives_the_picture_plane():
    """One phone of a calibrated rig, turned 35° about the vertical and tilted 12° down:
    a figure moving in its picture plane is solved exactly with the rig linked; read as
    the front or side plane, as before the rig could give it, it is tens of degrees off."""
    turn = Rotation.from_euler("YX", [35.0, 12.0], degrees=True)
    cam = _camera("cam02", turn)
    rig = CameraRig("calibrated", (_camera("cam01", Rotation.identity()), cam))
    plane = camera_plane(cam)
    assert np.allclose(plane.normal, cam.R[2])  # the plane faces the way the camera looks
    rng = np.random.default_rng(5)
    poses = [planar_pose(plane.normal, rng, plane=plane) for _ in range(4)]
    keys = [_plane_trace(p, "cam02", plane) for p in poses]
    for pose, key in zip(poses, keys, strict=True):
        solved = solve_single_view(key, pose.skeleton, "cam02", rig=rig)
        assert rot_angle(solved.pose.quats, pose.quats).max() < 1e-9
        assert max(solved.residual_deg.values()) < 1e-9
        named = solve_single_view(key, pose.skeleton, "cam02", plane="side")
        assert np.degrees(rot_angle(named.pose.quats, pose.quats).max()) > 10.0
    batch = solve_single_view_poses(keys, poses[0].skeleton, ["cam02"] * 4, rig=rig)
    for pose, got in zip(poses, batch, strict=True):
        assert rot_angle(got.quats, pose.quats).max() < 1e-9


def test_the_side_camera_of_a_rig_solves_as_the_side_plane():
    cam = _camera("cam01", Rotation.identity())
    np.testing.assert_allclose(camera_plane(cam).e_u, PLANES["side"].e_u, atol=1e-15)
    np.testing.assert_allclose(camera_plane(cam).e_v, PLANES["side"].e_v, atol=1e-15)
    pose = walk_poses(np.array([9]))[9]
    key = TraceKey(frame=9, segments={"cam01": side_trace_key(pose).segments["side"]})
    rig = CameraRig("calibrated", (cam, _camera("cam02", Rotation.from_euler("Y", 90, True))))
    got = solve_single_view(key, pose.skeleton, "cam01", rig=rig)
    assert rot_angle(got.pose.quats, pose.quats).max() < 1e-9


def test_a_view_the_rig_has_no_camera_for_is_named_with_the_rig_cameras():
    pose = walk_poses(np.array([0]))[0]
    rig = CameraRig("calibrated", (_camera("cam01", Rotation.identity()),
                                   _camera("cam02", Rotation.from_euler("Y", 90, True))))
    key = side_trace_key(pose, view="side")
    with pytest.raises(ValueError, match=r"'side' is not one of the rig's cameras \(cam01, "
                                         r"cam02\).*plane parameter"):
        solve_single_view(key, pose.skeleton, "side", rig=rig)
    # a named plane still wins over the rig
    assert solve_single_view(key, pose.skeleton, "side", plane="side", rig=rig).missing == []
