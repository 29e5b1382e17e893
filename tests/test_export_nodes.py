"""Export nodes through the engine: output paths, refusing foreign files, re-writing."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from nodegraph import Graph, NodeError, NodeType, Output, Param, Registry
from nodes.anim import Clip, humanoid17
from nodes.anim.bvh import read_bvh
from nodes.output import common


def _make_clip(ctx, inputs, params) -> dict:
    skel = humanoid17()
    rng = np.random.default_rng(int(params["seed"]))
    F = int(params["frames"])
    root = skel.rest_positions[0] + np.cumsum(rng.normal(0, 0.02, (F, 3)), axis=0)
    return {"clip": Clip(skel, 24.0, root, rng.uniform(-60, 60, (F, len(skel), 3)))}


CLIP_SOURCE = NodeType("test.clip", "test", "A random clip on humanoid17.",
                       outputs=(Output("clip", "clip"),),
                       params=(Param("seed", "int", 0), Param("frames", "int", 6)),
                       compute=_make_clip)


def export_registry() -> Registry:
    """The shared port types, our output nodes and a clip source; only these modules are
    imported, so another stage's broken module cannot fail these tests."""
    from nodes import hashers, ports
    from nodes.output import export_bvh, export_csv, export_gltf, export_povray, preview

    reg = Registry()
    hashers.install()
    for name, parent in ports.PORT_TYPES:
        reg.add_port_type(name, parent)
    for mod in (export_bvh, export_csv, export_gltf, export_povray, preview):
        for nt in mod.NODE_TYPES:
            reg.add(nt)
    reg.add(CLIP_SOURCE)
    return reg


@pytest.fixture
def graph(tmp_path) -> Graph:
    reg = export_registry()
    g = Graph(registry=reg, base_dir=tmp_path)
    g.out_dir = tmp_path / "out"
    g.add_node("test.clip", id="src")
    return g


def _export(g: Graph, type_name: str, **params) -> str:
    nid = g.add_node(type_name, params=params)
    g.connect("src.clip", f"{nid}.clip")
    return nid


def test_bvh_node_writes_under_out_dir_and_reads_back(graph, tmp_path):
    nid = _export(graph, "output.export_bvh")
    files = graph.evaluate(f"{nid}.files")
    assert files == [str((tmp_path / "out" / f"{nid}.bvh").resolve())]
    skel, clip = read_bvh(files[0])
    src = graph.value("src.clip")
    assert np.abs(clip.channels - src.channels).max() < 1e-6
    manifest = json.loads((tmp_path / "out" / common.MANIFEST).read_text())
    assert manifest["format"] == "rotograph.outputs" and manifest["version"] == 1
    assert manifest["files"][f"{nid}.bvh"]["node"] == nid


def test_node_rewrites_its_own_file_but_refuses_a_foreign_one(graph, tmp_path):
    nid = _export(graph, "output.export_bvh", filename="walk.bvh", unit="m")
    path = Path(graph.evaluate(f"{nid}.files")[0])
    graph.set_param("src", "seed", 1)
    graph.evaluate(f"{nid}.files")  # our own file: replaced
    assert graph.status(nid) == "cached", graph.errors
    before = path.read_text()
    path.write_text(before + "\n")  # the user edits it: theirs now
    graph.set_param("src", "seed", 2)
    graph.evaluate(raise_errors=False)
    assert nid in graph.errors and "refusing to overwrite" in graph.errors[nid].message
    assert path.read_text() == before + "\n"  # untouched
    graph.set_param(nid, "overwrite", True)
    graph.evaluate()
    assert nid not in graph.errors
    assert path.read_text() != before + "\n"


def test_refuses_a_file_it_never_wrote(graph, tmp_path):
    (tmp_path / "out").mkdir()
    foreign = tmp_path / "out" / "mine.glb"
    foreign.write_bytes(b"precious")
    nid = _export(graph, "output.export_gltf", filename="mine")
    graph.evaluate(raise_errors=False)
    assert "refusing to overwrite" in graph.errors[nid].message
    assert foreign.read_bytes() == b"precious"


def test_deleted_output_is_written_again(graph, tmp_path):
    nid = _export(graph, "output.export_gltf", format="gltf")
    files = graph.evaluate(f"{nid}.files")
    assert sorted(Path(f).suffix for f in files) == [".bin", ".gltf"]  # the .bin lands first
    graph.evaluate()
    assert graph.stats[nid]["evals"] == 1  # nothing changed: not written again
    bin_file = next(f for f in files if f.endswith(".bin"))
    Path(bin_file).unlink()
    graph.evaluate()
    assert Path(bin_file).exists() and graph.stats[nid]["evals"] == 2
    graph.evaluate()
    assert graph.stats[nid]["evals"] == 2


def test_output_path_rules(tmp_path):
    assert common.output_path(tmp_path, "n1", "", ".bvh") == (tmp_path / "n1.bvh").resolve()
    assert common.output_path(tmp_path, "n1", "sub/a", ".csv") == (tmp_path / "sub/a.csv").resolve()
    with pytest.raises(NodeError, match="--allow-outside"):
        common.output_path(tmp_path, "n1", "/abs/x.bvh", ".bvh")
    assert common.output_path(tmp_path, "n1", "/abs/x.bvh", ".bvh",
                              allow_outside=True) == Path("/abs/x.bvh")
    with pytest.raises(NodeError, match="leaves the output folder"):
        common.output_path(tmp_path, "n1", "../escape.bvh", ".bvh")


def test_signature_marks_our_gltf_even_without_manifest(tmp_path):
    from nodes.output.export_gltf import write_gltf

    clip = _make_clip(None, {}, {"seed": 0, "frames": 2})["clip"]
    p = write_gltf(clip, tmp_path / "x.glb")[0]
    assert common.written_by_us(p)
    other = tmp_path / "y.glb"
    other.write_bytes(p.read_bytes().replace(b"rotograph", b"someoneel"))
    assert not common.written_by_us(other)


def test_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "a.csv"
    common.write_files({target: "old\n"}, "n")
    import nodegraph.fileio as fio

    def boom(fd):
        raise OSError("disk full")

    monkeypatch.setattr(fio.os, "fsync", boom)
    with pytest.raises(OSError, match="disk full"):
        common.write_files({target: "new\n"}, "n")
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []
