"""Detected 2-D landmarks of every view (the `detections` port) and the trace suggestions
made from them.

`Detections` holds per view the source frames that were detected, (F, 33, 2) pixels (NaN
where no person) and (F, 33) confidences, plus the sync offsets (view v's source frame for
sync frame s is s + offsets[v]) and the per-frame left/right labelling applied.

`suggest_keys` turns them into stick-trace keys: one segment per mapped link per view,
provenance "detected", per-endpoint confidence; endpoints below `min_confidence` are not
offered. `merge_suggestions` puts them into an existing trace without ever replacing a
traced segment.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from nodes.anim.trace import DETECTED, TRACED, TraceKey

from .landmark_map import evaluate_spec
from .pose_detector import INDEX, MIRROR, N_LANDMARKS

# The 12 limb joints every figure has (the benchmark's leave-one-out set).
LIMB_JOINTS = ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist",
               "right_wrist", "left_hip", "right_hip", "left_knee", "right_knee",
               "left_ankle", "right_ankle")
LIMB_INDEX = np.array([INDEX[n] for n in LIMB_JOINTS])


@dataclass(frozen=True, eq=False)
class ViewDetections:
    name: str
    source: str
    size: tuple[int, int]
    fps: float
    frames: np.ndarray  # (F,) source frames detected, ascending
    points: np.ndarray  # (F, 33, 2) pixels, NaN where no person
    conf: np.ndarray  # (F, 33) in [0, 1], 0 where no person
    swapped: np.ndarray | None = None  # (F, 2) arms / legs relabelled left<->right

    def __post_init__(self) -> None:
        if self.swapped is None:
            object.__setattr__(self, "swapped", np.zeros((len(self.frames), 2), bool))

    @property
    def found(self) -> np.ndarray:
        return np.isfinite(self.points[:, 0, 0])

    def index_of(self, source_frame: int) -> int | None:
        i = int(np.searchsorted(self.frames, source_frame))
        return i if i < len(self.frames) and self.frames[i] == source_frame else None

    def dense(self, first: int, last: int) -> tuple[np.ndarray, np.ndarray]:
        """(last-first+1, 33, 2) points and (.., 33) conf over source frames first..last,
        NaN / 0 where not detected."""
        n = last - first + 1
        pts, conf = np.full((n, N_LANDMARKS, 2), np.nan), np.zeros((n, N_LANDMARKS))
        sel = (self.frames >= first) & (self.frames <= last)
        pts[self.frames[sel] - first] = self.points[sel]
        conf[self.frames[sel] - first] = self.conf[sel]
        return pts, conf

    def content_key(self) -> bytes:
        h = hashlib.blake2b(digest_size=16)
        h.update(repr((self.name, self.source, self.size, self.fps)).encode())
        for a in (self.frames, self.points, self.conf, self.swapped):
            h.update(np.ascontiguousarray(a).tobytes())
        return h.digest()


@dataclass(frozen=True, eq=False)
class Detections:
    views: dict[str, ViewDetections]
    offsets: dict[str, int] = field(default_factory=dict)  # absent = 0

    @property
    def names(self) -> list[str]:
        return list(self.views)

    def offset(self, view: str) -> int:
        return int(self.offsets.get(view, 0))

    def at(self, view: str, sync_frame: int) -> tuple[np.ndarray, np.ndarray] | None:
        """(33, 2) points, (33,) conf of a view at a sync frame, None if not detected."""
        v = self.views[view]
        i = v.index_of(int(sync_frame) + self.offset(view))
        if i is None or not v.found[i]:
            return None
        return v.points[i], v.conf[i]

    def sync_frames(self) -> list[int]:
        """Sync frames at which any view has a detection."""
        out: set[int] = set()
        for name, v in self.views.items():
            out.update((v.frames - self.offset(name)).tolist())
        return sorted(out)

    def with_views(self, views: Mapping[str, ViewDetections]) -> Detections:
        return replace(self, views=dict(views))

    def subset(self, names: list[str]) -> Detections:
        return Detections({n: self.views[n] for n in names},
                          {n: o for n, o in self.offsets.items() if n in names})

    def content_key(self) -> bytes:
        h = hashlib.blake2b(digest_size=16)
        for n in sorted(self.views):
            h.update(n.encode() + self.views[n].content_key())
        h.update(repr(sorted(self.offsets.items())).encode())
        return h.digest()


# Landmark groups swapped together: BlazePose mislabels arms or legs (or both) at a time.
ARM_GROUP = np.array([i for n, i in INDEX.items() if any(
    k in n for k in ("shoulder", "elbow", "wrist", "pinky", "index", "thumb"))
    and "foot" not in n])
LEG_GROUP = np.array([i for n, i in INDEX.items() if any(
    k in n for k in ("hip", "knee", "ankle", "heel", "foot_index"))])
GROUPS = (ARM_GROUP, LEG_GROUP)


def mirror_group(points: np.ndarray, group: np.ndarray) -> np.ndarray:
    """Left and right exchanged within one landmark group (last-but-one axis = landmarks)."""
    out = points.copy()
    out[..., group, :] = points[..., MIRROR[group], :]
    return out


def mirror_conf(conf: np.ndarray, group: np.ndarray) -> np.ndarray:
    out = conf.copy()
    out[..., group] = conf[..., MIRROR[group]]
    return out


def apply_swaps(v: ViewDetections, flip: np.ndarray) -> ViewDetections:
    """Relabel left/right where flip (F, 2) is set (arms, legs); swapped records it."""
    pts, conf = v.points.copy(), v.conf.copy()
    for g, group in enumerate(GROUPS):
        sel = flip[:, g]
        pts[sel] = mirror_group(pts[sel], group)
        conf[sel] = mirror_conf(conf[sel], group)
    return replace(v, points=pts, conf=conf, swapped=v.swapped ^ flip)


# --- trace suggestions -----------------------------------------------------------

def suggest_keys(dets: Detections, links: Mapping[str, tuple[Any, Any]], frames: list[int],
                 min_confidence: float) -> tuple[dict[int, TraceKey], dict[int, dict]]:
    """Suggested keys at sync `frames` and, per frame, what was not offered and why
    ({"view": "no person" | {"low_confidence": [links]}})."""
    keys: dict[int, TraceKey] = {}
    notes: dict[int, dict] = {}
    for f in frames:
        segs: dict[str, dict[str, np.ndarray]] = {}
        conf: dict[str, dict[str, tuple[float, float]]] = {}
        for view in dets.names:
            got = dets.at(view, f)
            if got is None:
                v = dets.views[view]
                src = f + dets.offset(view)
                notes.setdefault(f, {})[view] = (
                    "no person" if v.index_of(src) is not None
                    else f"outside the footage (source frame {src})")
                continue
            pts, c = got
            low = []
            for link, (a, b) in links.items():
                pa, ca = evaluate_spec(a, pts, c)
                pb, cb = evaluate_spec(b, pts, c)
                if min(ca, cb) < min_confidence:
                    low.append(link)
                    continue
                segs.setdefault(view, {})[link] = np.array([pa, pb])
                conf.setdefault(view, {})[link] = (round(float(ca), 3), round(float(cb), 3))
            if low:
                notes.setdefault(f, {})[view] = {"low_confidence": low}
        if segs:
            prov = {v: dict.fromkeys(ls, DETECTED) for v, ls in segs.items()}
            keys[f] = TraceKey(f, segs, provenance=prov, confidence=conf)
    return keys, notes


def merge_suggestions(existing: Mapping[int, TraceKey], suggested: Mapping[int, TraceKey]
                      ) -> tuple[dict[int, TraceKey], int]:
    """Suggestions added where the existing trace has no segment; a segment already there
    (traced or any earlier suggestion) is kept. Returns the keys and how many suggested
    segments were held back because a traced one was there."""
    out = dict(existing)
    kept = 0
    for f, sk in suggested.items():
        ek = existing.get(f)
        if ek is None:
            out[f] = sk
            continue
        segs = {v: dict(ls) for v, ls in ek.segments.items()}
        prov = {v: dict(p) for v, p in ek.provenance.items()}
        conf = {v: dict(c) for v, c in ek.confidence.items()}
        for v, ls in sk.segments.items():
            for link, seg in ls.items():
                if link in segs.get(v, {}):
                    kept += ek.provenance_of(v, link) == TRACED
                    continue
                segs.setdefault(v, {})[link] = seg
                prov.setdefault(v, {})[link] = DETECTED
                conf.setdefault(v, {})[link] = sk.confidence[v][link]
        # the trace's own headings win; a suggested one fills a link the trace left open
        heading = {**sk.heading, **ek.heading}
        out[f] = TraceKey(f, segs, ek.twist, ek.root, prov, ek.connected, conf, heading)
    return dict(sorted(out.items())), kept
