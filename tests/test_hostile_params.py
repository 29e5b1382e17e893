"""Params a hostile or careless user gives (found by setting odd values on every param of
the shipped templates): each is refused naming the param and the value, never a bare
TypeError from deep inside a node, an overflow written into a file, or a text looked up
as an attribute of a library."""

from __future__ import annotations

import numpy as np
import pytest

from nodegraph import NodeError
from nodegraph.params import ParamError, coerce
from nodegraph.registry import default_registry
from nodes.anim.camera import intrinsics, look_at
from nodes.editing.interpolate import resolve_rates
from nodes.editing.timing_curve import per_key_values
from nodes.output.render import draw_floor_grid
from nodes.rotoscope.calibrate import DICTIONARIES, BoardSpec, CalibrationError
from nodes.rotoscope.foreshortening import stack_rotation


@pytest.mark.parametrize("spec", [[[0, 0], [0, 0]], [None], {"12": [1]}, ["fast"]])
def test_a_timing_control_that_is_not_numbers_names_its_param(spec: object) -> None:
    with pytest.raises(ValueError, match=r"^slopes (entry|keyframe) \S+: expected a number"):
        per_key_values(spec, [0, 12, 24], 1.0, per_interval=True, name="slopes")


def test_a_timing_control_typed_as_text_is_still_a_number() -> None:
    assert per_key_values(["1.5", 2], [0, 12, 24], 1.0, per_interval=True) == [1.5, 2.0]
    assert per_key_values({"12": "0.25"}, [0, 12, 24], 0.0, name="knots") == [0.0, 0.25, 0.0]


def test_a_keyframe_named_in_a_clip_without_labels_says_so() -> None:
    with pytest.raises(ValueError, match="carry no source frames.*give a list"):
        per_key_values({"0": 1.0}, [None, None], 0.0, name="eases")


@pytest.mark.parametrize("stack", [[1e12], [["u"]], [["u", "ten"]], [["x", 10]], [5, 6],
                                   [["u", None]], [["v", [10]]], [["n", True]]])
def test_a_cube_turn_that_is_not_axis_and_degrees_is_refused(stack: list) -> None:
    with pytest.raises(ValueError, match=r"a cube turn is \[axis, degrees\]"):
        stack_rotation(stack)


def test_a_floor_grid_too_fine_to_draw_is_refused_with_the_step_that_works() -> None:
    img = np.zeros((72, 96, 3), np.uint8)
    cam = look_at("c", np.array([3.0, 2.0, 3.0]), np.zeros(3), intrinsics(40.0, (96, 72)),
                  (96, 72))
    lo, hi = np.array([-1.0, 0.0, -1.0]), np.array([1.0, 0.0, 1.0])
    with pytest.raises(NodeError, match=r"grid step of 1e-300 m draws .* at least 0\.002 m"):
        draw_floor_grid(img, cam, lo, hi, 1e-300)


@pytest.mark.parametrize("src, out", [(1e-300, 0.0), (24.0, 1e-9)])
def test_a_frame_rate_too_slow_to_be_one_is_refused(src: float, out: float) -> None:
    with pytest.raises(ValueError, match="is not a frame rate"):
        resolve_rates(src, out, 0.0)
    assert resolve_rates(0.5, 0.0, 0.0) == (0.5, 0.5)  # a time-lapse is fine


def test_a_marker_dictionary_is_one_of_opencvs_never_any_attribute() -> None:
    with pytest.raises(CalibrationError, match="not one of OpenCV's"):
        BoardSpec(dictionary="drawDetectedMarkers")
    param = {p.name: p for p in default_registry().get("rotoscope.calibrate").params}["dictionary"]
    with pytest.raises(ParamError, match="is not one of DICT_4X4_50"):
        coerce(param, "getPredefinedDictionary")
    import cv2

    for name in DICTIONARIES:  # every name offered is one this OpenCV has
        assert isinstance(getattr(cv2.aruco, name), int)


def test_a_trace_of_one_keyframe_is_refused_as_a_still_not_misnamed_as_a_timing_mismatch(
        tmp_path) -> None:
    """It failed two nodes later, at the timing curve: "the timing input (2 frames at 24
    fps) does not belong to this clip (1 at 24)"."""
    import json
    from pathlib import Path

    from nodegraph import Graph

    graphs = Path(__file__).resolve().parents[1] / "graphs"
    doc = json.loads((graphs / "data" / "walk.trace.json").read_text())
    doc["keyframes"] = doc["keyframes"][:1]
    trace = tmp_path / "one.trace.json"
    trace.write_text(json.dumps(doc))
    g = Graph.load(graphs / "two_view_capture.graph.json")
    g.out_dir = tmp_path / "out"
    g.set_param("trace", "file", str(trace))
    g.evaluate("timing", raise_errors=False)
    assert "is a still, not motion" in g.errors["interpolate"].message
    assert g.errors["timing"].upstream == "interpolate"


@pytest.mark.parametrize("name, says", [("", "a camera has no name"),
                                        ("x" * 5000, "5000 characters long")])
def test_a_calibrated_camera_without_a_usable_name_is_refused(name: str, says: str) -> None:
    from nodes.anim.camera import Camera
    from nodes.rotoscope.rig_checks import camera_problems

    cam = Camera(name, intrinsics(50.0, (640, 360)), np.eye(3), np.array([0.0, 0.0, 4.0]),
                 (640, 360))
    problems = camera_problems(cam)
    assert len(problems) == 1 and says in problems[0]
    assert all(len(p) < 300 for p in camera_problems(
        Camera(name, np.zeros((3, 3)), np.eye(3), np.zeros(3), (640, 360))))


def test_a_folder_a_graph_names_to_write_into_must_be_under_the_output_folder(tmp_path
                                                                              ) -> None:
    """detect_pose's cache_dir: a shared graph file naming '../..' made a node create
    folders and write its cache files wherever the file said."""
    from nodegraph.context import Context

    graph_dir, out, cache = tmp_path / "graphs", tmp_path / "out", tmp_path / "cache"
    ctx = Context("detect", graph_dir, out)
    with pytest.raises(NodeError, match=r"cache_dir '\.\./elsewhere' is outside the output "
                       r"folder .*--allow-outside"):
        ctx.write_folder("cache_dir", "../elsewhere")
    assert ctx.write_folder("cache_dir", str(out / "cache")) == out / "cache"
    assert ctx.write_folder("cache_dir", str(cache / "a"), also=cache) == cache / "a"
    ctx.allow_outside = True
    assert ctx.write_folder("cache_dir", "../elsewhere") == tmp_path / "elsewhere"


def test_detect_pose_refuses_a_cache_folder_outside_the_output_folder(tmp_path) -> None:
    pytest.importorskip("mediapipe")
    from pathlib import Path

    from nodegraph.document import graph_from_document

    root = Path(__file__).resolve().parents[1]
    doc = {"format": "rotograph.graph", "version": 1, "links": [], "nodes": {"detect": {
        "type": "rotoscope.detect_pose", "params": {
            "videos": str(root / "graphs" / "data" / "real" / "cam01.mp4"), "stride": 50,
            "sync": "none", "cache_dir": str(tmp_path / "elsewhere")}}}}
    g = graph_from_document(doc, root)
    g.out_dir = tmp_path / "out"
    g.evaluate(raise_errors=False)
    assert "is outside the output folder" in g.errors["detect"].message
    assert not (tmp_path / "elsewhere").exists()
