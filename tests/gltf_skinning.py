"""Skin a glTF file's mesh from the file alone (no rotograph code): the posed vertices of
every frame, for floor and deformation checks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pygltflib
from scipy.spatial.transform import Rotation


def _accessor(gltf, blob: bytes, index: int) -> np.ndarray:
    acc = gltf.accessors[index]
    view = gltf.bufferViews[acc.bufferView]
    dtype = {5126: np.float32, 5121: np.uint8, 5123: np.uint16, 5125: np.uint32}[
        acc.componentType]
    n = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc.type]
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    stride = view.byteStride or n * np.dtype(dtype).itemsize
    raw = np.frombuffer(blob, np.uint8, count=stride * (acc.count - 1) + n *
                        np.dtype(dtype).itemsize, offset=start)
    rows = [np.frombuffer(raw[k * stride: k * stride + n * np.dtype(dtype).itemsize].tobytes(),
                          dtype) for k in range(acc.count)] if stride != n * np.dtype(
        dtype).itemsize else [np.frombuffer(raw.tobytes(), dtype)]
    return np.concatenate(rows).reshape(acc.count, n)


def load(path: Path):
    gltf = pygltflib.GLTF2().load(str(path))
    blob = gltf.binary_blob() if str(path).endswith(".glb") else \
        (Path(path).parent / gltf.buffers[0].uri).read_bytes()
    return gltf, blob


def _local(node, tracks, f, idx):
    t = tracks.get((idx, "translation"))
    r = tracks.get((idx, "rotation"))
    s = tracks.get((idx, "scale"))
    T = np.asarray(t[f] if t is not None else (node.translation or [0, 0, 0]), float)
    Q = np.asarray(r[f] if r is not None else (node.rotation or [0, 0, 0, 1]), float)
    S = np.asarray(s[f] if s is not None else (node.scale or [1, 1, 1]), float)
    M = np.eye(4)
    M[:3, :3] = Rotation.from_quat(Q).as_matrix() * S
    M[:3, 3] = T
    return M


def node_matrices(gltf, blob, anim_index: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(key times (F,), world matrices (F, nodes, 4, 4)) of every node at the animation's
    key times."""
    anim = gltf.animations[anim_index]
    tracks, times = {}, None
    for ch in anim.channels:
        s = anim.samplers[ch.sampler]
        t = _accessor(gltf, blob, s.input)[:, 0]
        times = t if times is None else times
        tracks[(ch.target.node, ch.target.path)] = _accessor(gltf, blob, s.output).astype(float)
    parent = {c: i for i, n in enumerate(gltf.nodes) for c in (n.children or [])}
    order, seen = [], set()

    def visit(i):
        if i in seen:
            return
        if i in parent:
            visit(parent[i])
        seen.add(i)
        order.append(i)

    for i in range(len(gltf.nodes)):
        visit(i)
    F = len(times)
    out = np.zeros((F, len(gltf.nodes), 4, 4))
    for f in range(F):
        for i in order:
            M = _local(gltf.nodes[i], tracks, f, i)
            out[f, i] = out[f, parent[i]] @ M if i in parent else M
    return times, out


def skinned_vertices(path: Path) -> np.ndarray:
    """(F, N, 3) world positions of the first skinned primitive's vertices per key."""
    gltf, blob = load(path)
    mesh_node = next(i for i, n in enumerate(gltf.nodes) if n.mesh is not None and
                     n.skin is not None)
    node = gltf.nodes[mesh_node]
    skin = gltf.skins[node.skin]
    prim = gltf.meshes[node.mesh].primitives[0]
    pos = _accessor(gltf, blob, prim.attributes.POSITION).astype(float)
    joints = _accessor(gltf, blob, prim.attributes.JOINTS_0).astype(int)
    weights = _accessor(gltf, blob, prim.attributes.WEIGHTS_0).astype(float)
    ibm = _accessor(gltf, blob, skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
    _, world = node_matrices(gltf, blob)
    jm = world[:, skin.joints] @ ibm  # (F, nj, 4, 4)
    hom = np.concatenate([pos, np.ones((len(pos), 1))], axis=1)
    out = np.zeros((world.shape[0], len(pos), 3))
    for k in range(4):
        m = jm[:, joints[:, k]]  # (F, N, 4, 4)
        out += weights[None, :, k, None] * np.einsum("fnij,nj->fni", m, hom)[..., :3]
    return out
