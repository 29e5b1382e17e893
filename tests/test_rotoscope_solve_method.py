"""rotoscope.solve's `method`: 'constrained' refines the analytic solve inside the same node."""

from __future__ import annotations

import numpy as np
import pytest
from test_constrained_node import SK, build, trace_doc
from test_constrained_solve import direction_errors

from nodegraph import EvaluationError, Graph
from nodes.anim import PoseSet


def _solve(method: str, sigma: float, temporal: float = 0.0, link: bool = True):
    g = Graph()
    doc, quats = trace_doc(sigma)
    ids = build(g, doc)
    if link:
        g.connect(f"{ids['tr']}.trace", f"{ids['solve']}.trace")
        g.connect(f"{ids['rig']}.rig", f"{ids['solve']}.rig")
    g.set_param(ids["solve"], "method", method)
    g.set_param(ids["solve"], "temporal", temporal)
    return PoseSet(g.evaluate(f"{ids['solve']}.poses")), quats


def test_constrained_method_equals_analytic_on_clean_traces():
    a, _ = _solve("analytic", 0.0)
    c, _ = _solve("constrained", 0.0)
    diff = np.abs(np.abs(np.einsum("kjq,kjq->kj", a.quats(), c.quats())) - 1.0)
    assert diff.max() < 1e-9


def test_constrained_method_is_not_worse_under_noise():
    a, quats = _solve("analytic", 3.0)
    c, _ = _solve("constrained", 3.0)
    err_a = direction_errors(SK, list(a.values()), quats).mean()
    err_c = direction_errors(SK, list(c.values()), quats).mean()
    assert err_c <= err_a


def test_constrained_method_needs_the_trace_and_rig():
    with pytest.raises(EvaluationError, match="link the trace and the rig"):
        _solve("constrained", 1.0, link=False)
