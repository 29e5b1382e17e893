"""Engine: per-key tables kept between evaluations and updated in place by an edit, the
changed keys handed to `finish` (`ctx.changed`) and reports kept per key (`KeyParts`),
one-sided windows. Every edited state must equal a fresh evaluation of the same graph."""

from __future__ import annotations

import random
from collections import Counter

import numpy as np
import pytest

from nodegraph import (
    LOCAL,
    Cancelled,
    CancelToken,
    Graph,
    Input,
    KeyParts,
    NodeType,
    Output,
    Param,
    window,
)
from nodegraph.hashing import value_hash

MADE: Counter[str] = Counter()  # keys whose report part was (re)made, per node
CHANGED: list[list[int] | None] = []  # ctx.changed as `finish` saw it


def _scale_keys(ctx, keys, inputs, params):
    kv = inputs["k"]
    return {k: {"out": kv[k] * params["factor"]} for k in keys}


def _report(ctx, keyed, inputs, params):
    """A report made of kept per-key parts: sum, max, tally of signs, notes of negatives."""
    out = keyed["out"]
    CHANGED.append(None if ctx.changed is None else list(ctx.changed))

    def make(keys):
        MADE[ctx.node_id] += len(keys)
        return [None if out[k] == 0 else
                ({"v": out[k]}, (out[k], 1.0), out[k] > 0, out[k] if out[k] < 0 else None)
                for k in keys]

    parts = KeyParts.kept(ctx, "parts", 2).update(out.keys_sorted, ctx.changed, make)
    if params["report_steps"]:
        ctx.report(0, 1, "report")  # a cancel asked here lands at the next report:
        ctx.report(1, 1, "report")  # inside finish, after the parts were updated
    return {"report": {"sum": parts.total(0), "n": parts.total(1), "max": parts.top(0),
                       "signs": dict(parts.tallies()), "negatives": parts.notes(),
                       "per_key": parts.entries()}}


def _carry_keys(ctx, keys, inputs, params):
    """Each key: the sum of itself and the keys before it in its window (none after)."""
    kv = inputs["k"]
    for k in keys:
        assert ctx.window(k)[-1] == k  # ahead=0: the window ends at the key
    return {k: {"out": sum(kv[w] for w in ctx.window(k))} for k in keys}


def _pair_keys(ctx, keys, inputs, params):
    a, b = inputs["a"], inputs["b"]
    return {k: {"out": (a.get(k) or 0.0) - (b.get(k) or 0.0)} for k in keys}


TYPES = [
    NodeType("test.scale_report", "test", "Scale, with a kept report.",
             inputs=(Input("k", "keys", keyed=True),),
             outputs=(Output("out", "keys"), Output("report", "json", keyed=False)),
             params=(Param("factor", "float", 2.0), Param("report_steps", "bool", False)),
             keying=LOCAL, compute_keys=_scale_keys, finish=_report),
    NodeType("test.carry", "test", "Sum over the 2 keys before and the key.",
             inputs=(Input("k", "keys", keyed=True),), outputs=(Output("out", "keys"),),
             keying=window(2, ahead=0), compute_keys=_carry_keys),
    NodeType("test.pair", "test", "a - b per key (either may lack keys).",
             inputs=(Input("a", "keys", keyed=True), Input("b", "keys", keyed=True)),
             outputs=(Output("out", "keys"), Output("report", "json", keyed=False)),
             params=(Param("factor", "float", 1.0), Param("report_steps", "bool", False)),
             keying=LOCAL, compute_keys=_pair_keys, finish=_report),
]


@pytest.fixture
def reg(engine_registry):
    MADE.clear()
    CHANGED.clear()
    for t in TYPES:
        engine_registry.add(t)
    return engine_registry


def build(reg, values: dict[int, float], other: dict[int, float] | None = None) -> Graph:
    g = Graph(reg)
    g.add_node("test.keys", "src", {"values": {str(k): v for k, v in values.items()}})
    g.add_node("test.keys", "src2", {"values": {str(k): v for k, v in (other or {}).items()}})
    g.add_node("test.scale_report", "a")
    g.add_node("test.carry", "c")
    g.add_node("test.pair", "p")
    for x, y in [("src.out", "a.k"), ("a.out", "c.k"), ("c.out", "p.a"), ("src2.out", "p.b")]:
        g.connect(x, y)
    return g


TARGETS = ("a.out", "a.report", "c.out", "p.out", "p.report")


def same_as_fresh(g: Graph, reg, values, other) -> None:
    fresh = build(reg, values, other)
    for node, port in (("a", "factor"), ("p", "factor")):
        fresh.set_param(node, port, g.node(node).params[port])
    got, want = g.evaluate(*TARGETS), fresh.evaluate(*TARGETS)
    for t in TARGETS:
        a, b = got[t], want[t]
        if isinstance(a, dict) and not hasattr(a, "meta"):
            assert a == b and list(a["per_key"]) == list(b["per_key"]), t
            assert list(a["negatives"]) == list(b["negatives"]), t
        else:
            assert dict(a) == dict(b), t
    for node, port in (("a", "out"), ("c", "out"), ("p", "out")):
        assert g.node_state(node).out_hashes[port] == value_hash(g.value(f"{node}.{port}"))


def test_random_edits_equal_fresh_evaluations(reg):
    rng = random.Random(7)
    values = {k: float(rng.randint(-3, 3)) for k in range(0, 120, 2)}
    other = {k: float(rng.randint(-2, 2)) for k in range(0, 120, 3)}
    g = build(reg, values, other)
    g.evaluate(*TARGETS)
    for _ in range(40):
        kind = rng.choice(["value", "value", "value", "add", "remove", "other", "factor"])
        if kind == "value":
            values[rng.choice(sorted(values))] = float(rng.randint(-3, 3))
        elif kind == "add":
            values[rng.randrange(0, 200)] = float(rng.randint(-3, 3))
        elif kind == "remove" and len(values) > 3:
            values.pop(rng.choice(sorted(values)))
        elif kind == "other":
            other[rng.randrange(0, 200)] = float(rng.randint(-2, 2))
        else:
            g.set_param("a", "factor", float(rng.choice([1, 2, 3])))
        g.set_param("src", "values", {str(k): v for k, v in values.items()})
        g.set_param("src2", "values", {str(k): v for k, v in other.items()})
        same_as_fresh(g, reg, values, other)


def test_one_key_edit_remakes_one_report_part(reg):
    values = {k: float(k % 5 - 2) for k in range(500)}
    g = build(reg, values)
    g.evaluate(*TARGETS)
    assert MADE["a"] == 500 and CHANGED[-2:] == [None, None]
    values[250] = 9.0
    g.set_param("src", "values", {str(k): v for k, v in values.items()})
    g.evaluate(*TARGETS)
    assert MADE["a"] == 501  # the edited key's part only
    assert CHANGED[-2:] == [[250], [250, 251, 252]]  # a's key; p's: c's window after it
    assert g.stats["c"]["keys"] == 503
    same_as_fresh(g, reg, values, None)


def test_one_sided_window_recomputes_the_keys_after_only(reg):
    values = {k: float(k) for k in range(30)}
    g = build(reg, values)
    g.evaluate("c.out")
    values[10] = 100.0
    g.set_param("src", "values", {str(k): v for k, v in values.items()})
    out = g.evaluate("c.out")
    assert g.changed_keys("c.out") == [10, 11, 12]
    assert out[10] == 2 * (8 + 9 + 100) and out[13] == 2 * (11 + 12 + 13)


def test_cancel_inside_finish_then_other_edit_reports_as_fresh(reg):
    values = {k: float(k % 3 - 1) for k in range(40)}
    g = build(reg, values)
    g.set_param("a", "report_steps", True)
    g.evaluate(*TARGETS)
    edited = dict(values)
    edited[20] = -7.0
    g.set_param("src", "values", {str(k): v for k, v in edited.items()})
    token = CancelToken()

    def progress(node, done, total, msg):
        if node == "a" and msg == "report":
            token.cancel()

    with pytest.raises(Cancelled):
        g.evaluate(*TARGETS, progress=progress, cancel=token)
    # another edit, away from key 20, starting from the values the tables were last
    # committed for: key 20 must not keep the part the cancelled finish made for -7
    values[5] = -2.0
    g.set_param("src", "values", {str(k): v for k, v in values.items()})
    rep = g.evaluate("a.report")
    assert rep["negatives"].get(20) != -14.0
    assert rep == build(reg, values).evaluate("a.report")


def test_key_parts_in_place_equals_rebuilt():
    rng = np.random.default_rng(1)
    keys = list(range(0, 300, 3))
    vals = {k: float(v) for k, v in zip(keys, rng.normal(size=len(keys)), strict=True)}

    def make(ks):
        return [({"v": vals[k]}, (vals[k], abs(vals[k])), vals[k] > 0,
                 vals[k] if vals[k] < -1 else None) for k in ks]

    kept = KeyParts(2).update(keys, None, make)
    for _ in range(30):
        ks = [int(k) for k in rng.choice(keys, 3, replace=False)]
        for k in ks:
            vals[k] = float(rng.normal() * 2)
        kept.update(keys, ks, make)
        fresh = KeyParts(2).update(keys, None, make)
        assert kept.entries() == fresh.entries() and list(kept.entries()) == keys
        assert kept.total(0) == fresh.total(0) and kept.top(1) == fresh.top(1)
        assert kept.tallies() == fresh.tallies() and kept.notes() == fresh.notes()
    # keys added and removed: kept parts reused, the new ones made
    calls = []
    keys2 = [k for k in keys if k != 9] + [1000]
    vals[1000] = 5.0
    kept.update(keys2, [1000], lambda ks: calls.append(list(ks)) or make(ks))
    assert calls == [[1000]]
    assert list(kept.entries()) == keys2 and kept.total(0) == \
        KeyParts(2).update(keys2, None, make).total(0)


def _narrow(params):
    return LOCAL if params["narrow"] else window(2, ahead=0)


def test_keying_for_params_narrows_the_window(reg):
    calls: list[list[int]] = []

    def keys_fn(ctx, keys, inputs, params):
        calls.append(list(keys))
        kv = inputs["k"]
        return {k: {"out": sum(kv[w] for w in ctx.window(k))} for k in keys}

    reg.add(NodeType("test.narrow", "test", "Window by param.",
                     inputs=(Input("k", "keys", keyed=True),), outputs=(Output("out", "keys"),),
                     params=(Param("narrow", "bool", True),), keying=window(2, ahead=0),
                     keying_for=_narrow, compute_keys=keys_fn))
    reg.add(NodeType("test.wide", "test", "Asks for more than declared.",
                     inputs=(Input("k", "keys", keyed=True),), outputs=(Output("out", "keys"),),
                     keying=LOCAL.__class__("window", 1), keying_for=lambda p: window(3),
                     compute_keys=keys_fn))
    values = {k: float(k) for k in range(20)}
    g = build(reg, values)
    g.add_node("test.narrow", "n")
    g.connect("src.out", "n.k")
    assert g.evaluate("n.out")[5] == 5.0  # LOCAL: the key alone
    values[5] = 50.0
    g.set_param("src", "values", {str(k): v for k, v in values.items()})
    g.evaluate("n.out")
    assert calls[-1] == [5]
    g.set_param("n", "narrow", False)
    out = g.evaluate("n.out")
    assert out[7] == 50.0 + 6 + 7 and len(calls[-1]) == 20
    values[9] = 0.0
    g.set_param("src", "values", {str(k): v for k, v in values.items()})
    g.evaluate("n.out")
    assert calls[-1] == [9, 10, 11]
    g.add_node("test.wide", "w")
    g.connect("src.out", "w.k")
    g.evaluate(raise_errors=False)
    assert "keying_for gave window(3)" in g.errors["w"].message
