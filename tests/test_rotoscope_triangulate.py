"""Triangulation: the thesis's view frame, perspective rays, calibrated DLT, reports."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from nodes.anim.camera import Camera, orbit_camera
from nodes.anim.motion import forward_kinematics
from nodes.anim.rig import (
    CameraRig,
    ideal_trace_key,
    read_rig,
    rig_from_dict,
    two_view_rig,
    write_rig,
)
from nodes.anim.skeleton import humanoid17
from nodes.anim.trace import TraceKey
from nodes.rotoscope.analytic_solve import solve_keys
from nodes.rotoscope.triangulate import summary, triangulate_keys, triangulate_points


def walk_poses(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    sk = humanoid17()
    rng = np.random.default_rng(seed)
    eul = rng.uniform(-40, 40, size=(n, len(sk), 3))
    quats = Rotation.from_euler("ZXY", eul.reshape(-1, 3), degrees=True).as_quat()
    roots = np.column_stack([rng.uniform(-0.5, 0.5, n), np.full(n, 0.95),
                             rng.uniform(-0.5, 0.5, n)])
    return roots, quats.reshape(n, len(sk), 4)


def test_orthogonal_is_the_thesis_view_frame() -> None:
    rig = two_view_rig("orthogonal", size=(1280, 720))
    # front pixel (u, v), side pixel (u', v'): X = u - 640, Y = ((360 - v) + (360 - v')) / 2,
    # Z = u' - 640
    px = np.array([[[700.0, 300.0]], [[600.0, 310.0]]])
    pts, err, mm, ok = triangulate_points(rig, px, np.ones((2, 1), bool))
    assert ok[0] and mm is None
    assert np.allclose(pts[0], [60.0, 55.0, -40.0])
    assert err[0] == pytest.approx(np.sqrt((5.0 ** 2 + 5.0 ** 2) / 2))  # the y disagreement


@pytest.mark.parametrize("method", ["perspective", "calibrated"])
def test_metric_methods_under_a_millimetre_on_noiseless_data(method: str) -> None:
    sk = humanoid17()
    rig = two_view_rig(method, distance=4.0, fov_deg=50.0)
    roots, quats = walk_poses(10)
    keys = [ideal_trace_key(rig, sk, k, roots[k], quats[k]) for k in range(10)]
    segs = triangulate_keys(rig, keys, sk.links)
    joints, tips = forward_kinematics(sk, roots, quats, with_tips=True)
    for k, s in enumerate(segs):
        assert s.units == "m"
        for name, seg in s.segments.items():
            i = sk.index(name)
            assert np.linalg.norm(seg[0] - joints[k, i]) < 1e-3
            assert np.linalg.norm(seg[1] - tips[k, i]) < 1e-3
        assert max(s.reproj_px.values()) < 1e-6 and max(s.reproj_mm.values()) < 1e-6


def test_orthogonal_error_on_perspective_footage_is_reported() -> None:
    """Cameras at 4 m, 50°: the thesis's right-angle combination misreads directions."""
    sk = humanoid17()
    persp = two_view_rig("perspective")
    roots, quats = walk_poses(8, seed=1)
    keys = [ideal_trace_key(persp, sk, k, roots[k], quats[k], twist_for="all") for k in range(8)]
    errs = {}
    for method in ("orthogonal", "perspective"):
        rig = two_view_rig(method)
        poses = solve_keys(sk, triangulate_keys(rig, keys, sk.links))
        got = np.array([p.quats for p in poses])
        ja, ta = forward_kinematics(sk, np.zeros((8, 3)), got, with_tips=True)
        jb, tb = forward_kinematics(sk, np.zeros((8, 3)), quats, with_tips=True)
        a, b = ta - ja, tb - jb
        cos = np.einsum("kji,kji->kj", a, b) / (np.linalg.norm(a, axis=-1) *
                                                np.linalg.norm(b, axis=-1) + 1e-300)
        errs[method] = np.rad2deg(np.arccos(np.clip(cos[:, sk.link_indices], -1, 1))).mean()
    print(f"mean link-direction error on perspective footage: {errs}")
    assert errs["perspective"] < 1e-4
    assert errs["orthogonal"] > 0.5  # perspective distortion the thesis had to live with


@pytest.mark.parametrize("angle", [60.0, 120.0])
def test_calibrated_cameras_at_any_angle(angle: float) -> None:
    sk = humanoid17()
    cams = (orbit_camera("a", 0.0, 4.0, 1.0), orbit_camera("b", angle, 4.0, 1.2))
    rig = CameraRig("calibrated", cams)
    roots, quats = walk_poses(6, seed=2)
    keys = [ideal_trace_key(rig, sk, k, roots[k], quats[k], twist_for="all") for k in range(6)]
    poses = solve_keys(sk, triangulate_keys(rig, keys, sk.links))
    pos = forward_kinematics(sk, np.array([p.root for p in poses]),
                             np.array([p.quats for p in poses]))
    assert np.abs(pos - forward_kinematics(sk, roots, quats)).max() < 1e-3  # under 1 mm


def test_calibrated_three_views_and_lens_distortion() -> None:
    import cv2

    pts = np.random.default_rng(4).uniform(-0.5, 0.5, size=(20, 3)) + [0, 1, 0]
    dist = np.array([-0.2, 0.05, 0.001, -0.001, 0.0])
    cams = [orbit_camera(n, a, 4.0, 1.0) for n, a in (("a", 0.0), ("b", 70.0), ("c", -80.0))]
    cams[1] = Camera(cams[1].name, cams[1].K, cams[1].R, cams[1].t, cams[1].size, dist)
    px = []
    for c in cams:
        rvec = cv2.Rodrigues(c.R)[0]
        px.append(cv2.projectPoints(pts, rvec, c.t, c.K, c.dist)[0].reshape(-1, 2))
    rig = CameraRig("calibrated", tuple(cams))
    seen = np.ones((3, 20), bool)
    seen[2, :5] = False  # the first five only in two views (one distorted)
    got, err, mm, ok = triangulate_points(rig, np.array(px), seen)
    assert ok.all()
    assert np.abs(got - pts).max() < 1e-6


def test_missing_links_are_listed_per_view() -> None:
    sk = humanoid17()
    rig = two_view_rig("orthogonal")
    key = ideal_trace_key(rig, sk, 7, sk.rest_positions[0], np.tile([0, 0, 0, 1.0], (17, 1)))
    side = {n: s for n, s in key.segments["side"].items() if n not in ("Head", "LeftHand")}
    key = TraceKey(frame=7, segments={"front": key.segments["front"], "side": side},
                   root={"front": key.root["front"]})
    seg = triangulate_keys(rig, [key], sk.links)[0]
    assert seg.missing == {"front": [], "side": ["Head", "LeftHand"]}
    assert "Head" not in seg.segments and "Neck" in seg.segments
    assert seg.root is None  # the root mark was only in one view
    rep = summary([seg])
    assert rep["missing_per_view"] == {"front": 0, "side": 2}


def test_rig_file_round_trip_and_errors(tmp_path) -> None:
    rig = CameraRig("calibrated", (orbit_camera("a", 0.0), orbit_camera("b", 60.0)))
    path = write_rig(rig, tmp_path / "studio.rig.json")
    back = read_rig(path)
    assert back.names == ["a", "b"] and np.allclose(back.camera("b").P, rig.camera("b").P)
    with pytest.raises(ValueError, match="format"):
        rig_from_dict({"format": "other", "version": 1, "cameras": []})
    with pytest.raises(ValueError, match="newer"):
        rig_from_dict({"format": "rotograph.rig", "version": 99, "cameras": []})
    with pytest.raises(ValueError, match="front"):
        CameraRig("orthogonal", (orbit_camera("a", 0.0), orbit_camera("b", 90.0)))


def test_rig_file_accepts_projection_matrices() -> None:
    cams = [orbit_camera("a", 0.0, 4.0, 1.0), orbit_camera("b", 75.0, 3.0, 1.5)]
    d = {"format": "rotograph.rig", "version": 1,
         "cameras": [{"name": c.name, "P": c.P.tolist(), "size": list(c.size)} for c in cams]}
    rig = rig_from_dict(d)
    pts = np.random.default_rng(1).uniform(-0.5, 0.5, (5, 3))
    for cam, back in zip(cams, rig.cameras, strict=True):
        assert np.allclose(back.project(pts), cam.project(pts), atol=1e-8)
        assert np.allclose(back.center, cam.center, atol=1e-9)


def test_points_are_grouped_by_the_views_that_see_them_as_numpy_orders_rows():
    """The DLT's grouping packs each point's seen-by pattern into an integer (np.unique on
    the bool rows was a third of its time); the groups and their order must be the rows'."""
    from nodes.rotoscope.triangulate import seen_patterns

    rng = np.random.default_rng(3)
    for views in (2, 3, 4, 9, 62, 63):
        for n in (0, 1, 40, 3000):
            seen = rng.random((views, n)) < 0.6
            want, at = np.unique(seen.T, axis=0, return_inverse=True)
            got, got_at = seen_patterns(seen)
            assert np.array_equal(got, want) and np.array_equal(got_at, at.reshape(-1))
