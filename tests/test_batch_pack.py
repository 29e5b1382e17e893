"""A tiny node pack for the batch tests, loaded by Dask workers with `--pack
test_batch_pack:register` (graph files never name code). No tests here."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from nodegraph import (
    GLOBAL,
    LOCAL,
    Input,
    Keyed,
    NodeError,
    NodeType,
    Output,
    Param,
    Registry,
    atomic_write,
    file_identity,
    window,
)
from nodegraph.batch import register_dataclass


@dataclass(frozen=True)
class Series:
    """A stand-in for a clip: frames x channels."""

    name: str
    frames: np.ndarray


def _source(ctx, inputs, params):
    if params["file"]:
        try:
            values = json.loads(open(params["file"], encoding="utf-8").read())
        except OSError as exc:
            raise NodeError(f"cannot read {params['file']}: {exc.strerror}") from None
    else:
        values = [params["seed"] + i for i in range(params["frames"])]
    return {"out": Keyed({i: np.array([v, 2 * v, 3 * v]) for i, v in enumerate(values)},
                         meta={"n": len(values)})}


def _solve_key(ctx, key, inputs, params):
    x = inputs["k"]
    if 0 < params["warn_every"] and key % params["warn_every"] == 0:
        ctx.warn(f"key {key} warned")
    if params["work"]:
        a = np.random.default_rng(key).random((150, 150))
        for _ in range(params["work"]):
            a = np.tanh(a @ a / 150.0 + 0.5)  # stays in range: no denormal slowdown
    return {"out": np.sin(x * params["gain"]) + x}


def _solve_finish(ctx, keyed_outputs, inputs, params):
    return {"report": {"keys": len(keyed_outputs["out"])}}


def _smooth_key(ctx, key, inputs, params):
    win = inputs["k"]
    return {"out": sum(win.values()) / len(win)}


def _whole(ctx, inputs, params):
    k = inputs["k"]
    mean = sum(k.values()) / len(k)  # needs every key: a GLOBAL step
    return {"out": Keyed({i: k[i] - mean for i in k}, k.meta)}


def _collect(ctx, inputs, params):
    k = inputs["k"]
    return {"series": Series(params["name"], np.stack([k[i] for i in k]))}


def _write(ctx, inputs, params):
    s = inputs["series"]
    lines = [s.name] + [" ".join(repr(float(v)) for v in row) for row in s.frames]
    path = ctx.out_dir / (params["filename"] or f"{ctx.node_id}.txt")
    atomic_write(path, "\n".join(lines) + "\n")
    return {"files": [str(path)]}


TYPES = [
    NodeType("bt.source", "test", "Keyed source from a JSON list or a ramp.",
             outputs=(Output("out", "bt_keys"),),
             params=(Param("file", "path", ""), Param("frames", "int", 10),
                     Param("seed", "float", 0.0)),
             compute=_source, fingerprint=lambda p: file_identity(p["file"])),
    NodeType("bt.solve", "test", "Per-key work.", inputs=(Input("k", "bt_keys", keyed=True),),
             outputs=(Output("out", "bt_keys"), Output("report", "report", keyed=False)),
             params=(Param("work", "int", 0), Param("gain", "float", 1.0),
                     Param("warn_every", "int", 0)),
             keying=LOCAL, compute_key=_solve_key, finish=_solve_finish),
    NodeType("bt.smooth", "test", "Window mean.", inputs=(Input("k", "bt_keys", keyed=True),),
             outputs=(Output("out", "bt_keys"),), keying=window(1), compute_key=_smooth_key),
    NodeType("bt.whole", "test", "Subtract the clip mean.", inputs=(Input("k", "bt_keys"),),
             outputs=(Output("out", "bt_keys"),), compute=_whole),
    NodeType("bt.collect", "test", "Keys to a series.", inputs=(Input("k", "bt_keys"),),
             outputs=(Output("series", "bt_series"),), params=(Param("name", "str", "s"),),
             compute=_collect, keying=GLOBAL),
    NodeType("bt.write", "test", "Write a series as text.",
             inputs=(Input("series", "bt_series"),), outputs=(Output("files", "files"),),
             params=(Param("filename", "str", ""),), compute=_write),
]


def register(registry: Registry) -> None:
    register_dataclass(Series, tag="bt.Series")
    for port in ("bt_keys", "bt_series"):
        registry.add_port_type(port)
    for t in TYPES:
        registry.add(t)


def template_document(work: int = 0) -> dict:
    """source -> solve (LOCAL) -> smooth (window 1) -> collect (GLOBAL) -> write."""
    reg = Registry()
    register(reg)
    from nodegraph import Graph

    g = Graph(reg)
    g.add_node("bt.source", "src", params={"frames": 12})
    g.add_node("bt.solve", "solve", params={"work": work})
    g.add_node("bt.smooth", "smooth")
    g.add_node("bt.collect", "collect")
    g.add_node("bt.write", "write", params={"filename": "series.txt"})
    g.connect("src.out", "solve.k")
    g.connect("solve.out", "smooth.k")
    g.connect("smooth.out", "collect.k")
    g.connect("collect.series", "write.series")
    return g.to_document()
