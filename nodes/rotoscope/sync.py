"""Two-camera synchronisation by the sync flash (a brightness spike), or a manual offset.

The synchronised clock is the reference (first) view's frame index: view v's source frame
for sync frame s is s + offsets[v]. The flash may be short, dimmed and cover only part of
the picture (the thesis lost its flash to the codec), so the detector looks at the
brightness *rise* of each frame over its recent past, per image tile, rather than at the
whole-frame mean alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nodegraph import Input, NodeError, NodeType, Output, Param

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
    tiles = brightness_tiles(frames)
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


def _compute(ctx, inputs: dict, params: dict) -> dict:
    views = {"front": inputs["front"], "side": inputs["side"]}
    scan = int(params["scan_frames"])
    flashes: dict[str, int | None] = {}
    curves = {}
    for name, v in views.items():
        n = v.n_frames if scan <= 0 else min(scan, v.n_frames)
        frames = [v.frame(i) for i in range(n)]
        ctx.report(0, 1, f"scanning {name} for the flash")
        flashes[name], _ = find_flash(frames, float(params["min_score"]))
        curves[name] = brightness_tiles(frames).mean(axis=1)
    manual = params["mode"] == "manual"
    if manual:
        offsets = {"front": 0, "side": int(params["offset"])}
    else:
        offsets = sync_offsets(flashes, "front")
    sync = Sync("front", offsets, flashes, manual)
    files: list[str] = []
    if params["plot"]:
        with ctx.outputs() as written:
            plot_brightness(str(written.temp(written.path(f"{ctx.node_id}_sync", ".png"))),
                            curves, flashes)
        files = written.files
    report = {"offsets": offsets, "flash": flashes, "manual": manual, "plot": files}
    return {"sync": sync, "front": SyncedVideo(views["front"], 0),
            "side": SyncedVideo(views["side"], offsets["side"]), "report": report,
            "files": files}


SYNC = NodeType(
    name="rotoscope.sync",
    category="rotoscope",
    doc="Synchronise two views by their sync flash (or a manual offset); the outputs address "
        "frames in the front view's clock.",
    inputs=(Input("front", "video"), Input("side", "video")),
    outputs=(Output("sync", "sync"), Output("front", "video"), Output("side", "video"),
             Output("report", "report"), Output("files", "files")),
    params=(Param("mode", "choice", "flash", choices=("flash", "manual")),
            Param("offset", "int", 0, min=-10000, max=10000,
                  doc="manual: side source frame of front frame 0"),
            Param("scan_frames", "int", 120, min=0, max=100000,
                  doc="frames searched for the flash (0 = all)"),
            Param("min_score", "float", MIN_SCORE, min=1.0, max=100.0),
            Param("plot", "bool", True, doc="write a brightness plot PNG")),
    compute=_compute, writes_files=lambda p: p["plot"],
)

NODE_TYPES = [SYNC]
