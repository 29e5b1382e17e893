"""Skeleton sources: the default figure and BVH imports mapped to traceable links."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from nodes.anim.bvh import read_bvh
from nodes.anim.motion import forward_kinematics
from nodes.anim.skeleton import humanoid17
from nodes.rotoscope.analytic_solve import plan_for
from nodes.rotoscope.skeleton import load_skeleton, traceable_mapping

MOCAP = Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap"


def read(name: str, scale: float):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_bvh(MOCAP / name, scale=scale)


def test_default_figure_has_seventeen_traced_links() -> None:
    sk, report = load_skeleton("humanoid17")
    assert sk == humanoid17() or sk.links == humanoid17().links
    assert len(sk.links) == 17 and report["not_traced"] == {}
    assert set(report["twist_links"]) == {"Hips", "Spine", "Chest", "Neck", "Head"}


def test_cmu_05_mapping() -> None:
    sk, clip, report = traceable_mapping(*read("walk_05_01.bvh", 0.056444))
    assert {j.order for j in sk.joints} == {"ZYX"}
    nt = report["not_traced"]
    assert nt["Hips"] == "zero-length bone"
    for name in ("LHipJoint", "RHipJoint", "LeftShoulder", "RightShoulder"):
        assert nt[name] == "no motion in the file" and name not in sk.links
    assert {"LeftUpLeg", "LeftToeBase", "LowerBack", "Head", "LThumb"} <= set(sk.links)
    assert {"LowerBack", "Spine", "Neck", "Head"} <= set(report["twist_links"])
    assert "LeftUpLeg" not in report["twist_links"]  # legs point down, not up
    assert plan_for(sk).joints[0].kind == "rigid"  # the root is oriented by its hip points


def test_cmu_02_mapping_keeps_per_joint_orders_and_the_clip_shape() -> None:
    sk0, clip0 = read("walk_02_01.bvh", 0.01)
    sk, clip, report = traceable_mapping(sk0, clip0)
    assert sk.joints[0].order == "ZYX" and sk.joints[sk.index("lThigh")].order == "ZXY"
    assert "hip" in sk.links and "hip" in report["twist_links"]
    assert "lIndex1" in report["not_traced"] and "rButtock" in report["not_traced"]
    # a motionless leaf with a constant rotation is frozen into its end site: same figure
    assert np.abs(clip0.channels[:, sk.index("lIndex2")]).max() > 1.0
    assert np.allclose(clip.channels[:, sk.index("lIndex2")], 0.0)
    a = forward_kinematics(sk0, clip0.root[::50], clip0.quats[::50], with_tips=True)[1]
    b = forward_kinematics(sk, clip.root[::50], clip.quats[::50], with_tips=True)[1]
    assert np.abs(a - b).max() < 1e-12


def test_bvh_source_needs_a_readable_file(tmp_path) -> None:
    with pytest.raises((OSError, ValueError)):
        load_skeleton("bvh", str(tmp_path / "missing.bvh"))


def test_a_file_under_the_built_in_source_is_named_not_silently_ignored(tmp_path) -> None:
    """A rig file given while source stays humanoid17 (the default) is not read: the node
    says so and which source reads it, rather than handing on the built-in figure unsaid."""
    from nodegraph.document import graph_from_document

    bvh = tmp_path / "mine.bvh"
    bvh.write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition "
                   "Zposition Zrotation Xrotation Yrotation\n End Site\n {\n  OFFSET 0 10 0\n"
                   " }\n}\nMOTION\nFrames: 1\nFrame Time: 0.04\n0 0 0 0 0 0\n")
    doc = {"format": "rotograph.graph", "version": 1,
           "nodes": {"figure": {"type": "rotoscope.skeleton",
                                "params": {"file": str(bvh)}}}, "links": []}
    g = graph_from_document(doc, tmp_path)
    g.evaluate("figure.skeleton")
    (said,) = [w for w in g.warnings("figure") if "not read" in w]
    assert "source is humanoid17" in said and "set source to bvh" in said
    assert g.value("figure.skeleton").name == "humanoid17"
