"""Skeletons and footage other tools make, as a user brings them: a byte-order mark,
hierarchy-only BVH files, no or zero frame time, inches, a rig exported with a few keyed
bones, joint names no landmark rule knows, a raw video stream without a frame count."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from nodes.anim.bvh import BvhError, parse_bvh, read_bvh_data
from nodes.rotoscope.skeleton import load_skeleton

WALK = Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap" / "walk_05_01.bvh"
needs_walk = pytest.mark.skipif(not WALK.exists(), reason="shared CMU data not present")


def _split() -> tuple[str, list[str]]:
    hier, motion = WALK.read_text().split("MOTION")
    return hier, motion.strip().splitlines()


@needs_walk
def test_a_byte_order_mark_is_skipped() -> None:
    a = parse_bvh("\ufeff" + WALK.read_text(), scale="auto")
    b = parse_bvh(WALK.read_text(), scale="auto")
    assert a.skeleton.names == b.skeleton.names and np.array_equal(a.clip.channels,
                                                                   b.clip.channels)


@needs_walk
@pytest.mark.parametrize("motion", [
    "",  # hierarchy only
    "MOTION\nFrames: 0\nFrame Time: 0.0083333\n",
    "MOTION\nFrames: 1\nFrame Time: 0\n{frame}\n",
    "MOTION\nFrames: 1\n{frame}\n",  # no Frame Time line
    "MOTION\nFrames: 1\nFrame Time: -1\n{frame}\n",
])
def test_a_rest_skeleton_without_usable_motion_reads_as_a_skeleton(tmp_path, motion) -> None:
    hier, lines = _split()
    p = tmp_path / "rig.bvh"
    p.write_text(hier + motion.format(frame=lines[2]))
    with pytest.raises(BvhError):  # as motion it is refused ...
        read_bvh_data(p, scale="auto")
    sk, report = load_skeleton("bvh", str(p))  # ... as a skeleton it is the rest pose
    full, _ = load_skeleton("bvh", str(WALK))
    assert sk.names == full.names and report["motion"].startswith("rest skeleton")
    assert np.allclose(sk.offsets, full.offsets)
    # every bone is traced, as for any rest skeleton (CMU's still hip joints too)
    assert {"LHipJoint", "LeftUpLeg", "Head"} <= set(sk.links)


@needs_walk
def test_a_skeleton_in_inches_reads_at_the_same_height() -> None:
    hier, lines = _split()
    k = 0.056444 / 0.0254  # CMU units -> inches
    hier = re.sub(r"OFFSET\s+(\S+)\s+(\S+)\s+(\S+)", lambda m: "OFFSET " + " ".join(
        f"{float(v) * k:.6f}" for v in m.groups()), hier)
    text = hier + "MOTION\nFrames: 1\nFrame Time: 0.0083333\n" + lines[2] + "\n"
    inch = parse_bvh(text, scale="auto")
    cmu = parse_bvh(WALK.read_text(), scale="auto")
    assert inch.unit == "in" and cmu.unit == "cmu"
    assert inch.skeleton.height() == pytest.approx(cmu.skeleton.height(), rel=1e-5)


@needs_walk
def test_a_rig_with_one_bone_keyed_is_a_rest_skeleton_every_bone_traced(tmp_path) -> None:
    """Blender's BVH export of a rig with a test key on one bone: that bone moves, the
    other 157 are still; taking their stillness for mocap's left one link traced."""
    hier, lines = _split()
    rows = [np.array(lines[2].split(), float) for _ in range(10)]
    for i, row in enumerate(rows):
        row[6 + 3 * 2] += 4.0 * i  # one joint's first rotation channel keyed
    p = tmp_path / "rig.bvh"
    p.write_text(hier + "MOTION\nFrames: 10\nFrame Time: 0.0416667\n"
                 + "\n".join(" ".join(f"{v:.6f}" for v in r) for r in rows) + "\n")
    sk, report = load_skeleton("bvh", str(p))
    assert report["motion"].startswith("rest skeleton: only 1 of 30 bones move")
    assert any("only 1 of 30 bones move" in n for n in report["file_notes"])
    assert {"LHipJoint", "LeftShoulder", "Head", "LeftUpLeg"} <= set(sk.links)
    walk, rep = load_skeleton("bvh", str(WALK))  # real mocap still drops its still joints
    assert "LHipJoint" not in walk.links and rep["motion"].startswith("carries motion")


def test_a_skeleton_no_landmark_rule_knows_is_refused_before_detecting(tmp_path) -> None:
    import nodes
    from nodegraph import EvaluationError, Graph, Registry

    p = tmp_path / "bones.bvh"
    p.write_text("HIERARCHY\nROOT Bone\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition "
                 "Zposition Xrotation Yrotation Zrotation\n JOINT Bone.001\n {\n  OFFSET 0 "
                 "100 0\n  CHANNELS 3 Xrotation Yrotation Zrotation\n  End Site\n  {\n   "
                 "OFFSET 0 70 0\n  }\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.04\n"
                 + "0 " * 9 + "\n")
    reg = Registry()
    nodes.register(reg)
    g = Graph(reg)
    s = g.add_node("rotoscope.skeleton", params={"source": "bvh", "file": str(p)})
    videos = Path(__file__).resolve().parents[1] / "graphs" / "data" / "real" / "cam*.mp4"
    d = g.add_node("rotoscope.detect_pose", params={"videos": str(videos)})
    g.connect(f"{s}.skeleton", f"{d}.skeleton")
    with pytest.raises(EvaluationError, match=r"no link of the skeleton 'bones' maps to a "
                                              r"detected landmark.*Bone, Bone\.001.*`map`"):
        g.evaluate(f"{d}.report")


def test_a_raw_stream_without_a_frame_count_is_counted(tmp_path) -> None:
    import cv2

    from nodes.rotoscope.video_source import open_source

    p = tmp_path / "take.mjpeg"
    vw = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"MJPG"), 24, (64, 48))
    if not vw.isOpened():
        pytest.skip("this OpenCV writes no raw MJPEG")
    for i in range(17):
        vw.write(np.full((48, 64, 3), 10 * i, np.uint8))
    vw.release()
    src = open_source(str(p))
    assert src.n_frames == 17 and "frames_counted" in src.info()
    assert src.frame(16).shape == (48, 64, 3)


def _character(tmp_path: Path) -> Path:
    from nodes.anim.motion import Clip
    from nodes.anim.skeleton import humanoid17
    from nodes.output.export_gltf import write_gltf

    sk = humanoid17()
    clip = Clip(sk, 24.0, np.zeros((1, 3)) + [0, 0.95, 0], np.zeros((1, len(sk), 3)))
    write_gltf(clip, tmp_path / "figure.glb")
    return tmp_path / "figure.glb"


def test_a_joint_the_spec_forbids_is_named_and_a_broken_prop_costs_nothing(tmp_path) -> None:
    import pygltflib

    from nodes.anim.gltf_rig import GltfRigError, read_gltf_rig

    src = _character(tmp_path)
    good = read_gltf_rig(src)
    g = pygltflib.GLTF2().load(str(src))
    g.nodes.append(pygltflib.Node(name="hidden prop", rotation=[0, 0, 0, 0]))
    g.scenes[0].nodes.append(len(g.nodes) - 1)
    g.save(str(tmp_path / "prop.glb"))
    assert read_gltf_rig(tmp_path / "prop.glb").skeleton.names == good.skeleton.names
    joint = g.skins[0].joints[3]
    g.nodes[joint].rotation = [0.0, 0.0, 0.0, 0.0]
    g.save(str(tmp_path / "zero.glb"))
    name = g.nodes[joint].name
    with pytest.raises(GltfRigError, match=rf"joint '{name}'.*not a unit quaternion"):
        read_gltf_rig(tmp_path / "zero.glb")
    g.nodes[joint].rotation = None
    g.nodes[g.skins[0].joints[0]].scale = [0.0, 0.0, 0.0]
    g.save(str(tmp_path / "flat.glb"))
    with pytest.raises(GltfRigError, match="zero scale"):
        read_gltf_rig(tmp_path / "flat.glb")


def test_a_device_or_a_device_buffer_as_a_gltf_is_refused_not_read(tmp_path) -> None:
    import pygltflib

    from nodes.anim.gltf_rig import GltfRigError, animate_rig_files, read_gltf_rig

    with pytest.raises(GltfRigError, match="not a regular file"):
        read_gltf_rig("/dev/zero")  # pygltflib would read it for ever
    src = _character(tmp_path)
    g = pygltflib.GLTF2().load(str(src))
    g.convert_buffers(pygltflib.BufferFormat.BINFILE)
    g.save(str(tmp_path / "ext.gltf"))
    g = pygltflib.GLTF2().load(str(tmp_path / "ext.gltf"))
    g.buffers[0].uri = "/dev/zero"
    g.save(str(tmp_path / "hostile.gltf"))
    rig = read_gltf_rig(tmp_path / "hostile.gltf")  # the skeleton needs no buffer
    from nodes.anim.motion import Clip

    clip = Clip(rig.skeleton, 24.0, np.zeros((2, 3)), np.zeros((2, len(rig.skeleton), 3)))
    with pytest.raises(GltfRigError, match="not a regular file"):
        animate_rig_files(tmp_path / "hostile.gltf", clip, tmp_path / "out.glb")


def test_joints_beside_the_body_are_left_out_and_the_export_keeps_them(tmp_path) -> None:
    """IK targets and poles exported with the skin form trees of their own: the largest
    tree is the figure, the others are named and kept at rest; a broken prop node does not
    stop the export."""
    import pygltflib

    from nodes.anim.gltf_rig import animate_rig_files, read_gltf_rig
    from nodes.anim.motion import Clip

    src = _character(tmp_path)
    good = read_gltf_rig(src)
    g = pygltflib.GLTF2().load(str(src))
    for name in ("hand_ik.L", "hand_ik.R"):
        g.nodes.append(pygltflib.Node(name=name, translation=[0.5, 1.0, 0.0]))
        g.skins[0].joints.append(len(g.nodes) - 1)
        g.scenes[0].nodes.append(len(g.nodes) - 1)
    g.nodes.append(pygltflib.Node(name="prop", rotation=[0, 0, 0, 0]))
    g.scenes[0].nodes.append(len(g.nodes) - 1)
    g.save(str(tmp_path / "ik.glb"))
    rig = read_gltf_rig(tmp_path / "ik.glb")
    assert rig.skeleton.names == good.skeleton.names
    assert "3 trees" in rig.report["notes"][0] and "hand_ik.L, hand_ik.R" in rig.report["notes"][0]
    sk, report = load_skeleton("gltf", str(tmp_path / "ik.glb"))
    assert any("left out" in n for n in report["file_notes"])
    clip = Clip(rig.skeleton, 24.0, np.zeros((2, 3)) + [0, 0.95, 0],
                np.zeros((2, len(rig.skeleton), 3)))
    files = animate_rig_files(tmp_path / "ik.glb", clip, tmp_path / "out.glb")
    assert list(files) == [tmp_path / "out.glb"]


@needs_walk
def test_a_file_under_the_other_source_is_named_for_what_it_is(tmp_path) -> None:
    import nodes
    from nodegraph import EvaluationError, Graph, Registry

    reg = Registry()
    nodes.register(reg)
    g = Graph(reg)
    s = g.add_node("rotoscope.skeleton", params={"source": "gltf", "file": str(WALK)})
    with pytest.raises(EvaluationError, match="the file is BVH: set source to bvh"):
        g.evaluate()
    g.set_param(s, "source", "bvh")
    g.set_param(s, "file", str(_character(tmp_path)))
    with pytest.raises(EvaluationError, match="the file is glTF: set source to gltf"):
        g.evaluate()


def _exported(skel, clip, seed: int = 0, zero_offsets: bool = False, eol: str = "\r\n",
              end_site: str = "End Site", frames_line: str = "Frames: {n}") -> str:
    """The clip as an exporter that keys every joint writes it (Rokoko, Xsens, MotionBuilder
    with translation on all joints): six channels per joint, positions first, each joint's
    rotation channels in its own random order; tab indents, odd spaces and blank lines,
    CRLF. `zero_offsets`: OFFSET 0 0 0 below the root, the bone lengths only in the
    (constant) position channels."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    orders = ["".join(rng.permutation(list("XYZ"))) for _ in skel.joints]
    children: dict[int, list[int]] = {}
    for j, jt in enumerate(skel.joints):
        children.setdefault(jt.parent, []).append(j)
    lines = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        jt, pad = skel.joints[j], "\t" * depth
        off = np.zeros(3) if zero_offsets and j else np.array(jt.offset) * 100
        lines.append(f"{pad}{'ROOT' if j == 0 else 'JOINT'}  {jt.name}   ")
        lines.append(pad + "{")
        lines.append(f"{pad}\tOFFSET\t{off[0]:.6f}  {off[1]:.6f}\t{off[2]:.6f}")
        rot = " ".join(f"{a}rotation" for a in orders[j])
        lines.append(f"{pad}\tCHANNELS 6 Xposition Yposition Zposition {rot}")
        for c in children.get(j, []):
            emit(c, depth + 1)
        if not children.get(j):
            end = np.array(jt.end_site if jt.end_site is not None else (0, 0.05, 0)) * 100
            lines.extend([f"{pad}\t{end_site}", f"{pad}\t{{", f"{pad}\t\tOFFSET "
                          f"{end[0]:.6f} {end[1]:.6f} {end[2]:.6f}", f"{pad}\t}}", ""])
        lines.append(pad + "}")

    emit(0, 0)
    lines += ["MOTION", frames_line.format(n=clip.n_frames), f"Frame Time:\t{1 / clip.fps:.7f}"]
    for f in range(clip.n_frames):
        row = []
        for j, jt in enumerate(skel.joints):
            pos = clip.root[f] * 100 if j == 0 else np.array(jt.offset) * 100 \
                + rng.normal(0, 1e-5, 3)  # printed digits: constant within 10 µm
            q = Rotation.from_euler(jt.order, clip.channels[f, j], degrees=True)
            row += list(pos) + list(q.as_euler(orders[j], degrees=True))
        lines.append("  ".join(f"{v:.6f}" for v in row) + " ")
    return eol.join(lines) + eol


@needs_walk
@pytest.mark.parametrize("zero_offsets", [False, True])
def test_six_channel_joints_in_any_order_read_as_the_same_motion(tmp_path, zero_offsets) -> None:
    from nodes.anim.bvh import read_bvh

    skel, clip = read_bvh(WALK, scale=0.01, up="Y")
    clip = clip.__class__(skel, clip.fps, clip.root[:40], clip.channels[:40])
    p = tmp_path / "rokoko.bvh"
    p.write_bytes(_exported(skel, clip, zero_offsets=zero_offsets).encode())
    with open(p, newline="") as f:  # the CRLFs as written
        text = f.read()
    assert "\r\n" in text
    auto = parse_bvh(text, scale="auto", up="auto")  # read off the rest pose the channels give
    assert auto.unit == "cmu" and auto.up == "Y"
    data = parse_bvh(text, scale=0.01)
    assert data.skeleton.names == skel.names
    assert np.abs(data.clip.positions() - clip.positions()).max() < 1e-4
    assert not data.translations  # constant position channels are the bones
    sk, report = load_skeleton("bvh", str(p))
    want, _ = load_skeleton("bvh", str(WALK))
    assert sk.links == want.links and report["motion"].startswith("carries motion")
    assert np.isclose(sk.height(), want.height(), rtol=1e-4)
    bvhio = pytest.importorskip("bvhio")
    h = bvhio.readAsHierarchy(str(p))
    layout = h.layout()
    h.loadPose(17)
    theirs = np.array([list(j.PositionWorld) for j, _, _ in layout]) * 0.01
    assert np.abs(theirs - data.clip.positions()[17]).max() < 1e-4


@needs_walk
@pytest.mark.parametrize("end_site, frames_line", [
    ("End\tSite", "Frames:\t{n}"), ("End Site HeadTop_End", "Frames : {n}"),
    ("end site", "FRAMES: {n}"), ("End Site", "Frames:{n}")])
def test_end_sites_and_headers_as_exporters_spell_them(tmp_path, end_site, frames_line) -> None:
    from nodes.anim.bvh import read_bvh

    skel, clip = read_bvh(WALK, scale=0.01, up="Y")
    clip = clip.__class__(skel, clip.fps, clip.root[:5], clip.channels[:5])
    text = _exported(skel, clip, eol="\n", end_site=end_site, frames_line=frames_line)
    data = parse_bvh(text, scale=0.01)
    assert data.clip.n_frames == 5 and np.abs(data.clip.positions()
                                              - clip.positions()).max() < 1e-4


@needs_walk
def test_a_huge_declared_frame_count_keeps_what_is_there(tmp_path) -> None:
    from nodes.anim.bvh import read_bvh

    skel, clip = read_bvh(WALK, scale=0.01, up="Y")
    clip = clip.__class__(skel, clip.fps, clip.root[:3], clip.channels[:3])
    text = _exported(skel, clip, frames_line="Frames: 999999999999")
    data = parse_bvh(text, scale="auto")
    assert data.clip.n_frames == 3
    assert any("'Frames: 999999999999' but only 3 complete frames" in n for n in data.warnings)


def test_a_rigify_metarig_traces_its_neck_and_head_named_as_spine(tmp_path) -> None:
    """Rigify's human metarig, made and exported by Blender (BVH and glTF): no joint is
    named head (the neck and head are spine.004 .. spine.006), yet the spine, neck and the
    head's base are placed on the torso and ears like any rig's, the limbs by name, the
    clavicles (shoulder.L) and face bones left untraced."""
    import subprocess

    from test_blender_import import _blender, _blender_env

    from nodes.rotoscope.landmark_map import link_map

    exe = _blender()
    stem = tmp_path / "metarig"
    run = subprocess.run([exe, "-b", "--factory-startup", "-noaudio", "--python-exit-code",
                          "6", "--python", str(Path(__file__).with_name("blender_rigify.py")),
                          "--", str(stem)], capture_output=True, text=True, timeout=200,
                         env=_blender_env())
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    for source, suffix in (("bvh", ".bvh"), ("gltf", ".glb")):
        sk, _ = load_skeleton(source, str(stem.with_suffix(suffix)))
        links, why = link_map(sk)
        assert len(sk) == 159, source
        assert {f"spine.00{i}" for i in range(1, 6)} | {"spine"} <= set(links), source
        assert links["spine.005"][1] == ["left_ear", "right_ear"], source
        assert [links[n][0] for n in ("upper_arm.L", "forearm.R", "thigh.L", "shin.R")] == \
            ["left_shoulder", "right_elbow", "left_hip", "right_knee"], source
        assert "shoulder.L" in why and "face" not in links, source


@needs_walk
def test_a_bvh_in_a_windows_code_page_keeps_its_accented_names(tmp_path) -> None:
    """A Windows tool writes joint names in its code page (Windows-1252), not UTF-8: the
    names keep their letters (they were replacement characters) and the file is noted."""
    text = WALK.read_text().replace("LeftShoulder", "ÉpauleGauche")
    cp = tmp_path / "walk_fr.bvh"
    cp.write_bytes(text.encode("cp1252"))
    data = read_bvh_data(cp, scale="auto", need_motion=False)
    assert "ÉpauleGauche" in data.skeleton.names
    assert data.warnings[0].startswith("not UTF-8") and "Windows-1252" in data.warnings[0]
    assert not read_bvh_data(WALK, scale="auto").warnings or \
        not read_bvh_data(WALK, scale="auto").warnings[0].startswith("not UTF-8")


def test_a_file_name_in_another_encoding_is_refused_by_name_not_a_crash(tmp_path) -> None:
    """A shoot copied from a Latin-1 machine: its file names are not UTF-8. On the command
    line such a name is refused naming the param; met in a views folder it is refused
    naming the file (OpenCV crashed the process on it, so this runs in a subprocess)."""
    import os
    import subprocess
    import sys

    import cv2

    views = tmp_path / "views"
    views.mkdir()
    name = os.fsdecode(b"cam\xe901.avi")  # the bytes as the disk holds them
    vw = cv2.VideoWriter(str(tmp_path / "cam01.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 24,
                         (32, 24))
    for _ in range(3):
        vw.write(np.zeros((24, 32, 3), np.uint8))
    vw.release()
    os.rename(tmp_path / "cam01.avi", os.path.join(os.fsencode(views), os.fsencode(name)))
    code = ("import sys\nfrom nodes.rotoscope.view_files import video_paths\n"
            "from nodes.rotoscope.video_source import open_source\n"
            "for p in (sys.argv[1], sys.argv[2]):\n"
            "    try:\n        open_source(p) if p.endswith('.avi') else video_paths(p)\n"
            "    except Exception as exc:\n        print(type(exc).__name__, exc)\n")
    root = Path(__file__).resolve().parents[1]
    run = subprocess.run([sys.executable, "-c", code, str(views),
                          os.path.join(str(views), name)], capture_output=True, text=True,
                         timeout=60, cwd=root, env={**os.environ, "PYTHONPATH": str(root)})
    assert run.returncode == 0, run.stderr[-2000:]
    lines = run.stdout.splitlines()
    assert len(lines) == 2 and all("file name is not UTF-8 (byte(s) e9 at position" in ln
                                   and "convmv" in ln for ln in lines)
    assert lines[0].startswith("NodeError videos: ")
    from nodegraph import Param, ParamError
    from nodegraph.params import coerce

    with pytest.raises(ParamError, match=r"file: .* is not UTF-8 text \(byte\(s\) e9 at "
                                         r"position 3.*rename the file"):
        coerce(Param("file", "path", ""), os.fsdecode(b"caf\xe9.bvh"), from_text=True)


def test_a_gltf_hierarchy_merged_wrong_is_named_node_by_node(tmp_path) -> None:
    """A character Blender exported, then edited as a merge tool or a hand edit leaves it:
    a node with two parents, a node its own child, a child the file lacks, a loop through
    the scene's root. Each is refused naming the file and the nodes (were 'node 21 has two
    parents or is out of range' without the file, whatever the fault)."""
    import subprocess

    from pygltflib import GLTF2
    from test_blender_import import _blender, _blender_env

    from nodes.anim.gltf_rig import GltfRigError, read_gltf_rig

    char = tmp_path / "character.glb"
    run = subprocess.run([_blender(), "-b", "--factory-startup", "-noaudio",
                          "--python-exit-code", "6", "--python",
                          str(Path(__file__).with_name("blender_make_character.py")), "--",
                          str(char)], capture_output=True, text=True, timeout=200,
                         env=_blender_env())
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    read_gltf_rig(char)

    def broken(name: str, edit) -> Path:
        g = GLTF2().load(str(char))
        edit(g, g.skins[0].joints)
        g.save(str(tmp_path / name))
        return tmp_path / name

    def add_child(g, parent: int, child: int) -> None:
        g.nodes[parent].children = list(g.nodes[parent].children or []) + [child]

    top = GLTF2().load(str(char)).scenes[0].nodes[0]
    cases = {
        "two_parents.glb": (lambda g, j: add_child(g, j[1], j[-1]),
                            r"lists node \d+ \('[\w.]+'\) as a child, which is already "
                            r"node \d+ \('[\w.]+'\)'s: a node has one parent"),
        "own_child.glb": (lambda g, j: add_child(g, j[3], j[3]), r"lists itself as a child"),
        "missing.glb": (lambda g, j: add_child(g, j[1], 999), r"lists child 999, which the "
                                                              r"file does not have"),
        "loop.glb": (lambda g, j: add_child(g, j[-1], top), r"the node hierarchy has a loop: "
                                                            r"node \d+ \('[\w.]+'\) -> node"),
    }
    for name, (edit, said) in cases.items():
        path = broken(name, edit)
        with pytest.raises(GltfRigError, match=re.escape(str(path)) + ": .*" + said):
            read_gltf_rig(path)


@needs_walk
@pytest.mark.parametrize("empty", ["End Site { }", "End Site\n{\n}", "End Site {}"])
def test_an_end_site_without_an_offset_reads_as_a_zero_one_with_a_note(tmp_path, empty) -> None:
    # some exporters write "End Site { }": the tip is placed as for a joint without one
    from nodes.anim.bvh import read_bvh

    skel, clip = read_bvh(WALK, scale=0.01, up="Y")
    clip = clip.__class__(skel, clip.fps, clip.root[:5], clip.channels[:5])
    text = _exported(skel, clip, eol="\n")
    bare = re.sub(r"End Site\n\s*\{\n\s*OFFSET [^\n]*\n\s*\}", empty, text)
    ends = text.count("End Site")
    assert bare.count("OFFSET") == text.count("OFFSET") - ends
    data = parse_bvh(bare, scale=0.01)
    assert data.skeleton.names == skel.names
    assert np.abs(data.clip.positions() - clip.positions()).max() < 1e-4
    assert all(j.end_site is None for j in data.skeleton.joints)
    said = [n for n in data.warnings if "End Site has no OFFSET" in n]
    assert len(said) == ends and "read as a zero offset" in said[0]
    p = tmp_path / "bare_ends.bvh"
    p.write_text(bare)
    sk, _ = load_skeleton("bvh", str(p))
    assert sk.names == load_skeleton("bvh", str(WALK))[0].names


@pytest.mark.parametrize("twist_first", [False, True])
def test_twist_bones_on_the_arm_are_never_its_tip(tmp_path, twist_first) -> None:
    """A 3ds Max Biped's UpArmTwist and ForeTwist sit on the bone, straight on like the
    next joint: which of the two became the upper arm's tip was rounding (the right arm's
    twist, here), halving the bone, and the torso lost its landmarks with it (pelvis to
    neck untraced). The limb's next joint is the tip on both sides, in either order."""
    from skeleton_files import biped_bvh

    from nodes.rotoscope.landmark_map import link_map

    p = tmp_path / "biped.bvh"
    p.write_text(biped_bvh(twist_first))
    sk, report = load_skeleton("bvh", str(p))
    tips = report["link_map"]
    for s in "LR":
        assert tips[f"Bip01 {s} UpperArm"] == f"Bip01 {s} Forearm"
        assert tips[f"Bip01 {s} Forearm"] == f"Bip01 {s} Hand"
        assert tips[f"Bip01 {s} Hand"] == f"Bip01 {s} Finger2"  # the middle finger
    assert report["up"]["file_axis"] == "Z" and report["unit"]["name"] == "in", report
    links, _ = link_map(sk, {})
    assert {"Bip01 Pelvis", "Bip01 Spine", "Bip01 Neck", "Bip01 R UpperArm",
            "Bip01 R Forearm", "Bip01 L UpperArm"} <= set(links)
