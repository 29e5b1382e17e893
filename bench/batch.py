"""Batch benchmark on the walk-cycle template: shots per minute on 1 and 2 Dask workers
with their parallel efficiency, the store-served re-runs against computing fresh, per-task
overhead against a plain in-process `rotograph run` loop; and splitting the two-view
template's keyed region (triangulate -> solve -> bounding-volume scale) of one long clip
across 2 workers.

    nice -n 10 python bench/batch.py --json        # ~3-4 min; --no-walk / --no-long;
    #   --quiet-load 0.5 waits for a quiet machine before the 12 shots and before the split

Every figure comes with the machine's load (`/proc/loadavg`, 1-minute) read just before
it (and `*_end` after): on a shared machine wall-time speed-ups say more about the
neighbours than about the batch. So each also has a CPU-time form that is much less
load-sensitive: parallel efficiency = summed task CPU seconds / (wall seconds x workers)
— 1.0 when every worker computed all the time, lower when workers waited (for a core, the
scheduler, serial work); `speedup_2_over_1_cpu_model` (one worker's CPU seconds over the
busiest of two workers'); `chunk_speedup_cpu_model` (the whole shot's CPU over the split
shot's serial CPU plus its longer chunk's, the chunk task's after the side nodes when they
ran ahead on its worker: `critical_path`), and `chunk_speedup_cpu_model_sequential`, the
same model from the shot whole and split in this one process, its chunk and writers' tasks
run in turn (no part slowed by another running beside it). Where the time goes: task CPU
per shot, the store's share of it (encode, write, read, decode, check), this process's CPU
(client and LocalCluster scheduler: on 2 cores it is taken from the workers), the 12-shot
batch's timeline from Dask's task stream (`timeline_N_workers`: before the first task,
after the last, gaps between tasks, the idle tail, the workers' CPU outside tasks), and for
the split shot its serial phases (upstream, prime, after) against the parallel ones (own
chunk, wait). The 12-shot batch runs `--walk-rounds` times alternating 1 and 2 workers on
fresh worker processes; its flat figures are each worker count's median round.

Every walk shot gets the same small preview (`--set preview.width=96 ...`, as in
tests/test_batch_templates.py) so the MP4 encoder does not dominate; shots differ in
path.points, timing.preset and output names, and each has its own hip_sway.factor, so no
two shots are the same work (shots with the same path share their upstream through the
store, as a farm's would). The long clip is the sample walk traced every 5th frame for
`--long-seconds` (one or more lengths: 20 s = 476 keys, 84 s = 2,016 keys by default) and
in-betweened to every frame; the first length's figures have the issue's names, and
`long_clips` lists every length's summary (keys, wall and CPU-model speed-ups, bound,
the whole shot's CPU by node). `refine_clips` gives the same for the clip with a
constrained refine per keyframe window added to the region (`--refine-seconds`, once):
a region that is most of the shot, where a split pays."""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # as Dask's workers do: one BLAS thread per process

import argparse  # noqa: E402
import json  # noqa: E402
import shutil  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from shots_csv import write_shots  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import quiet  # noqa: E402

from nodegraph import Graph  # noqa: E402
from nodegraph.batch.runner import BatchOptions, BatchReport, run_batch, start_client  # noqa: E402
from nodegraph.cli import apply_sets  # noqa: E402

GRAPHS = Path(__file__).resolve().parents[1] / "graphs"
WALK = GRAPHS / "walk_cycle.graph.json"
TWO_VIEW = GRAPHS / "two_view_capture.graph.json"
COMMON = ["preview.width=96", "preview.height=72", "preview.every=4"]
LONG_SETS = ["preview.view=orbit", "preview.width=96", "preview.height=72", "preview.every=24"]
VARIANTS = [{}, {"path.points": "[[0, 0], [0, 3], [2, 5]]", "hip_sway.factor": "1.0"},
            {"timing.preset": "floating", "bvh.filename": "float.bvh"},
            {"hip_sway.factor": "2.2", "timing.preset": "slow_in_out"},
            {"path.points": "[[0, 0], [1, 2], [0, 4]]", "bvh.filename": "curve.bvh"},
            {"timing.amount": "0.8", "hip_sway.factor": "1.3"}]


def walk_shots(n: int) -> dict[str, dict[str, str]]:
    return {f"w{i}": {**VARIANTS[i % len(VARIANTS)], "hip_sway.factor": f"{0.8 + 0.1 * i:.2f}"}
            for i in range(n)}


def load() -> float:
    """The 1-minute load average, from /proc/loadavg."""
    return round(os.getloadavg()[0], 2)


def task_cpu(report: BatchReport) -> float:
    """CPU seconds the batch's tasks spent (shots and their chunk tasks; the chunk a shot's
    task computes itself is within its own cpu_seconds)."""
    return sum(o.result.get("cpu_seconds", 0.0) + o.result.get("chunk_task_cpu_seconds", 0.0)
               + o.result.get("sink_task_cpu_seconds", 0.0) for o in report.outcomes)


def store_cpu(report: BatchReport) -> float:
    """CPU seconds the tasks spent in the result store (encode, write, read, decode, check)."""
    return sum(sum(o.result.get("store_cpu_seconds", {}).values())
               + sum(o.result.get("chunk_store_cpu_seconds", [])[1:])
               + o.result.get("sink_store_cpu_seconds", 0.0) for o in report.outcomes)


def busiest_worker_cpu(report: BatchReport) -> float:
    """CPU seconds of the worker that computed most: on an idle machine (a core per worker)
    the batch's wall time is about this plus scheduling."""
    per: dict[int, float] = {}
    for o in report.outcomes:
        w = o.result.get("worker", 0)
        per[w] = per.get(w, 0.0) + o.result.get("cpu_seconds", 0.0)
    return max(per.values(), default=0.0)


def worker_busy(report: BatchReport, wall: float, n: int) -> tuple[float, float]:
    """(summed task wall seconds / (wall x workers), the busiest worker's share of the wall):
    the first below the CPU efficiency's partner says tasks waited for a core; the gap
    between the busiest worker and the wall is scheduling, the client and stragglers."""
    per: dict[int, float] = {}
    for o in report.outcomes:
        w = o.result.get("worker", 0)
        per[w] = per.get(w, 0.0) + o.result.get("seconds", 0.0)
    return sum(per.values()) / (wall * n), max(per.values(), default=0.0) / wall


def in_process_loop(shots: dict[str, dict[str, str]], out: Path) -> float:
    """The baseline: what `rotograph run --set ... --out` does per shot, in one process."""
    Graph.load(WALK)  # the registry import is not per-shot work
    t0 = time.perf_counter()
    for name, o in shots.items():
        g = Graph.load(WALK)
        apply_sets(g, [*COMMON, *(f"{k}={v}" for k, v in o.items())])
        g.out_dir = out / name
        g.evaluate()
    return time.perf_counter() - t0


def timed(client: Any, **kw: Any) -> tuple[float, BatchReport]:
    opts = BatchOptions(progress=False, **kw)
    t0, c0 = time.perf_counter(), time.process_time()
    report = run_batch(opts, client=client)
    if report.failed:
        raise SystemExit(f"batch failed: {report.failed[0].errors}")
    # This process is the client and (LocalCluster) the scheduler: on a 2-core machine its
    # CPU time is taken from the workers'.
    report.client_cpu = time.process_time() - c0  # type: ignore[attr-defined]
    return time.perf_counter() - t0, report


def cluster(n: int) -> tuple[Any, Any]:
    """(cluster, client): the local cluster `rotograph batch --workers n` starts (its
    workers' preload included: the registry and the C heap they run with)."""
    client, c = start_client(n, None)
    return c, client


def long_trace(seconds: float, out: Path) -> Path:
    from nodes.anim.trace import write_trace
    from nodes.rotoscope.sample_footage import repeated_walk_trace

    data = GRAPHS / "data"
    sources = {"front": str(data / "walk_front.mp4"), "side": str(data / "walk_side.mp4")}
    write_trace(repeated_walk_trace(seconds, sources), out)
    return out


def loop_10m() -> float:
    """The session notes' machine-speed probe: a 10M-step list loop's CPU seconds (the
    same form every session quotes beside its figures)."""
    t = time.process_time()
    [0 for _ in range(10**7)]
    return round(time.process_time() - t, 3)


def _own_cpu() -> float:
    """This process's CPU seconds (all its threads: run on a worker by `client.run`)."""
    return time.process_time()


def batch_timeline(stream: list[dict[str, Any]], t0: float, t1: float,
                   report: BatchReport, cpu0: dict[str, float], cpu1: dict[str, float]
                   ) -> dict[str, Any]:
    """Where a batch's wall time went, from Dask's task stream (wall-clock stamps of each
    task's compute on its worker) and the worker processes' CPU: `before_first_task` (this
    process reading the shots and building their payloads, submitting, the scheduler's
    first assignment), `after_last_task` (the last result back, the manifest, the store's
    size check), `gaps` (summed time a worker sat between two of its tasks: the scheduler's
    round trip), `tail` (summed time a worker sat idle at the end while another still
    ran: the shots' unequal costs), `worker_overhead_cpu` (the workers' CPU outside their
    tasks' own: Dask's event loop, heartbeats, monitors, results going back)."""
    per: dict[str, list[tuple[float, float]]] = {}
    for t in stream:
        if not str(t.get("key", "")).startswith("rotograph-"):
            continue
        for ss in t.get("startstops", ()):
            if ss.get("action") == "compute":
                per.setdefault(t["worker"], []).append((ss["start"], ss["stop"]))
    if not per:
        return {}
    first = min(s for v in per.values() for s, _ in v)
    last = max(e for v in per.values() for _, e in v)
    gaps = tail = 0.0
    for v in per.values():
        v.sort()
        gaps += sum(max(0.0, b[0] - a[1]) for a, b in zip(v, v[1:], strict=False))
        tail += last - v[-1][1]
    if len(per) < len(cpu0):  # a worker that never ran a task idled the whole span
        tail += (len(cpu0) - len(per)) * (last - first)
    worker_cpu = sum(cpu1[w] - cpu0[w] for w in cpu0)
    return {"before_first_task_seconds": round(first - t0, 3),
            "after_last_task_seconds": round(t1 - last, 3),
            "task_span_seconds": round(last - first, 3),
            "gaps_seconds": round(gaps, 3), "tail_seconds": round(tail, 3),
            "worker_process_cpu_seconds": round(worker_cpu, 3),
            "worker_overhead_cpu_seconds": round(worker_cpu - task_cpu(report), 3)}


def walk_round(client: Any, root: Path, csv_path: Path, warm_csv: Path, n: int, tag: str
               ) -> tuple[float, BatchReport, dict[str, Any]]:
    """One fresh 12-shot batch on a warm cluster of `n` workers: (wall, report, figures)."""
    from distributed import get_task_stream

    # Warm the workers (imports, registries), as a running farm is.
    timed(client, template=WALK, shots=warm_csv, out=root / f"warm{tag}", sets=COMMON)
    fig: dict[str, Any] = {"load": load()}
    cpu0 = client.run(_own_cpu)
    t0 = time.time()
    with get_task_stream(client) as ts:
        t, report = timed(client, template=WALK, shots=csv_path, out=root / f"w{tag}",
                          sets=COMMON)
    t1 = time.time()
    cpu1 = client.run(_own_cpu)
    n_shots = len(report.outcomes)
    busy, busiest = worker_busy(report, t, n)
    fig.update({
        "shots_per_minute": round(60 * n_shots / t, 1),
        "parallel_efficiency": round(task_cpu(report) / (t * n), 2),
        "task_cpu_seconds": round(task_cpu(report), 2),
        "store_cpu_share": round(store_cpu(report) / task_cpu(report), 2),
        "client_scheduler_cpu_seconds": round(report.client_cpu, 2),
        "task_cpu_seconds_per_shot": round(task_cpu(report) / n_shots, 3),
        "task_wall_share": round(busy, 2), "busiest_worker_share": round(busiest, 2),
        "busiest_worker_cpu_seconds": round(busiest_worker_cpu(report), 2),
        "timeline": batch_timeline(ts.data, t0, t1, report, cpu0, cpu1),
        "load_end": load()})
    return t, report, fig


# the figures of a round that keep their flat `*_{n}_workers` names (from the median round)
ROUND_KEYS = ("shots_per_minute", "parallel_efficiency", "task_cpu_seconds", "store_cpu_share",
              "client_scheduler_cpu_seconds", "task_cpu_seconds_per_shot", "task_wall_share",
              "busiest_worker_share", "busiest_worker_cpu_seconds")


def walk_figures(root: Path, n_shots: int, rounds: int = 3) -> dict[str, Any]:
    """The 12-shot batch on 1 and 2 workers, `rounds` times, alternating (each round on
    fresh worker processes: this machine's process-to-process noise is up to 1.7x). The
    flat figures are each worker count's median round; `walk_rounds` lists every round."""
    shots = walk_shots(n_shots)
    csv_path = write_shots(root / "shots.csv", shots)
    warm_csv = write_shots(root / "warm.csv", {"warm0": {}, "warm1": {"hip_sway.factor": "3"}})
    fig: dict[str, Any] = {"shots": n_shots, "in_process_load": load(),
                           "loop_10m_cpu_seconds": loop_10m()}
    t_loop = in_process_loop(shots, root / "loop")
    fig.update(in_process_seconds=round(t_loop, 3),
               in_process_shots_per_minute=round(60 * n_shots / t_loop, 1))
    runs: dict[int, list[dict[str, Any]]] = {1: [], 2: []}
    for r in range(rounds):
        for n in (1, 2):
            c, client = cluster(n)
            try:
                t, _, f = walk_round(client, root, csv_path, warm_csv, n, f"{n}r{r}")
                runs[n].append({**f, "seconds": round(t, 3)})
                if n == 2 and r == 0:  # the store-served re-runs, from this round's store
                    fig.update(rerun_figures(client, root, csv_path, t, root / "w2r0"))
            finally:
                client.close()
                c.close()
    med = {}
    for n, rs in runs.items():
        by_speed = sorted(rs, key=lambda f: f["shots_per_minute"])
        med[n] = m = by_speed[len(by_speed) // 2]
        fig[f"load_{n}_workers"], fig[f"load_{n}_workers_end"] = m["load"], m["load_end"]
        fig.update({f"{k}_{n}_workers": m[k] for k in ROUND_KEYS})
        fig[f"timeline_{n}_workers"] = m["timeline"]
    fig["fresh_seconds_2_workers"] = med[2]["seconds"]
    fig["overhead_per_task_seconds"] = round((med[1]["seconds"] - t_loop) / n_shots, 4)
    fig["speedup_2_over_1_workers"] = round(
        fig["shots_per_minute_2_workers"] / fig["shots_per_minute_1_workers"], 2)
    # each round's own 2-over-1 (the two runs minutes apart, on fresh processes)
    fig["speedup_2_over_1_rounds"] = [round(b["shots_per_minute"] / a["shots_per_minute"], 2)
                                      for a, b in zip(runs[1], runs[2], strict=True)]
    # The same from CPU seconds (load-insensitive): one worker's CPU against the busiest of
    # two workers' (what the 2-worker wall time would be with a core each and no waiting).
    fig["speedup_2_over_1_cpu_model"] = round(fig["busiest_worker_cpu_seconds_1_workers"]
                                              / fig["busiest_worker_cpu_seconds_2_workers"], 2)
    # what the same shots cost on two workers at once against one (memory, caches, the
    # second core's neighbours): >1 is CPU the 2-worker run pays that the 1-worker one does not
    fig["task_cpu_2_over_1"] = round(statistics.median(f["task_cpu_seconds"] for f in runs[2])
                                     / statistics.median(f["task_cpu_seconds"]
                                                         for f in runs[1]), 3)
    # Wall-time efficiency of 2 workers against 1 (speed-up / 2), beside the CPU-time one.
    fig["wall_efficiency_2_workers"] = round(fig["speedup_2_over_1_workers"] / 2, 2)
    fig["walk_rounds"] = [{"workers": n, **f} for r in range(rounds) for n in (1, 2)
                          for f in [runs[n][r]]]
    fig["loop_10m_cpu_seconds_end"] = loop_10m()
    return fig


def rerun_figures(client: Any, root: Path, csv_path: Path, t_fresh: float, fresh: Path
                  ) -> dict[str, float]:
    """Re-runs served by the store of the fresh 2-worker batch (into `fresh`), against its
    time."""
    fig: dict[str, float] = {}
    store = fresh / ".rotograph-cache"
    reruns = {  # name: (sets, out, force)
        "cache_hit": (COMMON, fresh, True),  # the same shots again, --force
        # a changed exporter param for every shot, into a new folder (the issue's
        # "changed-downstream re-run"): everything up to the exporters is served
        "changed_downstream": ([*COMMON, "bvh.unit=m"], root / "w2m", False),
        # a re-timing change: the timing node and everything after it (the preview
        # render included) compute again, only the solve and path are served
        "changed_timing": ([*COMMON, "timing.amount=0.7"], root / "w2t", False),
    }
    for name, (sets, out, force) in reruns.items():
        fig[f"{name}_rerun_load"] = load()
        t, report = timed(client, template=WALK, shots=csv_path, out=out, sets=sets,
                          store=store, force=force)
        fig[f"{name}_rerun_seconds"] = round(t, 3)
        fig[f"{name}_rerun_speedup"] = round(t_fresh / t, 2)
        fig[f"{name}_rerun_nodes_computed_per_shot"] = round(statistics.mean(
            sum(1 for s in o.result["stats"].values() if s.get("evals"))
            for o in report.outcomes), 1)
    fig["cache_served_rerun_speedup"] = fig["changed_downstream_rerun_speedup"]
    t_skip, _ = timed(client, template=WALK, shots=csv_path, out=fresh, sets=COMMON)
    fig["resume_all_skipped_seconds"] = round(t_skip, 3)
    return fig


def refine_template(out: Path) -> Path:
    """The two-view template with a constrained refine of the solve, fitted per keyframe
    window (`scope=window`, the temporal pull on), before the bounding-volume scale: a
    heavier keyed region, as in real_capture's solve -> refine (whose default whole-clip
    scope is not split). Input files made absolute: the copy lives elsewhere."""
    doc = json.loads(TWO_VIEW.read_text())
    for spec in doc["nodes"].values():
        f = spec.get("params", {}).get("file")
        if f and not Path(f).is_absolute():
            spec["params"]["file"] = str(GRAPHS / f)
    doc["nodes"]["refine"] = {"type": "rotoscope.constrained_solve",
                              "params": {"scope": "window", "temporal": 1.0}}
    doc["links"] = [lk for lk in doc["links"] if lk != ["solve.poses", "scale.poses"]]
    doc["links"] += [["inbetween.trace", "refine.trace"], ["cameras.rig", "refine.rig"],
                     ["figure.skeleton", "refine.skeleton"], ["solve.poses", "refine.poses"],
                     ["refine.poses", "scale.poses"]]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1))
    return out


def process_cpu() -> dict[int, float]:
    """CPU seconds so far of this process (the client and the LocalCluster's scheduler)
    and of each of its children (the workers), by pid."""
    import psutil

    me = psutil.Process()
    out = {}
    for p in [me, *me.children(recursive=True)]:
        try:
            t = p.cpu_times()
            out[p.pid] = t.user + t.system
        except psutil.Error:
            continue
    return out


def timeline(r: dict[str, Any]) -> dict[str, Any]:
    """One batch of the long clip on the wall clock: every phase of the shot's task, its
    chunk task and its writers' task as [task, phase, start, end, thread CPU, process CPU]
    (seconds from the batch's start; the two CPU figures differ by what the worker's other
    threads took meanwhile), the delays between one task submitting another and that one
    starting or its result arriving, and each process's CPU over the batch: where the wall
    clock passes with a core idle, or with both busy on work the CPU model does not count
    (the scheduler, the client, the workers' own threads)."""
    res, t0, wall = r["res"], r["t0"], r["wall"]
    rows = [["shot", *e] for e in res.get("timeline", [])]
    rows += [[f"chunk{i + 1}", *e] for i, tl in enumerate(res.get("chunk_timelines", []))
             for e in tl]
    rows += [["sinks", *e] for e in res.get("sink_timeline", [])]
    rows += [["side", *e] for e in res.get("side_timeline", [])]
    rows.sort(key=lambda e: e[2])
    events = [[who, name, round(a - t0, 3), round(b - t0, 3), round(th, 3), round(pr, 3)]
              for who, name, a, b, th, pr in rows]
    shot = [e for e in events if e[0] == "shot"]

    def first(who: str) -> list[Any] | None:
        return next((e for e in events if e[0] == who), None)

    def last(who: str) -> list[Any] | None:
        return next((e for e in reversed(events) if e[0] == who), None)

    def phase(name: str) -> list[Any] | None:
        return next((e for e in shot if e[1] == name), None)

    gaps: dict[str, float] = {}
    if shot:  # the client's prepare, submitting, the scheduler, the task's transport
        gaps["batch_start_to_shot_start"] = shot[0][2]
        gaps["shot_end_to_batch_end"] = round(wall - shot[-1][3], 3)
    for i, _ in enumerate(res.get("chunk_timelines", [])):
        c0, c1, wait = first(f"chunk{i + 1}"), last(f"chunk{i + 1}"), phase("wait_chunks")
        if c0 and "chunk_submitted" in res:
            gaps[f"chunk{i + 1}_submit_to_start"] = round(c0[2] - (res["chunk_submitted"] - t0), 3)
        if c1 and wait:  # how long after the chunk task ended (and this task waited)
            gaps[f"chunk{i + 1}_end_to_result"] = round(wait[3] - max(c1[3], wait[2]), 3)
    s0 = first("side")
    if s0 and "side_submitted" in res:
        gaps["side_submit_to_start"] = round(s0[2] - (res["side_submitted"] - t0), 3)
    k0, k1, kwait = first("sinks"), last("sinks"), phase("sinks_wait")
    if k0 and "sink_submitted" in res:
        gaps["sinks_submit_to_start"] = round(k0[2] - (res["sink_submitted"] - t0), 3)
    if k1 and kwait:
        gaps["sinks_end_to_result"] = round(kwait[3] - max(k1[3], kwait[2]), 3)
    for name in ("wait_chunks", "sinks_wait", "side_wait"):  # this task idle, its core too
        if phase(name):
            gaps[name] = round(phase(name)[3] - phase(name)[2], 3)  # type: ignore[index]
    cpu = r.get("procs", {})
    shot_pid = res.get("worker")
    others = [p for p in cpu if p not in (shot_pid, os.getpid())]
    task_thread = sum(e[4] for e in events)
    workers_cpu = sum(v for p, v in cpu.items() if p != os.getpid())
    return {"events": events, "gaps": gaps, "wall": round(wall, 3),
            "sinks_on_shot_worker": res.get("sink_worker") == shot_pid if k0 else None,
            "side_on_shot_worker": res.get("side_worker") == shot_pid if s0 else None,
            "cpu": {"client_scheduler": round(cpu.get(os.getpid(), 0.0), 3),
                    "shot_worker": round(cpu.get(shot_pid, 0.0), 3),
                    "other_workers": round(sum(cpu[p] for p in others), 3),
                    # the workers' CPU less their tasks' threads: Dask's own threads,
                    # a decoder's or encoder's threads
                    "workers_beside_tasks": round(workers_cpu - task_thread, 3),
                    # 2 cores over the batch's wall time less every process's CPU: a core
                    # idle (or taken by another user of the machine)
                    "idle_core_seconds": round(2 * wall - sum(cpu.values()), 3)}}


def _keep_rates(root: Path, store: Path) -> None:
    """Keep the region rates a round's store holds (CACHE/rates: see tasks.save_rates)."""
    if (store / "rates").is_dir():
        shutil.copytree(store / "rates", root / "rates", dirs_exist_ok=True)


def _carry_rates(root: Path, store: Path) -> None:
    if (root / "rates").is_dir():
        shutil.copytree(root / "rates", store / "rates", dirs_exist_ok=True)


def chunk_figures(root: Path, seconds: float, repeats: int, template: Path = TWO_VIEW,
                  region_nodes: tuple[str, ...] = ("triangulate", "solve", "scale")
                  ) -> dict[str, Any]:
    """The long two-view clip whole and split in 2 chunks on 2 workers, alternately.

    Where the split shot's time goes (its task's wall seconds): `upstream` (evaluating
    what enters the keyed region and probing the store), `own_chunk` (the chunk the task
    computes itself), `wait` (for the chunk task on the other worker), `prime` (reading
    that chunk's results back), `after` (the rest of the graph: the region's reports, the
    downstream nodes, the writers, storing it all). Serial = everything but own_chunk and
    wait. For the whole shot: the region's node seconds against the rest, and the bound
    that puts on a 2-way split (the rest serial, the region halved, nothing else)."""
    root.mkdir(parents=True, exist_ok=True)
    trace = long_trace(seconds, root / "long.trace.json")
    c, client = cluster(2)
    rounds: dict[bool, list[dict[str, Any]]] = {False: [], True: []}
    try:
        for i in range(repeats + 1):  # the first round warms the workers
            for chunked in (False, True):
                d = root / f"long{i}{int(chunked)}"
                (d / "shots").mkdir(parents=True)
                (d / "shots/long.json").write_text(json.dumps(
                    {"format": "rotograph.shot", "version": 1, "set": {"trace.file": str(trace)}}))
                # Every round has its own store (nothing of the shot is served), but the
                # region's rates a split measured are carried on, as one show-wide store
                # keeps them: whichever worker gets the next split shares the keys by them.
                _carry_rates(root, d / "out/.rotograph-cache")
                before = load()
                cpu0, t0 = process_cpu(), time.time()
                # chunk_min_gain=0: split even where the runner would judge it not worth it
                # (it learns the region's cost per key in the first round), to measure it
                t, report = timed(client, template=template, shots=d / "shots", out=d / "out",
                                  sets=LONG_SETS, chunking=chunked, chunk_min_gain=0.0)
                cpu1 = process_cpu()
                _keep_rates(root, d / "out/.rotograph-cache")
                res = report.outcomes[0].result
                if chunked and res.get("chunks") != 2:
                    raise SystemExit(f"the long clip was not split: {res.get('chunks')}")
                if i:
                    rounds[chunked].append({"wall": t, "res": res, "load": before,
                                            "cpu": task_cpu(report),
                                            "store_cpu": store_cpu(report), "t0": t0,
                                            "procs": {p: cpu1[p] - cpu0.get(p, 0.0)
                                                      for p in cpu1}})
        # What the runner decides by itself, now that its workers measured the region.
        d = root / "long-default"
        (d / "shots").mkdir(parents=True)
        (d / "shots/long.json").write_text(json.dumps(
            {"format": "rotograph.shot", "version": 1, "set": {"trace.file": str(trace)}}))
        _carry_rates(root, d / "out/.rotograph-cache")
        _, report = timed(client, template=template, shots=d / "shots", out=d / "out",
                          sets=LONG_SETS)
        default = report.outcomes[0].result
    finally:
        client.close()
        c.close()
    fig_seq = sequential_figures(root, trace, template, repeats)
    med = statistics.median
    whole, split = rounds[False], rounds[True]
    region = med(sum(r["res"]["stats"][n]["seconds"] for n in region_nodes) for r in whole)
    region_cpu = med(sum(r["res"]["stats"][n].get("cpu_seconds", 0.0) for n in region_nodes)
                     for r in whole)
    task_whole = med(r["res"]["seconds"] for r in whole)
    phases = {name: med(r["res"]["split_seconds"].get(name, 0.0) for r in split)
              for name in ("upstream", "store_inputs", "side", "own_chunk", "wait_chunks",
                           "prime")}
    phases["after"] = med(r["res"]["evaluate_seconds"] + _sinks(r["res"], "sinks_seconds")
                          for r in split)
    task_split = med(r["res"]["seconds"] for r in split)
    serial = task_split - phases["side"] - phases["own_chunk"] - phases["wait_chunks"]
    # The same in CPU seconds, which the neighbours' load hardly moves: a model of the
    # split's wall time on an idle machine is its serial CPU plus the longer of the two
    # chunks' (the task's own, the chunk task's), against the whole shot's CPU.
    cpu_whole = med(r["res"]["cpu_seconds"] for r in whole)
    cpu_phases = {name: med(r["res"]["split_cpu_seconds"].get(name, 0.0) for r in split)
                  for name in ("upstream", "side", "own_chunk", "prime")}
    cpu_phases["after"] = med(r["res"]["evaluate_cpu_seconds"]
                              + _sinks(r["res"], "sinks_cpu_seconds") for r in split)
    cpu_task = med(r["res"]["cpu_seconds"] for r in split)
    cpu_own = med(r["res"]["chunk_cpu_seconds"][0] for r in split)
    cpu_other = med(r["res"]["chunk_task_cpu_seconds"] for r in split)
    # the writers sent to the idle worker run beside the ones this task evaluates: only
    # what they take longer than those is on the shot's path
    cpu_sinks = med(r["res"].get("sink_task_cpu_seconds", 0.0) for r in split)
    cpu_sinks_over = med(max(0.0, r["res"].get("sink_task_cpu_seconds", 0.0)
                             - r["res"].get("sinks_cpu_seconds", {}).get("local", 0.0))
                         for r in split)
    # While the task waits for its chunk task or its writers' task, its worker's other
    # threads (Dask's event loop, heartbeats, its profiler) keep a little CPU going: that
    # runs beside the other worker's work, not on the shot's path, so it is left out of
    # the serial part (and reported)
    cpu_wait = med(r["res"]["split_cpu_seconds"]["wait_chunks"]
                   + r["res"].get("sinks_cpu_seconds", {}).get("wait", 0.0) for r in split)
    # the nodes the task evaluates beside the chunk task (chunking.side_nodes: the sync)
    # are on its own chunk's side of the parallel phase
    cpu_side = cpu_phases["side"]
    cpu_serial = cpu_task - cpu_own - cpu_wait - cpu_side
    # or they ran as a task of their own on the other worker from the shot's start, beside
    # the upstream, its chunk task queued behind them (`tasks._fork_side`)
    cpu_side_task = med(r["res"].get("side_task_cpu_seconds", 0.0) for r in split)
    late = side_late(split[0]["res"])  # or after its chunk task, queued behind it there
    after_side = med(after_side_cpu(r["res"]) for r in split) if late else 0.0
    # the writers' task queued behind the late side task: on that task's path
    behinds = [sinks_behind_cpu(r["res"]) for r in split] if late else []
    behind = (med(b[0] for b in behinds), med(b[1] for b in behinds)) \
        if behinds and all(b is not None for b in behinds) else None
    if behind is not None:
        cpu_sinks_over = 0.0
    cpu_model = critical_path(cpu_serial, cpu_phases["upstream"], cpu_own, cpu_side,
                              cpu_other, cpu_side_task, late, after_side, behind) \
        + cpu_sinks_over
    # What a key costs where: in the task's own chunk (computed in place) and in a chunk
    # task (its inputs read from the store, its results stored, checked and read back; its
    # fixed cost spread over its keys). With those costs the best a 2-way split can do is
    # both chunks ending together: a region of K keys then takes K / (1/own + 1/task).
    n_keys = split[0]["res"]["primed_keys"]["solve"]
    own_key = med(r["res"]["chunk_cpu_seconds"][0] / r["res"]["chunk_owned_keys"][0]
                  for r in split)
    task_key = med(r["res"]["chunk_task_cpu_seconds"] / r["res"]["chunk_owned_keys"][1]
                   for r in split)
    balanced = balanced_path(cpu_serial, cpu_phases["upstream"], own_key, cpu_side, task_key,
                             cpu_side_task, n_keys, late, after_side, behind)
    # What a split can move: the region's keyed work, not its reports (the nodes' finish,
    # which the split shot's task still computes over every key: its region node seconds)
    region_left = med(sum(r["res"]["stats"][n].get("cpu_seconds", 0.0) for n in region_nodes)
                      for r in split)
    fig: dict[str, Any] = {
        "long_clip_keys": split[0]["res"]["primed_keys"]["solve"],
        "long_clip_unchunked_seconds": round(med(r["wall"] for r in whole), 3),
        "long_clip_unchunked_load": round(med(r["load"] for r in whole), 2),
        "long_clip_unchunked_cpu_over_wall": round(med(r["res"]["cpu_seconds"] / r["res"]["seconds"]
                                                       for r in whole), 2),
        "long_clip_unchunked_store_cpu_seconds": round(med(r["store_cpu"] for r in whole), 3),
        "long_clip_region_seconds_unchunked": round(region, 3),
        "long_clip_rest_seconds_unchunked": round(task_whole - region, 3),
        # Amdahl: the rest serial, the region halved, no overhead at all
        "long_clip_split_bound": round(task_whole / (task_whole - region / 2), 2),
        "long_clip_chunked_seconds": round(med(r["wall"] for r in split), 3),
        "long_clip_chunked_load": round(med(r["load"] for r in split), 2),
        "long_clip_split_serial_seconds": round(serial, 3),
        "long_clip_split_parallel_seconds": round(phases["own_chunk"] + phases["wait_chunks"], 3),
        **{f"long_clip_split_{k}_seconds": round(v, 3) for k, v in phases.items()},
        "long_clip_own_chunk_cpu_seconds": round(med(r["res"]["chunk_cpu_seconds"][0]
                                                     for r in split), 3),
        "long_clip_chunk_task_seconds": round(med(r["res"]["chunk_seconds"][1] for r in split), 3),
        "long_clip_chunk_task_cpu_seconds": round(med(r["res"]["chunk_task_cpu_seconds"]
                                                      for r in split), 3),
        "long_clip_chunked_store_cpu_seconds": round(med(r["store_cpu"] for r in split), 3),
        "long_clip_unchunked_cpu_seconds": round(cpu_whole, 3),
        "long_clip_region_cpu_seconds_unchunked": round(region_cpu, 3),
        # the 2-way bound again, from CPU seconds (the task's CPU, the region's nodes')
        "long_clip_split_bound_cpu": round(cpu_whole / (cpu_whole - region_cpu / 2), 2),
        # the region's reports stay serial: the bound on its keyed work alone
        "long_clip_region_keyed_cpu_seconds": round(region_cpu - region_left, 3),
        "long_clip_split_bound_keyed_cpu": round(
            cpu_whole / (cpu_whole - (region_cpu - region_left) / 2), 2),
        "long_clip_split_serial_cpu_seconds": round(cpu_serial, 3),
        "long_clip_split_wait_cpu_seconds": round(cpu_wait, 3),
        **{f"long_clip_split_{k}_cpu_seconds": round(v, 3) for k, v in cpu_phases.items()},
        "chunk_speedup_cpu_model": round(cpu_whole / cpu_model, 2),
        # the writers evaluated on the idle worker meanwhile (their CPU; the writers this
        # task evaluated beside them; what the remote ones took longer)
        "long_clip_sinks_remote": split[0]["res"].get("sinks_remote", []),
        "long_clip_sink_task_cpu_seconds": round(cpu_sinks, 3),
        "long_clip_sinks_local_cpu_seconds": round(med(
            r["res"].get("sinks_cpu_seconds", {}).get("local", 0.0) for r in split), 3),
        "long_clip_sinks_over_cpu_seconds": round(cpu_sinks_over, 3),
        # the store puts after the region, made beside the writers that stay
        "long_clip_sinks_deferred_puts_cpu_seconds": round(med(
            r["res"].get("sinks_deferred_puts_cpu_seconds", 0.0) for r in split), 3),
        # each round's share of the writers (it is learnt from the rounds before) and the
        # inputs the writers' task computed rather than read
        "long_clip_sinks_remote_rounds": [r["res"].get("sinks_remote", []) for r in split],
        "long_clip_sinks_computed_rounds": [r["res"].get("sinks_computed", [])
                                            for r in split],
        "long_clip_own_chunk_key_ms": round(1e3 * own_key, 3),
        "long_clip_chunk_task_key_ms": round(1e3 * task_key, 3),
        # the CPU model again with the split's measured serial part and key costs, the
        # keys shared so both chunks end together (what the best balance would give)
        "long_clip_split_bound_balanced_cpu": round(cpu_whole / (balanced + cpu_sinks_over), 2),
        # the pool's pieces (keys) and who took each, round by round (0: the shot's task)
        "long_clip_pool_keys": split[0]["res"].get("pool_keys", []),
        "long_clip_pool_taken_rounds": [r["res"].get("pool_taken", []) for r in split],
        # what each chunk task weighed before each piece: [piece, way back, left] (s)
        "long_clip_pool_weighed_rounds": [r["res"].get("pool_weighed", []) for r in split],
        "long_clip_pool_rule_rounds": [r["res"].get("pool_rule") for r in split],
        # how far apart the two chunks ended (the chunk task's end less the shot's own
        # chunk's, wall seconds: > 0 the shot's task waited for it, < 0 it was back first)
        "long_clip_chunk_end_gap_rounds": [chunk_end_gap(r["res"]) for r in split],
        "long_clip_chunk_end_gap_seconds": round(med(abs(chunk_end_gap(r["res"]))
                                                     for r in split), 3),
        "long_clip_side_remote": split[0]["res"].get("side_remote", []),
        "long_clip_side_late": late,
        "long_clip_side_task_cpu_seconds": round(cpu_side_task, 3),
        "long_clip_repeats": repeats,
        # the whole shot's CPU by node: which serial parts a longer clip makes grow
        "long_clip_node_cpu_seconds": {n: round(med(r["res"]["stats"][n].get("cpu_seconds", 0.0)
                                                    for r in whole), 3)
                                       for n in whole[0]["res"]["stats"]},
        "long_clip_default_chunks": default.get("chunks", 1),
        "long_clip_default_split": default.get("split", "split" if default.get("chunks")
                                               else "not split"),
    }
    fig["chunk_speedup"] = fig["long_clip_chunk_speedup"] = round(
        fig["long_clip_unchunked_seconds"] / fig["long_clip_chunked_seconds"], 2)
    # summed CPU of the shot's task and its chunk task / (wall x 2 workers)
    fig["chunk_parallel_efficiency"] = round(med(r["cpu"] / (r["wall"] * 2) for r in split), 2)
    fig["chunk_load"] = round(med(r["load"] for r in whole + split), 2)
    # the fastest round of each on the wall clock, phase by phase (see `timeline`)
    fig["long_clip_timeline_split"] = timeline(min(split, key=lambda r: r["wall"]))
    fig["long_clip_timeline_whole"] = timeline(min(whole, key=lambda r: r["wall"]))
    fig["long_clip_chunked_seconds_best"] = round(min(r["wall"] for r in split), 3)
    fig["long_clip_unchunked_seconds_best"] = round(min(r["wall"] for r in whole), 3)
    fig["chunk_speedup_best"] = round(fig["long_clip_unchunked_seconds_best"]
                                      / fig["long_clip_chunked_seconds_best"], 2)
    fig.update(fig_seq)
    return fig


def sequential_figures(root: Path, trace: Path, template: Path, repeats: int
                       ) -> dict[str, Any]:
    """The same shot whole and split in this one process, alternately (`tasks.run_shot`
    without a cluster: the chunk task and the writers' task run in turn inside the shot's
    task and are counted apart). No two of its parts ever run at once, so none is slowed
    by the other worker's (on this shared 2-core machine a key computed while the other
    worker computes too measured dearer than one computed alone: docs/farm.md); the model
    is the same as `chunk_speedup_cpu_model`'s: the whole shot's CPU over the split shot's
    serial CPU plus its longer chunk plus what its sent writers took longer than the ones
    it kept. The region's rates are learnt in the first round, as a worker would."""
    from nodegraph.batch import tasks

    base = {"shot": "long", "template": str(template), "document": template.read_text(),
            "base_dir": str(template.parent.resolve()),
            "overrides": {**dict(s.split("=", 1) for s in LONG_SETS),
                          "trace.file": str(trace)}}
    rounds: dict[bool, list[dict[str, Any]]] = {False: [], True: []}
    for i in range(repeats + 1):  # the first round warms this process and learns the rates
        for chunked in (False, True):
            d = root / f"seq{i}{int(chunked)}"
            payload = {**base, "out_dir": str(d / "long"),
                       "config": {"packs": [], "sys_path": [], "store": str(d / "cache"),
                                  "store_max_bytes": None}}
            if chunked:
                payload["chunking"] = {"chunks": 2, "min_keys": 1, "min_gain": 0.0}
            before = load()
            res = tasks.run_shot(payload)
            if res["status"] != "done" or (chunked and res.get("chunks") != 2):
                raise SystemExit(f"in-process long clip: {res.get('errors') or res.get('split')}")
            if i:
                rounds[chunked].append({**res, "load": before})
            shutil.rmtree(d, ignore_errors=True)
    med = statistics.median
    whole = med(r["cpu_seconds"] for r in rounds[False])
    paths, balanced, serials = [], [], []
    for r in rounds[True]:
        cpu, sinks = r["split_cpu_seconds"], r.get("sinks_cpu_seconds", {})
        own, other = r["chunk_cpu_seconds"][0], r["chunk_task_cpu_seconds"]
        side = cpu.get("side", 0.0)  # beside the chunk task, on the own chunk's side
        side_task = r.get("side_task_cpu_seconds", 0.0)  # or ahead of it (run in turn here)
        serial = r["cpu_seconds"] - cpu["own_chunk"] - cpu["wait_chunks"] - side \
            - sinks.get("wait", 0.0) - side_task
        over = max(0.0, r.get("sink_task_cpu_seconds", 0.0) - sinks.get("local", 0.0))
        keys = r["chunk_owned_keys"]
        own_key, other_key = own / keys[0], other / keys[1]
        serials.append(serial)
        late = side_late(r)
        after = after_side_cpu(r) if late else 0.0
        behind = sinks_behind_cpu(r) if late else None
        over = 0.0 if behind is not None else over  # on the side task's path instead
        paths.append(critical_path(serial, cpu["upstream"], own, side, other, side_task, late,
                                   after, behind) + over)
        balanced.append(balanced_path(serial, cpu["upstream"], own_key, side, other_key,
                                      side_task, sum(keys), late, after, behind) + over)
    return {"long_clip_seq_whole_cpu_seconds": round(whole, 3),
            "long_clip_seq_split_serial_cpu_seconds": round(med(serials), 3),
            "long_clip_seq_own_chunk_key_ms": round(1e3 * med(
                r["chunk_cpu_seconds"][0] / r["chunk_owned_keys"][0] for r in rounds[True]), 3),
            "long_clip_seq_chunk_task_key_ms": round(1e3 * med(
                r["chunk_task_cpu_seconds"] / r["chunk_owned_keys"][1] for r in rounds[True]), 3),
            "long_clip_seq_owned_keys": rounds[True][-1]["chunk_owned_keys"],
            "long_clip_seq_load": round(med(r["load"] for r in rounds[False] + rounds[True]), 2),
            "chunk_speedup_cpu_model_sequential": round(whole / med(paths), 2),
            "long_clip_seq_split_bound_balanced_cpu": round(whole / med(balanced), 2)}


def critical_path(serial: float, upstream: float, own: float, side: float, other: float,
                  side_task: float, late: bool = False, after_side: float = 0.0,
                  behind: tuple[float, float] | None = None) -> float:
    """A split shot's CPU model: its serial CPU, of it the upstream before the chunk task
    can start, then the longer of the task's own chunk with the side nodes evaluated there
    and the chunk task, which starts once submitted and (when the side nodes ran as a task
    of their own on its worker from the shot's start) once they are done. `late`: the side
    task was sent after the chunk task and queued behind it (`tasks._writers_side`): the
    other worker's path is then its chunk and the side task, beside this task's serial
    part after the region up to where it needs the side task's values; what it does after
    that (`after_side`: the writers that read them, the shot's end) follows both, and
    the writers' task queued behind the side task (`behind`: its CPU, and the shot's CPU
    after it: `sinks_behind_cpu`) follows the side task."""
    if late:
        ready = serial - after_side - upstream + max(upstream + own + side, upstream + other)
        return _late_end(ready, upstream + other + side_task, after_side, behind)
    return serial - upstream + max(upstream + own + side, max(upstream, side_task) + other)


def _late_end(ready: float, side_end: float, after_side: float,
              behind: tuple[float, float] | None) -> float:
    """Where a late-side split ends: the shot's part after the side task starts once both
    its part before and the side task are done; a writers' task queued behind the side
    task ends before the shot's last part (`behind`: its CPU, that part's)."""
    end = max(ready, side_end) + after_side
    if behind is None:
        return end
    return max(end, side_end + behind[0] + behind[1])


def after_side_cpu(res: dict[str, Any]) -> float:
    """CPU seconds of the shot's task after it waited for its late side task (its phases
    after `side_wait`, the waits for other tasks left out); 0 without one."""
    marks = [e[0] for e in res.get("timeline", [])]
    if "side_wait" not in marks:
        return 0.0
    rest = res["timeline"][marks.index("side_wait") + 1:]
    return sum(e[3] for e in rest if not e[0].endswith("_wait"))


def sinks_behind_cpu(res: dict[str, Any]) -> tuple[float, float] | None:
    """(the writers' task's CPU, the shot's CPU after waiting for it) when the shot sent
    its writers before awaiting its late side task, to queue behind it; else None."""
    marks = [e[0] for e in res.get("timeline", [])]
    if not {"sinks_submit", "side_wait", "sinks_wait"} <= set(marks) or \
            marks.index("sinks_submit") > marks.index("side_wait"):
        return None
    rest = res["timeline"][marks.index("sinks_wait") + 1:]
    return res.get("sink_task_cpu_seconds", 0.0), sum(e[3] for e in rest)


def balanced_path(serial: float, upstream: float, own_key: float, side: float,
                  other_key: float, side_task: float, n_keys: int, late: bool = False,
                  after_side: float = 0.0, behind: tuple[float, float] | None = None
                  ) -> float:
    """`critical_path` with the keys shared at the measured key costs so that both chunks
    end together (the best balance the split's own costs allow)."""
    a0 = upstream + side  # when each side starts its keys
    b0 = upstream if late else max(upstream, side_task)
    end = (n_keys + a0 / own_key + b0 / other_key) / (1 / own_key + 1 / other_key)
    if late:
        return _late_end(serial - after_side - upstream + end, end + side_task, after_side,
                         behind)
    return serial - upstream + end


def chunk_end_gap(res: dict[str, Any]) -> float:
    """The chunk task's end less the end of the shot's own chunk (with the pool's pieces it
    took), wall seconds; 0 without both timelines."""
    own = next((e for e in res.get("timeline", []) if e[0] == "own_chunk"), None)
    chunks = res.get("chunk_timelines") or [[]]
    if own is None or not chunks[0]:
        return 0.0
    return round(chunks[0][-1][2] - own[2], 3)


def side_late(res: dict[str, Any]) -> bool:
    """Whether the shot sent its side task after its chunk tasks (`tasks._writers_side`)."""
    marks = [e[0] for e in res.get("timeline", [])]
    return "side_submit" in marks and "submit" in marks and \
        marks.index("submit") < marks.index("side_submit")


def _sinks(res: dict[str, Any], name: str) -> float:
    """The shot's time in sharing its writers (`tasks._fork_sinks`), 0 when it did not."""
    return sum(res.get(name, {}).values())


# The figures `long_clips` gives for every clip length.
LONG_CLIP_SUMMARY = (
    "long_clip_keys", "chunk_load", "long_clip_unchunked_seconds", "long_clip_chunked_seconds",
    "chunk_speedup", "long_clip_unchunked_seconds_best", "long_clip_chunked_seconds_best",
    "chunk_speedup_best", "long_clip_unchunked_cpu_seconds",
    "long_clip_region_cpu_seconds_unchunked",
    "long_clip_split_bound_cpu", "long_clip_region_keyed_cpu_seconds",
    "long_clip_split_bound_keyed_cpu", "chunk_speedup_cpu_model", "chunk_parallel_efficiency",
    "long_clip_own_chunk_key_ms", "long_clip_chunk_task_key_ms", "long_clip_pool_taken_rounds",
    "long_clip_chunk_end_gap_seconds",
    "long_clip_split_bound_balanced_cpu",
    "long_clip_split_serial_cpu_seconds", "long_clip_split_wait_cpu_seconds",
    "long_clip_own_chunk_cpu_seconds",
    "long_clip_chunk_task_cpu_seconds", "long_clip_split_upstream_cpu_seconds",
    "long_clip_split_prime_cpu_seconds", "long_clip_split_after_cpu_seconds",
    "long_clip_sinks_remote", "long_clip_sink_task_cpu_seconds", "long_clip_side_remote",
    "long_clip_side_task_cpu_seconds",
    "long_clip_sinks_local_cpu_seconds", "long_clip_sinks_over_cpu_seconds",
    "long_clip_sinks_deferred_puts_cpu_seconds", "long_clip_sinks_remote_rounds",
    "long_clip_sinks_computed_rounds", "long_clip_timeline_split",
    "long_clip_default_chunks", "long_clip_default_split", "long_clip_seq_whole_cpu_seconds",
    "long_clip_seq_split_serial_cpu_seconds", "long_clip_seq_own_chunk_key_ms",
    "long_clip_seq_chunk_task_key_ms", "long_clip_seq_owned_keys", "long_clip_seq_load",
    "chunk_speedup_cpu_model_sequential", "long_clip_seq_split_bound_balanced_cpu",
    "long_clip_node_cpu_seconds")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--shots", type=int, default=12)
    # 20 s = 476 keys (the "long two-view clip"), 84 s = 2,016 keys: the region's
    # share of the shot grows with the keys, so the split is measured (and reported) at both
    ap.add_argument("--long-seconds", type=float, nargs="+", default=[20.0, 84.0])
    ap.add_argument("--repeats", type=int, default=3)
    # the 12-shot batch's 1- and 2-worker runs, alternated on fresh worker processes
    ap.add_argument("--walk-rounds", type=int, default=3)
    # the same clip with a constrained refine per keyframe window in the region (heavy:
    # ~35 ms of CPU a key), once: where a split pays
    ap.add_argument("--refine-seconds", type=float, nargs="*", default=[20.0])
    ap.add_argument("--no-long", action="store_true", help="skip the chunked long clip")
    ap.add_argument("--no-walk", action="store_true", help="skip the walk shots")
    ap.add_argument("--keep", action="store_true", help="keep the shots' folders and store")
    quiet.add_arguments(ap)  # --quiet-load 0.5: each part waits for a quiet machine first
    args = ap.parse_args()
    root = Path(tempfile.mkdtemp(prefix="bench-batch-"))
    fig: dict[str, Any] = {"cpus": os.cpu_count()}
    fig.update({f"walk_{k}": v for k, v in quiet.settle(args).items()})
    fig["load_average_1min"] = load()
    try:
        if not args.no_walk:
            fig.update(walk_figures(root, args.shots, args.walk_rounds))
        if not args.no_long:
            # the walk rounds leave the load at ~2: the split's figures wait again
            fig.update({f"long_clip_{k}": v for k, v in quiet.settle(args).items()})
            # the first length under the names, every length in `long_clips`
            clips = [chunk_figures(root / f"len{i}", s, args.repeats)
                     for i, s in enumerate(args.long_seconds)]
            fig.update(clips[0])
            fig["long_clips"] = [{"seconds": s, **{k: c[k] for k in LONG_CLIP_SUMMARY}}
                                 for s, c in zip(args.long_seconds, clips, strict=True)]
            template = refine_template(root / "refine" / "two_view_refine.graph.json")
            fig["refine_clips"] = [
                {"seconds": s, **{k: c[k] for k in LONG_CLIP_SUMMARY}}
                for s, c in ((s, chunk_figures(root / f"refine{i}", s, 1, template,
                                               ("triangulate", "solve", "refine", "scale")))
                             for i, s in enumerate(args.refine_seconds))]
    finally:
        if not args.keep:  # a full run leaves a few hundred MB of shots and store behind
            shutil.rmtree(root, ignore_errors=True)
    fig["load_average_1min_end"] = load()
    for k, v in fig.items():
        print(f"{k:40s} {v}")
    if args.json:
        print(json.dumps(fig))


if __name__ == "__main__":
    main()
