"""Keyed nodes at array speed: the graph against the same functions on one batch.

    python bench/keyed.py [--json] [--sizes 500,2000,10000] [--edit-keys 2000]
                          [--dlt-rounds 5] [--dlt-processes 3] [--dlt-only] [--quiet-load 0.5]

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
  aniposelib is installed (optional: `pip install aniposelib`; not a dependency). Each
  side is the best of --dlt-rounds timings in each of --dlt-processes fresh processes,
  ours and theirs interleaved (ours, theirs, ours, ...), aniposelib warmed on the very
  points (JAX compiles per batch shape); wall and CPU seconds, medians, each process's
  ratio and each back-to-back pair's ratio (`*_paired_median`, `*_paired_range`), the
  spread one process or one pair would show. `--dlt-only` runs only this.
  Read the CPU ratio beside the wall one: aniposelib's triangulation (JAX/XLA) runs ~40% of
  its CPU on a second thread, ours on one, so its wall clock depends on whether the other
  core is free (quiet runs: 304k-464k points/s) while both sides' CPU rates hold within
  ~1% (at load 8-10: ours 403k-405k, aniposelib 241k-242k points per CPU s, 1.67x).

Timings are the best of --repeats runs (the machine is shared: read the ratios); the
machine's load average is printed with the figures; `--quiet-load 0.5` first waits
(bench/quiet.py) until the 1-minute average is below 0.5.

    PYTHONPATH=$PWD /work/venvs/lead/bin/python bench/keyed.py --json   # with aniposelib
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
sys.path.insert(0, str(ROOT / "bench"))

import figures  # noqa: E402
import quiet  # noqa: E402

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


def _dlt_inputs(trace: Path) -> tuple[tuple[Camera, ...], np.ndarray, np.ndarray]:
    """The two-view rig with lens distortion, and every endpoint of the trace's links in
    both views (V, N, 2), all seen."""
    t = read_trace(trace)
    sk, _ = load_skeleton("humanoid17")
    rig = _rig()
    cams = tuple(Camera(c.name, c.K, c.R, c.t, c.size, np.array([-0.12, 0.05, 0.001, -0.001, 0.0]))
                 for c in rig.cameras)
    px = np.array([[key.segments[c.name][link] for key in t.keyframes.values()
                    for link in sk.links] for c in cams]).reshape(len(cams), -1, 2)
    return cams, px, np.ones(px.shape[:2], bool)


def dlt_rounds(trace: Path, rounds: int) -> dict[str, object]:
    """In this process: `rounds` timings of our calibrated DLT (undistort + linear
    triangulation) and of aniposelib's `CameraGroup.triangulate` on the same points,
    interleaved (ours, theirs, ours, ...) so that a burst of the neighbours' load falls on
    both; wall and CPU seconds of each (aniposelib runs on JAX, whose XLA runtime may use
    more than one thread: its CPU seconds can exceed its wall clock)."""
    cams, px, seen = _dlt_inputs(trace)
    calib = CameraRig("calibrated", cams, _rig().focal_point)
    out: dict[str, object] = {"points": px.shape[1]}
    try:
        from aniposelib.cameras import Camera as ACamera
        from aniposelib.cameras import CameraGroup
    except ImportError:
        group = None
    else:
        import cv2

        group = CameraGroup([ACamera(name=c.name, size=c.size, matrix=c.K, dist=c.dist,
                                     rvec=cv2.Rodrigues(c.R)[0].ravel(), tvec=c.t)
                             for c in cams])
        # JAX compiles once per batch shape (batches of up to 100,000 points): warm up on
        # the very points timed, or the first timed call pays the compile
        group.triangulate(px, undistort=True, progress=False)

    def ours() -> np.ndarray:
        return dlt(calib.cameras, undistort_pixels(calib.cameras, px, seen), seen)[0]

    def theirs() -> np.ndarray:
        return group.triangulate(px, undistort=True, progress=False)

    ours()  # warm: first-call allocations, OpenCV's lazy set-up
    sides = [("ours", ours)] + ([("theirs", theirs)] if group is not None else [])
    for name, _ in sides:
        out[f"{name}_wall"], out[f"{name}_cpu"] = [], []
    for _ in range(rounds):
        for name, fn in sides:
            t0, c0 = time.perf_counter(), time.process_time()
            fn()
            out[f"{name}_cpu"].append(time.process_time() - c0)
            out[f"{name}_wall"].append(time.perf_counter() - t0)
    if group is not None:
        out["max_diff_mm"] = float(np.nanmax(np.abs(ours() - theirs()))) * 1000.0
    return out


def dlt_points_per_s(trace: Path, rounds: int, processes: int) -> dict[str, object]:
    """Ours and aniposelib's points per second: the best of `rounds` interleaved timings
    in each of `processes` fresh processes (0: in this one), with the spread. Over three
    quiet runs aniposelib's own best-of-2 in one process moved 304k-464k points/s while
    ours held at ~425k, so the ratio's swings (0.92-1.39x) were theirs."""
    if processes <= 0:
        samples = [dlt_rounds(trace, rounds)]
    else:
        samples = []
        for _ in range(processes):
            proc = subprocess.run([sys.executable, __file__, "--dlt-child", str(trace),
                                   "--dlt-rounds", str(rounds)], capture_output=True,
                                  text=True, check=False)
            if proc.returncode != 0:
                raise SystemExit(f"DLT timing failed\n{proc.stderr[-2000:]}")
            samples.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    n = float(samples[0]["points"])
    out: dict[str, object] = {"dlt_points": n, "dlt_processes": len(samples),
                              "dlt_rounds": rounds}
    names = [("ours", "dlt"), ("theirs", "aniposelib")]
    if "theirs_wall" not in samples[0]:
        names = names[:1]
    for side, key in names:
        for clock, tag in (("wall", ""), ("cpu", "_cpu")):
            every = [t for s in samples for t in s[f"{side}_{clock}"]]
            out[f"{key}_points_per_s{tag}"] = n / min(every)
            out[f"{key}_points_per_s{tag}_median"] = n / float(np.median(every))
            out[f"{key}_points_per_s{tag}_processes"] = [n / min(s[f"{side}_{clock}"])
                                                         for s in samples]
    if len(names) == 1:
        return out
    for clock, tag in (("wall", ""), ("cpu", "_cpu")):
        out[f"dlt_vs_aniposelib{tag}"] = (out[f"dlt_points_per_s{tag}"]
                                          / out[f"aniposelib_points_per_s{tag}"])
        out[f"dlt_vs_aniposelib{tag}_processes"] = [
            a / b for a, b in zip(out[f"dlt_points_per_s{tag}_processes"],
                                  out[f"aniposelib_points_per_s{tag}_processes"], strict=True)]
        # each round's pair, taken back to back: the ratio least moved by the load drifting
        paired = [b / a for s in samples
                  for a, b in zip(s[f"ours_{clock}"], s[f"theirs_{clock}"], strict=True)]
        out[f"dlt_vs_aniposelib{tag}_paired_median"] = float(np.median(paired))
        out[f"dlt_vs_aniposelib{tag}_paired_range"] = [min(paired), max(paired)]
    out["aniposelib_cpu_per_wall"] = float(np.median(
        [c / w for s in samples for c, w in zip(s["theirs_cpu"], s["theirs_wall"], strict=True)]))
    out["dlt_max_diff_mm"] = max(s["max_diff_mm"] for s in samples)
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


def keyed_figures(args: argparse.Namespace, sizes: list[int], folder: Path,
                  res: dict[str, object]) -> None:
    """The graph against the raw functions per size, and the one-key edits, into res."""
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


def summarise(res: dict[str, object], sizes: list[int]) -> None:
    """The headline figures: the largest size's, and the growth exponents."""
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


def dlt_line(dl: dict[str, object]) -> str:
    line = (f"calibrated DLT: {dl['dlt_points_per_s']:,.0f} points/s (best of "
            f"{dl['dlt_rounds']} x {dl['dlt_processes']} processes; median "
            f"{dl['dlt_points_per_s_median']:,.0f}, CPU {dl['dlt_points_per_s_cpu']:,.0f})")
    if "aniposelib_points_per_s" not in dl:
        return line + " (aniposelib not installed)"
    procs = dl["dlt_vs_aniposelib_processes"]
    lo, hi = dl["dlt_vs_aniposelib_paired_range"]
    return (line + f", aniposelib {dl['aniposelib_points_per_s']:,.0f} points/s (median "
            f"{dl['aniposelib_points_per_s_median']:,.0f}, CPU "
            f"{dl['aniposelib_points_per_s_cpu']:,.0f}; its CPU s are "
            f"{dl['aniposelib_cpu_per_wall']:.2f}x its wall clock): ours "
            f"{dl['dlt_vs_aniposelib']:.2f}x (per process {min(procs):.2f}-{max(procs):.2f}; "
            f"back-to-back pairs median {dl['dlt_vs_aniposelib_paired_median']:.2f}, "
            f"{lo:.2f}-{hi:.2f}; CPU {dl['dlt_vs_aniposelib_cpu']:.2f}x), max diff "
            f"{dl['dlt_max_diff_mm']:.2g} mm")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--sizes", default="500,2000,10000")
    ap.add_argument("--edit-keys", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--dlt-rounds", type=int, default=5,
                    help="interleaved DLT timings (ours, aniposelib's) per process")
    ap.add_argument("--dlt-processes", type=int, default=3,
                    help="fresh processes for the DLT timings (0: this one)")
    ap.add_argument("--dlt-only", action="store_true",
                    help="only the DLT against aniposelib (on the largest size's trace)")
    ap.add_argument("--dlt-child", type=Path, help=argparse.SUPPRESS)
    quiet.add_arguments(ap)
    args = ap.parse_args(argv)
    if args.dlt_child:
        print(json.dumps(dlt_rounds(args.dlt_child, args.dlt_rounds)))
        return 0
    sizes = [int(s) for s in args.sizes.split(",")]
    res: dict[str, object] = quiet.settle(args)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        if not args.dlt_only:
            keyed_figures(args, sizes, folder, res)
        dl = dlt_points_per_s(repeated_trace(max(sizes), folder), args.dlt_rounds,
                              args.dlt_processes)
        res.update(dl)
        print(dlt_line(dl))
    if not args.dlt_only:
        summarise(res, sizes)
    res.update(quiet.finish())
    print(f"targets: graph >= 0.5 x raw, analytic >= 2,000 kf/s at 10,000 keys, engine <= 20 "
          f"us/key, one-key edit <= 10 ms, DLT >= aniposelib; load "
          f"{res['loadavg_start']:.2f} -> {res['loadavg_end']:.2f}")
    if args.json:
        print(figures.json_line(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
