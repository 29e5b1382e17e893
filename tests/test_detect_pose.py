"""rotoscope.detect_pose on the real Pose2Sim demo: BlazePose on a frame checked by eye, the
per-frame disk cache, keypoint sync recovering known offsets, clear errors (no detector,
no person), suggestions that never replace a traced segment, the landmark map."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from nodegraph import EvaluationError, Graph
from nodes.anim.skeleton import humanoid17
from nodes.anim.trace import DETECTED, TRACED, TraceKey
from nodes.rotoscope.detections import LIMB_INDEX, LIMB_JOINTS, Detections, merge_suggestions
from nodes.rotoscope.keypoint_sync import keypoint_offsets
from nodes.rotoscope.landmark_map import landmark_for_joint, link_map
from nodes.rotoscope.pose_detector import (
    DetectionCache,
    DetectorMissing,
    FrameDetection,
    RegionCache,
    detect_frames,
    file_digest,
    load_detector,
)
from nodes.rotoscope.video_source import open_source

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT.parent / "shared" / "data" / "real" / "pose2sim_single" / "videos"
MIN_CONF = 0.5

# cam01 frame 50, checked by eye (the actor faces the camera, right arm raised, right leg
# stretched out to image left): BlazePose's 12 limb joints, pixels in the 1080x1920 frame.
CAM01_F50 = {
    "left_shoulder": (674.5, 661.1), "right_shoulder": (608.7, 548.3),
    "left_elbow": (655.2, 796.8), "right_elbow": (507.3, 478.2),
    "left_wrist": (660.8, 914.8), "right_wrist": (629.9, 422.1),
    "left_hip": (486.4, 815.2), "right_hip": (413.3, 766.7),
    "left_knee": (468.2, 986.4), "right_knee": (284.8, 915.9),
    "left_ankle": (406.5, 1104.1), "right_ankle": (126.4, 1051.2),
}


@pytest.fixture(scope="module")
def demo(detection_cache):
    """The node run once over every frame of the four demo views (cache in a temp dir)."""
    cache = detection_cache
    g = _graph(str(DEMO / "*.mp4"), frames="all", cache_dir=str(cache), max_lag=15)
    g.evaluate("detect.report")
    return g, cache


def _graph(videos: str, **params) -> Graph:
    from nodegraph.document import graph_from_document

    doc = {"format": "rotograph.graph", "version": 1,
           "nodes": {"detect": {"type": "rotoscope.detect_pose",
                                "params": {"videos": videos, **params}}}, "links": []}
    g = graph_from_document(doc, ROOT)
    g.allow_outside = True  # a test's own cache folder, outside any output folder
    return g


def test_detects_every_limb_joint_on_a_real_frame():
    src = open_source(str(DEMO / "cam01.mp4"))
    det = load_detector()(src.frame(50))
    assert det.found
    for name, i in zip(LIMB_JOINTS, LIMB_INDEX, strict=True):
        assert det.confidence[i] > MIN_CONF, name
        assert np.linalg.norm(det.points[i] - CAM01_F50[name]) < 15.0, name


def test_cache_by_content_a_rerun_detects_nothing(tmp_path):
    calls = []

    def fake():
        def run(img):
            calls.append(1)
            return FrameDetection(np.full((33, 2), float(img.mean())), np.ones(33))
        return run

    video = tmp_path / "a.mp4"
    shutil.copy(DEMO / "cam02.mp4", video)
    src = open_source(str(video))
    got, ran = detect_frames(src.frame, [0, 5, 10], DetectionCache(tmp_path, file_digest(video)),
                             fake)
    assert ran == 3 and len(calls) == 3
    copy = tmp_path / "renamed.mp4"  # same content under another name: still cached
    shutil.copy(video, copy)
    again, ran = detect_frames(open_source(str(copy)).frame, [0, 5, 10, 15],
                               DetectionCache(tmp_path, file_digest(copy)), fake)
    assert ran == 1 and len(calls) == 4
    assert np.array_equal(again[5].points, got[5].points)


@pytest.mark.parametrize("text", ["[1, 2]", "{\"model\": 3}", "{\"frames\": []}", "not json",
                                  "{\"model\": \"M\", \"frames\": {\"0\": [[1, 2]]}}",
                                  "{\"model\": \"M\", \"regions\": {\"x\": 5}}"])
def test_a_damaged_cache_file_is_detected_again_and_rewritten(tmp_path, text):
    """Whatever a crash or a hand edit left in a cache file, it is ignored, not trusted
    and not fatal, and the next save replaces it (frame and region caches alike)."""
    det = FrameDetection(np.full((33, 2), 7.0), np.ones(33))
    for cache_of, put, get in (
            (DetectionCache, lambda c: c.put(3, det), lambda c: c.get(3)),
            (RegionCache, lambda c: c.put(3, (0, 0, 9, 9), det),
             lambda c: c.get(3, (0, 0, 9, 9)))):
        first = cache_of(tmp_path, "abc", model="M")
        first.path.write_text(text)
        damaged = cache_of(tmp_path, "abc", model="M")
        assert get(damaged) is None and not damaged.dirty
        put(damaged)
        damaged.save()
        again = cache_of(tmp_path, "abc", model="M")
        assert np.array_equal(get(again).points, det.points)


def test_node_suggests_detected_segments_with_confidence(demo):
    g, _ = demo
    out = g.outputs("detect")
    rep = out["report"]
    assert rep["views"] == ["cam01", "cam02", "cam03", "cam04"]
    assert not rep["no_person"]
    assert rep["untraced_links"] == {"Head": "no landmark marks its tip (left untraced)"}
    key = out["trace"][50]
    for view in rep["views"]:
        assert key.provenance_of(view, "LeftForeArm") == DETECTED
        c = key.confidence[view]["LeftForeArm"]
        assert min(c) >= MIN_CONF
    # every suggestion is the mapped landmarks (after the sync/swaps the node applied)
    dets: Detections = out["detections"]
    ends = {"LeftLeg": [25, 27], "RightLeg": [26, 28], "LeftArm": [11, 13],
            "RightArm": [12, 14], "LeftForeArm": [13, 15], "RightForeArm": [14, 16]}
    for view in rep["views"]:
        pts, conf = dets.at(view, 50)
        for link, idx in ends.items():
            seg = key.segment(view, link)
            if conf[idx].min() >= MIN_CONF:
                assert np.allclose(seg, pts[idx], atol=1e-6), (view, link)
            else:  # not offered, and said so
                assert seg is None
                assert link in rep["per_frame"]["50"][view]["low_confidence"]


def test_rerun_is_served_from_the_cache(demo):
    _, cache = demo
    g = _graph(str(DEMO / "*.mp4"), frames="stride", stride=10, cache_dir=str(cache), max_lag=15)
    g.evaluate("detect.report")
    rep = g.outputs("detect")["report"]
    assert rep["detected_now"] == {v: 0 for v in rep["views"]}


def test_one_view_is_detected_without_a_sync(demo):
    """One camera has nothing to line up with: the default keypoint sync steps aside (noted
    in the report) rather than failing the shot, and no sync window is detected."""
    _, cache = demo
    g = _graph(str(DEMO / "cam01.mp4"), frames="stride", stride=10, cache_dir=str(cache))
    g.evaluate("detect.report")
    out = g.outputs("detect")
    assert out["report"]["sync"] == {"mode": "none", "note": "one view: nothing to sync",
                                     "offsets": {"cam01": 0}}
    assert sorted(out["trace"]) == list(range(0, 100, 10))
    assert out["report"]["views"] == ["cam01"]


def test_keypoint_sync_recovers_frames_dropped_from_one_view(demo):
    g, _ = demo
    dets: Detections = g.outputs("detect")["detections"]
    base, _ = keypoint_offsets(Detections(dets.views), "cam01", 15)
    for view, drop in (("cam03", 7), ("cam04", 4)):
        v = dets.views[view]
        keep = v.frames >= drop  # the clip starts `drop` frames later: renumber from 0
        cut = type(v)(v.name, v.source, v.size, v.fps, v.frames[keep] - drop, v.points[keep],
                      v.conf[keep])
        views = {**dets.views, view: cut}
        got, rep = keypoint_offsets(Detections(views), "cam01", 15)
        assert got[view] == pytest.approx(base[view] - drop, abs=0.5), rep
        for other in ("cam03", "cam04"):
            if other != view:
                assert got[other] == pytest.approx(base[other], abs=0.5)


def test_missing_detector_names_the_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "mediapipe", None)
    monkeypatch.setitem(sys.modules, "mediapipe.python", None)
    monkeypatch.setitem(sys.modules, "mediapipe.python.solutions", None)
    with pytest.raises(DetectorMissing, match=r"pip install -e '\.\[detect\]'"):
        load_detector()


def test_missing_detector_in_the_node(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "mediapipe.python.solutions", None)
    g = _graph(str(DEMO / "cam01.mp4"), sync="none", stride=50, cache_dir=str(tmp_path))
    with pytest.raises(EvaluationError, match=r"\.\[detect\]"):
        g.evaluate("detect.report")


def test_a_view_with_no_person_is_an_error_naming_it(tmp_path):
    board = ROOT / "graphs" / "data" / "calib_front.mp4"  # a ChArUco board, nobody
    g = _graph(str(board), sync="none", stride=20, cache_dir=str(tmp_path))
    with pytest.raises(EvaluationError, match="no person detected"):
        g.evaluate("detect.report")


def test_no_person_is_reported_per_frame(tmp_path):
    folder = tmp_path / "views"
    folder.mkdir()
    shutil.copy(DEMO / "cam01.mp4", folder / "actor.mp4")
    shutil.copy(ROOT / "graphs" / "data" / "calib_front.mp4", folder / "board.mp4")
    g = _graph(str(folder), sync="none", stride=10, last=20, cache_dir=str(tmp_path))
    g.evaluate("detect.report")
    rep = g.outputs("detect")["report"]
    assert rep["no_person"]["board"] == [0, 10, 20]
    assert rep["per_frame"]["20"]["board"] == "no person"
    assert any("board" in w and "no person" in w for w in g.warnings("detect"))


def test_suggestions_never_replace_a_traced_segment():
    traced = TraceKey(5, {"cam01": {"LeftArm": [[1, 2], [3, 4]]}})
    sugg = TraceKey(5, {"cam01": {"LeftArm": [[9, 9], [8, 8]], "LeftLeg": [[5, 5], [6, 6]]}},
                    provenance={"cam01": {"LeftArm": DETECTED, "LeftLeg": DETECTED}},
                    confidence={"cam01": {"LeftArm": (0.9, 0.8), "LeftLeg": (0.7, 0.6)}})
    out, held = merge_suggestions({5: traced}, {5: sugg, 10: sugg})
    k = out[5]
    assert held == 1
    assert np.array_equal(k.segment("cam01", "LeftArm"), [[1, 2], [3, 4]])
    assert k.provenance_of("cam01", "LeftArm") == TRACED
    assert k.provenance_of("cam01", "LeftLeg") == DETECTED
    assert k.confidence["cam01"] == {"LeftLeg": (0.7, 0.6)}
    assert out[10].frame == 10 or out[10] is sugg
    # the confidence survives the trace file round trip
    assert TraceKey.from_dict(k.to_dict()) == k


def test_landmark_map_by_joint_names():
    assert landmark_for_joint("LeftForeArm") == "left_elbow"
    assert landmark_for_joint("lShldr") == "left_shoulder"
    assert landmark_for_joint("rThigh") == "right_hip"
    assert landmark_for_joint("RightUpLeg") == "right_hip"
    assert landmark_for_joint("RightLeg") == "right_knee"
    assert landmark_for_joint("upperarm.L") == "left_shoulder"
    assert landmark_for_joint("calf_r") == "right_knee"
    assert landmark_for_joint("Spine1") is None
    links, why = link_map(humanoid17())
    assert links["LeftLeg"] == ("left_knee", "left_ankle")
    assert "Head" in why and "Head" not in links
    links, _ = link_map(humanoid17(), {"LeftLeg": ["left_knee", "left_heel"], "Hips": None})
    assert links["LeftLeg"] == ("left_knee", "left_heel") and "Hips" not in links
    with pytest.raises(ValueError, match="unknown landmark"):
        link_map(humanoid17(), {"LeftLeg": ["left_knee", "left_toe"]})


@pytest.mark.parametrize("name, landmark", [
    ("mixamorig:LeftArm", "left_shoulder"), ("mixamorig:RightUpLeg", "right_hip"),
    ("mixamorig:LeftForeArm", "left_elbow"), ("Bip01 L UpperArm", "left_shoulder"),
    ("Bip01 R Calf", "right_knee"), ("J_Bip_R_LowerLeg", "right_knee"),
    ("L_Elbow", "left_elbow"), ("DEF-upper_arm.L", "left_shoulder"), ("lShin", "left_knee"),
    ("LHipJoint", None), ("Spine1", None), ("rCollar", None), ("RootNode", None),
    # Mixamo's fingers name their hand (X Bot, exported by Blender's glTF I/O 5.0): no wrist
    ("mixamorig:LeftHand", "left_wrist"), ("mixamorig:LeftHandIndex1", None),
    ("mixamorig:RightHandThumb2", None), ("LeftHandPinky4", None), ("RightHandRing1", None)])
def test_joint_names_of_other_rigs_find_their_landmark(name, landmark):
    assert landmark_for_joint(name) == landmark


def test_a_mixamo_hands_fingers_are_not_traced_as_more_hands():
    """Three Mixamo characters exported by Blender's glTF I/O 4.5 / 5.0 (X Bot and two
    others, 65-67 joints) mapped 57 links: each of the 40 finger joints (LeftHandIndex1
    …, named after the hand) took the hand's wrist-to-knuckles segment, so the solve aimed
    every finger, the thumb too, along the hand. Now the hand is traced, its fingers not."""
    from skeleton_files import mixamo_hand

    links, why = link_map(mixamo_hand())
    assert set(links) == {"mixamorig:LeftForeArm", "mixamorig:LeftHand"}
    assert links["mixamorig:LeftHand"] == ("left_wrist", ["left_index", "left_pinky"])
    assert "no landmark matches" in why["mixamorig:LeftHandThumb1"]


def test_a_namespaced_rig_maps_as_its_plain_names_do():
    """Mixamo's `mixamorig:` prefix (and a mirror that names sides by a lone letter)."""
    from dataclasses import replace

    from nodes.anim.skeleton import Skeleton
    from nodes.rotoscope.fit_figure import mirror_name

    sk = _load("walk_05_01.bvh", 0.056444)
    ns = Skeleton("mixamo", tuple(replace(j, name="mixamorig:" + j.name) for j in sk.joints),
                  sk.unit_scale)
    plain, _ = link_map(sk)
    named, why = link_map(ns)
    assert named == {"mixamorig:" + k: v for k, v in plain.items()}
    assert why["mixamorig:Head"] == "no landmark marks its tip (left untraced)"
    assert mirror_name("mixamorig:LeftArm") == "mixamorig:RightArm"
    assert mirror_name("Bip01 L UpperArm") == "Bip01 R UpperArm"
    assert mirror_name("J_Bip_R_LowerLeg") == "J_Bip_L_LowerLeg"
    assert mirror_name("Spine1") is None


def test_landmark_map_of_an_imported_cmu_skeleton():
    from nodes.rotoscope.skeleton import load_skeleton

    bvh = ROOT.parent / "shared" / "data" / "mocap" / "walk_05_01.bvh"
    sk, _ = load_skeleton("bvh", str(bvh), 0.056444)
    links, why = link_map(sk)
    assert links["LeftArm"] == ("left_shoulder", "left_elbow")
    assert links["LeftForeArm"] == ("left_elbow", "left_wrist")
    assert links["LeftUpLeg"] == ("left_hip", "left_knee")
    assert links["RightLeg"] == ("right_knee", "right_ankle")
    assert links["RightFoot"] == ("right_ankle", "right_foot_index")
    assert links["LeftHand"] == ("left_wrist", ["left_index", "left_pinky"])  # finger base
    # the spine and neck from the rig's rest pose, up the chain to the ears
    chain = ["LowerBack", "Spine", "Spine1", "Neck", "Neck1"]
    for a, b in zip(chain, chain[1:], strict=False):
        assert links[a][1] == links[b][0]  # one chain: each link starts at the last's tip
    assert links["Neck1"][1] == ["left_ear", "right_ear"]
    ts = [links[k][0]["torso"] for k in chain[:4]]
    assert ts == sorted(ts) and 0.0 < ts[0] < 0.5 and 0.8 < ts[3] <= 1.0
    assert 0 < links["Neck"][1]["neck"] < 1
    assert why["Head"] == "no landmark marks its tip (left untraced)"
    assert {"LeftToeBase", "LThumb"} <= set(why) and "Spine" not in why


def _load(name: str, unit: float):
    from nodes.rotoscope.skeleton import load_skeleton

    return load_skeleton("bvh", str(ROOT.parent / "shared" / "data" / "mocap" / name),
                         unit)[0]


@pytest.mark.parametrize("name, unit", [("walk_05_01.bvh", 0.056444), ("walk_02_01.bvh", 0.01)])
def test_torso_points_land_on_the_rigs_own_spine_joints(name, unit):
    """Landmarks placed on the rig's rest joints, seen from the front (orthographic): each
    spine and neck end the map gives falls on the joint it stands for."""
    from nodes.rotoscope.landmark_map import evaluate_spec
    from nodes.rotoscope.pose_detector import INDEX

    sk = _load(name, unit)
    links, _ = link_map(sk)
    rest = sk.rest_positions
    pts = np.zeros((33, 2))
    at = {}
    for link, (a, _) in links.items():
        if isinstance(a, str):
            at[a] = sk.index(link)
    for lm in ("left_hip", "right_hip", "left_shoulder", "right_shoulder"):
        pts[INDEX[lm]] = rest[at[lm], :2]
    spine = [k for k, (a, _) in links.items() if not isinstance(a, str)]
    ear_tip = next(k for k in spine if links[k][1] == ["left_ear", "right_ear"])
    head = sk.tip_index(sk.index(ear_tip))
    for side, lm in ((1, "left_ear"), (-1, "right_ear")):
        pts[INDEX[lm]] = rest[head, :2] + [side * 0.07, 0.0]
    conf = np.ones(33)
    assert len(spine) >= 4
    for link in spine:
        for spec, j in zip(links[link], (sk.index(link), sk.tip_index(sk.index(link))),
                           strict=True):
            p, _ = evaluate_spec(spec, pts, conf)
            assert np.linalg.norm(p - rest[j, :2]) < 0.015, (link, spec)


def test_a_neck_point_in_the_map_param_is_checked():
    links, _ = link_map(humanoid17(), {"Neck": [{"torso": 1.0}, {"neck": 0.5}]})
    assert links["Neck"] == ({"torso": 1.0}, {"neck": 0.5})
    for bad in ({"neck": "x"}, {"torso": 1.0, "neck": 1.0}, {"chin": 0.5}, {"neck": True}):
        with pytest.raises(ValueError, match="neck point"):
            link_map(humanoid17(), {"Neck": [{"torso": 1.0}, bad]})


def test_a_rig_without_the_views_cameras_is_an_error_naming_them(tmp_path):
    folder = tmp_path / "views"
    folder.mkdir()
    shutil.copy(DEMO / "cam01.mp4", folder / "front.mp4")
    shutil.copy(DEMO / "cam02.mp4", folder / "cam02.mp4")
    from nodegraph.document import graph_from_document

    real = ROOT / "graphs" / "data" / "real"
    doc = {"format": "rotograph.graph", "version": 1,
           "nodes": {"rig": {"type": "rotoscope.camera_rig",
                             "params": {"method": "calibrated",
                                        "file": str(real / "Calib.qca.txt")}},
                     "detect": {"type": "rotoscope.detect_pose",
                                "params": {"videos": str(folder), "cache_dir": str(tmp_path)}}},
           "links": [["rig.rig", "detect.rig"]]}
    g = graph_from_document(doc, ROOT)
    g.allow_outside = True  # a test's own cache folder, outside any output folder
    with pytest.raises(EvaluationError, match=r"no camera for view\(s\) front .*cam01"):
        g.evaluate("detect.report")


def test_subframe_views_interpolates_to_the_fractional_offset() -> None:
    from nodes.rotoscope.detections import ViewDetections
    from nodes.rotoscope.keypoint_sync import subframe_views

    frames = np.arange(20)
    pts = np.zeros((20, 33, 2))
    pts[..., 0] = 10.0 * frames[:, None]  # x moves 10 px a frame
    pts[7] = np.nan  # no person at source frame 7
    conf = np.where(np.isfinite(pts[..., 0]), 0.9, 0.0)
    conf[5, 0] = 0.3
    v = ViewDetections("a", "a.mp4", (100, 100), 60.0, frames, pts, conf)
    got, rep = subframe_views(Detections({"a": v, "b": v}), {"a": 2.4, "b": -1.25})
    assert got.offsets == {"a": 2, "b": -1}
    pa, ca = got.at("a", 3)  # source time 5.4: between frames 5 and 6
    assert np.allclose(pa[:, 0], 54.0) and ca[0] == pytest.approx(0.3)  # the lesser conf
    pb, _ = got.at("b", 4)  # source time 2.75: 3 back a quarter toward 2
    assert np.allclose(pb[:, 0], 27.5)
    # frame 6 needs 7 (no person): kept as it was, and counted
    assert np.allclose(got.at("a", 4)[0][:, 0], 60.0)
    assert rep["a"]["fraction"] == 0.4 and rep["a"]["kept"] >= 2
    assert rep["b"]["fraction"] == -0.25


def test_subframe_sync_in_the_node_samples_between_frames(demo):
    _, cache = demo
    runs = {}
    for on in (False, True):
        g = _graph(str(DEMO / "*.mp4"), frames="stride", stride=10, cache_dir=str(cache),
                   max_lag=15, subframe=on)
        g.evaluate("detect.report")
        runs[on] = g.outputs("detect")
    sub = runs[True]["report"]["sync"]["subframe"]
    fracs = runs[True]["report"]["sync"]["offsets_subframe"]
    assert runs[True]["report"]["detected_now"] == {v: 0 for v in sub}  # all cached
    off, on = runs[False]["detections"], runs[True]["detections"]
    assert off.offsets == on.offsets
    for view, r in sub.items():
        a = fracs[view] - off.offsets[view]
        assert r["fraction"] == pytest.approx(a, abs=0.01)  # the report rounds to 0.01
        if abs(a) < 1e-3:
            continue
        assert r["interpolated"] > 0
        a = r["fraction"]  # (rounded to 0.001: the comparison allows for it)
        step = 1 if a > 0 else -1
        f = 40
        p0, p1 = off.at(view, f)[0], off.at(view, f + step)[0]
        assert np.allclose(on.at(view, f)[0], (1 - abs(a)) * p0 + abs(a) * p1, atol=0.05)


def test_one_real_view_with_its_calibrated_camera_solves_where_the_actor_is(detection_cache):
    """cam01 alone, its camera from the real calibration linked into single_view: the
    figure lies in that phone's picture plane and stands on its ray, 2.5-4.5 m off (the
    four-view solve has the actor 3.1-3.6 m from it), so it reprojects onto the
    detections; read in the front plane, as before a rig could give it, it is far off."""
    from nodegraph.document import graph_from_document
    from nodes.anim import forward_kinematics

    def run(sv: dict, rig_link: bool) -> tuple[Graph, float]:
        doc = {"format": "rotograph.graph", "version": 1, "nodes": {
            "cameras": {"type": "rotoscope.camera_rig",
                        "params": {"method": "calibrated",
                                   "file": "graphs/data/real/Calib.qca.txt"}},
            "detect": {"type": "rotoscope.detect_pose",
                       "params": {"videos": str(DEMO / "cam01.mp4"), "stride": 4}},
            "sv": {"type": "rotoscope.single_view", "params": sv}},
            "links": [["cameras.rig", "detect.rig"], ["detect.trace", "sv.trace"]]
            + ([["cameras.rig", "sv.rig"]] if rig_link else [])}
        g = graph_from_document(doc, ROOT)
        g.evaluate()
        cam = g.outputs("cameras")["rig"].camera("cam01")
        trace, poses = g.outputs("detect")["trace"], g.outputs("sv")["poses"]
        err = []
        for k in poses.keys():
            p = poses[k]
            pos = forward_kinematics(p.skeleton, p.root[None], p.quats[None])[0]
            for link, seg in trace[k].segments["cam01"].items():
                err.append(np.linalg.norm(cam.project(pos[p.skeleton.index(link)][None])[0]
                                          - seg[0]))
        return g, float(np.median(err))

    g, px = run({}, rig_link=True)
    cam = g.outputs("cameras")["rig"].camera("cam01")
    depth = [cam.to_camera(p.root[None])[0, 2] for p in g.outputs("sv")["poses"].values()]
    assert 2.5 < min(depth) and max(depth) < 4.5
    assert px < 50.0
    _, named = run({"plane": "front"}, rig_link=False)
    assert named > 200.0
