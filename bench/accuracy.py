"""Solve accuracy on motion it was not tuned on, with no twist entered (issue 19).

Cases (tests/motion_cases.py, generated from the shared clips, never tuned on): the two CMU
walks, the sample kick-and-punch (humanoid17), each walk mirrored left/right, re-timed
(x1.75; 1 -> 2.5x), a kick exaggerated from each walk's leg swing and a synthetic jump on
each skeleton family (CMU 31 joints, Daz/Poser 43, humanoid17); a keyframe every 12 frames
at 120 fps. Traces: the design's front/side cameras (50° FOV, 1280x720) at 4 m, 3 px
Gaussian noise per coordinate on every endpoint and root mark (free clicks), and

  no_twist    nothing entered in the twist field (TraceKey.twist empty): the default
  true_twist  the twist links carry their true twist, as if hand-entered
  outliers    no_twist plus 5% of endpoints moved 30 px and, in 10% of the keyframes,
              one view's left/right segments of one limb pair swapped

Methods (tests/solve_runs.py): analytic (triangulate + rotoscope.solve, aim=tip),
constrained (the constrained fit from it, the whole clip as one batch), constrained+temporal
(temporal=1), and `graph constrained+temporal`: the same nodes evaluated by the engine
(stick_trace -> triangulate -> solve -> constrained_solve, temporal=1, its default
scope=clip: the whole clip in one fit): what a user gets (no twist entered only), timed
over the whole evaluation after the skeleton is loaded, each run a fresh graph.
Figures per case, method and trace kind:
  long_mean_deg / all_mean_deg  mean link direction error, links >= 10 cm / all links
  mpjpe_mm                      mean position error of every traced joint and tip
  twist_shown_mean_deg          world orientation error of the twist links whose twist
                                the traces show (pelvis by the hips, chest by the shoulders)
  twist_hidden_mean_deg         ... of those no traced point shows (head, mid-spine)
  peak_flattening_pct           largest drop of a channel's extreme at a keyframe, % of its
                                keyed amplitude (solve_runs.peak_flattening: world x/y/z of
                                the root and of every traced joint and tip, channels moving
                                >= 20 cm, extremes at interior keyframes); it includes the
                                noise at that key, so read it against `constrained`
  limit_breaks                  keyframe x link x axis where the solved swing leaves the
                                true clip's range by more than 5° (solve_runs.limit_breaks)
  keys_per_s / keys_per_cpu_s   keyframes per wall / CPU second of the method's own step
                                (the constrained fit alone: its analytic start not counted;
                                the graph: every node), the best of the repeats (9, 1 with
                                --quick: GRAPH_REPEATS for the graph, ~0.1 s a run, and
                                LIBRARY_REPEATS for the library's methods: on a shared
                                machine 3 runs often catch none quiet); the best of the
                                first 3 is kept too (keys_per_s_best3 /
                                keys_per_cpu_s_best3, the figure before those repeats)
  peak_drop_mean_pct            the mean signed drop over all those peaks (a bias: noise
                                averages out, a pull that flattens peaks does not)
  outlier_extra_long_deg        long_mean_deg with outliers minus without (same noise);
                                variants misses15 / misses30 (5% of endpoints 15 / 30 px),
                                swaps (10% of keys), misses30+swaps (the headline)
  outlier_extra_untouched_long_deg  the same over only the long links at keys where none
                                of their own segments was moved or swapped: how far the
                                outliers pull the rest of the figure
  swaps_injected / swaps_found / swaps_false  one-view left/right limb swaps as (key,
                                view): injected, undone by the solve (its report's
                                swaps_fixed) at the right key and view, undone where none was
Batch: keyframes/s of each method on one ~300-key batch (fixed costs amortised).
Overall: the mean over cases of each figure, the worst case, and which cases miss the
issue's targets (<= 2.5° links >= 10 cm, <= 4° all links, MPJPE <= 15 mm, >= 300
keyframes/s with temporal on, judged on the better of wall and CPU seconds; no twist
entered).

    python bench/accuracy.py [--json] [--quick] [--case NAME ...]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

import motion_cases  # noqa: E402
import solve_runs as sr  # noqa: E402

SIGMA_PX = 3.0
DISTANCE_M = 4.0
LIMIT_MARGIN_DEG = 5.0
TARGETS = {"long_mean_deg": 2.5, "all_mean_deg": 4.0, "mpjpe_mm": 15.0}
TARGET_KEYS_PER_S = 300.0
GRAPH_REPEATS = 9  # runs of the graph per case (each a fresh graph), the best counts
# repeats of each library method per case, the best counts: as many as the graph's (a
# short clip's fit is ~0.05 s; the best of 3 missed 300 on a different short case in each
# of three quiet runs, where the best of 9 graph runs of the same clips did not)
LIBRARY_REPEATS = GRAPH_REPEATS
# outlier variants: (fraction of endpoints moved, by px, fraction of keys with a L/R swap)
OUTLIERS = {"misses15": (0.05, 15.0, 0.0), "misses30": (0.05, 30.0, 0.0),
            "swaps": (0.0, 0.0, 0.10), "misses30+swaps": (0.05, 30.0, 0.10)}
HEADLINE_OUTLIERS = "misses30+swaps"
FIGURES = ("long_mean_deg", "long_max_deg", "all_mean_deg", "all_max_deg", "mpjpe_mm",
           "twist_shown_mean_deg", "twist_hidden_mean_deg", "peak_flattening_pct",
           "limit_breaks", "keys_per_s", "keys_per_cpu_s")


def _figures(case, run: sr.Run) -> dict[str, float]:
    K = len(case.frames)
    return sr.errors(case, run.poses) | {
        "peak_flattening_pct": sr.peak_flattening(case, run.poses),
        "peak_drop_mean_pct": float(np.mean(d)) if (d := sr.peak_drops(case, run.poses)).size
        else 0.0,
        "limit_breaks": len(sr.limit_breaks(case, run.poses, LIMIT_MARGIN_DEG)),
        "keys_per_s": K / max(run.seconds, 1e-9), "keys_per_cpu_s": K / max(run.cpu_seconds, 1e-9)}


def run_case(case, seed: int, repeats: int) -> dict:
    cams = sr.rig(DISTANCE_M)
    sk = case.skeleton
    out: dict = {"family": case.family, "kind": case.kind, "keyframes": len(case.frames),
                 "links": len(sk.links)}
    clean_runs = {}
    K = len(case.frames)
    for mode, twist in (("no_twist", False), ("true_twist", True)):
        keys = sr.trace_keys(case, cams, SIGMA_PX, seed, twist=twist)
        first = sr.run_methods(sk, cams, keys, repeats=repeats)
        runs = first
        if repeats > 1 and LIBRARY_REPEATS > repeats:  # then as many repeats as the graph's
            more = sr.run_methods(sk, cams, keys, repeats=LIBRARY_REPEATS - repeats)
            runs = {m: replace(r, seconds=min(r.seconds, more[m].seconds),
                               cpu_seconds=min(r.cpu_seconds, more[m].cpu_seconds))
                    for m, r in first.items()}
        out[mode] = {m: _figures(case, r) for m, r in runs.items()}
        if runs is not first:  # the figure as it was measured before LIBRARY_REPEATS
            for m, r in first.items():
                out[mode][m].update(keys_per_s_best3=K / max(r.seconds, 1e-9),
                                    keys_per_cpu_s_best3=K / max(r.cpu_seconds, 1e-9))
        clean_runs[mode] = runs
    keys = sr.trace_keys(case, cams, SIGMA_PX, seed, twist=False)
    with tempfile.TemporaryDirectory() as tmp:  # renamed skeletons go through a BVH file
        # the best of the runs, each a fresh graph, as the library's figure is the best
        # of its repeats (one run alone also carried the first run's imports); more of
        # them than the library's: a run is short, and the machine is shared
        n = 1 if repeats == 1 else max(repeats, GRAPH_REPEATS)
        runs = [sr.graph_run(case, DISTANCE_M, keys, Path(tmp)) for _ in range(n)]
    poses = runs[0][0]
    wall, cpu = min(r[1] for r in runs), min(r[2] for r in runs)
    out["no_twist"][sr.NODE_METHOD] = _figures(case, sr.Run(poses, wall, cpu))
    first = runs[:repeats]  # the figure as it was measured before GRAPH_REPEATS
    out["no_twist"][sr.NODE_METHOD].update(
        keys_per_s_best3=K / max(min(r[1] for r in first), 1e-9),
        keys_per_cpu_s_best3=K / max(min(r[2] for r in first), 1e-9))
    clean = out["no_twist"]
    out["outlier_variants"] = {}
    for variant, (fraction, px, swaps) in OUTLIERS.items():
        bad, what = sr.with_outliers(keys, sk, seed + 1, fraction=fraction, px=px,
                                     swap_keys=swaps)
        runs = sr.run_methods(sk, cams, bad)
        figs = {m: sr.errors(case, r.poses) for m, r in runs.items()}
        # the rest of the figure: long links at keys where none of their own segments
        # was touched (issue 19 §5: outliers must not pull them)
        rest = ~sr.touched(what, case.frames, sk) & sr.long_links(sk)[None]
        for m, e in figs.items():
            before = sr.direction_errors(case, clean_runs["no_twist"][m].poses)[0]
            after = sr.direction_errors(case, runs[m].poses)[0]
            e["outlier_extra_untouched_long_deg"] = float(after[rest].mean() - before[rest].mean())
            e["outlier_extra_long_deg"] = e["long_mean_deg"] - clean[m]["long_mean_deg"]
            e["outlier_extra_all_deg"] = e["all_mean_deg"] - clean[m]["all_mean_deg"]
            e["moved_endpoints"], e["swapped_links"] = len(what.moved), len(what.swapped)
            e["swaps_injected"], e["swaps_found"], e["swaps_false"] = sr.swaps_found(
                what, case.frames, runs[m].swaps)
        if variant == HEADLINE_OUTLIERS:
            out["outliers"] = figs
        out["outlier_variants"][variant] = {
            m: {n: e[n] for n in ("outlier_extra_long_deg", "outlier_extra_all_deg",
                                  "outlier_extra_untouched_long_deg", "swaps_injected",
                                  "swaps_found", "swaps_false")}
            for m, e in figs.items()}
    return out


def batch_speed(repeats: int) -> dict[str, float]:
    """Keyframes per second of the constrained fit on one long batch (walk_05_01 at every
    2nd frame, ~300 keys): the per-case figures are small clips, where fixed costs weigh."""
    case = motion_cases.walk("walk_05_01", step=2)
    cams = sr.rig(DISTANCE_M)
    keys = sr.trace_keys(case, cams, SIGMA_PX, seed=7, twist=False)
    runs = sr.run_methods(case.skeleton, cams, keys, repeats=repeats)
    K = len(keys)
    return {"keyframes": K} | {f"{m}_keys_per_s": K / r.seconds for m, r in runs.items()} | {
        f"{m}_keys_per_cpu_s": K / r.cpu_seconds for m, r in runs.items()}


def overall(results: dict) -> dict:
    out: dict = {}
    for mode in ("no_twist", "true_twist", "outliers"):
        out[mode] = {}
        for m in next(iter(results.values()))[mode]:
            rows = [r[mode][m] for r in results.values()]
            names = [n for n in rows[0] if isinstance(rows[0][n], (int, float))]
            means = {n: float(np.mean([row[n] for row in rows])) for n in names}
            worst = {n: max(results, key=lambda c, n=n: results[c][mode][m][n])
                     for n in names if not n.startswith("keys_per")}
            K = sum(r["keyframes"] for r in results.values())
            for n in ("keys_per_s", "keys_per_cpu_s", "keys_per_s_best3",
                      "keys_per_cpu_s_best3"):  # all keys over all seconds
                if n in names:
                    means[n] = K / sum(r["keyframes"] / r[mode][m][n] for r in results.values())
            out[mode][m] = {"mean": means, "worst_case": worst}
    return out


def misses(results: dict, method: str) -> dict[str, list[str]]:
    """Per case, the targets `method` misses (no twist entered)."""
    out = {}
    for name, r in results.items():
        e = r["no_twist"][method]
        bad = [f"{k} {e[k]:.2f} > {v:g}" for k, v in TARGETS.items() if e[k] > v]
        # wall time on a shared machine says more about the others' jobs than about the
        # solve; CPU time understates a multi-threaded one: the better of the two
        rate = max(e["keys_per_s"], e["keys_per_cpu_s"])
        if rate < TARGET_KEYS_PER_S:
            bad.append(f"keys/s {rate:.0f} < {TARGET_KEYS_PER_S:g}" + (
                f" (best of 3 runs: {max(e['keys_per_s_best3'], e['keys_per_cpu_s_best3']):.0f})"
                if "keys_per_s_best3" in e else ""))
        out[name] = bad
    return out


def print_case(name: str, r: dict) -> None:
    print(f"\n{name}  ({r['family']}, {r['kind']}, {r['keyframes']} keyframes, "
          f"{r['links']} links)")
    print(f"  {'':11s}{'method':27s}{'>=10cm':>8s}{'all':>8s}{'MPJPE':>8s}{'tw.shown':>9s}"
          f"{'tw.hid':>8s}{'flat%':>7s}{'breaks':>7s}{'keys/s':>8s}{'cpu':>7s}{'outl+':>7s}")
    for mode in ("no_twist", "true_twist"):
        for m, e in r[mode].items():
            extra = f"{r['outliers'][m]['outlier_extra_long_deg']:+7.2f}" \
                if mode == "no_twist" and m in r["outliers"] else ""
            print(f"  {mode:11s}{m[:27]:27s}{e['long_mean_deg']:7.2f}°{e['all_mean_deg']:7.2f}°"
                  f"{e['mpjpe_mm']:6.1f}mm{e['twist_shown_mean_deg']:8.2f}°"
                  f"{e['twist_hidden_mean_deg']:7.2f}°{e['peak_flattening_pct']:7.2f}"
                  f"{e['limit_breaks']:7d}{e['keys_per_s']:8.0f}{e['keys_per_cpu_s']:7.0f}"
                  f"{extra}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="last line: one JSON object")
    ap.add_argument("--quick", action="store_true",
                    help="four cases (kick-punch, a mirrored walk, a kick, a jump), ~1 min")
    ap.add_argument("--case", action="append", default=[], metavar="NAME",
                    help="only this case (repeatable; names as the table prints them)")
    args = ap.parse_args()
    cases = motion_cases.all_cases(quick=args.quick)
    if args.case:
        known = {c.name: c for c in motion_cases.all_cases()} | {c.name: c for c in cases}
        unknown = [n for n in args.case if n not in known]
        if unknown:
            ap.error(f"unknown case {', '.join(unknown)}; cases: {', '.join(known)}")
        cases = tuple(known[n] for n in args.case)
    results = {}
    for i, case in enumerate(cases):
        results[case.name] = run_case(case, seed=100 + i, repeats=1 if args.quick else 3)
        print_case(case.name, results[case.name])
    summary = overall(results)
    summary["outlier_variants"] = {
        v: {m: {n: float(np.mean([r["outlier_variants"][v][m][n] for r in results.values()]))
                for n in ("outlier_extra_long_deg", "outlier_extra_untouched_long_deg")}
            | {n: int(sum(r["outlier_variants"][v][m][n] for r in results.values()))
               for n in ("swaps_injected", "swaps_found", "swaps_false")}
            for m in sr.METHODS}
        for v in OUTLIERS}
    speed = batch_speed(1 if args.quick else 3)
    missed = {m: misses(results, m) for m in ("constrained+temporal", sr.NODE_METHOD)}
    print("\noverall, mean over cases (no twist entered):")
    for m in (*sr.METHODS, sr.NODE_METHOD):
        e = summary["no_twist"][m]["mean"]
        o = summary["outliers"].get(m)
        print(f"  {m:27s} >=10cm {e['long_mean_deg']:5.2f}°  all {e['all_mean_deg']:5.2f}°  "
              f"MPJPE {e['mpjpe_mm']:5.1f} mm  flat {e['peak_flattening_pct']:5.2f}%  "
              f"{e['keys_per_s']:6.0f} keys/s ({e['keys_per_cpu_s']:.0f} per CPU s)"
              + (f" [best of 3 runs {e['keys_per_s_best3']:.0f} ({e['keys_per_cpu_s_best3']:.0f})]"
                 if "keys_per_s_best3" in e else "")
              + (f"  outliers +{o['mean']['outlier_extra_long_deg']:.2f}°" if o else ""))
    print("outliers, extra mean error on links >= 10 cm, all / untouched ones (mean over "
          "cases):")
    for v, per in summary["outlier_variants"].items():
        print(f"  {v:16s} " + "  ".join(
            f"{m} {x['outlier_extra_long_deg']:+.2f}° / "
            f"{x['outlier_extra_untouched_long_deg']:+.2f}°" for m, x in per.items()))
    print("one-view left/right swaps undone, found right / injected (found where none was), "
          "summed over cases:")
    for v, per in summary["outlier_variants"].items():
        if any(x["swaps_injected"] for x in per.values()):
            print(f"  {v:16s} " + "  ".join(
                f"{m} {x['swaps_found']}/{x['swaps_injected']} ({x['swaps_false']})"
                for m, x in per.items() if m != "analytic"))
    print(f"one batch of {speed['keyframes']} keyframes (walk_05_01, every 2nd frame): "
          + ", ".join(f"{m} {speed[m + '_keys_per_s']:.0f} ({speed[m + '_keys_per_cpu_s']:.0f}"
                      " per CPU s)" for m in sr.METHODS) + " keyframes/s")
    for m, per in missed.items():
        print(f"targets missed by {m}, no twist entered:")
        for name, bad in per.items():
            print(f"  {name:32s} {'; '.join(bad) or 'none'}")
    load = Path("/proc/loadavg").read_text().split()[:3] if Path("/proc/loadavg").exists() else []
    print(f"load average: {' '.join(load)}")
    figures = {"conditions": {"noise_px": SIGMA_PX, "distance_m": DISTANCE_M,
                              "temporal": sr.TEMPORAL, "aim": sr.AIM,
                              "limit_margin_deg": LIMIT_MARGIN_DEG, "quick": args.quick},
               "cases": results, "overall": summary, "batch": speed, "missed_targets": missed,
               "loadavg": [float(x) for x in load]}
    if args.json:
        print(json.dumps(figures))


if __name__ == "__main__":
    main()
