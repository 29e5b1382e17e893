"""The stick-trace node and its editing API (format: docs/design.md §5 "File formats").

Every edit is a pure function Trace -> Trace that replaces at most one keyframe's
TraceKey, so the node's keyed output changes in exactly that key and only it re-solves.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from nodegraph import Keyed, NodeError, NodeType, Output, Param, file_identity
from nodes.anim.skeleton import SKELETONS
from nodes.anim.trace import (
    TRACED,
    Trace,
    TraceFormatError,
    TraceKey,
    known_trace,
    read_trace,
    trace_from_dict,
    trace_to_dict,
    validate_trace,
    write_trace,
)


def _with_key(trace: Trace, key: TraceKey) -> Trace:
    return Trace(trace.skeleton, trace.views, {**trace.keyframes, key.frame: key})


def _rebuild(key: TraceKey, **changes) -> TraceKey:
    kw = dict(frame=key.frame, segments=key.segments, twist=key.twist, root=key.root,
              provenance=key.provenance, connected=key.connected, confidence=key.confidence,
              heading=key.heading)
    kw.update(changes)
    return TraceKey(**kw)


def _key(trace: Trace, frame: int) -> TraceKey:
    try:
        return trace.keyframes[int(frame)]
    except KeyError:
        raise KeyError(f"no keyframe {frame} (keyframes: {trace.frames})") from None


def _check_view(trace: Trace, view: str) -> None:
    if view not in trace.views:
        raise KeyError(f"no view {view!r} (views: {', '.join(trace.views)})")


def add_keyframe(trace: Trace, frame: int, key: TraceKey | None = None) -> Trace:
    """A new (empty, or given) keyframe; refuses to overwrite an existing one."""
    if int(frame) in trace.keyframes:
        raise KeyError(f"keyframe {frame} exists; use replace_keyframe")
    return _with_key(trace, key if key is not None else TraceKey(int(frame), {}))


def replace_keyframe(trace: Trace, key: TraceKey) -> Trace:
    return _with_key(trace, key)


def delete_keyframe(trace: Trace, frame: int) -> Trace:
    _key(trace, frame)
    return Trace(trace.skeleton, trace.views,
                 {k: v for k, v in trace.keyframes.items() if k != int(frame)})


def set_segment(trace: Trace, frame: int, view: str, link: str, segment,
                provenance: str = TRACED) -> Trace:
    """Draw (or redraw) one link in one view; a hand edit makes it 'traced'."""
    _check_view(trace, view)
    key = _key(trace, frame)
    segs = {v: dict(s) for v, s in key.segments.items()}
    segs.setdefault(view, {})[link] = np.asarray(segment, float)
    prov = {v: dict(p) for v, p in key.provenance.items()}
    prov.setdefault(view, {})[link] = provenance
    return _with_key(trace, _rebuild(key, segments=segs, provenance=prov,
                                     confidence=_without(key.confidence, view, link)))


def _without(conf: Mapping, view: str, link: str) -> dict:
    """A suggestion's confidence goes once the segment is drawn (or deleted) by hand."""
    return {v: {k: c for k, c in ls.items() if not (v == view and k == link)}
            for v, ls in conf.items()}


def move_segment(trace: Trace, frame: int, view: str, link: str, delta,
                 end: str = "both") -> Trace:
    """Shift one segment's joint end, tip end or both by delta (du, dv) pixels."""
    key = _key(trace, frame)
    seg = key.segment(view, link)
    if seg is None:
        raise KeyError(f"keyframe {frame} has no {link!r} in view {view!r}")
    d = np.asarray(delta, float)
    mask = {"both": [1, 1], "joint": [1, 0], "tip": [0, 1]}[end]
    return set_segment(trace, frame, view, link, seg + np.outer(mask, d))


def delete_segment(trace: Trace, frame: int, view: str, link: str) -> Trace:
    key = _key(trace, frame)
    if key.segment(view, link) is None:
        raise KeyError(f"keyframe {frame} has no {link!r} in view {view!r}")
    segs = {v: {k: s for k, s in ls.items() if not (v == view and k == link)}
            for v, ls in key.segments.items()}
    prov = {v: {k: p for k, p in ls.items() if not (v == view and k == link)}
            for v, ls in key.provenance.items()}
    return _with_key(trace, _rebuild(key, segments=segs, provenance=prov,
                                     confidence=_without(key.confidence, view, link)))


def set_twist(trace: Trace, frame: int, link: str, degrees: float | None) -> Trace:
    """Hand-entered twist about the link's axis; None removes it (link default applies)."""
    key = _key(trace, frame)
    tw = {k: v for k, v in key.twist.items() if k != link}
    if degrees is not None:
        tw[link] = float(degrees)
    return _with_key(trace, _rebuild(key, twist=tw))


def set_root(trace: Trace, frame: int, view: str, point) -> Trace:
    _check_view(trace, view)
    key = _key(trace, frame)
    return _with_key(trace, _rebuild(key, root={**key.root, view: np.asarray(point, float)}))


def accept_suggestions(trace: Trace, frame: int, view: str | None = None) -> Trace:
    """Mark interpolated/tracked/detected segments of a keyframe as traced (the animator
    accepted them)."""
    key = _key(trace, frame)
    prov = {} if view is None else {v: p for v, p in key.provenance.items() if v != view}
    conf = {} if view is None else {v: c for v, c in key.confidence.items() if v != view}
    return _with_key(trace, _rebuild(key, provenance=prov, confidence=conf))


def accept_link(trace: Trace, frame: int, view: str, link: str) -> Trace:
    """One suggested segment (interpolated/tracked/detected) accepted as traced."""
    key = _key(trace, frame)
    prov = {v: {k: p for k, p in ls.items() if not (v == view and k == link)}
            for v, ls in key.provenance.items()}
    return _with_key(trace, _rebuild(key, provenance=prov, **_conf_without(key, view, link)))


def accept_confident(trace: Trace, threshold: float, view: str | None = None) -> Trace:
    """Every suggestion whose two ends are both at least `threshold` confident, accepted
    (all keyframes; suggestions without a confidence are left as they are)."""
    out = trace
    for frame, key in trace.keyframes.items():
        conf = getattr(key, "confidence", {}) or {}
        for v, links in conf.items():
            if view is not None and v != view:
                continue
            for link, (a, b) in links.items():
                if min(a, b) >= threshold and key.provenance_of(v, link) != TRACED:
                    out = accept_link(out, frame, v, link)
    return out


def _conf_without(key: TraceKey, view: str, link: str) -> dict:
    """The confidence field without one link's entry (when the key type carries one)."""
    conf = getattr(key, "confidence", None)
    if conf is None:
        return {}
    return {"confidence": {v: {k: c for k, c in ls.items() if not (v == view and k == link)}
                           for v, ls in conf.items()}}


def draw_segment(trace: Trace, frame: int, view: str, link: str, segment) -> Trace:
    """A hand-drawn segment at any frame: the keyframe is made if it is not one yet."""
    if int(frame) not in trace.keyframes:
        trace = add_keyframe(trace, frame)
    return set_segment(trace, frame, view, link, segment)


def restore_keys(trace: Trace, keys: Mapping[int, TraceKey | None]) -> Trace:
    """Keyframes put back as they were (None: the keyframe did not exist): undo of an edit."""
    out = {k: v for k, v in trace.keyframes.items() if k not in keys}
    out.update({int(f): k for f, k in keys.items() if k is not None})
    return Trace(trace.skeleton, trace.views, out)


@dataclass(frozen=True, eq=False)
class TraceEdit:
    """One of the edits above, as the engine's ParamEdit (nodegraph.commands.EditParam):
    applied to a stick-trace node's inline `trace` param, or, when `file` is set, to its
    sidecar file (read, edited, written back atomically; the param keeps its path). The
    inverse holds only the keyframes the edit replaced, never a copy of the trace."""

    label: str
    fn: Callable[..., Trace]
    args: tuple = ()
    file: str = ""  # resolved sidecar path; '' edits the inline document

    def apply(self, value: Any) -> tuple[Any, TraceEdit]:
        trace = self._read(value)
        new = self.fn(trace, *self.args)
        changed = {f: trace.keyframes.get(f) for f in set(trace.keyframes) | set(new.keyframes)
                   if trace.keyframes.get(f) is not new.keyframes.get(f)}
        inverse = TraceEdit(f"undo {self.label}", restore_keys, (changed,), self.file)
        if self.file:
            write_trace(new, self.file)
            return value, inverse
        return trace_to_dict(new), inverse

    def _read(self, value: Any) -> Trace:
        try:
            if self.file:
                return known_trace(self.file) or read_trace(self.file)
            data = json.loads(value) if isinstance(value, str) else value
            return trace_from_dict(data)
        except FileNotFoundError:
            raise NodeError(f"trace file not found: {self.file}") from None
        except json.JSONDecodeError as e:
            raise NodeError(f"the inline trace is not JSON text ({e})") from None
        except TraceFormatError as e:
            raise NodeError(str(e)) from None


def trace_to_keyed(trace: Trace) -> Keyed:
    return Keyed(dict(trace.keyframes), meta={"skeleton": trace.skeleton,
                                              "views": dict(trace.views)})


def keyed_to_trace(keyed: Mapping[int, TraceKey], meta: dict) -> Trace:
    return Trace(meta["skeleton"], meta["views"], dict(keyed))


# --- node ---------------------------------------------------------------------

def load_trace(params: dict, kept: Mapping[bytes, TraceKey] | None = None,
               made: dict[bytes, TraceKey] | None = None) -> Trace:
    """The node's trace (file or inline); `kept` / `made`: see `trace_from_dict`."""
    try:
        if params["file"]:
            return known_trace(params["file"]) or read_trace(params["file"], kept, made)
        if params["trace"] in (None, "", {}):
            raise NodeError("no trace: give a sidecar .trace.json `file` or an inline `trace`")
        data = params["trace"]
        return trace_from_dict(json.loads(data) if isinstance(data, str) else data, kept, made)
    except FileNotFoundError:
        raise NodeError(f"trace file not found: {params['file']}") from None
    except json.JSONDecodeError as e:  # a string `trace` is read as JSON text
        raise NodeError(f"the inline trace is not JSON text ({e})") from None
    except TraceFormatError as e:
        raise NodeError(str(e)) from None


def _compute(ctx, inputs: dict, params: dict) -> dict:
    # keys parsed and checked last time are reused when their object is the same (ctx.memo
    # holds only the current document's keys): an edit parses and checks its keys only
    memo = getattr(ctx, "memo", None)
    memo = memo if isinstance(memo, dict) else {}
    made: dict[bytes, TraceKey] = {}
    trace = load_trace(params, memo.get("keys"), made)
    if made:  # else the trace came unparsed from the file this process last wrote or read
        memo["keys"] = made
    problems = {}
    make = SKELETONS.get(trace.skeleton)
    if make is not None:
        problems = validate_trace(trace, make(), memo.setdefault("checked", {}))
        for frame, msgs in problems.items():
            ctx.warn(f"keyframe {frame}: {'; '.join(msgs[:3])}"
                     + (f" (+{len(msgs) - 3} more)" if len(msgs) > 3 else ""))
    report = {"keyframes": trace.frames, "views": list(trace.views), "skeleton": trace.skeleton,
              "problems": {str(k): v for k, v in problems.items()}}
    return {"trace": trace_to_keyed(trace), "report": report}


STICK_TRACE = NodeType(
    name="rotoscope.stick_trace",
    category="rotoscope",
    doc="Keyframe stick traces (one segment per link per view), from a sidecar .trace.json "
        "or inline JSON; keyed by keyframe so editing one key re-solves only it.",
    inputs=(),
    outputs=(Output("trace", "trace", doc="Keyed[TraceKey], meta {skeleton, views}"),
             Output("report", "report", doc="keyframes and validation problems")),
    params=(Param("file", "path", "", widget="file", doc="sidecar .trace.json"),
            Param("trace", "json", None, widget="multiline",
                  doc="inline trace document (documents before 0.1 named it `json`)")),
    compute=_compute,
    fingerprint=lambda params: file_identity(params.get("file", "")),
)

NODE_TYPES = [STICK_TRACE]
