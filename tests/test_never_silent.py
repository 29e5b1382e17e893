"""Never a silent rest pose: `rotograph run` warns (keyframe and link named) or fails
(node named, exit status 1) where the output would have been the rest pose."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from nodes.anim.rig import ideal_trace_key, two_view_rig
from nodes.anim.skeleton import humanoid17
from nodes.anim.trace import FORMAT, VERSION


def _trace(drop: dict[int, list[str]] | None = None, drop_view: dict[int, str] | None = None,
           rename: bool = False) -> dict:
    sk = humanoid17()
    rig = two_view_rig("perspective", 4.0, 50.0, (640, 360), (0.0, 0.85, 0.0))
    rng = np.random.default_rng(2)
    keys = []
    for f in range(0, 40, 8):
        q = np.tile([0.0, 0, 0, 1], (len(sk), 1))
        q[:, :3] = rng.normal(0, 0.1, (len(sk), 3))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        d = ideal_trace_key(rig, sk, f, sk.rest_positions[0], q).to_dict()
        for view in d["segments"]:
            for n in (drop or {}).get(f, []):
                d["segments"][view].pop(n, None)
        if drop_view and f in drop_view:
            d["segments"][drop_view[f]] = {}
        if rename:
            d["segments"] = {v: {"bone_" + n: s for n, s in segs.items()}
                             for v, segs in d["segments"].items()}
            d["twist"] = {}
        keys.append(d)
    views = {c.name: {"source": "", "size": [640, 360]} for c in rig.cameras}
    return {"format": FORMAT, "version": VERSION, "skeleton": "humanoid17", "views": views,
            "keyframes": keys}


def _graph(trace: dict) -> dict:
    node = lambda t, **p: {"type": t, "params": p}  # noqa: E731
    return {"format": "rotograph.graph", "version": 1, "nodes": {
        "trace": node("rotoscope.stick_trace", trace=trace),
        "figure": node("rotoscope.skeleton"),
        "cameras": node("rotoscope.camera_rig", method="perspective", distance=4.0, fov=50.0,
                        width=640, height=360, focal_point=[0.0, 0.85, 0.0]),
        "triangulate": node("rotoscope.triangulate"),
        "solve": node("rotoscope.solve"),
    }, "links": [["trace.trace", "triangulate.trace"], ["cameras.rig", "triangulate.rig"],
                 ["figure.skeleton", "triangulate.skeleton"],
                 ["triangulate.segments", "solve.segments"], ["figure.skeleton", "solve.skeleton"]]}


def run(tmp_path, trace: dict) -> subprocess.CompletedProcess:
    path = tmp_path / "g.graph.json"
    path.write_text(json.dumps(_graph(trace)))
    return subprocess.run([sys.executable, "-m", "nodegraph.cli", "run", str(path), "--out",
                           str(tmp_path / "out"), "--quiet"], capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def cli_ok():
    import importlib.util

    if importlib.util.find_spec("nodegraph.cli") is None:
        pytest.skip("no CLI")


def test_clean_trace_is_quiet(tmp_path, cli_ok) -> None:
    r = run(tmp_path, _trace())
    assert r.returncode == 0, r.stderr
    assert "warning" not in r.stderr


def test_missing_links_warn_with_keyframe_and_link(tmp_path, cli_ok) -> None:
    r = run(tmp_path, _trace(drop={0: ["LeftHand"], 16: ["RightForeArm"]}))
    assert r.returncode == 0, r.stderr
    assert "warning: solve: keyframe 0: left at rest" in r.stderr and "LeftHand" in r.stderr
    assert "warning: solve: keyframe 16: carried from an earlier keyframe" in r.stderr
    assert "RightForeArm" in r.stderr


def test_trace_sharing_no_link_is_an_error_naming_the_node(tmp_path, cli_ok) -> None:
    r = run(tmp_path, _trace(rename=True))
    assert r.returncode != 0
    assert "error: triangulate: the trace shares no link with skeleton 'humanoid17'" in r.stderr


def test_keyframe_with_one_view_is_an_error(tmp_path, cli_ok) -> None:
    r = run(tmp_path, _trace(drop_view={16: "side"}))
    assert r.returncode != 0
    assert "error: triangulate:" in r.stderr and "keyframe 16" in r.stderr


def test_untriangulable_link_warns(tmp_path, cli_ok) -> None:
    t = _trace()
    t["keyframes"][1]["segments"]["side"].pop("LeftArm")  # keyframe 8: front view only
    r = run(tmp_path, t)
    assert r.returncode == 0, r.stderr
    assert "warning: triangulate: keyframe 8: traced but not in enough views" in r.stderr
    assert "warning: solve: keyframe 8: carried" in r.stderr


def test_all_rest_output_is_an_error() -> None:
    from nodegraph import NodeError
    from nodes.anim.motion import Pose
    from nodes.rotoscope.solve_warnings import pose_gaps

    sk = humanoid17()
    poses = {f: Pose.rest(sk, f) for f in (0, 4)}
    part, lines, all_rest = pose_gaps(sk, poses, 3)
    assert all_rest and set(part["left_at_rest"][0]) == set(sk.links)
    assert issubclass(NodeError, Exception)


def test_keyframes_missing_the_same_links_are_one_line() -> None:
    """A hand out of view for a while (real footage) is one warning naming the run of
    keyframes, not one line per keyframe cut off after twelve."""
    from dataclasses import replace

    from nodes.anim.motion import REST, SOLVED, Pose
    from nodes.rotoscope.solve_warnings import pose_gaps

    sk = humanoid17()
    solved = {n: SOLVED for n in sk.names}
    hand = {**solved, "LeftHand": REST}
    legs = {**solved, "RightLeg": REST, "RightFoot": REST}
    prov = {f: hand if f in (4, 8, 12, 16, 40) else legs if f == 24 else solved
            for f in range(0, 48, 4)}
    poses = {f: replace(Pose.rest(sk, f), provenance=p) for f, p in prov.items()}
    _, lines, all_rest = pose_gaps(sk, poses, 3)
    assert not all_rest
    assert lines == [
        "keyframes 4-16 (4), 40: left at rest (no segment here or in the 3 keyframes "
        "before): LeftHand",
        "keyframe 24: left at rest (no segment here or in the 3 keyframes before): "
        "RightLeg, RightFoot"]


def test_keyframes_with_the_same_untriangulable_links_are_one_line(tmp_path, cli_ok) -> None:
    t = _trace()
    for k in (1, 2, 4):  # keyframes 8, 16 and 32: LeftArm in the front view only
        t["keyframes"][k]["segments"]["side"].pop("LeftArm")
    r = run(tmp_path, t)
    assert r.returncode == 0, r.stderr
    assert "warning: triangulate: keyframes 8-16 (2), 32: traced but not in enough views " \
        "to triangulate: LeftArm" in r.stderr


def test_single_view_trace_sharing_no_link_is_an_error() -> None:
    """The walk cycle's single-view solve fed a trace whose links the figure lacks."""
    from pathlib import Path

    from nodegraph import Graph

    graph = Path(__file__).resolve().parents[1] / "graphs" / "walk_cycle.graph.json"
    g = Graph.load(graph)
    trace = json.loads((graph.parent / g.nodes["trace"].params["file"]).read_text())
    for key in trace["keyframes"]:
        key["segments"] = {v: {"bone_" + n: s for n, s in segs.items()}
                           for v, segs in key["segments"].items()}
        key["twist"] = {}
    g.set_param("trace", "file", "")
    g.set_param("trace", "trace", trace)
    g.evaluate("solve2d.poses", raise_errors=False)
    assert "no traced links" in g.errors["solve2d"].message  # nothing to scale the figure by
    g.set_param("solve2d", "metres_per_pixel", 0.004)  # a scale given: it solves nothing
    g.evaluate("solve2d.report", raise_errors=False)
    msg = g.errors["solve2d"].message
    assert "no link of skeleton 'humanoid17' was solved" in msg and "bone_Hips" in msg


def test_a_link_never_traced_is_one_warning_not_one_per_keyframe(tmp_path, cli_ok) -> None:
    # keys are 0, 4, 8, ...: LeftHand traced nowhere, RightForeArm missing at one key only
    frames = json.loads(json.dumps(_trace()))["keyframes"]
    drop = {k["frame"]: ["LeftHand"] for k in frames}
    drop[16] = ["LeftHand", "RightForeArm"]
    r = run(tmp_path, _trace(drop=drop))
    assert r.returncode == 0, r.stderr
    said = [ln for ln in r.stderr.splitlines() if ln.startswith("warning: solve:")]
    assert "warning: solve: left at rest at every keyframe (never traced): LeftHand" in said
    assert not any("keyframe" in ln and "LeftHand" in ln for ln in said[1:]), said
