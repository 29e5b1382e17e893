"""The real-capture path on captures other than the shipped demo: fewer videos than the
rig has cameras, a calibration read with the wrong up axis, other image sizes and
rates, broken files. Synthetic detections where the detector is not the point; the
demo's on-disk detection cache (or a few frames) where it is."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_detect_swaps import ARM_GROUP, _detections, _landmarks_3d, _rig, _swap

from nodes.anim.rig import CameraRig
from nodes.rotoscope.detect_pose import _check_up, frame_ranges
from nodes.rotoscope.detections import Detections
from nodes.rotoscope.lr_swaps import actor_up, resolve_swaps
from nodes.rotoscope.rig_import import Z_UP_TO_Y_UP

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "graphs" / "data" / "real"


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


def _clip(path, frames: list[int], blank: set[int], scale: float = 0.5) -> None:
    """Some frames of the demo's cam01, downscaled (fast to detect), some blacked out."""
    import cv2

    src = cv2.VideoCapture(str(DEMO / "cam01.mp4"))
    out = None
    for i in range(max(frames) + 1):
        ok, img = src.read()
        assert ok
        if i not in frames:
            continue
        img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        if i in blank:
            img[:] = 0
        if out is None:
            h, w = img.shape[:2]
            out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 60.0, (w, h))
        out.write(img)
    out.release()


def test_frames_without_a_person_are_warned_with_their_ranges(tmp_path):
    pytest.importorskip("mediapipe")
    from nodegraph.document import graph_from_document

    folder = tmp_path / "views"
    folder.mkdir()
    _clip(folder / "cam01.mp4", list(range(10)), blank={3, 4, 5, 8})
    doc = {"format": "rotograph.graph", "version": 1, "links": [], "nodes": {"detect": {
        "type": "rotoscope.detect_pose", "params": {
            "videos": str(folder / "*.mp4"), "frames": "all", "sync": "none",
            "swaps": "time", "cache_dir": str(tmp_path / "cache")}}}}
    g = graph_from_document(doc, ROOT)
    g.evaluate("detect.report")
    assert g.outputs("detect")["report"]["no_person"]["cam01"] == [3, 4, 5, 8]
    said = [w for w in g.warnings("detect") if "no person" in w]
    assert len(said) == 1 and "4 of its 10 frames" in said[0] and "3-5, 8" in said[0]


def test_frame_ranges_reads_as_runs():
    assert frame_ranges([9, 3, 4, 5, 11, 12]) == "3-5, 9, 11-12"
    assert frame_ranges(list(range(0, 40, 2)), most=3) == "0, 2, 4 and 17 more runs"
