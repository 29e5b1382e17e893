"""Cameras turned in their mounts: one hung upside down from a ceiling (common in a lab),
a phone on its side. Its picture moves the other way up, so the keypoint sync, which
correlates each view's vertical motion with the others', found no peak for it (the demo's
cam03 turned upside down: 0.78 with cam01 became -0.04) and left its offset to the
epipolar check, warned. The rig says how each camera is turned (`picture_turns`); the
sync reads every view's motion upright. Real detections of the Pose2Sim demo."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from nodes.anim.camera import intrinsics, look_at, picture_turns
from nodes.rotoscope.detections import Detections
from nodes.rotoscope.keypoint_sync import TURN_WORDS, keypoint_offsets

ROLL = {0: np.eye(3), 1: np.array([[0., -1, 0], [1, 0, 0], [0, 0, 1]]),
        2: np.diag([-1., -1, 1]), 3: np.array([[0., 1, 0], [-1, 0, 0], [0, 0, 1]])}


@pytest.mark.parametrize("turns", [0, 1, 2, 3])
def test_a_camera_rolled_in_its_mount_says_how_its_picture_is_turned(turns) -> None:
    cam = look_at("c", np.array([3.0, 1.6, 2.0]), np.array([0.0, 1.0, 0.0]),
                  intrinsics(50, (1280, 720)), (1280, 720))
    rolled = dataclasses.replace(cam, R=ROLL[turns] @ cam.R, t=ROLL[turns] @ cam.t)
    assert picture_turns(rolled) == turns
    # where the world's up shows in the picture: up for 0, to the right for 1 (clockwise)
    head, feet = rolled.project(np.array([[0.0, 1.8, 0.0], [0.0, 0.0, 0.0]]))
    want = {0: (0, -1), 1: (1, 0), 2: (0, 1), 3: (-1, 0)}[turns]
    d = (head - feet) / np.linalg.norm(head - feet)
    assert np.dot(d, want) > 0.9
    down = look_at("d", np.array([0.0, 5.0, 0.01]), np.zeros(3),
                   intrinsics(50, (640, 480)), (640, 480))
    assert picture_turns(down) == 0  # straight down: no up in its picture


def _quarter_turned(dets: Detections, rig, view: str, turns: int):
    """The demo with `view`'s camera turned `turns` quarter turns clockwise in its mount:
    its detections as in the turned picture (a pixel (u, v) of a w x h picture is at
    (h - 1 - v, u) after one turn), its camera turned with it (K's principal point and
    focal lengths, and the tangential distortion, follow the picture)."""
    v, cam = dets.views[view], rig.camera(view)
    pts, size = v.points, tuple(v.size)
    K, dist, R, t = cam.K.copy(), cam.dist.copy(), cam.R, cam.t
    for _ in range(turns):
        w, h = size
        pts = np.stack([h - 1 - pts[..., 1], pts[..., 0]], axis=-1)
        K = np.array([[K[1, 1], 0, h - 1 - K[1, 2]], [0, K[0, 0], K[0, 2]], [0, 0, 1.0]])
        dist[2], dist[3] = dist[3], -dist[2]
        R, t, size = ROLL[1] @ R, ROLL[1] @ t, (h, w)
    turned = dataclasses.replace(cam, K=K, R=R, t=t, dist=dist, size=size)
    return (Detections({**dets.views, view: dataclasses.replace(v, points=pts, size=size)}),
            dataclasses.replace(rig, cameras=tuple(turned if c.name == view else c
                                                   for c in rig.cameras)))


@pytest.mark.parametrize("turns", [1, 2, 3])
def test_a_turned_camera_syncs_as_upright(demo_detections, turns) -> None:
    dets, rig = demo_detections
    base, base_rep = keypoint_offsets(dets, "cam01", 15)
    flipped, turned = _quarter_turned(dets, rig, "cam03", turns)
    X = np.array([[0.5, 1.0, 0.3], [-0.2, 1.6, 0.1]])  # the turned camera images as turned
    assert np.allclose(turned.camera("cam03").project(X), _quarter_turned(Detections(
        {"cam03": dataclasses.replace(dets.views["cam03"], points=rig.camera("cam03").project(
            X)[None])}), rig, "cam03", turns)[0].views["cam03"].points[0], atol=1e-6)
    got_turns = {c.name: picture_turns(c) for c in turned.cameras}
    assert got_turns == {"cam01": 0, "cam02": 0, "cam03": turns, "cam04": 0}
    blind, blind_rep = keypoint_offsets(flipped, "cam01", 15)  # as before: read as upright
    if turns == 2:
        assert "cam03" in blind_rep["unsynced"]
    assert blind_rep["pairs"]["cam01-cam03"]["peak"] < 0.5
    got, rep = keypoint_offsets(flipped, "cam01", 15, got_turns)
    assert rep["turned"] == {"cam03": TURN_WORDS[turns]} and "cam03" not in rep["unsynced"]
    assert rep["pairs"]["cam01-cam03"]["peak"] > 0.7
    assert got["cam03"] == pytest.approx(base["cam03"], abs=0.05)
    assert "turned" not in base_rep  # upright rigs report as before
