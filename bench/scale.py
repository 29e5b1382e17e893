"""Scale: cost that grows linearly with the graph and with the clip (issue "scale" §1-2).

    python bench/scale.py [--json] [--nodes 1000,5000,20000] [--keys 1000,10000,100000]
                          [--graph-rounds 3] [--quiet-load 0.5 [--quiet-timeout 900]]

Graph: a chain of N `editing.exaggerate` nodes as a graph file: `check_s` (the `rotograph
check` command in this process, registry already loaded), `load_s`, `save_s`; and
`evaluate_s`, a chain of N engine test nodes (tests/engine_nodes.py `test.add`) evaluated
from scratch (the engine's own cost per node: the pack nodes need real inputs). Each is in
CPU seconds, the best of `*_repeats` runs: at least 5 a process, and >= 20,000 nodes a
process per size (the 1,000-node point is ~0.03 s), in `--graph-rounds` fresh processes
per size, sizes interleaved (1k, 5k, 20k, 1k, ...). Beside each: `*_wall_s` (best wall
clock), `*_median_s` (median), `*_gc_s` (the cyclic collector's seconds in the best run)
and `*_first_s`, the first run's wall clock in the first process: the single sample the
bench took before, kept to show what one sample gives. The save is also timed in its two
parts: `save_serialise_s` (building and dumping the document, CPU) and
`save_write_wall_s` (the atomic write: temp file, fsync, rename; a cost the disk sets).
`*_exponent` fits the best figures, `*_median_exponent` the medians,
`*_exponent_rounds` each round's own (the spread a single run would show).
`save_exponent` is the save without waiting on the disk (CPU), `save_wall_exponent` with
it (fsync included), `save_serialise_exponent` the document alone.

Clip: the sample two-view walk trace repeated to K keyframes (a trace file), then
stick_trace -> triangulate -> solve -> interpolate (one output frame per keyframe) ->
export_bvh, each size in two fresh processes: the seconds of the whole evaluation, and
(second run, under tracemalloc) the peak of memory allocated during it; the process's
peak resident memory (`resource` ru_maxrss) is printed too, and the evaluation's CPU
seconds and the cyclic collector's seconds (gc callbacks), and the resident peak while
each node ran (`solve_chain_<node>_rss_peak_mb_<K>`: a thread samples it every 5 ms, so the
node that sets the process's peak is named). `*_exponent`: the slope of
log(cost) against log(size) (1 = linear); `solve_chain_cpu_exponent` is that of the CPU
seconds, which the machine's other users move far less than the wall clock.
The machine is shared: its load average (1, 5, 15 min) is printed with the figures, at
the start and end and after each size; `--quiet-load 0.5` first waits (bench/quiet.py)
until the 1-minute average is below 0.5.

    nice -n 10 python bench/scale.py --json --memory-max 10000   # ~7 min quiet, ~4.5 GB
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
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

import figures  # noqa: E402
import quiet  # noqa: E402


def exponent(sizes: list[int], costs: list[float]) -> float:
    return float(np.polyfit(np.log(sizes), np.log(np.maximum(costs, 1e-9)), 1)[0])


def chain_document(n: int) -> dict:
    nodes = {f"n{i}": {"type": "editing.exaggerate", "params": {"factor": 1.0 + i % 3},
                       "pos": [i * 10.0, 0.0]} for i in range(n)}
    links = [[f"n{i - 1}.clip", f"n{i}.clip"] for i in range(1, n)]
    return {"format": "rotograph.graph", "version": 1, "nodes": nodes, "links": links}


def graph_costs(n: int, folder: Path) -> dict[str, float]:
    """check, load, save and evaluate of an n-node chain, in this process: each the best
    of `repeats(n)` runs (CPU seconds; the best run's wall clock beside it), as evaluation
    has been since bcbfccb. A single sample of a 0.03 s save moved its exponent by 0.07
    from run to run; the first run's wall clock, the figure of old, is kept as `*_first_s`."""
    from engine_nodes import registry

    from nodegraph import Graph
    from nodegraph.cli import main as cli
    from nodegraph.collector import collector_paused
    from nodegraph.document import document_text
    from nodegraph.fileio import atomic_write

    path = folder / f"chain{n}.graph.json"
    path.write_text(json.dumps(chain_document(n)))
    reps = repeats(n)

    def check() -> None:
        with contextlib.redirect_stdout(io.StringIO()):
            cli(["check", str(path)])

    out: dict[str, float] = {}
    out.update(_best("check", _runs(check, reps)))
    loaded: list = []  # the last load's graph, freed before the next load is timed
    out.update(_best("load", _runs(lambda: loaded.append(Graph.load(path)), reps,
                                   before=loaded.clear)))
    g = loaded[-1]
    target = folder / f"chain{n}.saved.graph.json"
    out.update(_best("save", _runs(lambda: g.save(target), reps)))
    # the save in its two parts: serialising (CPU only; the collector paused, as the save
    # has it) and the atomic write (temp file, fsync, rename: a fixed cost per save that
    # the disk, not the graph, sets, and which makes small graphs look slow)
    text: list[str] = []

    def serialise() -> None:
        with collector_paused():
            text[:] = [document_text(g)]

    out.update(_best("save_serialise", _runs(serialise, reps)))
    out.update(_best("save_write", _runs(lambda: atomic_write(target, text[0]), reps)))
    out["save_bytes"] = float(target.stat().st_size)
    # evaluation: a fresh chain each repeat (a second evaluate would be all cache hits),
    # built while `g` is still alive, as check's and load's objects are in a real session
    runs = []
    for _ in range(reps):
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
    out.update({"evaluate_s": best[0], "evaluate_wall_s": best[1], "evaluate_gc_s": best[2],
                "evaluate_median_s": cpus[len(cpus) // 2], "evaluate_repeats": len(runs),
                "evaluate_full_collections": max(r[3] for r in runs)})
    # check's CPU seconds under their old name (check_s is CPU seconds now, as evaluate's)
    out["check_cpu_s"] = out["check_s"]
    return out


def _runs(fn, reps: int, before=None) -> list[tuple[float, float, float]]:
    """(CPU s, wall s, cyclic collector s) of each of `reps` calls of fn (`before`, untimed,
    ahead of each)."""
    runs = []
    for _ in range(reps):
        if before is not None:
            before()
        gc_time = _gc_timer()
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        runs.append((time.process_time() - c0, time.perf_counter() - t0, gc_time["seconds"]))
        _gc_timer_stop(gc_time)
    return runs


def _best(name: str, runs: list[tuple[float, float, float]]) -> dict[str, float]:
    best = min(runs)
    cpus = sorted(r[0] for r in runs)
    return {f"{name}_s": best[0], f"{name}_wall_s": min(r[1] for r in runs),
            f"{name}_gc_s": best[2], f"{name}_median_s": cpus[len(cpus) // 2],
            f"{name}_first_s": runs[0][1], f"{name}_repeats": float(len(runs))}


def repeats(n: int) -> int:
    """Repeats of each operation at n nodes: at least 5, and enough that every size
    handles >= 20,000 nodes in all (a 1,000-node chain's evaluation or save takes ~0.03 s,
    where one scheduler tick or a neighbour's burst is a tenth of the figure)."""
    return max(5, -(-20_000 // n))


def graph_child(n: int, folder: Path) -> dict[str, float]:
    """One size of the graph figures in this (fresh) process, after a 50-node warm-up
    (registry, imports): a slow process is one sample of several, not the figure."""
    graph_costs(50, folder)
    return graph_costs(n, folder)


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
    resident = ResidentByNode()
    t0, c0 = time.perf_counter(), time.process_time()
    with resident:
        g.evaluate(progress=resident.progress)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    traced = tracemalloc.get_traced_memory()[1] / 2**20 if memory else 0.0
    out = {"seconds": seconds, "cpu_seconds": cpu, "gc_seconds": gc_time["seconds"],
           "gc_full_collections": gc_time["full"],
           "peak_mb": traced, "rss_peak_mb": _rss_mb(), "base_mb": base_rss,
           "trace_mb": trace.stat().st_size / 2**20,
           "bvh_mb": (g.out_dir / "clip.bvh").stat().st_size / 2**20,
           # the written file's digest: two versions of the code compared on the same clip
           "bvh_sha256": hashlib.sha256((g.out_dir / "clip.bvh").read_bytes()).hexdigest()}
    out.update({f"{n}_rss_mb": mb for n, mb in resident.peaks.items()})
    out.update({f"{n}_s": s["seconds"] for n, s in g.stats.items()})
    out.update({f"{n}_cpu_s": s.get("cpu_seconds", 0.0) for n, s in g.stats.items()})
    if g.errors:
        out["errors"] = {n: f.message for n, f in g.errors.items()}
    return out


class ResidentByNode:
    """The process's resident memory, sampled every 5 ms by a thread while an evaluation
    runs: the peak while each node ran (`peaks`, MB, by node id; the engine's progress
    callback says which node runs). Where a long clip's peak RSS is made."""

    def __init__(self) -> None:
        import threading

        self.peaks: dict[str, float] = {}
        self.node = ""
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._page = os.sysconf("SC_PAGE_SIZE") / 2**20

    def progress(self, node: str, done: int, total: int, message: str) -> None:
        if not node:  # the engine's own call before each node names it in `message`
            self._note()
            self.node = message

    def _note(self) -> None:
        with open("/proc/self/statm") as f:
            mb = int(f.read().split()[1]) * self._page
        if self.node and mb > self.peaks.get(self.node, 0.0):
            self.peaks[self.node] = mb

    def _sample(self) -> None:
        while not self._stop.wait(0.005):
            self._note()

    def __enter__(self) -> ResidentByNode:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self._note()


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


GRAPH_OPS = ("check", "load", "save", "save_serialise", "save_write")


def graph_figures(nodes: list[int], rounds: int, folder: Path) -> dict[str, object]:
    """The graph figures over `rounds` fresh processes per size, sizes interleaved (1k,
    5k, 20k, 1k, ...): each figure the best over every run of every round, the medians'
    median, and each round's own exponent (`*_exponent_rounds`) to show the spread."""
    per: dict[int, list[dict]] = {n: [] for n in nodes}
    for r in range(rounds):
        for n in nodes:
            proc = subprocess.run([sys.executable, __file__, "--graph-child", str(n),
                                   "--folder", str(folder)], capture_output=True, text=True,
                                  check=False)
            if proc.returncode != 0:
                raise SystemExit(f"{n} nodes: failed\n{proc.stderr[-2000:]}")
            c = json.loads(proc.stdout.strip().splitlines()[-1])
            c["loadavg"] = os.getloadavg()[0]
            per[n].append(c)
            print(f"  round {r + 1}, {n:6d} nodes: check {c['check_s']:.3f} / load "
                  f"{c['load_s']:.3f} / save {c['save_s']:.3f} (serialise "
                  f"{c['save_serialise_s']:.3f}, write {c['save_write_wall_s'] * 1e3:.1f} ms "
                  f"wall) / evaluate {c['evaluate_s']:.3f} CPU s; load {c['loadavg']:.2f}",
                  flush=True)
    res: dict[str, object] = {}
    best: dict[int, dict[str, float]] = {}
    for n, cs in per.items():
        b = best[n] = {}
        for op in (*GRAPH_OPS, "evaluate"):
            top = min(cs, key=lambda c: c[f"{op}_s"])
            b[f"{op}_s"] = top[f"{op}_s"]
            b[f"{op}_gc_s"] = top[f"{op}_gc_s"]
            b[f"{op}_wall_s"] = min(c[f"{op}_wall_s"] for c in cs)
            b[f"{op}_median_s"] = float(np.median([c[f"{op}_median_s"] for c in cs]))
            if op != "evaluate":
                b[f"{op}_first_s"] = cs[0][f"{op}_first_s"]  # one sample, the old figure
            b[f"{op}_repeats"] = float(sum(c[f"{op}_repeats"] for c in cs))
        b["check_cpu_s"] = b["check_s"]
        b["evaluate_full_collections"] = max(c["evaluate_full_collections"] for c in cs)
        b["save_bytes"] = cs[0]["save_bytes"]
        b["graph_load_min"] = min(c["loadavg"] for c in cs)
        b["graph_load_max"] = max(c["loadavg"] for c in cs)
        res.update({f"{name}_{n}": v for name, v in b.items()})
        print(f"{n:6d} nodes, best of {rounds} processes (CPU s): check {b['check_s']:.3f}, "
              f"load {b['load_s']:.3f}, save {b['save_s']:.3f} (wall {b['save_wall_s']:.3f}; "
              f"serialise {b['save_serialise_s']:.3f}, write {b['save_write_wall_s'] * 1e3:.1f}"
              f" ms wall), evaluate {b['evaluate_s']:.3f} (median {b['evaluate_median_s']:.3f},"
              f" GC {b['evaluate_gc_s']:.3f}); {b['save_repeats'] / rounds:.0f} repeats a "
              f"process; the first single sample (the old figure): check "
              f"{b['check_first_s']:.3f}, load {b['load_first_s']:.3f}, save "
              f"{b['save_first_s']:.3f} s", flush=True)
    fits = [f"{op}_{kind}" for op in GRAPH_OPS for kind in ("s", "wall_s", "median_s", "first_s")]
    fits += ["evaluate_s", "evaluate_median_s", "evaluate_wall_s"]
    for name in fits:
        key = name[:-2] + "_exponent" if name.endswith("_s") else name
        res[key] = exponent(nodes, [best[n][name] for n in nodes])
        if not name.endswith("first_s"):
            res[key + "_rounds"] = [exponent(nodes, [per[n][r][name] for n in nodes])
                                    for r in range(rounds)]
    res["check_cpu_exponent"] = res["check_exponent"]
    big = max(nodes)
    for name in ("check_s", "check_cpu_s", "check_gc_s", "check_wall_s", "evaluate_s"):
        res[name] = best[big][name]
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--nodes", default="1000,5000,20000")
    ap.add_argument("--keys", default="1000,10000,100000")
    ap.add_argument("--graph-rounds", type=int, default=3,
                    help="fresh processes per graph size, sizes interleaved (best of all)")
    ap.add_argument("--clip-child", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--graph-child", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--folder", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--memory", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--memory-max", type=int, default=10**9,
                    help="tracemalloc runs only up to this many keyframes (they double the time)")
    quiet.add_arguments(ap)
    args = ap.parse_args(argv)
    if args.clip_child:
        print(json.dumps(clip_child(args.clip_child, args.folder, args.memory)))
        return 0
    if args.graph_child:
        print(json.dumps(graph_child(args.graph_child, args.folder)))
        return 0
    res: dict[str, object] = quiet.settle(args)
    nodes = [int(x) for x in args.nodes.split(",") if x]
    keys = [int(x) for x in args.keys.split(",") if x]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        if nodes:
            res.update(graph_figures(nodes, args.graph_rounds, folder))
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
            for name in ("seconds", "cpu_seconds", "gc_seconds", "peak_mb", "rss_peak_mb",
                         "bvh_sha256"):
                res[f"solve_chain_{name}_{k}"] = c[name]
            res[f"solve_chain_load_{k}"] = os.getloadavg()[0]
            nodes_s = ", ".join(f"{n} {c[f'{n}_s']:.2f} ({c.get(f'{n}_cpu_s', 0.0):.2f} CPU)"
                                for n in ("trace", "tri", "solve", "interp", "bvh"))
            for n in ("trace", "tri", "solve", "interp", "bvh"):
                res[f"solve_chain_{n}_cpu_seconds_{k}"] = c.get(f"{n}_cpu_s", 0.0)
                res[f"solve_chain_{n}_rss_peak_mb_{k}"] = c.get(f"{n}_rss_mb", 0.0)
            rss_s = ", ".join(f"{n} {c.get(f'{n}_rss_mb', 0.0):.0f}"
                              for n in ("trace", "tri", "solve", "interp", "bvh"))
            print(f"{k:7d} keyframes: {c['seconds']:.1f} s, {c['cpu_seconds']:.1f} CPU s, GC "
                  f"{c['gc_seconds']:.2f} s ({c['gc_full_collections']} full), load "
                  f"{res[f'solve_chain_load_{k}']:.2f}; per node s: {nodes_s}; peak allocated "
                  + (f"{c['peak_mb']:.0f} MB" if c["peak_mb"] is not None else "(not run)")
                  + " (tracemalloc), process peak RSS "
                  f"{c['rss_peak_mb']:.0f} MB of which {c['base_mb']:.0f} MB imports (trace "
                  f"file {c['trace_mb']:.0f} MB, BVH {c['bvh_mb']:.0f} MB); resident peak "
                  f"while each node ran, MB: {rss_s}"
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
    res.update(quiet.finish())
    print("targets: check <= 3 s at 20,000 nodes; every exponent <= 1.1; load "
          f"{res['loadavg_start']:.2f} -> {res['loadavg_end']:.2f}")
    for name in ("check_exponent", "check_wall_exponent", "check_first_exponent",
                 "load_exponent", "load_wall_exponent", "load_first_exponent",
                 "save_exponent", "save_wall_exponent", "save_first_exponent",
                 "save_serialise_exponent", "save_write_wall_exponent",
                 "evaluate_exponent", "evaluate_median_exponent",
                 "solve_chain_exponent", "solve_chain_cpu_exponent", "memory_exponent",
                 "rss_exponent"):
        if name in res:
            spread = res.get(name.replace("_exponent", "_exponent_rounds"))
            print(f"{name:24s} {res[name]:.2f}" + (
                f"  (rounds {min(spread):.2f}-{max(spread):.2f})" if spread else ""))
    if args.json:
        print(figures.json_line(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
