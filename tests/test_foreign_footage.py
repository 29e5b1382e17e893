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
