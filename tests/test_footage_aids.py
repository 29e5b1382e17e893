"""In-betweens and LK tracking against the sample's known poses; provenance kept on save/load."""

import json
from pathlib import Path

import numpy as np
import pytest

from nodegraph import Graph
from nodes.anim.camera import Camera
from nodes.anim.skeleton import humanoid17
from nodes.anim.trace import INTERPOLATED, TRACED, TRACKED, read_trace, write_trace
from nodes.rotoscope.sample_footage import clip_for, traced_key
from nodes.rotoscope.tracing_aids import add_suggestions, inbetween_keys, track_key
from nodes.rotoscope.video_source import open_source

DATA = Path(__file__).resolve().parents[1] / "graphs" / "data"
TRUTH = json.loads((DATA / "sample_truth.json").read_text())
SK = humanoid17()
CAMS = [Camera.from_dict(d) for d in TRUTH["rig"]["cameras"]]


@pytest.fixture(scope="module")
def exact():
    clip = clip_for("walk", 0, 60, SK)
    rng = np.random.default_rng(0)
    return {f: traced_key(SK, f, clip.root[f], clip.quats[f], CAMS, rng, jitter=0.0)
            for f in range(60)}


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
    assert all(0 < c[0] <= 1 and 0 < c[1] <= 1 for c in conf)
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
