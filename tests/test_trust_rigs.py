"""Impossible camera rigs are errors naming the problem (never garbage with exit 0); a
result that reprojects far from the trace is a warning naming keyframes and links."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from nodegraph import Graph
from nodes.anim.camera import Camera, front_camera
from nodes.anim.rig import rig_to_dict, two_view_rig
from nodes.rotoscope.rig_checks import camera_problems, rig_problems

ROOT = Path(__file__).resolve().parents[1]
GRAPH = ROOT / "graphs" / "two_view_capture.graph.json"


def _cam(c: Camera, **changes) -> dict:
    d = c.to_dict()
    d.update({k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in changes.items()})
    return d


def _rig_file(tmp_path: Path, front: dict, side: dict) -> Path:
    rig = two_view_rig("perspective", 4.0, 50.0, (640, 360), (0.0, 0.85, 0.0))
    doc = rig_to_dict(rig)
    doc["method"] = "calibrated"
    doc["cameras"] = [front, side]
    p = tmp_path / "rig.json"
    p.write_text(json.dumps(doc))  # NaN is written as NaN, as a broken tool would
    return p


def _graph(tmp_path: Path, rig_file: Path | None = None) -> Graph:
    g = Graph.load(GRAPH)
    g.out_dir = tmp_path / "out"
    g.disconnect("triangulate.trace")
    g.connect("trace.trace", "triangulate.trace")  # the keyframes as traced
    if rig_file is not None:
        g.set_param("cameras", "method", "calibrated")
        g.set_param("cameras", "file", str(rig_file))
    return g


RIG = two_view_rig("perspective", 4.0, 50.0, (640, 360), (0.0, 0.85, 0.0))
F, S = RIG.cameras
K_SINGULAR = np.diag([0.0, 0.0, 1.0])
K_NAN = F.K.copy()
K_NAN[0, 0] = np.nan
FLIP = Rotation.from_euler("y", 180, degrees=True).as_matrix()

# (name, front camera, side camera, node that fails, words of its error)
IMPOSSIBLE = [
    ("singular K", _cam(F, K=K_SINGULAR), _cam(S), "cameras", "focal lengths"),
    ("NaN in K", _cam(F, K=K_NAN), _cam(S), "cameras", "K is not a finite"),
    ("R = 0", _cam(F, R=np.zeros((3, 3))), _cam(S), "cameras", "not orthonormal"),
    ("non-orthonormal R", _cam(F, R=F.R * 1.3), _cam(S), "cameras", "not orthonormal"),
    ("mirror R", _cam(F, R=-F.R, t=-F.t), _cam(S), "cameras", "reflection"),
    ("coincident centres", _cam(F), _cam(F, name="side"), "cameras", "in one place"),
    ("both on one axis", _cam(F),
     _cam(front_camera(8.0, 50.0, (640, 360), (0.0, 0.85, 0.0)), name="side"), "cameras",
     "on one axis"),
    ("side camera facing away", _cam(F), _cam(S, R=FLIP @ S.R, t=FLIP @ S.t), "triangulate",
     "behind camera 'side'"),
]


@pytest.mark.parametrize("name,front,side,node,words", IMPOSSIBLE,
                         ids=[c[0] for c in IMPOSSIBLE])
def test_an_impossible_rig_is_an_error_naming_the_problem(tmp_path, name, front, side, node,
                                                          words):
    g = _graph(tmp_path, _rig_file(tmp_path, front, side))
    g.evaluate("triangulate", raise_errors=False)
    assert node in g.errors, f"{name}: no error"
    msg = g.errors[node].message
    assert words in msg, msg
    assert "Traceback" not in msg and "LinAlgError" not in msg
    assert g.errors["triangulate"].upstream in (None, "cameras")


def test_the_sample_rig_passes_and_a_bad_trace_segment_is_a_named_warning(tmp_path):
    g = _graph(tmp_path)
    g.evaluate("triangulate")
    assert not [w for w in g.warnings("triangulate") if "reprojection" in w]
    doc = json.loads((GRAPH.parent / "data" / "walk.trace.json").read_text())
    key = sorted(k["frame"] for k in doc["keyframes"])[1]
    for k in doc["keyframes"]:
        if k["frame"] == key:
            seg = k["segments"]["side"]["LeftForeArm"]
            seg[1] = [seg[1][0] + 150.0, seg[1][1] - 120.0]  # the tip dragged far off
    p = tmp_path / "walk.trace.json"
    p.write_text(json.dumps(doc))
    g.set_param("trace", "file", str(p))
    g.evaluate("triangulate")
    warned = [w for w in g.warnings("triangulate") if "reprojection error beyond" in w]
    assert warned and f"keyframes {key}" in warned[0] and "LeftForeArm" in warned[0]


def test_rig_checks_accept_the_shipped_rigs():
    for method in ("orthogonal", "perspective"):
        assert rig_problems(two_view_rig(method)) == []
    assert camera_problems(F) == []
