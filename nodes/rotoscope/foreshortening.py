"""Foreshortening correction (thesis §4.1–4.2, appendix C).

The character moves in its own plane, which the camera sees turned: the user orients a
cube to the character's apparent orientation with rotations λ about the screen's u axis,
β about v and α about n (u right, v up, n toward the viewer), in the order entered (a
stack: each turn is about the camera's fixed axes, so later turns multiply on the left).
A point (a, b, 0) of the character's plane appears on screen at the u, v of M·(a, b, 0).

Trivial case (λ or β zero): turn the screen vector by −α and stretch by 1/cos along the
one tilted axis. General case: the depth n lost by the projection is the one that puts
(u, v, n) back into the character's plane, (M⁻¹ (u, v, n))_n = 0. The thesis searched
for it in steps of 0.001 (appendix C); it is linear in n, so it has a closed form:

    n = −(R₂₀ u + R₂₁ v) / R₂₂,   R = M⁻¹,

and the corrected in-plane vector is (R (u, v, n))_uv — a fixed 2×2 linear map of the
screen, so a whole stick figure is corrected at once about any centre.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from nodegraph import LOCAL, Input, NodeError, NodeType, Output, Param
from nodes.anim.trace import TraceKey

AXIS = {"u": np.array([1.0, 0.0, 0.0]), "v": np.array([0.0, 1.0, 0.0]),
        "n": np.array([0.0, 0.0, 1.0])}
EDGE_ON = 1e-9  # |R22| below this: the character's plane is seen edge-on


def stack_rotation(stack: Sequence[Sequence[Any]]) -> Rotation:
    """M from cube turns [(axis 'u'|'v'|'n', degrees), ...] in the order entered."""
    m = Rotation.identity()
    for entry in stack:
        axis, degrees = _cube_turn(entry)
        turn = Rotation.from_rotvec(np.radians(degrees) * AXIS[axis])
        m = turn * m  # about the camera's fixed axes: the later turn acts last
    return m


def _cube_turn(entry: Any) -> tuple[str, float]:
    """(axis, degrees) of one [axis, degrees] turn; anything else is named, never a bare
    TypeError from float()."""
    if isinstance(entry, (list, tuple)) and len(entry) == 2 and str(entry[0]) in AXIS \
            and not isinstance(entry[1], (bool, str)):
        try:
            return str(entry[0]), float(entry[1])
        except (TypeError, ValueError):
            pass
    raise ValueError(f"a cube turn is [axis, degrees] with axis u, v or n; got {entry!r}")


def cube_rotation(lam: float, beta: float, alpha: float) -> Rotation:
    """The thesis's λ (about u), β (about v), α (about n), entered in that order."""
    return stack_rotation([("u", lam), ("v", beta), ("n", alpha)])


def lost_depth(uv: np.ndarray, m: Rotation) -> np.ndarray:
    """Closed-form depth n (...,) that rotates (u, v, n) back into the character's plane."""
    r = m.inv().as_matrix()
    if abs(r[2, 2]) < EDGE_ON:
        raise ValueError("the character's plane is seen edge-on: its depth is lost entirely")
    uv = np.asarray(uv, dtype=np.float64)
    return -(r[2, 0] * uv[..., 0] + r[2, 1] * uv[..., 1]) / r[2, 2]


def unforeshorten(uv: np.ndarray, m: Rotation) -> np.ndarray:
    """Screen vectors (..., 2) (u right, v up) -> vectors in the character's plane."""
    uv = np.asarray(uv, dtype=np.float64)
    p = np.concatenate([uv, lost_depth(uv, m)[..., None]], axis=-1)
    return (p @ m.inv().as_matrix().T)[..., :2]


def correction_matrix(m: Rotation) -> np.ndarray:
    """The 2×2 map of `unforeshorten`: the inverse of the plane's screen projection."""
    return np.linalg.inv(m.as_matrix()[:2, :2])


def trivial_correction(uv: np.ndarray, lam: float, beta: float, alpha: float) -> np.ndarray:
    """The thesis's first case (λ or β zero): Rot2D(−α), then u/cos β, v/cos λ."""
    if lam != 0.0 and beta != 0.0:
        raise ValueError("the trivial case needs λ or β to be zero")
    a = np.radians(alpha)
    c, s = np.cos(-a), np.sin(-a)
    uv = np.asarray(uv, dtype=np.float64) @ np.array([[c, s], [-s, c]])
    return uv / np.array([np.cos(np.radians(beta)), np.cos(np.radians(lam))])


def brute_force_depth(uv: np.ndarray, m: Rotation, step: float = 0.001,
                      lo: float = -4.0, hi: float = 4.0) -> float:
    """Appendix C's search: try depths in steps for the unit direction, keep the one whose
    rotated vector is nearest the plane. (The thesis searched 0..1, which misses segments
    tilted toward the viewer; the range here is wider.) For tests and the benchmark."""
    uv = np.asarray(uv, dtype=np.float64)
    mag = float(np.hypot(uv[0], uv[1]))
    u, v = uv / mag
    r = m.inv().as_matrix()
    n = np.arange(lo, hi + step / 2, step)
    off_plane = np.abs(r[2, 0] * u + r[2, 1] * v + r[2, 2] * n)
    return float(n[np.argmin(off_plane)] * mag)


# --------------------------------------------------------------------------- trace keys
def correct_key(key: TraceKey, m: Rotation, views: Sequence[str] | None = None) -> TraceKey:
    """A trace key with every segment of the chosen views un-foreshortened.

    Points move about the view's root mark (else the first segment's joint); pixel v is
    down, so it flips into the cube's v-up frame and back."""
    return correct_keys([key], [m], views)[0]


def correct_keys(keys: Sequence[TraceKey], rotations: Sequence[Rotation],
                 views: Sequence[str] | None = None) -> list[TraceKey]:
    """`correct_key` of each key with its cube rotation, every segment of every key in one
    vectorised pass (the keys usually share one rotation: its matrix is made once)."""
    flip = np.diag([1.0, -1.0])
    mats: dict[bytes, np.ndarray] = {}  # one 2x2 pixel map per distinct rotation
    slots: dict[bytes, int] = {}
    pts: list[np.ndarray] = []  # per (key, view): (n, 2, 2) segments
    centres: list[np.ndarray] = []
    which: list[np.ndarray] = []
    rows: list[tuple[int, str, list[str]]] = []
    for i, (key, m) in enumerate(zip(keys, rotations, strict=True)):
        q = m.as_quat().tobytes()
        if q not in mats:
            slots[q] = len(mats)
            mats[q] = flip @ correction_matrix(m) @ flip
        slot = slots[q]
        for view, links in key.segments.items():
            if (views and view not in views) or not links:
                continue
            names = list(links)
            arr = np.stack([links[n] for n in names])
            centre = key.root.get(view)
            pts.append(arr)
            centres.append(np.broadcast_to(arr[0, 0] if centre is None else centre, (2,)))
            which.append(np.full(len(names), slot))
            rows.append((i, view, names))
    out = list(keys)
    if not rows:
        return out
    a_px = np.stack(list(mats.values()))  # (M, 2, 2)
    counts = [len(r[2]) for r in rows]
    c = np.repeat(np.stack(centres), counts, axis=0)[:, None, :]  # (N, 1, 2)
    seg = np.concatenate(pts)
    moved = np.einsum("nij,npj->npi", a_px[np.concatenate(which)], seg - c) + c
    moved.setflags(write=False)
    new: dict[int, dict[str, dict[str, np.ndarray]]] = {}
    start = 0
    for (i, view, names), n in zip(rows, counts, strict=True):
        new.setdefault(i, {})[view] = dict(zip(names, moved[start:start + n], strict=True))
        start += n
    for i, segs in new.items():
        key = keys[i]
        kept = {v: dict(ls) for v, ls in key.segments.items() if v not in segs}
        out[i] = key.with_points({v: segs.get(v, kept.get(v, {})) for v in key.segments},
                                 dict(key.root))
    return out


def key_rotation(key: int, params: dict) -> Rotation:
    per_key = params.get("per_key") or {}
    stack = per_key.get(str(key), per_key.get(key)) if isinstance(per_key, dict) else None
    if stack is None:
        stack = params["stack"]
    if stack:
        return stack_rotation(stack)
    return cube_rotation(float(params["lam"]), float(params["beta"]), float(params["alpha"]))


def _compute_key(ctx: Any, key: int, inputs: dict, params: dict) -> dict:
    try:
        m = key_rotation(key, params)
        views = [v.strip() for v in params["views"].split(",") if v.strip()]
        return {"trace": correct_key(inputs["trace"], m, views)}
    except ValueError as e:
        raise NodeError(f"key {key}: {e}") from None


def _compute_keys(ctx: Any, keys: list[int], inputs: dict, params: dict) -> dict:
    """Batched: every dirty key's segments corrected in one pass."""
    trace = inputs["trace"]
    rots = []
    for k in keys:
        try:
            rots.append(key_rotation(k, params))
            if abs(rots[-1].inv().as_matrix()[2, 2]) < EDGE_ON:
                raise ValueError("the character's plane is seen edge-on: its depth is lost "
                                 "entirely")
        except ValueError as e:
            raise NodeError(f"key {k}: {e}") from None
    views = [v.strip() for v in params["views"].split(",") if v.strip()]
    try:
        fixed = correct_keys([trace[k] for k in keys], rots, views)
    except np.linalg.LinAlgError as e:
        raise NodeError(f"the cube turns make the correction singular: {e}") from None
    return {k: {"trace": t} for k, t in zip(keys, fixed, strict=True)}


FORESHORTENING = NodeType(
    name="rotoscope.foreshortening",
    category="rotoscope",
    doc="Project a foreshortened stick figure back into the picture plane: orient the cube "
        "to the character (λ about u, β about v, α about n, a stack in the order entered); "
        "the lost depth is solved in closed form (thesis §4.2, appendix C).",
    inputs=(Input("trace", "trace", keyed=True, doc="single-view stick trace"),),
    outputs=(Output("trace", "trace", doc="the trace as if seen square-on"),),
    params=(
        Param("lam", "float", 0.0, min=-89.0, max=89.0, widget="dial",
              doc="λ: the character's rotation about the screen u axis, degrees"),
        Param("beta", "float", 0.0, min=-89.0, max=89.0, widget="dial",
              doc="β: rotation about the screen v axis, degrees"),
        Param("alpha", "float", 0.0, min=-180.0, max=180.0, widget="dial",
              doc="α: rotation about the view normal n, degrees"),
        Param("stack", "json", [], widget="cube",
              doc='cube turns in the order entered, [["v", 30], ["u", 10], ...]; '
                  "overrides λ, β, α when not empty"),
        Param("per_key", "json", {}, doc="{frame: stack} for keys seen at another angle"),
        Param("views", "str", "", doc="views to correct, comma-separated (empty = all)"),
    ),
    keying=LOCAL,
    compute_key=_compute_key,
    compute_keys=_compute_keys,
    bypass={"trace": "trace"},
)

NODE_TYPES = [FORESHORTENING]
