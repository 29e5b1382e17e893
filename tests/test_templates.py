"""The shipped templates run headless end to end, their outputs are valid, --set overrides
reach the output, and editing one keyframe re-runs only what depends on it."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from test_export_gltf import _validate

from nodegraph import Graph
from nodegraph.cli import main
from nodes.anim.bvh import read_bvh
from nodes.anim.trace import read_trace, trace_to_dict

ROOT = Path(__file__).resolve().parents[1]
GRAPHS = ROOT / "graphs"
TEMPLATES = ["walk_cycle", "two_view_capture", "martial_arts"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Each template evaluated once from the command line, as a user runs it."""
    out = {}
    for name in TEMPLATES:
        d = tmp_path_factory.mktemp(name)
        assert main(["run", str(GRAPHS / f"{name}.graph.json"), "--out", str(d), "--quiet"]) == 0
        out[name] = d
    return out


def _frames(path: Path) -> int:
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    return n


@pytest.mark.parametrize("name", TEMPLATES)
def test_template_outputs_are_valid(runs, name):
    d = runs[name]
    skel, clip = read_bvh(d / f"{'two_view' if name == 'two_view_capture' else name}.bvh")
    assert clip.n_frames > 20 and len(skel) == 17
    assert np.isfinite(clip.channels).all()
    glb = next(d.glob("*.glb"))
    report = _validate(glb)
    assert report["issues"]["numErrors"] == 0
    mp4 = next(d.glob("*.mp4"))
    assert _frames(mp4) == clip.n_frames
    for png in d.glob("*.png"):
        img = cv2.imread(str(png))
        assert img is not None and img.std() > 5  # not blank


@pytest.mark.parametrize("name", TEMPLATES)
def test_template_feet_stay_on_the_floor(runs, name):
    """No foot below the floor by more than 2 mm in any frame, in the BVH (joints and link
    tips) or the glTF (the skinned mesh, from the file alone); a foot down is on it."""
    from gltf_skinning import skinned_vertices

    from nodes.anim import forward_kinematics

    d = runs[name]
    stem = "two_view" if name == "two_view_capture" else name
    skel, clip = read_bvh(d / f"{stem}.bvh")
    pos, tips = forward_kinematics(skel, clip.root, clip.quats, with_tips=True)
    assert min(pos[..., 1].min(), tips[..., 1].min()) > -0.002
    verts = skinned_vertices(d / f"{stem}.glb")
    assert len(verts) == clip.n_frames and verts[..., 1].min() > -0.002
    # a planted foot (the lower ankle, hardly moving over the floor) is on the floor: the
    # lowest vertex of the mesh round it within 2 mm
    feet = [skel.index(n) for n in ("LeftFoot", "RightFoot")]
    ankles = pos[:, feet]
    speed = np.linalg.norm(np.gradient(ankles[..., [0, 2]], axis=0), axis=-1) * clip.fps
    stance = np.argmin(ankles[..., 1], axis=1)
    F = np.arange(clip.n_frames)
    planted = speed[F, stance] < 0.1
    near = np.linalg.norm(verts - ankles[F, stance][:, None, :], axis=-1) < 0.25
    low = np.where(near, verts[..., 1], np.inf).min(axis=1)
    assert planted.mean() > 0.2 and np.abs(low[planted]).max() <= 0.002


def test_template_meta_says_what_to_change_first():
    for name in TEMPLATES:
        doc = json.loads((GRAPHS / f"{name}.graph.json").read_text())
        assert doc["meta"]["title"] and len(doc["meta"]["description"]) > 80
        g = Graph.load(GRAPHS / f"{name}.graph.json")
        for entry in doc["meta"]["change_first"]:
            node, _, param = entry.split(" ")[0].partition(".")
            for p in param.split("/"):
                assert g.node(node).type.param(p.strip().split(".")[-1] if "." in p else p), entry


def test_walk_cycle_footprint_plot_and_locked_feet(runs):
    g = Graph.load(GRAPHS / "walk_cycle.graph.json")
    g.out_dir = runs["walk_cycle"]
    rep = g.evaluate("footprints.report")
    assert rep["footprints"] >= 10
    assert rep["max_slide_after"] < 0.01 < rep["max_slide_before"]


def test_set_override_changes_the_output(runs, tmp_path):
    straight = [[0, 0], [0, 3], [0, 6], [0, 9]]
    assert main(["run", str(GRAPHS / "walk_cycle.graph.json"), "--out", str(tmp_path), "--quiet",
                 "--set", f"path.points={json.dumps(straight)}", "--set", "hip_sway.factor=1.0",
                 "--set", "preview.every=8"]) == 0
    _, curved = read_bvh(runs["walk_cycle"] / "walk_cycle.bvh")
    _, line = read_bvh(tmp_path / "walk_cycle.bvh")
    assert np.abs(line.root[:, 0]).max() < 0.1  # walks straight along +z
    assert np.abs(curved.root[:, 0]).max() > 1.0  # the template's path curves away
    assert _frames(tmp_path / "walk_cycle.mp4") < _frames(runs["walk_cycle"] / "walk_cycle.mp4")


def test_editing_one_keyframe_reruns_only_downstream_keys(tmp_path):
    g = Graph.load(GRAPHS / "two_view_capture.graph.json")
    g.out_dir = tmp_path
    g.evaluate()
    total = len(g.value("triangulate.segments"))
    g.reset_stats()
    trace = read_trace(GRAPHS / "data" / "walk.trace.json")
    doc = trace_to_dict(trace)
    key = doc["keyframes"][5]
    seg = key["segments"]["front"]["LeftForeArm"]
    seg[1] = [seg[1][0] + 6.0, seg[1][1] - 4.0]  # the animator drags one endpoint
    g.set_param("trace", "file", "")
    g.set_param("trace", "trace", doc)
    g.evaluate()
    stats = g.stats
    for upstream in ("front", "side", "sync", "cameras", "figure"):
        assert stats[upstream]["evals"] == 0, upstream
    # the traced keys that were not edited are reused; only in-betweens (whose spline runs
    # through the edited key) and the edited key itself are triangulated again
    traced = sorted(k["frame"] for k in doc["keyframes"])
    redone = g.changed_keys("triangulate.segments")
    assert redone is not None and 25 in redone
    assert not set(redone) & (set(traced) - {25})
    assert stats["triangulate"]["keys"] == len(redone) < total
    assert stats["bvh"]["evals"] == 1
