"""The real-capture template on two of the demo's four phones: a synced view's footage
does not reach the clip's first or last frames, and detection leaves keys only one view
offers. Triangulation refuses a keyframe in one view, which failed the whole shot
(cam03 + cam04: "keyframe 0 has segments in cam03"; cam01 + cam03: keyframe 96)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nodes.anim.trace import TraceKey
from nodes.rotoscope.detect_pose import drop_lone_keys, two_view_span

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "graphs" / "data" / "real"
DEFAULTS = {"frames": "stride", "stride": 2, "first": 0, "last": -1}


class _Ctx:
    def __init__(self) -> None:
        self.warnings: list[str] = []

    def warn(self, msg: str) -> None:
        self.warnings.append(msg)


def test_the_wanted_frames_are_those_two_views_film_once_shifted():
    want = list(range(0, 100, 2))
    sizes = {"a": 100, "b": 100}
    # b's sync frame 0 is its own frame -4 (it started 4 frames late): frames 0..3 and,
    # b being +5 at the end in the other case, 95..99 are a's alone
    assert two_view_span(DEFAULTS, [], want, {"a": 0, "b": -4}, sizes, 100) == \
        list(range(4, 100, 2))
    assert two_view_span(DEFAULTS, [], want, {"a": 0, "b": 5}, sizes, 100) == \
        list(range(0, 95, 2))
    # the stride grid is kept from `first`, and three views need only two to film
    assert two_view_span(DEFAULTS, [], want, {"a": 0, "b": -3, "c": 0}, {**sizes, "c": 100},
                         100) == want
    # explicit first / last are the user's: kept as given; one view: nothing to cut
    given = {**DEFAULTS, "first": 1, "last": 98}
    assert two_view_span(given, [], want, {"a": 0, "b": -4}, sizes, 100) == want
    assert two_view_span(DEFAULTS, [], want, {"a": -4}, {"a": 100}, 100) == want


def _key(frame: int, views: list[str]) -> TraceKey:
    seg = {"LeftArm": np.array([[10.0, 10.0], [20.0, 30.0]])}
    return TraceKey(frame, {v: dict(seg) for v in views})


def test_suggested_keys_one_view_alone_offers_are_left_out_and_said():
    keys = {0: _key(0, ["a"]), 2: _key(2, ["a", "b"]), 4: _key(4, ["b"]), 6: _key(6, ["a"])}
    ctx = _Ctx()
    kept, lone = drop_lone_keys(ctx, keys, existing={6: _key(6, ["b"])})
    # frame 6: the linked trace has b there, so the merged key has two views
    assert sorted(kept) == [2, 6]
    assert lone == {"a": [0], "b": [4]}
    (w,) = ctx.warnings
    assert "2 of 4 suggested keyframes left out" in w
    assert "a alone at sync frames 0" in w and "b alone at sync frames 4" in w
    assert "report.per_frame" in w
    ctx = _Ctx()
    assert drop_lone_keys(ctx, {2: keys[2]}, {}) == ({2: keys[2]}, {}) and not ctx.warnings


@pytest.mark.parametrize("pair", [("cam03", "cam04"), ("cam01", "cam03")])
def test_two_of_the_four_phones_triangulate(tmp_path, detection_cache, pair):
    from nodegraph import Graph

    folder = tmp_path / "take"
    folder.mkdir()
    for n in pair:
        (folder / f"{n}.mp4").symlink_to(DEMO / f"{n}.mp4")
    g = Graph.load(ROOT / "graphs" / "real_capture.graph.json")
    g.set_param("detect", "cache_dir", str(detection_cache))
    g.set_param("detect", "videos", str(folder / "*.mp4"))
    g.allow_outside = True  # the session's detection cache, outside any output folder
    g.out_dir = tmp_path / "out"
    g.evaluate("triangulate.segments")
    assert not g.errors, g.errors
    trace = g.value("detect.trace")
    sizes = 100
    offsets = g.outputs("detect")["report"]["sync"]["offsets"]
    for f, key in trace.items():
        assert set(key.segments) == set(pair), f
        for n in pair:  # every key lies inside each view's footage
            assert 0 <= f + offsets[n] < sizes
    assert len(trace) >= 40
