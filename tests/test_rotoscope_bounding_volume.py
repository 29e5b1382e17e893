"""Bounding-volume scale: per-keyframe ratio, fixed scale, root placement, metric pass-through."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from nodes.anim.rig import ideal_trace_key, two_view_rig
from nodes.anim.skeleton import humanoid17
from nodes.rotoscope.analytic_solve import solve_keys
from nodes.rotoscope.bounding_volume_scale import fixed_scale_from_height, place_root, volume_ratio
from nodes.rotoscope.triangulate import triangulate_key

SK = humanoid17()


def pose_and_segments(rig, px_per_m: float, seed: int, drop_root: bool = False):
    rng = np.random.default_rng(seed)
    q = Rotation.from_euler("ZXY", rng.uniform(-30, 30, (17, 3)), degrees=True).as_quat()
    root = np.array([rng.uniform(-1, 1), 1.0, rng.uniform(-1, 1)])
    key = ideal_trace_key(rig, SK, seed, root, q, px_per_m, "all")
    if drop_root:
        key = type(key)(frame=key.frame, segments=key.segments, twist=key.twist, root={})
    seg = triangulate_key(rig, key, SK.links)
    return root, seg, solve_keys(SK, [seg])[0]


@pytest.mark.parametrize("drop_root", [False, True])
def test_per_keyframe_scale_tracks_the_actor_size(drop_root: bool) -> None:
    rig = two_view_rig("orthogonal", focal_point=(0.3, 0.9, -0.2))
    for seed, px_per_m in enumerate((120.0, 180.0, 260.0)):  # actor nearer, bigger
        root, seg, pose = pose_and_segments(rig, px_per_m, seed, drop_root)
        assert volume_ratio(pose, seg) == pytest.approx(px_per_m, rel=1e-12)
        placed, info = place_root(pose, seg)
        assert info["scale"] == pytest.approx(px_per_m, rel=1e-12)
        assert np.allclose(placed.root, root, atol=1e-9)  # root mark or root link's start


def test_fixed_scale_for_the_whole_clip() -> None:
    rig = two_view_rig("orthogonal")
    root, seg, pose = pose_and_segments(rig, 200.0, 4)
    placed, info = place_root(pose, seg, "fixed", 200.0)
    assert info["scale"] == 200.0 and np.allclose(placed.root, root, atol=1e-9)
    wrong, info = place_root(pose, seg, "fixed", 100.0)  # the scale is used, not the ratio
    assert info["scale"] == 100.0 and info["ratio"] == pytest.approx(200.0)
    assert np.linalg.norm(wrong.root - root) > 0.1
    assert fixed_scale_from_height(340.0, SK.height()) == pytest.approx(200.0)


def test_metric_segments_pass_through() -> None:
    rig = two_view_rig("perspective")
    root, seg, pose = pose_and_segments(rig, 1.0, 5)
    placed, info = place_root(pose, seg)
    assert placed is pose and info["ratio"] == pytest.approx(1.0, abs=1e-9)
    assert np.allclose(placed.root, root, atol=1e-9)
