"""Trace format: round trip, header checks, validation reports, provenance through save/load."""

import json

import numpy as np
import pytest

from nodes.anim.skeleton import humanoid17
from nodes.anim.trace import (
    INTERPOLATED,
    TRACED,
    TRACKED,
    Trace,
    TraceFormatError,
    TraceKey,
    ViewInfo,
    read_trace,
    segment_stack,
    trace_from_dict,
    trace_to_dict,
    validate_trace,
    write_trace,
)

SK = humanoid17()
VIEWS = {"front": ViewInfo("front", "front.mp4", (640, 360)),
         "side": ViewInfo("side", "clips/side.mp4", (640, 360))}


def _full_key(frame: int, dx: float = 0.0) -> TraceKey:
    segs = {v: {link: [[100 + i * 10 + dx, 50.0], [105 + i * 10 + dx, 90.0]]
                for i, link in enumerate(SK.links)} for v in VIEWS}
    return TraceKey(frame, segs, twist={"Chest": 10.0},
                    root={"front": [300.0, 200.0], "side": [310.0, 201.0]})


def _trace() -> Trace:
    k5 = _full_key(5, 2.0)
    k5 = TraceKey(5, k5.segments, k5.twist, k5.root,
                  provenance={"front": {"LeftArm": INTERPOLATED}, "side": {"Head": TRACKED}},
                  connected=False)
    return Trace("humanoid17", VIEWS, {5: k5, 0: _full_key(0)})


def test_round_trip_file_keeps_everything(tmp_path):
    t = _trace()
    p = tmp_path / "walk.trace.json"
    write_trace(t, p)
    d = json.loads(p.read_text())
    assert d["format"] == "rotograph.trace" and d["version"] == 1
    back = read_trace(p)
    assert back == t
    assert back.frames == [0, 5]
    assert back.views["side"].source == "clips/side.mp4"  # relative path kept as written
    k = back.keyframes[5]
    assert k.provenance_of("front", "LeftArm") == INTERPOLATED
    assert k.provenance_of("side", "Head") == TRACKED
    assert k.provenance_of("front", "Head") == TRACED
    assert k.connected is False and back.keyframes[0].connected is True
    np.testing.assert_allclose(k.segments["front"]["Hips"], [[102, 50], [107, 90]])
    assert k.twist == {"Chest": 10.0}


def test_content_key_changes_only_with_content():
    a, b = _full_key(0), _full_key(0)
    assert a.content_key() == b.content_key() and a == b
    assert _full_key(0, 0.5).content_key() != a.content_key()
    assert TraceKey(0, a.segments, a.twist, a.root, connected=False) != a
    assert TraceKey(0, a.segments, {"Chest": 11.0}, a.root) != a
    moved = dict(a.root, side=[310.0, 202.0])
    assert TraceKey(0, a.segments, a.twist, moved) != a
    assert TraceKey(0, a.segments, a.twist, a.root,
                    provenance={"front": {"Hips": TRACKED}}) != a
    renamed = {v: {("Spine" if n == "Hips" else "Hips" if n == "Spine" else n): s
                   for n, s in ls.items()} for v, ls in a.segments.items()}
    assert TraceKey(0, renamed, a.twist, a.root) != a  # same arrays under other links
    assert TraceKey(1, a.segments, a.twist, a.root) != a


def test_segments_are_read_only_arrays():
    k = _full_key(0)
    s = k.segments["front"]["Hips"]
    assert s.shape == (2, 2) and s.dtype == np.float64
    with pytest.raises(ValueError):
        s[0, 0] = 1.0


def test_rejects_unknown_format_and_newer_version(tmp_path):
    d = trace_to_dict(_trace())
    with pytest.raises(TraceFormatError, match="not a stick trace"):
        trace_from_dict({**d, "format": "rotograph.graph"})
    with pytest.raises(TraceFormatError, match="newer"):
        trace_from_dict({**d, "version": 2})
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(TraceFormatError, match="not valid JSON"):
        read_trace(p)


def test_rejects_bad_segment_shape_and_duplicate_frames():
    d = trace_to_dict(_trace())
    d["keyframes"][0]["segments"]["front"]["Hips"] = [1, 2, 3]
    with pytest.raises(TraceFormatError, match="shape"):
        trace_from_dict(d)
    d = trace_to_dict(_trace())  # the bulk parse still names the bad segment
    d["keyframes"][1]["segments"]["side"]["LeftLeg"] = [[1, 2], [3, float("nan")]]
    with pytest.raises(TraceFormatError, match="frame 5 view 'side' link 'LeftLeg'"):
        trace_from_dict(d)
    d = trace_to_dict(_trace())
    d["keyframes"].append(d["keyframes"][0])
    with pytest.raises(TraceFormatError, match="twice"):
        trace_from_dict(d)
    with pytest.raises(TraceFormatError, match="provenance"):
        TraceKey(0, {}, provenance={"front": {"Hips": "guessed"}})


def test_complete_trace_validates_clean():
    assert validate_trace(_trace(), SK) == {}


def test_validation_reports_each_problem_per_keyframe():
    good = _full_key(0)
    segs = {v: dict(s) for v, s in good.segments.items()}
    segs["front"]["Tail"] = np.array([[1.0, 1.0], [2.0, 2.0]])       # unknown link
    segs["front"]["LeftArm"] = np.array([[10.0, 10.0], [10.0, 10.0]])  # zero length
    segs["side"]["Head"] = np.array([[10.0, 10.0], [700.0, 10.0]])     # outside 640 wide
    del segs["side"]["RightFoot"]                                     # missing link
    bad = TraceKey(3, segs, root={"front": [-5.0, 3.0]})
    only_front = TraceKey(7, {"front": good.segments["front"]})       # missing view
    report = validate_trace(Trace("humanoid17", VIEWS, {0: good, 3: bad, 7: only_front}), SK)
    assert set(report) == {3, 7}
    text = "\n".join(report[3])
    assert "unknown link 'Tail'" in text
    assert "'LeftArm' has a zero-length segment" in text
    assert "'Head' tip (700.0, 10.0) is outside" in text
    assert "missing links RightFoot" in text
    assert "root mark (-5.0, 3.0) is outside" in text
    assert report[7] == ["view 'side' has no segments"]


def test_validation_names_skeleton_mismatch():
    t = Trace("other_figure", VIEWS, {0: _full_key(0)})
    assert "skeleton 'other_figure'" in validate_trace(t, SK)[0][0]


def test_the_file_has_one_line_per_keyframe_so_a_one_key_edit_is_a_one_line_diff(tmp_path):
    t = _trace()
    a, b = tmp_path / "a.trace.json", tmp_path / "b.trace.json"
    write_trace(t, a)
    assert json.loads(a.read_text()) == json.loads(json.dumps(trace_to_dict(t)))
    edited = Trace(t.skeleton, t.views, {**t.keyframes, 5: _full_key(5, 7.0)})
    write_trace(edited, b)
    old, new = a.read_text().splitlines(), b.read_text().splitlines()
    assert len(old) == len(new)
    changed = [i for i, (x, y) in enumerate(zip(old, new, strict=True)) if x != y]
    assert len(changed) == 1 and '"frame": 5' in new[changed[0]]
    empty = tmp_path / "empty.trace.json"
    write_trace(Trace("humanoid17", VIEWS, {}), empty)
    assert json.loads(empty.read_text())["keyframes"] == []


def test_a_trace_file_changed_by_another_program_is_read_anew(tmp_path):
    """The process keeps the trace it last wrote or read per file (an editor stroke on a
    long trace then parses nothing), but only while the file is exactly that one."""
    from nodegraph import Graph
    from nodegraph.registry import default_registry
    from nodes.anim.trace import known_trace

    p = tmp_path / "t.trace.json"
    t = _trace()
    write_trace(t, p)
    assert known_trace(p) is t
    g = Graph(default_registry(), base_dir=tmp_path)
    g.add_node("rotoscope.stick_trace", "trace", params={"file": p.name})
    g.evaluate("trace.trace")
    assert g.value("trace.trace")[0] is t.keyframes[0]  # served, not parsed again
    # another program rewrites the file: same path, other content
    d = trace_to_dict(t)
    d["keyframes"][0]["twist"] = {"Chest": -33.0}
    p.write_text(json.dumps(d))
    assert known_trace(p) is None
    g.evaluate("trace.trace")
    assert g.value("trace.trace")[0].twist == {"Chest": -33.0}
    assert known_trace(p) is not None and known_trace(p).keyframes[0].twist == {"Chest": -33.0}


def test_segment_stack_of_other_keys_equals_the_trace_keys_arrays():
    """Keys of another kind (segments by view and link) stack as TraceKeys do: NaN where a
    view or link is not traced, a link the key lacks, a view it lacks, a None segment."""
    from types import SimpleNamespace

    keys = [_full_key(0), TraceKey(3, {"front": {SK.links[2]: [[1.0, 2.0], [3.0, 4.0]]}})]
    views, links = ("side", "front", "top"), (SK.links[2], "NoSuchLink", SK.links[0])
    got = segment_stack(keys, views, links)
    assert got.shape == (2, 3, 3, 2, 2)
    assert np.array_equal(got[1, 1, 0], [[1.0, 2.0], [3.0, 4.0]])
    assert np.isnan(got[1, 0]).all() and np.isnan(got[:, 2]).all() and np.isnan(got[:, :, 1]).all()
    plain = [SimpleNamespace(segments={v: dict(s) for v, s in k.segments.items()}) for k in keys]
    plain[1].segments["front"][SK.links[0]] = None
    assert np.array_equal(segment_stack(plain, views, links), got, equal_nan=True)
    assert segment_stack([], views, links).shape == (0, 3, 3, 2, 2)
