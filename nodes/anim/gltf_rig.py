"""The user's own glTF 2.0 character: its skin's joints in as a Skeleton, our motion out
onto that same file (mesh, skin weights and materials kept, an animation added).

Reading (`read_gltf_skeleton`): the joints of one skin (the first, or the one named) form
the skeleton; a joint's parent is its nearest ancestor node that is also a joint. Rest
pose = the file's node transforms (any non-joint ancestors, e.g. Blender's armature
node, included), in world space: a joint's offset is its rest world position less its
parent joint's, so rotograph's zero rotations are the file's rest pose and the figure
stands as it does in the file. glTF is Y-up metres, as rotograph is. glTF has no bone
tails: a leaf joint gets an end site when the file's bones point along their joints'
local +Y (Blender's convention, detected from the joints that have one child), half its
parent bone's length long; otherwise it is no link.

Writing (`animate_rig_files`): for each joint the motion's world rotation Q(t) (a turn
away from the rest pose) is applied to the joint node's rest world rotation, R(t) = Q(t)
· R_rest, and written as the node's local rotation under its (animated) parent; the root
joint's translation follows the motion's root. Other nodes keep their transforms, so
world joint positions are exactly the motion's FK. Everything else in the file (meshes,
skins, materials, textures, other animations) is kept; the binary buffer is extended.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from .gltf_container import gltf_container_files
from .motion import Clip, world_rotations
from .skeleton import Joint, Skeleton, limb_tips

FLOAT = 5126
BONE_AXIS_COS = 0.99


class GltfRigError(ValueError):
    """A glTF file whose skin cannot be read as a skeleton."""


@dataclass(frozen=True, eq=False)
class GltfRig:
    skeleton: Skeleton
    joint_nodes: tuple[int, ...]  # file node index of each skeleton joint
    rest_world: np.ndarray  # (nodes, 4, 4) rest world matrix of every node
    parents: dict[int, int]  # node -> parent node
    report: dict


MAX_GLTF_BYTES = 1024 * 2**20  # a character file and its buffers; /dev/zero is refused


def load_gltf(path: str | Path):
    import pygltflib

    from nodegraph.fileio import UnreadableFile, check_regular

    path = Path(path)
    try:  # pygltflib reads whatever it is given: a device or a pipe would never end
        st = check_regular(path, "glTF file")
    except UnreadableFile as exc:
        raise GltfRigError(str(exc)) from None
    except OSError as exc:
        raise GltfRigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if st.st_size > MAX_GLTF_BYTES:
        raise GltfRigError(f"{path}: {st.st_size / 2**20:.0f} MiB is larger than a glTF "
                           f"character may be ({MAX_GLTF_BYTES / 2**20:.0f} MiB)")
    try:
        gltf = pygltflib.GLTF2().load(str(path))
    except Exception as exc:  # pygltflib raises many kinds on a broken file
        raise GltfRigError(f"{path}: not a readable glTF file ({type(exc).__name__}: {exc})"
                           ) from None
    if gltf is None:
        raise GltfRigError(f"{path}: not a readable glTF file")
    return gltf


def _blob(gltf, path: Path) -> bytes:
    if not gltf.buffers:
        return b""
    uri = gltf.buffers[0].uri
    if uri is None:
        return gltf.binary_blob() or b""
    if uri.startswith("data:"):
        import base64

        return base64.b64decode(uri.split(",", 1)[1])
    from urllib.parse import unquote

    from nodegraph.fileio import UnreadableFile, read_bounded

    try:  # the file names its buffer: a device or a huge file is refused, not read
        return read_bounded(path.parent / unquote(uri), MAX_GLTF_BYTES, "glTF buffer")
    except UnreadableFile as exc:
        raise GltfRigError(str(exc)) from None
    except OSError as exc:
        raise GltfRigError(f"{path}: its buffer {uri!r} cannot be read: "
                           f"{exc.strerror or exc}") from None


def _local_matrix(node, index: int = -1) -> np.ndarray:
    """The node's local transform; a value the spec does not allow (a zero quaternion,
    numbers that are not finite) is a GltfRigError naming the node."""
    where = f"node {index} ({node.name!r})" if node.name else f"node {index}"

    def numbers(value, n: int, what: str) -> np.ndarray:
        try:
            a = np.asarray(value, float).reshape(-1)
        except (TypeError, ValueError):
            a = np.zeros(0)
        if a.size != n or not np.isfinite(a).all():
            raise GltfRigError(f"{where}: its {what} is not {n} finite numbers")
        return a

    M = np.eye(4)
    if node.matrix is not None:
        return numbers(node.matrix, 16, "matrix").reshape(4, 4).T  # column-major
    q = numbers(node.rotation if node.rotation is not None else [0, 0, 0, 1], 4, "rotation")
    if not np.linalg.norm(q) > 1e-6:
        raise GltfRigError(f"{where}: its rotation {q.tolist()} is not a unit quaternion")
    scale = numbers(node.scale if node.scale is not None else [1, 1, 1], 3, "scale")
    M[:3, :3] = Rotation.from_quat(q).as_matrix() * scale
    M[:3, 3] = numbers(node.translation if node.translation is not None else [0, 0, 0], 3,
                       "translation")
    return M


def _node_name(gltf, i: int) -> str:
    return f"node {i} ({gltf.nodes[i].name!r})" if gltf.nodes[i].name else f"node {i}"


def _parents(gltf) -> dict[int, int]:
    """Each node's parent; a child the file lacks or a node with two parents (the spec's
    hierarchy is a forest) is named with what is wrong."""
    out: dict[int, int] = {}
    for i, n in enumerate(gltf.nodes):
        for c in n.children or []:
            if not (isinstance(c, int) and 0 <= c < len(gltf.nodes)):
                raise GltfRigError(f"{_node_name(gltf, i)} lists child {c!r}, which the "
                                   f"file does not have (it has {len(gltf.nodes)} nodes)")
            if c == i:
                raise GltfRigError(f"{_node_name(gltf, i)} lists itself as a child")
            if c in out:
                raise GltfRigError(f"{_node_name(gltf, i)} lists {_node_name(gltf, c)} as "
                                   f"a child, which is already {_node_name(gltf, out[c])}'s:"
                                   " a node has one parent in glTF (is the file hand-edited "
                                   "or merged?)")
            out[c] = i
    return out


def _world(gltf, parents: dict[int, int], bad: dict[int, str] | None = None) -> np.ndarray:
    """(nodes, 4, 4) rest world matrices, without recursion. A node whose transform cannot
    be read gets NaN (so does everything below it) and its reason in `bad`, so a broken
    node outside the skin (a prop, a camera) costs nothing."""
    N = len(gltf.nodes)
    out = np.zeros((N, 4, 4))
    done = np.zeros(N, bool)
    for i in range(N):
        chain = []
        j = i
        while not done[j]:
            chain.append(j)
            if j not in parents:
                break
            j = parents[j]
            if len(chain) > N:
                loop = chain[chain.index(j):] if j in chain else chain
                raise GltfRigError("the node hierarchy has a loop: " + " -> ".join(
                    _node_name(gltf, k) for k in loop[:6]) + (" …" if len(loop) > 6 else ""))
        for k in reversed(chain):
            try:
                local = _local_matrix(gltf.nodes[k], k)
            except GltfRigError as exc:
                local = np.full((4, 4), np.nan)
                if bad is not None:
                    bad[k] = str(exc)
            out[k] = out[parents[k]] @ local if k in parents else local
            done[k] = True
    return out


def _rotation_of(M: np.ndarray) -> np.ndarray:
    """Rotation part of an affine matrix (scale removed by polar decomposition); NaN for a
    node whose transform could not be read (a broken prop: it moves nothing we write)."""
    if not np.isfinite(M[:3, :3]).all():
        return np.full((3, 3), np.nan)
    U, _, Vt = np.linalg.svd(M[:3, :3])
    R = U @ Vt
    if np.linalg.det(R) < 0:
        U[:, -1] *= -1
        R = U @ Vt
    return R


def read_gltf_rig(path: str | Path, skin: str = "") -> GltfRig:
    """The skeleton of a glTF file's skin (see the module doc)."""
    path = Path(path)
    gltf = load_gltf(path)
    if not gltf.skins:
        raise GltfRigError(f"{path}: the file has no skin (no rigged character)")
    if skin:
        named = [s for s in gltf.skins if s.name == skin]
        if not named:
            raise GltfRigError(f"{path}: no skin named {skin!r} (skins: "
                               f"{', '.join(str(s.name) for s in gltf.skins)})")
        sk_def = named[0]
    else:
        sk_def = gltf.skins[0]
    try:
        parents = _parents(gltf)
        bad: dict[int, str] = {}
        world = _world(gltf, parents, bad)
    except GltfRigError as exc:
        raise GltfRigError(f"{path}: {exc}") from None
    joints = list(sk_def.joints)
    if not joints or not all(isinstance(n, int) and 0 <= n < len(gltf.nodes)
                             for n in joints):
        raise GltfRigError(f"{path}: skin {sk_def.name!r} lists no joints or a node the "
                           f"file does not have (it has {len(gltf.nodes)} nodes)")
    for n in joints:
        if not np.isfinite(world[n]).all():  # the reason is at n or an ancestor
            k = n
            while k not in bad and k in parents:
                k = parents[k]
            raise GltfRigError(f"{path}: joint {gltf.nodes[n].name or n!r}: "
                               + bad.get(k, "its transform is not finite"))
        if abs(np.linalg.det(world[n][:3, :3])) < 1e-12:
            raise GltfRigError(f"{path}: joint {gltf.nodes[n].name or n!r} has a zero scale "
                               "(itself or above it): every joint below it sits on one point")
    jset = set(joints)

    def joint_parent(n: int) -> int:
        p = parents.get(n)
        while p is not None and p not in jset:
            p = parents.get(p)
        return -1 if p is None else p

    # order: parents before children (depth first from the roots, iteratively)
    jp = {n: joint_parent(n) for n in joints}
    kids: dict[int, list[int]] = {n: [] for n in joints}
    roots = []
    for n in joints:
        (kids[jp[n]] if jp[n] >= 0 else roots).append(n)
    if not roots:
        raise GltfRigError(f"{path}: the skin's joints have no root joint")
    notes = []
    if len(roots) > 1:  # e.g. IK targets and poles beside the body, exported with the skin
        def tree(r: int) -> list[int]:
            out, todo = [], [r]
            while todo:
                n = todo.pop()
                out.append(n)
                todo.extend(kids[n])
            return out

        trees = sorted((tree(r) for r in roots), key=len, reverse=True)
        if len(trees[0]) == len(trees[1]):
            raise GltfRigError(f"{path}: the skin's joints form {len(roots)} trees of "
                               f"{len(trees[0])} joints each; rotograph needs one root joint")
        rest = [gltf.nodes[n].name or f"joint{n}" for t in trees[1:] for n in t]
        roots = [trees[0][0]]
        notes.append(f"the skin's joints form {len(trees)} trees: the largest "
                     f"({len(trees[0])} joints, root {gltf.nodes[roots[0]].name!r}) is the "
                     f"figure; {len(rest)} joint(s) beside it left out and kept at rest "
                     f"({', '.join(rest[:6])}{' …' if len(rest) > 6 else ''})")
    order, stack = [], [roots[0]]
    while stack:
        n = stack.pop()
        order.append(n)
        stack.extend(reversed(kids[n]))
    index = {n: i for i, n in enumerate(order)}
    pos = world[order, :3, 3]
    offsets = np.array([pos[i] - (pos[index[jp[n]]] if jp[n] >= 0 else 0)
                        for i, n in enumerate(order)])
    offsets[0] = pos[0]
    names, seen = [], set()
    for n in order:
        base = gltf.nodes[n].name or f"joint{n}"
        name, k = base, 2
        while name in seen:
            name, k = f"{base}_{k}", k + 1
        seen.add(name)
        names.append(name)
    parent_idx = np.array([index[jp[n]] if jp[n] >= 0 else -1 for n in order])
    tips = limb_tips(parent_idx, offsets)
    # Blender-style bones along their joint's +Y: leaves get an end site that way
    along, total = 0, 0
    for n in order:
        if len(kids[n]) == 1:
            total += 1
            d = offsets[index[kids[n][0]]]
            y = _rotation_of(world[n]) @ [0.0, 1.0, 0.0]
            along += float(d @ y) > BONE_AXIS_COS * np.linalg.norm(d)
    bones_y = total > 0 and along >= 0.8 * total
    ends: list[tuple[float, float, float] | None] = [None] * len(order)
    if bones_y:
        for i, n in enumerate(order):
            if not kids[n] and parent_idx[i] >= 0:
                length = 0.5 * float(np.linalg.norm(offsets[i]))
                y = _rotation_of(world[n]) @ [0.0, 1.0, 0.0]
                ends[i] = tuple(float(v) for v in y * length)
    jl = tuple(Joint(names[i], int(parent_idx[i]), tuple(float(v) for v in offsets[i]),
                     tip=tips[i], end_site=ends[i]) for i in range(len(order)))
    skel = Skeleton(name=path.stem, joints=jl, unit_scale=1.0)
    report = {"file": str(path), "skin": sk_def.name, "joints": len(order),
              "root": names[0], "bones_along_y": bool(bones_y),
              "leaf_end_sites": "along the joint's +Y, half the parent bone" if bones_y
              else "none (leaf joints are no links)", "notes": notes}
    return GltfRig(skel, tuple(order), world, parents, report)


# --- writing the motion onto the file ------------------------------------------------

def _pad(blob: bytearray) -> None:
    blob.extend(b"\0" * (-len(blob) % 4))


def _add(gltf, blob: bytearray, data: np.ndarray, kind: str, bounds: bool = False) -> int:
    import pygltflib as g

    data = np.ascontiguousarray(data, np.float32)
    _pad(blob)
    gltf.bufferViews.append(g.BufferView(buffer=0, byteOffset=len(blob), byteLength=data.nbytes))
    blob.extend(data.tobytes())
    acc = g.Accessor(bufferView=len(gltf.bufferViews) - 1, componentType=FLOAT,
                     count=int(data.shape[0]), type=kind)
    if bounds:
        flat = data.reshape(data.shape[0], -1)
        acc.min = [float(v) for v in flat.min(axis=0)]
        acc.max = [float(v) for v in flat.max(axis=0)]
    gltf.accessors.append(acc)
    return len(gltf.accessors) - 1


def node_tracks(rig: GltfRig, clip: Clip) -> tuple[dict[int, np.ndarray], np.ndarray]:
    """({joint node: (F, 4) local rotations}, (F, 3) root joint local translation)."""
    sk = rig.skeleton
    names = clip.skeleton.names
    if names != sk.names:
        missing = [n for n in sk.names if n not in clip.skeleton]
        raise GltfRigError(f"the motion's skeleton is not this file's rig (joints missing: "
                           f"{', '.join(missing[:8]) or 'none'}; read the skeleton from the "
                           "same file)")
    F = clip.n_frames
    Q = world_rotations(sk, clip.quats)  # (F, J, 4) turns away from rest, world
    joint_of = {n: i for i, n in enumerate(rig.joint_nodes)}
    N = len(rig.rest_world)
    Rrest = np.array([_rotation_of(m) for m in rig.rest_world])
    # world rotation of every node per frame: joints turned, others ride on their parent
    Rw = np.zeros((F, N, 3, 3))
    done = np.zeros(N, bool)
    order: list[int] = []
    for i in range(N):
        chain, j = [], i
        while not done[j]:
            chain.append(j)
            done[j] = True
            if j not in rig.parents:
                break
            j = rig.parents[j]
        order.extend(reversed(chain))
    local_rest = {n: _rotation_of(np.linalg.inv(rig.rest_world[rig.parents[n]]) @
                                  rig.rest_world[n]) if n in rig.parents else Rrest[n]
                  for n in range(N)}
    Qm = Rotation.from_quat(Q.reshape(-1, 4)).as_matrix().reshape(F, -1, 3, 3)
    for n in order:
        if n in joint_of:
            Rw[:, n] = Qm[:, joint_of[n]] @ Rrest[n]
        elif n in rig.parents:
            Rw[:, n] = Rw[:, rig.parents[n]] @ local_rest[n]
        else:
            Rw[:, n] = Rrest[n]
    tracks = {}
    for n in rig.joint_nodes:
        p = rig.parents.get(n)
        parent = Rw[:, p] if p is not None else np.eye(3)
        local = np.swapaxes(parent, -1, -2) @ Rw[:, n]
        tracks[n] = Rotation.from_matrix(local).as_quat()
    # the root joint's translation: its world position = the motion's root
    root = rig.joint_nodes[0]
    p = rig.parents.get(root)
    if p is None:
        trans = clip.root.copy()
    else:
        # parent world at frame f: its rest matrix with rotation replaced by Rw (a non-joint
        # ancestor above the root joint does not move, so Rw[:, p] is its rest rotation)
        inv = np.linalg.inv(rig.rest_world[p])
        trans = (np.c_[clip.root, np.ones(F)] @ inv.T)[:, :3]
    return tracks, trans


def animate_rig_files(rig_path: str | Path, clip: Clip, out_path: str | Path,
                      name: str = "rotograph", skin: str = "") -> dict[Path, bytes]:
    """{path: bytes} of the rig's file with `clip` added as an animation (.glb, or .gltf
    + a .bin beside it). Nothing touches the disk."""
    import pygltflib as g

    rig_path, out_path = Path(rig_path), Path(out_path)
    rig = read_gltf_rig(rig_path, skin)
    gltf = load_gltf(rig_path)
    blob = bytearray(_blob(gltf, rig_path))
    tracks, trans = node_tracks(rig, clip)
    if not gltf.buffers:
        gltf.buffers.append(g.Buffer(byteLength=0))
    times = _add(gltf, blob, clip.times.reshape(-1, 1), "SCALAR", bounds=True)
    samplers, channels = [], []
    for n, q in tracks.items():
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
        for f in range(1, len(q)):  # the short way between keys
            if q[f] @ q[f - 1] < 0:
                q[f] = -q[f]
        samplers.append(g.AnimationSampler(input=times, output=_add(gltf, blob, q, "VEC4"),
                                           interpolation="LINEAR"))
        target = g.AnimationChannelTarget(node=n, path="rotation")
        channels.append(g.AnimationChannel(sampler=len(samplers) - 1, target=target))
    samplers.append(g.AnimationSampler(input=times, output=_add(gltf, blob, trans, "VEC3"),
                                       interpolation="LINEAR"))
    target = g.AnimationChannelTarget(node=rig.joint_nodes[0], path="translation")
    channels.append(g.AnimationChannel(sampler=len(samplers) - 1, target=target))
    gltf.animations.append(g.Animation(name=name, samplers=samplers, channels=channels))
    _pad(blob)
    gltf.buffers[0].byteLength = len(blob)
    try:
        return gltf_container_files(gltf, blob, out_path)
    except ValueError as e:
        raise GltfRigError(str(e)) from None
