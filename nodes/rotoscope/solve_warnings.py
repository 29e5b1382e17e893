"""Never a silent rest pose: what the triangulate and solve nodes warn about or refuse.

- triangulate: a trace that shares no link with the skeleton, or a keyframe traced in
  fewer than two views of a rig that needs two, is an error (nothing could be solved);
  a link traced at a keyframe but not in enough views to triangulate is a warning.
- solve: a traced link left at rest at a keyframe (no segment there or in the window
  before it) or carried from an earlier keyframe is a warning naming keyframe and links;
  a solve in which no link was solved at any keyframe (the output would be the rest pose
  throughout) is an error.
Everything warned is also in the node's report.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from nodes.anim.motion import CARRIED, REST
from nodes.anim.skeleton import Skeleton

MAX_LINES = 12  # warning lines per node; the report holds every case
MAX_NAMES = 8


def _names(names: Sequence[str]) -> str:
    head = ", ".join(names[:MAX_NAMES])
    return head + (f" and {len(names) - MAX_NAMES} more" if len(names) > MAX_NAMES else "")


def _cap(lines: list[str], what: str) -> list[str]:
    if len(lines) <= MAX_LINES:
        return lines
    return lines[:MAX_LINES] + [f"... and {len(lines) - MAX_LINES} more keyframes {what} "
                                "(all listed in the report)"]


def pose_gaps(skeleton: Skeleton, poses: Mapping[int, Any], window: int
              ) -> tuple[dict[str, Any], list[str], bool]:
    """(report part, warning lines, nothing solved at all) for solved poses by frame."""
    links = skeleton.links
    at_rest: dict[int, list[str]] = {}
    carried: dict[int, list[str]] = {}
    solved_any = False
    for frame in sorted(poses):
        prov = poses[frame].provenance
        kinds = set(prov.values())
        if REST not in kinds and CARRIED not in kinds:  # the usual key: nothing to name
            solved_any |= bool(links)
            continue
        r = [n for n in links if prov.get(n) == REST]
        c = [n for n in links if prov.get(n) == CARRIED]
        solved_any |= len(r) < len(links)
        if r:
            at_rest[int(frame)] = r
        if c:
            carried[int(frame)] = c
    lines = [f"keyframe {f}: left at rest (no segment here or in the {window} keyframes "
             f"before): {_names(n)}" for f, n in at_rest.items()]
    lines = _cap(lines, "with links at rest")
    more = [f"keyframe {f}: carried from an earlier keyframe (no segment here): {_names(n)}"
            for f, n in carried.items()]
    lines += _cap(more, "with carried links")
    part = {"left_at_rest": at_rest, "carried_links": carried}
    return part, lines, bool(poses) and not solved_any


def all_rest_message(skeleton: Skeleton, segs: Sequence[Any]) -> str:
    """Why nothing was solved; segs: Segments3D (or anything with `segments` by link)."""
    seen = sorted({n for s in segs for n in getattr(s, "segments", s)})
    return (f"no link of skeleton {skeleton.name!r} was solved at any keyframe: the output "
            f"would be the rest pose throughout. Segments name {_names(seen) or 'nothing'}; "
            f"the skeleton's links are {_names(list(skeleton.links))}")


def trace_gaps(skeleton: Skeleton | None, trace: Mapping[int, Any], segments: Mapping[int, Any],
               views: Sequence[str], min_views: int) -> tuple[dict[str, Any], list[str],
                                                             str | None]:
    """(report part, warning lines, error or None) of a triangulation.

    trace: frame -> TraceKey; segments: frame -> Segments3D; views: the rig's cameras."""
    traced = set()
    few_views: dict[int, list[str]] = {}
    lost: dict[int, list[str]] = {}
    n_links = len(skeleton.links) if skeleton is not None else -1
    for frame in sorted(trace):
        key = trace[frame]
        if key is None:
            continue
        in_views = [v for v in views if key.segments.get(v)]
        seg = segments.get(frame)
        if (n_links > 0 and seg is not None and len(seg.segments) == n_links
                and len(in_views) >= min_views):
            # the usual key: every skeleton link triangulated, nothing lost or missing
            traced.update(seg.segments)
            continue
        names = {n for v in in_views for n in key.segments[v]}
        traced |= names
        if len(in_views) < min_views:
            few_views[int(frame)] = in_views
        links = skeleton.links if skeleton is not None else sorted(names)
        got = set(seg.segments) if seg is not None else set()
        miss = [n for n in links if n in names and n not in got]
        if miss:
            lost[int(frame)] = miss
    part = {"untriangulable": lost, "keyframes_with_too_few_views": few_views}
    error = None
    if skeleton is not None and traced and not traced & set(skeleton.links):
        error = (f"the trace shares no link with skeleton {skeleton.name!r}: the trace has "
                 f"{_names(sorted(traced))}; the skeleton's links are "
                 f"{_names(list(skeleton.links))}")
    elif few_views:
        f, vs = next(iter(few_views.items()))
        error = (f"{len(few_views)} keyframe(s) traced in fewer than {min_views} views, "
                 f"which this rig needs to triangulate: keyframe {f} has segments in "
                 f"{_names(vs) or 'no view'} (rig views: {_names(list(views))})")
    lines = _cap([f"keyframe {f}: traced but not in enough views to triangulate: {_names(n)}"
                  for f, n in lost.items()], "with untriangulable links")
    return part, lines, error
