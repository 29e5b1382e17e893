"""Benchmark: real footage end to end on the shipped Pose2Sim demo (graphs/data/real/).

    python bench/real.py [--json]

- detect_ms_per_frame: BlazePose on 30 decoded 1080x1920 frames of cam01 (model loaded
  beforehand; the load is reported as detect_load_s).
- template_s: `rotograph run graphs/real_capture.graph.json` from an empty detection cache
  (the detection runs for real), wall clock.
- leave-one-camera-out, per fold (one camera left out): the other three views' raw
  detections are synced from their keypoints, their left/right swaps resolved with their
  three cameras, the figure fitted to their triangulation, then solved (analytic start,
  constrained solve with temporal pull) — nothing of the left-out camera enters. The
  solved 12 limb joints (shoulders, elbows, wrists, hips, knees, ankles) are projected into
  the left-out camera (with its distortion) and compared with its own detections of them
  where their visibility is >= 0.5, per frame under the better of its two left/right
  labellings. To line the left-out camera's frames up with the solve (evaluation only), its
  offset comes from the same keypoint sync over all four views. `loo_px`: the four fold
  medians; `loo_mean_px` their mean. `loo_plain_px` / `loo_plain_mean_px`: the same with
  plain DLT triangulation of the same (synced, swap-resolved) detections of the 12 joints.
- `loo_subframe_px` / `loo_subframe_mean_px`: the same fitted + constrained solve with
  the in-solve views sampled at their sub-frame offsets (`keypoint_sync.subframe_views`).
- diagnostics (evaluation only; they use the left-out camera's detections and never feed a
  solve): `loo_offset_px`, per fold the median residual vector (solved - detected) in the
  left-out camera; `loo_after_offset_px`, the fold median once that one constant per
  camera is taken out (how much of the error is a per-camera constant, which nothing seen
  by the three solving cameras can predict); `in_sample_px`, each camera's median
  reprojection when all four views are triangulated together (DLT); `epipolar_px`, each
  pair's median epipolar distance at the synced lag, and `pair_lags` (their lags: a
  consistent sync would make lag(a,c) = lag(a,b) + lag(b,c)).
- `late_start`: cam02, then cam03, cut to start 30 frames later (a phone started half a
  second late, beyond MAX_LAG): the four views' worst sync error in frames against the
  uncut demo's offsets less the cut, and the leave-one-out medians (evaluation shifts from
  those true offsets), without (`_near`) and with (`_wide`) the epipolar search over every
  lag the clips allow (`keypoint_sync.wide_epipolar_offsets`, as detect_pose runs it).
- `mixed_rate`: cam04 re-encoded at 30 fps (ffmpeg `fps=30`) beside the three 60 fps
  views: the leave-one-out medians and mean with the views paired by time on
  detect_pose's clock (`_by_time`) and, for comparison, paired by frame number as before
  the clock (`_by_frame`), each with its own sync (`offsets_*`).
- from the template's own run (four views): `swaps_fixed`, `sync_offsets` (sub-frame,
  source frame of cam01's frame 0), `bone_spread_pct` (median over links of the robust
  spread of each link's triangulated length over the clip, before the fit) and
  `fitted_lengths_m`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from nodegraph import Graph  # noqa: E402
from nodegraph.document import graph_from_document  # noqa: E402
from nodes.anim.motion import forward_kinematics  # noqa: E402
from nodes.anim.rig import fit_rig  # noqa: E402
from nodes.anim.skeleton import humanoid17  # noqa: E402
from nodes.rotoscope.constrained_fit import ConstrainedParams, constrained_solve  # noqa: E402
from nodes.rotoscope.detections import LIMB_INDEX, Detections, suggest_keys  # noqa: E402
from nodes.rotoscope.fit_figure import fit_lengths, scaled_skeleton  # noqa: E402
from nodes.rotoscope.keypoint_sync import (  # noqa: E402
    epipolar_offsets,
    keypoint_offsets,
    subframe_views,
    wide_epipolar_offsets,
)
from nodes.rotoscope.landmark_map import link_map  # noqa: E402
from nodes.rotoscope.lr_swaps import resolve_swaps  # noqa: E402
from nodes.rotoscope.pose_detector import INDEX, MIRROR, load_detector  # noqa: E402
from nodes.rotoscope.rig_import import read_rig  # noqa: E402
from nodes.rotoscope.solve import solve_keys  # noqa: E402
from nodes.rotoscope.triangulate import triangulate_keys, triangulate_points  # noqa: E402
from nodes.rotoscope.video_source import open_source  # noqa: E402

DATA = ROOT / "graphs" / "data" / "real"
TEMPLATE = ROOT / "graphs" / "real_capture.graph.json"
MIN_VIS = 0.5
MAX_LAG = 15
SOLVE = ConstrainedParams(loss="huber", loss_px=10.0, iterations=5, temporal=1.0)


def detect_speed() -> tuple[float, float]:
    src = open_source(str(DATA / "cam01.mp4"))
    frames = [src.frame(i).copy() for i in range(30)]
    t = time.perf_counter()
    det = load_detector()
    load = time.perf_counter() - t
    det(frames[0])  # first call initialises the graph
    t = time.perf_counter()
    for img in frames:
        det(img)
    return 1000.0 * (time.perf_counter() - t) / len(frames), load


def run_template(cache: Path, out: Path) -> float:
    t = time.perf_counter()
    # the bench's own empty cache, outside --out: allowed explicitly (ctx.write_folder)
    subprocess.run([sys.executable, "-m", "nodegraph.cli", "run", str(TEMPLATE), "--out",
                    str(out), "--quiet", "--allow-outside", "--set",
                    f"detect.cache_dir={cache}"], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


def template_reports(cache: Path, out: Path) -> dict:
    g = Graph.load(TEMPLATE)
    g.out_dir, g.allow_outside = out, True  # the bench's own cache folder
    g.set_param("detect", "cache_dir", str(cache))
    g.evaluate("detect.report", "fit.report")
    det, fit = g.outputs("detect")["report"], g.outputs("fit")["report"]
    return {"swaps_fixed": det["swaps"]["swaps_fixed"],
            "sync_offsets": det["sync"].get("offsets_subframe", det["sync"]["offsets"]),
            "bone_spread_pct": fit["bone_spread_pct"], "fitted_lengths_m": fit["fitted_m"],
            "fitted_widths_m": fit["widths_m"], "spread_pct": fit["spread_pct"]}


def raw_detections(cache: Path) -> Detections:
    """Every frame of the four views, unsynced and unswapped (served by the cache)."""
    doc = {"format": "rotograph.graph", "version": 1, "links": [], "nodes": {"d": {
        "type": "rotoscope.detect_pose", "params": {
            "videos": str(DATA / "cam*.mp4"), "frames": "all", "sync": "none", "swaps": "off",
            "cache_dir": str(cache)}}}}
    g = graph_from_document(doc, ROOT)
    g.allow_outside = True  # the bench's own cache folder
    g.evaluate("d.report")
    return g.outputs("d")["detections"]


def _joint_of_landmark(sk) -> dict[int, int]:
    """BlazePose limb landmark -> skeleton joint (the links' joint ends)."""
    links, _ = link_map(sk)
    out = {}
    for link, (a, _b) in links.items():
        if isinstance(a, str):
            out[INDEX[a]] = sk.index(link)
    return out


def _residuals(pred: np.ndarray, pts: np.ndarray, conf: np.ndarray) -> np.ndarray:
    """(n, 2) residual vectors (solved - detected) of the visible limb joints, under the
    better of the two left/right labellings (that labelling's own visible joints)."""
    fin = np.isfinite(pred).all(axis=1)
    ok = (conf[LIMB_INDEX] >= MIN_VIS) & fin
    okm = (conf[MIRROR[LIMB_INDEX]] >= MIN_VIS) & fin
    d_same = pred - pts[LIMB_INDEX]
    d_mir = pred - pts[MIRROR[LIMB_INDEX]]
    if okm.any() and (not ok.any() or np.mean(np.linalg.norm(d_mir[okm], axis=1))
                      < np.mean(np.linalg.norm(d_same[ok], axis=1))):
        return d_mir[okm]
    return d_same[ok]


def synced(dets: Detections, rig, reference: str, wide: bool = True) -> dict[str, float]:
    """detect_pose's keypoint sync: motion, epipolar refinement, and (`wide`) the epipolar
    search over every lag the clips allow, refined again if it moved a view."""
    off, _ = keypoint_offsets(dets, reference, MAX_LAG)
    off, _ = epipolar_offsets(dets, rig, off, reference)
    if wide:
        far, rep = wide_epipolar_offsets(dets, rig, off, reference)
        if rep["moved"]:
            off, _ = epipolar_offsets(dets, rig, far, reference)
    return off


def _in_solve(raw: Detections, rig, views: list[str], subframe: bool, wide: bool = True
              ) -> tuple[Detections, dict, dict]:
    """The solving views' detections: synced from their own keypoints (motion, then
    epipolar refinement with their cameras), their swaps resolved with their cameras,
    optionally sampled at the sub-frame offsets. Nothing of any other view enters."""
    sub = raw.subset(views)
    rig_n = dataclasses.replace(rig, cameras=tuple(rig.camera(n) for n in views))
    off = synced(sub, rig_n, views[0], wide)
    offsets = {n: int(round(o)) for n, o in off.items()}
    dets, swaps = resolve_swaps(Detections(sub.views, offsets), rig_n)
    if subframe:
        dets, _ = subframe_views(dets, off)
    return dets, swaps, {"rig": rig_n, "offsets": offsets, "subframe": off}


def limb_pixels(dets: Detections, views: list[str], frames: list[int]
                ) -> tuple[np.ndarray, np.ndarray]:
    """(V, F, 12, 2) pixels of the 12 limb joints per view and sync frame, and (V, F, 12)
    whether each is seen (visibility >= MIN_VIS); NaN / False where a view has none."""
    px = np.full((len(views), len(frames), 12, 2), np.nan)
    seen = np.zeros((len(views), len(frames), 12), bool)
    for vi, v in enumerate(views):
        for k, f in enumerate(frames):
            got = dets.at(v, f)
            if got is not None:
                px[vi, k], seen[vi, k] = got[0][LIMB_INDEX], got[1][LIMB_INDEX] >= MIN_VIS
    return px, seen


def fold(raw: Detections, rig, left: str, full_offsets: dict[str, float],
         subframe: bool = False, wide: bool = True) -> dict:
    views = [n for n in raw.names if n != left]
    dets, swaps, info = _in_solve(raw, rig, views, subframe, wide)
    rig3, offsets = info["rig"], info["offsets"]
    frames = [f for f in dets.sync_frames()  # trace frames are >= 0 (the reference's clock)
              if f >= 0 and sum(dets.at(v, f) is not None for v in views) >= 2]
    # plain DLT of the 12 limb joints
    px, seen = limb_pixels(dets, views, frames)
    P, _, _, ok = triangulate_points(rig3, px.reshape(len(views), -1, 2),
                                     seen.reshape(len(views), -1))
    plain = np.where(ok[:, None], P, np.nan).reshape(len(frames), 12, 3)
    # the figure: detections -> trace -> triangulate -> fit -> analytic + constrained
    sk = humanoid17()
    links, _ = link_map(sk)
    keys, _ = suggest_keys(dets, links, frames, MIN_VIS)
    klist = [keys[f] for f in sorted(keys)]
    segs = triangulate_keys(rig3, klist, sk.links)
    lengths, widths, fit = fit_lengths(sk, segs)
    skf = scaled_skeleton(sk, lengths, widths)
    init = solve_keys(skf, segs, aim="tip")
    res = constrained_solve(skf, rig3, klist, init, SOLVE)
    J = forward_kinematics(skf, np.array([p.root for p in res.poses]),
                           np.array([p.quats for p in res.poses]))
    jmap = _joint_of_landmark(skf)
    solved = {p.frame: J[k][[jmap[i] for i in LIMB_INDEX]] for k, p in enumerate(res.poses)}
    # evaluation in the left-out camera
    cam = rig.camera(left)
    shift = int(round(full_offsets[left] - full_offsets[views[0]]))
    eval_dets = Detections({left: raw.views[left]}, {left: shift})
    r_plain, r_fit = [], []
    for k, f in enumerate(frames):
        got = eval_dets.at(left, f)
        if got is None:
            continue
        r_plain.append(_residuals(cam.project(plain[k]), *got))
        if f in solved:
            r_fit.append(_residuals(cam.project(solved[f]), *got))
    rp, rf = np.concatenate(r_plain), np.concatenate(r_fit)
    e_plain, e_fit = np.linalg.norm(rp, axis=1), np.linalg.norm(rf, axis=1)
    const = np.median(rf, axis=0)
    return {"left_out": left, "offsets": offsets, "eval_shift": shift,
            "swaps_fixed": swaps["swaps_fixed"], "frames": len(frames),
            "plain_px": float(np.median(e_plain)), "fit_px": float(np.median(e_fit)),
            "offset_px": [round(float(c), 1) for c in const],
            "after_offset_px": float(np.median(np.linalg.norm(rf - const, axis=1))),
            "points": [len(e_plain), len(e_fit)], "bone_spread_pct": fit["bone_spread_pct"],
            "rms_px_fit": float(np.mean(res.rms_px))}


def late_start(raw: Detections, rig, full: dict[str, float], view: str, frames: int
               ) -> dict:
    """`view` cut to start `frames` later (a phone started late): the four views' sync
    error against the uncut demo's offsets less the cut, and the leave-one-out medians with
    the views' evaluation shifts taken from those true offsets, without and with the wide
    epipolar search."""
    v = raw.views[view]
    keep = v.frames >= frames
    cut = Detections({**raw.views, view: dataclasses.replace(
        v, frames=v.frames[keep] - frames, points=v.points[keep], conf=v.conf[keep],
        swapped=None if v.swapped is None else v.swapped[keep])})
    truth = {n: o - (frames if n == view else 0) for n, o in full.items()}
    out: dict = {"view": view, "late_frames": frames}
    for wide in (False, True):
        off = synced(cut, rig, cut.names[0], wide)
        key = "wide" if wide else "near"
        out[f"sync_error_frames_{key}"] = round(max(
            abs(off[n] - off[cut.names[0]] - (truth[n] - truth[cut.names[0]])) for n in off), 2)
        loo = [fold(cut, rig, left, truth, wide=wide)["fit_px"] for left in cut.names]
        out[f"loo_px_{key}"] = [round(x, 2) for x in loo]
        out[f"loo_mean_px_{key}"] = round(float(np.mean(loo)), 2)
    return out


def detections_of(folder: Path, cache: Path) -> Detections:
    """Every frame of the videos in `folder`, unsynced and unswapped, on detect_pose's
    clock (a view at another frame rate read at the reference's instants)."""
    doc = {"format": "rotograph.graph", "version": 1, "links": [], "nodes": {"d": {
        "type": "rotoscope.detect_pose", "params": {
            "videos": str(folder / "cam*.mp4"), "frames": "all", "sync": "none",
            "swaps": "off", "cache_dir": str(cache)}}}}
    g = graph_from_document(doc, ROOT)
    g.allow_outside = True  # the bench's own cache folder
    g.evaluate("d.report")
    return g.outputs("d")["detections"]


def mixed_rate(cache: Path, tmp: Path, rig, view: str = "cam04", fps: int = 30) -> dict:
    """`view` re-encoded at `fps` (ffmpeg's fps filter, as a user converts a phone's
    clip) beside the other views at 60: leave-one-out as the folds above, the views paired
    by time on detect_pose's clock (`loo_px_by_time`), and, for comparison, the same
    detections paired frame by frame as before the clock (`loo_px_by_frame`: the view's
    own frame numbers taken as the others'). Each arm's own sync lines the left-out camera
    up for its evaluation."""
    import shutil

    if shutil.which("ffmpeg") is None:
        return {"skipped": "no ffmpeg"}
    both, alone = tmp / "mixed", tmp / "mixed_alone"
    both.mkdir()
    alone.mkdir()
    for src in sorted(DATA.glob("cam*.mp4")):
        if src.stem != view:
            (both / src.name).symlink_to(src)
    subprocess.run(["ffmpeg", "-y", "-loglevel", "error", "-i", str(DATA / f"{view}.mp4"),
                    "-vf", f"fps={fps}", "-c:v", "libx264", "-pix_fmt", "yuv420p",
                    str(both / f"{view}.mp4")], check=True)
    (alone / f"{view}.mp4").symlink_to(both / f"{view}.mp4")
    by_time = detections_of(both, cache)
    own = detections_of(alone, cache).views[view]  # its own frames (its own clock)
    by_frame = Detections({**by_time.views, view: own})
    out: dict = {"view": view, "fps": fps}
    for key, raw in (("by_time", by_time), ("by_frame", by_frame)):
        full = synced(raw, rig, raw.names[0])
        loo = [fold(raw, rig, left, full)["fit_px"] for left in raw.names]
        out[f"loo_px_{key}"] = [round(x, 2) for x in loo]
        out[f"loo_mean_px_{key}"] = round(float(np.mean(loo)), 2)
        out[f"offsets_{key}"] = {n: round(o, 2) for n, o in full.items()}
    return out


def in_sample(raw: Detections, rig, offsets: dict[str, float]) -> dict[str, float]:
    """Each camera's median reprojection of the four views triangulated together."""
    names = raw.names
    dets, _ = resolve_swaps(Detections(raw.views, {n: int(round(o)) for n, o in
                                                   offsets.items()}), rig)
    frames = [f for f in dets.sync_frames() if f >= 0]
    px, seen = limb_pixels(dets, names, frames)
    P, _, _, ok = triangulate_points(rig, px.reshape(len(names), -1, 2),
                                     seen.reshape(len(names), -1))
    out = {}
    for vi, v in enumerate(names):
        pr = rig.camera(v).project(P).reshape(len(frames), 12, 2)
        use = seen[vi] & ok.reshape(len(frames), 12)
        out[v] = round(float(np.median(np.linalg.norm(pr[use] - px[vi][use], axis=1))), 2)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="last line: one JSON object")
    ap.add_argument("--cache", default="", help="reuse this detection cache (template_s is "
                                                "then not a cold run)")
    args = ap.parse_args()
    ms, load = detect_speed()
    print(f"detect: {ms:.1f} ms/frame at 1080x1920 (model load {load:.2f} s)")
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(args.cache) if args.cache else Path(tmp) / "cache"
        out = Path(tmp) / "out"
        t_tpl = run_template(cache, out)
        print(f"template: {t_tpl:.1f} s " + ("with the given detection cache" if args.cache
                                         else "from an empty detection cache"))
        tpl = template_reports(cache, out)
        raw = raw_detections(cache)
        rig = read_rig(DATA / "Calib.qca.txt")
        rig, _ = fit_rig(rig, {n: v.size for n, v in raw.views.items()})
        mixed = mixed_rate(cache, Path(tmp), rig)
    full, _ = keypoint_offsets(raw, raw.names[0], MAX_LAG)
    full, epi = epipolar_offsets(raw, rig, full, raw.names[0])
    assert synced(raw, rig, raw.names[0]) == full  # the wide search moves nothing here
    folds, sub_folds = [], []
    for left in raw.names:
        r = fold(raw, rig, left, full)
        folds.append(r)
        print(f"leave out {left}: plain {r['plain_px']:.1f} px, fitted+constrained "
              f"{r['fit_px']:.1f} px (offsets {r['offsets']}, eval shift {r['eval_shift']}, "
              f"swaps fixed {r['swaps_fixed']}, {r['points'][1]} joint-frames); median "
              f"residual {r['offset_px']} px, {r['after_offset_px']:.1f} px without it")
        sub_folds.append(fold(raw, rig, left, full, subframe=True))
    loo = [round(r["fit_px"], 2) for r in folds]
    plain = [round(r["plain_px"], 2) for r in folds]
    loo_sub = [round(r["fit_px"], 2) for r in sub_folds]
    inside = in_sample(raw, rig, full)
    late = [late_start(raw, rig, full, view, 30) for view in ("cam02", "cam03")]
    for r in late:
        print(f"{r['view']} started {r['late_frames']} frames late: sync error "
              f"{r['sync_error_frames_near']} -> {r['sync_error_frames_wide']} frames, "
              f"leave-one-out {r['loo_mean_px_near']} -> {r['loo_mean_px_wide']} px "
              "(without -> with the wide epipolar search)")
    result = {
        "detect_ms_per_frame": round(ms, 1), "detect_load_s": round(load, 2),
        "template_s": round(t_tpl, 1),
        "loo_px": loo, "loo_mean_px": round(float(np.mean(loo)), 2),
        "loo_plain_px": plain, "loo_plain_mean_px": round(float(np.mean(plain)), 2),
        "loo_subframe_px": loo_sub, "loo_subframe_mean_px": round(float(np.mean(loo_sub)), 2),
        "loo_offset_px": [r["offset_px"] for r in folds],
        "loo_after_offset_px": [round(r["after_offset_px"], 2) for r in folds],
        "in_sample_px": inside, "late_start": late, "mixed_rate": mixed,
        "epipolar_px": {k: v["epipolar_px"] for k, v in epi["pairs"].items()},
        "pair_lags": {k: v["lag"] for k, v in epi["pairs"].items()},
        "bone_spread_pct": tpl["bone_spread_pct"], "fitted_lengths_m": tpl["fitted_lengths_m"],
        "fitted_widths_m": tpl["fitted_widths_m"], "swaps_fixed": tpl["swaps_fixed"],
        "sync_offsets": tpl["sync_offsets"],
        "folds": [{k: r[k] for k in ("left_out", "offsets", "eval_shift", "swaps_fixed",
                                     "bone_spread_pct")} for r in folds],
    }
    if "skipped" not in mixed:
        print(f"{mixed['view']} at {mixed['fps']} fps beside 60: leave-one-out "
              f"{mixed['loo_mean_px_by_time']} px paired by time, "
              f"{mixed['loo_mean_px_by_frame']} px paired by frame number")
    print(f"in-sample (all four views): {inside}; sub-frame solve {result['loo_subframe_mean_px']}"
          f" px; epipolar px per pair {result['epipolar_px']}; pair lags {result['pair_lags']}")
    gain = 100.0 * (1 - result["loo_mean_px"] / result["loo_plain_mean_px"])
    print(f"leave-one-out mean {result['loo_mean_px']} px against plain "
          f"{result['loo_plain_mean_px']} px ({gain:.0f}% lower; target 25%)")
    print(f"bones: spread {tpl['bone_spread_pct']}% (median over links), fitted "
          f"{tpl['fitted_lengths_m']}")
    print(f"swaps fixed {tpl['swaps_fixed']}, sync offsets {tpl['sync_offsets']}")
    if args.json:
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
