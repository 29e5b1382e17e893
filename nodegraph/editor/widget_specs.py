"""Inspector widgets generated from Param declarations (display-free)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from ..declare import NodeType, Param


@dataclass(frozen=True)
class WidgetSpec:
    param: str
    kind: str  # slider_float | drag_float | input_float | slider_int | input_int | checkbox |
    #            combo | text | multiline | file | vec2 | vec3 | color | curve | json | dial
    label: str
    value: Any
    min: float | None = None
    max: float | None = None
    choices: tuple[str, ...] = ()
    doc: str = ""


def widget_kind(p: Param) -> str:
    """The widget for one param: the declaration's hint first, then its type and range."""
    ranged = p.min is not None and p.max is not None
    if p.type == "float":
        if p.widget in ("drag", "dial"):
            return "drag_float" if p.widget == "drag" else "dial"
        if p.widget == "slider" or (ranged and p.max - p.min <= 1000):  # type: ignore[operator]
            return "slider_float"
        return "input_float"
    if p.type == "int":
        if p.widget == "slider" or (ranged and p.max - p.min <= 1000):  # type: ignore[operator]
            return "slider_int"
        return "input_int"
    if p.type == "bool":
        return "checkbox"
    if p.type == "choice":
        return "combo"
    if p.type == "path":
        return "file"
    if p.type == "str":
        return "multiline" if p.widget == "multiline" else "text"
    if p.type in ("vec2", "vec3", "color", "curve"):
        return p.type
    return "json"


def specs_for(nt: NodeType, values: dict[str, Any]) -> list[WidgetSpec]:
    out = []
    for p in nt.params:
        out.append(WidgetSpec(p.name, widget_kind(p), p.name.replace("_", " "),
                              values.get(p.name, p.default), p.min, p.max,
                              tuple(p.choices or ()), p.doc))
    return out


def json_text(value: Any, limit: int = 20000) -> str:
    """A json/curve param as editable text (big inline traces are shown truncated)."""
    text = json.dumps(value, indent=1)
    return text if len(text) <= limit else text[:limit] + "\n… (edit this param in its viewer)"
