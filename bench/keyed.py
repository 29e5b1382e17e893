"""Keyed nodes at array speed: the graph against the same functions on one batch.

    python bench/keyed.py [--json] [--sizes 500,2000,10000] [--edit-keys 2000]

The sample two-view walk trace (graphs/data/walk.trace.json, 12 keyframes) repeated to N
keyframes, written as a trace file; graph: stick_trace -> skeleton / camera_rig (the
two-view template's perspective cameras) -> triangulate -> solve (analytic, aim "tip";
and constrained, temporal off). Per N:

- graph_keyframes_per_s: N / (triangulate + solve seconds as the engine counts them: the
  batched node functions, per-key hashing and bookkeeping, the nodes' reports);
  `parse_s` is the stick_trace node (read + validate the document) on its own.
- raw_keyframes_per_s: `triangulate_keys` + `solve_keys` (+ `constrained_solve`) on all N
  parsed keyframes in one call each, same process.
- graph_vs_raw: their ratio (target >= 0.5).
- engine_us_per_key: node seconds minus the time inside compute_keys and finish, per key
  and node (hashing, signatures, cache bookkeeping; target <= 20 us).
- edit: one keyframe in the middle of a --edit-keys clip moved by 3 px; the triangulate +
  solve seconds of the re-evaluation (target <= 10 ms analytic) and the keys recomputed.
- every figure also as CPU time (`*_cpu`: `time.process_time`, the engine's per-node
  `cpu_seconds`): on a loaded machine the wall clock mostly measures the other jobs.
- batch_calls: compute_keys calls per batched node in a full evaluation (1 each: one
  batch, not one call per key) and in the edit.
- dlt: calibrated DLT (undistort + linear triangulation) in points/s on every endpoint of
  the N-key trace, against aniposelib's `CameraGroup.triangulate` on the same points when
  aniposelib is installed (optional: `pip install aniposelib`; not a dependency).

Timings are the best of --repeats runs (the machine is shared: read the ratios); the
machine's load average is printed with the figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from nodegraph import Graph, Registry  # noqa: E402
from nodegraph.registry import default_registry  # noqa: E402
from nodes.anim.camera import Camera  # noqa: E402
from nodes.anim.rig import CameraRig, two_view_rig  # noqa: E402
from nodes.anim.trace import read_trace  # noqa: E402
from nodes.rotoscope.analytic_solve import solve_keys  # noqa: E402
from nodes.rotoscope.constrained_fit import ConstrainedParams, constrained_solve  # noqa: E402
from nodes.rotoscope.skeleton import load_skeleton  # noqa: E402
from nodes.rotoscope.triangulate import dlt, triangulate_keys, undistort_pixels  # noqa: E402

WALK = ROOT / "graphs" / "data" / "walk.trace.json"
RIG = {"method": "perspective", "distance": 4.0, "fov": 50.0, "width": 640, "height": 360,
       "focal_point": [0.0, 0.85, 0.0]}
BATCHED = ("rotoscope.triangulate", "rotoscope.solve", "rotoscope.constrained_solve")


def repeated_trace(n: int, folder: Path) -> Path:
    """The walk's keyframes repeated (frames shifted by the walk's span) to n keys."""
    d = json.loads(WALK.read_text())
    base = d["keyframes"]
    for k in base:  # hundredths of a pixel, as a tracing tool would write them
        k["segments"] = {v: {n: np.round(np.asarray(s, float), 2).tolist() for n, s in ls.items()}
                         for v, ls in k["segments"].items()}
        k["root"] = {v: np.round(np.asarray(r, float), 2).tolist() for v, r in k["root"].items()}
    span = max(k["frame"] for k in base) + 1
    keys = [dict(k, frame=k["frame"] + r * span)
            for r in range(-(-n // len(base))) for k in base][:n]
    d["keyframes"] = keys
    path = folder / f"walk_{n}.trace.json"
    path.write_text(json.dumps(d))
    return path


class Timers:
    """Registry whose batched nodes time (wall and CPU) and count their compute_keys and
    finish calls."""

    def __init__(self) -> None:
        self.inside: dict[str, float] = {}
        self.inside_cpu: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        base = default_registry()
        self.registry = Registry(port_types=list(base.port_types().items()))
        for nt in base.types():
            if nt.name in BATCHED:
                nt = dataclasses.replace(nt, compute_keys=self._timed(nt.compute_keys, True),
                                         finish=self._timed(nt.finish))
            self.registry.add(nt)

    def _timed(self, fn, count: bool = False):
        def run(ctx, *args):
            t0, c0 = time.perf_counter(), time.process_time()
            if count:
                self.calls[ctx.node_id] = self.calls.get(ctx.node_id, 0) + 1
            try:
                return fn(ctx, *args)
            finally:
                n = ctx.node_id
                self.inside[n] = self.inside.get(n, 0.0) + time.perf_counter() - t0
                self.inside_cpu[n] = self.inside_cpu.get(n, 0.0) + time.process_time() - c0
        return run


def build(reg: Registry, trace: Path, method: str) -> Graph:
    g = Graph(reg, base_dir=trace.parent)
    g.add_node("rotoscope.stick_trace", "trace", {"file": str(trace)})
    g.add_node("rotoscope.skeleton", "figure", {"source": "humanoid17"})
    g.add_node("rotoscope.camera_rig", "cameras", RIG)
    g.add_node("rotoscope.triangulate", "tri")
    g.add_node("rotoscope.solve", "solve", {"aim": "tip"})
    links = [("trace.trace", "tri.trace"), ("cameras.rig", "tri.rig"),
             ("figure.skeleton", "tri.skeleton"), ("tri.segments", "solve.segments"),
             ("figure.skeleton", "solve.skeleton")]
    if method == "constrained":
        g.add_node("rotoscope.constrained_solve", "fit", {})
        links += [("trace.trace", "fit.trace"), ("cameras.rig", "fit.rig"),
                  ("figure.skeleton", "fit.skeleton"), ("solve.poses", "fit.poses")]
    for a, b in links:
        g.connect(a, b)
    return g


def _nodes(method: str) -> tuple[str, ...]:
    return ("tri", "solve", "fit") if method == "constrained" else ("tri", "solve")


def _targets(method: str) -> list[str]:
    return [f"{n}.{p}" for n in _nodes(method) for p in
            (("segments",) if n == "tri" else ("poses",)) + ("report",)]


def graph_run(trace: Path, method: str, repeats: int) -> dict[str, float]:
    best: dict[str, float] | None = None
    n = len(read_trace(trace).keyframes)
    for _ in range(repeats):
        timers = Timers()
        g = build(timers.registry, trace, method)
        g.evaluate(*_targets(method))
        st = g.stats
        nodes = _nodes(method)
        node_s = sum(st[x]["seconds"] for x in nodes)
        node_cpu = sum(st[x]["cpu_seconds"] for x in nodes)
        inside = sum(timers.inside.get(x, 0.0) for x in nodes)
        inside_cpu = sum(timers.inside_cpu.get(x, 0.0) for x in nodes)
        res = {"graph_s": node_s, "graph_cpu_s": node_cpu, "parse_s": st["trace"]["seconds"],
               "engine_us_per_key": (node_s - inside) / (len(nodes) * n) * 1e6,
               "engine_us_per_key_cpu": (node_cpu - inside_cpu) / (len(nodes) * n) * 1e6,
               "triangulate_s": st["tri"]["seconds"], "solve_s": st["solve"]["seconds"],
               "batch_calls": sum(timers.calls.get(x, 0) for x in nodes) / len(nodes)}
        if best is None or res["graph_s"] < best["graph_s"]:
            best = res
    assert best is not None
    return best


def raw_run(trace: Path, method: str, repeats: int) -> tuple[float, float]:
    t = read_trace(trace)
    keys = list(t.keyframes.values())
    sk, _ = load_skeleton("humanoid17")
    rig = _rig()
    best = best_cpu = float("inf")
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        poses = solve_keys(sk, triangulate_keys(rig, keys, sk.links), None, "tip")
        if method == "constrained":
            constrained_solve(sk, rig, keys, poses, ConstrainedParams())
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return best, best_cpu


def _rig() -> CameraRig:
    return two_view_rig("perspective", RIG["distance"], RIG["fov"],
                        (RIG["width"], RIG["height"]), tuple(RIG["focal_point"]))


def edit_latency(n: int, method: str, folder: Path, repeats: int) -> dict[str, float]:
    trace = repeated_trace(n, folder)
    g = build(default_registry(), trace, method)
    g.evaluate(*_targets(method))
    d = json.loads(trace.read_text())
    mid = d["keyframes"][n // 2]
    best = best_cpu = float("inf")
    recomputed = 0
    for r in range(repeats):
        mid["segments"]["front"]["LeftForeArm"][1][0] += 3.0 * (1 if r % 2 == 0 else -1)
        trace.write_text(json.dumps(d))
        before = {k: g.stats[k]["keys"] for k in _nodes(method)}
        g.evaluate(*_targets(method))
        st = g.stats
        best = min(best, sum(st[k]["last_seconds"] for k in _nodes(method)))
        best_cpu = min(best_cpu, sum(st[k]["last_cpu_seconds"] for k in _nodes(method)))
        recomputed = sum(st[k]["keys"] - before[k] for k in _nodes(method))
    return {"edit_s": best, "edit_cpu_s": best_cpu, "edit_keys_recomputed": recomputed,
            "edit_parse_s": g.stats["trace"]["last_seconds"]}


def dlt_points_per_s(trace: Path, repeats: int) -> dict[str, float]:
    t = read_trace(trace)
    sk, _ = load_skeleton("humanoid17")
    rig = _rig()
    cams = tuple(Camera(c.name, c.K, c.R, c.t, c.size, np.array([-0.12, 0.05, 0.001, -0.001, 0.0]))
                 for c in rig.cameras)
    calib = CameraRig("calibrated", cams, rig.focal_point)
    px = np.array([[key.segments[c.name][link] for key in t.keyframes.values()
                    for link in sk.links] for c in cams]).reshape(len(cams), -1, 2)
    seen = np.ones(px.shape[:2], bool)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        ours, _ = dlt(calib.cameras, undistort_pixels(calib.cameras, px, seen), seen)
        best = min(best, time.perf_counter() - t0)
    out = {"dlt_points": float(px.shape[1]), "dlt_points_per_s": px.shape[1] / best}
    try:
        from aniposelib.cameras import Camera as ACamera
        from aniposelib.cameras import CameraGroup
    except ImportError:
        return out
    import cv2

    group = CameraGroup([ACamera(name=c.name, size=c.size, matrix=c.K, dist=c.dist,
                                 rvec=cv2.Rodrigues(c.R)[0].ravel(), tvec=c.t) for c in cams])
    group.triangulate(px[:, :50], progress=False)  # numba compiles on the first call
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        theirs = group.triangulate(px, undistort=True, progress=False)
        best = min(best, time.perf_counter() - t0)
    out.update(aniposelib_points_per_s=px.shape[1] / best,
               dlt_vs_aniposelib=out["dlt_points_per_s"] * best / px.shape[1],
               dlt_max_diff_mm=float(np.nanmax(np.abs(ours - theirs))) * 1000.0)
    return out


def _growth(res: dict, sizes: list[int]) -> dict[str, float]:
    """Growth exponent of graph seconds in keys (1 = linear), smallest to largest size."""
    if len(sizes) < 2:
        return {}
    lo, hi = min(sizes), max(sizes)
    out = {}
    for method in ("analytic", "constrained"):
        for cpu in ("", "cpu_"):
            a = lo / res[f"graph_keyframes_per_s_{cpu}{method}_{lo}"]
            b = hi / res[f"graph_keyframes_per_s_{cpu}{method}_{hi}"]
            out[f"growth_exponent_{cpu}{method}"] = float(np.log(b / a) / np.log(hi / lo))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--sizes", default="500,2000,10000")
    ap.add_argument("--edit-keys", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    res: dict[str, object] = {"loadavg_start": os.getloadavg()[0]}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for n in sizes:
            trace = repeated_trace(n, folder)
            for method in ("analytic", "constrained"):
                reps = args.repeats if n <= 2000 else 1
                gr = graph_run(trace, method, reps)
                raw, raw_cpu = raw_run(trace, method, reps)
                tag = f"{method}_{n}"
                res[f"graph_keyframes_per_s_{tag}"] = n / gr["graph_s"]
                res[f"raw_keyframes_per_s_{tag}"] = n / raw
                res[f"graph_vs_raw_{tag}"] = raw / gr["graph_s"]
                res[f"engine_us_per_key_{tag}"] = gr["engine_us_per_key"]
                res[f"graph_keyframes_per_s_cpu_{tag}"] = n / gr["graph_cpu_s"]
                res[f"raw_keyframes_per_s_cpu_{tag}"] = n / raw_cpu
                res[f"graph_vs_raw_cpu_{tag}"] = raw_cpu / gr["graph_cpu_s"]
                res[f"engine_us_per_key_cpu_{tag}"] = gr["engine_us_per_key_cpu"]
                res[f"batch_calls_{tag}"] = gr["batch_calls"]
                res[f"triangulate_s_{tag}"] = gr["triangulate_s"]
                res[f"solve_s_{tag}"] = gr["solve_s"]
                res[f"parse_s_{n}"] = gr["parse_s"]
            print(f"N={n}: analytic graph {res[f'graph_keyframes_per_s_analytic_{n}']:,.0f} "
                  f"kf/s, raw {res[f'raw_keyframes_per_s_analytic_{n}']:,.0f} kf/s "
                  f"(ratio {res[f'graph_vs_raw_analytic_{n}']:.2f}); constrained graph "
                  f"{res[f'graph_keyframes_per_s_constrained_{n}']:,.0f}, raw "
                  f"{res[f'raw_keyframes_per_s_constrained_{n}']:,.0f} (ratio "
                  f"{res[f'graph_vs_raw_constrained_{n}']:.2f}); engine "
                  f"{res[f'engine_us_per_key_analytic_{n}']:.1f} us/key/node; "
                  f"parse {res[f'parse_s_{n}']:.3f} s", flush=True)
            print(f"  CPU: analytic graph {res[f'graph_keyframes_per_s_cpu_analytic_{n}']:,.0f}"
                  f" kf/s, raw {res[f'raw_keyframes_per_s_cpu_analytic_{n}']:,.0f} (ratio "
                  f"{res[f'graph_vs_raw_cpu_analytic_{n}']:.2f}); constrained ratio "
                  f"{res[f'graph_vs_raw_cpu_constrained_{n}']:.2f}; engine "
                  f"{res[f'engine_us_per_key_cpu_analytic_{n}']:.1f} us/key/node; "
                  f"compute_keys calls per node {res[f'batch_calls_analytic_{n}']:.0f}",
                  flush=True)
        for method in ("analytic", "constrained"):
            ed = edit_latency(args.edit_keys, method, folder, 3)
            res[f"edit_ms_{method}"] = ed["edit_s"] * 1000.0
            res[f"edit_ms_cpu_{method}"] = ed["edit_cpu_s"] * 1000.0
            res[f"edit_keys_recomputed_{method}"] = ed["edit_keys_recomputed"]
            res["edit_parse_ms"] = ed["edit_parse_s"] * 1000.0
            print(f"one-key edit in {args.edit_keys} keys ({method}): triangulate + solve "
                  f"{res[f'edit_ms_{method}']:.1f} ms (CPU {res[f'edit_ms_cpu_{method}']:.1f} ms)"
                  f", {ed['edit_keys_recomputed']} keys "
                  f"recomputed (trace re-read {res['edit_parse_ms']:.0f} ms)", flush=True)
        dl = dlt_points_per_s(repeated_trace(max(sizes), folder), args.repeats)
        res.update(dl)
        print(f"calibrated DLT: {dl['dlt_points_per_s']:,.0f} points/s"
              + (f", aniposelib {dl['aniposelib_points_per_s']:,.0f} points/s (ours "
                 f"{dl['dlt_vs_aniposelib']:.2f}x, max diff {dl['dlt_max_diff_mm']:.2g} mm)"
                 if "aniposelib_points_per_s" in dl else " (aniposelib not installed)"))
    big = max(sizes)
    res["graph_keyframes_per_s"] = res[f"graph_keyframes_per_s_analytic_{big}"]
    res["raw_keyframes_per_s"] = res[f"raw_keyframes_per_s_analytic_{big}"]
    res["graph_vs_raw"] = res[f"graph_vs_raw_analytic_{big}"]
    res["engine_us_per_key"] = res[f"engine_us_per_key_analytic_{big}"]
    for name in ("graph_keyframes_per_s", "raw_keyframes_per_s", "graph_vs_raw",
                 "engine_us_per_key"):
        res[f"{name}_cpu"] = res[f"{name}_cpu_analytic_{big}"]
    exps = _growth(res, sizes)
    res.update(exps)
    res["loadavg_end"] = os.getloadavg()[0]
    print(f"targets: graph >= 0.5 x raw, analytic >= 2,000 kf/s at 10,000 keys, engine <= 20 "
          f"us/key, one-key edit <= 10 ms, DLT >= aniposelib; load "
          f"{res['loadavg_start']:.2f} -> {res['loadavg_end']:.2f}")
    if args.json:
        print(json.dumps({k: (round(v, 6) if isinstance(v, float) else v)
                          for k, v in res.items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
