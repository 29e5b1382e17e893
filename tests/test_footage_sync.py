"""Sync flash: exact offsets on the sample and on a 2-frame dimmed partial flash."""

import json
from pathlib import Path

import numpy as np
import pytest

from nodegraph import Graph
from nodes.rotoscope.sample_footage import flash
from nodes.rotoscope.sync import brightness_figure, find_flash, plot_brightness
from nodes.rotoscope.video_source import open_source

DATA = Path(__file__).resolve().parents[1] / "graphs" / "data"
TRUTH = json.loads((DATA / "sample_truth.json").read_text())


def _frames(name):
    s = open_source(str(DATA / name))
    return [s.frame(i) for i in range(s.n_frames)]


@pytest.mark.parametrize("name", ["walk_front.mp4", "walk_side.mp4", "kick_punch_side.mp4"])
def test_flash_found_exactly_on_sample(name):
    assert find_flash(_frames(name))[0] == TRUTH["videos"][name]["flash_frame"]


def test_short_dimmed_partial_flash():
    frames = [f.copy() for f in _frames("kick_punch_front.mp4")[8:]]  # past the real flash
    region = (slice(0, 180), slice(0, 320))  # a quarter of the picture
    for i, s in ((20, 0.12), (21, 0.06)):  # two frames, dim
        frames[i] = flash(frames[i], s, region)
    assert find_flash(frames)[0] == 20


def test_no_flash_is_none():
    rng = np.random.default_rng(0)
    frames = [np.clip(120 + rng.normal(0, 1, (36, 64, 3)), 0, 255).astype(np.uint8)
              for _ in range(30)]
    assert find_flash(frames)[0] is None


def test_sync_node_offsets_plot_and_manual(tmp_path):
    g = Graph()
    f = g.add_node("rotoscope.video_source", params={"file": str(DATA / "walk_front.mp4")})
    s = g.add_node("rotoscope.video_source", params={"file": str(DATA / "walk_side.mp4")})
    n = g.add_node("rotoscope.sync")
    g.connect(f"{f}.video", f"{n}.front")
    g.connect(f"{s}.video", f"{n}.side")
    g.out_dir = tmp_path
    sync = g.evaluate(f"{n}.sync")
    assert sync.offsets == {"front": 0, "side": TRUTH["side_lead"]}
    side = g.evaluate(f"{n}.side")
    assert np.array_equal(side.frame(10), open_source(str(DATA / "walk_side.mp4")).frame(13))
    files = g.evaluate(f"{n}.files")
    assert files and Path(files[0]).read_bytes()[:4] == b"\x89PNG"
    g.set_param(n, "mode", "manual")
    g.set_param(n, "offset", 7)
    assert g.evaluate(f"{n}.sync").offsets["side"] == 7


def test_plot_flash_labels_do_not_overlap(tmp_path):
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(1)
    curves = {v: 100 + rng.normal(0, 0.5, 60) for v in ("front", "side")}
    curves["front"][3] += 60
    curves["side"][5] += 55  # two frames apart: the labels used to print over each other
    fig = brightness_figure(curves, {"front": 3, "side": 5})
    fig.canvas.draw()
    # the labels' boxes (the arrows to the peaks may cross, the text may not)
    boxes = [t.get_bbox_patch().get_window_extent() for t in fig.axes[0].texts]
    assert len(boxes) == 2 and not boxes[0].overlaps(boxes[1])
    ax_box = fig.axes[0].get_window_extent()
    assert all(ax_box.x0 <= b.x0 and b.x1 <= ax_box.x1 and b.y1 <= ax_box.y1 for b in boxes)
    assert [t.get_text() for t in fig.axes[0].texts] == ["flash front: frame 3",
                                                          "flash side: frame 5"]
    plt.close(fig)
    out = plot_brightness(str(tmp_path / "s.png"), curves, {"front": 3, "side": None})
    assert Path(out).read_bytes()[:4] == b"\x89PNG"
