"""Synchronisation of any number of views by the sync flash (a brightness spike), or
manual offsets.

The views are the linked `front` / `side` videos and/or the files the `videos` param names
(a glob, a folder or one file; each view named by its file stem, as `detect_pose` names
them). The synchronised clock is the reference view's frame index (`reference`, else
front, else the first): view v's source frame for sync frame s is s + offsets[v].

The flash may be short, dimmed and cover only part of the picture (the thesis lost its
flash to the codec), so the detector looks at the brightness *rise* of each frame over its
recent past, per image tile, rather than at the whole-frame mean alone.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from nodegraph import Input, NodeError, NodeType, Output, Param

from .video_source import footage_identity
from .view_files import video_paths

TILES = (4, 4)  # a partial flash lights some tiles strongly
MIN_SCORE = 6.0  # robust z-score a flash must reach


@dataclass(frozen=True)
class Sync:
    reference: str
    offsets: dict[str, int]  # view -> source frame of sync frame 0
    flash: dict[str, int | None] = field(default_factory=dict)  # detected flash frames
    manual: bool = False

    def source_frame(self, view: str, sync_frame: int) -> int:
        return int(sync_frame) + self.offsets[view]

    def content_key(self) -> bytes:
        return repr((self.reference, sorted(self.offsets.items()), sorted(self.flash.items()),
                     self.manual)).encode()


def brightness_tiles(frames) -> np.ndarray:
    """(F, tiles) mean grey level of each tile of each frame."""
    import cv2

    out = []
    for img in frames:
        g = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img
        small = cv2.resize(g, (TILES[1], TILES[0]), interpolation=cv2.INTER_AREA)
        out.append(small.astype(np.float64).ravel())
    return np.array(out)


def flash_scores(tiles: np.ndarray) -> np.ndarray:
    """(F,) how much frame f jumps above the frame before it, in robust noise units.

    The rise over the previous frame (not over a long median) keeps a one- or two-frame
    flash as sharp as a long one; the brightest tiles' rise catches a partial flash."""
    rise = np.diff(tiles, axis=0, prepend=tiles[:1])
    k = max(1, tiles.shape[1] // 4)
    top = np.sort(rise, axis=1)[:, -k:].mean(axis=1)  # the most-lit quarter of the tiles
    med = np.median(top)
    mad = np.median(np.abs(top - med)) * 1.4826 + 0.25  # +0.25 grey: codec noise floor
    return (top - med) / mad


def find_flash(frames, min_score: float = MIN_SCORE) -> tuple[int | None, np.ndarray]:
    """Frame index of the flash (None if no frame stands out) and the per-frame scores."""
    return flash_in_tiles(brightness_tiles(frames), min_score)


def flash_in_tiles(tiles: np.ndarray, min_score: float = MIN_SCORE
                   ) -> tuple[int | None, np.ndarray]:
    """`find_flash` from the frames' `brightness_tiles` (the node plots them too)."""
    if len(tiles) < 2:
        return None, np.zeros(len(tiles))
    s = flash_scores(tiles)
    f = int(np.argmax(s))
    return (f if s[f] >= min_score else None), s


def sync_offsets(flashes: dict[str, int | None], reference: str) -> dict[str, int]:
    missing = [v for v, f in flashes.items() if f is None]
    if missing:
        raise NodeError(f"no sync flash found in {', '.join(missing)}; set a manual offset")
    return {v: int(f) - int(flashes[reference]) for v, f in flashes.items()}


def brightness_figure(curves: dict[str, np.ndarray], flashes: dict[str, int | None]):
    """Matplotlib figure of mean brightness per frame, each detected flash marked.

    The flash labels sit in rows of their own near the top (arrows point to the peaks), so
    two flashes a few frames apart do not print over each other."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3), dpi=100)
    marks = []
    for name, c in curves.items():
        (line,) = ax.plot(c, label=name)
        f = flashes.get(name)
        if f is not None:
            ax.axvline(f, ls="--", color=line.get_color())
            marks.append((f, name, float(c[f]), line.get_color()))
    lo = min((float(np.min(c)) for c in curves.values()), default=0.0)
    hi = max((float(np.max(c)) for c in curves.values()), default=1.0)
    rows = max(1, len(marks))
    ax.set_ylim(lo - 0.05 * (hi - lo + 1), hi + (0.2 + 0.16 * rows) * (hi - lo + 1))
    n = max((len(c) for c in curves.values()), default=1)
    for row, (f, name, y, colour) in enumerate(sorted(marks)):
        right = f > 0.7 * n  # near the right edge: write the label leftward
        ax.annotate(f"flash {name}: frame {f}", (f, y), xycoords="data",
                    xytext=(f + (-1.5 if right else 1.5), 0.95 - 0.14 * row),
                    textcoords=ax.get_xaxis_transform(), ha="right" if right else "left",
                    va="top", color=colour, fontsize=9,
                    arrowprops={"arrowstyle": "->", "color": colour, "lw": 0.8},
                    bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": colour, "lw": 0.6})
    ax.set_xlabel("source frame")
    ax.set_ylabel("mean brightness")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    return fig


def plot_brightness(path: str, curves: dict[str, np.ndarray], flashes: dict[str, int | None]
                    ) -> str:
    """PNG of mean brightness per frame, flash marked."""
    import matplotlib.pyplot as plt

    from nodegraph.fileio import atomic_open

    fig = brightness_figure(curves, flashes)
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format="png")
    plt.close(fig)
    return path


class SyncedVideo:
    """A view addressed in the synchronised clock: frame(s) = source.frame(s + offset)."""

    def __init__(self, source, offset: int):
        self.source, self.offset = source, int(offset)
        self.fps, self.size = source.fps, source.size
        self.first = -self.offset  # first valid sync frame
        self.n_frames = source.n_frames

    def frame(self, sync_frame: int) -> np.ndarray:
        return self.source.frame(int(sync_frame) + self.offset)

    def content_key(self) -> bytes:
        return self.source.content_key() + repr(self.offset).encode()

    def reference(self) -> dict[str, Any]:
        """The footage and offset (the store keeps the footage as a reference)."""
        return {"source": self.source, "offset": self.offset}


class Views(Mapping[str, SyncedVideo]):
    """Named views, each addressed in the synchronised clock (the `views` port)."""

    def __init__(self, views: Mapping[str, SyncedVideo]):
        self._views = dict(views)

    def __getitem__(self, name: str) -> SyncedVideo:
        return self._views[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._views)

    def __len__(self) -> int:
        return len(self._views)

    def content_key(self) -> bytes:
        return b"|".join(n.encode() + b"=" + v.content_key() for n, v in self._views.items())

    def reference(self) -> dict[str, Any]:
        """The named views, in order (the store keeps their footage as references)."""
        return {"views": dict(self._views)}


def open_views(spec: str, ctx: Any = None) -> dict[str, Any]:
    """View name (file stem) -> opened footage, for a `videos` param (`ctx`: warns of
    footage cut to the frames that decode)."""
    from .video_source import FootageError, open_source, warn_views

    out = {}
    for name, path in video_paths(spec).items():
        try:
            out[name] = open_source(str(path))
        except FootageError as exc:
            raise NodeError(f"view {name!r}: {exc}") from None
    if ctx is not None:
        warn_views(ctx, out)
    return out


def views_in_sync(sources: Mapping[str, Any], sync: Sync | None) -> Views:
    """Footage addressed by a sync's offsets (a view it does not name: offset 0)."""
    offsets = sync.offsets if sync is not None else {}
    return Views({n: SyncedVideo(v, int(offsets.get(n, 0))) for n, v in sources.items()})


def videos_fingerprint(params: dict) -> Any:
    if not params.get("videos"):
        return None
    try:
        return repr([footage_identity(p) for p in video_paths(params["videos"]).values()])
    except NodeError as exc:
        return str(exc)


def _views(inputs: dict, params: dict, ctx: Any = None) -> dict[str, Any]:
    views = {n: inputs[n] for n in ("front", "side") if inputs.get(n) is not None}
    if params.get("videos"):
        for n, v in open_views(params["videos"], ctx).items():
            if n in views:
                raise NodeError(f"videos: a view named {n!r} is also linked as an input")
            views[n] = v
    if len(views) < 2:
        raise NodeError("sync needs at least two views: link front and side, or name the "
                        f"footage in `videos` (have: {', '.join(views) or 'none'})")
    return views


def _compute(ctx, inputs: dict, params: dict) -> dict:
    views = _views(inputs, params, ctx)
    ref = params.get("reference") or ("front" if "front" in views else next(iter(views)))
    if ref not in views:
        raise NodeError(f"reference: no view {ref!r} (views: {', '.join(views)})")
    scan = int(params["scan_frames"])
    flashes: dict[str, int | None] = {}
    curves = {}
    for k, (name, v) in enumerate(views.items()):
        n = v.n_frames if scan <= 0 else min(scan, v.n_frames)
        ctx.report(k, len(views), f"scanning {name} for the flash")
        tiles = brightness_tiles(v.frame(i) for i in range(n))  # once: flash and plot
        flashes[name], _ = flash_in_tiles(tiles, float(params["min_score"]))
        curves[name] = tiles.mean(axis=1)
    manual = params["mode"] == "manual"
    if manual:
        given = params.get("offsets") or {}
        bad = [k for k in given if k not in views]
        if bad:
            raise NodeError(f"offsets: no view {', '.join(bad)} (views: {', '.join(views)})")
        offsets = {n: int(given.get(n, 0)) for n in views}
        if "side" in views and "side" not in given:  # the two-view param
            offsets["side"] = int(params["offset"])
        offsets = {n: o - offsets[ref] for n, o in offsets.items()}
    else:
        offsets = sync_offsets(flashes, ref)
    sync = Sync(ref, offsets, flashes, manual)
    files: list[str] = []
    if params["plot"]:
        with ctx.outputs() as written:
            plot_brightness(str(written.temp(written.path(f"{ctx.node_id}_sync", ".png"))),
                            curves, flashes)
        files = written.files
    report = {"views": list(views), "reference": ref, "offsets": offsets, "flash": flashes,
              "manual": manual, "plot": files}
    synced = views_in_sync(views, sync)
    return {"sync": sync, "front": synced.get("front"), "side": synced.get("side"),
            "views": synced, "report": report, "files": files}


SYNC = NodeType(
    name="rotoscope.sync",
    category="rotoscope",
    doc="Synchronise any number of views by their sync flash (or manual offsets): the "
        "linked front/side videos and/or the footage `videos` names; the outputs address "
        "frames in the reference view's clock.",
    inputs=(Input("front", "video", optional=True), Input("side", "video", optional=True)),
    outputs=(Output("sync", "sync"), Output("front", "video", doc="None if not linked"),
             Output("side", "video", doc="None if not linked"),
             Output("views", "views", doc="every view, named, in the sync clock"),
             Output("report", "report"), Output("files", "files")),
    params=(Param("mode", "choice", "flash", choices=("flash", "manual")),
            Param("offset", "int", 0, min=-10000, max=10000,
                  doc="manual: side source frame of front frame 0"),
            Param("offsets", "json", {},
                  doc="manual, any views: {view: source frame of the reference's frame 0}"),
            Param("videos", "path", "", widget="file",
                  doc="more views: a glob (videos/*.mp4), a folder or one file; each view "
                      "named by its file stem"),
            Param("reference", "str", "",
                  doc="the view whose frames are the sync clock (default front, else the "
                      "first)"),
            Param("scan_frames", "int", 120, min=0, max=100000,
                  doc="frames searched for the flash (0 = all)"),
            Param("min_score", "float", MIN_SCORE, min=1.0, max=100.0),
            Param("plot", "bool", True, doc="write a brightness plot PNG")),
    compute=_compute, writes_files=lambda p: p["plot"], fingerprint=videos_fingerprint,
)

PORT_TYPES = [("views", None)]  # sync.Views: named footage in the synchronised clock

NODE_TYPES = [SYNC]
