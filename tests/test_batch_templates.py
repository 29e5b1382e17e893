"""`rotograph batch` on the real walk-cycle template, on a local Dask cluster (2 worker
processes shared by the module), against sequential `rotograph run`s of the same shots."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from shots_csv import write_shots

from nodegraph import Graph
from nodegraph.batch import sinks, tasks
from nodegraph.batch import value_codec as codec
from nodegraph.batch.runner import BatchOptions, run_batch, summary_table
from nodegraph.batch.store import ResultStore
from nodegraph.cli import main as rotograph
from nodegraph.hashing import value_hash

TEMPLATE = Path(__file__).resolve().parents[1] / "graphs" / "walk_cycle.graph.json"
# A small, sparse preview keeps each shot near a second; every shot and every reference
# run gets the same settings, so they change nothing the comparison looks at.
COMMON = ["preview.width=96", "preview.height=72", "preview.every=4"]
SHOTS: dict[str, dict[str, str]] = {
    "w0": {},
    "w1": {"path.points": "[[0, 0], [0, 3], [2, 5]]", "hip_sway.factor": "1.0"},
    "w2": {"timing.preset": "floating", "bvh.filename": "float.bvh"},
    "w3": {"hip_sway.factor": "2.2", "timing.preset": "slow_in_out"},
    "w4": {"path.points": "[[0, 0], [1, 2], [0, 4]]", "bvh.filename": "curve.bvh",
           "gltf.filename": "curve.glb"},
    "w5": {"timing.amount": "0.8", "hip_sway.factor": "1.3"},
}
BROKEN = {"trace.file": "missing.trace.json"}  # relative to the CSV's folder: not there
UPSTREAM = ("trace", "foreshorten", "solve2d", "velocity", "interpolate", "path")
WRITERS = ("footprints", "timing", "hip_sway", "bvh", "gltf", "preview")


def sequential_run(out: Path, overrides: dict[str, str], extra: tuple[str, ...] = ()) -> Path:
    """`rotograph run walk_cycle.graph.json --set ... --out OUT`, in this process."""
    sets = [*COMMON, *extra, *(f"{k}={v}" for k, v in overrides.items())]
    args = ["run", str(TEMPLATE), "--out", str(out), "--quiet"]
    assert rotograph(args + [a for s in sets for a in ("--set", s)]) == 0
    return out


def files_of(folder: Path) -> dict[str, bytes]:
    # The export nodes' ownership record holds write times; everything else must match.
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())
            if p.is_file() and p.name != ".rotograph-outputs.json"}


TWO_VIEW = TEMPLATE.parent / "two_view_capture.graph.json"
# the two-view template's preview small and sparse: its split tests stay near a second
SMALL_PREVIEW = {"preview.width": "96", "preview.height": "54", "preview.every": "12"}


def two_view_split_payload(tmp_path: Path) -> dict:
    """`tasks.run_shot`'s payload for the two-view template split in two chunks (run in
    turn outside a worker), into tmp_path/tv with its store in tmp_path/store."""
    return {"shot": "tv", "document": TWO_VIEW.read_text(encoding="utf-8"),
            "base_dir": str(TWO_VIEW.parent), "overrides": SMALL_PREVIEW,
            "out_dir": str(tmp_path / "tv"), "chunking": {"chunks": 2, "min_keys": 8},
            "config": {"packs": [], "sys_path": [], "store": str(tmp_path / "store")}}


def two_view_cluster_shot(client, tmp_path: Path, rates: dict[str, dict]) -> dict:
    """The two-view template as one shot of a batch on `client` into tmp_path/out, split
    in two, its store holding `rates` (file name -> what an earlier shot kept in
    `rates/`); the shot's result."""
    store = tmp_path / "out" / ".rotograph-cache"
    (store / "rates").mkdir(parents=True)
    for name, kept in rates.items():
        (store / "rates" / name).write_text(json.dumps(kept))
    shots = write_shots(tmp_path / "shots.csv", {"tv": {}})
    report = run_batch(BatchOptions(template=TWO_VIEW, shots=shots, out=tmp_path / "out",
                                    sets=[f"{k}={v}" for k, v in SMALL_PREVIEW.items()],
                                    chunk_min_gain=0.0, progress=False), client=client)
    return report.outcomes[0].result


def two_view_reference(out: Path) -> dict[str, bytes]:
    """The files `rotograph run` writes for the two-view template with SMALL_PREVIEW."""
    sets = [a for k, v in SMALL_PREVIEW.items() for a in ("--set", f"{k}={v}")]
    assert rotograph(["run", str(TWO_VIEW), "--out", str(out), "--quiet", *sets]) == 0
    return files_of(out)


@pytest.fixture(scope="module")
def first(client, tmp_path_factory):
    """The first batch: six shots and a broken one into a fresh output folder."""
    root = tmp_path_factory.mktemp("walk_batch")
    shots = write_shots(root / "shots.csv", {**SHOTS, "broken": BROKEN})
    opts = BatchOptions(template=TEMPLATE, shots=shots, out=root / "out", sets=COMMON,
                        progress=False)
    return root, run_batch(opts, client=client)


def test_six_shots_equal_sequential_runs_and_a_broken_shot_fails_alone(first, tmp_path):
    root, report = first
    assert [o.name for o in report.outcomes] == [*SHOTS, "broken"]
    assert [o.status for o in report.outcomes] == ["done"] * 6 + ["failed"]
    broken = report.outcome("broken")
    assert broken.errors[0]["node"] == "trace" and "not found" in broken.errors[0]["message"]
    assert "trace: trace file not found" in summary_table(report)
    assert not (root / "out" / "broken").exists()
    assert len({o.result["worker"] for o in report.outcomes}) == 2  # both workers took shots
    for name, overrides in SHOTS.items():
        ref = files_of(sequential_run(tmp_path / name, overrides))
        got = files_of(root / "out" / name)
        assert sorted(got) == sorted(ref), name
        bvh = overrides.get("bvh.filename", "walk_cycle.bvh")
        assert got[bvh] == ref[bvh], name  # byte-identical BVH
        assert got == ref, name  # and every other file (glTF, MP4, footprint plot) too
    manifest = json.loads(report.manifest.read_text())
    assert manifest["shots"]["w2"]["status"] == "done"
    assert "w2/float.bvh" in manifest["shots"]["w2"]["files"]
    assert manifest["shots"]["broken"]["errors"][0]["node"] == "trace"


def test_rerun_with_one_changed_shot_recomputes_only_that_shot(client, first, tmp_path):
    root, _ = first
    changed = {**SHOTS, "w3": {**SHOTS["w3"], "hip_sway.factor": "0.5"}}
    shots = write_shots(root / "shots_changed.csv", changed)
    again = run_batch(BatchOptions(template=TEMPLATE, shots=shots, out=root / "out",
                                   sets=COMMON, progress=False), client=client)
    assert [(o.name, o.status) for o in again.outcomes] == [
        (n, "done" if n == "w3" else "skipped") for n in SHOTS]
    st = again.outcome("w3").result["stats"]
    for nid in UPSTREAM:  # the solve and everything before the change came from the store
        assert st[nid]["evals"] == 0 and st[nid]["store_hits"] == 1, nid
    assert st["hip_sway"]["evals"] == 1 and st["bvh"]["evals"] == 1
    ref = files_of(sequential_run(tmp_path / "w3", changed["w3"]))
    assert files_of(root / "out" / "w3") == ref
    manifest = json.loads(again.manifest.read_text())
    assert manifest["shots"]["w3"]["digest"] != manifest["shots"]["w1"]["digest"]


def test_template_change_recomputes_only_what_changed(client, first, tmp_path):
    """The exporter's unit changes for every shot: a new output folder, the same shared
    store, so each shot's solve, path and motion edits are served from the store."""
    root, _ = first
    opts = BatchOptions(template=TEMPLATE, shots=root / "shots.csv", out=root / "out_m",
                        sets=[*COMMON, "bvh.unit=m"], store=root / "out" / ".rotograph-cache",
                        progress=False)
    report = run_batch(opts, client=client)
    assert [o.status for o in report.outcomes] == ["done"] * 6 + ["failed"]
    for o in report.outcomes[:6]:
        st = o.result["stats"]
        for nid in (*UPSTREAM, "figure"):
            assert st[nid]["evals"] == 0 and st[nid]["store_hits"] == 1, (o.name, nid)
        # Writers whose inputs and params did not change put their stored files into the
        # new folder instead of rendering again; only the changed exporter runs.
        for nid in WRITERS:
            want = (1, 0) if nid == "bvh" else (0, 1)
            assert (st[nid]["evals"], st[nid].get("store_hits", 0)) == want, (o.name, nid)
        # The still-image source is stored as a reference to the picture (path and file
        # identity), opened again on reading: served like the rest.
        assert st["drawings"]["evals"] == 0 and st["drawings"]["store_hits"] == 1
    # Values decoded from the store give exactly the files a fresh run gives.
    ref = files_of(sequential_run(tmp_path / "w4", SHOTS["w4"], ("bvh.unit=m",)))
    got = files_of(root / "out_m" / "w4")
    assert got == ref and got["curve.bvh"] != files_of(root / "out" / "w4")["curve.bvh"]
    # Files placed from the store are recorded as their nodes' own: a later `rotograph run`
    # into this folder may replace them.
    from nodegraph.outputs import read_manifest, written_by_us

    owners = read_manifest(root / "out_m" / "w4")
    for name in (n for n in got if not n.startswith(".rotograph")):
        assert owners[name]["node"] in WRITERS and written_by_us(root / "out_m/w4" / name), name


def test_cache_keys_and_values_equal_across_processes(client, tmp_path):
    overrides = {**dict(c.split("=") for c in COMMON), "hip_sway.factor": "1.4"}

    def payload(where: str) -> dict:
        return {"shot": where, "document": TEMPLATE.read_text(encoding="utf-8"),
                "base_dir": str(TEMPLATE.parent), "overrides": overrides,
                "out_dir": str(tmp_path / where / "out"),
                "config": {"packs": [], "sys_path": [], "store": str(tmp_path / where / "s")}}

    here = tasks.run_shot(payload("here"))
    there = client.submit(tasks.run_shot, payload("there"), pure=False).result()
    assert here["status"] == there["status"] == "done" and there["worker"] != tasks.os.getpid()

    def entries(where: str) -> dict[str, str]:
        objects = tmp_path / where / "s" / "objects"
        docs = [json.loads(p.read_text()) for p in objects.glob("*/*/entry.json")]
        return {d["node"]: d["key"] for d in docs}

    keys = entries("here")
    # Every node (the image source as a reference): writers store their files too.
    assert set(keys) == set(Graph.load(TEMPLATE).nodes)
    assert keys == entries("there")
    assert ResultStore(tmp_path / "here" / "s").keys() == ResultStore(tmp_path / "there" /
                                                                      "s").keys()


def test_every_walk_cycle_value_round_trips_through_the_codec(tmp_path):
    g = Graph.load(TEMPLATE)
    g.out_dir = tmp_path
    g.set_param("preview", "every", 12)
    g.evaluate()
    stored = 0
    for nid in g.topological():
        outs = {o.name: g.value(f"{nid}.{o.name}") for o in g.nodes[nid].type.outputs}
        tree, arrays = codec.encode(outs)  # the still-image source as a reference
        back = codec.decode(json.loads(json.dumps(tree)), arrays)
        for port, v in outs.items():
            assert value_hash(back[port]) == value_hash(v), f"{nid}.{port}"
        stored += 1
    assert stored == len(g.nodes)
    poses = codec.decode(*codec.encode(g.value("solve2d.poses")))
    assert len({id(poses[k].skeleton) for k in poses}) == 1  # one skeleton, written once


def test_two_view_solve_split_in_chunks_gives_the_same_files(tmp_path, monkeypatch):
    """The two-view template's keyed solve (triangulate -> solve -> scale, 56 keys) in two
    chunks (run in turn here: same code as on workers) equals `rotograph run`."""
    monkeypatch.setattr(tasks, "_SIDE_COST", {})  # unmeasured: the sync is evaluated here
    monkeypatch.setattr(sinks, "_COSTS", {})  # the writers unmeasured: shared by inputs
    res = tasks.run_shot(two_view_split_payload(tmp_path))
    assert res["status"] == "done" and res["chunks"] == 2 and not res["chunk_errors"]
    assert res["primed_keys"] == {"triangulate": 56, "solve": 56, "scale": 56}
    assert res["stats"]["solve"]["keys"] == 0  # every key came from the chunks
    assert res["stats"]["sync"]["evals"] == 1  # the upstream ran once, not once per chunk
    # in-betweening interpolates, so it does not read the footage: the sync (only the
    # preview and interpolation after the region read it) ran beside the chunk tasks
    assert res["split_cpu_seconds"]["side"] >= res["stats"]["sync"]["cpu_seconds"] > 0
    # The chunk's worker is idle after its chunk: the exporters go there, from the stored
    # clip, while the preview (one writer stays: the one with the most inputs) runs here.
    assert res["sinks_remote"] == ["bvh", "gltf"] and res["sinks_local"] == ["preview"]
    assert not res["sink_errors"] and res["stats"]["bvh"]["evals"] == 0
    assert files_of(tmp_path / "tv") == two_view_reference(tmp_path / "ref")
