"""inbetween._traced_segments: one pass over the keys gives each link's traced keys."""

import dataclasses

from nodes.anim.trace import INTERPOLATED, TRACED
from nodes.rotoscope import inbetween
from nodes.rotoscope.sample_footage import repeated_walk_trace


def _per_link(ctrl):
    """The pass per (view, link) it replaces."""
    pairs = {(v, ln) for k in ctrl.values() for v, ls in k.segments.items() for ln in ls}
    return {(view, link): [(f, k.segments[view][link]) for f, k in ctrl.items()
                           if link in k.segments.get(view, {})
                           and k.provenance_of(view, link) == TRACED]
            for view, link in pairs}


def test_traced_segments_equal_the_pass_per_link():
    trace = repeated_walk_trace(2.0, {"front": "front.mp4", "side": "side.mp4"})
    keys = dict(trace.keyframes)
    frames = sorted(keys)
    view = next(iter(keys[frames[0]].segments))
    links = list(keys[frames[0]].segments[view])
    # some links of some keys suggested, not traced: they are no control point of theirs
    for f in frames[1::3]:
        keys[f] = dataclasses.replace(keys[f], provenance={view: {links[0]: INTERPOLATED,
                                                                   links[2]: TRACED}})
    got = inbetween._traced_segments(keys)
    want = _per_link(keys)
    assert got.keys() == want.keys()
    for pair, have in want.items():
        assert [f for f, _ in got[pair]] == [f for f, _ in have]
        assert all(a is b for (_, a), (_, b) in zip(got[pair], have, strict=True))
    assert len(got[(view, links[0])]) < len(frames)
