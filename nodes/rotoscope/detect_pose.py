"""Node `rotoscope.detect_pose`: detected 2-D keypoints as stick-trace suggestions.

Runs BlazePose (pose_detector) on each view's frames — a stride (default), every frame, or
the linked trace's keyframes — with every frame's detection cached on disk by video
content, frame and model, so a re-run costs only the reading. Then, in order:
0. views at other frame rates are paired by time on the reference's clock (view_clock);
1. sync: the views' offsets from the keypoints' motion (keypoint_sync; `sync_frames`
   frames of each view are detected densely for it), or given by hand, or none;
2. left/right swaps resolved across views (with a rig) and over time (lr_swaps);
3. a suggested segment per mapped link per view (landmark_map), provenance "detected",
   per-endpoint confidence, merged into the linked trace without replacing any segment.
No person, low confidence and jumps (a detection leaping to someone else) are reported per
view and frame; no suggestion is made there.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from nodegraph import Input, Keyed, NodeError, NodeType, Output, Param
from nodegraph.params import short_repr
from nodes.anim.camera import picture_turns
from nodes.anim.skeleton import humanoid17
from nodes.anim.trace import Trace, ViewInfo

from .detections import Detections, ViewDetections, merge_suggestions, suggest_keys
from .landmark_map import link_map
from .lr_swaps import body_size, resolve_swaps
from .person_select import drop_strays, point_param, select_person
from .pose_detector import (
    MODEL_ID,
    N_LANDMARKS,
    DetectionCache,
    default_cache_dir,
    detect_frames,
    detections_key,
    load_detector,
)
from .region_detect import RegionDetector
from .sync import Sync
from .video_source import FootageError, footage_identity, open_source, warn_views
from .view_clock import ViewClock, view_clock
from .view_files import video_paths

MAX_OFFSET = 10_000_000  # frames: `last`'s limit too (46 hours at 60 fps)
JUMP_BODY = 1.0  # a hips jump of this many body sizes between detections is flagged
# the view checks' way out when they are misled (a rig they cannot judge): the user's call
CHECK_OFF = (". If the names and the crop are known right, set detect_pose's check_views "
             "off to go on without this check")

UNREADABLE_HINT = ("re-encode it (an H.264 .mp4 or an image sequence) or leave it out of "
                   "`videos`")


def _fingerprint(params: dict) -> Any:
    try:
        return repr([footage_identity(p) for p in video_paths(params.get("videos", "")).values()])
    except NodeError as exc:
        return str(exc)


def detect_view(ctx: Any, name: str, path: Path, frames: list[int], cache_dir: Path,
                detector, done: list[int], total: int,
                damaged: dict[str, set[int]] | None = None,
                clock: ViewClock | None = None) -> tuple[ViewDetections, int]:
    """One view's detections at `frames` (cached per video), and how many frames the
    detector ran on; a frame that does not decode is no detection, added to `damaged`
    (view -> frames) for the node to warn of once, else warned here. With a `clock`,
    `frames` are clock frames of the view's own timeline (view_clock: each takes the
    view's frame nearest its time), and so are the detections' frames."""
    try:
        src = open_source(str(path))
    except FootageError as exc:
        raise NodeError(f"view {name!r}: {exc}: {UNREADABLE_HINT}") from None
    clock = clock or ViewClock(float(src.fps))
    want = np.array(sorted(f for f in frames if f >= 0), int)
    own = clock.source(name, want)
    inside = own < src.n_frames
    want, own = want[inside], own[inside]
    cache = DetectionCache(cache_dir, detections_key(path, src))

    def progress(i: int, n: int) -> None:
        ctx.report(done[0] + i, total, f"detecting {name}: frame {i}/{n}")

    bad: list[int] = []
    dets, run = detect_frames(src.frame, sorted(set(own.tolist())), cache, detector,
                              progress, damaged=bad)
    if damaged is not None:
        damaged.setdefault(name, set()).update(bad)
    elif bad:
        warn_damaged(ctx, {name: set(bad)}, {name: path})
    done[0] += len(frames)
    pts = np.full((len(want), N_LANDMARKS, 2), np.nan)
    conf = np.zeros((len(want), N_LANDMARKS))
    for i, f in enumerate(own):
        d = dets.get(int(f))
        if d is not None and d.found:
            pts[i], conf[i] = d.points, d.confidence
    fps = clock.fps if clock.factor(name) != 1.0 else float(src.fps)
    src.close()
    return ViewDetections(name, str(path), tuple(src.size), fps, want, pts, conf), run


def _first_frames(fs: list[int]) -> str:
    return ", ".join(map(str, fs[:8])) + (" …" if len(fs) > 8 else "")


def warn_damaged(ctx: Any, damaged: dict[str, set[int]], paths: dict[str, Path]) -> None:
    """One warning for the frames that do not decode, naming each view, file and frame."""
    views = {n: sorted(f) for n, f in damaged.items() if f}
    if not views:
        return
    frames = _first_frames
    if len(views) == 1:
        ((n, fs),) = views.items()
        ctx.warn(f"view {n!r}: {len(fs)} frame(s) of {paths[n]} do not decode (the file is "
                 f"damaged there): frame {frames(fs)} taken as no detection; re-export the "
                 "video to use them")
        return
    each = "; ".join(f"view {n!r} ({paths[n]}): frame {frames(fs)}" for n, fs in views.items())
    ctx.warn(f"{sum(map(len, views.values()))} frame(s) of {len(views)} views do not decode "
             f"(the files are damaged there), taken as no detection: {each}; re-export the "
             "videos to use them")


def detection_jumps(v: ViewDetections, offset: int = 0) -> list[int]:
    """Sync frames where the hips leap more than JUMP_BODY body sizes from the last
    detection (another person, or a false detection)."""
    found = np.flatnonzero(v.found)
    if len(found) < 2:
        return []
    hips = v.points[found][:, [23, 24]].mean(axis=1)
    size = body_size(v.points[found])
    step = np.linalg.norm(np.diff(hips, axis=0), axis=1) / max(size, 1e-9)
    gap = np.diff(v.frames[found])
    bad = step > JUMP_BODY * np.maximum(1.0, 0.35 * gap)
    return [int(v.frames[found[i + 1]]) - offset for i in np.flatnonzero(bad)]


def _wanted_frames(params: dict, trace_frames: list[int], n_frames: int) -> list[int]:
    first = int(params["first"])
    last = int(params["last"]) if int(params["last"]) >= 0 else n_frames - 1
    if params["frames"] == "keyframes":
        if not trace_frames:
            raise NodeError("frames = keyframes needs a linked trace with keyframes")
        return [f for f in trace_frames if first <= f <= last]
    step = 1 if params["frames"] == "all" else int(params["stride"])
    return list(range(first, last + 1, step))


def _compute(ctx: Any, inputs: dict, params: dict) -> dict:
    paths = video_paths(params["videos"])
    skeleton = inputs.get("skeleton") or humanoid17()
    try:
        override = params["map"]
        try:
            override = json.loads(override) if isinstance(override, str) and override \
                else override
        except json.JSONDecodeError as exc:  # the bare decoder message names no param
            raise ValueError(f"map: not JSON ({exc}); expected {{link: [joint end, tip "
                             "end]}, e.g. {\"LeftArm\": [\"left_shoulder\", "
                             "\"left_elbow\"]}") from None
        links, untraced = link_map(skeleton, override or {})
    except ValueError as exc:
        raise NodeError(str(exc)) from None
    if not links:  # say it before the detector runs, not as an empty fit downstream
        names = [j.name for j in skeleton.joints]
        raise NodeError(
            f"no link of the skeleton {skeleton.name!r} maps to a detected landmark (joints "
            f"{', '.join(names[:6])}{' …' if len(names) > 6 else ''}): the map reads joint "
            "names such as LeftArm / upper_arm.L / lShldr (docs/detection.md); rename the "
            "joints or give the `map` param, e.g. {\"" + names[min(1, len(names) - 1)]
            + "\": [\"left_shoulder\", \"left_elbow\"]}")
    existing = inputs.get("trace")
    trace_frames = sorted(existing) if existing is not None else []
    cache_dir = ctx.write_folder("cache_dir", params["cache_dir"], default_cache_dir()) \
        if params["cache_dir"] else default_cache_dir()
    rig = inputs.get("rig")
    if rig is not None:
        missing = [n for n in paths if n not in rig.names]
        if missing:
            calib = rig.imported.get("source")
            raise NodeError(f"the rig has no camera for view(s) "
                            f"{', '.join(f'{n} ({paths[n]})' for n in missing)} (rig "
                            f"cameras{f' in {calib}' if calib else ''}: "
                            f"{', '.join(rig.names)}); view names are the video "
                            "file stems: rename the videos, or map the calibration's names "
                            "onto them with the camera_rig's `rename`, "
                            + rename_hint(list(paths), rig.names)
                            + "; a camera the calibration lacks: leave its video out of "
                            "`videos`")
    if params["reference"] and params["reference"] not in paths:
        raise NodeError(f"reference: no view {params['reference']!r} (views, named by the "
                        f"video file stems: {', '.join(paths)}); leave it empty for the first")
    sizes, opened = {}, {}
    for n, p in paths.items():
        try:
            opened[n] = src = open_source(str(p))
        except FootageError as exc:
            raise NodeError(f"view {n!r}: {exc}: {UNREADABLE_HINT}") from None
        sizes[n] = src.n_frames
        src.close()
    warn_views(ctx, opened)
    # views at other frame rates are paired by time on the reference's clock (view_clock)
    clock = view_clock(footage_rates(opened), params["reference"] or next(iter(paths)))
    sizes = {n: clock.length(n, k) for n, k in sizes.items()}
    note_rates(ctx, clock)
    n_ref = min(sizes.values())
    want = _wanted_frames(params, trace_frames, n_ref)
    mode = params["sync"]
    if mode == "keypoints" and len(paths) == 1:
        mode = "none"  # one camera has no other clock to line up with: not an error
    dense = int(params["sync_frames"]) if mode == "keypoints" else 0
    dense_frames = list(range(0, dense))
    lag = int(params["max_lag"])
    # every view: the dense sync window plus the wanted frames (in its own clock until the
    # sync is known; the shifted frames are detected after it)
    plan = {n: sorted(set(dense_frames) | set(want)) for n in paths}
    total = sum(len(v) for v in plan.values())
    done = [0]
    model_box: list = []

    def detector():
        if not model_box:
            model_box.append(load_detector())
        return model_box[0]

    views, ran, damaged = {}, {}, {}
    for n, p in paths.items():
        views[n], ran[n] = detect_view(ctx, n, p, plan[n], cache_dir, detector, done, total,
                                       damaged, clock)
    dets = Detections(views)
    sync_report: dict[str, Any] = {"mode": mode}
    if mode != params["sync"]:
        sync_report["note"] = "one view: nothing to sync"
    offsets = {n: 0 for n in paths}
    subframe: dict[str, float] | None = None
    rig_notes: list[str] = []
    if rig is not None:  # cameras calibrated at another image size than the footage's
        from nodes.anim.rig import fit_rig

        calibrated = rig
        checked = params["check_views"]
        try:
            rig, rig_notes = fit_rig(rig, {n: v.size for n, v in views.items()})
        except ValueError as exc:
            raise NodeError(str(exc)) from None
        from .view_checks import (
            camera_naming,
            camera_naming_message,
            image_fit_check,
            image_fit_message,
        )

        # footage cropped otherwise than image_fit takes it (ffmpeg's crop is centred)
        unfit = image_fit_check(Detections(views), calibrated, rig) if checked else None
        if unfit is not None:
            raise NodeError(image_fit_message(unfit) + CHECK_OFF)

        # videos named for the wrong cameras: every later step would drop the actor as
        # "another person" or solve garbage; said here, with the rename that fits
        misnamed = camera_naming(Detections(views), rig) if checked else None
        if misnamed is not None:
            raise NodeError(camera_naming_message(misnamed) + CHECK_OFF)
    reference = params["reference"] or next(iter(paths))
    try:
        point = point_param(params["person"], views[reference].size)
    except ValueError as exc:
        raise NodeError(f"person: {exc} in view {reference!r}") from None
    crops = RegionDetector(paths, cache_dir, detector)
    one = None  # the actor in every view before the sync (unsynced: it is redone after)
    if mode == "keypoints":
        from .keypoint_sync import (
            epipolar_offsets,
            keypoint_offsets,
            unsynced_notes,
            wide_epipolar_offsets,
        )

        one = select_person(Detections(views), rig, reference, crops, want[0], point)
        if rig is not None and params["check_views"]:  # said before the sync fails
            check_actor_kept(None, Detections(views), one, rig, paths)
        window = Detections({n: _window(v, dense) for n, v in one[0].views.items()})
        try:
            # a camera hung upside down (or on its side) moves the other way in its picture
            turns = {n: picture_turns(rig.camera(n)) for n in window.names
                     if rig is not None and n in rig.names}
            sub, rep = keypoint_offsets(window, params["reference"] or None, lag, turns)
        except ValueError as exc:
            raise NodeError(f"keypoint sync: {exc}") from None
        sync_report.update(motion=rep, offsets_motion={n: round(o, 2) for n, o in sub.items()})
        if rig is not None and params["sync_refine"]:
            ref = params["reference"] or next(iter(paths))
            sub, rep = epipolar_offsets(window, rig, sub, ref)
            # a camera started further apart than max_lag: found by the geometry over
            # every lag the clips allow, then refined as the others are
            wide, wide_rep = wide_epipolar_offsets(window, rig, sub, ref)
            if wide_rep["moved"]:
                sub, rep = epipolar_offsets(window, rig, wide, ref)
            sync_report["epipolar"] = rep
            sync_report["wide"] = wide_rep
        offsets = {n: int(round(o)) for n, o in sub.items()}
        warned, noted = unsynced_notes(sync_report["motion"], sync_report.get("epipolar"),
                                       offsets, lag, views[reference].fps,
                                       sync_report.get("wide"))
        for note in warned:
            ctx.warn(note)
        if noted:
            sync_report["notes"] = noted
        subframe = sub if params["subframe"] else None
        sync_report["offsets_subframe"] = {n: round(o, 2) for n, o in sub.items()}
    elif mode == "manual":
        given = params["offsets"] or {}
        if not isinstance(given, dict):
            raise NodeError(f"offsets: expected {{view: frames}} such as {{\"cam02\": -3}}, "
                            f"got {short_repr(given, 60)}")
        bad = [k for k in given if k not in paths]
        if bad:
            raise NodeError(f"offsets: no view {', '.join(bad)} (views: {', '.join(paths)})")
        words = {k: v for k, v in given.items()
                 if isinstance(v, bool) or not isinstance(v, int | float)
                 or (isinstance(v, float) and not v.is_integer())}
        if words:
            raise NodeError("offsets: a view's offset is a whole number of frames, got "
                            + ", ".join(f"{k}: {short_repr(v, 30)}" for k, v in words.items()))
        far = {k: v for k, v in given.items() if abs(v) > MAX_OFFSET}
        if far:  # beyond any footage; said before a 300-digit frame number is printed
            raise NodeError("offsets: beyond any footage (more than "
                            f"{MAX_OFFSET:,} frames): "
                            + ", ".join(f"{k}: {short_repr(v, 30)}" for k, v in far.items()))
        # typed as each view's own source frame of sync frame 0: in clock frames here
        offsets = {n: clock.to_clock(n, given.get(n, 0)) for n in paths}
    if params["frames"] != "keyframes":
        want = two_view_span(params, trace_frames, want, offsets, sizes, n_ref)
    check_coverage(ctx, params, want, offsets, sizes)
    # detect the wanted frames in each view's own clock, whatever set the offsets (manual
    # ones too: an odd offset at stride 2 would otherwise miss every key), and, to
    # interpolate to the sub-frame offset, the neighbouring frame the fraction points to
    need = {n: {f + offsets[n] for f in want} for n in paths}
    if subframe is not None:
        for n in paths:
            step = 1 if subframe[n] > offsets[n] else -1
            need[n] |= {f + step for f in need[n] if f + step >= 0}
    shifted = {n: sorted(need[n] - set(views[n].frames.tolist())) for n in paths}
    total += sum(len(s) for s in shifted.values())
    for n, p in paths.items():
        if shifted[n]:
            extra, r = detect_view(ctx, n, p, sorted(set(shifted[n]) |
                                                     set(views[n].frames.tolist())),
                                   cache_dir, detector, done, total, damaged, clock)
            views[n], ran[n] = extra, ran[n] + r
    warn_damaged(ctx, damaged, paths)
    sync_report["offsets"] = offsets
    dets = Detections(views, offsets)
    if one is None or any(offsets.values()) or any(shifted.values()):
        one = select_person(dets, rig, reference, crops, want[0], point)
    if rig is not None:
        check_actor_kept(ctx, dets, one, rig, paths, params["check_views"])
    dets, people = Detections(one[0].views, offsets), one[1]
    crops.close()
    people.update(detected_in_crops=crops.run, crops_from_cache=crops.asked - crops.run)
    warn_people(ctx, people)
    swap_mode = params["swaps"]
    if swap_mode == "views_and_time" and rig is None:
        ctx.warn("swaps: no rig linked, so left/right swaps are resolved over time only")
    swaps = {"swaps_fixed": 0, "method": "off"}
    if swap_mode != "off":
        dets, swaps = resolve_swaps(dets, rig if swap_mode == "views_and_time" else None)
    if rig is not None and people["views"]:  # limbs of the other person: not the actor's
        dets, people["landmarks_dropped"] = drop_strays(dets, rig)
    if rig is not None:
        swaps["actor_up"] = check_actor_up(ctx, dets, rig)
    if subframe is not None:  # after the swaps: interpolating across a relabelling mixes sides
        from .keypoint_sync import subframe_views

        dets, sync_report["subframe"] = subframe_views(dets, subframe)
    # report people problems per view and frame; withhold suggestions at jumps
    jumps = {n: detection_jumps(v, offsets[n]) for n, v in dets.views.items()}
    no_person = {n: [int(f) - offsets[n] for f in v.frames[~v.found]]
                 for n, v in dets.views.items()}
    keys, notes = suggest_keys(dets, links, want, float(params["min_confidence"]))
    for n, fs in jumps.items():
        for f in fs:
            k = keys.get(f)
            notes.setdefault(f, {})[n] = "jump: the detection leapt (another person?)"
            if k is not None and n in k.segments:
                from nodes.anim.trace import TraceKey
                rest = {v: s for v, s in k.segments.items() if v != n}
                keys[f] = TraceKey(f, rest, provenance={v: p for v, p in k.provenance.items()
                                                        if v != n},
                                   confidence={v: c for v, c in k.confidence.items()
                                               if v != n}) if rest else None
    keys = {f: k for f, k in keys.items() if k is not None}
    lone: dict[str, list[int]] = {}
    if rig is not None and len(paths) > 1:
        keys, lone = drop_lone_keys(ctx, keys, existing or {})
    face = _face_report(keys, links, dets, rig, params)
    merged, held = merge_suggestions(dict(existing or {}), keys)
    view_info = {n: ViewInfo(n, params_source(params, n, paths), v.size)
                 for n, v in dets.views.items()}
    meta = {"skeleton": skeleton.name, "views": view_info}
    trace = Trace(skeleton.name, view_info, merged)
    # the Sync's offsets are each view's own source frame of sync frame 0
    sync = Sync(params["reference"] or next(iter(paths)),
                {n: clock.to_own(n, o) for n, o in offsets.items()}, {}, mode != "keypoints")
    report = {
        "views": list(paths), "frames": len(want), "model": MODEL_ID,
        "fps": {n: round(float(opened[n].fps), 3) for n in paths}, "clock": clock.report(),
        # frames of each file (a view read at another rate repeats or skips some)
        "detected_now": ran, "from_cache": {
            n: len(np.unique(clock.source(n, views[n].frames))) - ran[n] for n in paths},
        "cache": str(cache_dir), "sync": sync_report, "swaps": swaps, "rig_fit": rig_notes,
        "people": people,
        "no_person": {n: fs for n, fs in no_person.items() if fs},
        "jumps": {n: fs for n, fs in jumps.items() if fs},
        "per_frame": {str(f): v for f, v in sorted(notes.items())},
        "links": {k: [_spec_text(a), _spec_text(b)] for k, (a, b) in links.items()},
        "untraced_links": untraced, "suggested_keys": len(keys), "face_heading": face,
        "one_view_keys": lone,
        "kept_traced_segments": held,
    }
    if not any(v.found.any() for v in dets.views.values()):
        raise NodeError("no person detected in any view "
                        f"({', '.join(f'{n}: {len(v.frames)} frames' for n, v in views.items())})")
    for n, v in dets.views.items():
        if not v.found.any():
            ctx.warn(f"view {n!r}: no person detected in any of its {len(v.frames)} frames")
        elif no_person[n]:  # headless, the report alone would leave the gaps unseen
            out = set(people["views"].get(n, {}).get("left_out", ())) & set(no_person[n])
            why = (f"no person detected in {len(no_person[n])}" if not out else
                   f"no person kept in {len(no_person[n])} ({len(out)} left out as another "
                   f"person, report.people; {len(no_person[n]) - len(out)} with none "
                   "detected)")
            ctx.warn(f"view {n!r}: {why} of its {len(v.frames)} frames (sync frames "
                     f"{frame_ranges(no_person[n])}): no suggestions there (report.no_person)")
    return {"trace": Keyed(dict(trace.keyframes), meta=meta), "detections": dets,
            "sync": sync, "report": report}


def two_view_span(params: dict, trace_frames: list[int], want: list[int],
                  offsets: dict[str, int], sizes: dict[str, int], n_ref: int) -> list[int]:
    """The wanted sync frames, with `first` / `last` at their defaults, cut to the frames
    at least two views film once shifted (all of them with one view): a camera started
    late or stopped early must not cut the others' clip, nor leave keys only one view
    films, which nothing can triangulate. Explicit `first` / `last` are kept as given."""
    if len(offsets) < 2:
        return want
    if int(params["last"]) < 0:
        ends = sorted((sizes[n] - offsets[n] for n in offsets), reverse=True)
        if ends[1] != n_ref:
            want = _wanted_frames(params, trace_frames, ends[1])
    if int(params["first"]) == 0:
        start = sorted(max(0, -offsets[n]) for n in offsets)[1]
        want = [f for f in want if f >= start]
    return want


def drop_lone_keys(ctx: Any, keys: dict[int, Any], existing: Mapping[int, Any]
                   ) -> tuple[dict[int, Any], dict[str, list[int]]]:
    """Suggested keys only one view offers (the others found no person, or not with the
    confidence asked, or their footage does not reach) are left out, warned by view: the
    rig's triangulation refuses a keyframe in one view, which failed the whole shot. A
    key the linked trace has at that frame is merged as it is, the traced views counting."""
    lone: dict[str, list[int]] = {}
    kept = {}
    for f, k in keys.items():
        if len(k.segments) < 2 and f not in existing:
            lone.setdefault(next(iter(k.segments)), []).append(f)
        else:
            kept[f] = k
    if lone:
        ctx.warn(f"{sum(map(len, lone.values()))} of {len(keys)} suggested keyframes left "
                 "out: only one view offers segments there, and the rig triangulates "
                 "from two ("
                 + "; ".join(f"{v} alone at sync frames {frame_ranges(fs)}"
                             for v, fs in lone.items())
                 + "; why the others offer none: report.per_frame)")
    return kept, lone


MIN_LEFT_OUT = 5  # frames with a person, every one left out: the camera, not a bystander


def check_actor_kept(ctx: Any | None, before: Detections,
                     selected: tuple[Detections, dict[str, Any]], rig: Any,
                     paths: Mapping[str, Path], refuse: bool = True) -> None:
    """A view whose detected person was left out as "another person" in every frame (an
    error) or in most (a warning) is, as likely, not filmed as the rig says: the person
    is nowhere near where the other views put the actor (a wrong K, pose or unit of that
    camera, or another camera's video). Said so, naming the camera, the calibration and
    the video, where it was "the person is detected in only 0 frames" (keypoint sync) or
    "no person detected" later. No `ctx`: the error only; `refuse` False (check_views
    off): a warning. (A bystander nearer one camera is found again in a crop around the
    actor, so is not left out.)"""
    after, report = selected
    for n, what in report["views"].items():
        found, out = int(before.views[n].found.sum()), len(what.get("left_out", ()))
        if found < MIN_LEFT_OUT or 2 * out <= found:
            continue
        calib = (rig.imported.get("source") if rig is not None and rig.imported
                 else None) or "the rig"
        fix = (f"camera {n!r} of {calib} may not fit {paths.get(n, n)}: check its K (in "
               "pixels), pose, unit and `image_fit`, and that the video is that camera's")
        if not after.views[n].found.any():
            said = (f"view {n!r}: the person detected in its {found} frames is, in every "
                    "one, away from where the other views put the actor through the rig, so "
                    f"each was left out as another person: {fix}")
            if refuse:
                raise NodeError(said + CHECK_OFF)
            if ctx is not None:
                ctx.warn(said)
            continue
        if ctx is not None:
            ctx.warn(f"view {n!r}: the person detected in {out} of its {found} frames is away "
                     "from where the other views put the actor through the rig (left out "
                     f"as another person); if one person was filmed, {fix}")


def warn_people(ctx: Any, people: dict[str, Any]) -> None:
    """One warning for every view-frame where another person was detected."""
    if not people["views"]:
        return
    said = []
    for n, what in people["views"].items():
        parts = [f"{len(fs)} found in a crop ({frame_ranges(fs, 3)})" if k == "found_in_crop"
                 else f"{len(fs)} left out ({frame_ranges(fs, 3)})"
                 for k, fs in what.items()]
        said.append(f"{n}: {', '.join(parts)}")
    a = people["actor"]
    how = (f"the person nearest ({a['point'][0]:g}, {a['point'][1]:g})" if "point" in a
           else "the person")
    ctx.warn(f"more than one person: the actor is {how} in view {a['view']!r} at frame "
             f"{a['frame']}; another person was detected at sync frames of " + "; ".join(said)
             + (" (no rig: checked over time only)" if people["method"].startswith("time")
                else "") + " (report.people)")


def _face_report(keys: dict[int, Any], links: dict[str, tuple[Any, Any]], dets: Detections,
                 rig: Any, params: dict) -> dict[str, Any]:
    """Give the link that ends at the ears the face's world heading in the keys two views
    see it in (keys changed in place); what was done, for the report."""
    ears = ["left_ear", "right_ear"]
    link = next((k for k, (_, b) in links.items() if b == ears), None)
    if not params["face_heading"] or rig is None or link is None:
        why = ("off" if not params["face_heading"] else "no rig linked" if rig is None
               else "no link ends at the ears")
        return {"link": link, "keys": 0, "why_none": why}
    from dataclasses import replace

    from .face_heading import face_headings, fill_gaps

    seen = face_headings(dets, rig, sorted(keys), float(params["min_confidence"]))
    got = fill_gaps(sorted(keys), seen)
    for f, h in got.items():
        keys[f] = replace(keys[f], heading={**keys[f].heading, link: h})
    return {"link": link, "keys": len(got), "seen": len(seen), "interpolated":
            len(got) - len(seen), "of": len(keys)}


def rename_hint(views: list[str], cameras: list[str]) -> str:
    """A `rename` to paste when the names plainly pair up (Pose2Sim's `int_cam01_img` for
    `cam01.mp4`; `camera_1` for `cam01`: by the name inside the other, else by number),
    else the format with an example. Never applied unasked: a wrong pair solves wrongly."""
    import re

    def number(name: str) -> int | None:
        found = re.findall(r"\d+", name)
        return int(found[-1]) if found else None

    for match in (lambda v, c: v.lower() in c.lower() or c.lower() in v.lower(),
                  lambda v, c: number(v) is not None and number(v) == number(c)):
        pairs = {v: [c for c in cameras if match(v, c)] for v in views}
        if all(len(h) == 1 for h in pairs.values()) and \
                len({h[0] for h in pairs.values()}) == len(views):
            return "e.g. " + json.dumps({h[0]: v for v, h in pairs.items()})
    return "{\"name in the calibration\": \"video stem\"}"


def footage_rates(sources: dict[str, Any]) -> dict[str, float]:
    """Each view's frame rate, where its footage carries one: a folder of pictures has
    none (its guessed 24 fps is warned by warn_views), so one view filmed as an image
    sequence beside 60 fps videos is no rate mismatch."""
    return {n: float(s.fps) for n, s in sources.items() if not getattr(s, "rate_guessed", False)}


def note_rates(ctx: Any, clock: ViewClock) -> None:
    """Views at different rates (a 60 and a 30 fps phone; 2 % allows 59.94 vs 60) are
    paired by time on the clock; said once, since a view slower than the clock holds each
    of its frames over several keys (its instants are not the others')."""
    if not clock.scale:
        return
    said = ", ".join(f"{n} {clock.rates[n]:g}" for n in clock.scale)
    slow = [n for n, s in clock.scale.items() if s < 1.0]
    ctx.warn(f"the videos run at different frame rates ({said} fps beside the clock's "
             f"{clock.fps:g}): views are paired by time, each clock frame taking a view's "
             "frame nearest its instant"
             + (f"; {', '.join(slow)} hold each frame over "
                f"{1 / min(clock.scale[n] for n in slow):.3g} clock frames, up to half a "
                "frame of theirs off the others' instants" if slow else "")
             + " (report.clock; offsets are in the clock's frames, `offsets` typed by hand "
             "in each view's own)")


def frame_ranges(frames: list[int], most: int = 6) -> str:
    """[3, 4, 5, 9] -> "3-5, 9" (the first `most` runs, then how many more)."""
    runs: list[list[int]] = []
    for f in sorted(frames):
        if runs and f == runs[-1][1] + 1:
            runs[-1][1] = f
        else:
            runs.append([f, f])
    text = ", ".join(f"{a}-{b}" if b > a else str(a) for a, b in runs[:most])
    return text + (f" and {len(runs) - most} more runs" if len(runs) > most else "")


UPRIGHT_DEG = 45.0  # beyond this from +Y a direction is not "up"


def _tilt_deg(v: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(v[1] / np.linalg.norm(v), -1.0, 1.0))))


def cameras_up(rig: Any) -> np.ndarray | None:
    """The mean of the cameras' image-up directions in the rig's world (unit), None when
    they do not agree on one (cameras looking straight down, or rolled every way)."""
    ups = np.array([-np.asarray(c.R, float)[1] for c in rig.cameras])  # image -y in world
    mean = ups.mean(axis=0)
    n = float(np.linalg.norm(mean))
    return mean / n if n > 0.5 else None


def check_actor_up(ctx: Any, dets: Detections, rig: Any) -> dict[str, Any] | None:
    """Where the actor's spine points in the rig's world; a warning when it is not up.
    A Y-up calibration read as Z-up (or the reverse) gives a figure lying on its back
    that still triangulates and solves cleanly: only its direction gives it away, and
    the cameras' own up: read with the wrong axis, they are turned too. An actor lying
    on the floor under upright cameras is a take, not a wrong axis: reported, not warned."""
    from .lr_swaps import actor_up

    up = actor_up(dets, rig)
    if up is None:
        return None
    tilt = _tilt_deg(up)
    cams = cameras_up(rig)
    cams_tilt = _tilt_deg(cams) if cams is not None else None
    upright_cameras = cams_tilt is not None and cams_tilt <= UPRIGHT_DEG
    if tilt > UPRIGHT_DEG and not upright_cameras:
        src = rig.imported.get("source", "the calibration") if rig.imported else "the rig"
        seen = (f"; the cameras' up is {cams_tilt:.0f} deg from it too" if cams_tilt
                is not None else "")
        ctx.warn(f"the actor's spine points along ({up[0]:.2f}, {up[1]:.2f}, {up[2]:.2f}) in "
                 f"the rig's world, {tilt:.0f} deg from +Y (up){seen}: {src} is probably "
                 "read with the wrong up axis; set the camera_rig's `up` (y or z) to the "
                 "file's up")
    return {"direction": np.round(up, 3).tolist(), "tilt_deg": round(tilt, 1),
            "cameras_tilt_deg": None if cams_tilt is None else round(cams_tilt, 1),
            "actor_lying": bool(tilt > UPRIGHT_DEG and upright_cameras)}


COVERED = 0.9  # of the wanted frames: a view filming fewer is said (a few at the ends are not)


def check_coverage(ctx: Any, params: dict, want: list[int], offsets: dict[str, int],
                    sizes: dict[str, int]) -> None:
    """No frame wanted, or a view whose offset puts every wanted frame outside its footage,
    is an error (else the view silently drops out of the solve); a view that films fewer
    than COVERED of them (started late, stopped early: a phone's clip half as long) is
    warned, the frames it misses solved from the others."""
    if not want:
        raise NodeError(f"no frame to detect: first {params['first']}, last {params['last']} "
                        f"and the footage's frames 0..{min(sizes.values()) - 1} leave none "
                        "(set first/last inside the shot)")
    for n, off in offsets.items():
        inside = sum(0 <= f + off < sizes[n] for f in want)
        where = (f"at offset {off} (its source frame for sync frame 0), view {n!r} films "
                 f"{inside} of the {len(want)} wanted sync frames {want[0]}..{want[-1]} (its "
                 f"footage has frames 0..{sizes[n] - 1})")
        if inside == 0:
            raise NodeError(f"{where}: check the offsets"
                            if params["sync"] == "manual" else where)
        if inside < COVERED * len(want):
            ctx.warn(f"{where}: the frames it misses are solved from the other views")


def params_source(params: dict, name: str, paths: dict[str, Path]) -> str:
    return str(paths[name])


def _spec_text(spec: Any) -> str:
    if isinstance(spec, dict):
        (kind, t), = spec.items()
        return f"{kind} {t:.3f}"
    return spec if isinstance(spec, str) else "mean(" + ", ".join(spec) + ")"


def _window(v: ViewDetections, n: int) -> ViewDetections:
    sel = v.frames < n
    return ViewDetections(v.name, v.source, v.size, v.fps, v.frames[sel], v.points[sel],
                          v.conf[sel])


DETECT_POSE = NodeType(
    name="rotoscope.detect_pose",
    category="rotoscope",
    doc="Detect the actor's 2-D pose in every view (MediaPipe BlazePose, optional extra "
        "'.[detect]'), cached per video frame on disk; sync the views from the keypoints' "
        "motion, resolve left/right swaps across views and over time, and suggest a "
        "stick-trace segment per link (provenance 'detected', per-endpoint confidence) "
        "without replacing traced segments. No person, low confidence and jumps are "
        "reported per frame.",
    inputs=(Input("skeleton", "skeleton", optional=True,
                  doc="links to suggest (default humanoid17)"),
            Input("rig", "camera_rig", optional=True,
                  doc="calibrated cameras named like the videos: swaps resolved across views"),
            Input("trace", "trace", optional=True,
                  doc="hand-traced keys: kept; suggestions fill what they lack")),
    outputs=(Output("trace", "trace", doc="Keyed[TraceKey] with the detected suggestions"),
             Output("detections", "detections", doc="landmarks per view and frame, synced"),
             Output("sync", "sync", doc="the offsets applied"),
             Output("report", "report", doc="per-frame problems, sync, swaps, cache")),
    params=(
        Param("videos", "path", "", widget="file",
              doc="the views' footage: a glob (videos/*.mp4), a folder of videos (and of "
                  "picture folders, one view each) or one file; each view is named by its "
                  "file stem (cam01.mp4 -> cam01)"),
        Param("frames", "choice", "stride", choices=("stride", "all", "keyframes"),
              doc="which sync frames get suggestions: every `stride`-th, all, or the "
                  "linked trace's keyframes"),
        Param("stride", "int", 5, min=1, max=1000, doc="frames between suggested keys"),
        Param("first", "int", 0, min=0, max=10_000_000, doc="first sync frame"),
        Param("last", "int", -1, min=-1, max=10_000_000, doc="last sync frame (-1 = end)"),
        Param("min_confidence", "float", 0.5, min=0.0, max=1.0,
              doc="endpoints less confident than this are not suggested (reported)"),
        Param("sync", "choice", "keypoints", choices=("keypoints", "manual", "none"),
              doc="keypoints: offsets from the detected motion; manual: `offsets`; none"),
        Param("offsets", "json", {}, doc="manual: {view: source frame of sync frame 0} "
                                          "(in the view's own frames, whatever its rate)"),
        Param("reference", "str", "", doc="the view whose frames are the sync clock "
                                          "(default: the first)"),
        Param("sync_frames", "int", 300, min=20, max=100_000,
              doc="keypoints: frames of each view detected densely for the sync"),
        Param("max_lag", "int", 60, min=1, max=10_000,
              doc="keypoints: largest offset the motion sync searches, frames (with a rig "
                  "the epipolar check then searches every lag the sync window allows)"),
        Param("subframe", "bool", False,
              doc="keypoints: sample each view at its sub-frame offset (landmarks "
                  "interpolated between its two nearest frames) instead of the nearest "
                  "frame; detects one neighbouring frame more per key. Off by default: on "
                  "the Pose2Sim demo it changes the leave-one-out error by < 0.05 px"),
        Param("sync_refine", "bool", True,
              doc="keypoints, with a rig: refine the motion sync to the offsets under which "
                  "the views' joints agree best with the epipolar geometry, and move a view "
                  "whose epipolar distance halves at a lag beyond that refinement's reach"),
        Param("check_views", "bool", True,
              doc="with a rig: before anything is solved, refuse footage whose views do "
                  "not look like the rig's cameras of their names, or not cropped as "
                  "camera_rig's image_fit says (their detected joints' epipolar distances; "
                  "the error names the fix). Off only when the names and crops are known "
                  "right and the check is misled (docs/detection.md)"),
        Param("swaps", "choice", "views_and_time", choices=("views_and_time", "time", "off"),
              doc="left/right swap resolution: across views (needs the rig) and time, "
                  "time only, or off"),
        Param("face_heading", "bool", False,
              doc="turn the link that ends at the ears (the neck: the head follows it) to "
                  "the face's heading from the triangulated ears, eyes, mouth and nose "
                  "(needs a rig and faces the detector sees clearly)"),
        Param("map", "json", {}, widget="multiline",
              doc="override the landmark map: {link: [joint end, tip end]}; an end is a "
                  "BlazePose landmark name, a list of them (mean), {\"torso\": t} or "
                  "{\"neck\": t}; null drops a link"),
        Param("person", "json", [],
              doc="which person is the actor when the footage shows more than one: [] the "
                  "one the reference view detects at the first frame, or [x, y] a pixel of "
                  "the reference view's first frame on the actor (the figure nearest it); "
                  "other people detected in any view are looked past (docs/detection.md)"),
        Param("cache_dir", "path", "", widget="file",
              doc="detection cache folder, under the output folder or the default one "
                  "unless run with --allow-outside (default $ROTOGRAPH_DETECTIONS, else "
                  "~/.cache/rotograph/detections)"),
    ),
    compute=_compute,
    fingerprint=_fingerprint,
)

PORT_TYPES = [("detections", None)]  # detections.Detections: landmarks per view and frame

NODE_TYPES = [DETECT_POSE]
