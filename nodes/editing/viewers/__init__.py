"""The editing stage's viewers: curves (timing curve handles, motion channels), the path
from above, and the 3D figure. Declarations only (see nodes.rotoscope.viewers)."""

from __future__ import annotations

from typing import Any

from nodegraph.editor.viewers.registry import ViewerContext, ViewerType


def _curves(ctx: ViewerContext) -> Any:
    from .curves import CurvesPanel

    return CurvesPanel(ctx)


def _path(ctx: ViewerContext) -> Any:
    from .path import PathPanel

    return PathPanel(ctx)


def _view3d(ctx: ViewerContext) -> Any:
    from .view3d import View3DPanel

    return View3DPanel(ctx)


def _edits(name: str) -> Any:
    return lambda nt: nt.param(name) is not None


VIEWER_TYPES = [
    ViewerType("curves", "Curves", ("timing",), _curves, side="left", order=20,
               prefer=_edits("slopes")),
    ViewerType("path", "Path", ("path", "footprints"), _path, side="left", order=30,
               prefer=_edits("points")),
    ViewerType("3d", "3D", ("poseset", "clip", "segments3d"), _view3d, side="right", order=10),
]
