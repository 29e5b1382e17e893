"""BVH reader and writer: real CMU files, odd files, broken files, round trips, bvhio."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from nodes.anim import Clip, humanoid17
from nodes.anim.bvh import (
    BvhError,
    BvhWarning,
    bvh_names,
    bvh_text,
    parse_bvh,
    read_bvh,
    read_bvh_data,
    write_bvh,
)

MOCAP = Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap"
CMU = {"walk_05_01": 0.056444, "walk_02_01": 0.01}


def cmu(name: str) -> Path:
    p = MOCAP / f"{name}.bvh"
    if not p.exists():
        pytest.skip(f"{p} not present")
    return p


def random_clip(frames: int = 12, seed: int = 0) -> Clip:
    rng = np.random.default_rng(seed)
    skel = humanoid17()
    ch = rng.uniform(-170, 170, size=(frames, len(skel), 3))
    root = skel.rest_positions[0] + rng.normal(0, 0.3, size=(frames, 3))
    return Clip(skel, 30.0, root, ch)


# --- reading real mocap ----------------------------------------------------------------

def test_cmu_walk_05_01_structure_and_units():
    skel, clip = read_bvh(cmu("walk_05_01"), scale=CMU["walk_05_01"])
    assert len(skel) == 31 and skel.names[0] == "Hips"
    assert all(j.order == "ZYX" for j in skel.joints)
    assert clip.n_frames == 598
    assert clip.fps == pytest.approx(1 / 0.0083333)
    # LeftUpLeg OFFSET 1.64549 -1.70879 0.84566 file units
    lu = skel.joints[skel.index("LeftUpLeg")]
    assert np.allclose(lu.offset, np.array([1.64549, -1.70879, 0.84566]) * 0.056444)
    assert 1.3 < skel.height() < 1.9  # a person, in metres
    toe = skel.joints[skel.index("LeftToeBase")]
    assert toe.end_site == pytest.approx((0.0, 0.0, 1.15935 * 0.056444))
    # the tip is the first child at non-zero distance; Hips' children all sit on it
    assert skel.joints[skel.index("LHipJoint")].tip == skel.index("LeftUpLeg")
    assert skel.joints[0].tip is None
    assert skel.unit_scale == CMU["walk_05_01"]


def test_cmu_walk_02_01_orders_per_joint():
    skel, clip = read_bvh(cmu("walk_02_01"))
    assert skel.joints[0].order == "ZYX"
    assert {j.order for j in skel.joints[1:]} == {"ZXY"}
    assert clip.n_frames == 344 and len(skel) == 43
    # first frame values: root position in cm -> metres
    first = cmu("walk_02_01").read_text().split("Frame Time:")[1].splitlines()[1].split()
    assert np.allclose(clip.root[0], np.array(first[:3], float) * 0.01)
    # root rotation channels are in file order Z, Y, X
    assert np.allclose(clip.channels[0, 0], np.array(first[3:6], float))


@pytest.mark.timeout(60)
@pytest.mark.parametrize("name", sorted(CMU))
def test_cmu_world_positions_agree_with_bvhio(name):
    bvhio = pytest.importorskip("bvhio")
    path = cmu(name)
    skel, clip = read_bvh(path, scale=CMU[name])
    pos = clip.positions()
    h = bvhio.readAsHierarchy(str(path))
    layout = h.layout()
    assert [j.Name for j, _, _ in layout] == skel.names
    for f in range(0, clip.n_frames, 37):
        h.loadPose(f)
        theirs = np.array([list(j.PositionWorld) for j, _, _ in layout]) * CMU[name]
        assert np.abs(theirs - pos[f]).max() < 1e-5


@pytest.mark.parametrize("name", sorted(CMU))
def test_cmu_read_write_read_unchanged(name, tmp_path):
    skel, clip = read_bvh(cmu(name), scale=CMU[name])
    out = write_bvh(clip, tmp_path / "out.bvh")
    skel2, clip2 = read_bvh(out)  # our files default to cm
    assert skel2.names == skel.names
    assert [j.order for j in skel2.joints] == [j.order for j in skel.joints]
    assert [j.parent for j in skel2.joints] == [j.parent for j in skel.joints]
    assert [j.tip for j in skel2.joints] == [j.tip for j in skel.joints]
    assert np.abs(skel2.offsets - skel.offsets).max() < 1e-8
    assert np.abs(clip2.channels - clip.channels).max() < 1e-6
    assert np.abs(clip2.root - clip.root).max() < 1e-8
    assert clip2.fps == pytest.approx(clip.fps, rel=1e-12)


# --- our own files ---------------------------------------------------------------------

@pytest.mark.parametrize("unit", ["cm", "m"])
def test_round_trip_channels_exact(unit, tmp_path):
    clip = random_clip()
    path = write_bvh(clip, tmp_path / "a.bvh", unit=unit)
    skel, back = read_bvh(path, scale=0.01 if unit == "cm" else 1.0)
    assert skel.names == clip.skeleton.names
    assert np.abs(back.channels - clip.channels).max() < 1e-6
    assert np.abs(back.root - clip.root).max() < 1e-6
    assert np.abs(skel.offsets - clip.skeleton.offsets).max() < 1e-7
    assert back.fps == pytest.approx(30.0, rel=1e-12)
    assert np.abs(back.positions() - clip.positions()).max() < 1e-6
    # the humanoid's link tips survive: same tips, same end sites
    assert [j.tip for j in skel.joints] == [j.tip for j in clip.skeleton.joints]
    for a, b in zip(skel.joints, clip.skeleton.joints, strict=True):
        assert (a.end_site is None) == (b.end_site is None)
        if a.end_site is not None:
            assert np.allclose(a.end_site, b.end_site, atol=1e-7)


def test_written_layout_follows_the_house_format():
    clip = random_clip(frames=3)
    text = bvh_text(clip)
    lines = [ln.strip() for ln in text.splitlines()]
    assert lines[0] == "HIERARCHY" and lines[1] == "ROOT Hips"
    assert "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation" in lines
    assert lines.count("CHANNELS 3 Zrotation Xrotation Yrotation") == 16
    leaves = [j for i, j in enumerate(clip.skeleton.joints) if not clip.skeleton.children(i)]
    assert lines.count("End Site") == len(leaves)
    assert "Frames: 3" in lines
    assert float(next(ln for ln in lines if ln.startswith("Frame Time:")).split(":")[1]) \
        == pytest.approx(1 / 30)
    # the root OFFSET is the rest pose: hips height in cm
    assert lines[3].split()[:3] == ["OFFSET", "0.0000000", "95.0000000"]
    motion = lines[lines.index("MOTION") + 3:]
    assert len(motion) == 3 and all(len(m.split()) == 6 + 3 * 16 for m in motion)


def test_other_orders_and_spaces_in_names_round_trip(tmp_path):
    base = humanoid17()
    orders = ["XYZ", "YZX", "ZYX", "XZY", "YXZ", "ZXY"]
    joints = tuple(j.__class__(**{**j.__dict__, "order": orders[i % 6],
                                  "name": j.name.replace("Left", "Left ")})
                   for i, j in enumerate(base.joints))
    skel = base.__class__(name="odd", joints=joints)
    rng = np.random.default_rng(3)
    clip = Clip(skel, 24.0, rng.normal(size=(5, 3)), rng.uniform(-80, 80, (5, len(skel), 3)))
    text = bvh_text(clip)
    assert "JOINT Left_Arm" in text and "Left Arm" not in text
    assert bvh_names(skel)[skel.index("Left Arm")] == "Left_Arm"
    back = parse_bvh(text)
    assert [j.order for j in back.skeleton.joints] == orders * 2 + orders[:5]
    assert np.abs(back.clip.channels - clip.channels).max() < 1e-6
    # same rotations whatever the order: compare quaternions (sign-free)
    q0, q1 = clip.quats, back.clip.quats
    assert np.abs(np.abs(np.sum(q0 * q1, axis=-1)) - 1).max() < 1e-12


@pytest.mark.timeout(60)
def test_bvhio_reads_our_file_with_the_same_values(tmp_path):
    bvhio = pytest.importorskip("bvhio")
    clip = random_clip(frames=6, seed=5)
    path = write_bvh(clip, tmp_path / "ours.bvh")
    theirs = bvhio.readAsBvh(str(path))
    assert theirs.FrameCount == 6
    assert theirs.FrameTime == pytest.approx(1 / 30)
    by_name = {}

    def walk(j):
        by_name[j.Name] = j
        for c in j.Children:
            walk(c)

    walk(theirs.Root)
    skel = clip.skeleton
    for i, name in enumerate(skel.names):
        j = by_name[name]
        assert np.allclose(list(j.Offset), np.asarray(skel.joints[i].offset) * 100, atol=1e-6)
        for f in range(6):
            q = j.Keyframes[f].Rotation  # glm quat (w, x, y, z)
            ours = clip.quats[f, i]
            dot = abs(q.w * ours[3] + q.x * ours[0] + q.y * ours[1] + q.z * ours[2])
            assert dot == pytest.approx(1.0, abs=1e-6)  # bvhio computes in float32
            if i == 0:
                assert np.allclose(list(j.Keyframes[f].Position), clip.root[f] * 100, atol=1e-5)
    # and bvhio's world positions equal our FK
    h = bvhio.readAsHierarchy(str(path))
    layout = h.layout()
    pos = clip.positions()
    for f in range(6):
        h.loadPose(f)
        p = np.array([list(j.PositionWorld) for j, _, _ in layout]) * 0.01
        assert np.abs(p - pos[f][[skel.index(j.Name) for j, _, _ in layout]]).max() < 1e-6


# --- odd but valid files ---------------------------------------------------------------

ODD = """\
# exported by some tool
HIERARCHY
ROOT  Body Root {
\tOFFSET 1 2 3   // rest
\tCHANNELS 6 Zrotation Xposition Yposition Zposition Yrotation Xrotation
\tJOINT  upper arm
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation
\t\tJOINT fore
\t\t{
\t\t\tOFFSET 0 5 0
\t\t\tCHANNELS 6 Xrotation Xposition Yposition Zposition Zrotation Yrotation
\t\t\tEnd Site { OFFSET 0 4 0 }
\t\t}
\t}
\tJOINT stub
\t{
\t\tOFFSET 1 0 0
\t\tCHANNELS 1 Yrotation
\t}
}
MOTION
Frames:   4
Frame Time: 0.04

10 0 100 0  20 30   1 10 0  1 2 3   4 0 5 0 5 6   7
11 0 100 0  20 30   1 10 0  1 2 3   4 0 5 0 5 6   8
12 0 100 0  20 30
  1 10 0  1 2 3   4 0 6 0 5 6   9
"""


def test_odd_file_reads_right():
    with warnings.catch_warnings(record=True):
        d = parse_bvh(ODD, scale=0.01)
    s, c = d.skeleton, d.clip
    assert s.names == ["Body Root", "upper arm", "fore", "stub"]
    assert [j.order for j in s.joints] == ["ZYX", "XYZ", "XZY", "YXZ"]
    assert c.n_frames == 3 and d.frames_declared == 4 and c.fps == pytest.approx(25)
    assert any("only 3 complete frames" in w for w in d.warnings)
    # root: position channels replace OFFSET; rotations go to the order slots
    assert np.allclose(c.root[1], [0, 1.0, 0])
    assert np.allclose(c.channels[2, 0], [12, 20, 30])  # order ZYX: Z=12, Y=20, X=30
    assert np.allclose(c.channels[:, 1], [[1, 2, 3]] * 3)
    assert np.allclose(c.channels[0, 2], [4, 5, 6])  # X, Z, Y as the file interleaves them
    assert np.allclose(c.channels[:, 3, 0], [7, 8, 9]) and np.all(c.channels[:, 3, 1:] == 0)
    # constant translation on 'upper arm' becomes its offset (1, 10, 0) cm
    assert np.allclose(s.joints[1].offset, [0.01, 0.10, 0.0])
    # varying translation on 'fore' keeps the file OFFSET, values kept aside, warned
    assert np.allclose(s.joints[2].offset, [0.0, 0.05, 0.0])
    assert np.allclose(d.translations["fore"][:, 1], [0.05, 0.05, 0.06])
    assert any("'fore'" in w and "vary" in w for w in d.warnings)
    assert s.joints[2].end_site == pytest.approx((0, 0.04, 0))
    assert s.joints[3].end_site is None and s.joints[3].tip is None
    assert s.joints[1].tip == 2 and s.joints[0].tip == 1


def test_odd_file_warns_through_read_bvh(tmp_path):
    p = tmp_path / "odd.bvh"
    p.write_text(ODD)
    with pytest.warns(BvhWarning, match="complete frames"):
        skel, clip = read_bvh(p)
    assert skel.name == "odd" and clip.n_frames == 3


def test_truncated_last_line_is_dropped_with_a_warning():
    text = bvh_text(random_clip(frames=4))
    cut = text[: text.rstrip().rfind(" ")]  # lose the last value of the last frame
    d = parse_bvh(cut)
    assert d.clip.n_frames == 3
    assert any("incomplete" in w for w in d.warnings)


# --- broken files ----------------------------------------------------------------------

GOOD = bvh_text(random_clip(frames=2))


def _broken(old: str, new: str, count: int = 1) -> str:
    assert old in GOOD
    return GOOD.replace(old, new, count)


def _line_of(text: str, needle: str) -> int:
    return next(i for i, ln in enumerate(text.splitlines(), 1) if needle in ln)


@pytest.mark.parametrize("text,needle,message", [
    (_broken("Zrotation", "Qrotation"), "Qrotation", "unknown channel"),
    (_broken("OFFSET 0.0000000 95.0000000", "OFFSET 0.0000000 abc"), "abc", "expected a number"),
    (_broken("CHANNELS 3", "CHANNELS 9"), "CHANNELS 9", "bad channel count"),
    (_broken("JOINT Spine", "BONE Spine"), "BONE Spine", "unexpected 'BONE'"),
    (_broken("Frames: 2", "Frames: two"), "Frames: two", "bad frame count"),
    (_broken("Frame Time:", "Frame Tim:"), "Frame Tim:", "expected 'Frame Time:'"),
])
def test_broken_files_name_the_line(text, needle, message):
    with pytest.raises(BvhError, match=message) as e:
        parse_bvh(text)
    assert e.value.line == _line_of(text, needle)
    assert f":{e.value.line}:" in str(e.value)


def test_frame_with_too_many_values_names_its_line():
    lines = GOOD.splitlines()
    lines[-2] += " 1.0"
    with pytest.raises(BvhError, match="has 55 values") as e:
        parse_bvh("\n".join(lines))
    assert e.value.line == len(lines) - 1


def test_bad_number_in_motion_and_missing_brace_and_empty():
    lines = GOOD.splitlines()
    lines[-1] = "x1 " + lines[-1].split(" ", 1)[1]
    with pytest.raises(BvhError, match="found 'x1'") as e:
        parse_bvh("\n".join(lines))
    assert e.value.line == len(lines)
    no_close = GOOD[: GOOD.index("MOTION")].rstrip()[:-1]  # drop the last '}'
    with pytest.raises(BvhError, match="expected MOTION|unexpected end"):
        parse_bvh(no_close + "\nMOTION\nFrames: 0\nFrame Time: 0.1\n")
    with pytest.raises(BvhError, match="no complete frame"):
        parse_bvh(GOOD.split("MOTION")[0] + "MOTION\nFrames: 0\nFrame Time: 0.1\n")
    with pytest.raises(BvhError, match="not a BVH file"):
        parse_bvh("hello")


def test_missing_file_is_a_bvh_error(tmp_path):
    with pytest.raises(BvhError, match="cannot read"):
        read_bvh_data(tmp_path / "nope.bvh")


def test_zero_rotation_is_the_rest_pose():
    clip = random_clip(frames=1)
    rest = clip.replace(channels=np.zeros_like(clip.channels),
                        root=clip.skeleton.rest_positions[:1].copy())
    back = parse_bvh(bvh_text(rest)).clip
    assert np.allclose(back.positions()[0], clip.skeleton.rest_positions, atol=1e-9)


def test_rotation_semantics_against_a_hand_worked_pose():
    # ZXY channels (90, 0, 0) on Hips rotate +Y (the spine) onto -X
    clip = random_clip(frames=1)
    ch = np.zeros_like(clip.channels)
    ch[0, 0] = [90, 0, 0]
    pose = parse_bvh(bvh_text(clip.replace(channels=ch))).clip
    p = pose.positions()[0]
    spine = p[1] - p[0]
    assert np.allclose(spine, [-0.10, 0, 0], atol=1e-9)
    assert np.allclose(Rotation.from_quat(pose.quats[0, 0]).apply([0, 1, 0]), [-1, 0, 0])


def test_skeleton_not_in_depth_first_order_writes_correct_columns():
    # breadth-first order: Hips, Spine, LeftUpLeg, RightUpLeg, ... (parents still first)
    from nodes.anim import Joint, Skeleton

    base = humanoid17()
    order = sorted(range(len(base)), key=lambda i: (_depth(base, i), i))
    new_index = {old: k for k, old in enumerate(order)}
    joints = []
    for old in order:
        j = base.joints[old]
        joints.append(Joint(**{**j.__dict__, "parent": new_index.get(j.parent, -1),
                               "tip": None if j.tip is None else new_index[j.tip]}))
    skel = Skeleton("bfs", tuple(joints))
    rng = np.random.default_rng(8)
    clip = Clip(skel, 30.0, rng.normal(size=(4, 3)), rng.uniform(-90, 90, (4, len(skel), 3)))
    back = parse_bvh(bvh_text(clip)).clip
    for name in skel.names:
        a, b = skel.index(name), back.skeleton.index(name)
        assert np.abs(back.channels[:, b] - clip.channels[:, a]).max() < 1e-6
    assert np.abs(back.positions()[:, [back.skeleton.index(n) for n in skel.names]]
                  - clip.positions()).max() < 1e-6


def _depth(skel, i: int) -> int:
    d = 0
    while skel.joints[i].parent >= 0:
        i, d = skel.joints[i].parent, d + 1
    return d


def test_a_row_is_written_as_a_format_per_value_would():
    """The motion table's rows are one %-format: the same text as a format per value,
    for signed zeros, tiny and huge values, whole numbers, NaN and the infinities."""
    from nodes.anim.bvh import bvh_numbers

    rng = np.random.default_rng(3)
    special = np.array([-0.0, 0.0, 1e-300, -4e-8, 5e-8, 123456789.123456789, 7, np.inf,
                        -np.inf, np.nan])
    for row in (special, rng.normal(size=57) * 180, np.zeros(0), np.arange(3)):
        assert bvh_numbers(row) == " ".join(f"{float(v):.7f}" for v in row)
