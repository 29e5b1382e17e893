"""The editor's display-free logic: palette, selection, links, clipboard, specs, files."""

from __future__ import annotations

import json
import os
import time

import editor_nodes
import numpy as np
import pytest

from nodegraph import Graph
from nodegraph.editor import autosave, palette, widget_specs
from nodegraph.editor.state import EditorState
from nodegraph.editor.viewers import edits
from nodes.editing.viewers import data
from nodes.editing.viewers import edits as anim_edits
from nodes.rotoscope.viewers import footage


@pytest.fixture(autouse=True)
def _config_home(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))


@pytest.fixture
def st() -> EditorState:
    return EditorState(Graph(editor_nodes.registry()), background=False)


def test_palette_ranks_prefix_first_and_needs_every_word(st):
    names = [e.name for e in st.palette("tr")]
    assert names[0] == "test.stick_trace" or names[0].rsplit(".", 1)[-1].startswith("tr")
    assert [e.name for e in st.palette("path")][0] == "test.path"
    assert [e.name for e in st.palette("stk trc")] == ["test.stick_trace"]  # fuzzy letters
    assert st.palette("nosuchthing") == []
    assert "test.add" in [e.name for e in st.palette("two numbers")]  # doc words match


def test_categories_are_in_pipeline_order(st):
    cats = list(st.categories())
    assert cats == ["rotoscope", "editing", "output"]
    assert "test.sink" in st.categories()["output"]


def test_add_link_refusal_and_undo(st):
    a = st.add_node("test.value", (10, 20))
    b = st.add_node("test.add", (200, 20))
    assert st.graph.node(a).pos == (10.0, 20.0)
    assert st.request_link(f"{a}.x", f"{b}.a") is None
    assert st.graph.source_of(f"{b}.a") == f"{a}.x"
    why = st.request_link(f"{a}.x", f"{b}.a")  # second link into one input
    assert why and "already linked" in why and st.status.level == "error"
    why = st.request_link(f"{b}.x", f"{b}.b")
    assert "cycle" in why
    v = st.add_node("test.video")
    why = st.request_link(f"{v}.video", f"{b}.b")
    assert "type mismatch" in why and "type mismatch" in st.status.text
    st.unlink(f"{b}.a")
    assert st.graph.source_of(f"{b}.a") is None
    st.undo()
    assert st.graph.source_of(f"{b}.a") == f"{a}.x"
    st.redo()
    assert st.graph.source_of(f"{b}.a") is None


def test_set_param_goes_through_the_engine_and_reports_errors(st):
    a = st.add_node("test.value")
    st.set_param(a, "value", 3.5)
    assert st.graph.node(a).params["value"] == 3.5
    n = len(st.graph.history.done)
    st.set_param(a, "value", 3.5)  # unchanged: no command
    assert len(st.graph.history.done) == n
    st.set_param(a, "value", 99.0)  # out of range: refused with the engine's message
    assert st.graph.node(a).params["value"] == 3.5
    assert "above the maximum" in st.status.text
    st.undo()
    assert st.graph.node(a).params["value"] == 1.0


def test_evaluation_reports_which_nodes_ran_and_failures(st):
    a = st.add_node("test.value")
    b = st.add_node("test.add")
    st.request_link(f"{a}.x", f"{b}.a")
    st.pump()
    assert st.status.text.startswith(f"evaluated {a}, {b} in")
    st.set_param(b, "offset", -1.0)
    st.pump()
    assert st.status.level == "error" and "offset must not be negative" in st.status.text
    view = st.node_view(b)
    assert view.status == "error" and "negative" in view.error
    assert st.node_view(a).status == "cached"


def test_delete_copy_paste_duplicate_are_single_undo_steps(st):
    a = st.add_node("test.value", (0, 0))
    b = st.add_node("test.add", (100, 0))
    st.request_link(f"{a}.x", f"{b}.a")
    st.selection = [a, b]
    st.copy_selection()
    assert st.clipboard["format"] == "rotograph.graph" and st.clipboard["links"] == [
        [f"{a}.x", f"{b}.a"]]
    ids = st.paste()
    assert len(ids) == 2 and set(ids).isdisjoint({a, b})
    assert st.graph.source_of(f"{ids[1]}.a") == f"{ids[0]}.x"
    assert st.graph.node(ids[0]).pos == (40.0, 40.0)
    st.undo()
    assert set(st.graph.nodes) == {a, b}
    st.selection = [a]
    dup = st.duplicate_selection()
    assert len(dup) == 1 and st.graph.node(dup[0]).type_name == "test.value"
    st.select_all()
    st.delete_selection()
    assert st.graph.nodes == {}
    st.undo()
    assert len(st.graph.nodes) == 3 and st.graph.source_of(f"{b}.a") == f"{a}.x"
    assert st.frame_all() == (0.0, 0.0, 100.0, 40.0)


def test_edits_wait_for_a_running_evaluation(tmp_path):
    g = Graph(editor_nodes.registry())
    st = EditorState(g, background=True)
    a = st.add_node("test.value")
    st.worker.start()
    st.set_param(a, "value", 4.0)  # queued while busy (or applied, if it already ended)
    st.wait_idle()
    assert g.node(a).params["value"] == 4.0
    assert g.value(f"{a}.x") == 4.0 and not st.pending


def test_widget_specs_follow_declarations():
    nt = editor_nodes.registry().get("test.value")
    specs = {s.param: s for s in widget_specs.specs_for(nt, nt.defaults())}
    assert specs["value"].kind == "slider_float" and (specs["value"].min, specs["value"].max) == (
        0.0, 10.0)
    assert specs["mode"].kind == "combo" and specs["mode"].choices == ("a", "b")
    assert specs["on"].kind == "checkbox"
    assert specs["file"].kind == "file"
    assert specs["where"].kind == "vec3" and specs["tint"].kind == "color"
    reg = editor_nodes.registry()
    assert widget_specs.widget_kind(reg.get("test.add").param("offset")) == "input_float"
    assert widget_specs.widget_kind(reg.get("test.stick_trace").param("trace")) == "json"


def test_viewers_are_picked_by_output_port_types(st):
    ids = {t: st.add_node(t) for t in ("test.stick_trace", "test.figure", "test.timing",
                                       "test.path", "test.value")}
    assert st.viewers_for(ids["test.stick_trace"]) == ["trace"]
    assert st.viewers_for(ids["test.stick_trace"], following=False) == ["trace", "cube"]
    assert st.viewers_for(ids["test.figure"]) == ["3d"]
    assert st.viewers_for(ids["test.timing"]) == ["curves"]
    assert st.viewers_for(ids["test.path"]) == ["path"]
    assert st.viewers_for(ids["test.value"]) == ["report"]  # the generic viewer
    st.selection = [ids["test.figure"], ids["test.value"]]
    st.follow_selection()
    assert st.viewer_nodes == {"3d": ids["test.figure"], "report": ids["test.value"]}


def test_viewer_registry_comes_from_the_packs_entry_points():
    from nodegraph.editor.viewers.registry import ViewerRegistry, ViewerType, default_viewers

    reg = default_viewers()
    assert reg.load_errors == []
    assert {"trace", "3d", "curves", "path", "cube", "report", "image", "table"} <= set(
        reg.names())
    assert reg.get("trace").make.__module__ == "nodes.rotoscope.viewers"
    assert reg.for_ports(["timing"]) == ["curves"]
    own = ViewerRegistry()
    own.add(ViewerType("x", "X", ("float",), lambda ctx: None))
    with pytest.raises(ValueError, match="twice"):
        own.add(ViewerType("x", "X", ("float",), lambda ctx: None))
    with pytest.raises(ValueError, match="side"):
        ViewerType("y", "Y", ("float",), lambda ctx: None, side="top")


def test_save_autosave_and_recovery(tmp_path):
    path = tmp_path / "g.graph.json"
    st = EditorState(Graph(editor_nodes.registry()), background=False)
    a = st.add_node("test.value", (5, 6))
    assert st.save(path)
    doc = json.loads(path.read_text())
    assert doc["format"] == "rotograph.graph" and doc["nodes"][a]["pos"] == [5, 6]
    assert not st.graph.modified and st.recent[0] == path.resolve()
    st.set_param(a, "value", 7.0)
    st.pump()  # evaluation autosaves
    side = autosave.side_file(path)
    assert side.exists()
    os.utime(side, ns=(time.time_ns() + 10**9,) * 2)  # a crash leaves it newer
    st2 = EditorState(Graph(editor_nodes.registry()), background=False)
    assert st2.open(path) and st2.recovery_offer == side
    assert st2.graph.node(a).params["value"] == 1.0
    assert st2.recover()
    assert st2.graph.node(a).params["value"] == 7.0 and st2.graph.modified
    assert st2.graph.path == path
    assert st2.save()
    assert not side.exists() and json.loads(path.read_text())["nodes"][a]["params"]["value"] == 7


def test_autosaver_interval():
    now = [0.0]
    saver = autosave.Autosaver(interval=60, clock=lambda: now[0])
    g = Graph(editor_nodes.registry())
    g.path = None
    assert not saver.due(g)
    g.add_node("test.value")
    now[0] = 30
    assert not saver.due(g)
    now[0] = 61
    assert saver.due(g) and saver.tick(g) is not None and not saver.due(g)


def test_open_refuses_bad_files_with_a_message(st, tmp_path):
    bad = tmp_path / "bad.graph.json"
    bad.write_text("{nope")
    assert not st.open(bad) and "not valid JSON" in st.status.text


def test_viewer_data_from_duck_typed_values():
    g = editor_nodes.sample_graph()
    g.evaluate(raise_errors=True)
    fig = data.figure_of(g.value("solve.poses"))
    assert fig.frames == [0, 12, 24] and fig.positions.shape == (3, 7, 3)
    # head above spine above hips at rest height
    assert fig.positions[0, 2, 1] > fig.positions[0, 1, 1] > fig.positions[0, 0, 1]
    tp = data.timing_plot(g.value("timing.timing"))
    assert tp.labels[:2] == ["0", "12"] and len(tp.slopes) == 3
    curve, ctrl = data.path_polyline(g.value("path.path"))
    assert ctrl.shape == (3, 2) and np.allclose(curve[-1], [1, 4])
    assert list(footage.trace_views(g.value("trace.trace"))) == ["front", "side"]
    img = footage.video_frame(g.value("front_video.video"), 1000)  # clamped to the last frame
    assert img.shape == (240, 320, 3)


def test_viewer_edits_are_fresh_json_values():
    over = anim_edits.set_override({}, 12, "l_leg", np.array([0, 10, 0]))
    assert over == {"12": {"l_leg": [0, 10, 0]}}
    assert edits.set_list_item([1.0], 2, 0.5, 3) == [1.0, 1.0, 0.5]
    pts = anim_edits.add_point([[0, 0], [0, 4]], (0.1, 2))
    assert pts[1] == [0.1, 2.0]  # inserted between, not appended
    assert anim_edits.delete_point(pts, 1) == [[0, 0], [0, 4]]
    assert anim_edits.delete_point([[0, 0], [0, 4]], 0) == [[0, 0], [0, 4]]  # a path keeps 2
    assert edits.nearest(np.array(pts), np.array([0, 3.9]), 0.5) == 2
    reg = editor_nodes.registry()
    from nodes.rotoscope.viewers.trace import trace_param

    assert trace_param(reg.get("test.stick_trace")) == "trace"
    order = tuple(reg.categories())
    assert palette.search(reg.types(), "", order=order)[0].category == "rotoscope"


def test_free_position_avoids_nodes(st):
    st.add_node("test.value", (40, 40))
    x, y = st.free_position()
    assert (x, y) != (40.0, 40.0) and (abs(x - 40) > 200 or abs(y - 40) > 130)


def test_set_params_is_one_undo_step_and_default_viewers_pick_editable_nodes():
    g = editor_nodes.sample_graph()
    st = EditorState(g, background=False)
    n = len(g.history.done)
    st.set_params("trace", {"trace": editor_nodes.sample_trace((0, 4))}, label="trace edit")
    assert len(g.history.done) == n + 1
    assert [k["frame"] for k in g.nodes["trace"].params["trace"]["keyframes"]] == [0, 4]
    st.undo()
    assert [k["frame"] for k in g.nodes["trace"].params["trace"]["keyframes"]] == [0, 12, 24]
    st.default_viewers()
    assert st.viewer_nodes == {"trace": "trace", "3d": "solve", "curves": "timing",
                               "path": "path"}


def test_timing_knot_edits_write_the_knots_param_as_one_undo_step():
    """What the curves viewer's knot boxes do on release, against the real timing node."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent / "gui"))
    from common import add_retime

    g = editor_nodes.sample_graph()
    add_retime(g)
    st = EditorState(g, background=False)
    st.evaluate()
    tp = data.timing_plot(g.value("retime.timing"))
    assert tp.keys.tolist() == [0.0, 0.5, 1.0, 1.5, 2.0] and len(tp.key_labels) == 5
    # a box dragged to motion 0.625 s: half-way to the middle of the next interval
    off = anim_edits.knot_offset(tp.keys, 1, 0.625)
    assert off == pytest.approx(0.5)
    assert anim_edits.knot_offset(tp.keys, 1, 0.3) == pytest.approx(-0.8)
    assert anim_edits.knot_offset(tp.keys, 1, 5.0) == 0.95  # clamped like the node's limit
    assert anim_edits.knot_offset(tp.keys, 0, 0.2) == 0.0  # the end keys have no knot
    assert anim_edits.knot_motion(tp.keys, 1, -0.8) == pytest.approx(0.3)
    new = anim_edits.set_per_key(g.nodes["retime"].params["knots"], tp.key_labels, 1, off, 5)
    assert new == [0.0, 0.5, 0.0, 0.0, 0.0]
    assert anim_edits.set_per_key({"12": 0.2}, (0, 12, 24), 2, -0.5, 3) == {"12": 0.2, "24": -0.5}
    assert anim_edits.set_per_key({"12": 0.2}, (None, 12, None), 0, 0.1, 3) == [0.1, 0.2, 0.0]
    u_before = g.value("retime.timing").evaluate(0.6)
    steps = len(g.history.done)
    st.set_param("retime", "knots", new)
    st.evaluate()
    curve = g.value("retime.timing")
    assert curve.controls.offsets[1] == pytest.approx(0.5)
    assert curve.knot_motion[1] == pytest.approx(0.625)
    assert curve.evaluate(0.6) != pytest.approx(u_before)  # the clock (and the clip) changed
    assert len(g.history.done) == steps + 1
    st.undo()
    st.evaluate()
    assert g.nodes["retime"].params["knots"] == []
    assert g.value("retime.timing").controls.offsets[1] == 0.0


def test_curve_param_edits_keep_points_ordered():
    assert edits.curve_points([[1, 2], [0, "3"], ["x"]]) == [[0.0, 3.0], [1.0, 2.0]]
    assert edits.curve_add([]) == [[0.0, 1.0], [1.0, 1.0]]
    assert edits.curve_add([[0, 1], [0.2, 1], [1, 3]]) == [[0, 1], [0.2, 1], [0.6, 2], [1, 3]]
    assert edits.curve_add([[0.5, 2]]) == [[0.5, 2.0], [1.5, 2.0]]
    moved = edits.curve_move([[0, 1], [0.5, 1], [1, 1]], 1, (7.0, 2.0))
    assert moved == [[0.0, 1.0], [0.999, 2.0], [1.0, 1.0]]  # kept left of its neighbour
    assert edits.curve_move([[0, 1], [1, 1]], 0, (-0.5, 0.0)) == [[-0.5, 0.0], [1.0, 1.0]]
    assert edits.curve_remove([[0, 1], [1, 1]], 0) == [[1.0, 1.0]]
    assert widget_specs.widget_kind(editor_nodes_curve_param()) == "curve"


def editor_nodes_curve_param():
    from nodes.editing.exaggerate import EXAGGERATE

    return EXAGGERATE.param("curve")


def test_trace_edits_are_typed_edits_written_back_to_the_trace_file(tmp_path):
    """The trace viewer's one editing API: stick_trace's edits as one EditParam undo step
    that holds the edit and the replaced keyframes (never a copy of the trace); a trace
    read from a file is written back to that file, atomically."""
    from nodegraph import commands as cmd
    from nodegraph.registry import default_registry
    from nodes.anim.trace import read_trace, trace_from_dict, write_trace
    from nodes.rotoscope import stick_trace as stk

    path = tmp_path / "t.trace.json"
    write_trace(trace_from_dict(editor_nodes.sample_trace()), path)
    g = Graph(default_registry(), base_dir=tmp_path)
    g.add_node("rotoscope.stick_trace", "trace", params={"file": "t.trace.json"})
    st = EditorState(g, background=False)
    st.evaluate()
    seg = np.array([[1.0, 2.0], [3.0, 4.0]])
    edit = stk.TraceEdit("trace head", stk.draw_segment, (30, "front", "head", seg), str(path))
    st.edit_param("trace", "file", edit, "trace head")
    assert g.nodes["trace"].params["file"] == "t.trace.json"  # the param keeps its path
    assert np.allclose(read_trace(path).keyframes[30].segment("front", "head"), seg)
    st.evaluate()
    assert np.allclose(g.value("trace.trace")[30].segment("front", "head"), seg)
    step = g.history.done[-1]
    assert isinstance(step, cmd.EditParam) and step.edit is edit
    assert set(step._inverse.args[0]) == {30} and step._inverse.args[0][30] is None
    st.undo()
    assert 30 not in read_trace(path).keyframes and list(tmp_path.glob("t.*")) == [path]
    st.redo()
    assert 30 in read_trace(path).keyframes
    # inline: the param holds the document; accepting one suggestion is one step
    doc = editor_nodes.sample_trace()
    doc["keyframes"][1]["provenance"] = {"front": {"head": "interpolated"}}
    g.add_node("rotoscope.stick_trace", "inline", params={"trace": doc})
    n = len(g.history.done)
    st.edit_param("inline", "trace", stk.TraceEdit("accept", stk.accept_link,
                                                  (12, "front", "head")))
    assert len(g.history.done) == n + 1
    assert trace_from_dict(g.nodes["inline"].params["trace"]).keyframes[12].provenance == {}
    st.undo()
    assert trace_from_dict(g.nodes["inline"].params["trace"]).keyframes[12].provenance_of(
        "front", "head") == "interpolated"


def test_list_params_as_tables():
    from nodegraph.editor import tables

    t = tables.table_of([1.0, 2.0, 0.5])
    assert t.kind == "numbers" and t.rows == ((1.0,), (2.0,), (0.5,))
    assert tables.set_cell(t, 1, 0, "3") == [1.0, 3.0, 0.5]
    assert tables.set_cell(t, 1, 0, "oops") == [1.0, 2.0, 0.5]  # bad text keeps the number
    assert tables.add_row(t) == [1.0, 2.0, 0.5, 0.5]
    assert tables.add_row(t, after=0) == [1.0, 1.0, 2.0, 0.5]
    assert tables.remove_row(t, 0) == [2.0, 0.5]
    assert tables.move_row(t, 2, -1) == [1.0, 0.5, 2.0] and tables.move_row(t, 0, -1) == [
        1.0, 2.0, 0.5]
    pts = tables.table_of([[0, 0], [0, 2], [1, 4]])
    assert pts.columns == ("x", "y") and tables.set_cell(pts, 2, 0, "1.5") == [
        [0, 0], [0, 2], [1.5, 4]]
    holds = tables.table_of({"20": 3, "35": 3})
    assert holds.kind == "object" and tables.add_row(holds) == {"20": 3, "35": 3, "3": 3}
    assert tables.set_cell(holds, 0, 0, "21") == {"21": 3, "35": 3}
    assert tables.table_of([], default=[1.0]).kind == "numbers"
    assert tables.table_of({"format": "x", "keyframes": []}) is None  # not tabular: JSON
    assert tables.table_of({}) is None  # e.g. solve overrides: {frame: {joint: [x, y, z]}}


def test_trace_footage_comes_from_the_views_the_trace_names(tmp_path):
    """N views of a rig, each shown over the file its view names (relative to the trace's
    folder), through the graph's own video node when one reads that file, never a clip
    whose name merely contains the view's (calib_front for front)."""
    import cv2

    from nodegraph.registry import default_registry
    from nodes.anim.trace import trace_from_dict, write_trace

    (tmp_path / "shots").mkdir()
    for name in ("a", "b", "c", "calib_front"):
        cv2.imwrite(str(tmp_path / "shots" / f"{name}.png"), np.full((48, 64, 3), 80, np.uint8))
    doc = editor_nodes.sample_trace(())
    doc["views"] = {v: {"source": f"{f}.png", "size": [64, 48]}
                    for v, f in (("front", "a"), ("side", "b"), ("top", "c"))}
    write_trace(trace_from_dict(doc), tmp_path / "shots" / "t.trace.json")
    g = Graph(default_registry(), base_dir=tmp_path)
    g.add_node("rotoscope.video_source", "calib_front", params={"file": "shots/calib_front.png"})
    g.add_node("rotoscope.video_source", "side_clip", params={"file": "shots/b.png"})
    g.add_node("rotoscope.stick_trace", "trace", params={"file": "shots/t.trace.json"})
    g.evaluate(raise_errors=True)
    value = g.value("trace.trace")
    shown = footage.footage_for(g, "trace", value)
    assert list(shown) == ["front", "side", "top"]
    for view, name in (("front", "a"), ("side", "b"), ("top", "c")):
        assert footage._files(shown[view]) == [str((tmp_path / "shots" / f"{name}.png").resolve())]
    assert shown["side"] is g.value("side_clip.video")  # the graph's own reader of that file
    assert footage.footage_paths(g, "trace", value)["top"].endswith("shots/c.png")


def test_detections_accepted_per_link_and_above_a_threshold():
    """Detected suggestions carry a confidence per end; the trace viewer accepts one link,
    or every one whose both ends are confident enough, each as one typed edit."""
    from nodes.anim.trace import trace_from_dict, trace_to_dict
    from nodes.rotoscope import stick_trace as stk

    doc = editor_nodes.sample_trace((0, 12))
    for key, conf in zip(doc["keyframes"], ((0.9, 0.95), (0.4, 0.99)), strict=True):
        key["provenance"] = {"front": {"head": "detected", "spine": "detected"}}
        key["confidence"] = {"front": {"head": list(conf), "spine": [0.85, 0.81]}}
    t = trace_from_dict(doc)
    one = stk.accept_link(t, 12, "front", "head")
    assert one.keyframes[12].provenance_of("front", "head") == "traced"
    assert one.keyframes[12].provenance_of("front", "spine") == "detected"
    assert "head" not in one.keyframes[12].confidence.get("front", {})
    above = stk.accept_confident(t, 0.8)
    assert above.keyframes[0].provenance == {}  # head 0.9/0.95 and spine 0.85/0.81
    assert above.keyframes[12].provenance == {"front": {"head": "detected"}}  # 0.4 < 0.8
    new, inverse = stk.TraceEdit("accept", stk.accept_confident, (0.8,)).apply(
        trace_to_dict(t))
    assert set(inverse.args[0]) == {0, 12}  # the undo holds just the two keys it replaced
    back, _ = inverse.apply(new)
    assert trace_from_dict(back) == t


def test_outputs_idle_while_editing_and_export_writes_beside_the_graph(tmp_path, monkeypatch):
    """While editing, output nodes (writers) do not run; Export runs them into
    out/<graph name>/ beside the graph file, never into the current folder; the output
    folder can be changed."""
    from nodegraph import NodeType, Output, Param

    def _write(ctx, inputs, params):
        with ctx.outputs(True) as out:
            out.put(out.path(params["filename"], ".txt", (".txt",)), f"{inputs['x']}\n")
        return {"files": out.files}

    reg = editor_nodes.registry()
    from nodegraph import Input

    reg.add(NodeType("test.writer", "output", "Writes its input to a text file.",
                     inputs=(Input("x", "float"),), outputs=(Output("files", "files"),),
                     params=(Param("filename", "str", "x.txt"),), compute=_write))
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    g = Graph(reg)
    g.add_node("test.value", "value")
    g.add_node("test.writer", "writer")
    g.connect("value.x", "writer.x")
    g.save(tmp_path / "shots" / "take1.graph.json")
    st = EditorState(Graph.load(tmp_path / "shots" / "take1.graph.json", reg), background=False)
    assert st.writers() == ["writer"]
    st.evaluate()
    assert st.graph.status("value") == "cached" and st.node_view("writer").status == "idle"
    st.set_param("value", "value", 3.0)
    st.pump()
    assert st.graph.stats.get("writer", {}).get("evals", 0) == 0  # idle while editing
    folder = tmp_path / "shots" / "out" / "take1"
    assert st.output_folder() == folder
    st.export()
    assert (folder / "x.txt").read_text() == "3.0\n" and "exported to" in st.status.text
    assert list(cwd.iterdir()) == []  # nothing in the current folder, ever
    st.set_output_folder(tmp_path / "elsewhere")
    st.export()
    assert (tmp_path / "elsewhere" / "x.txt").exists()
    st.auto_export = True
    st.set_param("value", "value", 4.0)
    st.pump()
    assert (tmp_path / "elsewhere" / "x.txt").read_text() == "4.0\n"  # auto-export
    st.close()


def test_layout_is_remembered_in_the_users_config_folder(tmp_path):
    from nodegraph.editor import layout

    lay = layout.load_layout()
    assert lay == layout.Layout()  # nothing saved yet: the default, canvas the largest
    sz = lay.sizes(1600, 900)
    assert sz["nodes"][0] * sz["nodes"][1] > max(sz[k][0] * sz[k][1]
                                                 for k in ("inspector", "left", "right"))
    lay.top, lay.maximised = 0.3, True
    layout.save_layout(lay.clamp())
    assert layout.layout_file() == tmp_path / "config" / "rotograph" / "layout.json"
    assert layout.load_layout() == lay
    assert layout.Layout(top=0.3, maximised=True).sizes(1600, 900)["nodes"][1] == 0
    layout.layout_file().write_text("{nope")
    assert layout.load_layout() == layout.Layout()  # a broken file: the default, no error


def test_big_graphs_draw_the_view_its_neighbours_and_keep_the_selection():
    """Culling (display-free): the nodes in the view and its margin, nearest the centre
    first; drawn nodes stay until twice the margin; a node in view pulls in the node it
    links to; a node leaving the view stays selected unless the user's click replaced the
    selection."""
    import numpy as np

    from nodegraph.editor import culling

    g = Graph(editor_nodes.registry())
    for k in range(400):  # a 20 x 20 grid, 300 apart; one link from far away into view
        g.add_node("test.add", f"n{k}", pos=(300.0 * (k % 20), 300.0 * (k // 20)))
    g.connect("n399.x", "n0.a")
    idx = culling.build_index(g, {}, {"test.add": (200.0, 100.0)})
    lo, hi = np.array([0.0, 0.0]), np.array([650.0, 650.0])
    want = culling.wanted(idx, lo, hi, 50.0, set())
    assert set(want[:9]) == {f"n{r * 20 + c}" for r in range(3) for c in range(3)}
    assert want[0] == "n21"  # the centre's
    assert "n399" in want and "n3" not in want  # linked from view; beyond the margin
    # n2 (x 600..800) is beyond the margin of a view ending at 520, within twice it
    assert "n2" not in culling.wanted(idx, lo, hi - 130, 50.0, set())
    assert "n2" in culling.wanted(idx, lo, hi - 130, 50.0, {"n2"})  # drawn: no flicker
    # the selection: hidden nodes stay selected; a click replaces; a Ctrl+click adds
    sel = ["n1", "n2"]
    assert culling.merge_selection(sel, ["n1", "n2"], ["n2"], {"n1"}) is None
    assert culling.merge_selection(sel, ["n2"], ["n2", "n1"], set()) is None  # drawn again
    assert culling.merge_selection(sel, ["n2"], ["n5"], set()) == ["n5"]
    assert culling.merge_selection(sel, ["n2"], ["n2", "n5"], set()) == ["n1", "n2", "n5"]
    assert culling.merge_selection(sel, ["n2"], [], set()) == []


def test_evaluating_every_node_walks_the_ancestors_once():
    """The editor evaluates the whole graph as a list of targets: the needed set is every
    target's ancestors, found in one walk (one networkx call a target was quadratic)."""
    import networkx as nx

    g = Graph(editor_nodes.registry())
    g.add_node("test.value", "v")
    for k in range(1, 60):
        g.add_node("test.add", f"a{k}", params={"offset": 1.0})
        g.connect("v.x" if k == 1 else f"a{k - 1}.x", f"a{k}.a")
        if k > 3 and k % 4 == 0:
            g.connect(f"a{k - 3}.x", f"a{k}.b")
    targets = [f"a{k}" for k in range(5, 60, 7)]
    want = set(targets).union(*(nx.ancestors(g.dag, t) for t in targets))
    assert g._eval._with_ancestors(targets) == want
    g.evaluate(*[f"{t}.x" for t in targets])
    assert {n for n in g.nodes if g.status(n) == "cached"} == want  # and nothing more


def test_palette_finds_the_graphs_nodes_by_name(st):
    """"go to": ids holding every word (or whose type does), the id's own matches first."""
    st.graph.add_node("test.add", "a199")
    st.graph.add_node("test.add", "a1999")
    st.graph.add_node("test.value", "v1999")
    assert st.find_nodes("a1999") == ["a1999"]
    assert st.find_nodes("1999")[:2] == ["a1999", "v1999"]
    assert st.find_nodes("value 1999") == ["v1999"]
    assert st.find_nodes("") == [] and st.find_nodes("nothing") == []


def test_autosave_after_evaluation_waits_its_turn_on_a_big_graph(tmp_path):
    """Autosave on evaluation writes at once while saving is quick; a save that took long
    (a big graph) makes the next wait ten times that, then tick writes the edits owed."""
    now = [0.0]
    timer = iter(())  # a save's start and end on the timer: how long it "took"

    def timing() -> float:
        return next(timer)

    saver = autosave.Autosaver(interval=60, clock=lambda: now[0], timer=timing)
    g = Graph(editor_nodes.registry())
    g.path = tmp_path / "g.graph.json"
    g.add_node("test.value", "a")
    timer = iter((0.0, 0.001))
    assert saver.after_evaluation(g) is not None  # quick: written now
    g.set_param("a", "value", 2.0)
    now[0] = 0.5
    timer = iter((0.0, 2.0))  # this one takes 2 s
    assert saver.after_evaluation(g) is not None
    g.set_param("a", "value", 3.0)
    now[0] = 5.0
    assert saver.after_evaluation(g) is None and not saver.due(g)  # owed, waits 20 s
    now[0] = 21.0
    timer = iter((0.0, 2.0))
    assert saver.due(g) and saver.tick(g) is not None
    assert json.loads(autosave.side_file(g.path).read_text())["nodes"]["a"]["params"][
        "value"] == 3.0
