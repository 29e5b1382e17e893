"""Benchmark: analytic solve speed, accuracy on the CMU walks, least-squares baseline.

    python bench/solve.py [--json] [--step N] [--baseline-keys N]

- keyframes_per_s: `solve_keys` on 5,000 keyframes of the 17-link figure (one batch, one
  core; from triangulated segments to Pose objects). Also triangulate + solve.
- accuracy: both CMU walks (../shared/data/mocap), poses projected through two perspective
  cameras (front/side, 4 m from a focal point at the middle of the walk, 0.9 m up, 50° FOV,
  1280x720), Gaussian noise of 0 / 1 / 3 px per coordinate on every traced endpoint and
  root mark; twist links get their true twist (the animator's hand entry), other links the
  default. Per triangulation method and solve aim ("segment": the thesis's, each link onto
  its own traced segment; "tip": from the solved joint to the traced tip): mean and max
  link-direction error (degrees) and MPJPE (mm) over the joints and tips of the traced
  links (orthogonal: root placed by the per-keyframe bounding-volume scale). Keyframes:
  every --step-th frame whose root is within 1.2 m (horizontally) of the focal point.
- baseline: the same keyframes (a subset) fitted by `scipy.optimize.least_squares` over
  the root and every solvable joint's three Euler angles, residuals = reprojection of all
  traced endpoints in both views, warm-started from the previous keyframe's fit; 1 px
  noise, compared with our perspective triangulate + solve (aim "tip") on the same traces.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))  # shared helpers of the tests and benchmarks

from pose_errors import link_errors  # noqa: E402

from nodes.anim.bvh import read_bvh  # noqa: E402
from nodes.anim.motion import euler_to_quats, forward_kinematics  # noqa: E402
from nodes.anim.rig import CameraRig, ideal_trace_key, two_view_rig  # noqa: E402
from nodes.anim.skeleton import humanoid17  # noqa: E402
from nodes.anim.trace import TraceKey  # noqa: E402
from nodes.rotoscope.analytic_solve import FIXED, plan_for, solve_keys  # noqa: E402
from nodes.rotoscope.bounding_volume_scale import place_root  # noqa: E402
from nodes.rotoscope.skeleton import traceable_mapping  # noqa: E402
from nodes.rotoscope.triangulate import triangulate_keys  # noqa: E402

MOCAP = ROOT.parent / "shared" / "data" / "mocap"
CLIPS = {"walk_05_01": 0.056444, "walk_02_01": 0.01}
NOISES = (0.0, 1.0, 3.0)
METHODS = ("orthogonal", "perspective", "calibrated")
# pixel (orthogonal) data has no metric joint positions to aim from: segment only
AIMS = {"orthogonal": ("segment",), "perspective": ("segment", "tip"),
        "calibrated": ("segment", "tip")}


def load(name: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sk, clip = read_bvh(MOCAP / f"{name}.bvh", scale=CLIPS[name])
    sk, clip, _ = traceable_mapping(sk, clip)
    return sk, clip


def noisy(key: TraceKey, sigma: float, rng: np.random.Generator) -> TraceKey:
    if sigma == 0:
        return key
    segs = {v: {n: s + rng.normal(0, sigma, s.shape) for n, s in d.items()}
            for v, d in key.segments.items()}
    root = {v: r + rng.normal(0, sigma, 2) for v, r in key.root.items()}
    return TraceKey(frame=key.frame, segments=segs, twist=key.twist, root=root)


def rig_for(method: str, persp: CameraRig) -> CameraRig:
    if method == "calibrated":
        return CameraRig("calibrated", persp.cameras, persp.focal_point)
    return CameraRig(method, persp.cameras, persp.focal_point)


def solve_traces(sk, rig: CameraRig, keys: list[TraceKey], aim: str = "segment"):
    segs = triangulate_keys(rig, keys, sk.links)
    poses = solve_keys(sk, segs, aim=aim)
    if rig.method == "orthogonal":
        poses = [place_root(p, s)[0] for p, s in zip(poses, segs, strict=True)]
    return np.array([p.root for p in poses]), np.array([p.quats for p in poses])


def solve_constrained(sk, rig: CameraRig, keys: list[TraceKey]):
    """rotoscope.constrained_solve after rotoscope.solve: the skeleton-aware fit
    of the traced pixels (the same objective the least-squares baseline minimises)."""
    from nodes.rotoscope.constrained_fit import ConstrainedParams, constrained_solve

    init = solve_keys(sk, triangulate_keys(rig, keys, sk.links), aim="tip")
    poses = constrained_solve(sk, rig, keys, init, ConstrainedParams()).poses
    return np.array([p.root for p in poses]), np.array([p.quats for p in poses])


def accuracy(step: int, seed: int) -> tuple[dict, dict]:
    out: dict = {}
    inputs: dict = {}
    rng = np.random.default_rng(seed)
    for name in CLIPS:
        sk, clip = load(name)
        mid = clip.root[:, [0, 2]].mean(axis=0)
        fp = (float(mid[0]), 0.9, float(mid[1]))
        near = np.linalg.norm(clip.root[:, [0, 2]] - mid, axis=1) < 1.2
        frames = [f for f in range(0, clip.n_frames, step) if near[f]]
        persp = two_view_rig("perspective", 4.0, 50.0, (1280, 720), fp)
        roots, quats = clip.root[frames], clip.quats[frames]
        clean = [ideal_trace_key(persp, sk, f, clip.root[f], clip.quats[f])
                 for f in frames]
        out[name] = {"keyframes": len(frames)}
        for sigma in NOISES:
            keys = [noisy(k, sigma, rng) for k in clean]
            if sigma == 1.0:
                inputs[name] = (sk, persp, keys, roots, quats)
            for method in METHODS:
                for aim in AIMS[method]:
                    r, q = solve_traces(sk, rig_for(method, persp), keys, aim)
                    ang, mm = link_errors(sk, r, q, roots, quats)
                    out[name].setdefault(method, {}).setdefault(aim, {})[f"{sigma:g}px"] = {
                        "dir_mean_deg": float(ang.mean()), "dir_max_deg": float(ang.max()),
                        "mpjpe_mm": float(mm.mean())}
    return out, inputs


def keyframes_per_s(n: int = 5000, repeats: int = 3) -> dict:
    sk = humanoid17()
    rng = np.random.default_rng(1)
    quats = Rotation.from_euler("ZXY", rng.uniform(-60, 60, (n * 17, 3)), degrees=True) \
        .as_quat().reshape(n, 17, 4)
    roots = np.column_stack([rng.uniform(-0.5, 0.5, n), np.full(n, 0.95),
                             rng.uniform(-0.5, 0.5, n)])
    rig = two_view_rig("perspective", focal_point=(0.0, 0.9, 0.0))
    keys = [ideal_trace_key(rig, sk, k, roots[k], quats[k]) for k in range(n)]
    best_solve, best_both = np.inf, np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        segs = triangulate_keys(rig, keys, sk.links)
        t1 = time.perf_counter()
        solve_keys(sk, segs)
        t2 = time.perf_counter()
        best_solve, best_both = min(best_solve, t2 - t1), min(best_both, t2 - t0)
    return {"keyframes_per_s": n / best_solve, "triangulate_and_solve_keyframes_per_s":
            n / best_both, "n": n}


def _least_squares_fit(sk, rig: CameraRig, keys: list[TraceKey]) -> tuple[np.ndarray, np.ndarray]:
    from scipy.optimize import least_squares

    moving = [i for i, jp in enumerate(plan_for(sk).joints) if jp.kind != FIXED]
    li = list(sk.link_indices)
    J = len(sk)
    x = np.concatenate([sk.rest_positions[0], np.zeros(3 * len(moving))])
    roots, quats = [], []

    def pose(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ch = np.zeros((1, J, 3))
        ch[0, moving] = np.rad2deg(x[3:].reshape(-1, 3))
        return x[:3], euler_to_quats(sk, ch)

    for key in keys:
        obs = [(cam, np.array([key.segments[cam.name][n] for n in sk.links]))
               for cam in rig.cameras]

        def residual(x: np.ndarray, obs=obs) -> np.ndarray:
            r, q = pose(x)
            j, t = forward_kinematics(sk, r, q, with_tips=True)
            ends = np.stack([j[0, li], t[0, li]], axis=1)
            return np.concatenate([(cam.project(ends) - px).ravel() for cam, px in obs])

        x = least_squares(residual, x, method="trf").x
        r, q = pose(x)
        roots.append(r)
        quats.append(q[0])
    return np.array(roots), np.array(quats)


def baseline(inputs: dict, n_keys: int) -> dict:
    out: dict = {}
    t_ls = t_ours = t_con = 0.0
    count = 0
    errs: dict[str, list] = {f"{t}_{m}": [] for t in ("ours", "ls", "ours_constrained")
                             for m in ("dir", "mm")}
    for sk, persp, keys, roots, quats in inputs.values():
        idx = np.linspace(0, len(keys) - 1, min(n_keys, len(keys))).astype(int)
        sub = [keys[i] for i in idx]
        t0 = time.perf_counter()
        r_ls, q_ls = _least_squares_fit(sk, persp, sub)
        t1 = time.perf_counter()
        r_us, q_us = solve_traces(sk, rig_for("perspective", persp), sub, "tip")
        t2 = time.perf_counter()
        r_c, q_c = solve_constrained(sk, rig_for("perspective", persp), sub)
        t3 = time.perf_counter()
        t_ls += t1 - t0
        t_ours += t2 - t1
        t_con += t3 - t2
        count += len(sub)
        for tag, (r, q) in (("ls", (r_ls, q_ls)), ("ours", (r_us, q_us)),
                            ("ours_constrained", (r_c, q_c))):
            ang, mm = link_errors(sk, r, q, roots[idx], quats[idx])
            errs[f"{tag}_dir"].append(ang.ravel())
            errs[f"{tag}_mm"].append(mm.ravel())
    for k, v in errs.items():
        out[f"{k}_mean"] = float(np.concatenate(v).mean())
    out.update(keyframes=count, least_squares_keyframes_per_s=count / t_ls,
               ours_keyframes_per_s=count / t_ours, speedup=t_ls / t_ours, noise_px=1.0,
               ours_constrained_keyframes_per_s=count / t_con,
               speedup_constrained=t_ls / t_con)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="last line: one JSON object")
    ap.add_argument("--step", type=int, default=4, help="use every N-th mocap frame")
    ap.add_argument("--baseline-keys", type=int, default=8, help="keyframes per clip")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    speed = keyframes_per_s()
    print(f"solve: {speed['keyframes_per_s']:,.0f} keyframes/s (17 links, batch of "
          f"{speed['n']}); triangulate + solve: "
          f"{speed['triangulate_and_solve_keyframes_per_s']:,.0f} keyframes/s")
    acc, inputs = accuracy(args.step, args.seed)
    for name, res in acc.items():
        print(f"{name}: {res['keyframes']} keyframes")
        for method in METHODS:
            for aim, per_noise in res[method].items():
                for noise, r in per_noise.items():
                    print(f"  {method:11s} aim={aim:7s} {noise:>4s}: direction mean "
                          f"{r['dir_mean_deg']:6.3f} deg, max {r['dir_max_deg']:7.3f} deg, "
                          f"MPJPE {r['mpjpe_mm']:7.2f} mm")
    base = baseline(inputs, args.baseline_keys)
    print(f"baseline least_squares ({base['keyframes']} keyframes, 1 px): "
          f"{base['least_squares_keyframes_per_s']:.1f} keyframes/s, direction "
          f"{base['ls_dir_mean']:.3f} deg, MPJPE {base['ls_mm_mean']:.2f} mm")
    print(f"ours (perspective triangulate + solve aim=tip, same keyframes): "
          f"{base['ours_keyframes_per_s']:,.0f} keyframes/s, direction "
          f"{base['ours_dir_mean']:.3f} deg, MPJPE {base['ours_mm_mean']:.2f} mm; "
          f"speed-up {base['speedup']:,.0f}x")
    print(f"ours, analytic + constrained solve (same keyframes): "
          f"{base['ours_constrained_keyframes_per_s']:,.0f} keyframes/s, direction "
          f"{base['ours_constrained_dir_mean']:.3f} deg, MPJPE "
          f"{base['ours_constrained_mm_mean']:.2f} mm; "
          f"speed-up {base['speedup_constrained']:,.0f}x")
    if args.json:
        print(json.dumps({"keyframes_per_s": speed["keyframes_per_s"],
                          "triangulate_and_solve_keyframes_per_s":
                              speed["triangulate_and_solve_keyframes_per_s"],
                          "accuracy": acc, "baseline": base, "speedup": base["speedup"]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
