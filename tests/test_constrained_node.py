"""The rotoscope.constrained_solve node: trace + rig + skeleton + analytic poses in,
refined poses and a report (residuals, movement, uncertainty) out; one edited keyframe
re-solves only its window."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_constrained_solve import analytic, direction_errors, noisy

import nodes
from nodegraph import Graph, Registry
from nodes.anim.rig import two_view_rig
from nodes.anim.skeleton import humanoid17
from nodes.anim.trace import Trace, ViewInfo, trace_to_dict
from nodes.rotoscope.constrained_fit import constrained_solve
from nodes.rotoscope.joint_merge import merge_key

SK = humanoid17()
N = 8


def trace_doc(sigma: float, bend: int = -1) -> tuple[dict, np.ndarray]:
    rng = np.random.default_rng(3)
    quats = Rotation.from_euler("ZXY", rng.uniform(-35, 35, (N * 17, 3)), degrees=True) \
        .as_quat().reshape(N, 17, 4)
    if bend >= 0:
        i = SK.index("LeftForeArm")
        quats[bend, i] = (Rotation.from_euler("z", 40, degrees=True)
                          * Rotation.from_quat(quats[bend, i])).as_quat()
    roots = np.column_stack([rng.uniform(-.3, .3, N), np.full(N, 0.95), rng.uniform(-.3, .3, N)])
    rig = two_view_rig("perspective")
    keys = noisy(rig, SK, 10 * np.arange(N), roots, quats, sigma, seed=5)
    views = {c.name: ViewInfo(c.name, f"{c.name}.mp4", c.size) for c in rig.cameras}
    return trace_to_dict(Trace(SK.name, views, {k.frame: k for k in keys})), quats


def build(g: Graph, doc: dict, temporal: float = 0.0, scope: str = "clip") -> dict[str, str]:
    ids = {"tr": g.add_node("rotoscope.stick_trace", params={"trace": doc}),
           "sk": g.add_node("rotoscope.skeleton"),
           "rig": g.add_node("rotoscope.camera_rig"),
           "tri": g.add_node("rotoscope.triangulate"),
           "solve": g.add_node("rotoscope.solve"),
           "fit": g.add_node("rotoscope.constrained_solve", params={"temporal": temporal,
                                                                  "scope": scope})}
    for a, b in [("tr.trace", "tri.trace"), ("rig.rig", "tri.rig"), ("sk.skeleton", "tri.skeleton"),
                 ("tri.segments", "solve.segments"), ("sk.skeleton", "solve.skeleton"),
                 ("tr.trace", "fit.trace"), ("rig.rig", "fit.rig"), ("sk.skeleton", "fit.skeleton"),
                 ("solve.poses", "fit.poses")]:
        (na, pa), (nb, pb) = a.split("."), b.split(".")
        g.connect(f"{ids[na]}.{pa}", f"{ids[nb]}.{pb}")
    return ids


@pytest.fixture
def graph() -> Graph:
    reg = Registry()
    nodes.register(reg)
    return Graph(reg)


def test_node_matches_the_function_and_reports(graph: Graph) -> None:
    doc, quats = trace_doc(2.0)
    ids = build(graph, doc)
    graph.evaluate()
    out = graph.value(f"{ids['fit']}.poses")
    init = graph.value(f"{ids['solve']}.poses")
    keys = list(graph.value(f"{ids['tr']}.trace").values())
    rig = two_view_rig("perspective")
    want = constrained_solve(SK, rig, keys, [init[k.frame] for k in keys]).poses
    got = [out[f] for f in sorted(out)]
    assert np.allclose([p.quats for p in got], [p.quats for p in want], atol=1e-9)
    assert direction_errors(SK, got, quats).mean() < \
        direction_errors(SK, analytic(rig, SK, keys), quats).mean()
    report = graph.value(f"{ids['fit']}.report")
    assert report["rms_px_mean"] < report["rms_px_start_mean"]
    assert set(report["per_key"]) == set(out)
    assert report["uncertainty"]["worst"]


def test_joint_merge_node_feeds_triangulation(graph: Graph) -> None:
    doc, _ = trace_doc(3.0)
    ids = build(graph, doc)
    graph.evaluate()
    plain = graph.value(f"{ids['solve']}.poses")
    merge = graph.add_node("rotoscope.joint_merge")
    graph.connect(f"{ids['tr']}.trace", f"{merge}.trace")
    graph.connect(f"{ids['sk']}.skeleton", f"{merge}.skeleton")
    graph.disconnect(f"{ids['tri']}.trace")
    graph.connect(f"{merge}.trace", f"{ids['tri']}.trace")
    graph.evaluate()
    merged = graph.value(f"{ids['solve']}.poses")
    out = graph.value(f"{merge}.trace")
    raw = graph.value(f"{ids['tr']}.trace")
    assert all(out[f] == merge_key(SK, raw[f]) for f in raw)
    assert not np.allclose(merged[30].quats, plain[30].quats)
    meta = out.meta
    assert meta["skeleton"] == SK.name and set(meta["views"]) == {"front", "side"}


def test_editing_one_keyframe_refits_only_its_window(graph: Graph) -> None:
    doc, _ = trace_doc(1.0)
    ids = build(graph, doc, temporal=1.0, scope="window")
    graph.evaluate()
    before = graph.value(f"{ids['fit']}.poses")
    graph.reset_stats()
    graph.set_param(ids["tr"], "trace", trace_doc(1.0, bend=4)[0])
    graph.evaluate()
    assert graph.stats[ids["fit"]]["keys"] <= 1 + 2 * 2  # window(2) around the edit
    after = graph.value(f"{ids['fit']}.poses")
    i = SK.index("LeftForeArm")
    assert not np.allclose(after[40].quats[i], before[40].quats[i])
    assert np.allclose(after[0].quats, before[0].quats)


def test_scope_clip_edit_refits_every_key_as_a_fresh_evaluation(graph: Graph) -> None:
    """scope=clip is one problem over the clip: an edit of one key re-fits all of them,
    in one call, to what a fresh evaluation of the edited trace gives."""
    doc, _ = trace_doc(1.0)
    ids = build(graph, doc, temporal=1.0)
    graph.evaluate()
    before = graph.value(f"{ids['fit']}.poses")
    graph.reset_stats()
    edited = trace_doc(1.0, bend=4)[0]
    graph.set_param(ids["tr"], "trace", edited)
    graph.evaluate()
    assert graph.stats[ids["fit"]]["keys"] == N
    after = graph.value(f"{ids['fit']}.poses")
    i = SK.index("LeftForeArm")
    assert not np.allclose(after[40].quats[i], before[40].quats[i])
    reg = Registry()
    nodes.register(reg)
    fresh = Graph(reg)
    fid = build(fresh, edited, temporal=1.0)
    fresh.evaluate()
    want = fresh.value(f"{fid['fit']}.poses")
    assert sorted(after) == sorted(want)
    for f in want:
        assert np.array_equal(after[f].quats, want[f].quats)
        assert np.array_equal(after[f].root, want[f].root)
    assert graph.value(f"{ids['fit']}.report") == fresh.value(f"{fid['fit']}.report")


def test_report_lists_the_left_right_swaps_undone(graph: Graph) -> None:
    """One view's L/R limb swap (a detector's) at two keys of the kick-punch: the node's
    report says which view and limb at which key, and how many endpoints it dropped."""
    import solve_runs as sr
    from motion_cases import all_cases

    case = next(c for c in all_cases() if c.name == "kick_punch").head(20)
    rig = sr.rig(4.0)
    keys = sr.trace_keys(case, rig, 0.0, twist=False)
    bad, what = sr.with_outliers(keys, case.skeleton, seed=3, fraction=0.0, swap_keys=0.1)
    views = {c.name: ViewInfo(c.name, f"{c.name}.mp4", c.size) for c in rig.cameras}
    doc = trace_to_dict(Trace(case.skeleton.name, views, {k.frame: k for k in bad}))
    ids = build(graph, doc, temporal=1.0)
    graph.evaluate()
    report = graph.value(f"{ids['fit']}.report")
    injected = {(int(case.frames[k]), v) for k, v, _, _ in what.swapped}
    listed = {(f, s["view"]) for f, e in report["per_key"].items() for s in e["swaps_fixed"]}
    assert listed == injected and report["swaps_fixed"] == len(injected)
    assert all(isinstance(e["outliers"], int) for e in report["per_key"].values())
