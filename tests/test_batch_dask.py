"""`rotograph batch` on a real local Dask cluster (2 worker processes, shared per module)."""

from __future__ import annotations

import json
from pathlib import Path

import test_batch_pack as pack

from nodegraph import Graph, Registry
from nodegraph.batch import tasks
from nodegraph.batch.runner import BatchOptions, run_batch, summary_table
from nodegraph.batch.store import ResultStore
from nodegraph.cli import apply_sets

TESTS = str(Path(__file__).parent)
PACK = "test_batch_pack:register"


def _template(tmp_path: Path, work: int = 0) -> Path:
    path = tmp_path / "t.graph.json"
    path.write_text(json.dumps(pack.template_document(work)))
    return path


def _sequential_run(template: Path, sets: list[str], out: Path) -> bytes:
    """What `rotograph run TEMPLATE --set ... --out OUT` does, with the test pack loaded."""
    reg = Registry()
    pack.register(reg)
    g = Graph.load(template, reg)
    apply_sets(g, sets)
    g.out_dir = out
    g.evaluate()
    return (out / "series.txt").read_bytes()


def _opts(tmp_path: Path, template: Path, shots: Path, **kw) -> BatchOptions:
    return BatchOptions(template=template, shots=shots, out=tmp_path / "out", packs=[PACK],
                        progress=False, **kw)


def test_six_shots_match_sequential_runs_fail_alone_and_resume(client, tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(TESTS)
    template = _template(tmp_path)
    rows = [f"s{i},{8 + i},{i * 0.5}," for i in range(5)] + ["broken,,,missing.json"]
    shots = tmp_path / "shots.csv"
    shots.write_text("shot,src.frames,src.seed,src.file\n" + "\n".join(rows) + "\n")
    report = run_batch(_opts(tmp_path, template, shots), client=client)
    assert [o.status for o in report.outcomes] == ["done"] * 5 + ["failed"]
    broken = report.outcome("broken")
    assert broken.errors[0]["node"] == "src" and "cannot read" in broken.errors[0]["message"]
    assert "broken" in summary_table(report) and "src: cannot read" in summary_table(report)
    workers = {o.result["worker"] for o in report.outcomes}
    assert len(workers) == 2  # both worker processes took shots
    for i in range(5):
        ref = _sequential_run(template, [f"src.frames={8 + i}", f"src.seed={i * 0.5}"],
                              tmp_path / f"ref{i}")
        assert (tmp_path / f"out/s{i}/series.txt").read_bytes() == ref
    manifest = json.loads(report.manifest.read_text())
    assert manifest["format"] == "rotograph.batch-manifest" and manifest["version"] == 1
    assert manifest["shots"]["s0"]["files"] == ["s0/series.txt"]
    assert manifest["shots"]["broken"]["status"] == "failed"

    # Resume: finished shots are skipped; change one shot and only it runs again.
    rows[2] = "s2,20,0.25,"
    shots.write_text("shot,src.frames,src.seed,src.file\n" + "\n".join(rows[:5]) + "\n")
    again = run_batch(_opts(tmp_path, template, shots), client=client)
    assert [o.status for o in again.outcomes] == ["skipped", "skipped", "done", "skipped",
                                                  "skipped"]
    assert (tmp_path / "out/s2/series.txt").read_bytes() == _sequential_run(
        template, ["src.frames=20", "src.seed=0.25"], tmp_path / "ref2b")

    # A template change re-runs every shot, but recomputes only from the changed node on.
    changed = run_batch(_opts(tmp_path, template, shots, sets=["collect.name=renamed"]),
                        client=client)
    assert all(o.status == "done" for o in changed.outcomes)
    for o in changed.outcomes:
        st = o.result["stats"]
        assert st["src"]["store_hits"] == st["solve"]["store_hits"] == 1
        assert st["solve"]["evals"] == 0 and st["collect"]["evals"] == 1


def _long_shot(tmp_path: Path) -> Path:
    """A shots folder of one shot, "long", of 64 frames: long enough to be split."""
    shots = tmp_path / "shots"
    shots.mkdir()
    (shots / "long.json").write_text(json.dumps(
        {"format": "rotograph.shot", "version": 1, "set": {"src.frames": 64}}))
    return shots


def test_long_clip_is_chunked_across_workers(client, tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(TESTS)
    template = _template(tmp_path, work=2)
    report = run_batch(_opts(tmp_path, template, _long_shot(tmp_path)), client=client)
    res = report.outcome("long").result
    assert res["status"] == "done" and res["chunks"] == 2  # one per idle thread
    assert res["chunk_errors"] == []
    # the chunk task went to the idle worker, not behind this task on its own
    assert len(res["chunk_workers"]) == 2 and res["worker"] in res["chunk_workers"]
    assert res["primed_keys"] == {"solve": 64, "smooth": 64}
    assert res["stats"]["solve"]["keys"] == 0  # the final task solved no key itself
    assert sum(res["chunk_keys_computed"].values()) >= 128
    assert (tmp_path / "out/long/series.txt").read_bytes() == _sequential_run(
        template, ["src.frames=64"], tmp_path / "ref")
    _check_timelines(res)


def _check_timelines(res: dict) -> None:
    """A split shot's phases follow each other on the wall clock, its chunk task's run
    between its submission and the shot's wait for it, and each phase's task-thread CPU is
    within its process's."""
    shot = res["timeline"]
    names = [e[0] for e in shot]
    wanted = ["build", "upstream", "side", "own_chunk", "wait_chunks", "prime", "evaluate",
              "publish"]
    assert [n for n in names if n in wanted] == wanted
    for a, b in zip(shot, shot[1:], strict=False):
        assert a[1] <= a[2] <= b[1]
    for _, start, end, thread, proc in [e for tl in (shot, *res["chunk_timelines"])
                                        for e in tl]:
        assert start <= end and 0 <= thread <= proc + 1e-3
    wait = shot[names.index("wait_chunks")]
    for chunk in res["chunk_timelines"]:
        assert [e[0] for e in chunk] == ["build", "evaluate", "put"]
        assert res["chunk_submitted"] <= chunk[0][1] and chunk[-1][2] <= wait[2]


def test_cache_keys_equal_across_processes(client, tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(TESTS)
    payload = {"shot": "k", "document": json.dumps(pack.template_document()),
               "base_dir": str(tmp_path), "overrides": {"src.frames": "7"},
               "config": {"packs": [PACK], "sys_path": [TESTS]}}
    here = {**payload, "out_dir": str(tmp_path / "a"),
            "config": {**payload["config"], "store": str(tmp_path / "sa")}}
    there = {**payload, "out_dir": str(tmp_path / "b"),
             "config": {**payload["config"], "store": str(tmp_path / "sb")}}
    assert tasks.run_shot(here)["status"] == "done"
    remote = client.submit(tasks.run_shot, there, pure=False).result()
    assert remote["status"] == "done" and remote["worker"] != tasks.os.getpid()
    keys = ResultStore(tmp_path / "sa").keys()
    # src, solve, smooth, collect and the writer's file: the same keys in both processes
    assert len(keys) == 5 and keys == ResultStore(tmp_path / "sb").keys()


def test_a_split_shots_writers_share_the_idle_worker(client, tmp_path, monkeypatch):
    """A long shot split on two workers: then of its two last writers one is evaluated on
    the idle worker from the stored series, the other here; the files are a plain run's."""
    monkeypatch.syspath_prepend(TESTS)
    doc = pack.template_document(work=2)
    doc["nodes"]["copy"] = {"type": "bt.write", "params": {"filename": "copy.txt"}}
    doc["links"].append(["collect.series", "copy.series"])
    template = tmp_path / "two.graph.json"
    template.write_text(json.dumps(doc))
    report = run_batch(_opts(tmp_path, template, _long_shot(tmp_path)), client=client)
    res = report.outcome("long").result
    assert res["status"] == "done" and res["chunks"] == 2 and not res["sink_errors"]
    assert sorted(res["sinks_remote"] + res["sinks_local"]) == ["copy", "write"]
    assert len(res["sinks_remote"]) == 1
    # on the idle worker: beside the writer left here, not queued behind this task
    assert res["sink_worker"] not in (None, res["worker"])
    assert res["sink_submitted"] <= res["sink_timeline"][0][1]
    assert res["stats"][res["sinks_remote"][0]]["evals"] == 0  # its files came from the store
    ref = tmp_path / "ref"
    assert (tmp_path / "out/long/series.txt").read_bytes() == _sequential_run(
        template, ["src.frames=64"], ref)
    assert (tmp_path / "out/long/copy.txt").read_bytes() == (ref / "copy.txt").read_bytes()


def test_the_batch_cluster_runs_without_the_dashboards_diagnostics(tmp_path):
    """`rotograph batch`'s own cluster: its workers sample no task profiles, measure their
    event loop once a second, not every 20 ms (dask_config: CPU a split shot's chunks
    would otherwise lose); the same settings as environment variables for a farm. Its
    scheduler's health-check server takes a free port, so no warning says 8787 is taken
    when another cluster on the machine holds it."""
    import socket
    import warnings

    import dask

    from nodegraph.batch import dask_config
    from nodegraph.batch.runner import start_client

    taken = socket.socket()  # the port another cluster's HTTP server holds on the machine
    taken.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        taken.bind(("", 8787))
        taken.listen()
    except OSError:
        pass  # held already, by a cluster of another run
    try:
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            client, cluster = start_client(1, None)
    finally:
        taken.close()
    try:
        got = client.run(lambda: {k: dask.config.get(k) for k in dask_config.LEAN})
        assert list(got.values()) == [dask_config.LEAN]
        # its health-check server took a free port: no "Port 8787 is already in use"
        assert not [w for w in seen if "already in use" in str(w.message)]
    finally:
        client.close()
        cluster.close()
    from_env = dask.config.collect_env(dask_config.environment())
    for key, value in dask_config.LEAN.items():
        node = from_env
        for part in key.split("."):
            node = node[part] if part in node else node[part.replace("-", "_")]
        assert node == value


def _worker_heap() -> dict:
    import os

    import cv2

    from nodegraph.batch.preload import TRIM_VAR

    return {"trim": os.environ.get(TRIM_VAR), "opencv_threads": cv2.getNumThreads()}


def test_the_batchs_local_workers_keep_their_heap():
    """`rotograph batch --workers N` starts workers without Dask's trim threshold (the
    preload drops it: the engine keeps the C heap, docs/farm.md), and with OpenCV on the
    task's one thread (its pool of a thread per core spun beside the other workers)."""
    from nodegraph.batch.runner import start_client

    client, cluster = start_client(1, None)
    try:
        got = list(client.run(_worker_heap).values())
    finally:
        client.close()
        cluster.close()
    assert got == [{"trim": None, "opencv_threads": 1}]
