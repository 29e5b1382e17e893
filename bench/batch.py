"""Batch benchmark: shots per minute on 1 and 2 Dask workers, cache-hit re-run, per-task
overhead against a plain in-process `rotograph run` loop, and a chunked long clip.

    python bench/batch.py [--json] [--shots 8] [--frames 24] [--work 10]

Uses the batch test pack (tests/test_batch_pack.py: source -> LOCAL solve -> window
smooth -> GLOBAL collect -> write), each key doing `work` 150x150 matrix products."""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # as Dask's workers do: one BLAS thread per process

import argparse  # noqa: E402
import json  # noqa: E402
import logging  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

TESTS = Path(__file__).resolve().parents[1] / "tests"
sys.path.insert(0, str(TESTS))

import test_batch_pack as pack  # noqa: E402

from nodegraph import Graph, Registry  # noqa: E402
from nodegraph.batch.runner import BatchOptions, run_batch  # noqa: E402
from nodegraph.cli import apply_sets  # noqa: E402

PACK = "test_batch_pack:register"


def write_inputs(root: Path, n_shots: int, frames: int, work: int) -> tuple[Path, Path]:
    root.mkdir(parents=True, exist_ok=True)
    template = root / "t.graph.json"
    template.write_text(json.dumps(pack.template_document(work)))
    shots = root / "shots.csv"
    shots.write_text("shot,src.frames,src.seed\n" + "".join(
        f"s{i},{frames},{i * 0.1}\n" for i in range(n_shots)))
    return template, shots


def in_process_loop(template: Path, n_shots: int, frames: int, out: Path) -> float:
    """The baseline: `rotograph run --set ...` per shot, in one process, no store."""
    reg = Registry()
    pack.register(reg)
    t0 = time.perf_counter()
    for i in range(n_shots):
        g = Graph.load(template, reg)
        apply_sets(g, [f"src.frames={frames}", f"src.seed={i * 0.1}"])
        g.out_dir = out / f"s{i}"
        g.evaluate()
    return time.perf_counter() - t0


def timed_batch(client, template: Path, shots: Path, out: Path, **kw) -> float:
    opts = BatchOptions(template=template, shots=shots, out=out, packs=[PACK], progress=False,
                        **kw)
    t0 = time.perf_counter()
    report = run_batch(opts, client=client)
    if report.failed:
        raise SystemExit(f"batch failed: {report.failed[0].errors}")
    LAST.clear()
    LAST.extend(o.result.get("seconds", o.seconds) for o in report.outcomes)
    return time.perf_counter() - t0


LAST: list[float] = []  # in-task seconds of the last batch's shots


def cluster(n: int):
    from distributed import Client, LocalCluster

    c = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                     dashboard_address=None, silence_logs=logging.ERROR)
    return c, Client(c)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--shots", type=int, default=8)
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--work", type=int, default=40)
    ap.add_argument("--long-frames", type=int, default=96)
    args = ap.parse_args()
    os.chdir(TESTS)  # the pack module is found from here by the workers too
    root = Path(tempfile.mkdtemp(prefix="bench-batch-"))
    template, shots = write_inputs(root, args.shots, args.frames, args.work)
    t_loop = in_process_loop(template, args.shots, args.frames, root / "loop")
    fig: dict[str, float] = {"in_process_seconds": round(t_loop, 3),
                             "in_process_shots_per_minute": round(60 * args.shots / t_loop, 1)}
    for n in (1, 2):
        c, client = cluster(n)
        try:
            # Warm the driver and the workers (imports, registries), as a running farm is.
            warm_t, warm_s = write_inputs(root / f"warm{n}", n, 2, 0)
            timed_batch(client, warm_t, warm_s, root / f"warm{n}/out", chunking=False)
            t = timed_batch(client, template, shots, root / f"w{n}", chunking=False)
            fig[f"shots_per_minute_{n}_workers"] = round(60 * args.shots / t, 1)
            if n == 1:
                fig["overhead_per_task_seconds"] = round((t - t_loop) / args.shots, 4)
                # of which inside the task (graph load, store writes, atomic publish):
                fig["in_task_overhead_per_shot_seconds"] = round(
                    (sum(LAST) - t_loop) / args.shots, 4)
            else:
                fig["cache_hit_rerun_seconds"] = round(
                    timed_batch(client, template, shots, root / "w2", force=True), 3)
                fig["resume_all_skipped_seconds"] = round(
                    timed_batch(client, template, shots, root / "w2"), 3)
                long_t, long_s = write_inputs(root / "long", 1, args.long_frames, args.work)
                fig["long_clip_frames"] = args.long_frames
                fig["long_clip_unchunked_seconds"] = round(timed_batch(
                    client, long_t, long_s, root / "long/a", chunking=False), 3)
                fig["long_clip_chunked_seconds"] = round(timed_batch(
                    client, long_t, long_s, root / "long/b", chunking=True), 3)
        finally:
            client.close()
            c.close()
    fig["speedup_2_over_1_workers"] = round(
        fig["shots_per_minute_2_workers"] / fig["shots_per_minute_1_workers"], 2)
    fig["long_clip_chunk_speedup"] = round(
        fig["long_clip_unchunked_seconds"] / fig["long_clip_chunked_seconds"], 2)
    for k, v in fig.items():
        print(f"{k:32s} {v}")
    if args.json:
        print(json.dumps(fig))


if __name__ == "__main__":
    main()
