"""A constrained solve of fewer keyframes than the second-hypothesis pass's reach (a
3-key window at a clip's end, a chunk's first window, a clip of 3-4 keys): the pass's
"near a change" mask was np.convolve(mode="same"), which is longer than such a clip, and
the solve failed with "operands could not be broadcast together" whenever a hypothesis
won there. In a split batch shot that failed every chunk task whose keys began at such a
window, and the shot's task recomputed the chunk's keys itself (no speed-up)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nodegraph import Graph
from nodes.anim.trace import write_trace
from nodes.rotoscope.constrained_fit import constrained_solve
from nodes.rotoscope.constrained_solve import params_from
from nodes.rotoscope.outlier_refit import NEAR_KEYS, near_keys
from nodes.rotoscope.sample_footage import repeated_walk_trace

ROOT = Path(__file__).resolve().parents[1]
GRAPHS = ROOT / "graphs"


@pytest.mark.parametrize("k", [1, 2, 3, 4, 5, 6, 11])
def test_near_keys_is_one_flag_per_keyframe(k: int) -> None:
    rng = np.random.default_rng(k)
    for _ in range(20):
        moved = rng.random(k) < 0.3
        near = near_keys(moved, NEAR_KEYS)
        assert near.shape == (k,)
        want = [bool(moved[max(0, i - NEAR_KEYS):i + NEAR_KEYS + 1].any()) for i in range(k)]
        assert near.tolist() == want
        if k >= 2 * NEAR_KEYS + 1:  # where mode="same" was right, the same mask
            same = np.convolve(moved, np.ones(2 * NEAR_KEYS + 1), mode="same") > 0
            assert np.array_equal(near, same)


def test_a_three_key_window_where_a_hypothesis_wins_solves(tmp_path: Path) -> None:
    """The two-view template's sample walk repeated for 20 s (bench/batch.py's long clip):
    the window of its keyframes 220-222 takes a second hypothesis; it failed before."""
    sources = {"front": str(GRAPHS / "data" / "walk_front.mp4"),
               "side": str(GRAPHS / "data" / "walk_side.mp4")}
    trace_file = tmp_path / "long.trace.json"
    write_trace(repeated_walk_trace(20.0, sources), trace_file)
    g = Graph.load(GRAPHS / "two_view_capture.graph.json")
    g.set_param("trace", "file", str(trace_file))
    g.evaluate("solve.poses")
    trace, poses = g.outputs("inbetween")["trace"], g.outputs("solve")["poses"]
    sk, rig = g.outputs("figure")["skeleton"], g.outputs("cameras")["rig"]
    defaults = {p.name: p.default for p in g.registry.get("rotoscope.constrained_solve").params}
    p = params_from({**defaults, "scope": "window", "temporal": 1.0})
    frames = sorted(f for f in trace if trace[f] is not None and poses.get(f) is not None)
    window = frames[220:223]
    res = constrained_solve(sk, rig, [trace[k] for k in window], [poses[k] for k in window], p)
    assert [q.frame for q in res.poses] == window
    assert all(np.isfinite(q.quats).all() for q in res.poses)
