"""Accuracy of the solve methods under tracing noise (analytic and constrained solve).

Real mocap (both CMU walks, a keyframe every 12th frame, the path centred on the focal
point) is projected through the design's front/side cameras (50° FOV, 1280x720) at 4 m
and 6 m; every traced endpoint and root mark gets seeded Gaussian noise of 0, 1 or 3 px
per coordinate (free clicks: the two endpoints of a joint are off independently); the
twist links carry their true twist as the hand-entered value. Methods:
  analytic     triangulate each link, analytic swing + twist (rotoscope.solve)
  merged       joint-merged endpoints (joint_merge), then analytic
  constrained  whole-figure robust reprojection fit (constrained), from `merged`
  temporal     constrained + joint-acceleration pull (temporal), weight 1.0
Figures: mean / max link-direction error (deg) over links >= 10 cm and over all links,
MPJPE (mm, every traced link's joint and tip), root error (mm), keyframes per second.

    python bench/accuracy.py [--json] [--quick]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from mocap_walks import CLIPS, load  # noqa: E402
from pose_errors import link_errors  # noqa: E402

from nodes.anim.rig import ideal_trace_key, two_view_rig  # noqa: E402
from nodes.anim.trace import TraceKey  # noqa: E402
from nodes.rotoscope.analytic_solve import solve_keys  # noqa: E402
from nodes.rotoscope.constrained_fit import ConstrainedParams, constrained_solve  # noqa: E402
from nodes.rotoscope.joint_merge import merge_keys  # noqa: E402
from nodes.rotoscope.triangulate import triangulate_keys  # noqa: E402

METHODS = ("analytic", "merged", "constrained", "temporal")
TEMPORAL = 1.0


def noisy_keys(rig, sk, frames, roots, quats, sigma: float, seed: int) -> list[TraceKey]:
    rng = np.random.default_rng(seed)
    keys = []
    for f, r, q in zip(frames, roots, quats, strict=True):
        k = ideal_trace_key(rig, sk, int(f), r, q)
        segs = {v: {n: s + rng.normal(0, sigma, (2, 2)) for n, s in links.items()}
                for v, links in k.segments.items()}
        root = {v: p + rng.normal(0, sigma, 2) for v, p in k.root.items()}
        keys.append(TraceKey(frame=k.frame, segments=segs, twist=k.twist, root=root))
    return keys


def analytic(rig, sk, keys):
    return solve_keys(sk, triangulate_keys(rig, keys, sk.links))


def errors(sk, poses, roots, quats) -> dict[str, float]:
    got_r = np.array([p.root for p in poses])
    got_q = np.array([p.quats for p in poses])
    ang, mm = link_errors(sk, got_r, got_q, roots, quats)
    long = np.linalg.norm(sk.tip_offsets[sk.link_indices], axis=1) >= 0.10
    return {"long_mean_deg": float(ang[:, long].mean()), "long_max_deg": float(ang[:, long].max()),
            "all_mean_deg": float(ang.mean()), "all_max_deg": float(ang.max()),
            "mpjpe_mm": float(mm.mean()),
            "root_mm": float(1000 * np.linalg.norm(got_r - roots, axis=-1).mean())}


def timed(fn, repeats: int = 1):
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return out, best


def run_case(sk, frames, roots, quats, distance: float, sigma: float, seed: int,
             repeats: int = 1) -> dict[str, dict[str, float]]:
    rig = two_view_rig("perspective", distance=distance)
    keys = noisy_keys(rig, sk, frames, roots, quats, sigma, seed)
    K = len(keys)
    out = {}
    poses, t = timed(lambda: analytic(rig, sk, keys), repeats)
    out["analytic"] = errors(sk, poses, roots, quats) | {"keys_per_s": K / t}
    merged, t = timed(lambda: analytic(rig, sk, merge_keys(sk, keys)), repeats)
    out["merged"] = errors(sk, merged, roots, quats) | {"keys_per_s": K / t}
    res, t = timed(lambda: constrained_solve(sk, rig, keys, merged), repeats)
    out["constrained"] = errors(sk, res.poses, roots, quats) | {"keys_per_s": K / t}
    params = ConstrainedParams(temporal=TEMPORAL)
    res, t = timed(lambda: constrained_solve(sk, rig, keys, merged, params), repeats)
    out["temporal"] = errors(sk, res.poses, roots, quats) | {
        "keys_per_s": K / t, "moved_mm_max": float(res.moved_mm[:, 1].max())}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="last line: one JSON object")
    ap.add_argument("--quick", action="store_true", help="one clip, 4 m, 3 px only")
    args = ap.parse_args()
    clips = ["walk_05_01"] if args.quick else list(CLIPS)
    distances = [4.0] if args.quick else [4.0, 6.0]
    noises = [3.0] if args.quick else [0.0, 1.0, 3.0]
    results: dict[str, dict] = {}
    speed: dict[str, list[float]] = {m: [] for m in METHODS}
    for ci, name in enumerate(clips):
        sk, frames, roots, quats = load(name)
        for distance in distances:
            for ni, sigma in enumerate(noises):
                case = f"{name}/{distance:g}m/{sigma:g}px"
                r = run_case(sk, frames, roots, quats, distance, sigma, seed=100 * ci + ni,
                             repeats=3)
                results[case] = r
                for m in METHODS:
                    speed[m].append(r[m]["keys_per_s"])
                print(f"{case}  ({len(frames)} keyframes, {len(sk.links)} links)")
                for m in METHODS:
                    e = r[m]
                    print(f"  {m:12s} >=10cm {e['long_mean_deg']:6.2f}° mean "
                          f"{e['long_max_deg']:6.1f}° max | all {e['all_mean_deg']:6.2f}° mean "
                          f"{e['all_max_deg']:6.1f}° max"
                          f" | MPJPE {e['mpjpe_mm']:6.1f} mm | root {e['root_mm']:6.1f} mm"
                          f" | {e['keys_per_s']:8.0f} keys/s", flush=True)
    # big batch for the constrained speed figure (the clips are only 30-50 keys long)
    sk, frames, roots, quats = load("walk_05_01", step=1)
    rig = two_view_rig("perspective", distance=4.0)
    keys = noisy_keys(rig, sk, frames, roots, quats, 3.0, seed=7)
    merged = analytic(rig, sk, merge_keys(sk, keys))
    # best of 5: the machine is shared, the best run is the least disturbed one
    _, t = timed(lambda: constrained_solve(sk, rig, keys, merged), 5)
    batch_speed = len(keys) / t
    print(f"constrained, one batch of {len(keys)} keyframes (walk_05_01, every frame): "
          f"{batch_speed:.0f} keyframes/s")
    target = results.get("walk_05_01/4m/3px")
    figures = {"cases": results,
               "keys_per_s": {m: float(np.median(v)) for m, v in speed.items()},
               "constrained_batch_keys_per_s": batch_speed,
               "targets_3px_4m": {
                   name: {m: {k: results[f"{name}/4m/3px"][m][k]
                              for k in ("long_mean_deg", "all_mean_deg", "mpjpe_mm")}
                          for m in METHODS}
                   for name in clips if f"{name}/4m/3px" in results} if target else {}}
    if args.json:
        print(json.dumps(figures))


if __name__ == "__main__":
    main()
