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

from nodegraph.keyed import Keyed, KeyParts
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


def _pose_gap(links: Sequence[str], prov: Mapping[str, str]
              ) -> tuple[list[str], list[str], bool] | None:
    """One pose's part of `pose_gaps`: None for the usual key (nothing at rest or carried),
    else (links at rest, links carried, some link solved)."""
    kinds = set(prov.values())
    if REST not in kinds and CARRIED not in kinds:
        return None
    r = [n for n in links if prov.get(n) == REST]
    c = [n for n in links if prov.get(n) == CARRIED]
    return r, c, len(r) < len(links)


def pose_gaps(skeleton: Skeleton, poses: Mapping[int, Any], window: int,
              parts: KeyParts | None = None, changed: Sequence[int] | None = None
              ) -> tuple[dict[str, Any], list[str], bool]:
    """(report part, warning lines, nothing solved at all) for solved poses by frame.

    parts: kept between calls (the node's `KeyParts`), with `changed` the keys whose pose
    may differ since (None: all): only those keys' parts are re-made."""
    links = skeleton.links

    def make(frames: list[int]) -> list[Any]:
        out = []
        for f in frames:
            g = _pose_gap(links, poses[f].provenance)
            out.append((None, (), bool(links) if g is None else g[2], g))
        return out

    parts = (parts if parts is not None else KeyParts()).update(_sorted_keys(poses), changed, make)
    at_rest: dict[int, list[str]] = {}
    carried: dict[int, list[str]] = {}
    for frame, (r, c, _) in parts.notes().items():
        if r:
            at_rest[int(frame)] = r
        if c:
            carried[int(frame)] = c
    # a link at rest at every keyframe (never traced: humanoid17's Head under detections)
    # is one line, not one per keyframe that buries the keyframes where a link went missing
    everywhere = _at_rest_everywhere(at_rest, len(poses))
    lines = [f"left at rest at every keyframe (never traced): {_names(everywhere)}"] \
        if everywhere else []
    per_key = {f: [x for x in n if x not in everywhere] for f, n in at_rest.items()}
    order = _sorted_keys(poses)
    lines += _cap([f"{_frames(fs, order)}: left at rest (no segment here or in the {window} "
                   f"keyframes before): {_names(n)}"
                   for fs, n in _by_links({f: n for f, n in per_key.items() if n})],
                  "with links at rest")
    more = [f"{_frames(fs, order)}: carried from an earlier keyframe (no segment here): "
            f"{_names(n)}" for fs, n in _by_links(carried)]
    lines += _cap(more, "with carried links")
    part = {"left_at_rest": at_rest, "carried_links": carried}
    return part, lines, bool(poses) and not parts.tallies()[True]


def _by_links(per_key: Mapping[int, list[str]]) -> list[tuple[list[int], list[str]]]:
    """The keyframes grouped by the links they name, in order of each group's first
    keyframe: on real footage a hand out of view for a second is one line, not 30."""
    groups: dict[tuple[str, ...], list[int]] = {}
    for f in sorted(per_key):
        groups.setdefault(tuple(per_key[f]), []).append(f)
    return [(fs, list(names)) for names, fs in groups.items()]


MAX_RUNS = 6  # runs of keyframes named in one line


def _frames(frames: list[int], order: Sequence[int]) -> str:
    """'keyframe 4', or 'keyframes 4, 10-40 (16), 52': runs of keyframes that follow one
    another in the clip's keyframes (`order`) as first-last (how many)."""
    if len(frames) == 1:
        return f"keyframe {frames[0]}"
    at = {f: i for i, f in enumerate(order)}
    runs: list[list[int]] = []
    for f in frames:
        if runs and at.get(f, -2) == at.get(runs[-1][-1], -9) + 1:
            runs[-1].append(f)
        else:
            runs.append([f])
    text = [f"{r[0]}" if len(r) == 1 else f"{r[0]}-{r[-1]} ({len(r)})" for r in runs]
    rest = sum(len(r) for r in runs[MAX_RUNS:])
    tail = f" and {rest} more" if rest else ""
    return "keyframes " + ", ".join(text[:MAX_RUNS]) + tail


def _at_rest_everywhere(at_rest: Mapping[int, list[str]], n_keys: int) -> list[str]:
    """The links at rest at all `n_keys` keyframes (more than one), in link order."""
    if n_keys < 2 or len(at_rest) < n_keys:
        return []
    rows = iter(at_rest.values())
    common = list(next(rows))
    for names in rows:
        keep = set(names)
        common = [x for x in common if x in keep]
    return common


def _sorted_keys(values: Mapping[int, Any]) -> list[int]:
    return values.keys_sorted if isinstance(values, Keyed) else sorted(values)


def all_rest_message(skeleton: Skeleton, segs: Sequence[Any]) -> str:
    """Why nothing was solved; segs: Segments3D (or anything with `segments` by link)."""
    seen = sorted({n for s in segs for n in getattr(s, "segments", s)})
    return (f"no link of skeleton {skeleton.name!r} was solved at any keyframe: the output "
            f"would be the rest pose throughout. Segments name {_names(seen) or 'nothing'}; "
            f"the skeleton's links are {_names(list(skeleton.links))}")


def _trace_gap(skeleton: Skeleton | None, key: Any, seg: Any, views: Sequence[str],
               min_views: int) -> tuple[frozenset[str], list[str] | None, list[str] | None] | None:
    """One keyframe's part of `trace_gaps`: None for the usual key (every skeleton link
    triangulated in enough views), else (names traced, views if too few, links lost)."""
    n_links = len(skeleton.links) if skeleton is not None else -1
    in_views = [v for v in views if key.segments.get(v)]
    if (n_links > 0 and seg is not None and len(seg.segments) == n_links
            and len(in_views) >= min_views):
        return None
    names = {n for v in in_views for n in key.segments[v]}
    links = skeleton.links if skeleton is not None else sorted(names)
    got = set(seg.segments) if seg is not None else set()
    miss = [n for n in links if n in names and n not in got]
    return (frozenset(names), in_views if len(in_views) < min_views else None, miss or None)


def trace_gaps(skeleton: Skeleton | None, trace: Mapping[int, Any], segments: Mapping[int, Any],
               views: Sequence[str], min_views: int, parts: KeyParts | None = None,
               changed: Sequence[int] | None = None
               ) -> tuple[dict[str, Any], list[str], str | None]:
    """(report part, warning lines, error or None) of a triangulation.

    trace: frame -> TraceKey; segments: frame -> Segments3D; views: the rig's cameras.
    parts: kept between calls (the node's `KeyParts`), with `changed` the keyframes whose
    trace or segments may differ since (None: all; the skeleton, views and min_views the
    same): only those keyframes are re-checked, so an edit costs its keys."""
    def make(frames: list[int]) -> list[Any]:
        out = []
        for f in frames:
            key = trace[f]
            if key is None:
                out.append(None)
                continue
            g = _trace_gap(skeleton, key, segments.get(f), views, min_views)
            out.append((None, (), g is None, g))  # tally: a usual key traced every link
        return out

    parts = (parts if parts is not None else KeyParts()).update(_sorted_keys(trace), changed, make)
    skel_hit = bool(parts.tallies()[True])
    traced: set[str] = set()
    few_views: dict[int, list[str]] = {}
    lost: dict[int, list[str]] = {}
    for frame, g in parts.notes().items():
        traced |= g[0]
        if g[1] is not None:
            few_views[int(frame)] = g[1]
        if g[2] is not None:
            lost[int(frame)] = g[2]
    if skel_hit and skeleton is not None:
        traced |= set(skeleton.links)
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
    order = _sorted_keys(trace)
    lines = _cap([f"{_frames(fs, order)}: traced but not in enough views to triangulate: "
                  f"{_names(n)}" for fs, n in _by_links(lost)], "with untriangulable links")
    return part, lines, error
