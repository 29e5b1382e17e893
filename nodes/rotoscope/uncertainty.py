"""How far off each solved link direction may be: per link and keyframe, in degrees.

First-order error propagation from the pixels to the link direction. Each endpoint X of
a link seen in view v is pinned across that view's ray r_v with a stiffness of
(f_v / Z_v)² per square pixel (focal length over depth: pixels per metre there), so

    information(X) = Σ_v (f_v / Z_v)² (I − r_v r_vᵀ),   Cov(X) = σ² information(X)⁻¹

(orthographic views: unit stiffness across the view axis). Two views whose rays nearly
agree leave X loose along them; a short segment in pixels turns a given endpoint error
into a big angle. The direction u = (T − X) / ℓ then has

    Cov(u) = Π (Cov(X) + Cov(T)) Π / ℓ²,   Π = I − u uᵀ,   σ_dir = √trace Cov(u)

(the RMS angle error, radians). σ (pixels) is estimated from the link's reprojection
residual, pooled with a prior guess so that a lucky near-zero residual on two redundant
coordinates does not claim perfection. Reported with the three causes it combines: the
segment's pixel length, the angle between the views' rays, and the residual.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from nodes.anim.motion import Pose, forward_kinematics
from nodes.anim.rig import CameraRig, project_view
from nodes.anim.skeleton import Skeleton
from nodes.anim.small_linalg import cross3, inverse_sym3
from nodes.anim.trace import TraceKey, segment_stack

PRIOR_SIGMA_PX = 1.0  # a careful tracer's click error
PRIOR_DOF = 2.0  # how many residual coordinates that guess is worth


@dataclass(frozen=True, eq=False)
class LinkUncertainty:
    frames: np.ndarray  # (K,)
    links: tuple[str, ...]  # (L,)
    deg: np.ndarray  # (K, L) RMS direction uncertainty, degrees (NaN: not traced twice)
    length_px: np.ndarray  # (K, L) mean pixel length of the segment over the views
    ray_angle_deg: np.ndarray  # (K, L) widest angle between two views' rays at the link
    residual_px: np.ndarray  # (K, L) RMS reprojection residual of its endpoints
    sigma_px: np.ndarray  # (K, L) pixel error used (residual pooled with the prior)

    def worst(self, n: int = 5) -> list[tuple[int, str, float]]:
        """The n (frame, link, degrees) most worth re-tracing."""
        flat = np.where(np.isfinite(self.deg), self.deg, -1.0).ravel()
        order = np.argsort(flat)[::-1][:n]
        L = len(self.links)
        return [(int(self.frames[i // L]), self.links[i % L], float(flat[i]))
                for i in order if flat[i] >= 0]

    def report(self) -> dict[str, Any]:
        return {"uncertainty_deg_mean": _f(np.nanmean(self.deg)) if np.isfinite(self.deg).any()
                else None, "worst": self.worst(), "per_key": self.per_key()}

    def per_key(self) -> dict[int, dict[str, dict[str, float | None]]]:
        """{frame: {link: deg, length_px, ray_angle_deg, residual_px}} for traced links.
        Built from Python lists (one conversion per array, not per value: K x L entries)."""
        cols = [_finite_or_none(a) for a in (self.deg, self.length_px, self.ray_angle_deg,
                                             self.residual_px)]
        traced = np.isfinite(self.length_px).tolist()
        links = self.links
        return {int(f): {name: {"deg": d, "length_px": n, "ray_angle_deg": a, "residual_px": r}
                         for name, d, n, a, r, t in zip(links, *rows, tr, strict=True) if t}
                for f, *rows, tr in zip(self.frames.tolist(), *cols, traced, strict=True)}


def _f(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _finite_or_none(a: np.ndarray) -> list[list[float | None]]:
    """(K, L) -> nested lists of floats, None where not finite."""
    a = np.asarray(a, float)
    whole = np.isfinite(a).all(axis=1).tolist()  # rows kept as they are: no step per value
    # x - x is 0 for a finite float, NaN for NaN and ±inf
    return [row if ok else [x if x - x == 0 else None for x in row]
            for row, ok in zip(a.tolist(), whole, strict=True)]


def _observed(rig: CameraRig, keys: Sequence[TraceKey], links: Sequence[str]
              ) -> tuple[np.ndarray, np.ndarray]:
    """pixels (K, V, L, 2, 2), seen (K, V, L)."""
    px = segment_stack(keys, rig.names, links)
    return px, np.isfinite(px).all(axis=(-1, -2))


def _endpoints(rig: CameraRig, skeleton: Skeleton, keys: Sequence[TraceKey],
               poses: Sequence[Pose] | None, px: np.ndarray, seen: np.ndarray,
               ends: np.ndarray | None = None) -> np.ndarray:
    """(K, L, 2, 3) link endpoints: `ends` (the poses' when already made), the solved
    pose's, else triangulated link by link."""
    idx = skeleton.link_indices
    if poses is not None and ends is not None:
        return np.asarray(ends, float).reshape(len(poses), len(idx), 2, 3)
    if poses is not None:
        roots = np.array([p.root for p in poses]).reshape(-1, 3)
        quats = np.array([p.quats for p in poses]).reshape(-1, len(skeleton), 4)
        joints, tips = forward_kinematics(skeleton, roots, quats, with_tips=True)
        return np.stack([joints[:, idx], tips[:, idx]], axis=2)
    from .triangulate import triangulate_points

    K, V, L = seen.shape
    flat = np.nan_to_num(px).transpose(1, 0, 2, 3, 4).reshape(V, -1, 2)
    vis = np.repeat(seen.transpose(1, 0, 2)[..., None], 2, axis=-1).reshape(V, -1)
    pts = triangulate_points(rig, flat, vis)[0]
    return pts.reshape(K, L, 2, 3)


def link_uncertainty(rig: CameraRig, skeleton: Skeleton, keys: Sequence[TraceKey],
                     poses: Sequence[Pose] | None = None, prior_sigma_px: float = PRIOR_SIGMA_PX,
                     ends: np.ndarray | None = None) -> LinkUncertainty:
    """Per link and keyframe direction uncertainty. `poses` (same order as `keys`): judge
    the solved figure (its endpoints and residuals); else each link triangulated alone.
    Orthogonal rigs work in view-frame pixels (pass no poses: they are in metres).
    `ends`: the poses' (K, L, 2, 3) link joints and tips when the caller already has them."""
    links = tuple(skeleton.links)
    px, seen = _observed(rig, keys, links)
    ends = _endpoints(rig, skeleton, keys, poses, px, seen, ends)  # (K, L, 2, 3)
    K, V, L = seen.shape
    info = np.zeros((K, L, 2, 3, 3))
    rays = np.zeros((K, V, L, 3))
    sq = np.zeros((K, L))
    length = np.zeros((K, L))
    for v, cam in enumerate(rig.cameras):
        if rig.method == "orthogonal":
            r = np.broadcast_to(cam.R[2], ends.shape)
            stiff = np.ones(ends.shape[:-1])
        else:
            d = ends - cam.center
            depth = np.linalg.norm(d, axis=-1)
            r = d / np.maximum(depth, 1e-12)[..., None]
            z = (ends @ cam.R.T + cam.t)[..., 2]
            stiff = (cam.K[0, 0] / np.maximum(z, 1e-9)) ** 2
        w = seen[:, v, :, None] * stiff
        info += w[..., None, None] * (np.eye(3) - r[..., :, None] * r[..., None, :])
        rays[:, v] = r.mean(axis=2)
        pred = project_view(rig, rig.cameras[v], ends)
        e = np.where(seen[:, v, :, None, None], pred - np.nan_to_num(px[:, v]), 0.0)
        sq += (e ** 2).sum(axis=(-1, -2))
        seg = np.nan_to_num(px[:, v, :, 1] - px[:, v, :, 0])
        length += np.where(seen[:, v], np.linalg.norm(seg, axis=-1), 0.0)
    n_views = seen.sum(axis=1)
    ncoord = 4 * n_views
    redundancy = np.maximum(ncoord - 6, 0)
    sigma2 = (PRIOR_DOF * prior_sigma_px ** 2 + sq) / (PRIOR_DOF + redundancy)
    ok = n_views >= 2
    safe = np.where(ok[..., None, None, None], info, np.eye(3))
    cov = inverse_sym3(safe).sum(axis=2) * sigma2[..., None, None]  # Cov(X) + Cov(T)
    vec = ends[:, :, 1] - ends[:, :, 0]
    ell = np.linalg.norm(vec, axis=-1)
    u = vec / np.maximum(ell, 1e-12)[..., None]
    # trace(Π C Π) = trace(C Π) = trace C − uᵀ C u (Π symmetric, idempotent): no batched
    # 3x3 matrix products (~560 tiny ones at 18 keys, most of this function)
    tr = cov[..., 0, 0] + cov[..., 1, 1] + cov[..., 2, 2]
    ucu = np.einsum("kli,klij,klj->kl", u, cov, u)
    deg = np.rad2deg(np.sqrt(np.maximum(tr - ucu, 0.0)) / np.maximum(ell, 1e-12))
    angle = _widest_angle(rays, seen)
    with np.errstate(invalid="ignore"):
        residual = np.sqrt(sq / np.maximum(ncoord / 2, 1))  # per endpoint and view
        return LinkUncertainty(np.array([k.frame for k in keys], np.int64), links,
                               np.where(ok, deg, np.nan),
                               np.where(n_views > 0, length / np.maximum(n_views, 1), np.nan),
                               np.where(ok, angle, np.nan), np.where(n_views > 0, residual, np.nan),
                               np.sqrt(sigma2))


def _widest_angle(rays: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """(K, V, L, 3) mean ray per view -> (K, L) widest pairwise angle, degrees."""
    K, V, L = seen.shape
    best = np.zeros((K, L))
    for a in range(V):
        for b in range(a + 1, V):
            c = cross3(rays[:, a], rays[:, b])
            cross = np.sqrt(c[..., 0] ** 2 + c[..., 1] ** 2 + c[..., 2] ** 2)
            ang = np.rad2deg(np.arctan2(cross, np.einsum("kli,kli->kl", rays[:, a], rays[:, b])))
            best = np.where(seen[:, a] & seen[:, b], np.maximum(best, ang), best)
    return best
