"""A split shot's writers shared with the idle worker by their measured costs, and the
store puts after the region made beside them: which writers go (`sinks.plan_by_cost`),
the puts kept back until the writers' task is sent (`tasks._DeferringStore`), the costs
learnt and kept with the store, and the files the same bytes whichever way it went."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_batch_templates import TWO_VIEW, files_of, two_view_reference, two_view_split_payload

from nodegraph import Graph
from nodegraph.batch import sinks, tasks
from nodegraph.batch.store import ResultStore
from nodegraph.hashing import value_hash

WRITERS = ["bvh", "gltf", "preview"]
EVERY_SOURCE = {"floor", "inbetween", "sync", "cameras"}


@pytest.fixture(autouse=True)
def _fresh_costs(monkeypatch):
    monkeypatch.setattr(sinks, "_COSTS", {})  # no costs another test's shots taught
    monkeypatch.setattr(tasks, "_SIDE_COST", {})  # nor a side cost: the sync runs here


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict[str, bytes]:
    return two_view_reference(tmp_path_factory.mktemp("ref") / "ref")


def _costs(preview: float, bvh: float = 1e-4, gltf: float = 1e-4, trace: float = 1e-5,
           puts: float = 0.0) -> dict:
    """Writers' costs as `sinks.record_costs` keeps them: CPU s per key."""
    return {"writers": {"preview": preview, "bvh": bvh, "gltf": gltf},
            "loaders": {"inbetween.trace": trace}, "fixed": 0.001, "puts": puts}


# the preview dearer than either exporter, and puts to make beside the writers that stay:
# the preview goes (with an exporter or not), one writer stays
PREVIEW_AWAY = _costs(3e-3, puts=6e-3)  # by margins no measured CPU beside them moves


def test_without_costs_the_writer_with_most_inputs_stays():
    g = Graph.load(TWO_VIEW)
    assert sinks.sink_writers(g) == WRITERS
    assert sinks.plan_by_cost(g, WRITERS, EVERY_SOURCE, None, 476) == \
        (["bvh", "gltf"], ["preview"]) == sinks.plan_remote(g, WRITERS, EVERY_SOURCE)
    # a cost missing for one writer: the same rule
    partial = {"writers": {"preview": 1e-3, "bvh": 1e-4}, "loaders": {}, "fixed": 0.0}
    assert sinks.plan_by_cost(g, WRITERS, EVERY_SOURCE, partial, 476)[0] == ["bvh", "gltf"]


def test_a_dear_writer_goes_and_the_cheap_ones_stay():
    g = Graph.load(TWO_VIEW)
    # the preview 0.6 s, the exporters 0.2 s each, and 0.3 s of puts to make here
    remote, local = sinks.plan_by_cost(g, WRITERS, EVERY_SOURCE, _costs(3e-4), 2016, 0.3)
    assert remote == ["preview"] and local == ["bvh", "gltf"]
    # with nothing else to do here, the exporters' 0.4 s against the preview's 0.6
    assert sinks.plan_by_cost(g, WRITERS, EVERY_SOURCE, _costs(3e-4), 2016)[0] == \
        ["bvh", "gltf"]
    # what its task must read first counts on its side: a dear trace keeps the preview here
    assert "preview" not in sinks.plan_by_cost(g, WRITERS, EVERY_SOURCE,
                                               _costs(3e-4, trace=1e-3), 2016, 0.3)[0]


def test_work_this_task_does_meanwhile_sends_more_but_one_writer_stays():
    g = Graph.load(TWO_VIEW)
    costs = _costs(2e-4, 1e-4, 1e-4)
    alone = sinks.plan_by_cost(g, WRITERS, EVERY_SOURCE, costs, 1000)[0]
    busy = sinks.plan_by_cost(g, WRITERS, EVERY_SOURCE, costs, 1000, here_s=0.25)
    sent = sum(costs["writers"][w] for w in busy[0])
    assert sent > sum(costs["writers"][w] for w in alone) and busy[1]  # never all of them
    assert sinks.plan_by_cost(g, WRITERS, EVERY_SOURCE, costs, 1000, here_s=100.0)[1]


def test_a_writer_told_to_stay_stays_and_the_others_may_all_go():
    """`stay`: the writers that need what is not evaluated yet (the late side task's sync
    and its view): they stay, and every other writer may go, since one stays anyway."""
    g = Graph.load(TWO_VIEW)
    assert sinks.plan_remote(g, WRITERS, EVERY_SOURCE, {"preview"}) == \
        (["bvh", "gltf"], ["preview"])
    # the preview dear enough to go, but kept: the exporters go, by cost or without one
    for costs in (_costs(3e-3, puts=6e-3), None):
        assert sinks.plan_by_cost(g, WRITERS, EVERY_SOURCE, costs, 2016, 0.3,
                                  stay={"preview"}) == (["bvh", "gltf"], ["preview"])
    assert sinks.plan_by_cost(g, WRITERS, EVERY_SOURCE, None, 476, stay=set(WRITERS)) == \
        ([], WRITERS)


def test_a_writer_whose_input_the_store_cannot_hold_stays():
    g = Graph.load(TWO_VIEW)
    remote, local = sinks.plan_by_cost(g, WRITERS, EVERY_SOURCE - {"sync"}, _costs(1e-3), 2016)
    assert "preview" in local and "preview" not in remote


def test_costs_are_kept_per_key_with_the_store_and_read_back(tmp_path):
    wid = "w" * 32
    sinks.record_costs(tmp_path, wid, 100, {"preview": 0.05, "bvh": 0.01},
                       {"inbetween.trace": 0.02}, fixed=0.004, puts=0.03)
    sinks.record_costs(tmp_path, wid, 200, {"gltf": 0.04})  # the rest kept
    sinks._COSTS.clear()  # another process: from the store's rates folder
    got = sinks.writer_costs(tmp_path, wid)
    assert got["writers"] == pytest.approx({"preview": 5e-4, "bvh": 1e-4, "gltf": 2e-4})
    assert got["loaders"] == pytest.approx({"inbetween.trace": 2e-4})
    assert got["fixed"] == pytest.approx(0.004) and got["puts"] == pytest.approx(3e-4)
    (tmp_path / "rates" / f"writers-{wid}.json").write_text(json.dumps(
        {"writers": {"bvh": -1.0}}))
    sinks._COSTS.clear()
    assert sinks.writer_costs(tmp_path, wid) is None  # not sane: measured again
    assert sinks.writer_costs(tmp_path, "x" * 32) is None


def test_deferred_puts_wait_for_flush(tmp_path):
    store = ResultStore(tmp_path / "s")
    d = tasks._DeferringStore(store)
    d.put("a", "t", b"\x01" * 16, {"v": 1}, {"v": value_hash(1)}, [])
    d.put("b", "t", b"\x03" * 16, {"v": 2}, {"v": value_hash(2)}, ["careful"])
    assert d.keys == {"a": b"\x01" * 16, "b": b"\x03" * 16}
    assert not store.has(b"\x01" * 16) and not store.has(b"\x03" * 16)
    d.flush({"a"})
    assert store.has(b"\x01" * 16) and not store.has(b"\x03" * 16)
    d.flush()
    assert store.get("b", "t", b"\x03" * 16) is not None and not d.pending
    assert store.get("b", "t", b"\x03" * 16)[2] == ["careful"]  # its warning kept


def _wid() -> str:
    """The writers' identity in the split test shot (its small preview's params)."""
    g = tasks.build_graph(two_view_split_payload(Path("unused")))
    return sinks.writers_id(g, sinks.sink_writers(g))


def test_the_preview_sent_away_gives_the_same_files(tmp_path, reference):
    """Measured dear, the preview goes to the idle worker (run in turn here: the same code
    as on a worker) with its footage, trace and rig read there; the exporters and the
    region's puts stay; the files equal `rotograph run`'s and every entry is stored."""
    sinks._COSTS[_wid()] = PREVIEW_AWAY
    res = tasks.run_shot(two_view_split_payload(tmp_path))
    assert res["status"] == "done" and res["chunks"] == 2 and not res["sink_errors"]
    assert "preview" in res["sinks_remote"] and res["sinks_local"]
    assert sorted(res["sinks_remote"] + res["sinks_local"]) == WRITERS
    assert res["stats"]["preview"]["evals"] == 0  # its files came from the store
    assert res["sinks_deferred_puts_cpu_seconds"] > 0
    for node in ("triangulate", "solve", "scale", "footholds", "floor"):
        assert res["stats"][node]["store_puts"] == 1, node  # kept back, then made
    assert files_of(tmp_path / "tv") == reference
    leftover = list((tmp_path / "store" / "chunks").glob("*")) \
        if (tmp_path / "store" / "chunks").is_dir() else []
    assert leftover == []  # the writers' inputs served their one task
    # what it cost is learnt for the next split: every writer and the preview's loaders
    learnt = sinks.writer_costs(tmp_path / "store", _wid())
    assert set(learnt["writers"]) == set(WRITERS)
    assert {"inbetween.trace", "sync.front", "cameras.rig", "floor.clip"} <= \
        set(learnt["loaders"])
    assert (tmp_path / "store" / "rates" / f"writers-{_wid()}.json").is_file()


def test_an_input_dearer_to_load_than_to_compute_is_computed_there(tmp_path, reference):
    """Decoding the in-betweened trace measured dearer than reading the trace file and
    in-betweening again: the writers' task evaluates those two itself (never from the
    store), and the files are the same bytes."""
    sinks._COSTS[_wid()] = _costs(3e-3, trace=1.0, puts=6e-3)
    res = tasks.run_shot(two_view_split_payload(tmp_path))
    assert res["status"] == "done" and not res["sink_errors"]
    assert "preview" in res["sinks_remote"] and res["sinks_computed"] == ["trace", "inbetween"]
    assert res["stats"]["inbetween"]["evals"] == 1  # here once, for the region
    assert files_of(tmp_path / "tv") == reference
    # what the task computed is not taken for its fixed cost
    assert sinks.writer_costs(tmp_path / "store", _wid())["fixed"] < 0.5


def test_a_lost_writers_task_is_computed_in_the_shot(tmp_path, reference, monkeypatch):
    sinks._COSTS[_wid()] = PREVIEW_AWAY

    def lost(payload):
        return {"status": "failed", "errors": [{"node": "", "message": "worker lost"}]}

    monkeypatch.setattr(tasks, "run_sinks", lost)
    res = tasks.run_shot(two_view_split_payload(tmp_path))
    assert res["status"] == "done" and "preview" in res["sinks_remote"]
    assert res["stats"]["preview"]["evals"] == 1  # computed here after all
    assert res["stats"]["scale"]["store_puts"] == 1
    assert files_of(tmp_path / "tv") == reference
    # a failed task teaches no cost of the writers it did not run
    assert sinks.writer_costs(tmp_path / "store", _wid())["writers"]["preview"] == \
        PREVIEW_AWAY["writers"]["preview"]


def test_a_whole_shot_teaches_the_writers_costs(tmp_path):
    payload = two_view_split_payload(tmp_path)
    payload["chunking"] = {"chunks": 1, "min_keys": 8}  # never split: computed whole
    res = tasks.run_shot(payload)
    assert res["status"] == "done" and not res.get("chunks")
    learnt = sinks.writer_costs(tmp_path / "store", _wid())
    assert set(learnt["writers"]) == set(WRITERS)
    assert all(v > 0 for v in learnt["writers"].values())


def test_costs_file_is_written_atomically(tmp_path):
    sinks.record_costs(tmp_path, "a" * 32, 10, {"bvh": 0.001})
    names = [p.name for p in Path(tmp_path / "rates").iterdir()]
    assert names == [f"writers-{'a' * 32}.json"]  # no temporary left behind


def test_on_a_cluster_the_preview_goes_to_the_other_worker(client, tmp_path, reference):
    """Two worker processes: with the writers' costs kept in the store (as an earlier shot
    measured them), the shot's worker sends the preview to the idle worker with its
    footage; the files equal `rotograph run`'s, and the task's way there is learnt."""
    from test_batch_templates import two_view_cluster_shot

    res = two_view_cluster_shot(client, tmp_path, {f"writers-{_wid()}.json": PREVIEW_AWAY})
    store = tmp_path / "out" / ".rotograph-cache"
    assert res["status"] == "done" and res["chunks"] == 2 and not res["sink_errors"]
    assert "preview" in res["sinks_remote"] and res["sink_worker"] != res["worker"]
    assert res["stats"]["preview"]["evals"] == 0
    assert files_of(tmp_path / "out" / "tv") == reference
    kept = json.loads((store / "rates" / f"writers-{_wid()}.json").read_text())
    assert kept["delay"] >= 0 and set(kept["writers"]) == set(WRITERS)


def test_a_worker_shares_by_the_costs_another_worker_kept_since(tmp_path):
    """Each worker keeps its own figures, but the store's are read each time: a worker
    does not go on sharing by an old measurement another worker has bettered."""
    wid = "b" * 32
    sinks.record_costs(tmp_path, wid, 10, {"preview": 0.01})
    mine = dict(sinks._COSTS)
    sinks._COSTS.clear()  # the other worker, its own process
    sinks.record_costs(tmp_path, wid, 10, {"preview": 0.03}, {"inbetween.trace": 0.02})
    sinks._COSTS.clear()
    sinks._COSTS.update(mine)  # back in the first one
    got = sinks.writer_costs(tmp_path, wid)
    assert got["writers"]["preview"] == pytest.approx(3e-3)
    assert got["loaders"] == pytest.approx({"inbetween.trace": 2e-3})
