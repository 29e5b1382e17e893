"""Sanity checks on camera rigs and on what was triangulated through them.

An impossible rig (NaN or singular K, a focal length <= 0, an R that is not a rotation,
two cameras in one place, every pair of cameras seeing the scene from one direction, the
scene behind a camera) is an error before or right after triangulation: it gives garbage
points with small-looking numbers, never a usable result. A plausible rig whose result
reprojects far from the trace is a warning naming the keyframes and links.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from itertools import combinations
from typing import Any

import numpy as np

from nodes.anim.units import METRIC

ORTHONORMAL_TOL = 1e-3  # |R^T R - I| max: files with 4+ decimals pass
MIN_BASELINE_DEG = 2.0  # the angle the scene sees between two cameras
MIN_SEPARATION_M = 1e-3  # camera centres closer than this are one place
REPROJ_WARN_FRACTION = 0.015  # of the image diagonal ...
REPROJ_WARN_MIN_PX = 10.0  # ... but never below this
MAX_NAMED = 8  # keyframes / links listed in one warning
MAX_NAME = 200  # characters in a camera's name: a longer one is a pasted file
SCALE_ERROR_RATIO = 20.0  # triangulated links this many times the skeleton's: wrong unit
SCALE_WARN_RATIO = 4.0  # ... this many times larger or smaller: warned
MAX_PINHOLE_FOV_DEG = 175.0  # wider across the picture through a pinhole: not a lens


def camera_problems(cam: Any) -> list[str]:
    """What makes one camera unusable: no name (or a pasted file for one), non-finite or
    singular K, focal lengths <= 0, an R that is not a rotation, non-finite t or
    distortion, an empty image size."""
    name = getattr(cam, "name", "?")
    out: list[str] = []
    if not str(name).strip():  # a view is matched to its camera by name
        out.append("a camera has no name: each camera's name must match its view's")
    elif len(str(name)) > MAX_NAME:
        out.append(f"camera name {str(name)[:40]!r}… is {len(str(name))} characters long "
                   f"(at most {MAX_NAME})")
        name = f"{str(name)[:40]}…"
    K, R, t = (np.asarray(getattr(cam, a), float) for a in ("K", "R", "t"))
    dist = np.asarray(getattr(cam, "dist", np.zeros(5)), float)
    if K.shape != (3, 3) or not np.isfinite(K).all():
        out.append(f"camera {name!r}: K is not a finite 3x3 matrix")
    else:
        if not (K[0, 0] > 0 and K[1, 1] > 0):
            out.append(f"camera {name!r}: focal lengths fx={K[0, 0]:g}, fy={K[1, 1]:g} "
                       "must be positive")
        else:
            out += _focal_in_mm(name, K, tuple(getattr(cam, "size", (0, 0))),
                                getattr(cam, "model", "pinhole"))
        if not np.allclose(K[2], [0.0, 0.0, 1.0], atol=1e-6):
            out.append(f"camera {name!r}: K's last row is {K[2].tolist()}, not [0, 0, 1]")
    if R.shape != (3, 3) or not np.isfinite(R).all():
        out.append(f"camera {name!r}: R is not a finite 3x3 matrix")
    else:
        err = float(np.abs(R.T @ R - np.eye(3)).max())
        if err > ORTHONORMAL_TOL:
            out.append(f"camera {name!r}: R is not orthonormal (|RᵀR - I| = {err:.3g}); "
                       "it must be a rotation matrix")
        elif np.linalg.det(R) < 0:
            out.append(f"camera {name!r}: R is a reflection (det R = -1), not a rotation")
    if t.shape != (3,) or not np.isfinite(t).all():
        out.append(f"camera {name!r}: t is not three finite numbers")
    if not np.isfinite(dist).all():
        out.append(f"camera {name!r}: distortion coefficients are not finite")
    size = tuple(getattr(cam, "size", (0, 0)))
    if len(size) != 2 or min(size) <= 0:
        out.append(f"camera {name!r}: image size {size} is empty")
    return out


def _focal_in_mm(name: str, K: np.ndarray, size: tuple, model: str) -> list[str]:
    """A focal length no lens has across its picture (its narrower way): a pinhole's field
    of view past MAX_PINHOLE_FOV_DEG, a fisheye's (image radius = f x angle) past a full
    turn. Such a K
    is in millimetres (a phone's 4.25 mm written for pixels), where the views then seemed
    to film another person (cam02 of the demo: "detected in only 0 frames")."""
    if len(size) != 2 or min(size) <= 0:
        return []
    # across the picture's narrower way (a tall picture's height may see wider than any
    # lens while its width does not: a real pinhole, if a strange one)
    half = min(size[0] / K[0, 0], size[1] / K[1, 1]) / 2  # the picture's edge, in f units
    wide = (2 * half > 2 * math.pi if model == "fisheye"
            else 2 * math.degrees(math.atan(half)) > MAX_PINHOLE_FOV_DEG)
    if not wide:
        return []
    fov = math.degrees(2 * half) if model == "fisheye" else 2 * math.degrees(math.atan(half))
    return [f"camera {name!r}: focal lengths fx={K[0, 0]:g}, fy={K[1, 1]:g} px give a "
            f"{fov:.0f}° field of view across its {size[0]}x{size[1]} picture, wider than "
            "any lens: they are probably in millimetres (a phone's lens is 4-6 mm); give K "
            "in pixels (f px = f mm x image width px / sensor width mm)"]


def lens_fold(cam: Any) -> float | None:
    """The radius (px from the principal point, in true rays) at which the camera's
    radial distortion turns back on itself (the distorted radius stops growing: two rays
    meet at one pixel and undistortion there is garbage), when that is inside the field
    the picture's corners span; None when the lens model keeps growing that far."""
    K = np.asarray(cam.K, float)
    w, h = (float(v) for v in tuple(getattr(cam, "size", (0, 0))))
    dist = np.asarray(getattr(cam, "dist", np.zeros(5)), float).ravel()
    if not (np.isfinite(K).all() and np.isfinite(dist).all() and w > 0 and h > 0
            and K[0, 0] > 0 and K[1, 1] > 0) or not dist.any():
        return None
    f = float(min(K[0, 0], K[1, 1]))
    corners = np.array([[0, 0], [w, 0], [0, h], [w, h]]) - K[:2, 2]
    reach = float(np.linalg.norm(corners, axis=1).max()) / f  # normalised corner radius
    if getattr(cam, "model", "pinhole") == "fisheye":  # theta_d = theta (1 + k1 theta^2 ..)
        th = np.linspace(0, np.arctan(reach), 512)[1:]
        k = np.pad(dist, (0, max(0, 4 - dist.size)))[:4]
        rd = th * (1 + k[0] * th**2 + k[1] * th**4 + k[2] * th**6 + k[3] * th**8)
        back = np.flatnonzero(np.diff(rd) <= 0)
        return float(np.tan(th[back[0]]) * f) if back.size else None
    fold = cam.radial_curve()[2]
    return fold * f if fold < reach else None


def rig_problems(rig: Any) -> list[str]:
    """Every camera's problems, then (for metric rigs) cameras in one place."""
    out = [p for cam in rig.cameras for p in camera_problems(cam)]
    if out or not getattr(rig, "metric", True):
        return out
    for a, b in combinations(rig.cameras, 2):
        d = float(np.linalg.norm(a.center - b.center))
        if d < MIN_SEPARATION_M:
            out.append(f"cameras {a.name!r} and {b.name!r} are in one place "
                       f"({d * 1000:.3g} mm apart): nothing can be triangulated")
        elif _along(a, b.center - a.center) and _along(b, b.center - a.center):
            out.append(f"cameras {a.name!r} and {b.name!r} are on one axis, each looking "
                       "along the line between them: their rays to the scene coincide")
    return out


def _along(cam: Any, direction: np.ndarray) -> bool:
    """Whether the camera's optical axis lies along `direction` (either way)."""
    axis = np.asarray(cam.R, float)[2]
    cos = abs(float(axis @ direction)) / max(float(np.linalg.norm(direction)), 1e-300)
    return cos > np.cos(np.radians(MIN_BASELINE_DEG))


def check_rig(rig: Any) -> None:
    """ValueError listing every problem of an impossible rig."""
    problems = rig_problems(rig)
    if problems:
        raise ValueError("impossible camera rig: " + "; ".join(problems))


# --- after triangulation -----------------------------------------------------------

def _points(results: Sequence[Any]) -> np.ndarray:
    segs = [s for r in results for s in r.segments.values()]
    if not segs:
        return np.zeros((0, 3))
    p = _joined(segs)
    return p[np.isfinite(p).all(axis=1)]


def _joined(segs: list[Any]) -> np.ndarray:
    """(2n, 3) the segments' points in order."""
    try:  # (2, 3) arrays each: joined in C (the same rows: each one's values in order)
        return np.concatenate(segs, axis=0).astype(float, copy=False).reshape(-1, 3)
    except ValueError:
        return np.concatenate([np.asarray(s, float).reshape(-1, 3) for s in segs])


def scene_problems(rig: Any, results: Sequence[Any]) -> list[str]:
    """A metric rig's geometry against the triangulated scene: a camera the scene is
    behind, and no pair of cameras seeing it from two directions (baseline angle)."""
    if not getattr(rig, "metric", True):
        return []
    pts = _points(results)
    if not len(pts):
        return []
    centre = np.median(pts, axis=0)
    out = []
    for cam in rig.cameras:
        depth = pts @ np.asarray(cam.R, float)[2] + float(np.asarray(cam.t, float)[2])
        behind = float(np.mean(depth <= 0))
        if behind > 0.5:
            out.append(f"the scene is behind camera {cam.name!r} ({behind:.0%} of the "
                       "triangulated points): is it facing away, or is R/t inverted?")
    angles = {}
    for a, b in combinations(rig.cameras, 2):
        u, v = a.center - centre, b.center - centre
        cos = float(u @ v / max(np.linalg.norm(u) * np.linalg.norm(v), 1e-300))
        angles[(a.name, b.name)] = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    usable = [p for p, ang in angles.items()
              if MIN_BASELINE_DEG <= ang <= 180.0 - MIN_BASELINE_DEG]
    if angles and not usable:
        (a, b), ang = min(angles.items(), key=lambda kv: min(kv[1], 180 - kv[1]))
        out.append(f"every pair of cameras sees the scene along one line (cameras {a!r} and "
                   f"{b!r}: {ang:.2f}° apart at the scene, at least {MIN_BASELINE_DEG:g}° "
                   "needed): depth cannot be triangulated")
    return out


def scale_problems(rig: Any, results: Sequence[Any], skeleton: Any
                   ) -> tuple[str | None, str | None]:
    """(error, warning) when a metric rig's triangulated links are out of all proportion
    to the skeleton's: the median over keys and links of length / rest length beyond
    SCALE_ERROR_RATIO (a calibration in millimetres or centimetres read as metres, or a
    skeleton read in the wrong unit) is an error, beyond SCALE_WARN_RATIO either way (a
    centimetre file read as millimetres) a warning."""
    if skeleton is None or not getattr(rig, "metric", True):
        return None, None
    rest = dict(zip(skeleton.names, np.linalg.norm(skeleton.tip_offsets, axis=1).tolist(),
                    strict=True))
    # every segment at once (one norm over all of them, not one call per segment), the
    # links' rest lengths looked up in one pass over the names
    metric = [r for r in results if getattr(r, "units", "m") == "m" and r.segments]
    if not metric:
        return None, None
    names = [n for r in metric for n in r.segments]
    pts = _joined([s for r in metric for s in r.segments.values()]).reshape(-1, 2, 3)
    refs = np.array([rest.get(n, 0.0) for n in names])
    pts, refs = pts[refs > 1e-6], refs[refs > 1e-6]
    if not len(refs):
        return None, None
    length = np.linalg.norm(pts[:, 1] - pts[:, 0], axis=1)
    good = np.isfinite(length) & (length > 0)
    ratios = length[good] / refs[good]
    if len(ratios) < 3:
        return None, None
    k = float(np.median(ratios))
    if 1.0 / SCALE_WARN_RATIO < k < SCALE_WARN_RATIO:
        return None, None  # the usual case: no message to make (the height is an FK)
    said = (f"the triangulated links are {k:.3g} times the skeleton's ({skeleton.name!r}, "
            f"{skeleton.height():.3g} m tall; median over {len(ratios)} segments)")
    if k > SCALE_ERROR_RATIO:
        unit = "millimetres" if k > 300 else "centimetres"
        return (f"{said}: the calibration's lengths are probably in {unit}, read as metres — "
                "set the camera_rig's `unit` (or the skeleton's `scale`)"), None
    if not 1.0 / SCALE_WARN_RATIO < k < SCALE_WARN_RATIO:
        return None, (f"{said}: is the calibration in another unit than read (the "
                      f"camera_rig's `unit`{_unit_hint(rig, k)}) or the skeleton's `scale` "
                      "wrong?")
    return None, None


def _unit_hint(rig: Any, k: float) -> str:
    """For a TOML / EasyMocap rig (whose unit the camera_rig's `unit` sets): the unit that
    would make the links the skeleton's size, if it is one of those and not the one read."""
    imported = getattr(rig, "imported", {}) or {}
    if "unit_read" not in imported:
        return ""
    scales = METRIC
    read = str(imported.get("units", "m")).split()[0]
    if read not in scales:
        return ""
    best = min(scales, key=lambda u: abs(np.log(scales[u] * k / scales[read])))
    fits = abs(np.log(scales[best] * k / scales[read])) < np.log(2.0)
    return f": it was read in {read}, {best} fits" if fits and best != read else ""


def reprojection_threshold_px(rig: Any) -> float:
    diag = min(float(np.hypot(*c.size)) for c in rig.cameras)
    return max(REPROJ_WARN_MIN_PX, REPROJ_WARN_FRACTION * diag)


def far_links(result: Any, limit: float) -> tuple[list[str], float]:
    """(links of one keyframe whose reprojection error is beyond `limit` px, the worst)."""
    errs: Mapping[str, float] = result.reproj_px or {}
    # math.isfinite: the same answer on a float as np.isfinite, without a numpy call per link
    bad = [ln for ln, e in errs.items() if not math.isfinite(e) or e > limit]
    worst = max((float(errs[ln]) if math.isfinite(errs[ln]) else math.inf for ln in bad),
                default=0.0)
    return bad, worst


def reprojection_warning(limit: float, far: Mapping[int, tuple[list[str], float]]
                         ) -> str | None:
    """One warning naming the keyframes and links beyond the threshold (`far_links` per
    keyframe), or None."""
    bad = {int(f): ls for f, (ls, _) in far.items() if ls}
    if not bad:
        return None
    worst = max(w for _, w in far.values())
    keys = sorted(bad)
    links = sorted({ln for ls in bad.values() for ln in ls})
    more_k = f" and {len(keys) - MAX_NAMED} more" if len(keys) > MAX_NAMED else ""
    more_l = f" and {len(links) - MAX_NAMED} more" if len(links) > MAX_NAMED else ""
    return (f"reprojection error beyond {limit:.0f} px (worst {worst:.0f} px) at keyframes "
            f"{', '.join(map(str, keys[:MAX_NAMED]))}{more_k}, links "
            f"{', '.join(links[:MAX_NAMED])}{more_l}: check the rig against the footage and "
            "the traced segments there")

