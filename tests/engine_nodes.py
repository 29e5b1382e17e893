"""Tiny node types for exercising the engine with no animation code."""

from __future__ import annotations

import threading
from collections import Counter

import numpy as np

from nodegraph import LOCAL, Input, Keyed, NodeError, NodeType, Output, Param, Registry, window

CALLS: Counter[str] = Counter()
KEY_CALLS: Counter[tuple[str, int]] = Counter()
BATCH_CALLS: Counter[str] = Counter()  # compute_keys calls per node
BATCH_SIZES: list[tuple[str, int]] = []


def _const(ctx, inputs, params):
    CALLS[ctx.node_id] += 1
    return {"out": params["value"]}


def _add(ctx, inputs, params):
    CALLS[ctx.node_id] += 1
    return {"out": (inputs["a"] or 0.0) + (inputs["b"] or 0.0) + params["offset"]}


def _clamp(ctx, inputs, params):
    CALLS[ctx.node_id] += 1
    return {"out": min(inputs["x"], params["limit"])}


def _fail(ctx, inputs, params):
    CALLS[ctx.node_id] += 1
    if params["fail"]:
        raise NodeError("asked to fail")
    return {"out": inputs["x"]}


def _keys(ctx, inputs, params):
    CALLS[ctx.node_id] += 1
    vals = params["values"]
    return {"out": Keyed({int(k): float(v) for k, v in vals.items()}, meta="m")}


def _double_key(ctx, key, inputs, params):
    KEY_CALLS[(ctx.node_id, key)] += 1
    if params["work"]:
        a = np.random.default_rng(key).random((120, 120))
        for _ in range(params["work"]):
            a = a @ a / 120.0
    assert ctx.meta["k"] == "m"  # keyed inputs' meta is visible key by key
    return {"out": inputs["k"] * params["factor"]}


def _smooth_key(ctx, key, inputs, params):
    KEY_CALLS[(ctx.node_id, key)] += 1
    win = inputs["k"]
    return {"out": sum(win.values()) / len(win)}


def _double_keys(ctx, keys, inputs, params):
    """Batched twin of _double_key: every dirty key in one call, keyed inputs whole."""
    BATCH_CALLS[ctx.node_id] += 1
    BATCH_SIZES.append((ctx.node_id, len(keys)))
    assert ctx.meta["k"] == "m"
    kv = inputs["k"]
    out = {}
    for i, key in enumerate(keys):
        ctx.report(i, len(keys), "batch")  # a batched node may report (and be cancelled)
        KEY_CALLS[(ctx.node_id, key)] += 1
        out[key] = {"out": kv[key] * params["factor"]}
    return out


def _smooth_keys(ctx, keys, inputs, params):
    BATCH_CALLS[ctx.node_id] += 1
    BATCH_SIZES.append((ctx.node_id, len(keys)))
    kv = inputs["k"]
    out = {}
    for key in keys:
        KEY_CALLS[(ctx.node_id, key)] += 1
        win = [kv[w] for w in ctx.window(key) if w in kv]
        out[key] = {"out": sum(win) / len(win)}
    return out


def _sum_keys(ctx, keyed_outputs, inputs, params):
    return {"total": float(sum(keyed_outputs["out"].values()))}


STOP = threading.Event()


def _pick(ctx, inputs, params):
    CALLS[ctx.node_id] += 1
    if not params["use_b"]:
        assert inputs["b"] is None  # an input it does not read reaches it as None
    return {"out": inputs["a"] + (inputs["b"] or 0.0)}


def _slow(ctx, inputs, params):
    CALLS[ctx.node_id] += 1
    for i in range(params["steps"]):
        ctx.report(i, params["steps"], "spinning")
        STOP.wait(0.01)
    return {"out": inputs["x"]}


TYPES = [
    NodeType("test.const", "test", "A constant.", outputs=(Output("out", "float"),),
             params=(Param("value", "float", 1.0, min=-1e9, max=1e9),), compute=_const),
    NodeType("test.add", "test", "a + b + offset.",
             inputs=(Input("a", "float", optional=True), Input("b", "float", optional=True)),
             outputs=(Output("out", "float"),), params=(Param("offset", "float", 0.0),),
             compute=_add, bypass={"out": "a"}),
    NodeType("test.clamp", "test", "min(x, limit).", inputs=(Input("x", "float"),),
             outputs=(Output("out", "float"),), params=(Param("limit", "float", 10.0),),
             compute=_clamp, bypass={"out": "x"}),
    NodeType("test.fail", "test", "Fails on request.", inputs=(Input("x", "float"),),
             outputs=(Output("out", "float"),), params=(Param("fail", "bool", True),),
             compute=_fail),
    NodeType("test.keys", "test", "Keyed source.", outputs=(Output("out", "keys"),),
             params=(Param("values", "json", {}),), compute=_keys),
    NodeType("test.double", "test", "Key by key.", inputs=(Input("k", "keys", keyed=True),),
             outputs=(Output("out", "keys"), Output("total", "float", keyed=False)),
             params=(Param("factor", "float", 2.0), Param("work", "int", 0)),
             keying=LOCAL, compute_key=_double_key, finish=_sum_keys, bypass={"out": "k"}),
    NodeType("test.smooth", "test", "Window mean.", inputs=(Input("k", "keys", keyed=True),),
             outputs=(Output("out", "keys"),), keying=window(1), compute_key=_smooth_key),
    NodeType("test.double_batch", "test", "Key by key, batched.",
             inputs=(Input("k", "keys", keyed=True),),
             outputs=(Output("out", "keys"), Output("total", "float", keyed=False)),
             params=(Param("factor", "float", 2.0), Param("work", "int", 0)),
             keying=LOCAL, compute_keys=_double_keys, finish=_sum_keys, bypass={"out": "k"}),
    NodeType("test.smooth_batch", "test", "Window mean, batched.",
             inputs=(Input("k", "keys", keyed=True),),
             outputs=(Output("out", "keys"),), keying=window(1), compute_keys=_smooth_keys),
    NodeType("test.slow", "test", "Reports progress.", inputs=(Input("x", "float"),),
             outputs=(Output("out", "float"),), params=(Param("steps", "int", 50),),
             compute=_slow),
    NodeType("test.text", "test", "Text sink.", inputs=(Input("s", "str"),),
             outputs=(Output("out", "str"),), compute=lambda c, i, p: {"out": i["s"]}),
    NodeType("test.view", "test", "Viewer of anything.", inputs=(Input("x", "any"),),
             outputs=(), compute=lambda c, i, p: {}),
    NodeType("test.pick", "test", "a, plus b when use_b (b is read only then).",
             inputs=(Input("a", "float"), Input("b", "float", optional=True)),
             outputs=(Output("out", "float"),), params=(Param("use_b", "bool", False),),
             compute=_pick, reads=lambda p: ("a", "b") if p["use_b"] else ("a",),
             bypass={"out": "b"}),
]


def registry() -> Registry:
    reg = Registry()
    reg.add_port_type("keys")
    for t in TYPES:
        reg.add(t)
    return reg
