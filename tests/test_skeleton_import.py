"""Skeletons other tools write: rest-only files, Blender's Z-up metres, ASF-style
zero-length rotating joints, multi-child tips, excluded joints, deep and big files."""

from __future__ import annotations

import time
import warnings

import numpy as np
import pytest
from mocap_walks import CLIPS, MOCAP
from skeleton_files import (
    asf_style,
    chain_bvh,
    daz_hand,
    link_direction_errors,
    noiseless_segments,
    random_quats,
    rest_bvh,
    z_up,
)

from nodes.anim import forward_kinematics
from nodes.anim.bvh import BvhError, parse_bvh, read_bvh
from nodes.anim.skeleton_frame import detect_unit
from nodes.rotoscope.analytic_solve import check_report, solve_keys
from nodes.rotoscope.skeleton import load_skeleton, traceable_mapping


def walk(name: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_bvh(MOCAP / f"{name}.bvh", scale=CLIPS[name])


def write(tmp_path, name: str, text: str):
    p = tmp_path / name
    p.write_text(text)
    return p


def solved_exactly(sk, roots, quats, aim: str) -> tuple[float, float]:
    """(max link direction error deg, max joint position error m) of a noiseless solve."""
    segs = noiseless_segments(sk, roots, quats)
    poses = solve_keys(sk, segs, aim=aim)
    err = link_direction_errors(sk, poses, roots, quats)
    a = forward_kinematics(sk, np.array([p.root for p in poses]),
                           np.array([p.quats for p in poses]))
    b = forward_kinematics(sk, roots, quats)
    assert check_report(sk, segs, poses)["check_deg_max"] <= 1e-6
    return float(err.max()), float(np.abs(a - b).max())


@pytest.mark.parametrize("name", list(CLIPS))
@pytest.mark.parametrize("frames", [1, 3])
def test_rest_only_cmu_walk_traces_every_bone_and_solves_exactly(tmp_path, name, frames):
    sk0, clip = walk(name)
    path = write(tmp_path, f"{name}_rest.bvh", rest_bvh(sk0, frames))
    sk, report = load_skeleton("bvh", str(path))
    assert "rest skeleton" in report["motion"]
    bones = {j.name for i, j in enumerate(sk0.joints) if np.linalg.norm(sk0.tip_offsets[i]) > 1e-9}
    assert set(sk.links) == bones and len(bones) >= 30
    assert set(report["not_traced"]) == {j.name for j in sk0.joints} - bones
    assert report["unit"]["name"] == "cm" and report["up"]["file_axis"] == "Y"
    assert abs(sk.height() - sk0.height()) < 1e-9
    idx = np.arange(10, clip.n_frames, 60)
    err_deg, err_m = solved_exactly(sk, clip.root[idx], clip.quats[idx], "tip")
    assert err_deg <= 1e-6 and err_m < 1e-9


def test_motion_file_still_drops_motionless_joints_and_says_so() -> None:
    sk, clip, report = traceable_mapping(*walk("walk_05_01"))
    assert report["not_traced"]["LHipJoint"] == "no motion in the file"
    assert "carries motion (598 frames)" in report["motion"]


def test_asf_style_zero_length_rotating_joints_cost_no_exactness() -> None:
    sk, clip, report = traceable_mapping(asf_style())
    assert {"thorax", "lwrist", "rwrist", "root"} <= set(report["not_traced"])
    assert {"lowerneck", "lclavicle", "rclavicle", "lhand", "upperback"} <= set(sk.links)
    K = 6
    quats = random_quats(sk, K, seed=4)  # every joint turns, the zero-length ones too
    assert np.abs(quats[:, sk.index("thorax"), :3]).max() > 0.1
    roots = np.tile([0.0, 0.95, 0.0], (K, 1)) + np.random.default_rng(1).normal(0, 0.1, (K, 3))
    for aim in ("tip", "segment"):
        err_deg, err_m = solved_exactly(sk, roots, quats, aim)
        assert err_deg <= 1e-6
        if aim == "tip":  # tip aim also puts every joint where it was
            assert err_m < 1e-9


def test_blender_z_up_metres_is_detected_and_turned_upright(tmp_path) -> None:
    sk0, clip = walk("walk_02_01")
    path = write(tmp_path, "from_blender.bvh", z_up(rest_bvh(sk0)))
    sk, report = load_skeleton("bvh", str(path))
    assert report["up"] == {"file_axis": "Z", "detected": True, "file_facing": "-Y",
                            "converted_to": "Y-up, facing +Z"}
    assert report["unit"]["name"] == "m" and report["unit"]["detected"]
    assert np.abs(sk.offsets - sk0.offsets).max() < 1e-8  # upright, same figure
    assert abs(sk.height() - sk0.height()) < 1e-8 and 1.5 < sk.height() < 1.6
    assert len(sk.links) == 43
    # given explicitly it is the same; a wrong unit given is obeyed
    same, rep2 = load_skeleton("bvh", str(path), up="Z", scale=1.0)
    assert np.abs(same.offsets - sk.offsets).max() < 1e-12 and not rep2["up"]["detected"]
    lying, _ = load_skeleton("bvh", str(path), up="Y")
    assert lying.height() < 0.5


def test_a_z_up_figure_facing_plus_y_is_turned_to_face_plus_z(tmp_path) -> None:
    """pybvh's bundled Z-up example skeletons (LeftUpLeg … LeftToeBase, inches, root
    channels `Xrotation Zrotation Yrotation`) face +Y, their left leg on file -X, not
    -Y as Blender's do: read as Blender's the figure stood backwards (facing -Z, its left
    leg on -X), so a heading or a face heading turned it the wrong way round."""
    sk0, _ = walk("walk_02_01")
    text = []
    for line in rest_bvh(sk0).splitlines():
        s = line.strip()
        if s.startswith("OFFSET"):  # rotograph's (x, y, z) -> the file's (-x, z, y), inches
            x, y, z = (float(v) / 2.54 for v in s.split()[1:])
            line = f"{line[: len(line) - len(line.lstrip())]}OFFSET {-x:.9f} {z:.9f} {y:.9f}"
        text.append(line)
    path = write(tmp_path, "z_up_facing_y.bvh", "\n".join(text) + "\n")
    sk, report = load_skeleton("bvh", str(path))
    assert report["up"]["file_axis"] == "Z" and report["up"]["file_facing"] == "+Y"
    assert report["unit"]["name"] == "in"
    assert np.abs(sk.offsets - sk0.offsets).max() < 1e-8  # facing +Z, the same figure
    assert any("faces +Y in the file" in n for n in report["file_notes"])
    # the figure as given (up = Z): Blender's frame, exact, the figure backwards
    sk_z, report_z = load_skeleton("bvh", str(path), up="Z")
    left = sk_z.index("lThigh")
    assert sk_z.rest_positions[left][0] < 0 and report_z["up"]["file_facing"] == "-Y"


@pytest.mark.parametrize("facing", ["-Y", "+Y"])
def test_z_up_motion_converts_exactly(facing) -> None:
    """A moving file written Z-up in metres (as Blender would): read back upright, its FK
    is the original clip's to float precision."""
    import dataclasses

    from nodes.anim import Clip, Skeleton
    from nodes.anim.bvh import bvh_text
    from nodes.anim.skeleton_frame import HALF_TURN, UP_MATRICES, convert_order

    sk0, clip = walk("walk_05_01")
    M = UP_MATRICES["Z"].T  # rotograph -> Blender axes (facing -Y)
    if facing == "+Y":  # a Z-up file facing +Y (pybvh's examples)
        M = (HALF_TURN @ UP_MATRICES["Z"]).T
    joints, signs = [], []
    for j in sk0.joints:
        order, s = convert_order(j.order, M)
        end = None if j.end_site is None else tuple(M @ np.array(j.end_site))
        joints.append(dataclasses.replace(j, offset=tuple(M @ np.array(j.offset)), order=order,
                                          end_site=end))
        signs.append(s)
    blender = Clip(Skeleton("b", tuple(joints)), clip.fps, clip.root[::50] @ M.T,
                   clip.channels[::50] * np.array(signs))
    d = parse_bvh(bvh_text(blender, "m"), scale="auto", up="auto")
    assert d.up == "Z" and d.unit == "m" and d.facing == facing
    assert np.abs(d.clip.positions() - clip.positions()[::50]).max() < 1e-6


def test_tip_rule_daz_hand_points_at_the_middle_finger() -> None:
    sk = daz_hand()
    hand = sk.index("lHand")
    assert sk.joints[sk.joints[hand].tip].name == "lMid1"
    # the file's first child (the thumb) would be 40+ degrees off the hand's line
    thumb = sk.offsets[sk.index("lThumb1")]
    mid = sk.offsets[sk.index("lMid1")]
    cos = thumb @ mid / np.linalg.norm(thumb) / np.linalg.norm(mid)
    assert np.rad2deg(np.arccos(cos)) > 40


def test_tip_rule_on_the_cmu_walks_chest_neck_hips_spine() -> None:
    sk02, _ = walk("walk_02_01")
    tip = {j.name: sk02.joints[j.tip].name for j in sk02.joints if j.tip is not None}
    assert tip["hip"] == "abdomen" and tip["chest"] == "neck" and tip["lHand"] == "lMid1"
    assert tip["rHand"] == "rMid1"
    sk05, _ = walk("walk_05_01")
    tip5 = {j.name: sk05.joints[j.tip].name for j in sk05.joints if j.tip is not None}
    assert tip5["Spine1"] == "Neck"


def test_tips_and_exclude_params(tmp_path) -> None:
    sk0, _ = walk("walk_02_01")
    path = write(tmp_path, "rest.bvh", rest_bvh(sk0))
    sk, report = load_skeleton("bvh", str(path), tips={"lHand": "lIndex1"},
                               exclude="*Eye, rThumb*")
    assert report["link_map"]["lHand"] == "lIndex1" and report["link_map"]["rHand"] == "rMid1"
    assert report["not_traced"]["leftEye"] == "excluded by the 'exclude' param"
    assert "rThumb1" not in sk.links and "lThumb1" in sk.links
    with pytest.raises(ValueError, match="not a child"):
        load_skeleton("bvh", str(path), tips={"lHand": "head"})


def test_node_refuses_a_skeleton_with_nothing_to_trace(tmp_path) -> None:
    from nodegraph import NodeError
    from nodes.rotoscope.skeleton import NODE_TYPES

    nt = NODE_TYPES[0]
    text = "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n" \
           "JOINT b\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n}\n}\n" \
           "MOTION\nFrames: 1\nFrame Time: 0.04\n0 0 0 0 0 0\n"
    path = write(tmp_path, "flat.bvh", text)

    class Ctx:
        def warn(self, m):
            pass

    params = {p.name: p.default for p in nt.params} | {"source": "bvh", "file": str(path)}
    with pytest.raises(NodeError, match="no traceable link.*zero-length"):
        nt.compute(Ctx(), {}, params)


def test_unit_detection() -> None:
    assert detect_unit(1.8)[0] == "m" and detect_unit(175.0)[0] == "cm"
    assert detect_unit(1700.0)[0] == "mm" and detect_unit(30.5)[0] == "cmu"
    sk, clip = walk("walk_05_01")
    d = parse_bvh((MOCAP / "walk_05_01.bvh").read_text(), scale="auto", up="auto")
    assert d.unit == "cmu" and d.up == "Y"
    assert np.abs(d.skeleton.offsets - sk.offsets).max() < 1e-12


def test_deep_hierarchy_reads_without_recursion_limits() -> None:
    t = time.perf_counter()
    d = parse_bvh(chain_bvh(5000))
    assert len(d.skeleton) == 5000 and d.skeleton.joints[-1].parent == 4998
    assert time.perf_counter() - t < 60  # not a timing target: only that it finishes


def test_truncated_hierarchy_names_the_place() -> None:
    text = chain_bvh(10).split("MOTION")[0].rsplit("}", 3)[0]
    with pytest.raises(BvhError, match="expected MOTION|unexpected end"):
        parse_bvh(text + "\nMOTION\nFrames: 1\nFrame Time: 0.04\n" + "0 " * 33)


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_bvh_exported_by_blender_reads_upright_in_metres(tmp_path) -> None:
    """Blender's own BVH exporter (Z-up, metres, position channels on every joint): read
    with everything detected, the figure's FK is the source clip's."""
    import subprocess
    from pathlib import Path

    from test_blender_import import _blender, _blender_env

    from nodes.anim import Clip
    from nodes.anim.bvh import read_bvh_data, write_bvh

    exe = _blender()
    sk0, clip = walk("walk_02_01")
    src = write_bvh(Clip(sk0, 30.0, clip.root[20:80:6], clip.channels[20:80:6]),
                    tmp_path / "src.bvh", unit="cm")
    out = tmp_path / "from_blender.bvh"
    script = Path(__file__).with_name("blender_bvh_export.py")
    run = subprocess.run([exe, "-b", "--factory-startup", "-noaudio", "--python-exit-code",
                          "6", "--python", str(script), "--", str(src), str(out)],
                         capture_output=True, text=True, timeout=100, env=_blender_env())
    assert run.returncode == 0 and out.exists(), run.stdout[-2000:] + run.stderr[-2000:]
    assert "Zrotation" in out.read_text()
    d = read_bvh_data(out, scale="auto", up="auto")
    assert d.up == "Z" and d.unit == "m" and not d.warnings
    _, want = read_bvh(src)
    assert np.abs(d.clip.positions() - want.positions()).max() < 1e-5
    sk, report = load_skeleton("bvh", str(out))
    assert report["up"]["detected"] and abs(sk.height() - sk0.height()) < 1e-4


def test_a_head_with_only_eyes_points_straight_on() -> None:
    """walk_02_01's head has two eyes as its only children: its link does not aim at one
    eye but runs straight on from the neck, as an animator draws it."""
    sk, _ = walk("walk_02_01")
    h = sk.index("head")
    assert sk.joints[h].tip is None and sk.joints[h].end_site is not None
    up = np.array(sk.joints[h].offset) / np.linalg.norm(sk.joints[h].offset)
    tip = np.array(sk.joints[h].end_site)
    assert tip @ up / np.linalg.norm(tip) > 0.999 and 0.1 < np.linalg.norm(tip) < 0.15
