"""The preview renderer: the figure drawn with OpenCV (no GL) from a framing camera or over
the footage of one rig camera, and the PNG / MP4 files (node `output.preview`: preview.py).

Views: front, side, top (plan: +X right, +Z down the picture), orbit (turns about the
motion's centre over the animation), or `source`: over the footage of one rig camera
with the traced stick figure (green) and the solved figure (orange) drawn on it, so the
animator sees the match. Pictures: one frame, or the thesis's multiple-exposure view
(Fig. 3.2: the figure at each keyframe in one picture, older ones fainter). A floor grid,
the root's ground path and footprints are drawn under the figure; the frame number and
node name are burned in.

Footprints (duck-typed; nodes/editing/footprints.py's `Footprints` fits): an
iterable — or an object with `.prints`, `.footprints` or `.items` — of entries (mappings
or objects) with `position` (x, y, z) or (x, z) on the ground, metres; optional
`heading` (degrees of yaw about +Y, 0 = toes toward +Z) or `heading_rad`; optional
`side` ("left"/"right"); optional `start` or `frame` (drawn only from that frame on in
an animation).
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nodegraph import NodeError
from nodes.anim import Clip
from nodes.anim.camera import Camera, intrinsics, look_at

VIEWS = ("front", "side", "top", "orbit", "source")
MODES = ("still", "animation", "exposure")

# BGR colours (OpenCV)
BACKGROUND = (236, 232, 228)
GRID = (190, 184, 178)
PATH = (200, 120, 40)
SOLVED = (40, 120, 230)  # orange
TRACED = (60, 190, 60)  # green
LEFT_FOOT, RIGHT_FOOT = (180, 90, 170), (70, 150, 200)
LABEL = (235, 235, 235)  # burned-in label text (on its darkened box)


@dataclass(frozen=True)
class Footprint:
    position: np.ndarray  # (3,) on the floor
    heading: float = 0.0  # radians about +Y; 0 faces +Z
    side: str = ""
    frame: int | None = None


def _get(item: Any, *names: str) -> Any:
    for n in names:
        if isinstance(item, Mapping) and n in item:
            return item[n]
        if hasattr(item, n):
            return getattr(item, n)
    return None


def footprints_from(value: Any) -> list[Footprint]:
    """Read any footprints value described in the module doc; unreadable entries raise."""
    if value is None:
        return []
    for attr in ("prints", "footprints", "items"):
        inner = getattr(value, attr, None)
        if inner is not None and not callable(inner):
            value = inner
            break
    out = []
    for k, item in enumerate(value if isinstance(value, Iterable) else []):
        pos = _get(item, "position", "pos", "point")
        if pos is None:
            raise ValueError(f"footprint {k} has no position")
        p = np.asarray(pos, float).ravel()
        p = np.array([p[0], 0.0, p[1]]) if p.size == 2 else p[:3]
        heading = _get(item, "heading_rad")
        if heading is None:
            deg = _get(item, "heading", "heading_deg")
            heading = np.deg2rad(float(deg)) if deg is not None else 0.0
        side = str(_get(item, "side", "foot") or "")
        frame = _get(item, "start", "frame")
        out.append(Footprint(p, float(heading), side, None if frame is None else int(frame)))
    return out


# --- cameras -------------------------------------------------------------------------

def framing_camera(view: str, points: np.ndarray, size: tuple[int, int] = (640, 480),
                   fov_deg: float = 40.0, angle_deg: float = 0.0, margin: float = 1.1,
                   centre: np.ndarray | None = None, radius: float | None = None) -> Camera:
    """A camera of `view` (front/side/top/orbit) that shows all of `points`.

    Front, side and orbit follow docs/design.md §5 "Cameras" (front on +Z looking -Z;
    side on -X looking +X; orbit angle 0 = front, 90 = side)."""
    pts = np.asarray(points, float).reshape(-1, 3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    c = (lo + hi) / 2 if centre is None else np.asarray(centre, float)
    r = max(float(np.linalg.norm(pts - c, axis=1).max()) if radius is None else radius, 0.1)
    w, h = size
    half = np.arctan(np.tan(np.deg2rad(fov_deg) / 2) * min(w, h) / w)  # narrower half-angle
    d = r * margin / np.sin(half)
    K = intrinsics(fov_deg, size)
    if view == "front":
        return look_at("front", c + [0, 0, d], c, K, size)
    if view == "side":
        return look_at("side", c + [-d, 0, 0], c, K, size)
    if view == "top":
        return look_at("top", c + [0, d, 0], c, K, size, up=np.array([0.0, 0.0, -1.0]))
    if view == "orbit":
        a = np.deg2rad(angle_deg)
        pos = c + [-d * np.sin(a) * np.cos(0.3), d * np.sin(0.3), d * np.cos(a) * np.cos(0.3)]
        return look_at(f"orbit{angle_deg:g}", pos, c, K, size)
    raise ValueError(f"unknown view {view!r}; use one of {VIEWS[:-1]}")


def project_visible(cam: Camera, points: np.ndarray, near: float = 0.05
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) pixels and (N,) bool: in front of the camera."""
    pts = np.asarray(points, float).reshape(-1, 3)
    depth = cam.to_camera(pts)[:, 2]
    return cam.project(pts).reshape(-1, 2), depth > near


# --- drawing -------------------------------------------------------------------------

def _pt(p: np.ndarray) -> tuple[int, int]:
    return int(round(float(p[0]))), int(round(float(p[1])))


def _clip_px(img: np.ndarray, uv: np.ndarray) -> bool:
    h, w = img.shape[:2]
    return bool(np.all(np.abs(uv) < 8 * max(w, h)))  # keep cv2 away from huge coordinates


def draw_polyline(img: np.ndarray, cam: Camera, points: np.ndarray, color, thickness: int = 1,
                  samples: int = 1) -> None:
    """A 3D polyline, each segment split into `samples` pieces so perspective stays right
    and pieces behind the camera are dropped."""
    pts = np.asarray(points, float)
    if samples > 1:
        t = np.linspace(0, 1, samples + 1)[:-1]
        seg = [a + (b - a) * t[:, None] for a, b in zip(pts[:-1], pts[1:], strict=True)]
        pts = np.concatenate(seg + [pts[-1:]])
    px, ok = _pixel_array(img, cam, pts)
    _draw_segments(img, px, ok, color, thickness)


def _pixel_array(img: np.ndarray, cam: Camera, pts: np.ndarray) -> tuple[np.ndarray,
                                                                          np.ndarray]:
    """(N, 2) int pixels (0 where not drawable), (N,) bool: drawable."""
    uv, ok = project_visible(cam, pts)
    # The per-point tests at once (a Python test per segment was most of a preview's time).
    h, w = img.shape[:2]
    ok = ok & np.all(np.abs(uv) < 8 * max(w, h), axis=1)
    return np.where(ok[:, None], np.round(np.nan_to_num(uv)), 0).astype(int), ok


def _draw_segments(img: np.ndarray, px: np.ndarray, ok: np.ndarray, color,
                   thickness: int) -> None:
    """cv2.line(px[k], px[k + 1], anti-aliased) for every k whose two ends are drawable,
    in order, as one polylines call whose polylines are those two-point pieces: OpenCV
    draws a two-point polyline exactly as cv2.line (both end caps, at any thickness), so
    the pixels are the same, without a Python call per piece (a long clip's path is
    drawn whole on every rendered frame of its preview). The pieces go as one (n, 2, 2)
    array, whose rows OpenCV's InputArrayOfArrays reads as the n polylines: the same
    pixels as the list of them, without making n arrays and converting each (a third of
    the orbit preview's path at 2,016 keys)."""
    import cv2

    k = np.flatnonzero(ok[:-1] & ok[1:])
    if len(k):
        pieces = np.stack([px[k], px[k + 1]], axis=1).astype(np.int32)  # (n, 2, 2)
        cv2.polylines(img, pieces, False, color, thickness, cv2.LINE_AA)


def _draw_thin_runs(img: np.ndarray, px: np.ndarray, drawn: np.ndarray, color) -> None:
    """cv2.line(px[k], px[k + 1], thickness 1, anti-aliased) for every k where `drawn`,
    in order, as one polylines call over the runs of drawn pieces: at thickness 1 OpenCV
    draws each piece of a polyline exactly as cv2.line draws it (the end caps that make
    thick polylines differ are not drawn), without a Python call per piece."""
    import cv2

    edges = np.diff(np.concatenate([[0], drawn.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    if len(starts):
        pts = px.astype(np.int32)
        cv2.polylines(img, [pts[a:b + 1] for a, b in zip(starts, ends, strict=True)], False,
                      color, 1, cv2.LINE_AA)


MAX_GRID_LINES = 2000  # a finer grid is a solid floor at any preview size


def draw_floor_grid(img: np.ndarray, cam: Camera, lo: np.ndarray, hi: np.ndarray,
                    step: float = 0.5, samples: int = 16) -> None:
    """Grid lines on y = 0 covering [lo, hi] in x and z (rounded out to the step), each
    drawn as `draw_polyline` would with `samples` pieces; all projected in one go (a call
    per grid line was most of a small preview's time)."""
    if step <= 0:
        return
    extent = hi[0] - lo[0] + hi[2] - lo[2]  # metres of floor the lines cross, both ways
    if not extent / step < MAX_GRID_LINES:  # a step of 1e-300 m asked numpy for 1e300 lines
        raise NodeError(f"a floor grid step of {step:g} m draws ~{extent / step:.3g} lines "
                        f"over this floor (at most {MAX_GRID_LINES}); use a step of at least "
                        f"{extent / MAX_GRID_LINES:.2g} m, or 0 for none")
    x0, x1 = np.floor(lo[0] / step) * step, np.ceil(hi[0] / step) * step
    z0, z1 = np.floor(lo[2] / step) * step, np.ceil(hi[2] / step) * step
    xs, zs = np.arange(x0, x1 + step / 2, step), np.arange(z0, z1 + step / 2, step)
    ends = np.array([[[x, 0, z0], [x, 0, z1]] for x in xs]
                    + [[[x0, 0, z], [x1, 0, z]] for z in zs], float).reshape(-1, 2, 3)
    a, b = ends[:, :1], ends[:, 1:]
    t = np.linspace(0, 1, samples + 1)[:-1]
    lines = np.concatenate([a + (b - a) * t[None, :, None], b], axis=1)  # (L, samples+1, 3)
    px, ok = _pixel_array(img, cam, lines.reshape(-1, 3))
    # piece j of line i joins points i*n+j and i*n+j+1; the last slot of each line stays
    # False, so no run crosses from one grid line into the next
    n = samples + 1
    ok = ok.reshape(-1, n)
    drawn = np.zeros(ok.shape, bool)
    drawn[:, :-1] = ok[:, :-1] & ok[:, 1:]
    _draw_thin_runs(img, px, drawn.ravel(), GRID)


def draw_footprint(img: np.ndarray, cam: Camera, fp: Footprint, length: float = 0.24,
                   width: float = 0.09) -> None:
    import cv2

    fwd = np.array([np.sin(fp.heading), 0.0, np.cos(fp.heading)])
    right = np.array([fwd[2], 0.0, -fwd[0]])
    c = np.array([fp.position[0], 0.0, fp.position[2]])
    corners = np.array([c + fwd * length / 2 + right * width / 2,
                        c + fwd * length / 2 - right * width / 2,
                        c - fwd * length / 2 - right * width / 2,
                        c - fwd * length / 2 + right * width / 2])
    uv, ok = project_visible(cam, corners)
    if ok.all() and _clip_px(img, uv):
        colour = LEFT_FOOT if fp.side.lower().startswith("l") else RIGHT_FOOT
        cv2.fillConvexPoly(img, np.round(uv).astype(np.int32), colour, cv2.LINE_AA)


def bones(clip: Clip) -> list[tuple[int, int, bool]]:
    """(a, b, to_tip): parent->joint segments (non-zero length), and joint->end-site tips."""
    skel = clip.skeleton
    lengths = np.linalg.norm(skel.offsets, axis=1)
    out = [(j.parent, i, False) for i, j in enumerate(skel.joints)
           if j.parent >= 0 and lengths[i] > 1e-9]
    out += [(i, i, True) for i, j in enumerate(skel.joints) if j.end_site is not None]
    return out


def draw_figure(img: np.ndarray, cam: Camera, joints: np.ndarray, tips: np.ndarray,
                segments: list[tuple[int, int, bool]], color, thickness: int = 3) -> None:
    """Stick figure: bones as lines, joints as dots."""
    import cv2

    uv, ok = project_visible(cam, joints)
    tuv, tok = project_visible(cam, tips)
    for a, b, to_tip in segments:
        pa, pb = uv[a], (tuv[b] if to_tip else uv[b])
        if ok[a] and (tok[b] if to_tip else ok[b]) and _clip_px(img, np.array([pa, pb])):
            cv2.line(img, _pt(pa), _pt(pb), color, thickness, cv2.LINE_AA)
    r = max(2, thickness)
    for k in np.flatnonzero(ok):
        if _clip_px(img, uv[k:k + 1]):
            cv2.circle(img, _pt(uv[k]), r, color, -1, cv2.LINE_AA)


def draw_trace_key(img: np.ndarray, key: Any, view: str, thickness: int = 2) -> None:
    """The animator's traced segments of one keyframe in one view (pixels)."""
    import cv2

    segs = getattr(key, "segments", {}).get(view, {})
    for seg in segs.values():
        a, b = np.asarray(seg, float)
        cv2.line(img, _pt(a), _pt(b), TRACED, thickness, cv2.LINE_AA)
        cv2.circle(img, _pt(a), thickness + 1, TRACED, -1, cv2.LINE_AA)


def burn_label(img: np.ndarray, text: str, corner: str = "top") -> None:
    """The label in one pass of light text on a dark box. (An outline drawn as a second,
    thicker pass does not line up: a Hershey glyph's advance grows with its thickness, so
    the two passes drift apart along the line and every glyph shows a ghost.)"""
    import cv2

    h = img.shape[0]
    scale = max(0.4, h / 720)
    thick = max(1, int(round(scale)))
    font = cv2.FONT_HERSHEY_SIMPLEX
    (tw, th), base = cv2.getTextSize(text, font, scale, thick)
    pad = max(3, int(5 * scale))
    x = int(10 * scale)
    y = int(10 * scale) + th + pad if corner == "top" else h - int(10 * scale) - base - pad
    x0, y0 = x - pad, y - th - pad
    x1, y1 = min(img.shape[1] - 1, x + tw + pad), min(h - 1, y + base + pad)
    box = img[max(0, y0):y1, max(0, x0):x1]
    box[:] = (0.35 * box).astype(img.dtype)  # darkened, the footage still shows through
    cv2.putText(img, text, (x, y), font, scale, LABEL, thick, cv2.LINE_AA)


def composite(img: np.ndarray, layer: tuple[np.ndarray, np.ndarray], color) -> None:
    """Blend `color` into `img` by a coverage layer (pixel indices, alpha per pixel), in
    place: a path drawn once, laid over each frame's footage."""
    idx, alpha = layer
    if not len(idx):
        return
    flat = img.reshape(-1, 3)
    px = flat[idx].astype(np.float32)
    flat[idx] = np.rint(px + (np.asarray(color, np.float32) - px) * alpha).astype(np.uint8)
    if not np.shares_memory(flat, img):  # a picture that is not one block: reshape copied
        img[...] = flat.reshape(img.shape)


# --- the scene -----------------------------------------------------------------------

@dataclass
class PreviewOptions:
    view: str = "front"
    size: tuple[int, int] = (640, 480)
    fov_deg: float = 40.0
    orbit_start: float = 30.0
    orbit_turns: float = 1.0
    follow: bool = False
    grid: float = 0.5
    show_path: bool = True
    source_view: str = "front"
    source_offset: int = 0
    label: str = ""  # node name burned in


@dataclass
class PreviewScene:
    clip: Clip
    footprints: list[Footprint] = field(default_factory=list)
    trace: Mapping[int, Any] | None = None  # frame -> TraceKey
    video: Any = None  # frame source: frame(n) -> BGR image, n_frames, size
    rig: Any = None  # camera rig: camera(name) -> Camera
    joints: np.ndarray = field(init=False)  # (F, J, 3) world joint positions
    tips: np.ndarray = field(init=False)  # (F, J, 3) link tips
    segments: list = field(init=False)
    # (footprints count, lo, hi): the whole clip's box, asked twice per rendered frame
    _extent: tuple[int, np.ndarray, np.ndarray] | None = field(default=None, init=False,
                                                               repr=False)
    # (what it was drawn for, layer): the path drawn once for a fixed camera, see `render`
    _layer: tuple[tuple[Any, ...], Any] | None = field(default=None, init=False, repr=False)
    undecoded: list[int] = field(default_factory=list, init=False)  # footage frames lost

    def __post_init__(self) -> None:
        from nodes.anim.motion import forward_kinematics

        self.joints, self.tips = forward_kinematics(self.clip.skeleton, self.clip.root,
                                                    self.clip.quats, with_tips=True)
        self.segments = bones(self.clip)

    def extent(self) -> tuple[np.ndarray, np.ndarray]:
        """The box around every frame's joints, tips and footprints. Computed once: a scan
        of the whole clip per rendered frame made a long clip's preview quadratic."""
        if self._extent is None or self._extent[0] != len(self.footprints):
            pts = np.concatenate([self.joints.reshape(-1, 3), self.tips.reshape(-1, 3)])
            if self.footprints:
                pts = np.concatenate([pts, np.array([f.position for f in self.footprints])])
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            lo[1] = min(lo[1], 0.0)
            self._extent = (len(self.footprints), lo, hi)
        return self._extent[1].copy(), self._extent[2].copy()  # callers may shift them

    def camera(self, opts: PreviewOptions, frame: int) -> Camera:
        if opts.view == "source":
            if self.rig is None:
                raise ValueError("view 'source' needs a camera rig")
            return self.rig.camera(opts.source_view)
        lo, hi = self.extent()
        pts = np.array([lo, hi, [lo[0], 0, hi[2]], [hi[0], 0, lo[2]]])
        centre = radius = None
        if opts.follow:
            height = self.clip.skeleton.height()
            r = self.clip.root[frame]
            centre = np.array([r[0], height / 2, r[2]])
            radius = height * 0.75
        angle = opts.orbit_start
        if opts.view == "orbit" and self.clip.n_frames > 1:
            angle += 360.0 * opts.orbit_turns * frame / self.clip.n_frames
        return framing_camera(opts.view, pts, opts.size, opts.fov_deg, angle, centre=centre,
                              radius=radius)

    def background(self, opts: PreviewOptions, frame: int) -> np.ndarray:
        w, h = opts.size
        if opts.view == "source" and self.video is not None:
            n = frame + opts.source_offset
            if 0 <= n < int(getattr(self.video, "n_frames", 0)):
                try:
                    img = np.array(self.video.frame(n), dtype=np.uint8, copy=True)
                except NodeError:  # a damaged frame: the figure drawn without it, said
                    self.undecoded.append(n)
                    return np.full((h, w, 3), BACKGROUND, np.uint8)
                if img.ndim == 2:
                    img = np.repeat(img[:, :, None], 3, axis=2)
                return img
        return np.full((h, w, 3), BACKGROUND, np.uint8)

    def _draw_backdrop(self, img: np.ndarray, opts: PreviewOptions, cam: Camera,
                       path: bool) -> None:
        """The floor grid and the path under the figure (views other than source)."""
        lo, hi = self.extent()
        draw_floor_grid(img, cam, lo - 0.5, hi + 0.5, opts.grid)
        if path:
            draw_polyline(img, cam, self.ground_path(), PATH, 2)

    def ground_path(self) -> np.ndarray:
        ground = self.clip.root.copy()
        ground[:, 1] = 0.0
        return ground

    def _layer_for(self, opts: PreviewOptions, cam: Camera, path: bool, kind: str) -> Any:
        """The `kind` layer for this camera, drawn once: 'backdrop' (background, grid and
        path: a frame's picture before the footprints and figure) or 'coverage' (the
        path's anti-aliased coverage, a (pixel indices, alpha) pair)."""
        key = (kind, opts.view, tuple(opts.size), opts.grid, path, len(self.footprints),
               *(np.asarray(a, float).tobytes() for a in (cam.K, cam.R, cam.t, cam.dist)),
               tuple(cam.size))
        if self._layer is None or self._layer[0] != key:
            w, h = cam.size if opts.view == "source" else opts.size
            if kind == "backdrop":
                layer = np.full((h, w, 3), BACKGROUND, np.uint8)
                self._draw_backdrop(layer, opts, cam, path)
            else:
                mask = np.zeros((h, w), np.uint8)
                draw_polyline(mask, cam, self.ground_path(), 255, 2)
                idx = np.flatnonzero(mask)
                layer = (idx, mask.ravel()[idx].astype(np.float32)[:, None] / 255.0)
            self._layer = (key, layer)
        return self._layer[1]

    def render(self, opts: PreviewOptions, frame: int,
               exposure: list[int] | None = None) -> np.ndarray:
        """One BGR picture: the figure at `frame`, or at every frame of `exposure`."""
        import cv2

        cam = self.camera(opts, frame)
        path = opts.show_path and self.clip.n_frames > 1
        # The path is the whole clip's: drawn on every rendered frame it made the preview
        # grow with clip length x rendered frames. A fixed camera sees the same path on
        # every frame, so it is drawn once: with the floor grid onto the constant backdrop
        # (the same pixels as drawing it per frame), or over footage as a coverage layer
        # composited per frame (OpenCV's anti-aliased pieces blend their colour by
        # coverage, so the path's pixels differ from drawing it per frame by rounding
        # only). A camera that moves per frame (orbit, follow) draws it per frame.
        fixed = opts.view == "source" or (opts.view in ("front", "side", "top")
                                          and not opts.follow)
        if opts.view != "source" and fixed:
            img = self._layer_for(opts, cam, path, "backdrop").copy()
        else:
            img = self.background(opts, frame)
            if opts.view == "source":
                if img.shape[1::-1] != tuple(cam.size):
                    img = cv2.resize(img, tuple(cam.size))
                if path:
                    composite(img, self._layer_for(opts, cam, path, "coverage"), PATH)
            else:
                self._draw_backdrop(img, opts, cam, path)
        last = max(exposure) if exposure else frame
        for fp in self.footprints:
            if fp.frame is None or fp.frame <= last:
                draw_footprint(img, cam, fp)
        frames = sorted(exposure) if exposure else [frame]
        for k, f in enumerate(frames):
            fade = 0.25 + 0.75 * (k + 1) / len(frames)  # older exposures fainter
            layer = img.copy()
            draw_figure(layer, cam, self.joints[f], self.tips[f], self.segments, SOLVED,
                        max(2, opts.size[1] // 160))
            img = cv2.addWeighted(layer, fade, img, 1 - fade, 0) if fade < 1 else layer
            if self.trace is not None and opts.view == "source" and f in self.trace:
                draw_trace_key(img, self.trace[f], opts.source_view)
        name = f"{opts.label}  " if opts.label else ""
        what = (f"keys {','.join(map(str, frames))}" if exposure
                else f"frame {frame}/{self.clip.n_frames - 1}")
        burn_label(img, f"{name}{what}  [{opts.view}]")
        return img


# --- files ---------------------------------------------------------------------------

def png_bytes(img: np.ndarray) -> bytes:
    import cv2

    ok, data = cv2.imencode(".png", img)
    if not ok:
        raise OSError("OpenCV could not encode a PNG")
    return data.tobytes()


def encode_mp4(tmp: Path, frames: Iterable[np.ndarray], fps: float, size: tuple[int, int]
               ) -> int:
    """Encode BGR frames as MP4 (mp4v) into the file `tmp` (a temp name ending in .mp4)."""
    import cv2

    n = 0
    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), size)
    if not writer.isOpened():
        raise OSError(f"OpenCV cannot open an MP4 writer for {tmp}")
    try:
        for img in frames:
            writer.write(img)
            n += 1
    finally:
        writer.release()
    return n


def write_mp4(path, frames: Iterable[np.ndarray], fps: float, size: tuple[int, int]) -> int:
    """Encode BGR frames as MP4 into a temp file beside `path`, then rename."""
    from nodegraph.fileio import atomic_target

    with atomic_target(path) as tmp:
        return encode_mp4(tmp, frames, fps, size)


def parse_frames(text: str, n_frames: int) -> list[int]:
    """'0, 12, 24' or '0-48:12' (start-end:step) -> frame indices inside the clip. A range
    is checked by its ends, not listed ('0-99999999' named itself, not 10^8 numbers)."""
    out: list[int] = []
    bad: list[str] = []
    for part in str(text).replace(";", ",").split(","):
        part = part.strip()
        if not part:
            continue
        step = 1
        if ":" in part:
            part, s = part.split(":", 1)
            step = max(1, int(s))
        if "-" in part.lstrip("-"):
            a, b = (int(v) for v in part.split("-", 1))
            if b < a:
                raise ValueError(f"frames {part}: the range runs backwards (write {b}-{a})")
            if not (0 <= a and b < n_frames):
                bad.append(part)
            else:
                out += range(a, b + 1, step)
        elif not 0 <= int(part) < n_frames:
            bad.append(part)
        else:
            out.append(int(part))
    if bad:
        shown = ", ".join(bad[:8]) + (" …" if len(bad) > 8 else "")
        raise ValueError(f"frames {shown} are outside the clip (0..{n_frames - 1})")
    return sorted(set(out))
