"""Footage aids for any number of named views: the flash sync node over N views and the
in-between tracker on views named like a real capture's (cam01, cam02, ...)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from nodegraph import Graph

DATA = Path(__file__).resolve().parents[1] / "graphs" / "data"
TRUTH = json.loads((DATA / "sample_truth.json").read_text())


def _views(tmp: Path, names: dict[str, str]) -> str:
    """Link the sample videos under view names; returns the glob."""
    (tmp / "v").mkdir()
    for view, file in names.items():
        (tmp / "v" / f"{view}.mp4").symlink_to(DATA / file)
    return str(tmp / "v" / "*.mp4")


def _flash(file: str) -> int:
    return TRUTH["videos"][file]["flash_frame"]


def test_flash_sync_of_three_named_views(tmp_path) -> None:
    files = {"cam01": "walk_front.mp4", "cam02": "walk_side.mp4",
             "cam03": "kick_punch_side.mp4"}
    g = Graph()
    g.out_dir = tmp_path
    n = g.add_node("rotoscope.sync", params={"plot": False,
                                             "videos": _views(tmp_path, files)})
    sync, rep = g.evaluate(f"{n}.sync"), g.evaluate(f"{n}.report")
    want = {v: _flash(f) - _flash(files["cam01"]) for v, f in files.items()}
    assert sync.reference == "cam01" and sync.offsets == want
    assert rep["views"] == list(files)
    views = g.evaluate(f"{n}.views")
    assert list(views) == list(files)
    from nodes.rotoscope.video_source import open_source

    side = open_source(str(DATA / "walk_side.mp4"))
    assert np.array_equal(views["cam02"].frame(10), side.frame(10 + want["cam02"]))
    assert g.evaluate(f"{n}.front") is None  # no front linked
    # another reference, then manual offsets for any view
    g.set_param(n, "reference", "cam02")
    assert g.evaluate(f"{n}.sync").offsets == {v: o - want["cam02"] for v, o in want.items()}
    g.set_param(n, "mode", "manual")
    g.set_param(n, "reference", "")
    g.set_param(n, "offsets", {"cam02": 5, "cam03": -2})
    assert g.evaluate(f"{n}.sync").offsets == {"cam01": 0, "cam02": 5, "cam03": -2}


def test_flash_sync_mixes_linked_inputs_and_named_files(tmp_path) -> None:
    g = Graph()
    g.out_dir = tmp_path
    f = g.add_node("rotoscope.video_source", params={"file": str(DATA / "walk_front.mp4")})
    n = g.add_node("rotoscope.sync", params={
        "plot": False, "videos": _views(tmp_path, {"cam02": "walk_side.mp4"})})
    g.connect(f"{f}.video", f"{n}.front")
    sync = g.evaluate(f"{n}.sync")
    assert sync.reference == "front"
    assert sync.offsets == {"front": 0, "cam02": TRUTH["side_lead"]}


def test_flash_sync_refuses_one_view_and_unknown_names(tmp_path) -> None:
    g = Graph()
    g.out_dir = tmp_path
    n = g.add_node("rotoscope.sync", params={
        "plot": False, "videos": _views(tmp_path, {"cam01": "walk_front.mp4"})})
    with pytest.raises(Exception, match="at least two views"):
        g.evaluate(f"{n}.sync")
    g.set_param(n, "videos", str(tmp_path / "v"))
    f = g.add_node("rotoscope.video_source", params={"file": str(DATA / "walk_side.mp4")})
    g.connect(f"{f}.video", f"{n}.side")
    g.set_param(n, "reference", "cam09")
    with pytest.raises(Exception, match="no view 'cam09'"):
        g.evaluate(f"{n}.sync")


def _renamed_trace(tmp: Path, names: dict[str, str]) -> Path:
    """The sample's traced walk with its views renamed (and copied: {new: old})."""
    d = json.loads((DATA / "walk.trace.json").read_text())
    d["views"] = {new: {**d["views"][old], "source": f"{new}.mp4"} for new, old in names.items()}
    for k in d["keyframes"]:
        for field in ("segments", "provenance", "confidence"):
            if field in k:
                k[field] = {new: k[field][old] for new, old in names.items()
                            if old in k[field]}
    p = tmp / "walk.trace.json"
    p.write_text(json.dumps(d))
    return p


def _track(g: Graph, trace: Path, **link: str) -> tuple[dict, dict]:
    t = g.add_node("rotoscope.stick_trace", params={"file": str(trace)})
    n = g.add_node("rotoscope.inbetween", params={"mode": "track", **link.pop("params", {})})
    g.connect(f"{t}.trace", f"{n}.trace")
    for port, src in link.items():
        g.connect(src, f"{n}.{port}")
    return g.evaluate(f"{n}.trace"), g.evaluate(f"{n}.report")


def test_tracking_named_views_equals_the_front_side_pair(tmp_path) -> None:
    # the reference: the two-view sample through front/side
    g = Graph()
    g.out_dir = tmp_path
    vf = g.add_node("rotoscope.video_source", params={"file": str(DATA / "walk_front.mp4")})
    vs = g.add_node("rotoscope.video_source", params={"file": str(DATA / "walk_side.mp4")})
    s = g.add_node("rotoscope.sync", params={"plot": False})
    g.connect(f"{vf}.video", f"{s}.front")
    g.connect(f"{vs}.video", f"{s}.side")
    ref, ref_rep = _track(g, DATA / "walk.trace.json", front=f"{s}.front", side=f"{s}.side")
    # three named views: cam01 = front, cam02 = side, cam03 = front again
    names = {"cam01": "front", "cam02": "side", "cam03": "front"}
    trace = _renamed_trace(tmp_path, names)
    glob = _views(tmp_path, {"cam01": "walk_front.mp4", "cam02": "walk_side.mp4",
                             "cam03": "walk_front.mp4"})
    h = Graph()
    h.out_dir = tmp_path
    sn = h.add_node("rotoscope.sync", params={"plot": False, "videos": glob})
    got, rep = _track(h, trace, views=f"{sn}.views")
    assert rep["added"] == ref_rep["added"] and rep["added"]
    for f in rep["added"]:
        for new, old in names.items():
            a, b = got[f].segments.get(new, {}), ref[f].segments.get(old, {})
            assert a.keys() == b.keys()
            for link in a:
                np.testing.assert_array_equal(a[link], b[link])
    # the same footage named by `videos` and lined up by the linked sync
    got2, rep2 = _track(h, trace, sync=f"{sn}.sync", params={"videos": glob})
    assert rep2["added"] == rep["added"]
    assert all(np.array_equal(got2[f].segments[v][ln], got[f].segments[v][ln])
               for f in rep["added"] for v in got[f].segments for ln in got[f].segments[v])


def test_tracking_reports_views_without_footage(tmp_path) -> None:
    trace = _renamed_trace(tmp_path, {"cam01": "front", "cam02": "side"})
    g = Graph()
    g.out_dir = tmp_path
    glob = _views(tmp_path, {"cam01": "walk_front.mp4"})
    got, rep = _track(g, trace, params={"videos": glob})
    assert rep["views_without_footage"] == ["cam02"]
    assert rep["added"] and all(set(got[f].segments) <= {"cam01"} for f in rep["added"])
