"""Traces of a motion case as an animator or a detector would give them, the solve methods
run on them, and how far the result is from the truth: shared by tests/test_unseen_motion.py
and bench/accuracy.py.

Traces: every link in both views of the rig, seeded Gaussian noise per pixel coordinate
(free clicks: a link's two ends are off independently), the root mark; the twist links'
true twist entered by hand, or nothing entered (`TraceKey.twist` empty: what a user who
never opens the twist field gives). Outliers as a detector makes them: a fraction of the
endpoints moved a fixed distance in a random direction, and left/right swaps of a limb
pair in one view.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from mocap_walks import CLIPS, MOCAP
from motion_cases import FPS, STEP, MotionCase, mirror_partners
from pose_errors import link_errors
from scipy.spatial.transform import Rotation

from nodes.anim.bvh import write_bvh
from nodes.anim.motion import Clip, Pose, forward_kinematics, world_rotations
from nodes.anim.rig import CameraRig, ideal_trace_key, two_view_rig
from nodes.anim.skeleton import Skeleton
from nodes.anim.trace import TraceKey
from nodes.rotoscope.analytic_solve import solve_keys
from nodes.rotoscope.constrained_fit import ConstrainedParams, constrained_solve
from nodes.rotoscope.triangulate import triangulate_keys

LONG_M = 0.10  # "long" links: 10 cm or more
METHODS = ("analytic", "constrained", "constrained+temporal")
TEMPORAL = 1.0  # the graphs' temporal weight (graphs/real_capture.graph.json)
AIM = "tip"  # rotoscope.solve's default and the graphs' choice for metric rigs


def rig(distance: float = 4.0) -> CameraRig:
    """The design's front/side pair (50° FOV, 1280x720) at `distance` metres."""
    return two_view_rig("perspective", distance=distance)


# --- traces ----------------------------------------------------------------------------

def trace_keys(case: MotionCase, cams: CameraRig, sigma: float = 0.0, seed: int = 0,
               twist: bool = True) -> list[TraceKey]:
    """The case's keyframes traced in every view with `sigma` px noise; `twist`: the
    twist links carry their true twist, else no twist is entered (empty mapping)."""
    rng = np.random.default_rng(seed)
    out = []
    for f, r, q in zip(case.frames, case.roots, case.quats, strict=True):
        k = ideal_trace_key(cams, case.skeleton, int(f), r, q)
        segs = {v: {n: s + rng.normal(0, sigma, (2, 2)) for n, s in links.items()}
                for v, links in k.segments.items()} if sigma > 0 else k.segments
        root = {v: p + rng.normal(0, sigma, 2) for v, p in k.root.items()} \
            if sigma > 0 else k.root
        out.append(TraceKey(frame=k.frame, segments=segs, twist=k.twist if twist else {},
                            root=root))
    return out


@dataclass(frozen=True)
class Outliers:
    """What `with_outliers` did: (key, view, link, end) moved, (key, view, link pair) swapped."""

    moved: tuple[tuple[int, str, str, int], ...]
    swapped: tuple[tuple[int, str, str, str], ...]


def limb_pairs(sk: Skeleton) -> list[list[tuple[str, str]]]:
    """Left/right limbs as lists of (left link, right link), one list per limb root (a
    traced link whose partner is another link and whose parent is not paired)."""
    part = mirror_partners(sk)
    links = set(sk.links)
    paired = {n for n in links if sk.names[part[sk.index(n)]] in links and
              part[sk.index(n)] != sk.index(n)}
    limbs = []
    for n in sorted(paired):
        i = sk.index(n)
        mid_x = sk.rest_positions[i, 0] + sk.rest_tips[i, 0]
        if mid_x <= 0 or sk.names[sk.parents[i]] in paired:
            continue  # one entry per pair, from the left side's limb root
        chain, stack = [], [i]
        while stack:
            j = stack.pop()
            if sk.names[j] in paired:
                chain.append((sk.names[j], sk.names[part[j]]))
            stack.extend(sk.child_lists[j])
        limbs.append(chain)
    return limbs


def with_outliers(keys: Sequence[TraceKey], sk: Skeleton, seed: int, fraction: float = 0.05,
                  px: float = 30.0, swap_keys: float = 0.0) -> tuple[list[TraceKey], Outliers]:
    """`fraction` of all endpoints (each end of each link in each view) moved `px` pixels in
    a random direction; in `swap_keys` of the keyframes, one view (at random) has the
    segments of one left/right limb pair exchanged (a detector's left/right swap)."""
    rng = np.random.default_rng(seed)
    ends = [(k, v, n, e) for k, key in enumerate(keys) for v in sorted(key.segments)
            for n in sorted(key.segments[v]) for e in (0, 1)]
    pick = rng.choice(len(ends), size=int(round(fraction * len(ends))), replace=False)
    moved = tuple(ends[i] for i in sorted(pick))
    segs = [{v: {n: s.copy() for n, s in links.items()} for v, links in key.segments.items()}
            for key in keys]
    for k, v, n, e in moved:
        a = rng.uniform(0, 2 * np.pi)
        segs[k][v][n][e] += px * np.array([np.cos(a), np.sin(a)])
    swapped = []
    limbs = limb_pairs(sk)
    n_swap = int(round(swap_keys * len(keys)))
    for k in sorted(rng.choice(len(keys), size=n_swap, replace=False)) if n_swap else []:
        v = sorted(segs[k])[int(rng.integers(len(segs[k])))]
        limb = limbs[int(rng.integers(len(limbs)))]
        for left, right in limb:
            if left in segs[k][v] and right in segs[k][v]:
                segs[k][v][left], segs[k][v][right] = segs[k][v][right], segs[k][v][left]
                swapped.append((k, v, left, right))
    out = [replace(key, segments=s) for key, s in zip(keys, segs, strict=True)]
    return out, Outliers(moved, tuple(swapped))


def swaps_found(what: Outliers, frames: Sequence[int], found: Sequence[tuple[int, str, str]]
                ) -> tuple[int, int, int]:
    """(injected, found right, found wrongly) one-view swaps, as (keyframe, view) pairs."""
    injected = {(int(frames[k]), v) for k, v, _, _ in what.swapped}
    got = {(int(f), v) for f, v, _ in found}
    return len(injected), len(injected & got), len(got - injected)


def touched(what: Outliers, frames: Sequence[int], sk: Skeleton) -> np.ndarray:
    """(K, L) True where a link's segment was moved or swapped in some view at that key."""
    col = {n: i for i, n in enumerate(sk.links)}
    out = np.zeros((len(frames), len(col)), bool)
    for k, _, link, _ in what.moved:
        out[k, col[link]] = True
    for k, _, left, right in what.swapped:
        out[k, col[left]] = out[k, col[right]] = True
    return out


# --- the methods -----------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Run:
    poses: list[Pose]
    seconds: float  # wall time of this method's own step (the constrained fit alone)
    cpu_seconds: float
    swaps: tuple[tuple[int, str, str], ...] = ()  # L/R swaps the solve undid: (frame, view, limb)


def _timed(fn, repeats: int = 1):
    best, cpu, out = float("inf"), float("inf"), None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best = min(best, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return out, best, cpu


def analytic(sk: Skeleton, cams: CameraRig, keys: Sequence[TraceKey]) -> list[Pose]:
    return solve_keys(sk, triangulate_keys(cams, list(keys), sk.links), aim=AIM)


def run_methods(sk: Skeleton, cams: CameraRig, keys: Sequence[TraceKey],
                methods: Sequence[str] = METHODS, repeats: int = 1) -> dict[str, Run]:
    """Each method's poses; the constrained ones start from the analytic solve (as the
    graphs chain rotoscope.solve -> rotoscope.constrained_solve)."""
    init, t, c = _timed(lambda: analytic(sk, cams, keys), repeats)
    out = {"analytic": Run(init, t, c)}
    for m in methods:
        if m == "analytic":
            continue
        p = ConstrainedParams(temporal=TEMPORAL if m == "constrained+temporal" else 0.0)
        res, t, c = _timed(lambda p=p: constrained_solve(sk, cams, keys, init, p), repeats)
        out[m] = Run(res.poses, t, c, res.swaps)
    return {m: out[m] for m in methods}


# --- the same through the node graph ---------------------------------------------------

NODE_METHOD = "graph constrained+temporal"


def skeleton_params(case: MotionCase, tmp: Path) -> dict[str, Any]:
    """rotoscope.skeleton params giving the case's skeleton: humanoid17, the shared file it
    came from, or (renamed skeletons) a BVH of the case's keyframes written to `tmp`."""
    if case.family == "humanoid17":
        return {"source": "humanoid17"}
    if case.source in CLIPS and case.skeleton.name == case.source:
        return {"source": "bvh", "file": str(MOCAP / f"{case.source}.bvh"),
                "scale": CLIPS[case.source]}
    path = write_bvh(Clip.from_quats(case.skeleton, FPS / STEP, case.roots, case.quats),
                     tmp / f"{case.name}.bvh", unit="m")
    return {"source": "bvh", "file": str(path), "scale": 1.0}


def graph_run(case: MotionCase, cams_distance: float, keys: Sequence[TraceKey], tmp: Path,
              temporal: float = TEMPORAL) -> tuple[list[Pose], float, float]:
    """What a user gets: stick_trace -> triangulate -> rotoscope.solve (aim tip) ->
    rotoscope.constrained_solve (temporal) evaluated by the engine with the node's default
    scope (`clip`: the whole clip in one fit, as the library). Returns the poses
    (on the case's skeleton) and the wall and CPU seconds of the evaluation."""
    import nodes
    from nodegraph import Graph, Registry
    from nodes.anim.trace import Trace, ViewInfo, trace_to_dict

    reg = Registry()
    nodes.register(reg)
    g = Graph(reg)
    cams = rig(cams_distance)
    views = {c.name: ViewInfo(c.name, f"{c.name}.mp4", c.size) for c in cams.cameras}
    sk_params = skeleton_params(case, tmp)
    doc = trace_to_dict(Trace(case.skeleton.name, views, {k.frame: k for k in keys}))
    ids = {"tr": g.add_node("rotoscope.stick_trace", params={"trace": doc}),
           "sk": g.add_node("rotoscope.skeleton", params=sk_params),
           "rig": g.add_node("rotoscope.camera_rig", params={"distance": cams_distance}),
           "tri": g.add_node("rotoscope.triangulate"),
           "solve": g.add_node("rotoscope.solve", params={"aim": AIM}),
           "fit": g.add_node("rotoscope.constrained_solve", params={"temporal": temporal})}
    for a, b in [("tr.trace", "tri.trace"), ("rig.rig", "tri.rig"),
                 ("sk.skeleton", "tri.skeleton"), ("tri.segments", "solve.segments"),
                 ("sk.skeleton", "solve.skeleton"), ("tr.trace", "fit.trace"),
                 ("rig.rig", "fit.rig"), ("sk.skeleton", "fit.skeleton"),
                 ("solve.poses", "fit.poses")]:
        (na, pa), (nb, pb) = a.split("."), b.split(".")
        g.connect(f"{ids[na]}.{pa}", f"{ids[nb]}.{pb}")
    g.evaluate(f"{ids['sk']}.skeleton")  # loading the file is not the solve's time
    t0, c0 = time.perf_counter(), time.process_time()
    g.evaluate(f"{ids['fit']}.poses")
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if g.errors:
        raise RuntimeError(f"{case.name}: the graph failed: {g.errors}")
    got = g.value(f"{ids['fit']}.poses")
    return _on_case_skeleton(case, [got[f] for f in sorted(got)],
                             g.value(f"{ids['sk']}.skeleton")), wall, cpu


def _on_case_skeleton(case: MotionCase, poses: list[Pose], sk: Skeleton) -> list[Pose]:
    """The graph's poses on the case's skeleton object (a skeleton read back from a
    written BVH may list its joints in another order): joints matched by name."""
    mine = case.skeleton
    if sk.content_key() == mine.content_key():
        return poses
    if sorted(sk.links) != sorted(mine.links):
        raise RuntimeError(f"{case.name}: the graph's skeleton traces other links: "
                           f"{sorted(set(sk.links) ^ set(mine.links))}")
    idx = [sk.index(n) for n in mine.names]
    return [Pose(mine, p.frame, p.root, p.quats[idx], dict(p.provenance)) for p in poses]


# --- errors ------------------------------------------------------------------------------

def _arrays(poses: Sequence[Pose]) -> tuple[np.ndarray, np.ndarray]:
    return np.array([p.root for p in poses]), np.array([p.quats for p in poses])


def long_links(sk: Skeleton) -> np.ndarray:
    """(L,) True for links of LONG_M or more, in sk.links order."""
    return np.linalg.norm(sk.tip_offsets[sk.link_indices], axis=1) >= LONG_M


def direction_errors(case: MotionCase, poses: Sequence[Pose]) -> tuple[np.ndarray, np.ndarray]:
    """(K, L) link direction error, degrees; (K, 2L) joint and tip position error, mm."""
    return link_errors(case.skeleton, *_arrays(poses), case.roots, case.quats)


def twist_links(sk: Skeleton) -> tuple[list[int], list[int]]:
    """The skeleton's twist links split by whether the traces can show their twist: a
    traced point held rigidly in the link's frame (through untraced or zero-length joints)
    lies off its axis (the pelvis by the hips, the chest by the shoulders). A link whose
    twist no traced point shows (a head whose only children are untraced eyes, a spine
    segment under another) can only get it from a prior."""
    traced = set(int(i) for i in sk.link_indices)
    shown, hidden = [], []
    for i in sk.link_indices:
        if not sk.joints[i].twist_link:
            continue
        axis = sk.tip_offsets[i] / np.linalg.norm(sk.tip_offsets[i])
        pts, stack = [], [(c, sk.offsets[c]) for c in sk.child_lists[i]]
        while stack:
            j, pos = stack.pop()
            if j in traced:
                pts.append(pos)  # a traced link starts here, rigid in i's frame
            else:  # untraced: stays at rest, its children ride on i's frame
                stack.extend((c, pos + sk.offsets[c]) for c in sk.child_lists[j])
        off = [np.linalg.norm(np.cross(p, axis)) > 1e-6 for p in pts]
        (shown if any(off) else hidden).append(int(i))
    return shown, hidden


def orientation_errors(case: MotionCase, poses: Sequence[Pose], joints: Sequence[int]
                       ) -> np.ndarray:
    """(K, n) angle between solved and true world orientation of each joint's frame,
    degrees: its direction and its twist together."""
    if not len(joints):
        return np.zeros((len(poses), 0))
    sk = case.skeleton
    wa = world_rotations(sk, _arrays(poses)[1])[:, joints]
    wb = world_rotations(sk, case.quats)[:, joints]
    rel = Rotation.from_quat(wa.reshape(-1, 4)).inv() * Rotation.from_quat(wb.reshape(-1, 4))
    return np.rad2deg(rel.magnitude()).reshape(wa.shape[:2])


def errors(case: MotionCase, poses: Sequence[Pose]) -> dict[str, float]:
    ang, mm = direction_errors(case, poses)
    long = long_links(case.skeleton)
    shown, hidden = twist_links(case.skeleton)
    ts, th = orientation_errors(case, poses, shown), orientation_errors(case, poses, hidden)
    return {"long_mean_deg": float(ang[:, long].mean()), "long_max_deg": float(ang[:, long].max()),
            "all_mean_deg": float(ang.mean()), "all_max_deg": float(ang.max()),
            "mpjpe_mm": float(mm.mean()),
            "twist_shown_mean_deg": float(ts.mean()) if ts.size else 0.0,
            "twist_shown_max_deg": float(ts.max()) if ts.size else 0.0,
            "twist_hidden_mean_deg": float(th.mean()) if th.size else 0.0}


def bone_length_errors(case: MotionCase, poses: Sequence[Pose]) -> np.ndarray:
    """(K, L) solved minus skeleton length of every traced link, metres."""
    sk = case.skeleton
    j, t = forward_kinematics(sk, *_arrays(poses), with_tips=True)
    li = sk.link_indices
    return np.linalg.norm(t[:, li] - j[:, li], axis=-1) - np.linalg.norm(sk.tip_offsets[li], axis=1)


# --- peak flattening -----------------------------------------------------------------------

MIN_AMPLITUDE_M = 0.20  # channels that move less than this have no peak worth the name


def position_channels(sk: Skeleton, roots: np.ndarray, quats: np.ndarray) -> np.ndarray:
    """(K, C) world x, y, z of the root and of every traced link's joint and tip."""
    j, t = forward_kinematics(sk, roots, quats, with_tips=True)
    li = sk.link_indices
    pts = np.concatenate([roots[:, None], j[:, li], t[:, li]], axis=1)
    return pts.reshape(len(roots), -1)


def peak_drops(case: MotionCase, poses: Sequence[Pose]) -> np.ndarray:
    """Drops of every peak, % of its channel's keyed amplitude (see `peak_flattening`)."""
    true = position_channels(case.skeleton, case.roots, case.quats)
    got = position_channels(case.skeleton, *_arrays(poses))
    amp = np.ptp(true, axis=0)
    drops = []
    for c in np.flatnonzero(amp >= MIN_AMPLITUDE_M):
        for sign in (1.0, -1.0):  # the maximum, then the minimum
            k = int(np.argmax(sign * true[:, c]))
            if 0 < k < len(true) - 1:  # an end key is no peak
                drops.append(100.0 * sign * (true[k, c] - got[k, c]) / amp[c])
    return np.array(drops)


def peak_flattening(case: MotionCase, poses: Sequence[Pose]) -> float:
    """Peak flattening, %: channels are the world x, y and z of the root and of every
    traced joint and tip; a channel's keyed amplitude A is its true max - min over the
    keyframes (only channels with A >= 20 cm count); its peaks are its true maximum and
    minimum over the keyframes when they fall at an interior keyframe k (not the first or
    last). A peak's drop is how far the solved channel at k falls short of the true value
    towards the inside of the range (true - solved for a maximum, solved - true for a
    minimum), in % of A. The figure is the largest drop over every peak of every channel
    (0 when no peak dropped). With tracing noise it includes the noise at that key: compare
    methods on the same traces."""
    d = peak_drops(case, poses)
    return float(max(d.max(), 0.0)) if d.size else 0.0


# --- joint limits --------------------------------------------------------------------------

def swing_vectors(sk: Skeleton, quats: np.ndarray) -> np.ndarray:
    """(K, L, 3) each traced link's swing from rest as a rotation vector in its parent's
    frame, degrees: the shortest arc from the rest direction r to the posed direction
    Q r. Twist-free (a twist the traces cannot show does not enter it) and signed, so a
    knee bending the wrong way (hyper-extension) changes its sign."""
    li = sk.link_indices
    r = sk.tip_offsets[li] / np.linalg.norm(sk.tip_offsets[li], axis=1, keepdims=True)
    q = quats[:, li]
    d = Rotation.from_quat(q.reshape(-1, 4)).apply(np.tile(r, (len(q), 1)))
    d = d.reshape(q.shape[:2] + (3,))
    axis = np.cross(r[None], d)
    s = np.linalg.norm(axis, axis=-1)
    ang = np.arctan2(s, np.einsum("li,kli->kl", r, d))
    return np.rad2deg(axis * (ang / np.maximum(s, 1e-12))[..., None])


def joint_limits(case: MotionCase, margin_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Per traced link and parent-frame axis, [lo, hi] of its swing over the true clip
    widened by `margin_deg`: limits the true motion keeps by construction."""
    s = swing_vectors(case.skeleton, case.quats)
    return s.min(axis=0) - margin_deg, s.max(axis=0) + margin_deg


def limit_breaks(case: MotionCase, poses: Sequence[Pose], margin_deg: float
                 ) -> list[tuple[int, str, int, float]]:
    """(keyframe, link, axis, degrees beyond) where the solve leaves the true clip's range."""
    lo, hi = joint_limits(case, margin_deg)
    s = swing_vectors(case.skeleton, _arrays(poses)[1])
    over = np.maximum(s - hi, lo - s)
    links = case.skeleton.links
    return [(int(k), links[li], int(a), float(over[k, li, a]))
            for k, li, a in zip(*np.nonzero(over > 0), strict=True)]
