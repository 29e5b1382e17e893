"""Benchmark: bringing your own rig (importing skeletons, plan and solve at scale, footfalls).

Figures (with --json the last line is one JSON object with these names):
- import_10k_s: read a flat 10,000-joint BVH (one root, 9,999 children with end sites)
  and map it to traceable links (rotoscope.skeleton's work)
- plan_10k_s: the solver's plan for it (once per skeleton)
- solve_10k_per_key_s: analytic solve (aim "tip") of noiseless traces, per keyframe, in
  a batch of 4 keyframes
- deep_10k_read_s: read a 10,000-deep single chain (no recursion limit)
- deep_10k_ok: it read, with every joint
- footfalls_found / footfalls_expected (and per walk): heel strikes found by
  `nodes.anim.contacts` within 10 frames of those read by hand (tests/test_footfalls.py)
- floor_max_penetration_mm: deepest point below the floor over every frame of every
  shipped template's BVH (joints and link tips) and glTF (skinned mesh), after a run
- floor_per_template_mm: the same per template
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from skeleton_files import chain_bvh  # noqa: E402

from nodes.anim.bvh import parse_bvh, read_bvh  # noqa: E402
from nodes.anim.motion import forward_kinematics  # noqa: E402
from nodes.rotoscope.analytic_solve import plan_for, solve_keys  # noqa: E402
from nodes.rotoscope.skeleton import traceable_mapping  # noqa: E402

TEMPLATES = {"walk_cycle": "walk_cycle", "two_view_capture": "two_view",
             "martial_arts": "martial_arts"}


def flat_bvh(n: int, seed: int = 0) -> str:
    rng = np.random.default_rng(seed)
    lines = ["HIERARCHY", "ROOT r", "{", "OFFSET 0 0 0",
             "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"]
    for k in range(n - 1):
        o = rng.normal(size=3) * 10
        lines += [f"JOINT j{k}", "{", f"OFFSET {o[0]:.4f} {o[1]:.4f} {o[2]:.4f}",
                  "CHANNELS 3 Zrotation Xrotation Yrotation", "End Site", "{",
                  "OFFSET 0 5 0", "}", "}"]
    lines += ["}", "MOTION", "Frames: 1", "Frame Time: 0.04", " ".join(["0"] * (3 + 3 * n))]
    return "\n".join(lines) + "\n"


def big_rig(figures: dict, n: int) -> None:
    from skeleton_files import noiseless_segments, random_quats

    text = flat_bvh(n)
    t = time.perf_counter()
    d = parse_bvh(text)
    sk, _, _ = traceable_mapping(d.skeleton, d.clip)
    figures["import_10k_s"] = round(time.perf_counter() - t, 3)
    t = time.perf_counter()
    plan_for(sk)
    figures["plan_10k_s"] = round(time.perf_counter() - t, 3)
    K = 4
    quats = random_quats(sk, K, 1)
    segs = noiseless_segments(sk, np.zeros((K, 3)), quats)
    t = time.perf_counter()
    solve_keys(sk, segs, aim="tip")
    figures["solve_10k_per_key_s"] = round((time.perf_counter() - t) / K, 3)
    text = chain_bvh(n)
    t = time.perf_counter()
    try:
        deep = parse_bvh(text)
        figures["deep_10k_ok"] = len(deep.skeleton) == n
    except RecursionError:
        figures["deep_10k_ok"] = False
    figures["deep_10k_read_s"] = round(time.perf_counter() - t, 3)


def footfalls(figures: dict) -> None:
    from test_footfalls import BY_HAND, score

    found = expected = 0
    for name in BY_HAND:
        f, e, extra = score(name)
        figures[f"footfalls_{name}"] = f"{f}/{e} (+{extra} not read by hand)"
        found, expected = found + f, expected + e
    figures["footfalls_found"], figures["footfalls_expected"] = found, expected


def floors(figures: dict) -> None:
    from gltf_skinning import skinned_vertices

    from nodegraph.cli import main

    worst, per = 0.0, {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, stem in TEMPLATES.items():
            out = Path(tmp) / name
            if main(["run", str(ROOT / "graphs" / f"{name}.graph.json"), "--out", str(out),
                     "--quiet"]) != 0:
                per[name] = None
                continue
            sk, clip = read_bvh(out / f"{stem}.bvh")
            pos, tips = forward_kinematics(sk, clip.root, clip.quats, with_tips=True)
            low = min(pos[..., 1].min(), tips[..., 1].min(),
                      skinned_vertices(out / f"{stem}.glb")[..., 1].min())
            per[name] = round(max(0.0, -1000 * float(low)), 3)
            worst = max(worst, per[name])
    figures["floor_max_penetration_mm"] = worst
    figures["floor_per_template_mm"] = per


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="last line: one JSON object")
    ap.add_argument("--joints", type=int, default=10_000)
    args = ap.parse_args()
    figures: dict = {}
    big_rig(figures, args.joints)
    footfalls(figures)
    floors(figures)
    for k, v in figures.items():
        print(f"{k}: {v}")
    if args.json:
        print(json.dumps(figures))


if __name__ == "__main__":
    main()
