"""N calibrated cameras with lens distortion: projection round trip, N-view triangulation,
the analytic and constrained solves over 3 and 4 views."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from nodes.anim.camera import Camera, orbit_camera
from nodes.anim.motion import forward_kinematics
from nodes.anim.rig import CameraRig, ideal_trace_key
from nodes.anim.skeleton import humanoid17
from nodes.rotoscope.analytic_solve import solve_keys
from nodes.rotoscope.constrained_fit import ConstrainedParams, constrained_solve
from nodes.rotoscope.triangulate import triangulate_keys, triangulate_points

PHONE_DIST = np.array([-0.047, 0.137, 0.0006, 0.0004, 0.0])  # like the demo's phones


def _rig(n: int, dist: bool = True) -> CameraRig:
    cams = []
    for i in range(n):
        c = orbit_camera(f"cam{i + 1:02d}", 360.0 * i / n + 20, distance=4.0 + 0.3 * i,
                         height=1.0 + 0.2 * i, fov_deg=40.0, size=(1088, 1920),
                         focal_point=(0.0, 0.9, 0.0))
        d = PHONE_DIST * (1 + 0.1 * i) if dist else np.zeros(5)
        cams.append(Camera(c.name, c.K, c.R, c.t, c.size, d))
    return CameraRig("calibrated", tuple(cams))


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
       st.floats(-0.3, 0.3), st.floats(-0.3, 0.3))
def test_distortion_round_trip(xyz: list[float], k1: float, k2: float) -> None:
    c = orbit_camera("a", 30, size=(1088, 1920), focal_point=(0, 0.9, 0))
    cam = Camera("a", c.K, c.R, c.t, c.size, np.array([k1, k2, 0.001, -0.0005, 0.0]))
    X = np.array([xyz]) * [0.8, 0.9, 0.8] + [0, 0.9, 0]
    px = cam.project(X)
    ref, _ = cv2.projectPoints(X, cv2.Rodrigues(cam.R)[0], cam.t, cam.K, cam.dist)
    assert np.allclose(px, ref.reshape(-1, 2), atol=1e-9)
    assert np.allclose(cam.undistort(px), cam.project(X, distort=False), atol=1e-6)


def test_project_applies_the_distortion_and_ray_removes_it() -> None:
    cam = _rig(1).cameras[0]
    # a point that an ideal pinhole would show near the picture's top-left corner
    corner = np.linalg.solve(cam.K, [60.0, 120.0, 1.0]) * 4.0
    X = (cam.R.T @ (corner - cam.t))[None]
    assert np.allclose(cam.project(X, distort=False), [[60.0, 120.0]])
    assert np.linalg.norm(cam.project(X) - [60.0, 120.0]) > 2.0  # the lens moves it
    origin, d = cam.ray(cam.project(X))
    w = X[0] - origin
    assert np.linalg.norm(w - (w @ d[0]) * d[0]) < 1e-8


@pytest.mark.parametrize("n", [3, 4])
def test_n_view_triangulation_is_exact_on_noiseless_data(n: int) -> None:
    rig = _rig(n)
    X = np.random.default_rng(n).uniform([-0.8, 0.0, -0.8], [0.8, 1.9, 0.8], (200, 3))
    px = np.stack([c.project(X) for c in rig.cameras])
    pts, err, mm, ok = triangulate_points(rig, px, np.ones(px.shape[:2], bool))
    assert ok.all() and np.abs(pts - X).max() < 1e-7 and err.max() < 1e-5 and mm.max() < 1e-4
    # any two or three of them too, and weights do not move an exact point
    seen = np.ones(px.shape[:2], bool)
    seen[0, :100] = False
    w = np.random.default_rng(0).uniform(0.2, 1.0, seen.shape)
    pts, _, _, ok = triangulate_points(rig, px, seen, weights=w)
    assert ok.all() and np.abs(pts - X).max() < 1e-7


def test_weights_pull_toward_the_confident_views() -> None:
    rig = _rig(4, dist=False)
    X = np.array([[0.1, 1.2, -0.1]])
    px = np.stack([c.project(X) for c in rig.cameras])
    px[3] += 25.0  # one view far off
    seen = np.ones(px.shape[:2], bool)
    even = triangulate_points(rig, px, seen)[0]
    w = np.ones(seen.shape)
    w[3] = 0.05
    weighted = triangulate_points(rig, px, seen, weights=w)[0]
    assert np.linalg.norm(weighted - X) < 0.3 * np.linalg.norm(even - X)


def _poses(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    sk = humanoid17()
    rng = np.random.default_rng(seed)
    quats = Rotation.from_euler("ZXY", rng.uniform(-35, 35, (n * len(sk), 3)),
                                degrees=True).as_quat().reshape(n, len(sk), 4)
    roots = np.column_stack([rng.uniform(-0.3, 0.3, n), np.full(n, 0.95),
                             rng.uniform(-0.3, 0.3, n)])
    return roots, quats


@pytest.mark.parametrize("n", [3, 4])
def test_solves_recover_the_pose_from_n_distorted_views(n: int) -> None:
    sk = humanoid17()
    rig = _rig(n)
    roots, quats = _poses(4, 10 + n)
    keys = [ideal_trace_key(rig, sk, 10 * k, roots[k], quats[k], twist_for="all")
            for k in range(4)]
    assert set(keys[0].segments) == set(rig.names)
    segs = triangulate_keys(rig, keys, sk.links)
    assert max(max(s.reproj_px.values()) for s in segs) < 1e-4
    poses = solve_keys(sk, segs)
    truth = forward_kinematics(sk, roots, quats)
    got = forward_kinematics(sk, np.stack([p.root for p in poses]),
                             np.stack([p.quats for p in poses]))
    assert np.abs(got - truth).max() < 1e-5
    # the constrained fit starts off the truth and comes back to it through the distortion
    start = [p.__class__(**{**p.__dict__, "root": p.root + [0.02, -0.01, 0.015]})
             for p in poses]
    res = constrained_solve(sk, rig, keys, start, ConstrainedParams(iterations=8, scale=1.0))
    fitted = forward_kinematics(sk, np.stack([p.root for p in res.poses]),
                                np.stack([p.quats for p in res.poses]))
    assert np.abs(fitted - truth).max() < 1e-3 and res.rms_px.max() < 0.05


def test_detection_confidences_weight_the_triangulation() -> None:
    from nodes.anim.trace import TraceKey

    sk = humanoid17()
    rig = _rig(4)
    roots, quats = _poses(1, 5)
    key = ideal_trace_key(rig, sk, 0, roots[0], quats[0])
    segs = {v: dict(s) for v, s in key.segments.items()}
    segs["cam04"]["LeftForeArm"] = segs["cam04"]["LeftForeArm"] + 30.0  # a bad detection
    plain = TraceKey(0, segs, key.twist, key.root)
    conf = {v: {n: (0.9, 0.9) for n in s} for v, s in segs.items()}
    conf["cam04"]["LeftForeArm"] = (0.05, 0.05)
    weighted = TraceKey(0, segs, key.twist, key.root, confidence=conf)
    truth = triangulate_keys(rig, [key], sk.links)[0].segments["LeftForeArm"]
    off = [np.abs(triangulate_keys(rig, [k], sk.links)[0].segments["LeftForeArm"] - truth).max()
           for k in (plain, weighted)]
    assert off[1] < 0.3 * off[0]
    # every other link is still exact (weights do not move consistent points)
    other = triangulate_keys(rig, [weighted], sk.links)[0]
    assert other.reproj_px["RightUpLeg"] < 1e-4


def test_constrained_fit_counts_detections_by_confidence() -> None:
    from nodes.anim.trace import TraceKey

    sk = humanoid17()
    rig = _rig(3)
    roots, quats = _poses(1, 6)
    key = ideal_trace_key(rig, sk, 0, roots[0], quats[0], twist_for="all")
    segs = {v: dict(s) for v, s in key.segments.items()}
    segs["cam02"]["LeftLeg"] = segs["cam02"]["LeftLeg"] + [[0.0, 0.0], [40.0, -25.0]]
    conf = {v: {n: (0.9, 0.9) for n in s} for v, s in segs.items()}
    low = {v: dict(c) for v, c in conf.items()}
    low["cam02"]["LeftLeg"] = (0.9, 0.02)
    truth = forward_kinematics(sk, roots, quats)
    errs = []
    for c in (conf, low):
        k = TraceKey(0, segs, key.twist, key.root, confidence=c)
        start = solve_keys(sk, triangulate_keys(rig, [k], sk.links))
        res = constrained_solve(sk, rig, [k], start,
                                ConstrainedParams(iterations=8, scale=1.0, loss="l2"))
        got = forward_kinematics(sk, res.poses[0].root[None], res.poses[0].quats[None])
        errs.append(np.abs(got - truth).max())
    assert errs[1] < 0.3 * errs[0]


def test_preview_over_real_footage_fits_the_calibration_and_draws_through_the_lens() -> None:
    from pathlib import Path
    from types import SimpleNamespace

    from nodes.anim import Clip
    from nodes.output.preview import source_size
    from nodes.output.render import SOLVED, PreviewOptions, PreviewScene
    from nodes.rotoscope.rig_import import read_rig
    from nodes.rotoscope.sample_motions import walk_motion

    rig = read_rig(Path(__file__).resolve().parents[1] / "graphs/data/real/Calib.qca.txt")
    sk = humanoid17()
    root, ch = walk_motion(np.arange(4) / 24, sk)
    c1 = rig.camera("cam01")
    ahead = c1.center + 4.0 * c1.R[2]  # 4 m down cam01's optical axis
    clip = Clip(sk, 24.0, root + [ahead[0] - root[0, 0], 0.0, ahead[2] - root[0, 2]], ch)
    footage = np.full((1920, 1080, 3), 40, np.uint8)  # cam01's video is 1080 wide
    video = SimpleNamespace(n_frames=4, size=(1080, 1920), frame=lambda n: footage)
    scene = PreviewScene(clip, video=video, rig=rig)
    warned: list[str] = []
    size = source_size(SimpleNamespace(warn=warned.append), scene, "cam01")
    assert size == (1080, 1920) and "1088x1920" in warned[0]
    cam = scene.rig.camera("cam01")
    assert np.isclose(cam.K[0, 2], rig.camera("cam01").K[0, 2])  # origin: cropped at right
    img = scene.render(PreviewOptions(view="source", size=size, source_view="cam01", grid=0), 2)
    assert img.shape == (1920, 1080, 3)
    uv = cam.project(scene.joints[2])  # through the lens
    h, w = img.shape[:2]
    hits = sum(bool((np.abs(img[max(v - 2, 0):v + 3, max(u - 2, 0):u + 3].astype(float)
                            - SOLVED).max(axis=-1) < 60).any())
               for u, v in np.round(uv).astype(int) if 0 <= u < w and 0 <= v < h)
    assert hits == len(uv)


def test_far_off_screen_points_never_fold_back_into_the_picture() -> None:
    c = orbit_camera("a", 0, size=(1088, 1920), focal_point=(0, 0.9, 0))
    # a lens whose polynomial turns back beyond the picture (k2 < 0)
    cam = Camera("a", c.K, c.R, c.t, c.size, np.array([0.05, -0.2, 0.0, 0.0, 0.0]))
    angles = np.linspace(0.0, 1.45, 400)  # off-axis angle up to 83 degrees, along +x
    X = cam.center + np.stack([np.sin(angles), np.zeros_like(angles), np.cos(angles)],
                              axis=1) @ cam.R
    u = cam.project(X)[:, 0]
    assert np.all(np.diff(u) > 0)  # marches steadily off the right edge, never back
    inside = u < cam.size[0]
    ref, _ = cv2.projectPoints(X[inside], cv2.Rodrigues(cam.R)[0], cam.t, cam.K, cam.dist)
    assert np.allclose(cam.project(X[inside]), ref.reshape(-1, 2), atol=1e-6)
