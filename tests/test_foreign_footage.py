"""Footage as a user points the real-capture template at it: manual offsets that put a
view outside its footage, a frame range outside the shot, the preview's footage left on
another file than the one detected."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from nodegraph import NodeError
from nodes.anim.trace import ViewInfo
from nodes.output.preview import check_footage_is_traced
from nodes.rotoscope.detect_pose import check_coverage


class Ctx:
    def __init__(self) -> None:
        self.warnings: list[str] = []

    def warn(self, message: str) -> None:
        self.warnings.append(message)

    def resolve(self, path: str) -> Path:
        return Path(path)


def test_an_offset_outside_a_views_footage_is_refused_not_dropped() -> None:
    sizes = {"cam01": 100, "cam02": 100}
    want = list(range(0, 99, 2))
    manual = {"sync": "manual", "first": 0, "last": -1}
    with pytest.raises(NodeError, match=r"offset -500 .*view 'cam02' films 0 of the 50 wanted "
                                        r"sync frames 0\.\.98 .*frames 0\.\.99.*check the offsets"):
        check_coverage(Ctx(), manual, want, {"cam01": 0, "cam02": -500}, sizes)
    ctx = Ctx()
    check_coverage(ctx, manual, want, {"cam01": 0, "cam02": 60}, sizes)
    assert len(ctx.warnings) == 1 and "films 20 of the 50" in ctx.warnings[0]
    ctx = Ctx()
    check_coverage(ctx, manual, want, {"cam01": 0, "cam02": 3}, sizes)
    assert ctx.warnings == []
    with pytest.raises(NodeError, match=r"no frame to detect: first 500"):
        check_coverage(Ctx(), {**manual, "first": 500}, [], {"cam01": 0, "cam02": 0}, sizes)


def test_the_preview_says_when_its_footage_is_not_the_detected_file(tmp_path) -> None:
    shot, demo = tmp_path / "take3_cam01.mp4", tmp_path / "cam01.mp4"
    shot.write_bytes(b"a")
    demo.write_bytes(b"b")
    trace = SimpleNamespace(meta={"views": {"cam01": ViewInfo("cam01", str(shot), (8, 8))}})
    ctx = Ctx()
    check_footage_is_traced(ctx, trace, SimpleNamespace(path=str(demo)), "cam01")
    assert len(ctx.warnings) == 1 and str(shot) in ctx.warnings[0] \
        and "footage.file" in ctx.warnings[0]
    ctx = Ctx()
    (tmp_path / "link.mp4").symlink_to(shot)
    check_footage_is_traced(ctx, trace, SimpleNamespace(path=str(tmp_path / "link.mp4")),
                            "cam01")
    check_footage_is_traced(ctx, trace, SimpleNamespace(path=str(demo)), "cam02")  # untraced
    check_footage_is_traced(ctx, None, SimpleNamespace(path=str(demo)), "cam01")
    assert ctx.warnings == []
    # a trace drawn on other pictures (the template's sample trace over a new shoot)
    check_footage_is_traced(ctx, trace, SimpleNamespace(path=str(shot), size=(1080, 1920)),
                            "cam01")
    assert len(ctx.warnings) == 1 and "traced on 8x8 px pictures" in ctx.warnings[0]


def _avi(path: Path, frames: int, fourcc: str = "MJPG") -> Path:
    import cv2
    import numpy as np

    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), 24, (64, 48))
    if not vw.isOpened():
        pytest.skip(f"this OpenCV writes no {fourcc} AVI")
    for i in range(frames):
        vw.write(np.full((48, 64, 3), 4 * i, np.uint8))
    vw.release()
    return path


@pytest.mark.parametrize("fourcc", ["MJPG", "XVID"])
def test_a_truncated_video_is_cut_to_what_decodes_with_a_warning(tmp_path, fourcc) -> None:
    import cv2

    from nodes.rotoscope.video_source import open_source

    whole = _avi(tmp_path / "whole.avi", 50, fourcc)
    cut = tmp_path / "cam02.avi"
    cut.write_bytes(whole.read_bytes()[: int(whole.stat().st_size * 0.6)])
    cap = cv2.VideoCapture(str(cut))
    assert cap.get(cv2.CAP_PROP_FRAME_COUNT) == 50  # the header still claims them all
    decoded = 0
    while cap.grab():
        decoded += 1
    src = open_source(str(cut))
    assert 10 < src.n_frames == decoded < 50
    assert f"claims 50 frames but only frames 0..{decoded - 1} decode" in src.cut
    assert src.info()["cut"] == src.cut
    for n in range(src.n_frames):  # every frame it offers decodes, in order and by seeking
        src.frame(n)
    src.frame(decoded // 2)
    assert open_source(str(whole)).cut == "" and open_source(str(whole)).n_frames == 50


def test_the_detector_warns_naming_the_view_and_frame_and_runs_on(tmp_path) -> None:
    import nodes
    from nodegraph import Graph, Registry

    whole = _avi(tmp_path / "whole.avi", 40)
    (tmp_path / "views").mkdir()
    good = tmp_path / "views" / "cam01.avi"
    good.write_bytes(whole.read_bytes())
    cut = tmp_path / "views" / "cam02.avi"
    cut.write_bytes(whole.read_bytes()[: int(whole.stat().st_size * 0.5)])
    reg = Registry()
    nodes.register(reg)
    g = Graph(reg)
    v = g.add_node("rotoscope.video_source", params={"file": str(cut)})
    g.evaluate()
    (warning,) = g.warnings(v)
    assert str(cut) in warning and "claims 40 frames" in warning
    from nodes.rotoscope.sync import open_views

    ctx = Ctx()
    views = open_views(str(tmp_path / "views" / "*.avi"), ctx)
    assert views["cam02"].n_frames < 40 == views["cam01"].n_frames
    assert len(ctx.warnings) == 1 and ctx.warnings[0].startswith("view 'cam02': ")


def test_an_mp4_cut_before_its_index_says_so(tmp_path) -> None:
    from nodes.rotoscope.video_source import FootageError, open_source

    demo = Path(__file__).resolve().parents[1] / "graphs" / "data" / "real" / "cam01.mp4"
    cut = tmp_path / "cam01.mp4"
    cut.write_bytes(demo.read_bytes()[: demo.stat().st_size * 6 // 10])
    with pytest.raises(FootageError, match=r"cam01\.mp4: an MP4/MOV file without its index "
                                           r"\(no 'moov' box\).*Copy the file again"):
        open_source(str(cut))
    assert open_source(str(demo)).cut == ""


def test_a_damaged_frame_inside_a_video_is_no_detection_and_said(tmp_path) -> None:
    """One frame whose data is damaged (the rest decode): the detector takes it as a frame
    without a person and the node warns naming the view and the frame, every run."""
    import numpy as np

    from nodes.rotoscope.detect_pose import detect_view
    from nodes.rotoscope.pose_detector import FrameDetection

    whole = _avi(tmp_path / "whole.avi", 30)
    data = bytearray(whole.read_bytes())
    starts = [i for i in range(len(data) - 1) if data[i] == 0xFF and data[i + 1] == 0xD8]
    # frame 12's JPEG headers zeroed after its start marker (the packet stays a packet)
    data[starts[12] + 20:starts[12] + 220] = bytes(200)
    p = tmp_path / "cam03.avi"
    p.write_bytes(bytes(data))
    seen: list[tuple] = []

    def detector():
        def model(img):
            seen.append(img.shape)
            return FrameDetection(np.zeros((33, 2)), np.ones(33))
        return model

    class Reporting(Ctx):
        def report(self, *args) -> None:
            pass

    for _ in range(2):  # the second run reads the cache: the damage is said again
        ctx = Reporting()
        view, _ = detect_view(ctx, "cam03", p, list(range(30)), tmp_path / "cache",
                               detector, [0], 30)
        assert not view.found[12] and view.found[11] and view.found[13]
        (warning,) = ctx.warnings
        assert warning.startswith("view 'cam03': 1 frame(s)") and "frame 12 taken as no " \
            "detection" in warning
    assert len(seen) == 29  # every decodable frame once (the second run from the cache)
