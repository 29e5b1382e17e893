"""The user's rig in, the user's character out: a glTF skin read as a skeleton, the
motion written back onto that same file (mesh, skin weights, materials kept), checked
from the file alone, by the Khronos validator and by Blender."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
from gltf_skinning import load, node_matrices, skinned_vertices
from skeleton_files import noiseless_segments, random_quats, rig_glb
from test_blender_import import _blender, _blender_env
from test_export_gltf import _validate

from nodes.anim import Clip
from nodes.anim.gltf_rig import GltfRigError, animate_rig_files, read_gltf_rig
from nodes.rotoscope.analytic_solve import solve_keys
from nodes.rotoscope.skeleton import load_skeleton

FPS = 24.0


@pytest.fixture
def rig(tmp_path):
    path = tmp_path / "character.glb"
    rig_glb(path)
    return path


def _motion(sk, K: int = 6, seed: int = 3) -> Clip:
    quats = random_quats(sk, K, seed, 40.0)
    root = sk.rest_positions[0] + np.random.default_rng(seed).normal(0, 0.2, (K, 3))
    return Clip.from_quats(sk, FPS, root, quats)


def _write(rig_path, clip, out):
    for p, data in animate_rig_files(rig_path, clip, out).items():
        p.write_bytes(data)
    return out


def test_skeleton_from_the_skin_stands_as_in_the_file(rig) -> None:
    r = read_gltf_rig(rig)
    sk, report = load_skeleton("gltf", str(rig))
    assert sk.names[0] == "hips" and len(sk) == 19 and report["gltf"]["bones_along_y"]
    assert np.abs(sk.rest_positions - r.rest_world[list(r.joint_nodes)][:, :3, 3]).max() < 1e-6
    # leaves (head, hands, toes) get end sites along their bones: every bone is a link
    assert set(sk.links) == set(sk.names)
    assert report["link_map"]["chest"] == "neck" and report["link_map"]["hips"] == "spine"
    half_neck = 0.5 * np.linalg.norm(sk.offsets[sk.index("head")])
    assert abs(sk.rest_tips[sk.index("head"), 1] - 1.6 - half_neck) < 1e-6  # straight up


def test_motion_onto_the_rig_matches_our_fk_and_keeps_the_character(rig, tmp_path) -> None:
    sk, _ = load_skeleton("gltf", str(rig))
    clip = _motion(sk)
    out = _write(rig, clip, tmp_path / "animated.glb")
    src, _ = load(rig)
    gltf, blob = load(out)
    assert len(gltf.meshes) == len(src.meshes) and len(gltf.meshes[0].primitives) == 2
    assert [m.name for m in gltf.materials] == ["skin", "cloth"]
    assert gltf.skins[0].joints == src.skins[0].joints and len(gltf.animations) == 1
    _, world = node_matrices(gltf, blob)
    joints = list(read_gltf_rig(rig).joint_nodes)
    assert np.abs(world[:, joints][..., :3, 3] - clip.positions()).max() < 1e-6
    verts = skinned_vertices(out)
    assert np.abs(verts[1] - verts[0]).max() > 0.05  # the mesh deforms
    report = _validate(out)
    assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0


def test_solved_motion_goes_back_onto_the_rig_exactly(rig, tmp_path) -> None:
    sk, _ = load_skeleton("gltf", str(rig))
    truth = _motion(sk, K=4, seed=5)
    poses = solve_keys(sk, noiseless_segments(sk, truth.root, truth.quats), aim="tip")
    solved = Clip.from_quats(sk, FPS, np.array([p.root for p in poses]),
                             np.array([p.quats for p in poses]))
    out = _write(rig, solved, tmp_path / "solved.gltf")
    assert out.with_suffix(".bin").exists()
    gltf, blob = load(out)
    _, world = node_matrices(gltf, blob)
    joints = list(read_gltf_rig(rig).joint_nodes)
    assert np.abs(world[:, joints][..., :3, 3] - truth.positions()).max() < 1e-6


def test_other_skeletons_motion_is_refused(rig, tmp_path) -> None:
    from nodes.anim import humanoid17

    clip = Clip(humanoid17(), FPS, np.zeros((2, 3)), np.zeros((2, 17, 3)))
    with pytest.raises(GltfRigError, match="not this file's rig"):
        animate_rig_files(rig, clip, tmp_path / "x.glb")
    (tmp_path / "broken.glb").write_bytes(b"glTF nonsense")
    with pytest.raises(GltfRigError, match="not a readable glTF"):
        read_gltf_rig(tmp_path / "broken.glb")


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_blender_imports_the_animated_character(rig, tmp_path) -> None:
    exe = _blender()
    sk, _ = load_skeleton("gltf", str(rig))
    clip = _motion(sk, K=5)
    out = _write(rig, clip, tmp_path / "animated.glb")
    res = tmp_path / "blender.json"
    script = __import__("pathlib").Path(__file__).with_name("blender_rig.py")
    run = subprocess.run([exe, "-b", "--factory-startup", "-noaudio", "--python-exit-code",
                          "6", "--python", str(script), "--", str(res), str(int(FPS)),
                          str(clip.n_frames), str(out)], capture_output=True, text=True,
                         timeout=100, env=_blender_env())
    assert run.returncode == 0 and res.exists(), run.stdout[-2000:] + run.stderr[-2000:]
    got = json.loads(res.read_text())
    heads = np.array([got["heads"][n] for n in sk.names]).transpose(1, 0, 2)
    heads = np.stack([heads[..., 0], heads[..., 2], -heads[..., 1]], axis=-1)  # Z-up -> Y-up
    assert np.abs(heads - clip.positions()).max() < 1e-4
    verts = np.array(got["verts"])
    assert np.abs(verts[1] - verts[0]).max() > 0.05  # Blender's mesh deforms with it
    assert {"skin", "cloth"} <= set(got["materials"])


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_a_character_made_in_blender_round_trips(tmp_path) -> None:
    """A character built and exported by Blender itself: its skin read, noiseless traces
    solved on it, the motion written onto its file, and Blender's import of that file
    puts every bone head where our FK does; the file gains no validator issue."""
    from pathlib import Path

    exe = _blender()
    here = Path(__file__).parent
    char = tmp_path / "character.glb"
    run = subprocess.run([exe, "-b", "--factory-startup", "-noaudio", "--python-exit-code",
                          "6", "--python", str(here / "blender_make_character.py"), "--",
                          str(char)], capture_output=True, text=True, timeout=100,
                         env=_blender_env())
    assert run.returncode == 0 and char.exists(), run.stdout[-2000:] + run.stderr[-2000:]
    sk, report = load_skeleton("gltf", str(char))
    assert len(sk) == 14 and report["gltf"]["bones_along_y"] and sk.names[0] == "pelvis"
    assert abs(sk.rest_positions[sk.index("head"), 1] - 1.5) < 1e-5  # Z-up became Y-up
    truth = _motion(sk, K=5, seed=8)
    poses = solve_keys(sk, noiseless_segments(sk, truth.root, truth.quats), aim="tip")
    clip = Clip.from_quats(sk, FPS, np.array([p.root for p in poses]),
                           np.array([p.quats for p in poses]))
    out = _write(char, clip, tmp_path / "animated.glb")
    codes = lambda r: sorted(m["code"] for m in r["issues"]["messages"])  # noqa: E731
    assert codes(_validate(out)) == codes(_validate(char))
    res = tmp_path / "blender.json"
    run = subprocess.run([exe, "-b", "--factory-startup", "-noaudio", "--python-exit-code",
                          "6", "--python", str(here / "blender_rig.py"), "--", str(res),
                          str(int(FPS)), str(clip.n_frames), str(out)], capture_output=True,
                         text=True, timeout=100, env=_blender_env())
    assert run.returncode == 0 and res.exists(), run.stdout[-2000:] + run.stderr[-2000:]
    got = json.loads(res.read_text())
    heads = np.array([got["heads"][n] for n in sk.names]).transpose(1, 0, 2)
    heads = np.stack([heads[..., 0], heads[..., 2], -heads[..., 1]], axis=-1)
    assert np.abs(heads - truth.positions()).max() < 1e-4
    verts = np.array(got["verts"])
    assert np.abs(verts[1] - verts[0]).max() > 0.05 and "Skin" in got["materials"]


def _centimetre_armature(src, out) -> None:
    """The same character as Blender exports a rig imported from FBX: the `Armature` node
    scaled by 0.01, every joint's translation in centimetres, the inverse bind matrices
    and the mesh's vertices unchanged in the world."""
    import pygltflib

    g = pygltflib.GLTF2().load(str(src))
    arm = next(i for i, n in enumerate(g.nodes) if n.name == "Armature")
    g.nodes[arm].scale = [0.01, 0.01, 0.01]
    joints = set(g.skins[0].joints)
    for j in joints:
        n = g.nodes[j]
        if n.translation is not None:
            n.translation = [100.0 * v for v in n.translation]
    # the bind matrices are the joints' world inverses: the world gained the 0.01
    gltf, blob = load(src)
    acc = gltf.accessors[g.skins[0].inverseBindMatrices]
    view = gltf.bufferViews[acc.bufferView]
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    ibm = np.frombuffer(blob, np.float32, 16 * acc.count, start).reshape(-1, 4, 4).copy()
    ibm[:, :, :3] *= 100.0  # column-major: inv(W S) = inv(S) inv(W), S the 0.01 of the joint
    data = bytearray(g.binary_blob())
    data[start:start + ibm.nbytes] = ibm.astype(np.float32).tobytes()
    g.set_binary_blob(bytes(data))
    g.save(str(out))


def test_an_armature_in_centimetres_reads_and_animates_in_metres(rig, tmp_path) -> None:
    cm = tmp_path / "cm.glb"
    _centimetre_armature(rig, cm)
    sk, report = load_skeleton("gltf", str(cm))
    want, _ = load_skeleton("gltf", str(rig))
    assert sk.names == want.names and set(sk.links) == set(want.links)
    assert np.abs(sk.rest_positions - want.rest_positions).max() < 1e-5
    assert np.abs(sk.rest_tips - want.rest_tips).max() < 1e-5
    clip = _motion(sk)
    out = _write(cm, clip, tmp_path / "animated.glb")
    gltf, blob = load(out)
    _, world = node_matrices(gltf, blob)
    joints = list(read_gltf_rig(cm).joint_nodes)
    assert np.abs(world[:, joints][..., :3, 3] - clip.positions()).max() < 1e-5
    report = _validate(out)
    assert report["issues"]["numErrors"] == 0
