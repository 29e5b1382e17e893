"""The editor's own viewers, for the engine's builtin port types: report, image, table.

Declarations only (no GUI import): the panels are in `generic_panels`."""

from __future__ import annotations

from typing import Any

from .registry import ViewerContext, ViewerType


def _report(ctx: ViewerContext) -> Any:
    from .generic_panels import ReportPanel

    return ReportPanel(ctx)


def _image(ctx: ViewerContext) -> Any:
    from .generic_panels import ImagePanel

    return ImagePanel(ctx)


def _table(ctx: ViewerContext) -> Any:
    from .generic_panels import TablePanel

    return TablePanel(ctx)


VIEWER_TYPES = [
    ViewerType("report", "Report", ("report", "json", "str", "float", "int", "bool", "files"),
               _report, side="right", order=80),
    ViewerType("image", "Image", ("image",), _image, side="right", order=81),
    ViewerType("table", "Table", ("report", "json"), _table, side="right", order=82),
]
