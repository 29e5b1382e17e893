"""The rotoscope stage's editor viewers: the trace viewer (footage + stick figures) and
the foreshortening cube. Declarations only: the panels (which import Dear PyGui) load when
the editor builds them, never in a headless run."""

from __future__ import annotations

from typing import Any

from nodegraph.editor.viewers.registry import ViewerContext, ViewerType


def _trace(ctx: ViewerContext) -> Any:
    from .trace import TracePanel

    return TracePanel(ctx)


def _cube(ctx: ViewerContext) -> Any:
    from .cube import CubePanel

    return CubePanel(ctx)


def _foreshortening(nt: Any) -> bool:
    return nt.name == "rotoscope.foreshortening"


VIEWER_TYPES = [
    ViewerType("trace", "Trace", ("trace", "video"), _trace, side="left", order=10),
    ViewerType("cube", "Cube", ("trace",), _cube, side="right", order=20,
               prefer=_foreshortening, follows=False),
]
