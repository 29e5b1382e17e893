"""Documents saved before a node type changed still load (nodes/upgrades.py): the
constrained method of rotoscope.solve becomes the one door rotoscope.constrained_solve,
the stick trace's inline param `json` is `trace`."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from test_constrained_node import SK, trace_doc
from test_constrained_solve import direction_errors

import nodes
from nodegraph import Registry
from nodegraph.document import graph_from_document, graph_to_document
from nodes.anim import PoseSet
from nodes.rotoscope.hinge_twist import hinges
from nodes.rotoscope.spine_twist import chains
from nodes.upgrades import rename_trace_param, split_constrained_solve


@pytest.fixture(scope="module")
def reg() -> Registry:
    r = Registry()
    nodes.register(r)
    return r


def old_document(trace: dict, method: str, temporal: float = 0.0) -> dict:
    """A pipeline as documents before the split saved it: the solve refined in place, its
    poses read by an interpolate node, the trace inline under `json`."""
    solve = {"method": method, "temporal": temporal, "loss_px": 4.0, "aim": "tip",
             "overrides": {}}
    return {"format": "rotograph.graph", "version": 1, "meta": {}, "nodes": {
        "tr": {"type": "rotoscope.stick_trace", "params": {"json": trace}, "pos": [0, 0]},
        "sk": {"type": "rotoscope.skeleton", "params": {}, "pos": [0, 200]},
        "rig": {"type": "rotoscope.camera_rig", "params": {}, "pos": [0, 400]},
        "tri": {"type": "rotoscope.triangulate", "params": {}, "pos": [250, 0]},
        "solve": {"type": "rotoscope.solve", "params": solve, "pos": [500, 0]},
        "interp": {"type": "editing.interpolate", "params": {}, "pos": [750, 0]}},
        "links": [["tr.trace", "tri.trace"], ["rig.rig", "tri.rig"],
                  ["sk.skeleton", "tri.skeleton"], ["tri.segments", "solve.segments"],
                  ["sk.skeleton", "solve.skeleton"], ["tr.trace", "solve.trace"],
                  ["rig.rig", "solve.rig"], ["solve.poses", "interp.poses"]]}


def test_constrained_method_loads_as_the_analytic_solve_feeding_the_constrained_one(reg):
    doc = old_document(trace_doc(0.0)[0], "constrained", temporal=0.5)
    g = graph_from_document(doc, registry=reg)
    assert g.nodes["solve_constrained"].type_name == "rotoscope.constrained_solve"
    assert g.nodes["solve_constrained"].params["temporal"] == 0.5
    assert g.nodes["solve_constrained"].params["loss_px"] == 4.0
    assert "unknown_params" not in g.nodes["solve"].extra
    links = dict((d, s) for s, d in g.links())
    assert links["solve_constrained.poses"] == "solve.poses"
    assert links["solve_constrained.trace"] == "tr.trace"
    assert links["solve_constrained.rig"] == "rig.rig"
    assert links["solve_constrained.skeleton"] == "sk.skeleton"
    assert links["interp.poses"] == "solve_constrained.poses"  # downstream follows
    assert doc["nodes"]["solve"]["params"]["method"] == "constrained"  # argument untouched


def test_the_upgraded_constrained_solve_refines_as_the_old_method_did(reg):
    def solved(sigma: float, method: str) -> PoseSet:
        doc, quats = trace_doc(sigma)
        g = graph_from_document(old_document(doc, method), registry=reg)
        out = "solve_constrained.poses" if method == "constrained" else "solve.poses"
        return PoseSet(g.evaluate(out)), quats

    a, _ = solved(0.0, "analytic")
    c, _ = solved(0.0, "constrained")
    diff = np.abs(np.abs(np.einsum("kjq,kjq->kj", a.quats(), c.quats())) - 1.0)
    # clean traces: nothing to refine. The figure is the same; only the knees' and elbows'
    # twist is re-expressed as hinges and the spine's shared (hinge_twist, spine_twist)
    assert direction_errors(SK, list(c.values()), a.quats()).max() < 1e-6
    moved = {j for h in hinges(SK) for j in (h.parent, h.child, *SK.child_lists[h.child])}
    moved |= {j for ch in chains(SK) for j in ch.links}
    assert diff[:, [j for j in range(len(SK)) if j not in moved]].max() < 1e-9
    a, quats = solved(3.0, "analytic")
    c, _ = solved(3.0, "constrained")
    assert direction_errors(SK, list(c.values()), quats).mean() < \
        direction_errors(SK, list(a.values()), quats).mean()


def test_analytic_solve_drops_the_refinement_links_and_params(reg):
    g = graph_from_document(old_document(trace_doc(1.0)[0], "analytic"), registry=reg)
    assert set(g.nodes) == {"tr", "sk", "rig", "tri", "solve", "interp"}
    assert "unknown_params" not in g.nodes["solve"].extra
    assert all(not d.startswith("solve.trace") and not d.startswith("solve.rig")
               for _, d in g.links())
    assert PoseSet(g.evaluate("solve.poses")).frames.size == 8


def test_inline_trace_param_json_is_read_as_trace(reg):
    doc = old_document(trace_doc(0.0)[0], "analytic")
    g = graph_from_document(doc, registry=reg)
    assert g.nodes["tr"].params["trace"] == doc["nodes"]["tr"]["params"]["json"]
    assert "unknown_params" not in g.nodes["tr"].extra
    assert sorted(g.evaluate("tr.trace")) == list(range(0, 80, 10))


def test_upgrades_change_nothing_in_an_upgraded_document(reg):
    doc = old_document(trace_doc(0.0)[0], "constrained")
    once = rename_trace_param(split_constrained_solve(doc))
    assert split_constrained_solve(once) is once and rename_trace_param(once) is once
    saved = graph_to_document(graph_from_document(doc, registry=reg))
    assert graph_to_document(graph_from_document(copy.deepcopy(saved), registry=reg)) == saved


def test_a_second_split_node_gets_a_free_id(reg):
    doc = old_document(trace_doc(0.0)[0], "constrained")
    doc["nodes"]["solve_constrained"] = {"type": "rotoscope.skeleton", "params": {},
                                         "pos": [0, 600]}
    g = graph_from_document(doc, registry=reg)
    assert g.nodes["solve_constrained2"].type_name == "rotoscope.constrained_solve"
