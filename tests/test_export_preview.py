"""Preview renders: the figure's pixels sit on its projected joints; MP4s read back."""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from nodes.anim import Clip, humanoid17
from nodes.anim.camera import front_camera
from nodes.output.render import (
    LEFT_FOOT,
    SOLVED,
    TRACED,
    PreviewOptions,
    PreviewScene,
    footprints_from,
    parse_frames,
    write_mp4,
)


def _walk(frames: int = 24) -> Clip:
    from nodes.rotoscope.sample_motions import walk_motion

    skel = humanoid17()
    root, ch = walk_motion(np.arange(frames) / 24, skel)
    return Clip(skel, 24.0, root, ch)


def _near(img: np.ndarray, uv: np.ndarray, colour, radius: int = 2, tol: float = 60) -> float:
    """Fraction of points with a pixel of about `colour` within `radius`."""
    h, w = img.shape[:2]
    hits = 0
    for u, v in np.round(uv).astype(int):
        patch = img[max(v - radius, 0):min(v + radius + 1, h),
                    max(u - radius, 0):min(u + radius + 1, w)].reshape(-1, 3).astype(float)
        hits += bool(len(patch)) and bool(np.any(np.abs(patch - colour).sum(axis=1) < tol))
    return hits / len(uv)


@pytest.mark.parametrize("view", ["front", "side", "top", "orbit"])
def test_figure_pixels_at_projected_joints(view):
    scene = PreviewScene(_walk())
    opts = PreviewOptions(view=view, size=(320, 240))
    img = scene.render(opts, 7)
    cam = scene.camera(opts, 7)
    uv = cam.project(scene.joints[7])
    assert _near(img, uv, SOLVED) == 1.0
    # and the figure is not everywhere: far corners are background
    assert _near(img, np.array([[300, 220], [300, 60]]), SOLVED) == 0.0


def test_exposure_draws_every_keyframe():
    scene = PreviewScene(_walk(48))
    opts = PreviewOptions(view="side", size=(400, 300))
    keys = [0, 16, 32, 47]
    img = scene.render(opts, 47, exposure=keys)
    cam = scene.camera(opts, 47)
    for k in keys:
        u, v = np.round(cam.project(scene.joints[k, :1])[0]).astype(int)
        # older exposures are blended toward the background, so compare loosely
        patch = img[v - 2:v + 3, u - 2:u + 3]
        assert np.any(patch[..., 2].astype(int) - patch[..., 0] > 30), k  # orange-ish: R > B


def test_footprints_and_label():
    clip = _walk()
    fp = [{"position": (0.1, -1.0), "side": "left", "heading_deg": 0.0}]
    scene = PreviewScene(clip, footprints_from(fp))
    opts = PreviewOptions(view="top", size=(320, 240), label="node_a")
    img = scene.render(opts, 0)
    cam = scene.camera(opts, 0)
    assert _near(img, cam.project(np.array([[0.1, 0.0, -1.0]])), LEFT_FOOT, tol=30) == 1.0
    other = scene.render(PreviewOptions(view="top", size=(320, 240), label="zzzz_b"), 0)
    assert np.any(img[:30, :150] != other[:30, :150])  # the node name is burned in
    assert np.array_equal(img[60:, :], other[60:, :])


def test_footprints_duck_typing():
    @dataclass
    class FP:
        position: tuple
        heading: float  # degrees, as nodes/editing/footprints.py has it
        side: str
        start: int

    items = footprints_from(SimpleNamespace(prints=[FP((1, 2), 90.0, "right", 3)]))
    assert np.allclose(items[0].position, [1, 0, 2])
    assert items[0].heading == pytest.approx(np.pi / 2)
    assert items[0].side == "right" and items[0].frame == 3
    assert footprints_from([{"position": (0, 0, 0), "heading_rad": 0.5}])[0].heading == 0.5
    assert np.allclose(footprints_from([{"pos": (1, 2)}])[0].position, [1, 0, 2])
    with pytest.raises(ValueError, match="no position"):
        footprints_from([{"heading": 1.0}])


def test_real_footprints_type_is_drawn():
    from nodes.anim.footprints import Footprint, Footprints

    fps = Footprints(prints=(Footprint("LeftFoot", "left", 2, 9, (0.1, -1.0), 0.0, True),),
                     penetrations=(), fps=24.0)
    scene = PreviewScene(_walk(), footprints_from(fps))
    opts = PreviewOptions(view="top", size=(320, 240))
    img = scene.render(opts, 5)
    uv = scene.camera(opts, 5).project(np.array([[0.1, 0.0, -1.0]]))
    assert _near(img, uv, LEFT_FOOT, tol=30) == 1.0
    before = scene.render(opts, 1)  # not yet put down at frame 1
    assert _near(before, uv, LEFT_FOOT, tol=30) == 0.0


def test_source_view_over_footage_with_trace():
    clip = _walk()
    cam = front_camera(distance=4.0, fov_deg=50.0, size=(320, 240))
    rig = SimpleNamespace(camera=lambda name: cam)
    footage = np.full((240, 320, 3), (90, 20, 20), np.uint8)  # dark blue "video"
    video = SimpleNamespace(n_frames=24, size=(320, 240), frame=lambda n: footage)
    key = SimpleNamespace(segments={"front": {"LeftUpLeg": np.array([[20.0, 200.0],
                                                                     [60.0, 200.0]])}})
    scene = PreviewScene(clip, trace={5: key}, video=video, rig=rig)
    opts = PreviewOptions(view="source", size=(320, 240), source_view="front", grid=0)
    img = scene.render(opts, 5)
    assert _near(img, cam.project(scene.joints[5]), SOLVED) == 1.0
    assert _near(img, np.array([[40.0, 200.0]]), TRACED, radius=1) == 1.0
    assert np.array_equal(img[120, 5], footage[120, 5])  # the footage is the background


def test_write_mp4_frame_count(tmp_path):
    frames = [np.full((64, 96, 3), k * 20, np.uint8) for k in range(7)]
    path = tmp_path / "clip.mp4"
    assert write_mp4(path, frames, 12.0, (96, 64)) == 7
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == 7 and cap.get(cv2.CAP_PROP_FPS) == pytest.approx(12.0)


def test_parse_frames():
    assert parse_frames("0, 5,3", 10) == [0, 3, 5]
    assert parse_frames("0-8:4", 10) == [0, 4, 8]
    with pytest.raises(ValueError, match="outside"):
        parse_frames("12", 10)
    # a range past the clip names itself (it listed every one of its 10^8 numbers)
    with pytest.raises(ValueError, match=r"^frames 0-99999999, -3 are outside the clip "
                                         r"\(0\.\.9\)$"):
        parse_frames("0-99999999, -3, 4", 10)
    with pytest.raises(ValueError, match="runs backwards"):  # was no frame at all, silently
        parse_frames("5-2", 10)


def test_preview_node_mp4_png_and_exposure(tmp_path):
    from test_export_nodes import export_registry

    from nodegraph import Graph

    reg = export_registry()
    g = Graph(registry=reg, base_dir=tmp_path)
    g.out_dir = tmp_path
    g.add_node("test.clip", id="src", params={"frames": 9})
    g.add_node("output.preview", id="mp4", params={"width": 160, "height": 120, "every": 2})
    g.add_node("output.preview", id="still", params={"mode": "still", "frame": 4,
                                                     "view": "side", "width": 160,
                                                     "height": 120})
    g.add_node("output.preview", id="seq", params={"format": "png", "frames": "0,8",
                                                   "width": 96, "height": 64})
    g.add_node("output.preview", id="exp", params={"mode": "exposure", "frames": "0-8:4",
                                                   "width": 160, "height": 120})
    for n in ("mp4", "still", "seq", "exp"):
        g.connect("src.clip", f"{n}.clip")
    out = g.evaluate()
    (mp4,) = out["mp4"]["files"]
    cap = cv2.VideoCapture(mp4)
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 5  # frames 0, 2, 4, 6, 8
    still = cv2.imread(out["still"]["files"][0])
    assert still.shape == (120, 160, 3)
    assert np.array_equal(out["still"]["image"], still[:, :, ::-1])  # image output is RGB
    assert [p.rsplit("/", 1)[1] for p in out["seq"]["files"]] == ["seq_00000.png",
                                                                 "seq_00008.png"]
    assert cv2.imread(out["exp"]["files"][0]).shape == (120, 160, 3)


def test_burned_label_is_one_clean_pass():
    """The label is light text on a darkened box, drawn once: no second, misaligned pass
    (a thicker outline under the text drifted along the line: every glyph had a ghost)."""
    import numpy as np

    from nodes.output.render import LABEL, burn_label

    img = np.full((360, 640, 3), 120, np.uint8)
    burn_label(img, "preview  frame 12/48  [source]")
    changed = np.any(img != 120, axis=2)
    ys, xs = np.nonzero(changed)
    box = img[ys.min():ys.max() + 1, xs.min():xs.max() + 1].astype(int)
    dark = int(0.35 * 120)
    assert box.min() >= dark  # nothing drawn darker than the box: no dark ghost strokes
    assert (box.max(axis=2) > 200).sum() > 200 and box.max() <= max(LABEL)  # the text itself
    assert not np.any(changed[ys.max() + 2:]) and xs.max() < 640 // 2  # only the label box


def test_a_fixed_camera_draws_the_path_once_and_it_looks_as_drawn_per_frame(monkeypatch):
    """The clip's whole path drawn on every frame made a long preview grow with clip length
    x frames: a fixed camera draws it once (onto the backdrop, the same pixels; over
    footage, a coverage layer within rounding of drawing it there), a moving one per frame."""
    from nodes.output import render

    calls = []
    draw = render.draw_polyline
    monkeypatch.setattr(render, "draw_polyline", lambda *a, **k: calls.append(1) or draw(*a, **k))
    scene = PreviewScene(_walk(48))
    for view, follow, drawn in (("front", False, 1), ("top", False, 1), ("orbit", False, 6),
                                ("side", True, 6)):  # orbit and follow move: per frame
        calls.clear()
        opts = PreviewOptions(view=view, size=(160, 120), follow=follow)
        for f in range(0, 48, 8):
            assert scene.render(opts, f).shape == (120, 160, 3)
        assert len(calls) == drawn, view
    # the backdrop drawn once gives the very pixels drawing it on this frame gives
    cam = scene.camera(PreviewOptions(view="front", size=(160, 120)), 40)
    ref = np.full((120, 160, 3), render.BACKGROUND, np.uint8)
    lo, hi = scene.extent()
    render.draw_floor_grid(ref, cam, lo - 0.5, hi + 0.5, 0.5)
    draw(ref, cam, scene.ground_path(), render.PATH, 2)
    front = scene.render(PreviewOptions(view="front", size=(160, 120), show_path=False), 40)
    untouched = np.all(front == render.BACKGROUND, axis=2)  # no figure, label or grid there
    with_path = PreviewScene(_walk(48)).render(PreviewOptions(view="front", size=(160, 120)), 40)
    assert np.array_equal(with_path[untouched], ref[untouched])
    assert (ref[untouched] != render.BACKGROUND).any()  # the path is in that region
    # over footage: the layer composited per frame, within rounding of drawing it there
    clip = _walk(48)
    src = front_camera(distance=4.0, fov_deg=50.0, size=(320, 240))
    footage = np.full((240, 320, 3), (90, 20, 20), np.uint8)
    video = SimpleNamespace(n_frames=48, size=(320, 240), frame=lambda n: footage)
    scene = PreviewScene(clip, video=video, rig=SimpleNamespace(camera=lambda name: src))
    opts = PreviewOptions(view="source", size=(320, 240), grid=0)
    calls.clear()
    imgs = [scene.render(opts, f) for f in (10, 20, 30)]
    assert len(calls) == 1
    bare = scene.render(PreviewOptions(view="source", size=(320, 240), grid=0,
                                       show_path=False), 30)
    free = np.all(bare == footage, axis=2)
    ref = footage.copy()
    draw(ref, src, scene.ground_path(), render.PATH, 2)
    diff = np.abs(imgs[2][free].astype(int) - ref[free]).max(axis=1)
    path_px = (ref[free] != footage[free]).any(axis=1).sum()
    # OpenCV rounds its 8-bit blend per piece, so overlapping pieces leave a fringe pixel
    # a few levels off the coverage's blend (13 of 255 at most here, 2 pixels past 8)
    assert path_px > 20 and diff.max() <= 16 and (diff > 4).sum() <= path_px // 4
