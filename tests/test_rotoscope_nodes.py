"""The rotoscope nodes wired in a graph: skeleton -> rig -> triangulate -> solve -> scale ->
footholds, with granular recompute when one keyframe of the trace changes."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import nodes
from nodegraph import EvaluationError, Graph, Keyed, NodeType, Output, Param, Registry
from nodes.anim.motion import CARRIED, forward_kinematics
from nodes.anim.rig import CameraRig, ideal_trace_key, two_view_rig, write_rig
from nodes.anim.skeleton import humanoid17
from nodes.anim.trace import TraceKey, ViewInfo

SK = humanoid17()
MOCAP = Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap"
N = 8
_rng = np.random.default_rng(7)
ROOTS = np.column_stack([_rng.uniform(-0.3, 0.3, N), np.full(N, 0.95),
                         _rng.uniform(-0.3, 0.3, N)])
QUATS = Rotation.from_euler("ZXY", _rng.uniform(-35, 35, (N * 17, 3)), degrees=True) \
    .as_quat().reshape(N, 17, 4)


def _trace(ctx, inputs, params):
    rig = two_view_rig(params["method"])
    scale = 200.0 if params["method"] == "orthogonal" else 1.0
    keys = {}
    for k in range(N):
        q = QUATS[k].copy()
        if k == params["edit"]:  # an edited keyframe: bend the left elbow
            i = SK.index("LeftForeArm")
            q[i] = (Rotation.from_euler("z", 40, degrees=True) * Rotation.from_quat(q[i])).as_quat()
        key = ideal_trace_key(rig, SK, 10 * k, ROOTS[k], q, scale, "all")
        if k == params["drop"]:  # one link not traced in the side view
            side = {n: s for n, s in key.segments["side"].items() if n != "RightArm"}
            key = TraceKey(10 * k, {"front": key.segments["front"], "side": side},
                           key.twist, key.root)
        keys[10 * k] = key
    views = {c.name: ViewInfo(c.name, f"{c.name}.mp4", c.size) for c in rig.cameras}
    return {"trace": Keyed(keys, meta={"skeleton": SK.name, "views": views})}


TRACE = NodeType(
    name="test.ideal_trace", category="test", doc="ideal traces of fixed random poses",
    outputs=(Output("trace", "trace"),),
    params=(Param("method", "choice", "perspective", choices=("orthogonal", "perspective")),
            Param("edit", "int", -1), Param("drop", "int", -1)),
    compute=_trace)


@pytest.fixture
def graph() -> Graph:
    reg = Registry()
    nodes.register(reg)
    reg.add(TRACE)
    return Graph(reg)


def build(g: Graph, method: str) -> dict[str, str]:
    ids = {"sk": g.add_node("rotoscope.skeleton"),
           "rig": g.add_node("rotoscope.camera_rig", params={"method": method}),
           "tr": g.add_node("test.ideal_trace", params={"method": method}),
           "tri": g.add_node("rotoscope.triangulate"),
           "solve": g.add_node("rotoscope.solve"),
           "bv": g.add_node("rotoscope.bounding_volume_scale"),
           "foot": g.add_node("rotoscope.footholds", params={"fix": False})}
    for src, dst in [("tr.trace", "tri.trace"), ("rig.rig", "tri.rig"),
                     ("sk.skeleton", "tri.skeleton"),
                     ("tri.segments", "solve.segments"), ("sk.skeleton", "solve.skeleton"),
                     ("solve.poses", "bv.poses"), ("tri.segments", "bv.segments"),
                     ("bv.poses", "foot.poses")]:
        a, b = src.split("."), dst.split(".")
        g.connect(f"{ids[a[0]]}.{a[1]}", f"{ids[b[0]]}.{b[1]}")
    return ids


def positions(poses) -> np.ndarray:
    frames = sorted(poses)
    return forward_kinematics(SK, np.array([poses[f].root for f in frames]),
                              np.array([poses[f].quats for f in frames]))


@pytest.mark.parametrize("method", ["orthogonal", "perspective"])
def test_pipeline_recovers_the_poses(graph: Graph, method: str) -> None:
    ids = build(graph, method)
    graph.evaluate()
    assert not graph.errors, graph.errors
    poses = graph.value(f"{ids['foot']}.poses")
    assert sorted(poses) == [10 * k for k in range(N)]
    assert poses.meta is SK or poses.meta == SK
    assert np.abs(positions(poses) - forward_kinematics(SK, ROOTS, QUATS)).max() < 1e-9
    rep = graph.value(f"{ids['solve']}.report")
    assert rep["check_deg_max"] < 1e-6
    tri = graph.value(f"{ids['tri']}.report")
    assert tri["method"] == method and tri["reproj_px_max"] < 1e-6
    bv = graph.value(f"{ids['bv']}.report")
    if method == "orthogonal":
        assert bv["ratio_median"] == pytest.approx(200.0)


def test_editing_one_keyframe_resolves_only_its_window(graph: Graph) -> None:
    ids = build(graph, "perspective")
    graph.evaluate()
    before = graph.value(f"{ids['solve']}.poses")
    graph.reset_stats()
    graph.set_param(ids["tr"], "edit", 4)
    graph.evaluate()
    stats = graph.stats
    assert stats[ids["tri"]]["keys"] == 1  # LOCAL: only the edited keyframe
    assert stats[ids["solve"]]["keys"] <= 1 + 2 * 3  # window(3) around it
    after = graph.value(f"{ids['solve']}.poses")
    i = SK.index("LeftForeArm")
    assert not np.allclose(after[40].quats[i], before[40].quats[i])
    assert np.allclose(after[30].quats, before[30].quats)


def test_missing_link_is_carried_in_the_graph(graph: Graph) -> None:
    ids = build(graph, "perspective")
    graph.set_param(ids["tr"], "drop", 3)
    graph.evaluate()
    poses = graph.value(f"{ids['solve']}.poses")
    i = SK.index("RightArm")
    assert poses[30].provenance["RightArm"] == CARRIED
    assert np.allclose(poses[30].quats[i], poses[20].quats[i])
    rep = graph.value(f"{ids['solve']}.report")
    assert rep["per_key"][30]["carried"] == ["RightArm"]
    tri = graph.value(f"{ids['tri']}.report")
    assert tri["per_key"][30]["missing"]["side"] == ["RightArm"]


def test_overrides_param_from_json_text(graph: Graph) -> None:
    ids = build(graph, "perspective")
    graph.set_param(ids["solve"], "overrides", json.dumps({"20": {"Head": [0, 15, 0]}}),
                    from_text=True)
    graph.evaluate()
    assert not graph.errors, graph.errors
    poses = graph.value(f"{ids['solve']}.poses")
    assert poses[20].provenance["Head"] == "hand-set"
    graph.set_param(ids["solve"], "overrides", {"20": {"Tail": [0, 15, 0]}})
    with pytest.raises(EvaluationError, match="Tail"):
        graph.evaluate()


def test_calibrated_rig_file_and_bvh_skeleton(graph: Graph, tmp_path) -> None:
    rig_path = write_rig(CameraRig("calibrated", two_view_rig().cameras), tmp_path / "r.json")
    r = graph.add_node("rotoscope.camera_rig", params={"method": "calibrated",
                                                      "file": str(rig_path)})
    s = graph.add_node("rotoscope.skeleton", params={
        "source": "bvh", "file": str(MOCAP / "walk_05_01.bvh"),
        "scale": 0.056444})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        graph.evaluate()
    rig = graph.value(f"{r}.rig")
    assert rig.method == "calibrated" and rig.names == ["front", "side"]
    sk = graph.value(f"{s}.skeleton")
    rep = graph.value(f"{s}.report")
    assert "LHipJoint" not in sk.links and rep["not_traced"]["Hips"] == "zero-length bone"
    graph.add_node("rotoscope.camera_rig", params={"method": "calibrated"})
    with pytest.raises(EvaluationError, match="rig file"):
        graph.evaluate()


def test_scale_report_holds_each_keys_placement(graph: Graph) -> None:
    """The report is assembled from the per-key entries (not placed again in finish): each
    key's entry is what `place_root` gives for that key's pose and segments."""
    from nodes.rotoscope.bounding_volume_scale import place_root

    ids = build(graph, "orthogonal")
    graph.evaluate()
    poses, segs = graph.value(f"{ids['solve']}.poses"), graph.value(f"{ids['tri']}.segments")
    rep = graph.value(f"{ids['bv']}.report")
    assert list(rep["per_key"]) == sorted(poses)
    for k in poses:
        assert rep["per_key"][k] == place_root(poses[k], segs[k])[1]
    assert graph.value(f"{ids['bv']}.entries")[k] == rep["per_key"][k]


@pytest.mark.parametrize("method", ["orthogonal", "perspective"])
def test_scale_batched_equals_per_key_bit_for_bit(graph: Graph, method: str) -> None:
    """compute_keys (world rotations of every key in one pass) gives exactly the per-key
    path's poses and report: a chunked or edited evaluation must not move a bit."""
    import dataclasses

    from nodes.rotoscope.bounding_volume_scale import BOUNDING_VOLUME_SCALE

    ids = build(graph, method)
    graph.evaluate()
    per_key = Registry(port_types=list(graph.registry.port_types().items()))
    for t in graph.registry.types():
        per_key.add(dataclasses.replace(t, compute_keys=None)
                    if t.name == BOUNDING_VOLUME_SCALE.name else t)
    other = Graph.from_document(graph.to_document(), None, per_key)
    other.evaluate()
    a, b = graph.value(f"{ids['bv']}.poses"), other.value(f"{ids['bv']}.poses")
    assert list(a) == list(b)
    for k in a:
        assert a[k].root.tobytes() == b[k].root.tobytes()
        assert a[k].quats.tobytes() == b[k].quats.tobytes()
    assert json.dumps(graph.value(f"{ids['bv']}.report")) == \
        json.dumps(other.value(f"{ids['bv']}.report"))
