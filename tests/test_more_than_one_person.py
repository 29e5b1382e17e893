"""More than one person in the picture: rotoscope.detect_pose keeps one actor in every view
and frame (nodes.rotoscope.person_select), on synthetic figures (the steps alone) and on
the first 36 frames of Pose2Sim's two-actor demo (graphs/data/real_multi), where BlazePose
detects the woman in some views and the man in others."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nodes.rotoscope.detections import Detections, ViewDetections
from nodes.rotoscope.person_select import (
    AGREE,
    agreeing_views,
    choose_actor,
    drop_strays,
    hips,
    leapt,
    mask_polygon,
    pad_box,
    select_person,
)
from nodes.rotoscope.pose_detector import INDEX, N_LANDMARKS, FrameDetection, RegionCache
from nodes.rotoscope.rig_import import read_rig

ROOT = Path(__file__).resolve().parents[1]
CALIB = ROOT / "graphs" / "data" / "real" / "Calib.qca.txt"
MULTI = ROOT / "graphs" / "data" / "real_multi"
SIZE = (1088, 1920)

# --- synthetic: two figures on the demo's stage, projected by its calibration ----------

# a standing figure's landmarks (x to its left, y up, z forward), metres
HEIGHTS = {"nose": 1.62, "eye": 1.66, "ear": 1.64, "mouth": 1.58, "shoulder": 1.42,
           "elbow": 1.12, "wrist": 0.86, "pinky": 0.80, "index": 0.78, "thumb": 0.80,
           "hip": 0.95, "knee": 0.52, "ankle": 0.09, "heel": 0.05, "foot_index": 0.03}
SIDE = {"eye": 0.04, "ear": 0.08, "mouth": 0.03, "shoulder": 0.19, "elbow": 0.22,
        "wrist": 0.24, "pinky": 0.25, "index": 0.25, "thumb": 0.23, "hip": 0.11,
        "knee": 0.11, "ankle": 0.11, "heel": 0.11, "foot_index": 0.12}


def figure_3d(at: np.ndarray) -> np.ndarray:
    out = np.zeros((N_LANDMARKS, 3))
    for name, i in INDEX.items():
        side = 1.0 if "left" in name else -1.0 if "right" in name else 0.0
        part = name.removeprefix("left_").removeprefix("right_").removesuffix(
            "_left").removesuffix("_right")
        part = {"eye_inner": "eye", "eye_outer": "eye"}.get(part, part)
        fwd = 0.12 if part in ("nose", "foot_index") else 0.0
        out[i] = at + (side * SIDE.get(part, 0.0), HEIGHTS[part], fwd)
    return out


def stage(rig) -> np.ndarray:
    """The floor point the cameras look at most (nearest their optical axes)."""
    A, b = np.zeros((3, 3)), np.zeros(3)
    for cam in rig.cameras:
        d = cam.R[2] / np.linalg.norm(cam.R[2])
        M = np.eye(3) - np.outer(d, d)
        A += M
        b += M @ cam.center
    p = np.linalg.solve(A, b)
    p[1] = 0.0
    return p


@pytest.fixture(scope="module")
def scene():
    rig = read_rig(CALIB)
    centre = stage(rig)
    actor, other = figure_3d(centre), figure_3d(centre + (0.9, 0.0, 0.3))
    return rig, actor, other


def project(rig, view: str, pts3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return rig.camera(view).project(pts3), np.full(N_LANDMARKS, 0.9)


def detections(rig, frames: int, who) -> Detections:
    """`who(view, frame)` -> the 3-D figure that view's detector returns at that frame."""
    views = {}
    for n in rig.names:
        pts = np.full((frames, N_LANDMARKS, 2), np.nan)
        conf = np.zeros((frames, N_LANDMARKS))
        for f in range(frames):
            fig = who(n, f)
            if fig is not None:
                pts[f], conf[f] = project(rig, n, fig)
        views[n] = ViewDetections(n, f"{n}.mp4", SIZE, 60.0, np.arange(frames), pts, conf)
    return Detections(views)


class Finder:
    """A detector inside a box: the figure (of those given) whose hips lie in the box and
    are not under the mask; the first listed wins (the 'most prominent')."""

    def __init__(self, rig, figures):
        self.rig, self.figures, self.calls = rig, figures, []

    def __call__(self, view, frame, box, mask=None):
        import cv2

        self.calls.append((view, frame, box, mask))
        x0, y0, x1, y1 = box
        for fig in self.figures:
            p, c = project(self.rig, view, fig)
            h = hips(p)
            masked = mask is not None and cv2.pointPolygonTest(
                np.array(mask, np.int32), (float(h[0]), float(h[1])), False) >= 0
            if x0 <= h[0] < x1 and y0 <= h[1] < y1 and not masked:
                return FrameDetection(p, c)
        return FrameDetection(None, None)


def test_views_that_see_another_person_find_the_actor_in_a_crop(scene):
    rig, actor, other = scene
    # cam03 and cam04 detect the other person at every frame; cam02 from frame 3 on
    wrong = {"cam03": range(6), "cam04": range(6), "cam02": range(3, 6)}
    dets = detections(rig, 6, lambda n, f: other if f in wrong.get(n, ()) else actor)
    finder = Finder(rig, [actor, other])
    out, rep = select_person(dets, rig, "cam01", finder)
    for n in rig.names:
        for f in range(6):
            assert np.allclose(out.at(n, f)[0], project(rig, n, actor)[0]), (n, f)
    assert rep["views"]["cam03"] == {"found_in_crop": list(range(6))}
    assert rep["views"]["cam02"] == {"found_in_crop": [3, 4, 5]}
    assert "cam01" not in rep["views"]
    assert rep["actor"]["view"] == "cam01" and rep["actor"]["frame"] == 0


def test_the_actor_not_found_again_leaves_the_view_out(scene):
    rig, actor, other = scene
    dets = detections(rig, 4, lambda n, f: other if n == "cam04" else actor)
    out, rep = select_person(dets, rig, "cam01", Finder(rig, [other]))  # never the actor
    assert rep["views"] == {"cam04": {"left_out": [0, 1, 2, 3]}}
    assert all(out.at("cam04", f) is None for f in range(4))
    assert all(out.at("cam02", f) is not None for f in range(4))


def test_a_crop_that_finds_the_other_person_again_looks_past_it(scene):
    rig, actor, other = scene
    dets = detections(rig, 3, lambda n, f: other if n == "cam02" else actor)
    finder = Finder(rig, [other, actor])  # the other person is the more prominent
    out, rep = select_person(dets, rig, "cam01", finder)
    assert rep["views"] == {"cam02": {"found_in_crop": [0, 1, 2]}}
    assert any(mask is not None for v, _, _, mask in finder.calls if v == "cam02")
    assert np.allclose(out.at("cam02", 1)[0], project(rig, "cam02", actor)[0])


def test_the_reference_view_is_the_actor_even_outnumbered(scene):
    """Three views see the other person: the reference's person is still the actor."""
    rig, actor, other = scene
    dets = detections(rig, 3, lambda n, f: actor if n == "cam01" else other)
    out, rep = select_person(dets, rig, "cam01", Finder(rig, [other, actor]))
    for n in rig.names:
        assert np.allclose(out.at(n, 2)[0], project(rig, n, actor)[0]), n
    assert set(rep["views"]) == {"cam02", "cam03", "cam04"}


def test_a_pixel_point_names_the_other_person(scene):
    rig, actor, other = scene
    dets = detections(rig, 4, lambda n, f: actor)  # everyone detects the actor
    point = project(rig, "cam01", other)[0][INDEX["left_hip"]]
    out, rep = select_person(dets, rig, "cam01", Finder(rig, [actor, other]), point=point)
    for n in rig.names:
        for f in range(4):
            assert np.allclose(out.at(n, f)[0], project(rig, n, other)[0]), (n, f)
    assert rep["actor"]["point"] == [float(point[0]), float(point[1])]
    assert rep["actor"]["found_in_crop"] is True


def test_without_a_rig_each_view_keeps_its_person_over_time(scene):
    rig, actor, other = scene
    # cam02 leaps to the other person at frames 2 and 3
    dets = detections(rig, 5, lambda n, f: other if n == "cam02" and f in (2, 3) else actor)
    out, rep = select_person(dets, None, "cam01", Finder(rig, [actor, other]))
    assert rep["views"] == {"cam02": {"found_in_crop": [2, 3]}}
    assert rep["method"].startswith("time only")
    assert np.allclose(out.at("cam02", 3)[0], project(rig, "cam02", actor)[0])


def test_one_person_changes_nothing(scene):
    rig, actor, _ = scene
    dets = detections(rig, 5, lambda n, f: actor)
    finder = Finder(rig, [actor])
    out, rep = select_person(dets, rig, "cam01", finder)
    assert rep["views"] == {} and not finder.calls
    for n in rig.names:
        assert np.array_equal(out.views[n].points, dets.views[n].points, equal_nan=True)


def test_pieces(scene):
    rig, actor, other = scene
    a, b = project(rig, "cam01", actor), project(rig, "cam01", other)
    assert leapt(a[0], b[0]) and not leapt(a[0], a[0] + 3.0)
    assert choose_actor([a, b], b[0][INDEX["right_knee"]]) == 1
    views, errs, X, ok = agreeing_views(rig, {n: project(rig, n, actor) for n in rig.names},
                                        "cam01")
    assert X.shape == (7, 3) and ok.all()
    assert views == rig.names and max(errs.values()) < AGREE
    mixed = {**{n: project(rig, n, actor) for n in rig.names}, "cam03": project(rig, "cam03",
                                                                               other)}
    assert agreeing_views(rig, mixed, "cam01")[0] == ["cam01", "cam02", "cam04"]
    assert pad_box((100, 100, 200, 300), (250, 400)) == (30, 30, 250, 370)
    assert pad_box((-500, -500, -400, -400), SIZE) is None
    poly = mask_polygon(*a)
    assert len(poly) >= 3 and all(isinstance(v, int) for p in poly for v in p)


def test_a_limb_of_someone_else_is_dropped(scene):
    rig, actor, other = scene
    dets = detections(rig, 2, lambda n, f: actor)
    clean, dropped = drop_strays(dets, rig)
    assert dropped == {}
    assert all(np.array_equal(clean.views[n].conf, dets.views[n].conf) for n in rig.names)
    # cam03's left knee and ankle at frame 1 are the other person's
    v = dets.views["cam03"]
    pts = v.points.copy()
    theirs = project(rig, "cam03", other)[0]
    for lm in ("left_knee", "left_ankle"):
        pts[1, INDEX[lm]] = theirs[INDEX[lm]]
    from dataclasses import replace

    mixed = dets.with_views({**dets.views, "cam03": replace(v, points=pts)})
    clean, dropped = drop_strays(mixed, rig)
    assert dropped == {"cam03": 2}
    c = clean.views["cam03"].conf
    assert c[1, INDEX["left_knee"]] == 0 and c[1, INDEX["left_ankle"]] == 0
    assert c[1, INDEX["right_knee"]] > 0 and c[0, INDEX["left_knee"]] > 0
    assert np.array_equal(clean.views["cam01"].conf, dets.views["cam01"].conf)


def test_region_cache_keys_by_frame_box_and_mask(tmp_path):
    c = RegionCache(tmp_path, "abc")
    d = FrameDetection(np.ones((N_LANDMARKS, 2)), np.full(N_LANDMARKS, 0.5))
    c.put(3, (0, 0, 10, 10), d)
    c.put(3, (0, 0, 10, 10), FrameDetection(None, None), ((1, 1), (5, 1), (5, 5)))
    c.save()
    again = RegionCache(tmp_path, "abc")
    assert np.array_equal(again.get(3, (0, 0, 10, 10)).points, d.points)
    assert not again.get(3, (0, 0, 10, 10), ((1, 1), (5, 1), (5, 5))).found
    assert again.get(3, (0, 0, 10, 11)) is None and again.get(4, (0, 0, 10, 10)) is None


# --- the real two-actor footage ------------------------------------------------------

def _graph(cache: Path, **detect):
    from nodegraph.document import graph_from_document

    doc = {"format": "rotograph.graph", "version": 1, "nodes": {
        "cameras": {"type": "rotoscope.camera_rig",
                    "params": {"method": "calibrated", "file": str(CALIB)}},
        "detect": {"type": "rotoscope.detect_pose", "params": {
            "videos": str(MULTI / "cam*.mp4"), "frames": "stride", "stride": 2,
            "sync": "none", "cache_dir": str(cache), **detect}},
        "triangulate": {"type": "rotoscope.triangulate", "params": {}}},
        "links": [["cameras.rig", "detect.rig"], ["detect.trace", "triangulate.trace"],
                  ["cameras.rig", "triangulate.rig"]]}
    g = graph_from_document(doc, ROOT)
    g.allow_outside = True  # a test's own cache folder, outside any output folder
    return g


# Each actor's side of the platform in each view (hips x, pixels): the woman stands
# right of the man in cam01 and cam04, left of him in cam02 and cam03.
WOMAN_RIGHT = {"cam01": 600, "cam04": 640}
WOMAN_LEFT = {"cam02": 380, "cam03": 420}


def _on_side(dets: Detections, woman: bool) -> dict[str, list[float]]:
    wrong: dict[str, list[float]] = {}
    for n in dets.names:
        for f in dets.sync_frames():
            got = dets.at(n, f)
            if got is None:
                continue
            x = float(hips(got[0])[0])
            is_woman = x > WOMAN_RIGHT[n] if n in WOMAN_RIGHT else x < WOMAN_LEFT[n]
            if is_woman != woman:
                wrong.setdefault(n, []).append(f)
    return wrong


def _reprojection(g) -> np.ndarray:
    per_key = g.evaluate("triangulate.report")["per_key"]
    keys = per_key.values() if isinstance(per_key, dict) else per_key
    return np.array([e for k in keys for e in k["reproj_px"].values()])


@pytest.fixture(scope="module")
def multi(tmp_path_factory):
    pytest.importorskip("mediapipe")
    cache = tmp_path_factory.mktemp("multi_detections")
    g = _graph(cache)
    return g, cache, g.evaluate("detect.report")


def test_the_woman_cam01_sees_first_is_the_actor_in_every_view(multi):
    g, _, rep = multi
    dets = g.evaluate("detect.detections")
    assert _on_side(dets, woman=True) == {}
    # the views that detected the man found her in a crop (cam03, behind him, not always)
    assert {"cam02", "cam03", "cam04"} <= set(rep["people"]["views"])
    assert len(rep["people"]["views"]["cam04"]["found_in_crop"]) >= 10
    assert rep["people"]["actor"]["view"] == "cam01"
    err = _reprojection(g)
    # mixed (one person in some views, the other in others) the median was ~190 px
    assert np.median(err) < 30.0 and np.percentile(err, 90) < 45.0
    assert sum(rep["people"]["landmarks_dropped"].values()) > 0
    assert any("more than one person" in w for w in g.warnings("detect"))


def test_a_pixel_point_on_the_man_makes_him_the_actor(multi):
    _, cache, _ = multi
    g = _graph(cache, person=[420, 760])  # cam01 frame 0: the man's hips, behind her
    rep = g.evaluate("detect.report")
    assert _on_side(g.evaluate("detect.detections"), woman=False) == {}
    assert rep["people"]["actor"]["point"] == [420.0, 760.0]
    err = _reprojection(g)
    assert np.median(err) < 20.0 and np.percentile(err, 90) < 30.0


def test_a_rerun_reads_every_crop_from_the_cache(multi):
    g, cache, rep = multi
    again = _graph(cache)
    rep2 = again.evaluate("detect.report")
    assert rep2["people"]["detected_in_crops"] == 0
    assert rep2["people"]["crops_from_cache"] == (rep["people"]["detected_in_crops"]
                                                  + rep["people"]["crops_from_cache"])
    a, b = g.evaluate("detect.detections"), again.evaluate("detect.detections")
    assert a.content_key() == b.content_key()


def test_a_point_outside_the_picture_is_refused(multi):
    from nodegraph import EvaluationError

    _, cache, _ = multi
    g = _graph(cache, person=[5000, 10])
    with pytest.raises(EvaluationError, match=r"person: expected \[x, y\].*1088x1920.*5000"):
        g.evaluate("detect.report")


def test_point_param():
    from nodes.rotoscope.person_select import point_param

    assert point_param([], SIZE) is None and point_param(None, SIZE) is None
    assert point_param([10, 20.5], SIZE) == (10.0, 20.5)
    for bad in ([1], [1, 2, 3], "12", {"x": 1}, [-1, 5], [5, 1920], ["a", 1]):
        with pytest.raises(ValueError, match=r"expected \[x, y\]"):
            point_param(bad, SIZE)


def test_the_single_person_demo_is_left_as_detected(detection_cache):
    from nodegraph.document import graph_from_document

    real = ROOT / "graphs" / "data" / "real"
    doc = {"format": "rotograph.graph", "version": 1, "nodes": {
        "cameras": {"type": "rotoscope.camera_rig",
                    "params": {"method": "calibrated", "file": str(CALIB)}},
        "detect": {"type": "rotoscope.detect_pose", "params": {
            "videos": str(real / "cam*.mp4"), "frames": "stride", "stride": 5,
            "sync": "none", "cache_dir": str(detection_cache)}}},
        "links": [["cameras.rig", "detect.rig"]]}
    g = graph_from_document(doc, ROOT)
    people = g.evaluate("detect.report")["people"]
    assert people["views"] == {} and people["detected_in_crops"] == 0
    assert not any("more than one person" in w for w in g.warnings("detect"))
