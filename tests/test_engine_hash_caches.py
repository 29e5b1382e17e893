"""What the hashes keep between calls (a Keyed's meta hash, a type's content-key route,
a pose's provenance text, a trace key's name order) must never make two different values
hash alike, and equal values must still hash alike however they were built."""

from __future__ import annotations

import json

import numpy as np
import pytest

from nodegraph import Keyed
from nodegraph.hashing import keyed_hash, value_hash
from nodes.anim.motion import Pose
from nodes.anim.segments import Segments3D
from nodes.anim.skeleton import Skeleton, humanoid17
from nodes.anim.trace import TraceKey


def _skeleton() -> Skeleton:
    return humanoid17()


def test_keyed_meta_hash_is_the_meta_value_hash_and_read_only():
    meta = {"skeleton": "x", "views": {"front": [640, 360]}}
    kv = Keyed({1: 1.0, 2: 2.0}, meta)
    assert kv.meta_hash() == value_hash(meta) == kv.meta_hash()
    with pytest.raises(AttributeError):
        kv.meta = {"other": 1}  # type: ignore[misc]
    parts = b"".join(b"%d=" % k + kv.key_hash(k) for k in kv)
    assert value_hash(kv) == keyed_hash(kv.meta_hash(), parts)
    # another meta, the same items: another hash; an equal meta: the same
    assert value_hash(Keyed({1: 1.0, 2: 2.0}, {"skeleton": "y"})) != value_hash(kv)
    assert value_hash(Keyed({1: 1.0, 2: 2.0}, json.loads(json.dumps(meta)))) == value_hash(kv)


def test_keyed_with_an_unhashable_meta_is_refused_as_before():
    class Opaque:
        pass

    with pytest.raises(TypeError):
        value_hash(Keyed({1: 1.0}, Opaque()))


def test_content_key_objects_hash_by_content_on_the_fast_route():
    sk = _skeleton()
    q = np.tile([0.0, 0.0, 0.0, 1.0], (len(sk), 1))
    prov = {n: "solved" for n in sk.names}
    a = Pose(sk, 3, np.zeros(3), q, prov)
    first = value_hash(a)  # the first of its type takes the long route, then the short
    assert value_hash(a) == first
    assert value_hash(Pose(sk, 3, np.zeros(3), q.copy(), dict(reversed(prov.items())))) == first
    moved = q.copy()
    moved[2] = [0.0, 0.0, np.sin(0.01), np.cos(0.01)]
    assert value_hash(Pose(sk, 3, np.zeros(3), moved, prov)) != first
    other = dict(prov, **{sk.names[1]: "hand-set"})
    assert value_hash(Pose(sk, 3, np.zeros(3), q, other)) != first
    assert value_hash(Pose(sk, 4, np.zeros(3), q, prov)) != first


def _segments(links: list[str], seed: int) -> dict[str, list[list[float]]]:
    rng = np.random.default_rng(seed)
    return {n: rng.uniform(0, 600, (2, 2)).tolist() for n in links}


def test_trace_key_digest_is_its_content_whatever_the_link_order():
    links = list(_skeleton().links)
    segs = {"front": _segments(links, 0), "side": _segments(links, 1)}
    a = TraceKey(frame=5, segments=segs)
    shuffled = {v: dict(reversed(list(s.items()))) for v, s in segs.items()}
    b = TraceKey(frame=5, segments=shuffled)
    # the same key from arrays (no parsed stack) and from a copy via with_points
    arrays = {v: {n: np.array(x) for n, x in s.items()} for v, s in segs.items()}
    c = a.with_points({v: {n: np.array(x) for n, x in s.items()} for v, s in arrays.items()},
                      dict(a.root))
    assert a.content_key() == b.content_key() == c.content_key()
    segs["side"][links[3]][1][0] += 1e-9
    assert TraceKey(frame=5, segments=segs).content_key() != a.content_key()


def test_segments3d_hash_whatever_the_link_order():
    rng = np.random.default_rng(2)
    names = ["b", "a", "c"]
    segs = {n: rng.normal(size=(2, 3)) for n in names}
    kw = dict(frame=1, units="m", reproj_px={}, reproj_mm=None, missing={"front": []})
    a = Segments3D(segments=segs, **kw)
    b = Segments3D(segments={n: segs[n] for n in sorted(names)}, **kw)
    assert value_hash(a) == value_hash(b)
    segs2 = dict(segs, a=segs["a"] + 1e-12)
    assert value_hash(Segments3D(segments=segs2, **kw)) != value_hash(a)


def test_plain_dicts_hash_as_json_sees_them():
    doc = {"b": [[1.0, 2.0], [3.0, 4.0]], "a": {"y": 1, "x": (1.5, 2)}, "c": {}}
    same = json.loads(json.dumps(doc))  # tuples as lists, the same keys
    reordered = {"c": {}, "a": {"x": [1.5, 2], "y": 1}, "b": [[1.0, 2.0], [3.0, 4.0]]}
    assert value_hash(doc) == value_hash(same) == value_hash(reordered)
    assert value_hash({1: "x"}) == value_hash({"1": "x"})
    for other in ({"b": [[1.0, 2.0], [3.0, 4.5]], "a": {"y": 1, "x": [1.5, 2]}, "c": {}},
                  {"b": [[1.0, 2.0], [3.0, 4.0]], "a": {"y": 1, "x": [1.5, 2]}},
                  {"b": [[1.0, 2.0], [3.0, 4.0]], "a": {"y": 1.0, "x": [1.5, 2]}, "c": {}},
                  [["a", {"x": [1.5, 2], "y": 1}], ["b", [[1.0, 2.0], [3.0, 4.0]]],
                   ["c", {}]]):
        assert value_hash(other) != value_hash(doc)


def test_reused_key_hashes_only_for_the_very_same_objects():
    a, b, c = (np.array([float(i)]) for i in range(3))
    old = Keyed({1: a, 2: b, 3: c})
    table = dict(old.hash_table())
    changed = np.array([9.0])
    new = Keyed({1: a, 2: changed, 3: c, 4: b})
    assert new.reuse_hashes(old) == 2  # keys 1 and 3: the same objects
    assert new.hash_table() == {1: table[1], 2: value_hash(changed), 3: table[3],
                                4: value_hash(b)}


def test_a_whole_document_node_re_hashes_only_the_keys_it_re_made():
    """A trace edit through the engine: the kept keys' hashes carried over, the edited
    key's value (and so its hash and everything downstream of it) new."""
    import nodes
    from nodegraph import Graph, Registry
    from nodes.anim.trace import Trace, ViewInfo, trace_to_dict

    links = list(_skeleton().links)
    keys = {f: TraceKey(frame=f, segments={"front": _segments(links, f),
                                           "side": _segments(links, 100 + f)})
            for f in range(4)}
    views = {v: ViewInfo(v, f"{v}.mp4", (1280, 720)) for v in ("front", "side")}
    doc = trace_to_dict(Trace("humanoid17", views, keys))
    reg = Registry()
    nodes.register(reg)
    g = Graph(reg)
    tr = g.add_node("rotoscope.stick_trace", params={"trace": doc})
    first = g.evaluate(f"{tr}.trace")
    before = dict(first.hash_table())
    edited = json.loads(json.dumps(doc))
    edited["keyframes"][2]["segments"]["front"][links[0]][0][0] += 1.0
    g.set_param(tr, "trace", edited)
    second = g.evaluate(f"{tr}.trace")
    after = second.hash_table()
    assert second[0] is first[0] and second[2] is not first[2]  # kept keys handed on
    assert [k for k in after if after[k] != before[k]] == [2]
    for k in after:
        assert after[k] == value_hash(second[k])
