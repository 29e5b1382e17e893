"""Videos named for the wrong cameras of the calibration (two phones' files swapped, a
take's cameras numbered in another order, one video given an unfilmed camera's name):
said before anything is solved, with the `rename` that fits (`view_checks.camera_naming`),
instead of every view's actor dropped as "another person" and a sync error that the
person "is detected in only 0 frames". Real detections of the Pose2Sim demo."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from nodegraph import EvaluationError, Graph
from nodegraph.document import graph_from_document
from nodes.anim.rig import fit_rig
from nodes.rotoscope.detections import Detections
from nodes.rotoscope.rig_import import read_rig
from nodes.rotoscope.view_checks import (
    camera_naming,
    camera_naming_message,
    image_fit_check,
    image_fit_message,
)

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "graphs" / "data" / "real"


def _named(dets: Detections, names: dict[str, str]) -> Detections:
    """Each view name given the detections of the demo's view it maps to."""
    return Detections({n: dataclasses.replace(dets.views[src], name=n)
                       for n, src in names.items()})


@pytest.mark.parametrize("names, said", [
    ({"cam01": "cam01", "cam02": "cam03", "cam03": "cam02", "cam04": "cam04"},
     {"cam02": "cam03", "cam03": "cam02"}),
    ({"cam01": "cam02", "cam02": "cam03", "cam03": "cam01", "cam04": "cam04"},
     {"cam01": "cam02", "cam02": "cam03", "cam03": "cam01"}),
    ({"cam01": "cam01", "cam02": "cam04", "cam03": "cam03"}, {"cam02": "cam04"}),
    ({"cam01": "cam02", "cam02": "cam01"}, {"cam01": "cam02", "cam02": "cam01"}),
    # cam03/cam04 swapped: said with three or four views (their pairs with the others
    # show it: 46.5 against 11.8 px); with those two views alone it is not (docs)
    ({"cam01": "cam01", "cam02": "cam02", "cam03": "cam04", "cam04": "cam03"},
     {"cam03": "cam04", "cam04": "cam03"}),
    ({"cam02": "cam02", "cam03": "cam04", "cam04": "cam03"},
     {"cam03": "cam04", "cam04": "cam03"}),
])
def test_videos_named_for_other_cameras_are_found(demo_detections, names, said):
    dets, rig = demo_detections
    found = camera_naming(_named(dets, names), rig)
    assert found is not None and found["views"] == said
    assert found["epipolar_px_best"] < 0.5 * found["epipolar_px_named"]
    # the rename turns the rig into the one the videos were filmed with: checked again,
    # nothing is said
    renamed = dataclasses.replace(rig, cameras=tuple(
        dataclasses.replace(c, name=found["rename"].get(c.name, c.name)) for c in rig.cameras))
    assert sorted(renamed.names) == sorted(rig.names)
    for view in names:
        assert renamed.camera(view).name == view
        got, want = renamed.camera(view), rig.camera(said.get(view, view))
        assert np.array_equal(got.R, want.R) and np.array_equal(got.t, want.t)
    assert camera_naming(_named(dets, names), renamed) is None


def test_videos_named_right_are_not_questioned(demo_detections):
    dets, rig = demo_detections
    assert camera_naming(dets, rig) is None
    assert camera_naming(_named(dets, {"cam01": "cam01", "cam02": "cam02"}), rig) is None
    assert camera_naming(_named(dets, {"cam03": "cam03"}), rig) is None  # one view


def test_swapped_videos_stop_the_template_with_the_rename(tmp_path, detection_cache):
    """cam02.mp4 and cam03.mp4 swapped in the real-capture template: refused naming both
    and the rename; with it pasted into camera_rig, the demo's own sync and solve."""
    pytest.importorskip("mediapipe")
    shoot = tmp_path / "shoot"
    shoot.mkdir()
    for name, src in (("cam01", "cam01"), ("cam02", "cam03"), ("cam03", "cam02"),
                      ("cam04", "cam04")):
        (shoot / f"{name}.mp4").symlink_to(DEMO / f"{src}.mp4")
    g = Graph.load(ROOT / "graphs" / "real_capture.graph.json")
    g.set_param("detect", "videos", str(shoot / "cam*.mp4"))
    g.set_param("detect", "cache_dir", str(detection_cache))
    with pytest.raises(EvaluationError) as err:
        g.evaluate("detect.report")
    msg = str(err.value)
    assert "'cam02' like camera 'cam03', 'cam03' like camera 'cam02'" in msg
    assert '`rename` {"cam03": "cam02", "cam02": "cam03"}' in msg
    g.set_param("cameras", "rename", {"cam03": "cam02", "cam02": "cam03"})
    g.evaluate("detect.report", "triangulate.report")
    sync = g.outputs("detect")["report"]["sync"]
    # the demo's offsets (test_real_capture: cam02 1, cam03 3), under the swapped names
    assert sync["offsets"] == {"cam01": 0, "cam02": 3, "cam03": 1, "cam04": 0}
    assert g.outputs("triangulate")["report"]["reproj_px_mean"] < 13.0


def test_the_message_names_each_view_and_the_rename():
    msg = camera_naming_message({"views": {"a": "b", "b": "a"}, "epipolar_px_named": 54.8,
                                 "epipolar_px_best": 11.8, "rename": {"b": "a", "a": "b"}})
    assert msg.startswith("the videos do not look like the rig's cameras of their names: "
                          "'a' like camera 'b', 'b' like camera 'a' (named so, the views' "
                          "detected joints lie a median 11.8 px from each other's epipolar "
                          "lines; as named, 54.8 px)")
    assert '{"b": "a", "a": "b"}' in msg


def _cropped(dets: Detections, view: str, size: tuple[int, int], at: tuple[float, float]
             ) -> Detections:
    """`view`'s detections as in footage cropped to `size` with its top-left corner at
    `at` in the calibrated picture."""
    v = dets.views[view]
    pts = v.points - np.asarray(at, float)
    return Detections({**dets.views, view: dataclasses.replace(v, points=pts, size=size)})


@pytest.mark.parametrize("how, at, said", [
    ("origin", (94.0, 210.0), "centre"),  # ffmpeg's crop is centred; the default origin
    ("centre", (0.0, 0.0), "origin"),  # cropped at the right/bottom, taken as centred
])
def test_footage_cropped_otherwise_than_image_fit_says_is_named(demo_detections, how, at, said):
    dets, rig = demo_detections
    calibrated = dataclasses.replace(read_rig(str(DEMO / "Calib.qca.txt")), image_fit=how)
    cut = _cropped(dets, "cam02", (900, 1500), at)
    fitted, _ = fit_rig(calibrated, {n: v.size for n, v in cut.views.items()})
    found = image_fit_check(cut, calibrated, fitted)
    assert found is not None and list(found["views"]) == ["cam02"]
    px = found["views"]["cam02"]["epipolar_px"]
    assert found["views"]["cam02"]["best"] == said and px[said] < 0.5 * px[how]
    msg = image_fit_message(found)
    assert f"set camera_rig's image_fit to {said}" in msg and "view 'cam02' (900x1500 px" in msg
    # set as said: nothing to say
    right = dataclasses.replace(calibrated, image_fit=said)
    assert image_fit_check(cut, right, fit_rig(right, {n: v.size for n, v in
                                                       cut.views.items()})[0]) is None


def test_the_demo_footage_of_its_own_size_is_not_questioned(demo_detections):
    """cam01 is 1080 px wide, calibrated at 1088: origin or centre, 4 px apart, fit alike."""
    dets, _ = demo_detections
    calibrated = read_rig(str(DEMO / "Calib.qca.txt"))
    fitted, _ = fit_rig(calibrated, {n: v.size for n, v in dets.views.items()})
    assert image_fit_check(dets, calibrated, fitted) is None


def _rigged_detection(shoot: Path, cache: Path) -> Graph:
    """detect_pose over `shoot`'s videos (every other of the first 20 frames, no sync)
    with the demo's calibration linked."""
    doc = {"format": "rotograph.graph", "version": 1, "nodes": {
        "cameras": {"type": "rotoscope.camera_rig",
                    "params": {"method": "calibrated", "file": str(DEMO / "Calib.qca.txt")}},
        "detect": {"type": "rotoscope.detect_pose",
                   "params": {"videos": str(shoot / "cam*.mp4"), "stride": 2, "last": 19,
                              "sync": "none", "cache_dir": str(cache)}}},
        "links": [["cameras.rig", "detect.rig"]]}
    g = graph_from_document(doc, ROOT)
    g.allow_outside = True  # a test's own cache folder, outside any output folder
    return g


def test_a_centred_crop_stops_the_node_saying_which_image_fit(tmp_path, detection_cache):
    """A phone's video cropped with ffmpeg (centred, its default) beside an uncropped one:
    refused naming image_fit = centre, where before the person selection dropped the
    cropped view's every frame as "another person"."""
    pytest.importorskip("mediapipe")
    import subprocess

    shoot = tmp_path / "shoot"
    shoot.mkdir()
    (shoot / "cam01.mp4").symlink_to(DEMO / "cam01.mp4")
    subprocess.run(["ffmpeg", "-v", "error", "-i", str(DEMO / "cam02.mp4"), "-frames:v", "20",
                    "-vf", "crop=900:1500", "-c:v", "libx264", "-preset", "ultrafast",
                    str(shoot / "cam02.mp4")], check=True)
    g = _rigged_detection(shoot, detection_cache)
    with pytest.raises(EvaluationError, match=r"view 'cam02' \(900x1500 px, calibrated at "
                       r"1088x1920\): taken as cropped at the right/bottom \(image_fit = "
                       r"origin\).*set camera_rig's image_fit to centre"):
        g.evaluate("detect.report")
    g.set_param("cameras", "image_fit", "centre")
    g.evaluate("detect.report")


def test_check_views_off_lets_a_misjudged_rig_through(tmp_path, detection_cache):
    """The check is the user's to turn off (a rig it misjudges): the same swapped files
    are refused with it on, saying how to turn it off, and run through with it off."""
    pytest.importorskip("mediapipe")
    shoot = tmp_path / "shoot"
    shoot.mkdir()
    for name, src in (("cam01", "cam01"), ("cam02", "cam03"), ("cam03", "cam02")):
        (shoot / f"{name}.mp4").symlink_to(DEMO / f"{src}.mp4")
    g = _rigged_detection(shoot, detection_cache)
    with pytest.raises(EvaluationError, match="'cam02' like camera 'cam03'.*set "
                       "detect_pose's check_views off"):
        g.evaluate("detect.report")
    g.set_param("detect", "check_views", False)
    g.evaluate("detect.report")
    assert sorted(g.outputs("detect")["detections"].names) == ["cam01", "cam02", "cam03"]


def _squeezed(dets: Detections, view: str, sx: float) -> Detections:
    """`view`'s detections as in its footage resampled by `sx` across only (an anamorphic
    camera's squeezed picture), pixel centres kept at integers."""
    v = dets.views[view]
    pts = v.points.copy()
    pts[..., 0] = (pts[..., 0] + 0.5) * sx - 0.5
    size = (round(v.size[0] * sx), v.size[1])
    return Detections({**dets.views, view: dataclasses.replace(v, points=pts, size=size)})


def test_views_made_differently_are_each_fitted_by_view_fits(demo_detections):
    """cam02 cropped centred, cam03 an anamorphic camera's squeezed picture (half as
    wide), one image_fit for the rig: no single value fits both. The check names each
    view's fit and the view_fits that gives them; set, each view is fitted its own way."""
    dets, _ = demo_detections
    calibrated = read_rig(str(DEMO / "Calib.qca.txt"))
    cut = _squeezed(_cropped(dets, "cam02", (900, 1500), (94.0, 210.0)), "cam03", 0.5)
    sizes = {n: v.size for n, v in cut.views.items()}
    found = image_fit_check(cut, calibrated, fit_rig(calibrated, sizes)[0])
    assert found is not None and {v: r["best"] for v, r in found["views"].items()} == {
        "cam02": "centre", "cam03": "scale"}
    assert image_fit_message(found).endswith(
        "the views were made differently: set camera_rig's image_fit to centre and "
        "view_fits to {\"cam03\": \"scale\"} (or use a calibration made at the footage's size)")
    right = dataclasses.replace(calibrated, image_fit="centre", view_fits={"cam03": "scale"})
    fitted, notes = fit_rig(right, sizes)
    assert image_fit_check(cut, right, fitted) is None
    k2, k3 = fitted.camera("cam02").K, fitted.camera("cam03").K
    c2, c3 = calibrated.camera("cam02").K, calibrated.camera("cam03").K
    assert np.allclose(k2[:2, 2] - c2[:2, 2], [(900 - 1088) / 2, (1500 - 1920) / 2])
    assert np.isclose(k3[0, 0], c3[0, 0] * 0.5) and np.isclose(k3[1, 1], c3[1, 1])
    assert any("cam03" in n and "rescaled by (0.5000, 1.0000)" in n for n in notes)
    # only a view that needs a fit counts: a rig whose other views are of their size
    one = image_fit_check(_squeezed(dets, "cam03", 0.5), calibrated, fit_rig(
        calibrated, {n: v.size for n, v in _squeezed(dets, "cam03", 0.5).views.items()})[0])
    assert image_fit_message(one).endswith("set camera_rig's image_fit to scale (or use a "
                                           "calibration made at the footage's size)")


def test_view_fits_in_the_node_are_checked_and_an_old_graph_keys_as_before(tmp_path):
    from nodes.anim.rig import read_rig as read_rig_file
    from nodes.anim.rig import write_rig

    def rig_node(**params) -> Graph:
        doc = {"format": "rotograph.graph", "version": 1, "nodes": {"cameras": {
            "type": "rotoscope.camera_rig", "params": {
                "method": "calibrated", "file": str(DEMO / "Calib.qca.txt"), **params}}},
            "links": []}
        return graph_from_document(doc, ROOT)

    old = rig_node(image_fit="centre")  # saved before view_fits: every view centred
    old.evaluate("cameras.rig")
    rig = old.outputs("cameras")["rig"]
    assert rig.view_fits == {} and rig.fit_of("cam03") == "centre"
    assert rig.content_key() == repr((rig.method, [c.to_dict() for c in rig.cameras],
                                      rig.focal_point.tolist(), "centre")).encode()
    g = rig_node(view_fits={"cam03": "scale"})
    g.evaluate("cameras.rig", "cameras.report")
    rig = g.outputs("cameras")["rig"]
    assert (rig.fit_of("cam03"), rig.fit_of("cam01")) == ("scale", "origin")
    assert g.outputs("cameras")["report"]["view_fits"] == {"cam03": "scale"}
    assert rig.content_key() != dataclasses.replace(rig, view_fits={}).content_key()
    back = read_rig_file(write_rig(rig, tmp_path / "r.rig.json"))
    assert back.view_fits == {"cam03": "scale"} and back.content_key() == rig.content_key()
    for fits, said in [({"cam9": "scale"}, r"view_fits names views the rig has no camera "
                        r"for: \['cam9'\] \(its cameras: \['cam01', "),
                       ({"cam03": "squeeze"}, r"view_fits: view 'cam03': 'squeeze' is no "
                        r"image fit; use one of centre, origin, scale, error"),
                       ("[1]", r"view_fits: expected \{view name: fit\}")]:
        with pytest.raises(EvaluationError, match=said):
            rig_node(view_fits=fits).evaluate("cameras.rig")
