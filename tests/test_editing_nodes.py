"""The editing chain through the engine: interpolate -> timing -> fine-tune -> exaggerate."""

import numpy as np
from test_editing_data import DATASETS, editing_registry, punch

from nodegraph import Graph
from nodes.anim import PoseSet
from nodes.anim.timing import TimingControls, retime_clip
from nodes.editing.exaggerate import exaggerate_clip
from nodes.editing.fine_tune import fine_tune_clip
from nodes.editing.interpolate import interpolate_poses, keys_timing
from nodes.editing.timing_curve import timing_for_clip


def _chain(tmp_path=None):
    DATASETS["punch"] = punch(keyed=True)
    g = Graph(editing_registry())
    src = g.add_node("test.poses", id="src", params={"name": "punch"})
    it = g.add_node("editing.interpolate", id="interp")
    tc = g.add_node("editing.timing_curve", id="timing",
                    params={"slopes": {"15": 2.0}, "holds": {"24": 3}})
    ft = g.add_node("editing.fine_tune", id="fine")
    ex = g.add_node("editing.exaggerate", id="exag",
                    params={"factor": 1.2, "axis": "x", "joints": "Right*"})
    g.connect(f"{src}.poses", f"{it}.poses")
    g.connect(f"{it}.clip", f"{tc}.clip")
    g.connect(f"{it}.timing", f"{tc}.timing")
    g.connect(f"{tc}.clip", f"{ft}.clip")
    g.connect(f"{src}.poses", f"{ft}.poses")
    g.connect(f"{tc}.timing", f"{ft}.timing")
    g.connect(f"{ft}.clip", f"{ex}.clip")
    return g


def test_chain_matches_the_pure_functions():
    g = _chain()
    g.evaluate()
    assert not g.errors
    got = g.value("exag.clip")
    ps = PoseSet(DATASETS["punch"])
    clip = interpolate_poses(ps)
    tm = keys_timing(ps.frames, 30.0, 30.0, clip.n_frames)
    labels = list(tm.labels)
    slopes = [1.0] * (len(labels) - 1)
    slopes[labels.index(15)] = 2.0
    holds = [0] * len(labels)
    holds[labels.index(24)] = 3
    curve = timing_for_clip(clip, TimingControls(tuple(slopes), holds=tuple(holds)), tm)
    ref = exaggerate_clip(fine_tune_clip(retime_clip(clip, curve), ps, curve).clip, 1.2, "x",
                          "Right*", "mean")
    assert np.abs(got.channels - ref.channels).max() < 1e-9
    report = g.value("fine.report")
    assert report["restored"] > 0.99
    assert g.value("timing.report")["holds"][labels.index(24)] == 3


def test_changing_one_slope_reevaluates_only_downstream():
    g = _chain()
    g.evaluate()
    g.reset_stats()
    g.set_param("timing", "slopes", {"15": 0.5})
    g.evaluate()
    stats = g.stats
    assert stats["interp"]["evals"] == 0 and stats["src"]["evals"] == 0
    assert stats["timing"]["evals"] == 1 and stats["exag"]["evals"] == 1
    assert not g.errors


def test_bad_params_are_node_errors():
    g = _chain()
    g.set_param("timing", "holds", {"24": 500})
    g.evaluate(raise_errors=False)
    assert "timing" in g.errors and "does not fit keyframe 24" in str(g.errors["timing"])
    g.set_param("timing", "holds", {})
    g.set_param("timing", "slopes", {"99": 2.0})
    g.evaluate(raise_errors=False)
    assert "no keyframe 99" in str(g.errors["timing"])


def test_plots_are_written(tmp_path):
    g = _chain()
    for node in ("timing", "fine", "exag"):
        g.set_param(node, "plot", True)
    g.out_dir = tmp_path
    g.evaluate()
    assert not g.errors
    files = [f for n in ("timing", "fine", "exag") for f in g.value(f"{n}.files")]
    assert len(files) == 3
    for f in files:
        with open(f, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
