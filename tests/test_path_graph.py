"""The walk-cycle path as a graph: single-view trace -> solve -> V(t) -> path -> footprints."""

from __future__ import annotations

import numpy as np
import pytest
from test_path_walk import STRIDE, side_trace_key, walk_poses

from nodes.anim.trace import Trace, ViewInfo, trace_to_dict

nodegraph = pytest.importorskip("nodegraph")


def drawings_trace() -> dict:
    """A page of keyframe drawings of one cycle, each figure drawn centred (no travel)."""
    keys = {int(f): side_trace_key(p) for f, p in walk_poses(np.arange(0, 31, 3)).items()}
    trace = Trace("humanoid17", {"side": ViewInfo("side", "page.png", (1280, 720))}, keys)
    return trace_to_dict(trace)


def _keys_to_clip(ctx, inputs: dict, params: dict) -> dict:
    """Stand-in for editing.interpolate (another stage): cubic through the keys per channel."""
    from scipy.interpolate import CubicSpline

    from nodes.anim import Clip, PoseSet

    poses = PoseSet(inputs["poses"])
    f = poses.frames.astype(float)
    t = np.arange(f[0], f[-1] + 1)
    ch = CubicSpline(f, poses.euler(), axis=0)(t)
    root = CubicSpline(f, poses.roots(), axis=0)(t)
    return {"clip": Clip(poses.skeleton, 30.0, root, ch)}


KEYS_TO_CLIP = nodegraph.NodeType(
    name="test.keys_to_clip", category="editing", doc="cubic in-betweens (test only)",
    inputs=(nodegraph.Input("poses", "poseset"),), outputs=(nodegraph.Output("clip", "clip"),),
    compute=_keys_to_clip)


def registry() -> object:
    """Only the modules this graph uses, so a half-written pack elsewhere cannot break it."""
    import importlib

    from nodes import hashers, ports

    reg = nodegraph.Registry()
    hashers.install()
    for name, parent in ports.PORT_TYPES:
        reg.add_port_type(name, parent)
    reg.add(KEYS_TO_CLIP)
    for mod in ("rotoscope.stick_trace", "rotoscope.single_view", "rotoscope.velocity_curve",
                "editing.path_map", "editing.footprints"):
        m = importlib.import_module(f"nodes.{mod}")
        for name, parent in getattr(m, "PORT_TYPES", ()):
            reg.add_port_type(name, parent)
        for nt in m.NODE_TYPES:
            reg.add(nt)
    return reg


def build(tmp_path) -> tuple[object, dict[str, str]]:
    g = nodegraph.Graph(registry(), base_dir=tmp_path)
    ids = {
        "trace": g.add_node("rotoscope.stick_trace", params={"trace": drawings_trace()}),
        "solve": g.add_node("rotoscope.single_view"),
        "vel": g.add_node("rotoscope.velocity_curve"),
        "interp": g.add_node("test.keys_to_clip"),
        "path": g.add_node("editing.path_map", params={
            "points": [[3 * np.sin(a), 3 - 3 * np.cos(a)]
                       for a in np.linspace(0, 2 * np.pi, 48, endpoint=False)],
            "kind": "catmull_rom", "closed": True}),
        "steps": g.add_node("editing.footprints", params={"fix": True, "png": "steps.png"}),
    }
    g.connect(f"{ids['trace']}.trace", f"{ids['solve']}.trace")
    g.connect(f"{ids['solve']}.poses", f"{ids['vel']}.poses")
    g.connect(f"{ids['vel']}.poses", f"{ids['interp']}.poses")
    g.connect(f"{ids['interp']}.clip", f"{ids['path']}.clip")
    g.connect(f"{ids['vel']}.velocity", f"{ids['path']}.velocity")
    g.connect(f"{ids['path']}.clip", f"{ids['steps']}.clip")
    g.connect(f"{ids['path']}.path", f"{ids['steps']}.path")
    return g, ids


def test_drawings_walk_round_a_circle(tmp_path):
    g, ids = build(tmp_path)
    g.out_dir = tmp_path  # where the PNG goes, if the engine honours it
    vel = g.evaluate(f"{ids['vel']}.velocity")
    assert vel.stride == pytest.approx(STRIDE, abs=1e-6)  # from the drawings' planted feet
    clip = g.evaluate(f"{ids['path']}.clip")
    radius = np.linalg.norm(clip.root[:, [0, 2]] - [0.0, 3.0], axis=1)
    assert np.abs(radius - 3.0).max() < 1e-3
    prints = g.evaluate(f"{ids['steps']}.footprints")
    sides = [p.side for p in prints.prints]
    assert len(sides) > 20 and all(a != b for a, b in zip(sides, sides[1:], strict=False))
    report = g.evaluate(f"{ids['steps']}.report")
    # On a 3 m circle the heading turns while both feet are down; the lock yaws the root
    # there too. What is left (~8 mm) is the in-betweens' own slide: the cubic through
    # the drawings moves the two planted feet toward each other in double support.
    assert report["max_slide_before"] > 0.02
    assert report["max_slide_after"] < 0.01
    files = g.evaluate(f"{ids['steps']}.files")
    assert files and files[0].endswith("steps.png")


def test_editing_one_drawing_resolves_one_key(tmp_path):
    g, ids = build(tmp_path)
    g.evaluate(f"{ids['solve']}.poses")
    doc = drawings_trace()
    seg = doc["keyframes"][3]["segments"]["side"]["LeftForeArm"]
    seg[1] = [seg[1][0] + 5.0, seg[1][1]]
    g.set_param(ids["trace"], "trace", doc)
    g.evaluate(f"{ids['solve']}.poses")
    assert g.stats[ids["solve"]]["keys"] == 11 + 1
