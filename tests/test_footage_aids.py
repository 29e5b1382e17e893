"""In-betweens and LK tracking against the sample's known poses; provenance kept on save/load.

What is claimed where: spline in-betweens are not checked against the footage (they are
close on a slow stretch of the walk, not everywhere); tracks between two keys are checked,
and every endpoint they offer is within 2 px of truth on the whole sample (the rest are
flagged in the report); tracks past the last key are unchecked and capped in confidence."""

import json
from pathlib import Path

import numpy as np
import pytest

from nodegraph import Graph
from nodes.anim.camera import Camera
from nodes.anim.skeleton import humanoid17
from nodes.anim.trace import INTERPOLATED, TRACED, TRACKED, Trace, read_trace, write_trace
from nodes.rotoscope.inbetween import (
    UNVERIFIED_SCALE,
    add_suggestions,
    inbetween_keys,
    track_between,
    track_key,
)
from nodes.rotoscope.sample_footage import SIDE_LEAD, clip_for, traced_key
from nodes.rotoscope.video_source import open_source

DATA = Path(__file__).resolve().parents[1] / "graphs" / "data"
TRUTH = json.loads((DATA / "sample_truth.json").read_text())
SK = humanoid17()
CAMS = [Camera.from_dict(d) for d in TRUTH["rig"]["cameras"]]


def _exact_keys(motion: str) -> dict:
    clip = clip_for(motion, 0, 60, SK)
    rng = np.random.default_rng(0)
    return {f: traced_key(SK, f, clip.root[f], clip.quats[f], CAMS, rng, jitter=0.0)
            for f in range(60)}


@pytest.fixture(scope="module")
def exact():
    return _exact_keys("walk")


def _getters(motion: str) -> dict:
    front = open_source(str(DATA / f"{motion}_front.mp4"), cache_frames=128)
    side = open_source(str(DATA / f"{motion}_side.mp4"), cache_frames=128)
    return {"front": front.frame, "side": lambda s: side.frame(s + SIDE_LEAD)}  # sync clock


def _errors(keys, exact, view):
    return np.array([np.linalg.norm(k.segments[view][ln] - exact[f].segments[view][ln], axis=1)
                     for f, k in keys.items() for ln in k.segments.get(view, {})]).ravel()


def test_spline_inbetweens_near_truth(exact):
    trace = read_trace(DATA / "walk.trace.json")
    keys = inbetween_keys(trace, list(range(20, 26)), "spline")
    assert sorted(keys) == [21, 22, 23, 24]  # keyframes 20 and 25 are not replaced
    assert all(k.provenance_of(v, ln) == INTERPOLATED for k in keys.values()
               for v, ls in k.segments.items() for ln in ls)
    for view in ("front", "side"):
        err = _errors(keys, exact, view)
        assert np.median(err) < 2.0 and np.percentile(err, 75) < 2.0


def test_linear_inbetween_exact_for_linear_motion():
    trace = read_trace(DATA / "walk.trace.json")
    keys = inbetween_keys(trace, [2], "linear")
    a, b = trace.keyframes[0], trace.keyframes[5]
    want = a.segments["front"]["Hips"] * 0.6 + b.segments["front"]["Hips"] * 0.4
    np.testing.assert_allclose(keys[2].segments["front"]["Hips"], want)


def test_lk_tracking_near_truth_over_five_frames(exact):
    front = open_source(str(DATA / "walk_front.mp4"))
    res = track_key(exact[20], {"front": front.frame}, 5)
    assert sorted(res.keys) == [21, 22, 23, 24, 25]
    err = _errors(res.keys, exact, "front")
    assert np.median(err) < 1.0 and np.mean(err < 2.0) > 0.85
    conf = [c for f in res.confidence.values() for ls in f.values() for c in ls.values()]
    # nothing checks a forward-only track against a later key: its confidence is capped
    assert all(0 < c[0] <= UNVERIFIED_SCALE and 0 < c[1] <= UNVERIFIED_SCALE for c in conf)
    assert res.keys[21].provenance_of("front", "LeftUpLeg") == TRACKED


def test_suggestions_never_replace_traced_and_provenance_survives_save(tmp_path):
    trace = read_trace(DATA / "walk.trace.json")
    sugg = inbetween_keys(trace, range(0, 60), "spline")
    fake = {0: next(iter(sugg.values()))}  # a suggestion colliding with traced key 0
    fake = {0: type(fake[0])(0, fake[0].segments, provenance=fake[0].provenance)}
    out = add_suggestions(add_suggestions(trace, sugg), fake)
    assert out.keyframes[0] == trace.keyframes[0]
    assert len(out.keyframes) == 56
    p = tmp_path / "t.trace.json"
    write_trace(out, p)
    back = read_trace(p)
    assert back == out
    assert back.keyframes[1].provenance_of("side", "Head") == INTERPOLATED
    assert back.keyframes[5].provenance_of("side", "Head") == TRACED


def test_inbetween_node_adds_keys():
    g = Graph()
    t = g.add_node("rotoscope.stick_trace", params={"file": str(DATA / "walk.trace.json")})
    n = g.add_node("rotoscope.inbetween", params={"step": 1})
    g.connect(f"{t}.trace", f"{n}.trace")
    out = g.evaluate(f"{n}.trace")
    assert len(out) == 56 and out.meta["skeleton"] == "humanoid17"
    assert out[5] == g.evaluate(f"{t}.trace")[5]


def _bridge_all(trace: Trace, getters: dict, view: str) -> tuple[list, int, list]:
    """Checked tracks over every gap of `trace`: (offered (frame, link, seg)), segments asked,
    flagged entries."""
    ks = sorted(trace.keyframes)
    spline = inbetween_keys(trace, list(range(ks[0], ks[-1] + 1)), "spline")
    offered, asked, flagged = [], 0, []
    for a, b in zip(ks, ks[1:], strict=False):
        r = track_between(trace.keyframes[a], trace.keyframes[b], {view: getters[view]}, spline)
        assert sorted(r.keys) == list(range(a + 1, b))
        for f, k in r.keys.items():
            for ln, seg in k.segments.get(view, {}).items():
                assert k.provenance_of(view, ln) == TRACKED
                assert min(r.confidence[f][view][ln]) > 0
                offered.append((f, ln, seg))
            flagged += list(r.flagged.get(f, {}).values())
        asked += (b - a - 1) * len(trace.keyframes[a].segments[view])
    return offered, asked, flagged


# Shares of segments offered (the rest flagged) on the sample from exact keys, measured when
# the checks were set: walk front 59 %, side 12 %; kick-punch front 34 %, side 22 %. The side
# view loses most: limbs cross and the uniform capsules give LK little to hold along a limb.
MIN_OFFERED = {("walk", "front"): 0.5, ("walk", "side"): 0.08,
               ("kick_punch", "front"): 0.3, ("kick_punch", "side"): 0.15}


@pytest.mark.parametrize("motion", ["walk", "kick_punch"])
def test_checked_tracks_every_offered_endpoint_within_2px(motion):
    # Keys traced exactly every fifth frame over the whole clip, both views: every endpoint
    # the tracker offers is within 2 px of truth; what fails a check is flagged, not offered.
    exact = _exact_keys(motion)
    shipped = read_trace(DATA / f"{motion}.trace.json")
    trace = Trace(shipped.skeleton, shipped.views, {f: exact[f] for f in shipped.keyframes})
    getters = _getters(motion)
    for view in ("front", "side"):
        offered, asked, flagged = _bridge_all(trace, getters, view)
        err = np.array([np.linalg.norm(seg - exact[f].segments[view][ln], axis=1)
                        for f, ln, seg in offered])
        assert err.max() < 2.0, (view, err.max())
        assert len(offered) + len(flagged) == asked
        assert len(offered) / asked > MIN_OFFERED[motion, view]
        assert all(min(d["confidence"]) == 0 and d["why"] for d in flagged)


@pytest.mark.parametrize("motion", ["walk", "kick_punch"])
def test_checked_tracks_from_the_hand_jittered_trace(motion):
    # The shipped keys are themselves up to ~2.4 px off truth (hand jitter); a suggestion
    # blends its two keys' errors as an in-between would, so the tracker's own error is what
    # is left after taking that blend out: within 2 px for every offered endpoint.
    exact = _exact_keys(motion)
    trace = read_trace(DATA / f"{motion}.trace.json")
    ks = sorted(trace.keyframes)
    getters = _getters(motion)
    for view in ("front", "side"):
        offered, asked, _ = _bridge_all(trace, getters, view)
        own, total = [], []
        for f, ln, seg in offered:
            a = max(k for k in ks if k < f)
            b = min(k for k in ks if k > f)
            t = (f - a) / (b - a)
            blend = sum(w * (trace.keyframes[k].segments[view][ln] - exact[k].segments[view][ln])
                        for k, w in ((a, 1 - t), (b, t)))
            truth = exact[f].segments[view][ln]
            own.append(np.linalg.norm(seg - truth - blend, axis=1))
            total.append(np.linalg.norm(seg - truth, axis=1))
        assert np.max(own) < 2.0, (view, np.max(own))
        assert np.median(total) < 1.0 and np.max(total) < 3.5  # measured: 2.96 px
        assert len(offered) / asked > 0.5 * MIN_OFFERED[motion, view]


def test_track_node_offers_checked_tracks_and_flags_the_rest(tmp_path):
    g = Graph()
    g.out_dir = tmp_path
    t = g.add_node("rotoscope.stick_trace", params={"file": str(DATA / "walk.trace.json")})
    vf = g.add_node("rotoscope.video_source", params={"file": str(DATA / "walk_front.mp4")})
    vs = g.add_node("rotoscope.video_source", params={"file": str(DATA / "walk_side.mp4")})
    s = g.add_node("rotoscope.sync", params={"plot": False})
    n = g.add_node("rotoscope.inbetween", params={"mode": "track"})
    g.connect(f"{vf}.video", f"{s}.front")
    g.connect(f"{vs}.video", f"{s}.side")
    g.connect(f"{t}.trace", f"{n}.trace")
    g.connect(f"{s}.front", f"{n}.front")
    g.connect(f"{s}.side", f"{n}.side")
    out, rep = g.evaluate(f"{n}.trace"), g.evaluate(f"{n}.report")
    traced = g.evaluate(f"{t}.trace")
    assert all(out[f] == traced[f] for f in traced)  # traced keys untouched
    assert rep["checked"] and set(rep["added"]) <= set(range(1, 55))  # none past key 55
    checked = {f: d for f, d in rep["flagged"].items() if int(f) < 55}
    assert checked and all(min(d["confidence"]) == 0 for fr in checked.values()
                           for d in fr.values())
    for f in rep["added"]:
        for v, links in out[f].segments.items():
            assert all(out[f].provenance_of(v, ln) == TRACKED for ln in links)
            assert not set(links) & {k.split("/")[1] for k in rep["flagged"].get(str(f), {})
                                     if k.startswith(v + "/")}
    past = [d for f in range(56, 60) for d in rep["flagged"].get(str(f), {}).values()]
    assert past and all(d["why"] == "no later key to check the track against" for d in past)
    g.set_param(n, "unchecked", True)
    assert set(range(56, 60)) <= set(g.evaluate(f"{n}.report")["added"])


def test_refine_mode_confirms_inbetweens_with_checked_tracks(tmp_path):
    g = Graph()
    g.out_dir = tmp_path
    t = g.add_node("rotoscope.stick_trace", params={"file": str(DATA / "walk.trace.json")})
    vf = g.add_node("rotoscope.video_source", params={"file": str(DATA / "walk_front.mp4")})
    n = g.add_node("rotoscope.inbetween", params={"mode": "refine"})
    g.connect(f"{t}.trace", f"{n}.trace")
    g.connect(f"{vf}.video", f"{n}.front")  # front only: the side stays interpolated
    out, rep = g.evaluate(f"{n}.trace"), g.evaluate(f"{n}.report")
    assert rep["added"] == [f for f in range(1, 55) if f % 5]
    g.set_param(n, "mode", "track")
    tracked = g.evaluate(f"{n}.trace")
    n_tracked = 0
    for f in rep["added"]:
        left = set(rep["unchecked"].get(str(f), []))
        for v, links in out[f].segments.items():
            for ln, seg in links.items():
                if out[f].provenance_of(v, ln) == TRACKED:
                    n_tracked += 1
                    assert v == "front" and f"{v}/{ln}" not in left
                    np.testing.assert_array_equal(seg, tracked[f].segments[v][ln])
                else:
                    assert out[f].provenance_of(v, ln) == INTERPOLATED and f"{v}/{ln}" in left
    assert n_tracked > 0.4 * 17 * len(rep["added"])


def _parsed(k):
    """The same key made through the parse and checks of TraceKey(...)."""
    from nodes.anim.trace import TraceKey

    return TraceKey(k.frame, k.segments, k.twist, k.root, k.provenance, k.connected,
                    k.confidence, k.heading)


def _same_key(k, p):
    assert k.content_key() == p.content_key() and k.json_line() == p.json_line()
    assert k.to_dict() == p.to_dict()
    for v in k.segments:
        assert list(k.segments[v]) == list(p.segments[v])
        for ln, s in k.segments[v].items():
            assert s.dtype == np.float64 and s.shape == (2, 2) and not s.flags.writeable
            np.testing.assert_array_equal(s, p.segments[v][ln])
    for r in k.root.values():
        assert not r.flags.writeable and r.shape == (2,)
    views, links = tuple(p.segments), tuple(sorted({ln for d in p.segments.values() for ln in d}))
    np.testing.assert_array_equal(k.segment_array(views, links), p.segment_array(views, links))


def test_inbetween_keys_are_the_keys_the_parse_makes():
    """In-betweens are built from the splines' arrays without the parse's checks: each is
    the same key, byte for byte, as TraceKey(...) makes of the same fields."""
    trace = read_trace(DATA / "walk.trace.json")
    for method in ("spline", "linear"):
        keys = inbetween_keys(trace, list(range(trace.frames[0], trace.frames[-1] + 1)), method)
        assert keys
        for k in keys.values():
            _same_key(k, _parsed(k))


def test_inbetween_keys_where_some_links_are_traced_over_a_shorter_span():
    trace = read_trace(DATA / "walk.trace.json")
    frames = trace.frames
    cut = {}
    for f, k in trace.keyframes.items():  # LeftHand untraced in the first and last keys
        if f in (frames[0], frames[-1]):
            segs = {v: {ln: s for ln, s in d.items() if ln != "LeftHand"}
                    for v, d in k.segments.items()}
            k = _parsed(k).with_points(segs, dict(k.root))
        cut[f] = k
    keys = inbetween_keys(Trace(trace.skeleton, trace.views, cut),
                          list(range(frames[0], frames[-1] + 1)), "spline")
    first = keys[frames[0] + 1]
    assert all("LeftHand" not in d for d in first.segments.values())
    assert any("LeftHand" in d for d in keys[frames[2] + 1].segments.values())
    for k in keys.values():
        _same_key(k, _parsed(k))
