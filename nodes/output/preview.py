"""Node `output.preview`: PNG / MP4 renders of the figure (the renderer: render.py).

Modes: `still` (one frame -> PNG), `animation` (MP4, or a PNG per frame), `exposure` (the
thesis's multiple-exposure view, Fig. 3.2: the figure at each keyframe in one picture)."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np

from nodegraph import Input, NodeError, NodeType, Output, Param
from nodes.anim.timing import footage_rate, same_rate

from .common import OVERWRITE_PARAM, filename_param
from .render import (
    MODES,
    VIEWS,
    PreviewOptions,
    PreviewScene,
    encode_mp4,
    footprints_from,
    parse_frames,
    png_bytes,
)


def _keys_of(trace: Any) -> Mapping[int, Any] | None:
    if trace is None:
        return None
    keys = getattr(trace, "keyframes", trace)
    return {int(k): keys[k] for k in keys}


def _scene(inputs: dict) -> PreviewScene:
    clip = inputs["clip"]
    if clip is None:
        raise NodeError("no clip to preview")
    try:
        return PreviewScene(clip, footprints_from(inputs.get("footprints")),
                            _keys_of(inputs.get("trace")), inputs.get("video"),
                            inputs.get("camera_rig"))
    except (TypeError, ValueError) as exc:
        raise NodeError(f"cannot read an input: {exc}") from exc


def source_size(ctx: Any, scene: PreviewScene, view: str) -> tuple[int, int]:
    """The picture size of view 'source': the rig camera's, its rig fitted to the footage."""
    if scene.rig is None:
        raise NodeError("view 'source' needs the camera_rig input")
    try:
        size = tuple(scene.rig.camera(view).size)
        if scene.video is not None and tuple(scene.video.size) != size:
            # footage of another size than the calibration: the rig's image_fit says how
            from nodes.anim.rig import fit_rig

            scene.rig, notes = fit_rig(scene.rig, {view: tuple(scene.video.size)})
            size = tuple(scene.rig.camera(view).size)
            for note in notes:
                ctx.warn(note)
    except KeyError:
        raise NodeError(f"source_view {view!r}: the rig has no such camera (cameras: "
                        f"{', '.join(scene.rig.names)}); set source_view to one of them "
                        "and the video input to that camera's footage") from None
    except ValueError as exc:
        raise NodeError(str(exc)) from None
    check_footage_rate(ctx, scene)
    return size  # type: ignore[return-value]


def check_footage_rate(ctx: Any, scene: PreviewScene) -> None:
    """Clip frame n is drawn over footage frame n + offset: at different rates (30 fps
    footage, a clip left at the template's 60) the figure drifts off the actor, and the
    clip itself plays at the wrong speed everywhere it is exported."""
    fps = footage_rate(scene.video)
    if fps > 0 and not same_rate(scene.clip.fps, fps):
        ctx.warn(f"the clip runs at {scene.clip.fps:g} fps, the footage at {fps:g}: clip "
                 "frame n is drawn over footage frame n, so they drift apart; give the clip "
                 "the footage's rate (the interpolate node's source_fps and fps)")


def _options(ctx: Any, scene: PreviewScene, params: dict) -> PreviewOptions:
    size = (int(params["width"]), int(params["height"]))
    if params["view"] == "source":
        size = source_size(ctx, scene, params["source_view"])
    return PreviewOptions(view=params["view"], size=size, fov_deg=float(params["fov"]),
                          orbit_start=float(params["orbit_start"]),
                          orbit_turns=float(params["orbit_turns"]), follow=params["follow"],
                          grid=float(params["grid"]), show_path=params["show_path"],
                          source_view=params["source_view"],
                          source_offset=int(params["source_offset"]), label=ctx.node_id)


def check_footage_is_traced(ctx: Any, trace: Any, video: Any, view: str) -> None:
    """Warn when the footage drawn over is not the file the trace's view was traced or
    detected on (a new shoot's detect.videos with the template's footage.file left on the
    demo): the figure lands on another picture, and the interpolate node linked to that
    footage takes the clip's rate from the wrong file."""
    import os

    meta = getattr(trace, "meta", None)
    views = meta.get("views", {}) if isinstance(meta, Mapping) else {}
    source = getattr(views.get(view), "source", "")
    path = getattr(video, "path", "") or getattr(getattr(video, "source", None), "path", "")
    traced_size = tuple(getattr(views.get(view), "size", ()) or ())
    size = tuple(getattr(video, "size", ()) or ())
    if len(traced_size) == 2 and len(size) == 2 and traced_size != size:
        ctx.warn(f"view {view!r} was traced on {traced_size[0]}x{traced_size[1]} px pictures "
                 f"({source or 'no file named'}), the footage drawn over is {size[0]}x"
                 f"{size[1]} px ({path or 'unnamed'}): is it the same shot? (a new shoot "
                 "needs its own trace or detections)")
        return
    if not (source and path and isinstance(source, str) and isinstance(path, str)):
        return
    traced = ctx.resolve(source) if hasattr(ctx, "resolve") else source
    try:
        if not (os.path.isfile(traced) and os.path.isfile(path)) or os.path.samefile(traced,
                                                                                     path):
            return
    except OSError:
        return
    ctx.warn(f"the footage drawn over is {path}, but view {view!r} was traced on {traced}: "
             "point the video input (the template's footage.file) at that file; an "
             "interpolate node linked to the same footage takes the clip's rate from it")


def _compute(ctx, inputs: dict, params: dict) -> dict:
    scene = _scene(inputs)
    opts = _options(ctx, scene, params)
    if params["view"] == "source":
        check_footage_is_traced(ctx, inputs.get("trace"), inputs.get("video"),
                                params["source_view"])
    clip = scene.clip
    try:
        chosen = parse_frames(params["frames"], clip.n_frames) if params["frames"].strip() else []
    except ValueError as exc:
        raise NodeError(f"frames: {exc}") from exc
    with ctx.outputs(params["overwrite"]) as out:
        img = _render_files(ctx, out, scene, opts, params, chosen, fps_of(clip, params))
    if scene.undecoded:
        lost = sorted(set(scene.undecoded))
        shown = ", ".join(map(str, lost[:8])) + (" …" if len(lost) > 8 else "")
        ctx.warn(f"{len(lost)} frame(s) of the footage {getattr(scene.video, 'path', '')} do "
                 f"not decode (the file is damaged there): frame {shown} drawn without the "
                 "footage; re-export the video to see it there")
    ctx.report(1, 1, "done")
    return {"files": out.files, "image": img[:, :, ::-1].copy()}


def fps_of(clip: Any, params: dict) -> float:
    return float(params["fps"]) or clip.fps / max(1, int(params["every"]))


def _render_files(ctx, out, scene: PreviewScene, opts: PreviewOptions, params: dict,
                  chosen: list[int], fps: float) -> np.ndarray:
    """Render what `mode`/`format` ask for into `out`; returns the last picture."""
    mode, F = params["mode"], scene.clip.n_frames
    if mode in ("still", "exposure"):  # one picture: a PNG, whatever `format` says
        path = out.path(params["filename"], ".png", (".png",))
        if mode == "still":
            img = scene.render(opts, chosen[0] if chosen else
                               min(max(int(params["frame"]), 0), F - 1))
        else:
            keys = chosen or (sorted(k for k in (scene.trace or {}) if 0 <= k < F)
                              or list(range(0, F, max(1, int(params["every"])))))
            img = scene.render(opts, keys[-1], exposure=keys)
        out.put(path, png_bytes(img))
        return img
    frames = chosen or list(range(0, F, max(1, int(params["every"]))))
    last: list[np.ndarray] = []

    def rendered() -> Iterator[np.ndarray]:
        for k, f in enumerate(frames):
            ctx.report(k, len(frames), f"frame {f}")
            last[:] = [scene.render(opts, f)]
            yield last[0]

    if params["format"] == "mp4":
        path = out.path(params["filename"], ".mp4", (".mp4",))
        encode_mp4(out.temp(path), rendered(), fps, opts.size)
    else:
        base = out.path(params["filename"], ".png", (".png",))
        for f, im in zip(frames, rendered(), strict=True):
            out.put(base.with_name(f"{base.stem}_{f:05d}.png"), png_bytes(im))
    return last[0]


NAME = "output.preview"


PREVIEW = NodeType(
    name=NAME, category="output",
    doc="Render the figure to PNG or MP4 from a front, side, top or orbiting camera, or "
        "over the source footage with the traced and solved figures; multiple exposure "
        "of keyframes; footprints and path on a floor grid; frame number and node name "
        "burned in.",
    inputs=(Input("clip", "clip", doc="motion to show"),
            Input("footprints", "footprints", optional=True,
                  doc="footprints to draw on the floor"),
            Input("trace", "trace", optional=True,
                  doc="stick trace: drawn over the footage; its keys = exposure frames"),
            Input("video", "video", optional=True, doc="footage of the source view"),
            Input("camera_rig", "camera_rig", optional=True,
                  doc="cameras; view 'source' projects through source_view")),
    outputs=(Output("files", "files", doc="written PNG/MP4 paths"),
             Output("image", "image", doc="the last picture rendered, RGB uint8")),
    params=(
        filename_param(suffixes=(".mp4", ".png")),  # which, by mode and format: compute
        Param("mode", "choice", "animation", choices=MODES,
              doc="still: one frame; animation: every frame; exposure: keyframes in one"),
        Param("format", "choice", "mp4", choices=("mp4", "png"),
              doc="animation as one MP4 or a PNG per frame"),
        Param("view", "choice", "front", choices=VIEWS),
        Param("frame", "int", 0, min=0, doc="the frame of a still"),
        Param("frames", "str", "", doc="frames to use: '0,12,24' or '0-96:12'; "
                                       "empty = all (exposure: the trace's keys)"),
        Param("every", "int", 1, min=1, max=1000, doc="use every n-th frame"),
        Param("width", "int", 640, min=16, max=7680),
        Param("height", "int", 480, min=16, max=4320),
        Param("fov", "float", 40.0, min=5.0, max=150.0, doc="horizontal field of view"),
        Param("orbit_start", "float", 30.0, doc="orbit angle at frame 0, degrees"),
        Param("orbit_turns", "float", 1.0, doc="turns over the animation"),
        Param("follow", "bool", False, doc="keep the figure centred as it travels"),
        Param("grid", "float", 0.5, min=0.0, max=10.0, doc="floor grid step, m (0 = none)"),
        Param("show_path", "bool", True, doc="draw the root's path on the floor"),
        Param("source_view", "str", "front", doc="rig camera for view 'source'"),
        Param("source_offset", "int", 0, doc="footage frame = clip frame + offset"),
        Param("fps", "float", 0.0, min=0.0, max=1000.0, doc="MP4 rate; 0 = the clip's"),
        OVERWRITE_PARAM),
    compute=_compute)


NODE_TYPES = [PREVIEW]
