"""Stick-trace editing API: each edit changes only its keyframe; the node's keyed output."""

from pathlib import Path

import numpy as np
import pytest

from nodegraph import Graph
from nodes.anim.trace import TRACED, read_trace, trace_to_dict, write_trace
from nodes.rotoscope import stick_trace as st

DATA = Path(__file__).resolve().parents[1] / "graphs" / "data"


@pytest.fixture()
def trace():
    return read_trace(DATA / "walk.trace.json")


def _changed(a, b):
    return sorted(f for f in set(a.keyframes) | set(b.keyframes)
                  if a.keyframes.get(f) != b.keyframes.get(f))


def test_each_edit_touches_one_keyframe(trace):
    seg = [[10.0, 20.0], [30.0, 40.0]]
    edits = [
        lambda t: st.set_segment(t, 10, "front", "LeftArm", seg),
        lambda t: st.move_segment(t, 10, "side", "LeftArm", (1.0, -2.0), end="tip"),
        lambda t: st.delete_segment(t, 10, "front", "Head"),
        lambda t: st.set_twist(t, 10, "Chest", 12.5),
        lambda t: st.set_root(t, 10, "front", (300.0, 200.0)),
        lambda t: st.replace_keyframe(t, st.TraceKey(10, {})),
        lambda t: st.delete_keyframe(t, 10),
        lambda t: st.add_keyframe(t, 12),
    ]
    for edit in edits:
        new = edit(trace)
        assert _changed(trace, new) == [12 if new.keyframes.get(12) else 10]
    assert trace == read_trace(DATA / "walk.trace.json")  # the original is untouched


def test_edit_values(trace):
    t = st.move_segment(trace, 5, "side", "LeftArm", (1.0, -2.0), end="tip")
    old, new = trace.keyframes[5].segments["side"]["LeftArm"], t.keyframes[5].segments["side"][
        "LeftArm"]
    np.testing.assert_allclose(new, old + [[0, 0], [1, -2]])
    t = st.set_twist(t, 5, "Chest", None)
    assert "Chest" not in t.keyframes[5].twist
    with pytest.raises(KeyError, match="exists"):
        st.add_keyframe(trace, 5)
    with pytest.raises(KeyError, match="no view"):
        st.set_segment(trace, 5, "top", "Hips", [[0, 0], [1, 1]])
    with pytest.raises(KeyError, match="no keyframe 7"):
        st.set_twist(trace, 7, "Chest", 1.0)
    assert t.keyframes[5].provenance_of("side", "LeftArm") == TRACED


def test_node_inline_and_file_and_errors(tmp_path, trace):
    g = Graph()
    n = g.add_node("rotoscope.stick_trace", params={"trace": trace_to_dict(trace)})
    assert list(g.evaluate(f"{n}.trace")) == trace.frames
    p = tmp_path / "w.trace.json"
    write_trace(trace, p)
    g.set_param(n, "file", str(p))
    first = g.evaluate(f"{n}.trace")
    write_trace(st.set_twist(trace, 15, "Chest", 33.0), p)  # the sidecar edited on disk
    second = g.evaluate(f"{n}.trace")
    assert [k for k in first if first[k] != second[k]] == [15]
    p.write_text('{"format": "rotograph.trace", "version": 9}')
    with pytest.raises(Exception, match="newer"):
        g.evaluate(f"{n}.trace")
