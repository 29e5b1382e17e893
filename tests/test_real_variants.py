"""The real-capture path on captures other than the shipped demo: fewer videos than the
rig has cameras, a calibration read with the wrong up axis, other image sizes and
rates, broken files. Synthetic detections where the detector is not the point; the
demo's on-disk detection cache (or a few frames) where it is."""

from __future__ import annotations

import numpy as np
from test_detect_swaps import ARM_GROUP, _detections, _landmarks_3d, _rig, _swap

from nodes.anim.rig import CameraRig
from nodes.rotoscope.detect_pose import _check_up
from nodes.rotoscope.detections import Detections
from nodes.rotoscope.lr_swaps import actor_up, resolve_swaps
from nodes.rotoscope.rig_import import Z_UP_TO_Y_UP


class _Ctx:
    def __init__(self) -> None:
        self.warnings: list[str] = []

    def warn(self, msg: str) -> None:
        self.warnings.append(msg)


def _only(d: Detections, names: list[str]) -> Detections:
    return Detections({n: d.views[n] for n in names})


def test_two_videos_of_a_four_camera_rig_resolve_swaps():
    # the rig file lists every camera of the stage; only two filmed this take
    rig = _rig()
    clean = _only(_detections(rig, _landmarks_3d()), ["cam0", "cam1"])
    bad = _swap(clean, "cam1", [4, 5, 6], ARM_GROUP)
    fixed, rep = resolve_swaps(bad, rig)
    assert rep["per_view"]["cam1"]["arms"] == 3
    assert set(fixed.views) == {"cam0", "cam1"}
    for v in ("cam0", "cam1"):
        assert np.allclose(fixed.views[v].points, clean.views[v].points)


def test_the_actor_stands_up_in_a_right_rig_and_not_in_a_turned_one():
    rig = _rig()
    dets = _detections(rig, _landmarks_3d())
    up = actor_up(dets, rig)
    assert up is not None and up[1] > 0.95
    ctx = _Ctx()
    assert _check_up(ctx, dets, rig)["tilt_deg"] < 20 and not ctx.warnings
    # the same cameras read with the wrong up axis (a Y-up file taken as Z-up): the world
    # turns by (x, y, z) -> (x, z, -y) and the actor lies along -Z
    turned = CameraRig("calibrated", tuple(
        type(c)(c.name, c.K, c.R @ Z_UP_TO_Y_UP.T, c.t, c.size, c.dist) for c in rig.cameras),
        imported={"source": "calib.toml"})
    up = actor_up(dets, turned)
    assert up is not None and up[2] < -0.95
    ctx = _Ctx()
    assert _check_up(ctx, dets, turned)["tilt_deg"] > 80
    assert len(ctx.warnings) == 1 and "calib.toml" in ctx.warnings[0]
    assert "up" in ctx.warnings[0]
