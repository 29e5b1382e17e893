"""detect_pose's params as a user mistypes them: each refused naming the param and the
fix, never a bare KeyError or a decoder's message (the demo's detections, from the
session's cache: no detector runs)."""

from __future__ import annotations

from pathlib import Path

import pytest

from nodegraph import EvaluationError
from nodegraph.document import graph_from_document

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "graphs" / "data" / "real"


def _run(cache: Path, **params):
    base = {"videos": str(DEMO / "cam*.mp4"), "frames": "all", "sync": "none",
            "swaps": "off", "cache_dir": str(cache)}
    g = graph_from_document({"format": "rotograph.graph", "version": 1, "links": [],
                             "nodes": {"d": {"type": "rotoscope.detect_pose",
                                             "params": {**base, **params}}}}, ROOT)
    g.evaluate("d.report")
    return g


@pytest.mark.parametrize("params, said", [
    ({"reference": "cam1"}, "reference: no view 'cam1' (views, named by the video file "
                            "stems: cam01, cam02, cam03, cam04)"),
    ({"reference": "cam1", "sync": "keypoints"}, "reference: no view 'cam1'"),
    ({"sync": "manual", "offsets": {"cam02": 1e300}},
     "offsets: beyond any footage (more than 10,000,000 frames): cam02: 1e+300"),
    ({"map": "{LeftArm: [left_shoulder, left_elbow]}"},
     "map: not JSON (Expecting property name"),
])
def test_mistyped_params_are_refused_naming_the_param(detection_cache, params, said):
    with pytest.raises(EvaluationError) as err:
        _run(detection_cache, **params)
    assert said in str(err.value) and "KeyError" not in str(err.value)


def test_a_named_reference_and_typed_offsets_still_run(detection_cache):
    g = _run(detection_cache, reference="cam02", sync="manual",
             offsets={"cam03": 2}, map='{"Head": null}')
    assert g.outputs("d")["report"]["sync"]["offsets"]["cam03"] == 2
