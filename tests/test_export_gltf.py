"""glTF export: Khronos validator, read back with pygltflib, node transforms == our FK."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pygltflib
import pytest
from scipy.spatial.transform import Rotation

from nodes.anim import Clip, humanoid17
from nodes.anim.bvh import read_bvh
from nodes.anim.mannequin import capsules, guess_feet
from nodes.output.export_gltf import (
    continuous_quats,
    figure_mesh,
    link_box,
    skinned_figure,
    write_gltf,
)

ROOT = Path(__file__).resolve().parents[1]
VALIDATOR_JS = Path(__file__).with_name("gltf_validate.js")
# where `npm install --prefix .cache/npm gltf-validator@2.0.0-dev.3.10` puts it (run from the
# repo root); GLTF_VALIDATOR_MODULES overrides (a node_modules folder holding it)
VALIDATOR_MODULES = [Path(p) for p in (os.environ.get("GLTF_VALIDATOR_MODULES"),) if p] + [
    ROOT / ".cache" / "npm" / "node_modules"]
MOCAP = ROOT.parent / "shared" / "data" / "mocap"


def _clip(frames: int = 10, seed: int = 1) -> Clip:
    skel = humanoid17()
    rng = np.random.default_rng(seed)
    root = skel.rest_positions[0] + rng.normal(0, 0.2, (frames, 3))
    return Clip(skel, 25.0, root, rng.uniform(-179, 179, (frames, len(skel), 3)))


def _validate(path: Path) -> dict:
    node = shutil.which("node")
    modules = next((m for m in VALIDATOR_MODULES if (m / "gltf-validator").exists()), None)
    if node is None or modules is None:
        msg = ("glTF validator missing: npm install --prefix .cache/npm "
               "gltf-validator@2.0.0-dev.3.10")
        if os.environ.get("CI"):
            pytest.fail(msg)
        pytest.skip(msg)
    run = subprocess.run([node, str(VALIDATOR_JS), str(path), str(modules)], capture_output=True,
                         text=True, timeout=60)
    assert run.returncode in (0, 1), run.stderr
    return json.loads(run.stdout)


def _accessor(gltf: pygltflib.GLTF2, blob: bytes, index: int) -> np.ndarray:
    acc = gltf.accessors[index]
    view = gltf.bufferViews[acc.bufferView]
    dtype = {5126: np.float32, 5121: np.uint8, 5123: np.uint16, 5125: np.uint32}[
        acc.componentType]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc.type]
    start = view.byteOffset + (acc.byteOffset or 0)
    data = np.frombuffer(blob, dtype, acc.count * width, start)
    return data.reshape(acc.count, width)


def _load(path: Path) -> tuple[pygltflib.GLTF2, bytes]:
    gltf = pygltflib.GLTF2().load(str(path))
    if path.suffix == ".glb":
        return gltf, gltf.binary_blob()
    return gltf, (path.parent / gltf.buffers[0].uri).read_bytes()


def _world_positions_from_file(path: Path) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Evaluate the file's node hierarchy at every key time: (F, J, 3), times, names."""
    gltf, blob = _load(path)
    skin = gltf.skins[0]
    anim = gltf.animations[0]
    times = None
    tracks: dict[tuple[int, str], np.ndarray] = {}
    for ch in anim.channels:
        s = anim.samplers[ch.sampler]
        assert s.interpolation == "LINEAR"
        t = _accessor(gltf, blob, s.input)[:, 0]
        times = t if times is None else times
        assert np.array_equal(t, times)
        tracks[(ch.target.node, ch.target.path)] = _accessor(gltf, blob, s.output).astype(float)
    parent = {c: i for i, n in enumerate(gltf.nodes) for c in (n.children or [])}
    F = len(times)
    out = np.zeros((F, len(skin.joints), 3))
    for f in range(F):
        world: dict[int, tuple[Rotation, np.ndarray]] = {}
        for node in sorted(skin.joints):  # parents come first in our files
            n = gltf.nodes[node]
            t = tracks.get((node, "translation"), np.array([n.translation] * F))[f]
            q = tracks.get((node, "rotation"), np.array([n.rotation or [0, 0, 0, 1]] * F))[f]
            r = Rotation.from_quat(q)
            if node in parent and parent[node] in world:
                pr, pt = world[parent[node]]
                world[node] = (pr * r, pt + pr.apply(t))
            else:
                world[node] = (r, np.asarray(t, float))
        for k, node in enumerate(skin.joints):
            out[f, k] = world[node][1]
    return out, times, [gltf.nodes[j].name for j in skin.joints]


@pytest.mark.parametrize("suffix", [".gltf", ".glb"])
def test_validator_reports_no_errors_or_warnings(tmp_path, suffix):
    paths = write_gltf(_clip(), tmp_path / f"fig{suffix}")
    assert [p.suffix for p in paths] == ([".gltf", ".bin"] if suffix == ".gltf" else [".glb"])
    report = _validate(paths[0])
    assert report["issues"]["numErrors"] == 0, report["issues"]["messages"]
    assert report["issues"]["numWarnings"] == 0, report["issues"]["messages"]
    assert report["info"]["animationCount"] == 1 and report["info"]["hasSkins"]
    tris = len(skinned_figure(humanoid17())[4]) // 3
    assert report["info"]["totalTriangleCount"] == tris > 12 * len(humanoid17().links)


def test_validator_catches_a_broken_file(tmp_path):
    # proves the validator check has teeth: a non-unit quaternion is an error
    path = write_gltf(_clip(frames=3), tmp_path / "bad.glb")[0]
    gltf, blob = _load(path)
    acc = gltf.accessors[gltf.animations[0].samplers[0].output]
    off = gltf.bufferViews[acc.bufferView].byteOffset
    blob = bytearray(blob)
    blob[off:off + 16] = np.array([0.5, 0.5, 0.5, 0.9], np.float32).tobytes()
    gltf.set_binary_blob(bytes(blob))
    gltf.save_binary(str(path))
    report = _validate(path)
    assert report["issues"]["numErrors"] >= 1
    assert any("NON_NORMALIZED_QUATERNION" in m["code"] for m in report["issues"]["messages"])


@pytest.mark.parametrize("suffix", [".gltf", ".glb"])
def test_node_transforms_reproduce_our_fk(tmp_path, suffix):
    clip = _clip(frames=15)
    path = write_gltf(clip, tmp_path / f"fk{suffix}")[0]
    pos, times, names = _world_positions_from_file(path)
    assert names == clip.skeleton.names
    assert np.all(np.diff(times) > 0) and times[0] == 0
    assert np.allclose(times, clip.times, atol=1e-6)
    assert np.abs(pos - clip.positions()).max() < 1e-6


def test_cmu_clip_exports_and_reproduces_fk(tmp_path):
    src = MOCAP / "walk_05_01.bvh"
    if not src.exists():
        pytest.skip("mocap data not present")
    skel, clip = read_bvh(src, scale=0.056444)
    clip = clip.replace(root=clip.root[:60], channels=clip.channels[:60])
    path = write_gltf(clip, tmp_path / "walk.glb")[0]
    pos, _, _ = _world_positions_from_file(path)
    assert np.abs(pos - clip.positions()).max() < 1e-5  # float32 at 1.5 m from the origin
    assert _validate(path)["issues"]["numErrors"] == 0


def test_skin_binds_the_mesh_at_rest(tmp_path):
    clip = _clip(frames=2)
    gltf, blob = _load(write_gltf(clip, tmp_path / "m.glb")[0])
    skel = clip.skeleton
    ibm = _accessor(gltf, blob, gltf.skins[0].inverseBindMatrices).reshape(-1, 4, 4)
    ibm = np.transpose(ibm, (0, 2, 1))  # column-major in the file
    rest = np.tile(np.eye(4), (len(skel), 1, 1))
    rest[:, :3, 3] = skel.rest_positions
    assert np.allclose(ibm @ rest, np.eye(4), atol=1e-6)
    prim = gltf.meshes[0].primitives[0]
    joints = _accessor(gltf, blob, prim.attributes.JOINTS_0)
    weights = _accessor(gltf, blob, prim.attributes.WEIGHTS_0)
    assert np.allclose(weights.sum(axis=1), 1)
    pos = _accessor(gltf, blob, prim.attributes.POSITION)
    # every vertex lies on a capsule of the joint it is bound to most
    caps = capsules(skel, guess_feet(skel))
    main = joints[np.arange(len(joints)), np.argmax(weights, axis=1)]
    for i in np.unique(main):
        v = pos[main == i].astype(float)
        gap = np.full(len(v), np.inf)
        for c in caps:
            if c.joint != i:
                continue
            a, b = skel.rest_positions[i] + c.a, skel.rest_positions[i] + c.b
            ab = b - a
            t = np.clip((v - a) @ ab / max(ab @ ab, 1e-12), 0, 1)
            d = np.linalg.norm(v - a - t[:, None] * ab, axis=1)
            gap = np.minimum(gap, np.abs(d - c.radius))
        assert gap.max() < 1e-5


def test_box_normals_point_outward_and_winding_agrees():
    p, n, tri = link_box(np.zeros(3), np.array([0.0, 0.4, 0.1]), 0.05)
    assert p.shape == (24, 3) and tri.shape == (36,)
    centre = np.array([0.0, 0.2, 0.05])
    t = p[tri.reshape(-1, 3)]
    face_n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    outward = t.mean(axis=1) - centre
    assert np.all(np.sum(face_n * outward, axis=1) > 0)
    assert np.all(np.sum(n.reshape(-1, 4, 3)[:, 0] * (p.reshape(-1, 4, 3).mean(1) - centre),
                         axis=1) > 0)
    pos, _, jnt, idx = figure_mesh(humanoid17())
    assert len(np.unique(jnt)) == len(humanoid17().links) and idx.max() < len(pos)


def test_quaternions_are_unit_and_continuous():
    rng = np.random.default_rng(0)
    q = Rotation.random(50, random_state=1).as_quat().reshape(50, 1, 4) * rng.choice([-1, 1],
                                                                                     (50, 1, 1))
    c = continuous_quats(q)
    assert np.allclose(np.linalg.norm(c, axis=-1), 1)
    assert np.all(np.sum(c[1:] * c[:-1], axis=-1) >= 0)
    assert np.allclose(np.abs(np.sum(c * q, axis=-1)), 1)  # same rotations
