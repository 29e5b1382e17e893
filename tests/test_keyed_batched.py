"""Batched keyed nodes (`compute_keys`) give the per-key path's results, key for key, on
the shared traces (sample walk, sample kick) and the CMU walks; one call per dirty batch."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from mocap_walks import CLIPS, MOCAP, load

from nodegraph import Graph, Registry
from nodegraph.hashing import value_hash
from nodegraph.registry import default_registry
from nodes.anim.rig import ideal_trace_key, two_view_rig
from nodes.anim.trace import Trace, TraceKey, ViewInfo, trace_to_dict

DATA = Path(__file__).resolve().parents[1] / "graphs" / "data"
TOL = 1e-12


def per_key_registry() -> Registry:
    """The installed nodes with their batched functions taken away: the per-key path."""
    base = default_registry()
    reg = Registry(port_types=list(base.port_types().items()))
    for nt in base.types():
        reg.add(dataclasses.replace(nt, compute_keys=None) if nt.compute_keys and nt.compute_key
                else nt)
    return reg


def solve_graph(reg: Registry, trace: dict | str, rig: dict, solve: dict,
                figure: dict | None = None, refine: dict | None = None) -> Graph:
    """trace -> triangulate -> solve, and with `refine` (its params) a constrained solve
    "fit" after it."""
    g = Graph(reg, base_dir=DATA)
    src = {"file": trace} if isinstance(trace, str) else {"trace": trace}
    g.add_node("rotoscope.stick_trace", "trace", src)
    g.add_node("rotoscope.skeleton", "figure", figure or {"source": "humanoid17"})
    g.add_node("rotoscope.camera_rig", "cameras", rig)
    g.add_node("rotoscope.triangulate", "tri")
    g.add_node("rotoscope.solve", "solve", solve)
    for a, b in [("trace.trace", "tri.trace"), ("cameras.rig", "tri.rig"),
                 ("figure.skeleton", "tri.skeleton"), ("tri.segments", "solve.segments"),
                 ("figure.skeleton", "solve.skeleton")]:
        g.connect(a, b)
    if refine is not None:
        g.add_node("rotoscope.constrained_solve", "fit", refine)
        for a, b in [("trace.trace", "fit.trace"), ("cameras.rig", "fit.rig"),
                     ("figure.skeleton", "fit.skeleton"), ("solve.poses", "fit.poses")]:
            g.connect(a, b)
    return g


def assert_same_segments(a, b) -> None:
    assert list(a) == list(b)
    for k in a:
        sa, sb = a[k], b[k]
        assert sorted(sa.segments) == sorted(sb.segments) and sa.missing == sb.missing
        for n in sa.segments:
            assert np.max(np.abs(sa.segments[n] - sb.segments[n])) <= TOL
            assert abs(sa.reproj_px[n] - sb.reproj_px[n]) <= TOL
        assert (sa.root is None) == (sb.root is None)


def assert_same_poses(a, b) -> None:
    assert list(a) == list(b)
    for k in a:
        pa, pb = a[k], b[k]
        assert pa.provenance == pb.provenance, k
        assert np.max(np.abs(pa.quats - pb.quats)) <= TOL, k
        assert np.max(np.abs(pa.root - pb.root)) <= TOL, k


def both_ways(trace, rig, solve, figure=None, refine=None) -> tuple[Graph, Graph]:
    out = []
    for reg in (default_registry(), per_key_registry()):
        g = solve_graph(reg, trace, rig, solve, figure, refine)
        g.evaluate("fit.poses" if refine is not None else "solve.poses")
        out.append(g)
    return out[0], out[1]


def compare(batched: Graph, per_key: Graph) -> None:
    assert_same_segments(batched.value("tri.segments"), per_key.value("tri.segments"))
    assert_same_poses(batched.value("solve.poses"), per_key.value("solve.poses"))
    if "fit" in batched.nodes:
        assert_same_poses(batched.value("fit.poses"), per_key.value("fit.poses"))
        assert_close(batched.value("fit.report"), per_key.value("fit.report"))
    assert_close(batched.value("solve.report"), per_key.value("solve.report"))
    assert_close(batched.value("tri.report"), per_key.value("tri.report"))


def assert_close(a, b, where: str = "report") -> None:
    """Equal structure, floats within TOL (reports are sums over the same numbers)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and sorted(a, key=str) == sorted(b, key=str), where
        for k in a:
            assert_close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_close(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and not isinstance(b, str):
        assert abs(a - b) <= TOL * max(1.0, abs(a)), where
    else:
        assert a == b, where


PERSPECTIVE = {"method": "perspective", "distance": 4.0, "fov": 50.0, "width": 640,
               "height": 360, "focal_point": [0.0, 0.85, 0.0]}


@pytest.mark.parametrize("trace", ["walk.trace.json", "kick_punch.trace.json"])
@pytest.mark.parametrize("solve, refine", [
    ({"aim": "tip"}, None),
    ({"aim": "segment"}, None),
    ({"aim": "tip"}, {}),
    ({"aim": "tip"}, {"temporal": 1.0}),
    ({"aim": "tip"}, {"temporal": 1.0, "scope": "window"}),
])
def test_shared_traces_batched_equals_per_key(trace, solve, refine):
    compare(*both_ways(trace, PERSPECTIVE, solve, refine=refine))


def cmu_trace(holes: bool) -> dict:
    """A CMU walk traced ideally in two views; with `holes`, links left out here and there
    (so the solve carries rotations inside its window) and a run of untraced keys."""
    sk, frames, roots, quats = load("walk_05_01", step=6)
    rig = two_view_rig("perspective", 4.0, 50.0, (1280, 720), (0.0, 0.9, 0.0))
    keys = {}
    rng = np.random.default_rng(3)
    for f, r, q in zip(frames, roots, quats, strict=True):
        k = ideal_trace_key(rig, sk, int(f), r, q)
        segs = {v: dict(ls) for v, ls in k.segments.items()}
        if holes and rng.random() < 0.4:
            for view in segs:
                for name in rng.choice(sorted(segs[view]), 3, replace=False):
                    segs[view].pop(str(name), None)
        keys[int(f)] = TraceKey(k.frame, segs, k.twist, k.root)
    views = {c.name: ViewInfo(c.name, "", c.size) for c in rig.cameras}
    return trace_to_dict(Trace(sk.name, views, keys))


CMU_FIGURE = {"source": "bvh", "file": str(MOCAP / "walk_05_01.bvh"), "scale": CLIPS["walk_05_01"]}
CMU_RIG = dict(PERSPECTIVE, width=1280, height=720, focal_point=[0.0, 0.9, 0.0])


@pytest.mark.parametrize("holes", [False, True])
def test_cmu_walk_batched_equals_per_key(holes):
    trace = cmu_trace(holes)
    frames = [k["frame"] for k in trace["keyframes"]]
    overrides = {str(frames[5]): {"LeftForeArm": [10.0, 0.0, 5.0]},
                 str(frames[9]): {"Spine": [0.0, 4.0, 0.0]}}
    batched, per_key = both_ways(trace, CMU_RIG, {"aim": "tip",
                                                  "overrides": overrides}, CMU_FIGURE)
    compare(batched, per_key)
    provs = {v for p in batched.value("solve.poses").values() for v in p.provenance.values()}
    if holes:
        assert "carried" in provs  # the window re-solve path ran


def test_edit_recomputes_one_window_in_one_call():
    trace = cmu_trace(False)
    g = solve_graph(default_registry(), trace, CMU_RIG, {"aim": "tip"},
                    CMU_FIGURE)
    g.evaluate("solve.poses")
    n = len(trace["keyframes"])
    assert g.stats["tri"]["keys"] == n and g.stats["solve"]["keys"] == n
    edited = trace["keyframes"][10]
    edited["segments"]["front"]["LeftForeArm"][1][0] += 7.0
    g.set_param("trace", "trace", trace)
    g.evaluate("solve.poses")
    assert g.stats["tri"]["keys"] == n + 1
    # the keys whose window holds it: itself and the 3 after it (which may carry from it)
    assert g.stats["solve"]["keys"] == n + 4
    assert g.changed_keys("tri.segments") == [edited["frame"]]
    fresh = solve_graph(per_key_registry(), trace, CMU_RIG, {"aim": "tip"},
                        CMU_FIGURE)
    fresh.evaluate("solve.poses")
    assert_same_poses(g.value("solve.poses"), fresh.value("solve.poses"))
    # the reports re-made only for the edited keys equal the whole clip's made afresh
    assert_close(g.value("solve.report"), fresh.value("solve.report"))
    assert_close(g.value("tri.report"), fresh.value("tri.report"))


def test_edit_making_a_link_untriangulable_reports_as_fresh():
    """The memoised per-key warning parts (trace_gaps, pose_gaps, far links) follow an
    edit both ways: a link dropped from one view at one key, then traced again."""
    trace = cmu_trace(False)
    g = solve_graph(default_registry(), trace, CMU_RIG, {"aim": "tip"}, CMU_FIGURE)
    g.evaluate("solve.poses", "solve.report", "tri.report")
    edited = trace["keyframes"][10]
    kept = edited["segments"]["front"].pop("LeftForeArm")
    for step in ("dropped", "restored"):
        g.set_param("trace", "trace", trace)
        g.evaluate("solve.poses", "solve.report", "tri.report")
        fresh = solve_graph(per_key_registry(), trace, CMU_RIG, {"aim": "tip"}, CMU_FIGURE)
        fresh.evaluate("solve.poses", "solve.report", "tri.report")
        lost = g.value("tri.report")["untriangulable"]
        assert (edited["frame"] in lost) == (step == "dropped")
        assert_close(g.value("tri.report"), fresh.value("tri.report"))
        assert_close(g.value("solve.report"), fresh.value("solve.report"))
        for node in ("tri", "solve"):
            assert g.warnings(node) == fresh.warnings(node), (step, node)
        # the engine's output hashes, kept per key between edits, are the values' hashes
        for node, port in (("tri", "segments"), ("solve", "poses")):
            assert g.node_state(node).out_hashes[port] == value_hash(g.value(f"{node}.{port}"))
        edited["segments"]["front"]["LeftForeArm"] = kept


# --- joint_merge, foreshortening, single_view, interpolate: batched == per key ----------

def trace_keys(name: str) -> dict:
    """The shared trace `name` as its Keyed (parsed by the stick_trace node)."""
    g = Graph(default_registry(), base_dir=DATA)
    g.add_node("rotoscope.stick_trace", "trace", {"file": name})
    return g.evaluate("trace.trace")


def assert_same_trace(a, b) -> None:
    assert list(a) == list(b)
    for k in a:
        ka, kb = a[k], b[k]
        assert sorted(ka.segments) == sorted(kb.segments) and sorted(ka.root) == sorted(kb.root)
        for v in ka.segments:
            assert list(ka.segments[v]) == list(kb.segments[v])
            for n in ka.segments[v]:
                assert np.max(np.abs(ka.segments[v][n] - kb.segments[v][n])) <= TOL, (k, v, n)
        for v in ka.root:
            assert np.max(np.abs(ka.root[v] - kb.root[v])) <= TOL
        assert ka.twist == kb.twist and ka.confidence == kb.confidence


@pytest.mark.parametrize("trace", ["walk.trace.json", "kick_punch.trace.json"])
def test_joint_merge_batched_equals_per_key_and_the_per_view_merge(trace):
    from nodes.anim.skeleton import humanoid17
    from nodes.rotoscope.joint_merge import merged_view, point_map

    outs = []
    for reg in (default_registry(), per_key_registry()):
        g = solve_graph(reg, trace, PERSPECTIVE, {"aim": "tip"})
        g.add_node("rotoscope.joint_merge", "merge")
        g.disconnect("tri.trace")
        for a, b in [("trace.trace", "merge.trace"), ("figure.skeleton", "merge.skeleton"),
                     ("merge.trace", "tri.trace")]:
            g.connect(a, b)
        g.evaluate("solve.poses")
        outs.append(g)
    assert_same_trace(outs[0].value("merge.trace"), outs[1].value("merge.trace"))
    compare(*outs)
    pm, raw = point_map(humanoid17()), outs[0].value("trace.trace")
    merged = outs[0].value("merge.trace")
    for k in list(raw)[::3]:  # the vectorised merge against the per-view loop
        for v, links in raw[k].segments.items():
            want, root = merged_view(pm, dict(links), raw[k].root.get(v))
            for n, seg in want.items():
                assert np.max(np.abs(merged[k].segments[v][n] - seg)) <= TOL
            if root is not None:
                assert np.max(np.abs(merged[k].root[v] - root)) <= TOL


def test_joint_merge_keeps_detection_confidences():
    from nodes.anim.skeleton import humanoid17
    from nodes.rotoscope.joint_merge import merge_key

    key = next(iter(trace_keys("walk.trace.json").values()))
    conf = {v: {n: (0.5, 0.9) for n in links} for v, links in key.segments.items()}
    key = TraceKey(key.frame, key.segments, key.twist, key.root, confidence=conf)
    merged = merge_key(humanoid17(), key)
    assert merged.confidence == key.confidence
    assert merged.content_key() != key.content_key()  # the points moved: a new hash


FORESHORTEN = {"stack": [["v", 35.0], ["u", 12.0]],
               "per_key": {"4": [["v", -20.0]], "7": [["n", 30.0], ["u", 25.0]]}}


@pytest.mark.parametrize("views", ["", "side"])
def test_foreshortening_batched_equals_per_key_and_the_closed_form(views):
    from nodes.rotoscope.foreshortening import correction_matrix, key_rotation

    outs = []
    for reg in (default_registry(), per_key_registry()):
        g = Graph(reg, base_dir=DATA)
        g.add_node("rotoscope.stick_trace", "trace", {"file": "walk.trace.json"})
        g.add_node("rotoscope.foreshortening", "fs", dict(FORESHORTEN, views=views))
        g.connect("trace.trace", "fs.trace")
        outs.append(g.evaluate("fs.trace"))
    assert_same_trace(*outs)
    raw = trace_keys("walk.trace.json")
    flip = np.diag([1.0, -1.0])
    for k, key in raw.items():
        a = flip @ correction_matrix(key_rotation(k, dict(FORESHORTEN))) @ flip
        for v, links in key.segments.items():
            c = key.root.get(v, next(iter(links.values()))[0])
            for n, s in links.items():
                want = (s - c) @ a.T + c if views in ("", v) else s
                assert np.max(np.abs(outs[0][k].segments[v][n] - want)) <= TOL


@pytest.mark.parametrize("trace, params", [
    ("walk.trace.json", {"view": "side", "plane": "side"}),
    ("walk.trace.json", {"view": "side", "plane": "side", "second_view": "front",
                         "metres_per_pixel": 0.004}),
    ("walk_drawings.trace.json", {"plane": "side", "floor_v": 370.0,
                                  "image_size": [1200.0, 420.0]}),
])
def test_single_view_batched_equals_per_key_and_its_check(trace, params):
    from nodes.anim.skeleton import humanoid17
    from nodes.rotoscope.single_view import solve_single_view

    outs = []
    for reg in (default_registry(), per_key_registry()):
        g = Graph(reg, base_dir=DATA)
        g.add_node("rotoscope.stick_trace", "trace", {"file": trace})
        g.add_node("rotoscope.single_view", "sv", params)
        g.connect("trace.trace", "sv.trace")
        g.evaluate("sv.poses", "sv.report")
        outs.append(g)
    assert_same_poses(outs[0].value("sv.poses"), outs[1].value("sv.poses"))
    report = outs[0].value("sv.report")
    assert_close(report, outs[1].value("sv.report"))
    raw = outs[0].value("trace.trace")
    opts = {k: v for k, v in params.items() if k not in ("view",)}
    opts["image_size"] = tuple(int(x) for x in opts["image_size"]) if "image_size" in opts \
        else None
    for k, key in raw.items():  # the vectorised check against the per-key solve's own
        view = params.get("view") or next(iter(key.segments))
        ref = solve_single_view(key, humanoid17(), view, **opts)
        want = max(ref.residual_deg.values(), default=0.0)
        assert abs(report["max_residual_deg"][k] - want) <= 1e-9


@pytest.mark.parametrize("method, rotation", [("bspline", "euler"), ("catmull_rom", "euler"),
                                              ("linear", "quaternion"),
                                              ("bspline", "quaternion")])
def test_interpolate_batched_equals_per_key(method, rotation):
    outs = []
    for reg in (default_registry(), per_key_registry()):
        g = solve_graph(reg, "kick_punch.trace.json", PERSPECTIVE, {"aim": "tip"})
        g.add_node("editing.interpolate", "interp", {"method": method, "rotation": rotation,
                                                     "source_fps": 30.0, "fps": 24.0})
        g.connect("solve.poses", "interp.poses")
        outs.append(g.evaluate("interp.samples", "interp.clip"))
    a, b = outs
    assert list(a["interp.samples"]) == list(b["interp.samples"])
    for k in a["interp.samples"]:
        assert np.array_equal(a["interp.samples"][k], b["interp.samples"][k]), k
    assert np.array_equal(a["interp.clip"].channels, b["interp.clip"].channels)


def counting_registry(calls: dict[str, list[int]]) -> Registry:
    """The installed nodes, each compute_keys call recorded (node id -> batch sizes)."""
    base = default_registry()
    reg = Registry(port_types=list(base.port_types().items()))
    for nt in base.types():
        if nt.compute_keys is not None:
            def counted(ctx, keys, inputs, params, _fn=nt.compute_keys):
                calls.setdefault(ctx.node_id, []).append(len(keys))
                return _fn(ctx, keys, inputs, params)
            nt = dataclasses.replace(nt, compute_keys=counted)
        reg.add(nt)
    return reg


def test_full_evaluation_calls_each_batched_node_once_per_dirty_batch():
    """Every batched keyed node (joint_merge, triangulate, solve, constrained_solve,
    foreshortening, single_view, interpolate) gets the whole clip in one call, and an edit
    of one keyframe in one more call holding only the dirty keys."""
    calls: dict[str, list[int]] = {}
    trace = cmu_trace(False)
    g = solve_graph(counting_registry(calls), trace, CMU_RIG, {"aim": "tip"}, CMU_FIGURE,
                    refine={})
    g.add_node("rotoscope.joint_merge", "merge")
    g.disconnect("tri.trace")
    for a, b in [("trace.trace", "merge.trace"), ("figure.skeleton", "merge.skeleton"),
                 ("merge.trace", "tri.trace")]:
        g.connect(a, b)
    g.add_node("rotoscope.foreshortening", "fs", {"stack": [["v", 20.0]], "views": "side"})
    g.add_node("rotoscope.single_view", "sv", {"view": "side", "plane": "side"})
    g.add_node("editing.interpolate", "interp")
    for a, b in [("trace.trace", "fs.trace"), ("fs.trace", "sv.trace"),
                 ("figure.skeleton", "sv.skeleton"), ("fit.poses", "interp.poses")]:
        g.connect(a, b)
    targets = ("fit.poses", "fit.report", "sv.poses", "sv.report", "interp.clip")
    g.evaluate(*targets)
    n = len(trace["keyframes"])
    batched = ("merge", "tri", "solve", "fit", "fs", "sv", "interp")
    assert calls == {b: [n] for b in batched}
    trace["keyframes"][10]["segments"]["side"]["LeftForeArm"][1][0] += 5.0
    g.set_param("trace", "trace", trace)
    g.evaluate(*targets)
    sizes = {b: calls[b][1:] for b in batched}
    # one call each, with the edited key's window only: LOCAL 1, solve 1 + 3 after it,
    # constrained 2 each side of the keys solve changed, interpolate 3 each side of those
    assert sizes["merge"] == sizes["tri"] == sizes["fs"] == sizes["sv"] == [1]
    assert sizes["solve"] == [4] and len(sizes["fit"]) == len(sizes["interp"]) == 1
    assert sizes["fit"][0] <= 8 and sizes["interp"][0] <= 14


def test_stick_trace_edit_parses_only_the_edited_key():
    """The trace node keeps last time's parsed keys (by a digest of each keyframe object):
    an edit hands on the same key objects for the untouched keyframes, so they hash as
    before for free; an edit made in place in the caller's dict is seen."""
    trace = cmu_trace(False)
    g = Graph(default_registry(), base_dir=DATA)
    g.add_node("rotoscope.stick_trace", "trace", {"trace": trace})
    first = g.evaluate("trace.trace")
    trace["keyframes"][10]["segments"]["front"]["LeftForeArm"][1][0] += 7.0  # in place
    g.set_param("trace", "trace", trace)
    second = g.evaluate("trace.trace")
    edited = trace["keyframes"][10]["frame"]
    assert [k for k in first if first[k] is not second[k]] == [edited]
    assert second[edited].segments["front"]["LeftForeArm"][1][0] == \
        first[edited].segments["front"]["LeftForeArm"][1][0] + 7.0
    fresh = Graph(default_registry(), base_dir=DATA)
    fresh.add_node("rotoscope.stick_trace", "trace", {"trace": trace})
    assert value_hash(fresh.evaluate("trace.trace")) == value_hash(second)
    assert fresh.evaluate("trace.report") == g.evaluate("trace.report")


@pytest.mark.parametrize("refine, refit", [({}, 1), ({"temporal": 1.0, "scope": "window"}, 5),
                                           ({"temporal": 1.0}, None)])
def test_constrained_edit_refits_the_keys_its_params_need(refine, refit):
    """Temporal pull off: each key is fitted alone (keying_for gives LOCAL), so an edit
    re-fits only the edited key (the solve's other re-made keys come out the same: cut
    off); on with scope=window, its window (2 each side); scope=clip, every key."""
    trace = cmu_trace(False)
    g = solve_graph(default_registry(), trace, CMU_RIG, {"aim": "tip"}, CMU_FIGURE, refine)
    g.evaluate("fit.poses", "fit.report")
    before = g.stats["fit"]["keys"]
    trace["keyframes"][10]["segments"]["front"]["LeftForeArm"][1][0] += 7.0
    g.set_param("trace", "trace", trace)
    g.evaluate("fit.poses", "fit.report")
    assert g.stats["fit"]["keys"] - before == (refit or len(trace["keyframes"]))
    fresh = solve_graph(per_key_registry(), trace, CMU_RIG, {"aim": "tip"}, CMU_FIGURE, refine)
    fresh.evaluate("fit.poses", "fit.report")
    assert_same_poses(g.value("fit.poses"), fresh.value("fit.poses"))
    assert_close(g.value("fit.report"), fresh.value("fit.report"))


@pytest.mark.parametrize("trace", ["walk.trace.json", "kick_punch.trace.json"])
def test_constrained_scope_clip_is_the_library_whole_clip_solve(trace):
    """temporal on, scope=clip (the default): the node gives per key what the library's
    whole-clip solve gives on the same clip (the clip prior and the clip-long acceleration
    term included), and a window-scoped node does not."""
    from nodes.rotoscope.constrained_fit import ConstrainedParams, constrained_solve
    from nodes.rotoscope.triangulate import rig_for_trace

    g = solve_graph(default_registry(), trace, PERSPECTIVE, {"aim": "tip"},
                    refine={"temporal": 1.0})
    got = g.evaluate("fit.poses")
    keys, init = g.value("trace.trace"), g.value("solve.poses")
    rig, _ = rig_for_trace(g.value("cameras.rig"), keys.meta)
    frames = sorted(keys)
    want = constrained_solve(g.value("figure.skeleton"), rig, [keys[f] for f in frames],
                             [init[f] for f in frames], ConstrainedParams(temporal=1.0)).poses
    assert sorted(got) == [p.frame for p in want]
    for p in want:
        assert np.max(np.abs(got[p.frame].quats - p.quats)) <= 1e-9
        assert np.max(np.abs(got[p.frame].root - p.root)) <= 1e-9
    win = solve_graph(default_registry(), trace, PERSPECTIVE, {"aim": "tip"},
                      refine={"temporal": 1.0, "scope": "window"}).evaluate("fit.poses")
    assert max(np.max(np.abs(win[p.frame].quats - p.quats)) for p in want) > 1e-6


def test_farm_never_chunks_a_clip_scoped_constrained_solve():
    """A chunk of keys solved as its own clip would be another problem: scope=clip keeps
    the node out of the farm's chunked region; scope=window may join it."""
    from nodegraph.batch.chunking import find_region

    clip = solve_graph(default_registry(), "walk.trace.json", PERSPECTIVE, {"aim": "tip"},
                       refine={"temporal": 1.0})
    win = solve_graph(default_registry(), "walk.trace.json", PERSPECTIVE, {"aim": "tip"},
                      refine={"temporal": 1.0, "scope": "window"})
    assert "fit" not in find_region(clip).nodes and "solve" in find_region(clip).nodes
    assert "fit" in find_region(win).nodes
