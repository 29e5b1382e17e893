"""Validate and coerce parameter values against their declarations.

Values arrive from graph files (JSON types), scripts (Python values) and the command line
(`--set node.param=text`), so each type accepts its natural forms and nothing else."""

from __future__ import annotations

import json
import math
import re
from typing import TYPE_CHECKING, Any

from .declare import Param
from .errors import ParamError

if TYPE_CHECKING:
    from .declare import NodeType

_TRUE = {"1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off"}
_VEC_LEN = {"vec2": 2, "vec3": 3, "color": 4}
INT_LIMIT = 2**63  # int params end up in numpy int64 arrays


def utf8_fault(text: str) -> tuple[str, int] | None:
    """Where `text` is not UTF-8, (its raw bytes there in hex, '?' if none, the position);
    None for UTF-8 text. Bytes of another encoding (a Latin-1 file name from the command
    line or the disk) arrive as lone surrogates, which no file, hash or OpenCV call takes."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as exc:
        raw = text[exc.start:exc.end].encode("utf-8", "surrogateescape")
        return raw.hex(" ") if raw else "?", exc.start
    return None


def _check_utf8(p: Param, v: str) -> None:
    """Refuse text that is not Unicode: a file name in another encoding or a JSON
    "\\udce9" escape."""
    fault = utf8_fault(v)
    if fault is not None:
        raise ParamError(
            f"{p.name}: {_shown(v)} is not UTF-8 text (byte(s) {fault[0]} at position "
            f"{fault[1]}: a name written in another encoding); rename the file to a UTF-8 "
            "name (e.g. `convmv -f latin1 -t utf8 --notest FILE`) or give a link with one")


def coerce(param: Param, value: Any, *, from_text: bool = False) -> Any:
    """The value `param` holds for `value`, or ParamError naming what is wrong."""
    try:
        out = _coerce(param, value, from_text)
    except ParamError:
        raise
    except (TypeError, ValueError, OverflowError) as exc:
        raise ParamError(f"{param.name}: {exc}") from None
    _check_range(param, out)
    return out


def _shown(v: Any, most: int = 60) -> str:
    """A value as an error quotes it: a long text is cut, so a pasted file never floods
    the terminal."""
    r = repr(v)
    return r if len(r) <= most else f"{r[:most]}… ({len(str(v))} characters)"


def _coerce(p: Param, v: Any, from_text: bool) -> Any:
    t = p.type
    if t == "float":
        if isinstance(v, bool) or not isinstance(v, (int, float, str)):
            raise ParamError(f"{p.name}: expected a number, got {json_kind(v)}")
        if isinstance(v, str) and not from_text:
            raise ParamError(f"{p.name}: expected a number, got text {_shown(v)}")
        try:
            x = float(v)
        except ValueError:
            comma = re.fullmatch(r"\s*[-+]?\d*,\d+\s*", v)  # a locale's decimal comma
            hint = f" (a decimal comma: write {v.strip().replace(',', '.')})" if comma else ""
            raise ParamError(f"{p.name}: expected a number, got {_shown(v)}{hint}") from None
        if not math.isfinite(x):
            raise ParamError(f"{p.name}: {_shown(v)} is not a finite number")
        return x
    if t == "int":
        if isinstance(v, bool):
            raise ParamError(f"{p.name}: expected an integer, got {json_kind(v)}")
        if isinstance(v, float) and v.is_integer():
            return int(v)
        if isinstance(v, str) and from_text:
            text = v.strip()
            if len(text.lstrip("+-")) > 19:
                raise ParamError(f"{p.name}: an integer of {len(text.lstrip('+-'))} digits "
                                 "is out of range")
            try:
                v = int(text)
            except ValueError:
                try:  # "1e3", "24.0": a whole number written as a float
                    x = float(text)
                except ValueError:
                    x = math.nan
                if not (math.isfinite(x) and x.is_integer()):
                    raise ParamError(f"{p.name}: expected a whole number, got "
                                     f"{_shown(v)}") from None
                v = int(x)
        if not isinstance(v, int):
            raise ParamError(f"{p.name}: expected an integer, got {json_kind(v)}")
        if not -INT_LIMIT <= v < INT_LIMIT:
            raise ParamError(f"{p.name}: {str(v)[:20]}… is out of range (a 64-bit integer)")
        return v
    if t == "bool":
        if isinstance(v, bool):
            return v
        if isinstance(v, str) and from_text and v.strip().lower() in _TRUE | _FALSE:
            return v.strip().lower() in _TRUE
        raise ParamError(f"{p.name}: expected true or false, got {json_kind(v)}")
    if t in ("str", "path"):
        if not isinstance(v, str):
            raise ParamError(f"{p.name}: expected text, got {json_kind(v)}")
        _check_utf8(p, v)
        return v
    if t == "choice":
        if v not in p.choices:  # type: ignore[operator]
            raise ParamError(f"{p.name}: {_shown(v)} is not one of "
                             f"{', '.join(p.choices or ())}")
        return v
    if t in _VEC_LEN:
        return _vector(p, v, from_text)
    if t in ("curve", "json"):
        if isinstance(v, str) and from_text:
            try:
                v = json.loads(v)
            except json.JSONDecodeError as exc:
                raise ParamError(f"{p.name}: not valid JSON ({exc.msg})") from None
        _check_json(p, v)
        if t == "curve":
            _check_curve(p, v)
        return v
    raise ParamError(f"{p.name}: unknown parameter type {t!r}")


def _vector(p: Param, v: Any, from_text: bool) -> list[float]:
    if isinstance(v, str) and from_text:
        v = json.loads(v) if v.strip().startswith("[") else [s for s in v.split(",") if s.strip()]
    if not isinstance(v, (list, tuple)):
        raise ParamError(f"{p.name}: expected a list of numbers, got {json_kind(v)}")
    n = _VEC_LEN[p.type]
    if len(v) != n and not (p.type == "color" and len(v) == 3):
        raise ParamError(f"{p.name}: expected {n} numbers, got {len(v)}")
    out = []
    for x in v:
        if isinstance(x, bool) or not isinstance(x, (int, float, str)):
            raise ParamError(f"{p.name}: expected numbers, got {json_kind(x)}")
        f = float(x)
        if not math.isfinite(f):
            raise ParamError(f"{p.name}: {x!r} is not a finite number")
        out.append(f)
    return out


def _check_curve(p: Param, v: Any) -> None:
    if not isinstance(v, list) or not all(
            isinstance(pt, list) and len(pt) == 2 and all(
                isinstance(c, (int, float)) and not isinstance(c, bool) for c in pt) for pt in v):
        raise ParamError(f"{p.name}: a curve is a list of [x, y] number pairs")


def _check_json(p: Param, v: Any, depth: int = 0) -> None:
    if depth > 64:
        raise ParamError(f"{p.name}: nested too deeply")
    if v is None or isinstance(v, (bool, int, str)):
        return
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ParamError(f"{p.name}: {v!r} is not a finite number")
        return
    if isinstance(v, (list, tuple)):
        for x in v:
            _check_json(p, x, depth + 1)
        return
    if isinstance(v, dict):
        for k, x in v.items():
            if not isinstance(k, str):
                raise ParamError(f"{p.name}: object keys must be text, got {json_kind(k)}")
            _check_json(p, x, depth + 1)
        return
    raise ParamError(f"{p.name}: {json_kind(v)} is not a JSON value")


def _check_range(p: Param, v: Any) -> None:
    if p.type not in ("float", "int"):
        return
    if p.min is not None and v < p.min:
        raise ParamError(f"{p.name}: {v} is below the minimum {p.min}")
    if p.max is not None and v > p.max:
        raise ParamError(f"{p.name}: {v} is above the maximum {p.max}")


def json_kind(v: Any) -> str:
    """What a JSON value is, in words (a loaded document's objects are a dict subclass,
    whose class name `_Object` meant nothing to a user)."""
    for t, word in ((bool, "true/false"), (int, "an integer"), (float, "a number"),
                    (str, "text"), (list, "a list"), (dict, "an object")):
        if isinstance(v, t):
            return word
    return "null" if v is None else type(v).__name__


def bad_value_notes(node_type: NodeType | None, bad: dict[str, Any]) -> list[str]:
    """A node's param values a graph file gives that its type refuses (kept by a repairing
    load: the default is in force, the node does not run until the param is set)."""
    out = []
    for name, raw in bad.items():
        p = node_type.param(name) if node_type is not None else None
        try:
            if p is not None:
                coerce(p, raw)
            why = "not a value of this parameter"
        except ParamError as exc:
            why = str(exc).removeprefix(f"{name}: ")
        out.append(f"bad value for {name!r} in the file: {short_repr(raw)} ({why}); "
                   "set it to run the node")
    return out


def short_repr(value: Any, most: int = 60) -> str:
    """`repr(value)`, cut at `most` characters (a message quoting what a file holds)."""
    shown = repr(value)
    return shown if len(shown) <= most else shown[:most] + "…"
