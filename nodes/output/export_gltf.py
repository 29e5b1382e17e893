"""glTF 2.0 export: skeleton as a node hierarchy, a skinned mannequin, one animation.

Layout of the file (built with pygltflib):
- one node per joint, named as the joint, translation = its rest offset, rotation at
  rest = identity (zero channels are the rest pose), children as in the skeleton;
- a mesh node (no transform) holding the default mannequin (`nodes.anim.mannequin`): one
  capsule per link, torso, pelvis and head volumes, feet with their sole on the heel-toe
  line; vertices near a joint skinned half to each side, so the body bends as one;
- a skin over all joint nodes, skeleton = the root, inverse bind matrices = the inverse
  of each joint's rest world transform (a pure translation: rest rotations are identity);
- one animation: a rotation channel per joint (unit quaternions, sign kept continuous so
  LINEAR interpolation takes the short way) and a translation channel for the root, all
  sampled at frame / fps seconds (strictly increasing), LINEAR.
+Y up, metres, as glTF wants. `.glb` packs everything in one file; `.gltf` writes a
`.bin` beside it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from nodegraph import Param
from nodes.anim import Clip, Skeleton
from nodes.anim.gltf_container import gltf_container_files

from .common import export_node

GENERATOR = "rotograph"  # asset.generator: how common.py recognises our own files

FLOAT, UBYTE, USHORT, UINT = 5126, 5121, 5123, 5125
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963


class _Packer:
    """Appends arrays to one binary buffer with 4-byte aligned buffer views."""

    def __init__(self, gltf):
        self.gltf = gltf
        self.blob = bytearray()

    def add(self, array: np.ndarray, component: int, kind: str, target: int | None = None,
            with_bounds: bool = False) -> int:
        import pygltflib as g

        data = np.ascontiguousarray(array)
        self.blob.extend(b"\0" * (-len(self.blob) % 4))
        view = g.BufferView(buffer=0, byteOffset=len(self.blob), byteLength=data.nbytes,
                            target=target)
        self.blob.extend(data.tobytes())
        self.gltf.bufferViews.append(view)
        acc = g.Accessor(bufferView=len(self.gltf.bufferViews) - 1, componentType=component,
                         count=int(data.shape[0]), type=kind)
        if with_bounds:
            flat = data.reshape(data.shape[0], -1)
            acc.min = [float(v) for v in flat.min(axis=0)]
            acc.max = [float(v) for v in flat.max(axis=0)]
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1


def _frame(direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors perpendicular to `direction` and to each other."""
    d = direction / np.linalg.norm(direction)
    helper = np.array([0.0, 0.0, 1.0]) if abs(d[1]) > 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(d, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(d, u)


def link_box(start: np.ndarray, end: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray,
                                                                         np.ndarray]:
    """A box from `start` to `end`: (24, 3) positions, (24, 3) normals, (36,) indices.

    Four vertices per face so each face has its own flat normal; triangles wind
    counter-clockwise seen from outside."""
    axis = end - start
    u, v = _frame(axis)
    h = width / 2
    positions, normals, indices = [], [], []
    for n, across in ((u, v), (-u, v), (v, u), (-v, u)):  # the four sides along the link
        _quad(positions, normals, indices, start + axis / 2 + n * h, across * h, axis / 2, n)
    d = axis / np.linalg.norm(axis)
    _quad(positions, normals, indices, end, u * h, v * h, d)  # cap at the tip
    _quad(positions, normals, indices, start, v * h, u * h, -d)  # cap at the joint
    return (np.array(positions, np.float32), np.array(normals, np.float32),
            np.array(indices, np.uint32))


def _quad(positions: list, normals: list, indices: list, centre: np.ndarray, ea: np.ndarray,
          eb: np.ndarray, n: np.ndarray) -> None:
    """A rectangle centre ± ea ± eb facing n; winding fixed so its normal is n."""
    base = len(positions)
    corners = [centre - ea - eb, centre + ea - eb, centre + ea + eb, centre - ea + eb]
    if np.dot(np.cross(ea, eb), n) < 0:
        corners = corners[::-1]
    positions.extend(corners)
    normals.extend([n / np.linalg.norm(n)] * 4)
    indices.extend([base, base + 1, base + 2, base, base + 2, base + 3])


def link_width(skeleton: Skeleton) -> float:
    """Box thickness: a fraction of the figure's height, so any unit scale looks right."""
    return max(0.02 * skeleton.height(), 1e-3)


def figure_mesh(skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rest-pose mesh of the whole figure: positions, normals, joint index per vertex,
    triangle indices. A figure with no link at all gets one small cube at the root."""
    rest = skeleton.rest_positions
    width = link_width(skeleton)
    pos, nrm, jnt, idx = [], [], [], []
    count = 0
    tips = skeleton.tip_offsets
    links = [i for i in range(len(skeleton)) if np.linalg.norm(tips[i]) > 1e-9]
    if not links:
        links, tips = [0], np.tile([0.0, width, 0.0], (len(skeleton), 1))
    for i in links:
        p, n, t = link_box(rest[i], rest[i] + tips[i], min(width, np.linalg.norm(tips[i])))
        pos.append(p)
        nrm.append(n)
        jnt.append(np.full(len(p), i))
        idx.append(t + count)
        count += len(p)
    return np.concatenate(pos), np.concatenate(nrm), np.concatenate(jnt), np.concatenate(idx)


def skinned_figure(skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                np.ndarray, np.ndarray]:
    """The default mannequin (`nodes.anim.mannequin`): float32 positions and normals,
    JOINTS_0 / WEIGHTS_0 (N, 4) with up to three joints per vertex blended at the joints,
    triangle indices. A figure with no link gets one small box at the root."""
    from nodes.anim.mannequin import guess_feet, mannequin_mesh

    J = len(skeleton)
    jtype = np.uint8 if J <= 255 else np.uint16
    if not skeleton.links:
        pos, nrm, jnt, idx = figure_mesh(skeleton)
        joints4 = np.zeros((len(pos), 4), jtype)
        joints4[:, 0] = jnt
        weights = np.zeros((len(pos), 4), np.float32)
        weights[:, 0] = 1.0
        return pos, nrm, joints4, weights, idx
    try:
        feet = guess_feet(skeleton)
    except (ValueError, IndexError):
        feet = []
    pos, nrm, jnt, w, idx = mannequin_mesh(skeleton, feet)
    joints4 = np.zeros((len(pos), 4), jtype)
    weights = np.zeros((len(pos), 4), np.float32)
    # one slot per distinct joint; a repeated joint adds its weight to the first slot
    for k in range(3):
        same = np.zeros(len(pos), bool)
        for m in range(k):
            hit = (jnt[:, k] == jnt[:, m]) & ~same
            weights[hit, m] += w[hit, k]
            same |= hit
        joints4[~same, k] = jnt[~same, k]
        weights[~same, k] += w[~same, k]
    weights[np.abs(weights) < 1e-7] = 0.0
    weights /= weights.sum(axis=1, keepdims=True)
    joints4[weights == 0] = 0
    return (pos.astype(np.float32), nrm.astype(np.float32), joints4, weights,
            idx.astype(np.uint32))


def continuous_quats(quats: np.ndarray) -> np.ndarray:
    """(F, J, 4) unit quaternions with each flipped to the hemisphere of the frame before."""
    q = quats / np.linalg.norm(quats, axis=-1, keepdims=True)
    out = q.copy()
    for f in range(1, len(q)):
        flip = np.sum(out[f] * out[f - 1], axis=-1) < 0
        out[f, flip] *= -1
    return out


def gltf_document(clip: Clip, name: str | None = None):
    """(pygltflib.GLTF2, binary buffer bytes) for `clip`; the buffer has no uri yet."""
    import pygltflib as g

    skel = clip.skeleton
    J = len(skel)
    gltf = g.GLTF2(asset=g.Asset(version="2.0", generator=GENERATOR))
    pack = _Packer(gltf)

    for i, j in enumerate(skel.joints):
        gltf.nodes.append(g.Node(name=j.name, translation=[float(v) for v in j.offset],
                                 children=skel.children(i) or None))
    rest = skel.rest_positions
    ibm = np.tile(np.eye(4), (J, 1, 1))
    ibm[:, :3, 3] = -rest
    ibm_acc = pack.add(np.transpose(ibm, (0, 2, 1)).reshape(J, 16).astype(np.float32),
                       FLOAT, "MAT4")  # glTF matrices are column-major
    gltf.skins.append(g.Skin(name=skel.name, joints=list(range(J)), skeleton=0,
                             inverseBindMatrices=ibm_acc))

    pos, nrm, joints4, weights, idx = skinned_figure(skel)
    attrs = g.Attributes(
        POSITION=pack.add(pos, FLOAT, "VEC3", ARRAY_BUFFER, with_bounds=True),
        NORMAL=pack.add(nrm, FLOAT, "VEC3", ARRAY_BUFFER),
        JOINTS_0=pack.add(joints4, UBYTE if J <= 255 else USHORT, "VEC4", ARRAY_BUFFER),
        WEIGHTS_0=pack.add(weights, FLOAT, "VEC4", ARRAY_BUFFER))
    indices = pack.add(idx.astype(np.uint16 if len(pos) < 65535 else np.uint32),
                       USHORT if len(pos) < 65535 else UINT, "SCALAR", ELEMENT_ARRAY_BUFFER)
    gltf.materials.append(g.Material(name="figure", pbrMetallicRoughness=g.PbrMetallicRoughness(
        baseColorFactor=[0.8, 0.55, 0.3, 1.0], metallicFactor=0.0, roughnessFactor=0.8)))
    gltf.meshes.append(g.Mesh(name=f"{skel.name}_links", primitives=[
        g.Primitive(attributes=attrs, indices=indices, material=0)]))
    gltf.nodes.append(g.Node(name=f"{skel.name}_mesh", mesh=0, skin=0))

    times = pack.add(clip.times.astype(np.float32).reshape(-1, 1), FLOAT, "SCALAR",
                     with_bounds=True)
    samplers, channels = [], []
    quats = continuous_quats(clip.quats)
    for i in range(J):
        out = pack.add(quats[:, i].astype(np.float32), FLOAT, "VEC4")
        samplers.append(g.AnimationSampler(input=times, output=out, interpolation="LINEAR"))
        channels.append(g.AnimationChannel(sampler=len(samplers) - 1,
                                           target=g.AnimationChannelTarget(node=i,
                                                                           path="rotation")))
    out = pack.add(clip.root.astype(np.float32), FLOAT, "VEC3")
    samplers.append(g.AnimationSampler(input=times, output=out, interpolation="LINEAR"))
    channels.append(g.AnimationChannel(sampler=len(samplers) - 1,
                                       target=g.AnimationChannelTarget(node=0,
                                                                       path="translation")))
    gltf.animations.append(g.Animation(name=name or skel.name, samplers=samplers,
                                       channels=channels))
    gltf.scenes.append(g.Scene(name=name or skel.name, nodes=[0, J]))
    gltf.scene = 0
    blob = bytes(pack.blob)
    gltf.buffers.append(g.Buffer(byteLength=len(blob)))
    return gltf, blob


def gltf_files(clip: Clip, path: str | Path, name: str | None = None) -> dict[Path, bytes]:
    """What to write for `path`: {path: bytes} for .glb, {path: json, path.bin: buffer}
    for .gltf. Nothing touches the disk."""
    path = Path(path)
    gltf, blob = gltf_document(clip, name)
    return gltf_container_files(gltf, blob, path)


def write_gltf(clip: Clip, path: str | Path, name: str | None = None,
               write: Callable[[Path, bytes], object] | None = None) -> list[Path]:
    """Write `clip` as .glb or .gltf(+.bin) atomically; returns the written paths."""
    from nodegraph.fileio import atomic_write

    write = write or atomic_write
    files = gltf_files(clip, path, name)
    # the .bin first: a .gltf never points at a buffer that is not there yet
    for p in sorted(files, key=lambda p: p.suffix != ".bin"):
        write(p, files[p])
    return list(files)


# --- node ------------------------------------------------------------------------------

def _gltf_render(clip: Clip, path: Path, params: Any) -> dict[Path, bytes]:
    files = gltf_files(clip, path, params["name"] or None)
    # the .bin lands first: a .gltf never points at a buffer that is not there yet
    return dict(sorted(files.items(), key=lambda kv: kv[0].suffix != ".bin"))


EXPORT_GLTF = export_node(
    "output.export_gltf",
    doc="Write the clip as glTF 2.0: joint node hierarchy, skin with inverse bind "
        "matrices, the skinned mannequin (capsules blended at the joints), one LINEAR "
        "animation (root translation, joint rotations). +Y up, metres. .glb, or .gltf "
        "with a .bin beside it.",
    render=_gltf_render, ext=lambda p: "." + p["format"], suffixes=(".glb", ".gltf"),
    files_doc="written paths (.glb, or .gltf and .bin)",
    params=(Param("format", "choice", "glb", choices=("glb", "gltf"),
                  doc="used when the file name has no suffix"),
            Param("name", "str", "", doc="animation / scene name; empty = skeleton name")))


NODE_TYPES = [EXPORT_GLTF]
