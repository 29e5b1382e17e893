"""Single-view solve (thesis ch. 4): a stick figure traced in one picture plane.

The figure moves in the picture plane, so each link turns only about the view's normal
n. A link's world rotation is R_n(Θ) · B: B is the fixed minimal rotation taking the
link's rest direction into the picture plane (identity for links already in it, e.g.
legs and spine seen from the side; arms of the T-pose hang down), and Θ is the signed
angle in the plane from that base direction to the traced one. Angles about one axis add
down the tree, so each joint's own angle is Θ_link − Θ_parent: incremental, exact, no
iteration (the thesis's two-angle scheme, §4.0). An optional second window at right
angles (front + side) adds the other in-plane axis: R_n2(Γ) · R_n1(Θ) · B, with Γ and Θ
both solved analytically from the two views' directions.

View planes follow docs/design.md §5 "Cameras": front camera on +Z looking −Z (image
u = +X, v = −Y); side camera on −X looking +X (image u = +Z, v = −Y).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from nodegraph import LOCAL, Input, NodeError, NodeType, Output, Param
from nodes.anim import HAND_SET, REST, SKELETONS, SOLVED, Pose, Skeleton, world_rotations
from nodes.anim.camera import Camera
from nodes.anim.rig import CameraRig
from nodes.anim.trace import TraceKey

_Y = np.array([0.0, 1.0, 0.0])


@dataclass(frozen=True)
class ViewPlane:
    """World directions of image u and v (pixels: u right, v down) and the view normal."""

    name: str
    e_u: np.ndarray
    e_v: np.ndarray

    @property
    def normal(self) -> np.ndarray:
        return np.cross(self.e_u, self.e_v)  # the camera's viewing direction

    def to_world(self, d_px: np.ndarray) -> np.ndarray:
        """(..., 2) pixel vectors -> (..., 3) world vectors in the plane."""
        d = np.asarray(d_px, dtype=np.float64)
        return d[..., :1] * self.e_u + d[..., 1:2] * self.e_v

    def to_pixels(self, w: np.ndarray) -> np.ndarray:
        """(..., 3) world vectors -> (..., 2) orthographic pixel vectors (unit scale)."""
        w = np.asarray(w, dtype=np.float64)
        return np.stack([w @ self.e_u, w @ self.e_v], axis=-1)


PLANES = {
    "front": ViewPlane("front", np.array([1.0, 0.0, 0.0]), np.array([0.0, -1.0, 0.0])),
    "side": ViewPlane("side", np.array([0.0, 0.0, 1.0]), np.array([0.0, -1.0, 0.0])),
}


def camera_plane(cam: Camera) -> ViewPlane:
    """A calibrated camera's picture plane: its image axes in the world (the first two
    rows of its world-to-camera rotation), the figure read without perspective."""
    R = np.asarray(cam.R, float)
    return ViewPlane(f"camera {cam.name}", R[0].copy(), R[1].copy())


def camera_root(cam: Camera, mark: np.ndarray, scale: float) -> np.ndarray:
    """The root on the camera's ray through its mark, at the depth where one pixel is
    `scale` metres (the figure's traced size against its true size): weak perspective,
    so the solved figure stands where the actor is and projects onto the trace."""
    centre, d = cam.ray(np.asarray(mark, float)[None])
    focal = float(np.sqrt(cam.K[0, 0] * cam.K[1, 1]))
    depth = focal * scale  # along the viewing axis
    return centre + d[0] * depth / float(d[0] @ np.asarray(cam.R, float)[2])


def implied_root_mark(segments: dict[str, np.ndarray], skeleton: Skeleton,
                      ends: tuple[np.ndarray, np.ndarray], plane: ViewPlane,
                      scale: float) -> np.ndarray | None:
    """Where the root would be marked, from the traced links (a detector marks joints, not
    the root): each traced end less the solved figure's offset of that end from the root
    (`ends`: its (J, 3) joints and tips with the root at the origin), in pixels; the
    median, so one missed landmark does not move the figure."""
    pos, tips = ends
    guesses = []
    for link, seg in segments.items():
        if link in skeleton:
            i = skeleton.index(link)
            guesses.append(np.asarray(seg, float)
                           - plane.to_pixels(np.stack([pos[i], tips[i]])) / scale)
    if not guesses:
        return None
    return np.median(np.concatenate(guesses), axis=0)


def root_relative_ends(skeleton: Skeleton, local: np.ndarray, keys: Sequence[TraceKey],
                       views: Sequence[str], plane: str, rig: CameraRig | None
                       ) -> tuple[np.ndarray, np.ndarray] | None:
    """The (K, J, 3) joints and tips of the solved keys with the root at the origin, in
    one pass for all keys, when a key needs its root mark implied (a rig camera gives
    its plane and it has no mark); else None."""
    if not any(rig_camera(v, plane, rig) is not None and v not in key.root
               for key, v in zip(keys, views, strict=True)):
        return None
    from nodes.anim import forward_kinematics

    return forward_kinematics(skeleton, np.zeros((len(keys), 3)), np.asarray(local),
                              with_tips=True)


def depth_scale(segments: dict[str, np.ndarray], skeleton: Skeleton, scale: float,
                min_length: float = 0.1) -> float:
    """Metres per pixel at the figure, for its distance from the camera. Foreshortening
    only ever shortens a link's picture, so the summed scale (`pixel_scale`) puts the
    figure too far off (0.5-1.2 m on the real footage); the links least shortened tell
    the distance: the lower quartile of the links >= `min_length`, not the least, so
    one detector miss does not set it."""
    ratios = [float(np.linalg.norm(skeleton.tip_offsets[skeleton.index(n)])) /
              float(np.linalg.norm(np.asarray(s[1], float) - s[0]))
              for n, s in segments.items() if n in skeleton
              and np.linalg.norm(skeleton.tip_offsets[skeleton.index(n)]) >= min_length
              and np.linalg.norm(np.asarray(s[1], float) - s[0]) > 1e-9]
    return float(np.percentile(ratios, 25)) if ratios else scale


def rig_camera(view: str, plane: str, rig: CameraRig | None) -> Camera | None:
    """The camera that gives `view`'s picture plane (`view_plane`), or None."""
    return rig.camera(view) if rig is not None and plane == "auto" and view in rig.names \
        else None


def view_plane(view: str, plane: str = "auto", rig: CameraRig | None = None) -> ViewPlane:
    """The picture plane of a view: named by `plane`; with plane auto, the camera of that
    name in `rig` when one is given, else the view's own name (front..., side...)."""
    if rig is not None and plane == "auto":
        if view not in rig.names:
            raise ValueError(f"view {view!r} is not one of the rig's cameras "
                             f"({', '.join(rig.names)}): name the traced view as its camera, "
                             "or set the plane parameter to front or side")
        return camera_plane(rig.camera(view))
    name = view if plane == "auto" else plane
    for key, vp in PLANES.items():
        if name == key or name.startswith(key):
            return vp
    raise ValueError(f"cannot tell the picture plane of view {view!r}: name it 'front' or "
                     f"'side', or set the plane parameter")


def signed_angle(a: np.ndarray, b: np.ndarray, axis: np.ndarray) -> float:
    """Angle (radians) turning a onto b about axis (both taken in the plane normal to it)."""
    return float(np.arctan2(axis @ np.cross(a, b), a @ b))


def base_rotation(rest_dir: np.ndarray, plane: ViewPlane) -> Rotation:
    """Minimal rotation taking a rest direction into the picture plane.

    A direction along the view normal (T-pose arms seen from the side) has no in-plane
    part: it is brought down to hang along −Y, the way a figure drawn side-on is read."""
    d = rest_dir / np.linalg.norm(rest_dir)
    n = plane.normal
    inplane = d - (d @ n) * n
    if np.linalg.norm(inplane) < 1e-6:
        inplane = -_Y - (-_Y @ n) * n
    inplane /= np.linalg.norm(inplane)
    if np.linalg.norm(inplane - d) < 1e-12:
        return Rotation.identity()
    r, _ = Rotation.align_vectors(inplane[None], d[None])
    return r


def two_window_rotation(t: np.ndarray, b: np.ndarray, p1: ViewPlane,
                        p2: ViewPlane) -> Rotation:
    """R_n2(Γ) · R_n1(Θ) taking in-plane direction b onto the 3D direction t.

    Γ turns t about n2 back into plane 1 (closed form: n1 · R_n2(−Γ) t = 0), then Θ is the
    angle in plane 1. Γ is taken in (−90°, 90°] so the figure does not flip over."""
    n1, n2 = p1.normal, p2.normal
    g = np.arctan2(n1 @ t, n1 @ np.cross(n2, t))
    if g > np.pi / 2:
        g -= np.pi
    elif g <= -np.pi / 2:
        g += np.pi
    back = Rotation.from_rotvec(-g * n2).apply(t)
    theta = signed_angle(b, back, n1)
    return Rotation.from_rotvec(g * n2) * Rotation.from_rotvec(theta * n1)


def pixel_scale(key: TraceKey, view: str, skeleton: Skeleton) -> float:
    """Metres per pixel: the figure's link lengths over their traced lengths.

    For a figure in the picture plane the traced links are its true lengths scaled."""
    segs = key.segments.get(view, {})
    rest = px = 0.0
    for link, s in segs.items():
        if link in skeleton:
            rest += float(np.linalg.norm(skeleton.tip_offsets[skeleton.index(link)]))
            px += float(np.linalg.norm(s[1] - s[0]))
    if px < 1e-9:
        raise ValueError(f"frame {key.frame}: view {view!r} has no traced links to scale by")
    return rest / px


@dataclass(frozen=True)
class SolvedKey:
    pose: Pose
    angles: dict[str, float]  # link -> its own (incremental) in-plane angle, degrees
    residual_deg: dict[str, float]  # link -> angle between solved and traced, per window
    missing: list[str]
    scale: float  # metres per pixel used


def solve_single_view(key: TraceKey, skeleton: Skeleton, view: str, *,
                      plane: str = "auto", second_view: str = "",
                      metres_per_pixel: float = 0.0, floor_v: float = -1.0,
                      image_size: tuple[int, int] | None = None,
                      place_root: bool = True, rig: CameraRig | None = None) -> SolvedKey:
    """Solve one keyframe of a single-view trace; see the module docstring. `rig`: the
    calibrated cameras, whose view gives the picture plane (`view_plane`)."""
    if view not in key.segments:
        raise ValueError(f"frame {key.frame}: no segments in view {view!r} "
                         f"(views: {', '.join(key.segments) or 'none'})")
    p1 = view_plane(view, plane, rig)
    p2 = view_plane(second_view) if second_view else None
    if p2 is not None and abs(p1.normal @ p2.normal) > 1e-9:
        raise ValueError(f"the second window {second_view!r} must be at right angles to "
                         f"{view!r}")
    segs1 = key.segments[view]
    segs2 = key.segments.get(second_view, {}) if second_view else {}
    J = len(skeleton)
    world: list[Rotation] = [Rotation.identity()] * J
    local = np.tile([0.0, 0.0, 0.0, 1.0], (J, 1))
    prov: dict[str, str] = {}
    angles: dict[str, float] = {}
    theta_world = np.zeros(J)
    missing: list[str] = []
    for i, joint in enumerate(skeleton.joints):
        parent_world = world[joint.parent] if joint.parent >= 0 else Rotation.identity()
        d0 = skeleton.tip_offsets[i]
        seg = segs1.get(joint.name)
        if seg is None or np.linalg.norm(d0) < 1e-12 or np.linalg.norm(seg[1] - seg[0]) < 1e-9:
            if joint.name in skeleton.links:
                missing.append(joint.name)
            world[i] = parent_world  # untraced: keep the parent's frame (rest locally)
            theta_world[i] = theta_world[joint.parent] if joint.parent >= 0 else 0.0
            prov[joint.name] = REST
            continue
        base = base_rotation(d0, p1)
        b = base.apply(d0 / np.linalg.norm(d0))
        w1 = p1.to_world(seg[1] - seg[0])
        seg2 = segs2.get(joint.name)
        if p2 is not None and seg2 is not None:
            w2 = p2.to_world(seg2[1] - seg2[0])
            t = _combine(w1, w2, p1, p2)
            swing = two_window_rotation(t, b, p1, p2)
        else:
            theta_world[i] = signed_angle(b, w1, p1.normal)
            swing = Rotation.from_rotvec(theta_world[i] * p1.normal)
        twist = key.twist.get(joint.name, joint.default_twist if joint.twist_link else 0.0)
        spin = Rotation.from_rotvec(np.radians(twist) * d0 / np.linalg.norm(d0))
        world[i] = swing * base * spin
        local[i] = (parent_world.inv() * world[i]).as_quat()
        prov[joint.name] = HAND_SET if joint.name in key.twist else SOLVED
        parent_theta = theta_world[joint.parent] if joint.parent >= 0 else 0.0
        angles[joint.name] = float(np.degrees(theta_world[i] - parent_theta))
    scale = metres_per_pixel if metres_per_pixel > 0 else pixel_scale(key, view, skeleton)
    ends = root_relative_ends(skeleton, local[None], [key], [view], plane, rig) \
        if place_root else None
    root = _root_position(key, skeleton, view, p1, scale, floor_v, image_size, place_root,
                          rig_camera(view, plane, rig),
                          None if ends is None else (ends[0][0], ends[1][0]),
                          metres_per_pixel > 0)
    residual = _residuals(key, skeleton, world, [(view, p1)] +
                          ([(second_view, p2)] if p2 is not None else []))
    pose = Pose(skeleton, key.frame, root, local, prov)
    return SolvedKey(pose, angles, residual, missing, scale)


def solve_single_view_poses(keys: Sequence[TraceKey], skeleton: Skeleton,
                            views: Sequence[str], *, plane: str = "auto",
                            second_view: str = "", metres_per_pixel: float = 0.0,
                            floor_v: float = -1.0, image_size: tuple[int, int] | None = None,
                            place_root: bool = True, rig: CameraRig | None = None
                            ) -> list[Pose]:
    """`solve_single_view(...).pose` of every key (traced in views[k]) at once: the same
    steps down the tree, each joint's for all keys in one vectorised pass."""
    K, J = len(keys), len(skeleton)
    if not K:
        return []
    for key, view in zip(keys, views, strict=True):
        if view not in key.segments:
            raise ValueError(f"frame {key.frame}: no segments in view {view!r} "
                             f"(views: {', '.join(key.segments) or 'none'})")
    planes = {v: view_plane(v, plane, rig) for v in dict.fromkeys(views)}
    p2 = view_plane(second_view) if second_view else None
    for p1 in planes.values():
        if p2 is not None and abs(p1.normal @ p2.normal) > 1e-9:
            raise ValueError(f"the second window {second_view!r} must be at right angles to "
                             f"{views[0]!r}")
    # per key: the plane's axes (keys may be traced in different views)
    e_u = np.array([planes[v].e_u for v in views])
    e_v = np.array([planes[v].e_v for v in views])
    normal = np.cross(e_u, e_v)
    world = np.zeros((K, J, 4))
    local = np.tile([0.0, 0.0, 0.0, 1.0], (K, J, 1))
    theta_world = np.zeros((K, J))
    prov = [dict.fromkeys(skeleton.names, REST) for _ in range(K)]
    rest_px = np.zeros(K)
    traced_px = np.zeros(K)
    for i, joint in enumerate(skeleton.joints):
        parent_world = world[:, joint.parent] if joint.parent >= 0 else \
            np.tile([0.0, 0.0, 0.0, 1.0], (K, 1))
        d0 = skeleton.tip_offsets[i]
        seg = np.zeros((K, 2, 2))
        ok = np.zeros(K, bool)
        for k, (key, view) in enumerate(zip(keys, views, strict=True)):
            s = key.segments[view].get(joint.name)
            if s is not None:
                seg[k], ok[k] = s, True
        px_len = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
        rest_px += np.where(ok, float(np.linalg.norm(d0)), 0.0)  # `pixel_scale`'s sums
        traced_px += np.where(ok, px_len, 0.0)
        ok &= (px_len >= 1e-9) & (np.linalg.norm(d0) >= 1e-12)
        world[:, i] = parent_world  # untraced: keep the parent's frame (rest locally)
        theta_world[:, i] = theta_world[:, joint.parent] if joint.parent >= 0 else 0.0
        idx = np.flatnonzero(ok)
        if not len(idx):
            continue
        unit = d0 / np.linalg.norm(d0)
        d_px = seg[idx, 1] - seg[idx, 0]
        w1 = d_px[:, :1] * e_u[idx] + d_px[:, 1:2] * e_v[idx]
        n1 = normal[idx]
        theta_world[idx, i] = 0.0  # the two-window branch leaves it 0, as per key
        swing = np.zeros((len(idx), 4))
        base_b: dict[str, tuple[Rotation, np.ndarray]] = {}
        bases = []
        for k in idx:  # the base rotation depends on the plane only
            pk = planes[views[k]]
            got = base_b.get(pk.name)
            if got is None:
                br = base_rotation(d0, pk)
                got = base_b[pk.name] = (br, br.apply(unit))
            bases.append(got)
        b = np.array([g[1] for g in bases])
        two = np.zeros(len(idx), bool)
        if p2 is not None:
            for r, k in enumerate(idx):
                s2 = keys[k].segments.get(second_view, {}).get(joint.name)
                if s2 is not None:
                    two[r] = True
                    w2 = p2.to_world(s2[1] - s2[0])
                    t = _combine(w1[r], w2, planes[views[k]], p2)
                    swing[r] = two_window_rotation(t, b[r], planes[views[k]], p2).as_quat()
        one = ~two
        th = np.arctan2(np.einsum("kj,kj->k", n1, np.cross(b, w1)), np.einsum("kj,kj->k", b, w1))
        theta_world[idx[one], i] = th[one]
        if one.any():
            swing[one] = Rotation.from_rotvec(th[one, None] * n1[one]).as_quat()
        default = joint.default_twist if joint.twist_link else 0.0
        twist = np.array([keys[k].twist.get(joint.name, default) for k in idx], float)
        spin = Rotation.from_rotvec(np.radians(twist)[:, None] * unit)
        base = Rotation.from_quat([g[0].as_quat() for g in bases])
        w = Rotation.from_quat(swing) * base * spin
        world[idx, i] = w.as_quat()
        local[idx, i] = (Rotation.from_quat(parent_world[idx]).inv() * w).as_quat()
        for k in idx:
            prov[k][joint.name] = HAND_SET if joint.name in keys[k].twist else SOLVED
    out = []
    rest0 = skeleton.rest_positions[0]
    ends = root_relative_ends(skeleton, local, keys, views, plane, rig) if place_root else None
    for k, (key, view) in enumerate(zip(keys, views, strict=True)):
        if metres_per_pixel > 0:
            scale = metres_per_pixel
        elif traced_px[k] < 1e-9:
            raise ValueError(f"frame {key.frame}: view {view!r} has no traced links to scale by")
        else:
            scale = rest_px[k] / traced_px[k]
        root = _root_position(key, skeleton, view, planes[view], scale, floor_v, image_size,
                              place_root, rig_camera(view, plane, rig),
                              None if ends is None else (ends[0][k], ends[1][k]),
                              metres_per_pixel > 0) if place_root \
            else rest0.copy()
        out.append(Pose(skeleton, key.frame, root, local[k], prov[k]))
    return out


def _combine(w1: np.ndarray, w2: np.ndarray, p1: ViewPlane, p2: ViewPlane) -> np.ndarray:
    """The view-frame direction from two windows (thesis app. A: shared axis averaged)."""
    shared = np.cross(p1.normal, p2.normal)
    shared /= np.linalg.norm(shared)
    return (w1 - (w1 @ shared) * shared) + (w2 - (w2 @ shared) * shared) \
        + 0.5 * (w1 @ shared + w2 @ shared) * shared


def _root_position(key: TraceKey, skeleton: Skeleton, view: str, plane: ViewPlane,
                   scale: float, floor_v: float, image_size: tuple[int, int] | None,
                   place_root: bool, cam: Camera | None = None,
                   ends: tuple[np.ndarray, np.ndarray] | None = None,
                   scale_given: bool = False) -> np.ndarray:
    rest = skeleton.rest_positions[0].copy()
    mark = key.root.get(view)
    if mark is None and cam is not None and ends is not None:
        mark = implied_root_mark(key.segments.get(view, {}), skeleton, ends, plane, scale)
    if not place_root or mark is None:
        return rest
    if cam is not None:
        return camera_root(cam, mark, scale if scale_given else
                           depth_scale(key.segments.get(view, {}), skeleton, scale))
    cx, cy = (image_size[0] / 2.0, image_size[1] / 2.0) if image_size else (0.0, 0.0)
    origin_v = floor_v if floor_v >= 0 else cy  # the floor line is height zero
    return plane.to_world((mark - np.array([cx, origin_v])) * scale)


def _residuals(key: TraceKey, skeleton: Skeleton, world: list[Rotation],
               windows: list[tuple[str, ViewPlane]]) -> dict[str, float]:
    """The thesis's check: rotate each rest segment by the solve, compare with the trace."""
    out: dict[str, float] = {}
    for view, plane in windows:
        for link, seg in key.segments.get(view, {}).items():
            if link not in skeleton:
                continue
            i = skeleton.index(link)
            solved = plane.to_pixels(world[i].apply(skeleton.tip_offsets[i]))
            traced = seg[1] - seg[0]
            if np.linalg.norm(solved) < 1e-12 or np.linalg.norm(traced) < 1e-9:
                continue
            cross = solved[0] * traced[1] - solved[1] * traced[0]
            ang = abs(np.degrees(np.arctan2(cross, solved @ traced)))
            out[link] = max(out.get(link, 0.0), float(ang))
    return out


# --------------------------------------------------------------------------- node
def skeleton_named(name: str) -> Skeleton:
    if name not in SKELETONS:
        raise NodeError(f"unknown skeleton {name!r} (known: {', '.join(SKELETONS)})")
    return SKELETONS[name]()


def node_skeleton(inputs: dict, params: dict) -> Skeleton:
    """The linked skeleton, else the named one.

    A key-by-key compute does not see the trace's meta (its skeleton), so the node takes
    the skeleton as its own input or parameter."""
    skel = inputs.get("skeleton")
    return skel if skel is not None else skeleton_named(params["skeleton"])


def _image_size(params: dict) -> tuple[int, int] | None:
    w, h = (float(v) for v in params["image_size"])
    return (int(w), int(h)) if w > 0 and h > 0 else None


def _solve_params(inputs: dict, params: dict) -> dict:
    return dict(plane=params["plane"], second_view=params["second_view"],
                rig=inputs.get("rig"),
                metres_per_pixel=float(params["metres_per_pixel"]),
                floor_v=float(params["floor_v"]), image_size=_image_size(params),
                place_root=bool(params["place_root"]))


def _view_of(key: TraceKey, params: dict) -> str:
    if params["view"]:
        return params["view"]
    if not key.segments:
        raise NodeError(f"frame {key.frame}: the trace key has no views")
    return next(iter(key.segments))


def _solve_key(ctx: Any, key: int, inputs: dict, params: dict) -> dict:
    tkey: TraceKey = inputs["trace"]
    skel = node_skeleton(inputs, params)
    try:
        solved = solve_single_view(tkey, skel, _view_of(tkey, params),
                                   **_solve_params(inputs, params))
    except ValueError as e:
        raise NodeError(str(e)) from None
    return {"poses": solved.pose}


def _meta(ctx: Any, inputs: dict, params: dict) -> dict:
    return {"poses": node_skeleton(inputs, params)}


def _solve_keys(ctx: Any, keys: list[int], inputs: dict, params: dict) -> dict:
    """Batched: every dirty key solved down the tree in one vectorised pass."""
    trace = inputs["trace"]
    skel = node_skeleton(inputs, params)
    tkeys = [trace[k] for k in keys]
    try:
        poses = solve_single_view_poses(tkeys, skel, [_view_of(t, params) for t in tkeys],
                                        **_solve_params(inputs, params))
    except ValueError as e:
        raise NodeError(str(e)) from None
    return {k: {"poses": p} for k, p in zip(keys, poses, strict=True)}


def _finish(ctx: Any, outs: dict, inputs: dict, params: dict) -> dict:
    """Per-key check (the thesis's): worst angle between solved and traced segments, from
    parts kept between evaluations (`KeyParts`): an edit re-checks its keys only."""
    from nodegraph import KeyParts

    poses, trace = outs["poses"], inputs["trace"]
    skel = node_skeleton(inputs, params)
    links = skel.links
    rig = inputs.get("rig")
    parts = KeyParts.kept(ctx, "check").update(
        poses.keys_sorted if hasattr(poses, "keys_sorted") else sorted(poses),
        getattr(ctx, "changed", None), lambda ks: _check_parts(ks, poses, trace, params, rig))
    if len(parts) and links and parts.tallies()[True] == len(parts):
        from .solve_warnings import all_rest_message

        seen = [{n for v in trace[k].segments.values() for n in v} for k in poses]
        raise NodeError(all_rest_message(skel, seen))
    missing = parts.notes()
    if missing:
        ctx.warn(f"{len(missing)} keyframe(s) miss links (left at rest): "
                 + "; ".join(f"{k}: {', '.join(v)}" for k, v in list(missing.items())[:5]))
    return {"report": {"keys": len(poses), "max_residual_deg": parts.entries(),
                       "missing": missing}}


def _check_parts(keys: list[int], poses: Any, trace: Any, params: dict,
                 rig: CameraRig | None = None) -> list[Any]:
    """Each key's (worst residual, (), every link missing, links missing or None): the
    solved segments of all `keys` rotated and compared with the traced ones at once."""
    if not keys:
        return []
    sk = poses[keys[0]].skeleton
    links = sk.links
    world = world_rotations(sk, np.array([poses[k].quats for k in keys]))  # (n, J, 4)
    tips = Rotation.from_quat(world.reshape(-1, 4)).apply(
        np.tile(sk.tip_offsets, (len(keys), 1))).reshape(len(keys), len(sk), 3)
    worst = np.zeros(len(keys))
    views = [_view_of(trace[k], params) for k in keys]
    windows = [[(v, view_plane(v, params["plane"], rig))] for v in views]
    if params["second_view"]:
        extra = (params["second_view"], view_plane(params["second_view"]))
        windows = [w + [extra] for w in windows]
    for n_win in range(max(len(w) for w in windows)):
        traced = np.zeros((len(keys), len(sk), 2))
        has = np.zeros((len(keys), len(sk)), bool)
        e_u = np.zeros((len(keys), 3))
        e_v = np.zeros((len(keys), 3))
        for r, k in enumerate(keys):
            view, plane = windows[r][n_win]
            e_u[r], e_v[r] = plane.e_u, plane.e_v
            for link, seg in trace[k].segments.get(view, {}).items():
                if link in sk:
                    i = sk.index(link)
                    traced[r, i], has[r, i] = seg[1] - seg[0], True
        solved = np.stack([np.einsum("kjc,kc->kj", tips, e_u),
                           np.einsum("kjc,kc->kj", tips, e_v)], axis=-1)
        ok = has & (np.linalg.norm(solved, axis=-1) >= 1e-12) & \
            (np.linalg.norm(traced, axis=-1) >= 1e-9)
        cross = solved[..., 0] * traced[..., 1] - solved[..., 1] * traced[..., 0]
        ang = np.abs(np.degrees(np.arctan2(cross, np.einsum("kjc,kjc->kj", solved, traced))))
        worst = np.maximum(worst, np.where(ok, ang, 0.0).max(axis=1))
    out = []
    for r, k in enumerate(keys):
        gone = [n for n in links if n not in trace[k].segments.get(views[r], {})]
        out.append((float(worst[r]), (), bool(links) and len(gone) == len(links), gone or None))
    return out


SINGLE_VIEW = NodeType(
    name="rotoscope.single_view",
    category="rotoscope",
    doc="Solve a stick figure traced in one view (a clip or a page of keyframe drawings): "
        "each link turns in the picture plane, angles incremental down the tree, exact and "
        "real time (thesis ch. 4). An optional second window at right angles adds the "
        "other in-plane axis.",
    inputs=(Input("trace", "trace", keyed=True, doc="single-view stick trace"),
            Input("skeleton", "skeleton", optional=True,
                  doc="the figure; default: the skeleton parameter"),
            Input("rig", "camera_rig", optional=True,
                  doc="calibrated cameras: with plane auto, the traced view's camera gives "
                      "the picture plane (a camera at any angle, read without perspective)")),
    outputs=(Output("poses", "poseset"),
             Output("report", "report", keyed=False)),
    params=(
        Param("skeleton", "str", "humanoid17", doc="built-in figure when none is linked"),
        Param("view", "str", "", doc="the traced view; empty = the key's first view"),
        Param("plane", "choice", "auto", choices=("auto", "side", "front"),
              doc="picture plane of the view (auto: its camera in a linked rig, else from "
                  "the view's name)"),
        Param("second_view", "str", "", doc="optional second window at right angles"),
        Param("metres_per_pixel", "float", 0.0, min=0.0,
              doc="image scale; 0 = from the traced link lengths per keyframe"),
        Param("floor_v", "float", -1.0, min=-1.0, max=100_000.0,
              doc="image row of the floor line (-1 = image centre)"),
        Param("image_size", "vec2", [0.0, 0.0], doc="width, height in pixels (0 = unknown)"),
        Param("place_root", "bool", True,
              doc="place the root from the trace's root mark (else at its rest position)"),
    ),
    keying=LOCAL,
    compute_key=_solve_key,
    compute_keys=_solve_keys,
    meta=_meta,
    finish=_finish,
)

NODE_TYPES = [SINGLE_VIEW]
