"""Skeleton files other tools write, made in the tests: rest-only BVHs, Blender's Z-up
metres, a CMU ASF-style rig with zero-length rotating joints, a Daz/Poser-style hand."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from nodes.anim import Clip, Pose, Skeleton, forward_kinematics
from nodes.anim.bvh import bvh_text
from nodes.anim.segments import Segments3D


def rest_bvh(skeleton: Skeleton, frames: int = 1, unit: str | float = "cm") -> str:
    """The skeleton as a BVH rest file: `frames` frames of zeros (0 frames -> one)."""
    F = max(frames, 1)
    clip = Clip(skeleton, 30.0, np.tile(skeleton.rest_positions[0], (F, 1)),
                np.zeros((F, len(skeleton), 3)))
    return bvh_text(clip, unit)


def chain_bvh(depth: int) -> str:
    """A straight chain of `depth` joints, 1 unit apart along +Y, with one frame of zeros."""
    lines = ["HIERARCHY", "ROOT j0", "{", "OFFSET 0 0 0",
             "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"]
    for k in range(1, depth):
        lines += [f"JOINT j{k}", "{", "OFFSET 0 1 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    lines += ["End Site", "{", "OFFSET 0 1 0", "}"] + ["}"] * depth
    lines += ["MOTION", "Frames: 1", "Frame Time: 0.04", " ".join(["0"] * (3 + 3 * depth))]
    return "\n".join(lines) + "\n"


def z_up(text: str) -> str:
    """A Y-up BVH's HIERARCHY rewritten as Blender writes it: Z up, figure facing -Y, in
    metres (OFFSETs only; the motion lines are left as they are, so pass a rest file)."""
    out = []
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("OFFSET"):
            x, y, z = (float(v) * 0.01 for v in s.split()[1:])  # cm -> m
            pad = line[: len(line) - len(line.lstrip())]
            line = f"{pad}OFFSET {x:.9f} {-z:.9f} {y:.9f}"
        out.append(line)
    return "\n".join(out) + "\n"


def asf_style() -> Skeleton:
    """A CMU ASF-converted rig: zero-length root, a zero-length `thorax` from which
    lowerneck and both clavicles start, zero-length wrists; Y-up metres."""
    spec = [
        ("root", None, (0, 0.95, 0)), ("lowerback", "root", (0, 0, 0)),
        ("upperback", "lowerback", (0, 0.12, 0.0)), ("thorax", "upperback", (0, 0.12, 0.01)),
        ("lowerneck", "thorax", (0, 0, 0)), ("upperneck", "lowerneck", (0, 0.1, 0.01)),
        ("head", "upperneck", (0, 0.08, 0.0)),
    ]
    for s, x in (("l", 1.0), ("r", -1.0)):
        spec += [
            (f"{s}clavicle", "thorax", (0, 0, 0)),
            (f"{s}humerus", f"{s}clavicle", (0.17 * x, 0.05, -0.01)),
            (f"{s}radius", f"{s}humerus", (0.28 * x, 0, 0)),
            (f"{s}wrist", f"{s}radius", (0.25 * x, 0, 0)),
            (f"{s}hand", f"{s}wrist", (0, 0, 0)),
            (f"{s}fingers", f"{s}hand", (0.09 * x, 0, 0.01)),
            (f"{s}thumb", f"{s}hand", (0.03 * x, -0.01, 0.04)),
            (f"{s}hipjoint", "root", (0, 0, 0)),
            (f"{s}femur", f"{s}hipjoint", (0.09 * x, -0.07, 0.02)),
            (f"{s}tibia", f"{s}femur", (0.0, -0.42, 0)),
            (f"{s}foot", f"{s}tibia", (0.0, -0.41, -0.02)),
            (f"{s}toes", f"{s}foot", (0.0, -0.05, 0.12)),
        ]
    ends = {"head": (0, 0.15, 0.02), "lfingers": (0.06, 0, 0), "rfingers": (-0.06, 0, 0),
            "lthumb": (0.02, 0, 0.03), "rthumb": (-0.02, 0, 0.03),
            "ltoes": (0, 0, 0.05), "rtoes": (0, 0, 0.05)}
    return _build("asf_style", spec, ends)


def daz_hand() -> Skeleton:
    """A Daz/Poser-style forearm and hand: thumb first, then index, middle, ring, pinky
    (the hand's first child is the thumb, 50 degrees off the hand's line)."""
    spec = [("lForeArm", None, (0, 1.4, 0)), ("lHand", "lForeArm", (0.26, 0, 0))]
    fingers = {"lThumb1": (0.025, -0.01, 0.03), "lIndex1": (0.085, 0.0, 0.025),
               "lMid1": (0.09, 0.0, 0.004), "lRing1": (0.085, 0.0, -0.015),
               "lPinky1": (0.075, 0.0, -0.032)}
    ends = {}
    for f, off in fingers.items():
        spec.append((f, "lHand", off))
        spec.append((f[:-1] + "2", f, tuple(0.4 * np.array(off))))
        ends[f[:-1] + "2"] = tuple(0.3 * np.array(off))
    return _build("daz_hand", spec, ends)


def mixamo_hand() -> Skeleton:
    """A Mixamo rig's arm and hand as Blender's glTF I/O exports X Bot: `mixamorig:` names,
    four joints per finger named after the hand (LeftHandIndex1 … LeftHandIndex4, the
    thumb first), the last an end joint."""
    p = "mixamorig:"
    spec = [(p + "LeftForeArm", None, (0, 1.4, 0)), (p + "LeftHand", p + "LeftForeArm",
                                                      (0.26, 0, 0))]
    fingers = {"Thumb": (0.03, -0.01, 0.03), "Index": (0.09, 0.0, 0.025),
               "Middle": (0.095, 0.0, 0.004), "Ring": (0.09, 0.0, -0.015),
               "Pinky": (0.08, 0.0, -0.032)}
    for f, off in fingers.items():
        parent = p + "LeftHand"
        for k in range(1, 5):
            spec.append((f"{p}LeftHand{f}{k}", parent, tuple((0.4 if k > 1 else 1.0)
                                                             * np.array(off))))
            parent = f"{p}LeftHand{f}{k}"
    return _build("mixamo_hand", spec, {})


def _build(name: str, spec, ends) -> Skeleton:
    from nodes.anim import Joint
    from nodes.anim.skeleton import limb_tips

    names = [s[0] for s in spec]
    parents = [names.index(p) if p else -1 for _, p, _ in spec]
    offsets = np.array([o for _, _, o in spec], float)
    tips = limb_tips(np.array(parents), offsets)
    joints = tuple(Joint(n, parents[i], tuple(offsets[i]), tip=tips[i],
                         end_site=ends.get(n)) for i, n in enumerate(names))
    return Skeleton(name, joints)


def random_quats(skeleton: Skeleton, K: int, seed: int, deg: float = 60.0) -> np.ndarray:
    """(K, J, 4) random rotations on every joint (zero-length ones too), up to `deg`."""
    rng = np.random.default_rng(seed)
    rv = rng.normal(size=(K, len(skeleton), 3))
    rv *= np.deg2rad(deg) * rng.uniform(0, 1, (K, len(skeleton), 1)) / \
        np.linalg.norm(rv, axis=-1, keepdims=True)
    return Rotation.from_rotvec(rv.reshape(-1, 3)).as_quat().reshape(K, len(skeleton), 4)


def noiseless_segments(skeleton: Skeleton, roots: np.ndarray, quats: np.ndarray,
                       links: list[str] | None = None) -> list[Segments3D]:
    """Metric 3D segments (joint -> tip) of every traced link, exactly as posed."""
    pos, tips = forward_kinematics(skeleton, roots, quats, with_tips=True)
    links = skeleton.links if links is None else links
    out = []
    for k in range(len(roots)):
        segs = {n: np.array([pos[k, skeleton.index(n)], tips[k, skeleton.index(n)]])
                for n in links}
        out.append(Segments3D(k, "m", segs, {n: 0.0 for n in segs}, {n: 0.0 for n in segs},
                              {}, root=pos[k, 0].copy()))
    return out


def link_direction_errors(skeleton: Skeleton, poses: list[Pose], roots: np.ndarray,
                          quats: np.ndarray) -> np.ndarray:
    """(K, L) degrees between solved and true world link directions."""
    K = len(poses)
    sq = np.array([p.quats for p in poses])
    sr = np.array([p.root for p in poses])
    ja, ta = forward_kinematics(skeleton, sr, sq, with_tips=True)
    jb, tb = forward_kinematics(skeleton, roots, quats, with_tips=True)
    idx = skeleton.link_indices
    a, b = (ta - ja)[:, idx], (tb - jb)[:, idx]
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    assert a.shape[0] == K
    return np.rad2deg(np.arctan2(cross, np.einsum("kli,kli->kl", a, b)))


def rig_glb(path, scale: float = 1.0) -> None:
    """A small rigged character as Blender exports one: an `Armature` node (not a joint)
    holding a hips -> spine -> chest -> neck -> head chain, two arms and two legs with
    feet and toes, every joint's rest rotation turning its local +Y along its bone; a
    skinned mesh (a box per bone, each blended with its parent at the joint end), two
    materials, one texture-free primitive each. Y-up metres."""
    import pygltflib as g

    bones = {  # name: (parent, head position in the world, rest)
        "hips": (None, (0.0, 1.0, 0.0)), "spine": ("hips", (0.0, 1.12, 0.01)),
        "chest": ("spine", (0.0, 1.3, 0.0)), "neck": ("chest", (0.0, 1.5, -0.01)),
        "head": ("neck", (0.0, 1.6, 0.0)),
        "upperarm.L": ("chest", (0.18, 1.45, 0.0)),
        "forearm.L": ("upperarm.L", (0.45, 1.44, -0.02)),
        "hand.L": ("forearm.L", (0.7, 1.44, 0.0)),
        "upperarm.R": ("chest", (-0.18, 1.45, 0.0)),
        "forearm.R": ("upperarm.R", (-0.45, 1.44, -0.02)),
        "hand.R": ("forearm.R", (-0.7, 1.44, 0.0)),
        "thigh.L": ("hips", (0.1, 0.95, 0.0)), "shin.L": ("thigh.L", (0.1, 0.52, 0.02)),
        "foot.L": ("shin.L", (0.1, 0.09, 0.0)), "toe.L": ("foot.L", (0.1, 0.02, 0.12)),
        "thigh.R": ("hips", (-0.1, 0.95, 0.0)), "shin.R": ("thigh.R", (-0.1, 0.52, 0.02)),
        "foot.R": ("shin.R", (-0.1, 0.09, 0.0)), "toe.R": ("foot.R", (-0.1, 0.02, 0.12)),
    }
    names = list(bones)
    heads = {n: np.array(bones[n][1]) for n in names}
    kids = {n: [k for k in names if bones[k][0] == n] for n in names}
    tails = {}
    for n in names:
        if kids[n]:
            tails[n] = np.mean([heads[k] for k in kids[n][:1]], axis=0)
        else:
            par = bones[n][0]
            d = heads[n] - heads[par]
            tails[n] = heads[n] + 0.5 * d if n != "head" else heads[n] + [0, 0.2, 0]
    # rest world rotation: +Y along the bone, roll from the world Z
    rot = {}
    for n in names:
        y = tails[n] - heads[n]
        y /= np.linalg.norm(y)
        z = np.array([0.0, 0.0, 1.0]) if abs(y[2]) < 0.9 else np.array([1.0, 0, 0])
        x = np.cross(y, z)
        x /= np.linalg.norm(x)
        z = np.cross(x, y)
        rot[n] = Rotation.from_matrix(np.stack([x, y, z], axis=1))
    arm_rot = Rotation.from_euler("y", 20, degrees=True)  # the armature turned and moved
    arm_t = np.array([0.3, 0.0, -0.2])
    gltf = g.GLTF2(asset=g.Asset(version="2.0", generator="rotograph test rig"))
    gltf.nodes.append(g.Node(name="Armature", rotation=list(arm_rot.as_quat()),
                             translation=list(arm_t), scale=[scale] * 3, children=[]))
    arm_inv = arm_rot.inv()
    world_r, world_t = {}, {}
    for n in names:
        # the file's world = armature * local; choose locals so the world rest is as built
        wr = arm_rot * rot[n]
        wt = arm_rot.apply(heads[n] * scale) + arm_t
        world_r[n], world_t[n] = wr, wt
    node_of = {n: i + 1 for i, n in enumerate(names)}
    for n in names:
        par = bones[n][0]
        if par is None:
            lr = arm_inv * world_r[n]
            lt = arm_inv.apply(world_t[n] - arm_t) / scale
        else:
            lr = world_r[par].inv() * world_r[n]
            lt = world_r[par].inv().apply(world_t[n] - world_t[par]) / scale
        gltf.nodes.append(g.Node(name=n, rotation=[float(v) for v in lr.as_quat()],
                                 translation=[float(v) for v in lt],
                                 children=[node_of[k] for k in kids[n]] or None))
    gltf.nodes[0].children = [node_of["hips"]]
    # mesh: a box per bone in world rest space, skinned to it (and its parent at the head)
    P, J, W, I = [], [], [], []
    for b, n in enumerate(names):
        a, t = world_t[n], world_r[n].apply([0, np.linalg.norm(tails[n] - heads[n]) * scale, 0]) \
            + world_t[n]
        u = world_r[n].apply([0.03, 0, 0])
        w = world_r[n].apply([0, 0, 0.03])
        base = len(P)
        for s_ in (a, t):
            for du, dw in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                P.append(s_ + du * u + dw * w)
                par = bones[n][0]
                at_head = s_ is a and par is not None
                J.append([b, names.index(par) if at_head else 0, 0, 0])
                W.append([0.5, 0.5, 0, 0] if at_head else [1, 0, 0, 0])
        for q in ((0, 1, 2, 3), (7, 6, 5, 4), (0, 4, 5, 1), (1, 5, 6, 2), (2, 6, 7, 3),
                  (3, 7, 4, 0)):
            I += [base + q[0], base + q[1], base + q[2], base + q[0], base + q[2], base + q[3]]
    P = np.array(P, np.float32)
    blob = bytearray()

    def add(arr, comp, kind, target=None, bounds=False):
        arr = np.ascontiguousarray(arr)
        blob.extend(b"\0" * (-len(blob) % 4))
        gltf.bufferViews.append(g.BufferView(buffer=0, byteOffset=len(blob),
                                             byteLength=arr.nbytes, target=target))
        blob.extend(arr.tobytes())
        acc = g.Accessor(bufferView=len(gltf.bufferViews) - 1, componentType=comp,
                         count=len(arr), type=kind)
        if bounds:
            acc.min = [float(v) for v in arr.min(0)]
            acc.max = [float(v) for v in arr.max(0)]
        gltf.accessors.append(acc)
        return len(gltf.accessors) - 1

    ibm = []
    for n in names:
        M = np.eye(4)
        M[:3, :3] = world_r[n].as_matrix()
        M[:3, 3] = world_t[n]
        ibm.append(np.linalg.inv(M).T.reshape(16))
    attrs = g.Attributes(POSITION=add(P, 5126, "VEC3", 34962, True),
                         JOINTS_0=add(np.array(J, np.uint8), 5121, "VEC4", 34962),
                         WEIGHTS_0=add(np.array(W, np.float32), 5126, "VEC4", 34962))
    idx = np.array(I, np.uint16)
    half = len(idx) // 2 // 3 * 3
    prims = [g.Primitive(attributes=attrs, indices=add(idx[:half], 5123, "SCALAR", 34963),
                         material=0),
             g.Primitive(attributes=attrs, indices=add(idx[half:], 5123, "SCALAR", 34963),
                         material=1)]
    gltf.materials = [g.Material(name="skin", pbrMetallicRoughness=g.PbrMetallicRoughness(
        baseColorFactor=[0.9, 0.7, 0.6, 1.0])), g.Material(name="cloth",
        pbrMetallicRoughness=g.PbrMetallicRoughness(baseColorFactor=[0.2, 0.3, 0.8, 1.0]))]
    gltf.meshes.append(g.Mesh(name="body", primitives=prims))
    gltf.skins.append(g.Skin(name="Armature", joints=[node_of[n] for n in names],
                             inverseBindMatrices=add(np.array(ibm, np.float32), 5126, "MAT4")))
    gltf.nodes.append(g.Node(name="body", mesh=0, skin=0))
    gltf.scenes.append(g.Scene(nodes=[0, len(gltf.nodes) - 1]))
    gltf.scene = 0
    gltf.buffers.append(g.Buffer(byteLength=len(blob)))
    gltf.set_binary_blob(bytes(blob))
    gltf.save_binary(str(path))


def biped_bvh(twist_first: bool = False) -> str:
    """A 3ds Max Biped rest export: Z-up inches facing -Y, `Bip01 L UpperArm`-style names,
    a twist bone on each upper arm and forearm (a child placed on the bone, listed before
    the limb's next joint when `twist_first`; the right upper arm's with a corrective
    child further along), two-bone fingers ending in nubs, a prop on the right hand."""
    joints: list[tuple[str, str | None, tuple[float, float, float]]] = [
        ("Bip01", None, (0, 0, 38.0)), ("Bip01 Pelvis", "Bip01", (0, 0, 0)),
        ("Bip01 Spine", "Bip01 Pelvis", (0, 0, 3.0)), ("Bip01 Spine1", "Bip01 Spine", (0, 0, 5.0)),
        ("Bip01 Spine2", "Bip01 Spine1", (0, 0, 5.0)), ("Bip01 Neck", "Bip01 Spine2", (0, 0, 6.5)),
        ("Bip01 Head", "Bip01 Neck", (0, 0, 3.0))]
    for s, x in (("L", 1.0), ("R", -1.0)):
        arm = [(f"Bip01 {s} Forearm", f"Bip01 {s} UpperArm", (x * 11.0, 0, 0)),
               (f"Bip01 {s} UpArmTwist", f"Bip01 {s} UpperArm", (x * 5.5, 0, 0))]
        fore = [(f"Bip01 {s} Hand", f"Bip01 {s} Forearm", (x * 10.0, 0, 0)),
                (f"Bip01 {s} ForeTwist", f"Bip01 {s} Forearm", (x * 5.0, 0, 0))]
        joints += [(f"Bip01 {s} Clavicle", "Bip01 Neck", (x * 1.0, 0, -1.5)),
                   (f"Bip01 {s} UpperArm", f"Bip01 {s} Clavicle", (x * 5.5, 0, 0))]
        joints += (arm[::-1] if twist_first else arm) + (fore[::-1] if twist_first else fore)
        if s == "R":
            joints.append(("Bip01 R UpArmTwist1", "Bip01 R UpArmTwist", (-2.0, 0, 0)))
        for f in range(5):
            joints += [(f"Bip01 {s} Finger{f}", f"Bip01 {s} Hand", (x * 3.0, -1.0 + 0.5 * f, 0)),
                       (f"Bip01 {s} Finger{f}1", f"Bip01 {s} Finger{f}", (x * 1.2, 0, 0))]
        joints += [(f"Bip01 {s} Thigh", "Bip01 Pelvis", (x * 3.5, 0, 0)),
                   (f"Bip01 {s} Calf", f"Bip01 {s} Thigh", (0, 0, -17.0)),
                   (f"Bip01 {s} Foot", f"Bip01 {s} Calf", (0, 0, -17.0)),
                   (f"Bip01 {s} Toe0", f"Bip01 {s} Foot", (0, -4.5, -3.0))]
    joints.append(("Bip01 Prop1", "Bip01 R Hand", (-2.0, -3.0, 0)))
    kids: dict[str | None, list[str]] = {}
    for name, parent, _ in joints:
        kids.setdefault(parent, []).append(name)
    offset = {name: o for name, _, o in joints}
    ends = {"Bip01 Head": (0, 0, 7.0), "Bip01 L Toe0": (0, -2.0, 0), "Bip01 R Toe0": (0, -2.0, 0)}
    lines = ["HIERARCHY"]

    def emit(name: str, depth: int) -> None:
        pad, o = "\t" * depth, offset[name]
        moves = "6 Xposition Yposition Zposition" if depth == 0 else "3"
        lines.extend([f"{pad}{'ROOT' if depth == 0 else 'JOINT'} {name}", pad + "{",
                      f"{pad}\tOFFSET {o[0]:.4f} {o[1]:.4f} {o[2]:.4f}",
                      f"{pad}\tCHANNELS {moves} Zrotation Xrotation Yrotation"])
        for child in kids.get(name, []):
            emit(child, depth + 1)
        if name not in kids:
            e = ends.get(name, (0, 0, 0))
            lines.extend([f"{pad}\tEnd Site", pad + "\t{",
                          f"{pad}\t\tOFFSET {e[0]:.4f} {e[1]:.4f} {e[2]:.4f}", pad + "\t}"])
        lines.append(pad + "}")

    emit("Bip01", 0)
    values = ["0", "0", "38"] + ["0"] * (3 * len(joints))
    return "\n".join(lines + ["MOTION", "Frames: 1", "Frame Time: 0.0333333",
                              " ".join(values)]) + "\n"


def reference_rooted(text: str, name: str = "reference") -> str:
    """A BVH with its figure under a zero-offset root of six channels, as MotionBuilder
    writes its `Reference` (UE and Blender rigs a `root` at the floor): every frame gets
    six zeros in front for it."""
    lines = text.split("\n")
    at = lines.index("MOTION")
    hier = [line.replace("ROOT ", "JOINT ", 1) if line.lstrip().startswith("ROOT") else line
            for line in lines[1:at]]
    head = ["HIERARCHY", f"ROOT {name}", "{", "\tOFFSET 0 0 0",
            "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"]
    motion = lines[at:at + 3] + [" ".join(["0"] * 6 + [m]) if m.strip() else m
                                 for m in lines[at + 3:]]
    return "\n".join(head + ["\t" + h for h in hier] + ["}"] + motion)
