"""Scale: cost that grows linearly with the graph and with the clip (issue "scale" §1-2).

    python bench/scale.py [--json] [--nodes 1000,5000,20000] [--keys 1000,10000,100000]

Graph: a chain of N `editing.exaggerate` nodes as a graph file: `check_s` (the `rotograph
check` command in this process, registry already loaded; `check_cpu_s` its CPU seconds,
`check_gc_s` the cyclic collector's seconds within it), `load_s`, `save_s`; and
`evaluate_s`, a chain of N engine test nodes (tests/engine_nodes.py `test.add`) evaluated
from scratch (the engine's own cost per node: the pack nodes need real inputs), in CPU
seconds, the best of `evaluate_repeats` fresh chains (at least 5, and >= 20,000 nodes
evaluated per size: the 1,000-node point is ~0.03 s); `evaluate_median_s` the median of
them, `evaluate_wall_s` and `evaluate_gc_s` the best run's wall clock and collector time.
`evaluate_exponent` fits the best, `evaluate_median_exponent` the medians.

Clip: the sample two-view walk trace repeated to K keyframes (a trace file), then
stick_trace -> triangulate -> solve -> interpolate (one output frame per keyframe) ->
export_bvh, each size in two fresh processes: the seconds of the whole evaluation, and
(second run, under tracemalloc) the peak of memory allocated during it; the process's
peak resident memory (`resource` ru_maxrss) is printed too, and the evaluation's CPU
seconds and the cyclic collector's seconds (gc callbacks). `*_exponent`: the slope of
log(cost) against log(size) (1 = linear); `solve_chain_cpu_exponent` is that of the CPU
seconds, which the machine's other users move far less than the wall clock.
The machine is shared: its load average is printed with the figures.

    nice -n 10 python bench/scale.py --json --memory-max 10000   # ~5 min quiet, ~4.5 GB
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "bench"))


def exponent(sizes: list[int], costs: list[float]) -> float:
    return float(np.polyfit(np.log(sizes), np.log(np.maximum(costs, 1e-9)), 1)[0])


def chain_document(n: int) -> dict:
    nodes = {f"n{i}": {"type": "editing.exaggerate", "params": {"factor": 1.0 + i % 3},
                       "pos": [i * 10.0, 0.0]} for i in range(n)}
    links = [[f"n{i - 1}.clip", f"n{i}.clip"] for i in range(1, n)]
    return {"format": "rotograph.graph", "version": 1, "nodes": nodes, "links": links}


def graph_costs(n: int, folder: Path) -> dict[str, float]:
    from engine_nodes import registry

    from nodegraph import Graph
    from nodegraph.cli import main as cli

    path = folder / f"chain{n}.graph.json"
    path.write_text(json.dumps(chain_document(n)))
    gc_time = _gc_timer()
    t0, c0 = time.perf_counter(), time.process_time()
    with contextlib.redirect_stdout(io.StringIO()):
        cli(["check", str(path)])
    check, check_cpu = time.perf_counter() - t0, time.process_time() - c0
    _gc_timer_stop(gc_time)
    t0 = time.perf_counter()
    g = Graph.load(path)
    load = time.perf_counter() - t0
    t0 = time.perf_counter()
    g.save(folder / f"chain{n}.saved.graph.json")
    save = time.perf_counter() - t0
    # evaluation: a fresh chain each repeat (a second evaluate would be all cache hits),
    # built while `g` is still alive, as check's and load's objects are in a real session
    runs = []
    for _ in range(evaluate_repeats(n)):
        e = Graph(registry())
        e.add_node("test.const", "n0", {"value": 1.0})
        for i in range(1, n):
            e.add_node("test.add", f"n{i}", {"offset": 1.0})
            e.connect(f"n{i - 1}.out", f"n{i}.a")
        gc_time = _gc_timer()
        t0, c0 = time.perf_counter(), time.process_time()
        e.evaluate()
        runs.append((time.process_time() - c0, time.perf_counter() - t0, gc_time["seconds"],
                     gc_time["full"]))
        _gc_timer_stop(gc_time)
        del e
    best = min(runs)
    cpus = sorted(r[0] for r in runs)
    # check's CPU seconds (the neighbours hardly move them) and the cyclic collector's
    # seconds within it (nodegraph.collector pauses it over load and check)
    return {"check_s": check, "check_cpu_s": check_cpu, "check_gc_s": gc_time["seconds"],
            "load_s": load, "save_s": save,
            "evaluate_s": best[0], "evaluate_wall_s": best[1], "evaluate_gc_s": best[2],
            "evaluate_median_s": cpus[len(cpus) // 2], "evaluate_repeats": len(runs),
            "evaluate_full_collections": max(r[3] for r in runs)}


def evaluate_repeats(n: int) -> int:
    """Repeats of the evaluation at n nodes: at least 5, and enough that every size
    evaluates >= 20,000 nodes in all (a 1,000-node chain takes ~0.03 s, where one
    scheduler tick or a neighbour's burst is a tenth of the figure)."""
    return max(5, -(-20_000 // n))


def clip_child(k: int, folder: Path, memory: bool) -> dict[str, float]:
    """One size of the clip chain, in this (fresh) process; with `memory`, under
    tracemalloc (Python and numpy allocations; slower, so timed in another run)."""
    import tracemalloc

    import keyed as kb

    from nodegraph import Graph
    from nodegraph.registry import default_registry

    default_registry()
    base_rss = _rss_mb()
    if memory:
        tracemalloc.start()
    trace = kb.repeated_trace(k, folder)
    g = Graph(default_registry(), base_dir=folder)
    g.out_dir = folder / f"out{k}"
    g.add_node("rotoscope.stick_trace", "trace", {"file": str(trace)})
    g.add_node("rotoscope.skeleton", "figure", {"source": "humanoid17"})
    g.add_node("rotoscope.camera_rig", "cameras", kb.RIG)
    g.add_node("rotoscope.triangulate", "tri")
    g.add_node("rotoscope.solve", "solve", {"aim": "tip"})
    # keys 5 frames apart at 24 fps: 4.8 fps gives one output frame per keyframe
    g.add_node("editing.interpolate", "interp", {"source_fps": 24.0, "fps": 4.8})
    g.add_node("output.export_bvh", "bvh", {"filename": "clip.bvh", "overwrite": True})
    for a, b in [("trace.trace", "tri.trace"), ("cameras.rig", "tri.rig"),
                 ("figure.skeleton", "tri.skeleton"), ("tri.segments", "solve.segments"),
                 ("figure.skeleton", "solve.skeleton"), ("solve.poses", "interp.poses"),
                 ("interp.clip", "bvh.clip")]:
        g.connect(a, b)
    gc_time = _gc_timer()
    t0, c0 = time.perf_counter(), time.process_time()
    g.evaluate()
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    traced = tracemalloc.get_traced_memory()[1] / 2**20 if memory else 0.0
    out = {"seconds": seconds, "cpu_seconds": cpu, "gc_seconds": gc_time["seconds"],
           "gc_full_collections": gc_time["full"],
           "peak_mb": traced, "rss_peak_mb": _rss_mb(), "base_mb": base_rss,
           "trace_mb": trace.stat().st_size / 2**20,
           "bvh_mb": (g.out_dir / "clip.bvh").stat().st_size / 2**20}
    out.update({f"{n}_s": s["seconds"] for n, s in g.stats.items()})
    out.update({f"{n}_cpu_s": s.get("cpu_seconds", 0.0) for n, s in g.stats.items()})
    if g.errors:
        out["errors"] = {n: f.message for n, f in g.errors.items()}
    return out


def _gc_timer() -> dict[str, float]:
    """Seconds the cyclic collector runs from now on (a suspect for superlinear time on a
    big heap: each full collection walks every live object)."""
    import gc

    acc = {"seconds": 0.0, "full": 0, "t0": 0.0}

    def cb(phase: str, info: dict) -> None:
        if phase == "start":
            acc["t0"] = time.perf_counter()
        else:
            acc["seconds"] += time.perf_counter() - acc["t0"]
            acc["full"] += info["generation"] == 2

    gc.callbacks.append(cb)
    acc["cb"] = cb
    return acc


def _gc_timer_stop(acc: dict) -> None:
    import gc

    gc.callbacks.remove(acc.pop("cb"))


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # kB on Linux


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--nodes", default="1000,5000,20000")
    ap.add_argument("--keys", default="1000,10000,100000")
    ap.add_argument("--clip-child", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--folder", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--memory", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--memory-max", type=int, default=10**9,
                    help="tracemalloc runs only up to this many keyframes (they double the time)")
    args = ap.parse_args(argv)
    if args.clip_child:
        print(json.dumps(clip_child(args.clip_child, args.folder, args.memory)))
        return 0
    res: dict[str, object] = {"loadavg_start": os.getloadavg()[0]}
    nodes = [int(x) for x in args.nodes.split(",") if x]
    keys = [int(x) for x in args.keys.split(",") if x]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        if nodes:
            graph_costs(50, folder)  # warm: registry, imports
            per = {n: graph_costs(n, folder) for n in nodes}
            for n, c in per.items():
                for name, v in c.items():
                    res[f"{name}_{n}"] = v
                print(f"{n:6d} nodes: check {c['check_s']:.2f} s ({c['check_cpu_s']:.2f} CPU, "
                      f"GC {c['check_gc_s']:.2f}), load {c['load_s']:.2f} s, "
                      f"save {c['save_s']:.2f} s, evaluate {c['evaluate_s']:.3f} CPU s "
                      f"(best of {c['evaluate_repeats']:.0f}; median {c['evaluate_median_s']:.3f}, "
                      f"GC {c['evaluate_gc_s']:.3f}, wall {c['evaluate_wall_s']:.3f})",
                      flush=True)
            for name in ("check_s", "check_cpu_s", "load_s", "save_s", "evaluate_s",
                         "evaluate_median_s"):
                costs = [per[n][name] for n in nodes]
                res[name.replace("_s", "_exponent")] = exponent(nodes, costs)
            res["check_s"] = per[max(nodes)]["check_s"]
            res["check_cpu_s"] = per[max(nodes)]["check_cpu_s"]
            res["check_gc_s"] = per[max(nodes)]["check_gc_s"]
            res["evaluate_s"] = per[max(nodes)]["evaluate_s"]
        clip: dict[int, dict] = {}
        for k in keys:
            runs = []
            for memory in (False, True) if k <= args.memory_max else (False,):
                proc = subprocess.run([sys.executable, __file__, "--clip-child", str(k),
                                       "--folder", str(folder)] + ["--memory"] * memory,
                                      capture_output=True, text=True, check=False)
                if proc.returncode != 0:
                    print(f"{k} keyframes: failed\n{proc.stderr[-2000:]}")
                    break
                runs.append(json.loads(proc.stdout.strip().splitlines()[-1]))
            if not runs or (len(runs) < 2 and k <= args.memory_max):
                break
            c = clip[k] = dict(runs[0], peak_mb=runs[-1]["peak_mb"] if k <= args.memory_max
                               else None)
            for name in ("seconds", "cpu_seconds", "gc_seconds", "peak_mb", "rss_peak_mb"):
                res[f"solve_chain_{name}_{k}"] = c[name]
            res[f"solve_chain_load_{k}"] = os.getloadavg()[0]
            nodes_s = ", ".join(f"{n} {c[f'{n}_s']:.2f} ({c.get(f'{n}_cpu_s', 0.0):.2f} CPU)"
                                for n in ("trace", "tri", "solve", "interp", "bvh"))
            for n in ("trace", "tri", "solve", "interp", "bvh"):
                res[f"solve_chain_{n}_cpu_seconds_{k}"] = c.get(f"{n}_cpu_s", 0.0)
            print(f"{k:7d} keyframes: {c['seconds']:.1f} s, {c['cpu_seconds']:.1f} CPU s, GC "
                  f"{c['gc_seconds']:.2f} s ({c['gc_full_collections']} full), load "
                  f"{res[f'solve_chain_load_{k}']:.2f}; per node s: {nodes_s}; peak allocated "
                  + (f"{c['peak_mb']:.0f} MB" if c["peak_mb"] is not None else "(not run)")
                  + " (tracemalloc), process peak RSS "
                  f"{c['rss_peak_mb']:.0f} MB of which {c['base_mb']:.0f} MB imports (trace "
                  f"file {c['trace_mb']:.0f} MB, BVH {c['bvh_mb']:.0f} MB)"
                  + (f" errors {c['errors']}" if c.get("errors") else ""), flush=True)
        if len(clip) >= 2:
            ks = sorted(clip)
            res["solve_chain_exponent"] = exponent(ks, [clip[k]["seconds"] for k in ks])
            # the same on CPU seconds, which the machine's other users hardly move
            res["solve_chain_cpu_exponent"] = exponent(ks, [clip[k]["cpu_seconds"] for k in ks])
            mk = [k for k in ks if clip[k]["peak_mb"] is not None]
            if len(mk) >= 2:
                res["memory_exponent"] = exponent(mk, [clip[k]["peak_mb"] for k in mk])
            rk = [k for k in ks if clip[k]["rss_peak_mb"] > clip[k]["base_mb"] + 1]
            if len(rk) >= 2:  # resident growth over the imports, where it shows at all
                res["rss_exponent"] = exponent(rk, [clip[k]["rss_peak_mb"] - clip[k]["base_mb"]
                                                    for k in rk])
    res["loadavg_end"] = os.getloadavg()[0]
    print("targets: check <= 3 s at 20,000 nodes; every exponent <= 1.1; load "
          f"{res['loadavg_start']:.2f} -> {res['loadavg_end']:.2f}")
    for name in ("check_exponent", "check_cpu_exponent", "load_exponent", "save_exponent",
                 "evaluate_exponent", "evaluate_median_exponent",
                 "solve_chain_exponent", "solve_chain_cpu_exponent", "memory_exponent",
                 "rss_exponent"):
        if name in res:
            print(f"{name:22s} {res[name]:.2f}")
    if args.json:
        print(json.dumps({k: (round(v, 6) if isinstance(v, float) else v)
                          for k, v in res.items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
