"""Triangulate traced stick figures into 3D segments (thesis §3.1–3.2.2).

Three methods, set by the rig (`nodes.anim.rig.CameraRig.method`):
- `orthogonal`: the thesis's view frame `(X_front, (Y_front + Y_side) / 2, X_side)` after
  centring each window on the focal point and flipping image y. Pixel units.
- `perspective`: each endpoint back-projected as a ray from every camera; the rays are
  intersected in the least-squares sense (closest point to all rays). Metres.
- `calibrated`: linear (DLT) triangulation from the cameras' projection matrices, with
  OpenCV's `triangulatePoints` for points seen in two views; lens distortion is removed
  first with `cv2.undistortPoints`. Metres.

Per keyframe the output (`Segments3D`) holds the 3D segment (joint, tip) of every link
seen in enough views, its reprojection error in pixels (RMS over endpoints and views)
and, where metric, in millimetres (RMS distance of the 3D endpoints from the rays), and
the links missing in each view.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from nodegraph import LOCAL, Input, Keyed, KeyParts, NodeError, NodeType, Output
from nodes.anim.camera import Camera
from nodes.anim.rig import CameraRig, project_view
from nodes.anim.segments import Segments3D
from nodes.anim.small_linalg import solve_sym3
from nodes.anim.trace import segment_stack


class TraceKeyLike(Protocol):
    """What triangulation reads from a `nodes.anim.trace.TraceKey`."""

    frame: int
    segments: Mapping[str, Mapping[str, np.ndarray]]
    twist: Mapping[str, float]
    root: Mapping[str, np.ndarray]


# --- point triangulation, vectorised over any number of points -------------

def triangulate_points(rig: CameraRig, pixels: np.ndarray, seen: np.ndarray,
                       weights: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
    """pixels (V, N, 2) in rig camera order, seen (V, N) bool ->
    points (N, 3), RMS reprojection px (N,), RMS ray distance mm (N,) or None, ok (N,).

    `weights` (V, N) >= 0 (e.g. detector confidences) scale each view's DLT rows, so an
    unsure view pulls less (calibrated rigs; weight 0 = not seen)."""
    pixels = np.asarray(pixels, float)
    seen = np.asarray(seen, bool) & np.isfinite(pixels).all(axis=-1)
    if weights is not None:
        weights = np.nan_to_num(np.asarray(weights, float), nan=0.0)
        seen &= weights > 0
    rays = None
    if rig.method == "orthogonal":
        pts, ok = _orthogonal(rig, pixels, seen)
    elif rig.method == "perspective":
        pts, ok, rays = _rays(rig.cameras, pixels, seen)
    else:
        pts, ok = dlt(rig.cameras, undistort_pixels(rig.cameras, pixels, seen), seen, weights)
    err_px = _reprojection_px(rig, pts, pixels, seen & ok[None])
    err_mm = _ray_distance_mm(rig.cameras, pts, pixels, seen & ok[None], rays) \
        if rig.metric else None
    return pts, err_px, err_mm, ok


def _orthogonal(rig: CameraRig, pixels: np.ndarray, seen: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """The thesis's view frame: needs the point in both the front and the side window."""
    names = rig.names
    f, s = names.index("front"), names.index("side")
    ok = seen[f] & seen[s]
    front = _window_frame(rig, rig.cameras[f], pixels[f])
    side = _window_frame(rig, rig.cameras[s], pixels[s])
    pts = np.stack([front[:, 0], (front[:, 1] + side[:, 1]) / 2, side[:, 0]], axis=1)
    return pts, ok


def _window_frame(rig: CameraRig, cam: Camera, px: np.ndarray) -> np.ndarray:
    """Pixels -> window frame: origin at the focal point's pixel, y up."""
    from nodes.anim.rig import focal_pixel

    d = px - focal_pixel(rig, cam)
    return np.stack([d[:, 0], -d[:, 1]], axis=1)


def _rays(cameras: Sequence[Camera], pixels: np.ndarray, seen: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """Least-squares intersection of back-projected rays (closed form, by hand: OpenCV has
    no ray-intersection solver; this is the 3x3 normal equations sum (I - d d^T) X = ...).
    Also each camera's rays (origin, directions), for `_ray_distance_mm`."""
    N = pixels.shape[1]
    A = np.zeros((N, 3, 3))
    b = np.zeros((N, 3))
    rays = []
    for v, cam in enumerate(cameras):
        origin, d = cam.ray(np.where(seen[v][:, None], pixels[v], 0.0))
        rays.append((origin, d))
        M = np.eye(3) - d[:, :, None] * d[:, None, :]
        M *= seen[v][:, None, None]
        A += M
        b += M @ origin
    ok = seen.sum(axis=0) >= 2
    A[~ok] = np.eye(3)
    return solve_sym3(A, b), ok, rays  # A is symmetric: its closed form (~5x LAPACK's)


def undistort_pixels(cameras: Sequence[Camera], pixels: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """Image pixels -> ideal pinhole pixels per camera (the DLT is linear in those)."""
    out = pixels.copy()
    for v, cam in enumerate(cameras):
        if cam.distorted and seen[v].any():
            out[v][seen[v]] = cam.undistort(pixels[v][seen[v]])
    return out


def seen_patterns(seen: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct columns of (V, N) `seen` in np.unique's row order, and each point's
    pattern index. Each column is packed into one integer (first view the highest bit),
    whose order is the rows' lexicographic order: np.unique(axis=0) on the bool rows was
    a third of a long clip's DLT."""
    V = seen.shape[0]
    if V > 62:  # more views than an int64 holds bits: the general path
        patterns, inverse = np.unique(seen.T, axis=0, return_inverse=True)
        return patterns, inverse.reshape(-1)
    weights = np.left_shift(np.int64(1), np.arange(V - 1, -1, -1, dtype=np.int64))
    codes, inverse = np.unique((seen.T != 0).astype(np.int64) @ weights, return_inverse=True)
    patterns = (codes[:, None] & weights[None, :]) != 0
    return patterns, inverse.reshape(-1)


def dlt(cameras: Sequence[Camera], pixels: np.ndarray, seen: np.ndarray,
         weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Linear triangulation of any number of views, grouped by which views see each
    point; OpenCV's for unweighted pairs, a batched (weighted) SVD otherwise."""
    N = pixels.shape[1]
    pts = np.zeros((N, 3))
    ok = seen.sum(axis=0) >= 2
    patterns, inverse = seen_patterns(seen)
    for g, pattern in enumerate(patterns):
        views = np.flatnonzero(pattern)
        idx = np.flatnonzero((inverse == g) & ok)
        if len(views) < 2 or not len(idx):
            continue
        if len(views) == 2 and weights is None:
            pts[idx] = _cv2_pair(cameras[views[0]], cameras[views[1]],
                                 pixels[views[0], idx], pixels[views[1], idx])
        else:
            w = None if weights is None else weights[views][:, idx]
            pts[idx] = _dlt_many([cameras[v].P for v in views], pixels[views][:, idx], w)
    return pts, ok


def _cv2_pair(a: Camera, b: Camera, pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    import cv2

    X = cv2.triangulatePoints(a.P, b.P, np.ascontiguousarray(pa.T), np.ascontiguousarray(pb.T))
    return (X[:3] / X[3]).T


def _dlt_many(Ps: list[np.ndarray], px: np.ndarray, w: np.ndarray | None = None
              ) -> np.ndarray:
    """Homogeneous DLT for points seen in several views, batched SVD (cv2 handles only
    pairs); each view's two rows scaled by its weight `w` (V, N)."""
    rows = []
    for v, (P, uv) in enumerate(zip(Ps, px, strict=True)):
        scale = 1.0 if w is None else w[v][:, None]
        rows.append((uv[:, 0:1] * P[2] - P[0]) * scale)
        rows.append((uv[:, 1:2] * P[2] - P[1]) * scale)
    A = np.stack(rows, axis=1)  # (N, 2V, 4)
    X = np.linalg.svd(A)[2][:, -1]
    return X[:, :3] / X[:, 3:4]


def _reprojection_px(rig: CameraRig, pts: np.ndarray, pixels: np.ndarray,
                     seen: np.ndarray) -> np.ndarray:
    sq = np.zeros(pts.shape[0])
    for v, cam in enumerate(rig.cameras):
        d = project_view(rig, cam, pts) - pixels[v]
        sq += np.where(seen[v], np.einsum("ni,ni->n", d, d), 0.0)
    n = seen.sum(axis=0)
    return np.sqrt(sq / np.maximum(n, 1))


def _ray_distance_mm(cameras: Sequence[Camera], pts: np.ndarray, pixels: np.ndarray,
                     seen: np.ndarray,
                     rays: list[tuple[np.ndarray, np.ndarray]] | None = None) -> np.ndarray:
    """RMS distance of each point from its rays, mm. `rays`: each camera's, as `_rays`
    made them (from the pixels of every seen point: the same rays where `seen` holds)."""
    sq = np.zeros(pts.shape[0])
    for v, cam in enumerate(cameras):
        origin, d = rays[v] if rays is not None else \
            cam.ray(np.where(seen[v][:, None], pixels[v], 0.0))
        w = pts - origin
        perp = w - np.einsum("ni,ni->n", w, d)[:, None] * d
        sq += np.where(seen[v], np.einsum("ni,ni->n", perp, perp), 0.0)
    return 1000.0 * np.sqrt(sq / np.maximum(seen.sum(axis=0), 1))


# --- keyframes -------------------------------------------------------------

def _trace_weights(keys: Sequence[TraceKeyLike], views: list[str], links: list[str],
                   seen: np.ndarray) -> np.ndarray | None:
    """(V, K, L+1, 2) DLT weights: a detected end's confidence, 1 for traced ends (and the
    root mark); None when no key carries confidences (plain, unweighted DLT)."""
    if not any(getattr(k, "confidence", None) for k in keys):
        return None
    w = seen.astype(float)
    li = {n: i for i, n in enumerate(links)}
    for k, key in enumerate(keys):
        for v, view in enumerate(views):
            for link, c in (getattr(key, "confidence", None) or {}).get(view, {}).items():
                if link in li:
                    w[v, k, li[link]] = np.where(seen[v, k, li[link]], c, 0.0)
    return w


def triangulate_keys(rig: CameraRig, keys: Sequence[TraceKeyLike], links: Sequence[str]
                     ) -> list[Segments3D]:
    """Triangulate many keyframes at once (every endpoint of every key in one batch)."""
    views = rig.names
    links = list(links)
    K, L, V = len(keys), len(links), len(views)
    px = _trace_pixels(keys, views, links)
    seen = np.isfinite(px).all(axis=-1)
    w = _trace_weights(keys, views, links, seen)
    pts, err_px, err_mm, ok = triangulate_points(
        rig, px.reshape(V, -1, 2), seen.reshape(V, -1),
        None if w is None else w.reshape(V, -1))
    shape = (K, L + 1, 2)
    pts, ok, err_px = pts.reshape(shape + (3,)), ok.reshape(shape), err_px.reshape(shape)
    seg_ok = ok.all(axis=-1)  # (K, L+1) both endpoints triangulated
    # a zero-length 3D segment has no direction (start = end in every view): not a link
    seg_ok[:, :L] &= np.linalg.norm(pts[:, :L, 1] - pts[:, :L, 0], axis=-1) > 1e-9
    # per-link RMS over the two endpoints, for every key at once (tolist: Python floats)
    rp = np.sqrt(np.mean(err_px ** 2, axis=-1)).tolist()
    rm = None if err_mm is None else np.sqrt(np.mean(err_mm.reshape(shape) ** 2, axis=-1)).tolist()
    seg_seen = seen.all(axis=-1)  # (V, K, L+1) both endpoints traced in that view
    units = "m" if rig.metric else "px"
    origin = np.asarray(rig.focal_point, float)
    out = []
    # per key, Python lists from one conversion each (an index or flatnonzero per key
    # and view was most of this loop)
    ok_rows = seg_ok[:, :L].tolist()
    unseen = (~seg_seen[:, :, :L]).tolist()  # (V, K, L)
    root_ok = ok[:, L, 0].tolist()
    for k, key in enumerate(keys):
        have = [li for li, y in enumerate(ok_rows[k]) if y]
        missing = {view: [links[li] for li, x in enumerate(unseen[v][k]) if x]
                   for v, view in enumerate(views)}
        rows = list(pts[k])  # (L+1) views of (2, 3), made in C
        rpk = rp[k]
        out.append(Segments3D(
            frame=int(key.frame), units=units,
            segments={links[li]: rows[li] for li in have},
            reproj_px={links[li]: rpk[li] for li in have},
            reproj_mm=None if rm is None else {links[li]: rm[k][li] for li in have},
            missing=missing, root=pts[k, L, 0].copy() if root_ok[k] else None,
            twist={n: float(t) for n, t in (key.twist or {}).items()}, origin=origin.copy(),
            heading={n: float(t) for n, t in (getattr(key, "heading", None) or {}).items()}))
    return out


def _trace_pixels(keys: Sequence[TraceKeyLike], views: Sequence[str], links: list[str]
                  ) -> np.ndarray:
    """(V, K, L+1, 2, 2) traced endpoints, NaN where untraced; slot L is the root mark
    (both ends). Gathered in one pass over the traced segments and placed with one
    indexed write per kind (a write per view and link cost more than the copying)."""
    K, L = len(keys), len(links)
    px = np.full((len(views), K, L + 1, 2, 2), np.nan)
    px[:, :, :L] = segment_stack(keys, views, links).swapaxes(0, 1)
    for v, view in enumerate(views):
        for k, key in enumerate(keys):
            r = (key.root or {}).get(view)
            if r is not None:  # the root mark at both ends
                px[v, k, L] = r
    return px


def triangulate_key(rig: CameraRig, key: TraceKeyLike, links: Sequence[str]) -> Segments3D:
    return triangulate_keys(rig, [key], links)[0]


def summary(results: Sequence[Segments3D]) -> dict[str, Any]:
    """Report: mean/max reprojection error and how many links were missing per view."""
    px = [e for r in results for e in r.reproj_px.values()]
    mm = [e for r in results if r.reproj_mm for e in r.reproj_mm.values()]
    missing: dict[str, int] = {}
    for r in results:
        for view, ls in r.missing.items():
            missing[view] = missing.get(view, 0) + len(ls)
    out: dict[str, Any] = {"keyframes": len(results),
                           "reproj_px_mean": float(np.mean(px)) if px else None,
                           "reproj_px_max": float(np.max(px)) if px else None,
                           "missing_per_view": missing,
                           "per_key": {r.frame: {"reproj_px": r.reproj_px,
                                                 "reproj_mm": r.reproj_mm,
                                                 "missing": r.missing} for r in results}}
    if mm:
        out.update(reproj_mm_mean=float(np.mean(mm)), reproj_mm_max=float(np.max(mm)))
    return out


# --- node ------------------------------------------------------------------

def _summary(ctx: Any, segs: Mapping[int, Segments3D]) -> dict[str, Any]:
    """`summary` of every key from per-key parts kept between evaluations (`KeyParts`):
    a one-key edit re-makes that key's part and re-adds the totals in numpy."""
    def make(frames: list[int]) -> list[Any]:
        out = []
        for f in frames:
            r = segs[f]
            px, mm = list(r.reproj_px.values()), list((r.reproj_mm or {}).values())
            nums = (math.fsum(px), len(px), max(px, default=math.nan), math.fsum(mm),
                    len(mm), max(mm, default=math.nan))
            mix = tuple((v, len(ls)) for v, ls in r.missing.items())
            out.append(({"reproj_px": r.reproj_px, "reproj_mm": r.reproj_mm,
                         "missing": r.missing}, nums, mix, None))
        return out

    parts = KeyParts.kept(ctx, "summary", 6).update(_frames(segs), _changed(ctx), make)
    n_px, n_mm = parts.total(1), parts.total(4)
    missing: dict[str, int] = {}
    for mix, times in parts.tallies().items():  # keys share a few mixes
        for v, n in mix:
            missing[v] = missing.get(v, 0) + n * times
    out: dict[str, Any] = {"keyframes": len(parts),
                           "reproj_px_mean": parts.total(0) / n_px if n_px else None,
                           "reproj_px_max": parts.top(2), "missing_per_view": missing,
                           "per_key": parts.entries()}
    if n_mm:
        out.update(reproj_mm_mean=parts.total(3) / n_mm, reproj_mm_max=parts.top(5))
    return out


def _frames(values: Mapping[int, Any]) -> list[int]:
    return values.keys_sorted if isinstance(values, Keyed) else sorted(values)


def _changed(ctx: Any) -> list[int] | None:
    """The keys the engine says changed since this node's last `finish` (None: all)."""
    return getattr(ctx, "changed", None)


def _links_for(key: TraceKeyLike, skeleton: Any) -> list[str]:
    if skeleton is not None:
        return list(skeleton.links)
    return sorted({n for segs in key.segments.values() for n in segs})


def rig_for_trace(rig: CameraRig, trace_meta: Any) -> tuple[CameraRig, list[str]]:
    """The rig checked against the trace's views (names must match: a ValueError says
    which do not) and fitted to their footage sizes (`nodes.anim.rig.fit_rig`)."""
    from nodes.anim.rig import check_views, fit_rig, view_sizes

    from .rig_checks import check_rig

    check_rig(rig)  # an impossible rig is an error, not garbage points
    views = trace_meta.get("views", {}) if isinstance(trace_meta, Mapping) else {}
    if views and rig.method == "calibrated":
        check_views(rig, list(views))
    return fit_rig(rig, view_sizes(trace_meta))


def fitted_rig(ctx: Any, inputs: dict) -> tuple[CameraRig, list[str]]:
    """A node's `rig` input fitted to its `trace` input's views (`rig_for_trace`)."""
    meta = (getattr(ctx, "meta", None) or {}).get("trace")
    if meta is None:
        meta = getattr(inputs["trace"], "meta", None)
    # The checks and the fit cost ~1 ms; a node asks several times per evaluation (and
    # per key on the per-key path). Kept while the rig and trace header are the same
    # objects, or the engine says neither changed since the node's last evaluation.
    memo = getattr(ctx, "memo", None)
    kept = memo.get("fitted_rig") if isinstance(memo, dict) else None
    if kept is not None and kept[0] is inputs["rig"] and (
            kept[1] is meta or getattr(ctx, "changed", None) is not None):
        return kept[2]
    last = _LAST_FIT[0] if _LAST_FIT else None
    if last is not None and last[0] is inputs["rig"] and last[1] is meta:
        fitted = last[2]  # the node upstream fitted these same objects
    else:
        try:
            fitted = rig_for_trace(inputs["rig"], meta)
        except ValueError as exc:
            raise NodeError(str(exc)) from None
        _LAST_FIT[:] = [(inputs["rig"], meta, fitted)]
    if isinstance(memo, dict):
        memo["fitted_rig"] = (inputs["rig"], meta, fitted)
    return fitted


# The last fit made in this process, by the identity of its rig and trace header (both
# held, so neither id can be reused): the triangulation and the solve downstream of it
# fit the same rig objects to the same header in one evaluation.
_LAST_FIT: list[tuple[Any, Any, tuple[CameraRig, list[str]]]] = []


def _key(ctx: Any, key: int, inputs: dict, params: dict) -> dict:
    tk = inputs["trace"]
    rig, _ = fitted_rig(ctx, inputs)
    return {"segments": triangulate_key(rig, tk, _links_for(tk, inputs["skeleton"]))}


def _keys(ctx: Any, keys: list[int], inputs: dict, params: dict) -> dict:
    """Batched: every dirty key in one triangulation (grouped by link set when the links
    come from the trace itself)."""
    trace, sk = inputs["trace"], inputs["skeleton"]
    rig, _ = fitted_rig(ctx, inputs)  # names checked, calibration fitted to the footage
    groups: dict[tuple[str, ...], list[int]] = {}
    for k in keys:
        groups.setdefault(tuple(_links_for(trace[k], sk)), []).append(k)
    out = {}
    for links, ks in groups.items():
        for k, seg in zip(ks, triangulate_keys(rig, [trace[k] for k in ks], links), strict=True):
            out[k] = {"segments": seg}
    return out


def _finish(ctx: Any, keyed: dict, inputs: dict, params: dict) -> dict:
    rig, notes = fitted_rig(ctx, inputs)
    header = getattr(inputs["trace"], "meta", None) or {}
    views = header.get("views", {}) if isinstance(header, Mapping) else {}
    for name in rig.names:
        info = views.get(name)
        if views and info is None:
            ctx.warn(f"rig camera {name!r} has no view in the trace (views: {sorted(views)})")
        elif info is not None and tuple(info.size) != tuple(rig.camera(name).size):
            ctx.warn(f"view {name!r} is {tuple(info.size)} px but the rig's camera is "
                     f"{tuple(rig.camera(name).size)} px")
    for note in notes:
        ctx.warn(note)
    _check_result(ctx, rig, keyed["segments"], inputs.get("skeleton"))
    report = _summary(ctx, keyed["segments"])
    report["method"] = rig.method
    report["views"] = rig.names
    _never_silent(ctx, inputs, keyed, rig, report)
    if notes:
        report["image_fit"] = notes
    return {"report": report}


def _check_result(ctx: Any, rig: CameraRig, segs: Mapping[int, Segments3D],
                  skeleton: Any = None) -> None:
    """The scene behind a camera or seen along one line: error; far reprojection: a
    warning naming keyframes and links (`rig_checks`). Per key, the far links are kept in
    per-key parts kept between evaluations (`KeyParts`), so an edit re-checks its keys."""
    from .rig_checks import (
        far_links,
        reprojection_threshold_px,
        reprojection_warning,
        scale_problems,
        scene_problems,
    )

    frames = _frames(segs)
    step = max(1, len(frames) // 64)  # the scene's geometry from a bounded sample of keys
    sample = frames[::step]
    kept = ctx.memo.get("scene")
    changed = _changed(ctx)
    if kept is not None and changed is not None and kept[0] == sample and not (
            set(changed) & set(sample)):
        # an edit away from the sampled keys (the rig and skeleton as before: else
        # `changed` is None): the same answers
        problems, (error, warning) = kept[1], kept[2]
    else:
        sampled = [segs[f] for f in sample]
        problems = scene_problems(rig, sampled)
        error, warning = scale_problems(rig, sampled, skeleton)
        ctx.memo["scene"] = (sample, problems, (error, warning))
    if problems:
        raise NodeError("impossible camera rig for this trace: " + "; ".join(problems))
    if error:
        raise NodeError(error)
    if warning:
        ctx.warn(warning)
    limit = reprojection_threshold_px(rig)  # the rig's: a change of it re-makes every key

    def make(frames: list[int]) -> list[Any]:
        far = [far_links(segs[f], limit) for f in frames]
        return [(None, (), None, e if e[0] else None) for e in far]

    parts = KeyParts.kept(ctx, "far_links").update(frames, _changed(ctx), make)
    warning = reprojection_warning(limit, parts.notes())
    if warning:
        ctx.warn(warning)


TRIANGULATE = NodeType(
    name="rotoscope.triangulate", category="rotoscope",
    doc="Combine the traced views into 3D segments per link: orthogonal (thesis view "
        "frame, pixels), perspective (rays from distance + FOV) or any number of "
        "calibrated cameras (lens distortion removed, N-view DLT); reports "
        "reprojection error per segment and links missing per view.",
    inputs=(Input("trace", "trace", keyed=True, doc="stick trace keyframes"),
            Input("rig", "camera_rig", doc="cameras and method"),
            Input("skeleton", "skeleton", optional=True,
                  doc="links to expect (missing ones are reported); default: as traced")),
    outputs=(Output("segments", "segments3d"),
             Output("report", "report", keyed=False)),
    keying=LOCAL, compute_key=_key, compute_keys=_keys, finish=_finish,
)


NODE_TYPES = [TRIANGULATE]


def _never_silent(ctx: Any, inputs: dict, keyed: dict, rig: CameraRig, report: dict) -> None:
    """Refuse a trace nothing can be solved from; warn of untriangulable links."""
    from .solve_warnings import trace_gaps

    part, lines, error = trace_gaps(inputs["skeleton"], inputs["trace"], keyed["segments"],
                                    rig.names, min_views=2,
                                    parts=KeyParts.kept(ctx, "trace_gaps"),
                                    changed=_changed(ctx))
    if error:
        raise NodeError(error)
    report.update(part)
    for line in lines:
        ctx.warn(line)

