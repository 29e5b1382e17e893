"""Graph documents that cannot round-trip are refused at load with the place named, and
every document `check` accepts saves and loads back equal (hypothesis)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from nodegraph import Graph, GraphFormatError
from nodegraph.cli import main
from nodegraph.document import document_text, graph_to_document, parse_document
from nodegraph.registry import default_registry

HEAD = '{"format": "rotograph.graph", "version": 1, '

BAD = [  # (document text, words the error must hold)
    (HEAD + '"nodes": {}, "links": [], "meta": {"fps": 1e999}}', ["meta.fps", "1e999",
                                                                   "line 1"]),
    (HEAD + '"nodes": {"a": {"type": "output.export_bvh", "params": {"bogus": -1e999}}}}',
     ["nodes.a.params.bogus", "finite"]),
    (HEAD + '"nodes": {"a": {"type": "vendor.none", "params": {"x": [1, 2e400]}}}}',
     ["nodes.a.params.x[1]", "finite"]),
    (HEAD + '"nodes": {"a": {"type": "vendor.none", "params": {"x": NaN}}}}',
     ["nodes.a.params.x", "'NaN'", "finite"]),  # the place named (was the document only)
    (HEAD + '"nodes": {"a": {"type": "vendor.none", "params": {"o": {"cam01": -Infinity}}}}}',
     ["nodes.a.params.o.cam01", "'-Infinity'", "finite"]),
    (HEAD + '"nodes": {"a": {"type": "vendor.none"}, \n"a": {"type": "vendor.two"}}}',
     ["node id 'a'", "more than once", "line 2"]),
    (HEAD + '"nodes": {}, "meta": {"k": 1, "k": 2}}', ["meta", "key 'k'"]),
    (HEAD + '"nodes": {}, "meta": {"n": ' + "7" * 5000 + "}}", ["meta.n", "5000 digits"]),
    (HEAD + '"nodes": {}, "meta": {"s": "\\ud800"}}', ["meta.s", "surrogate"]),
]


@pytest.mark.parametrize("text,words", BAD)
def test_documents_that_cannot_round_trip_are_refused_at_load(tmp_path, capsys, text, words):
    with pytest.raises(GraphFormatError) as exc:
        parse_document(text, "g.graph.json")
    for w in words:
        assert w in str(exc.value), str(exc.value)
    p = tmp_path / "g.graph.json"
    p.write_text(text)
    assert main(["check", str(p)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and words[0] in err


def test_a_save_never_writes_infinity_and_keeps_the_old_file(tmp_path):
    p = tmp_path / "g.graph.json"
    g = Graph()
    g.add_node("output.export_bvh", id="bvh")
    g.save(p)
    before = p.read_text()
    g.meta["scale"] = math.inf
    with pytest.raises(GraphFormatError, match="meta.scale"):
        g.save(p)
    assert p.read_text() == before


def test_huge_positions_round_trip(tmp_path):
    g = Graph()
    g.add_node("output.export_bvh", id="bvh", pos=(1e300, -2.0**60))
    g2 = Graph.from_document(parse_document(document_text(g)))
    assert g2.nodes["bvh"].pos == (1e300, -2.0**60)


# --- hypothesis: any document `check` accepts round-trips ------------------------------

REG = default_registry()
TYPES = ["output.export_bvh", "editing.exaggerate", "editing.timing_curve",
         "rotoscope.skeleton", "output.preview", "editing.footprints"]

json_scalars = (st.none() | st.booleans() | st.integers(-(2**70), 2**70)
                | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=8))
json_values = st.recursive(json_scalars, lambda c: st.lists(c, max_size=3)
                           | st.dictionaries(st.text(max_size=6), c, max_size=3), max_leaves=8)
ids = st.from_regex(r"[A-Za-z_][A-Za-z0-9_\-]{0,8}", fullmatch=True)


def _param_value(p) -> st.SearchStrategy:
    lo = p.min if p.min is not None else -1e6
    hi = p.max if p.max is not None else 1e6
    return {"float": st.floats(lo, hi), "int": st.integers(int(math.ceil(lo)), int(hi)),
            "bool": st.booleans(), "str": st.text(max_size=8),
            "path": st.text(max_size=8),
            "choice": st.sampled_from(p.choices or ("",)),
            "vec2": st.lists(st.floats(-1e6, 1e6), min_size=2, max_size=2),
            "vec3": st.lists(st.floats(-1e6, 1e6), min_size=3, max_size=3),
            "json": json_values}.get(p.type, json_values)


@st.composite
def node_specs(draw) -> dict:
    known = draw(st.booleans())
    if known:
        nt = REG.get(draw(st.sampled_from(TYPES)))
        chosen = draw(st.lists(st.sampled_from([p for p in nt.params if p.type != "curve"]),
                               max_size=4, unique_by=lambda p: p.name))
        params = {p.name: draw(_param_value(p)) for p in chosen}
        params.update(draw(st.dictionaries(st.text(max_size=6), json_values, max_size=2)))
        spec = {"type": nt.name, "params": params}
    else:
        spec = {"type": "vendor." + draw(ids),
                "params": draw(st.dictionaries(st.text(max_size=6), json_values, max_size=3))}
    spec["pos"] = draw(st.lists(st.floats(allow_nan=False, allow_infinity=False) | st.integers(
        -(2**60), 2**60), min_size=2, max_size=2))
    if draw(st.booleans()):
        spec["bypass"] = draw(st.booleans())
    if draw(st.booleans()):
        spec["extra_field"] = draw(json_values)
    return spec


documents = st.fixed_dictionaries({
    "format": st.just("rotograph.graph"), "version": st.just(1),
    "nodes": st.dictionaries(ids, node_specs(), max_size=4),
    "links": st.just([]),
    "meta": st.dictionaries(st.text(max_size=6), json_values, max_size=3),
})


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(documents)
def test_any_document_check_accepts_saves_and_loads_back_equal(doc):
    text = json.dumps(doc)  # what a file holds (Infinity/NaN where the floats are not finite)
    try:
        g = Graph.from_document(parse_document(text), registry=REG)
    except GraphFormatError:
        assume(False)
    saved = document_text(g)
    g2 = Graph.from_document(parse_document(saved), registry=REG)
    assert graph_to_document(g2) == graph_to_document(g)
    assert document_text(g2) == saved


# --- traces and rigs: what write_trace / write_rig save reads back equal ------------------

coord = st.floats(-1e4, 1e4, allow_nan=False)
segment = st.tuples(st.tuples(coord, coord), st.tuples(coord, coord)).map(
    lambda s: [list(s[0]), list(s[1])])
links = st.sampled_from(["Hips", "Spine", "Chest", "Neck", "Head", "LeftArm", "RightUpLeg"])


@st.composite
def trace_docs(draw) -> dict:
    views = draw(st.lists(st.sampled_from(["front", "side", "cam3"]), min_size=1, max_size=3,
                          unique=True))
    frames = draw(st.lists(st.integers(0, 10**6), min_size=1, max_size=4, unique=True))
    keys = []
    for f in frames:
        segs = {v: draw(st.dictionaries(links, segment, max_size=4)) for v in views}
        keys.append({"frame": f, "segments": segs,
                     "twist": draw(st.dictionaries(links, st.floats(-720, 720), max_size=2)),
                     "root": {v: list(draw(st.tuples(coord, coord))) for v in views[:1]}})
    return {"format": "rotograph.trace", "version": 1, "skeleton": "humanoid17",
            "views": {v: {"source": f"{v}.mp4", "size": [draw(st.integers(1, 8192)),
                                                       draw(st.integers(1, 8192))]}
                      for v in views},
            "keyframes": keys}


@settings(max_examples=60, deadline=None)
@given(trace_docs())
def test_a_trace_that_loads_saves_and_loads_back_equal(tmp_path_factory, doc):
    from nodes.anim.trace import TraceFormatError, read_trace, trace_from_dict, write_trace

    try:
        trace = trace_from_dict(json.loads(json.dumps(doc)))
    except TraceFormatError:
        assume(False)
    p = tmp_path_factory.mktemp("t") / "t.trace.json"
    write_trace(trace, p)
    again = read_trace(p)
    assert again == trace and again.views == trace.views


@settings(max_examples=40, deadline=None)
@given(st.floats(0.5, 50), st.floats(5, 150), st.integers(16, 8192), st.integers(16, 8192),
       st.lists(st.floats(-0.5, 0.5), min_size=5, max_size=5))
def test_a_rig_that_passes_the_checks_saves_and_loads_back_equal(tmp_path_factory, dist, fov,
                                                                 w, h, k):
    from nodes.anim.camera import Camera
    from nodes.anim.rig import CameraRig, read_rig, two_view_rig, write_rig
    from nodes.rotoscope.rig_checks import MAX_PINHOLE_FOV_DEG, rig_problems

    # a lens that sees past a pinhole's widest along the picture's longer side (a 150°
    # width across a picture nine times as tall) is refused as a K in millimetres
    tall = math.degrees(2 * math.atan(h / w * math.tan(math.radians(fov) / 2)))
    assume(tall <= MAX_PINHOLE_FOV_DEG)
    base = two_view_rig("perspective", dist, fov, (w, h))
    cams = tuple(Camera(c.name, c.K, c.R, c.t, c.size, np.asarray(k)) for c in base.cameras)
    rig = CameraRig("calibrated", cams, base.focal_point)
    assert rig_problems(rig) == []
    p = tmp_path_factory.mktemp("r") / "r.rig.json"
    write_rig(rig, p)
    again = read_rig(p)
    for a, b in zip(rig.cameras, again.cameras, strict=True):
        assert a.to_dict() == b.to_dict()
