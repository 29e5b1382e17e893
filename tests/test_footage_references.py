"""Footage in the batch result store: a reference (path, params, the files' identity),
never a live decoder or its frames. Reading it opens the footage again; footage that
changed or went since is a miss, never stale frames; footage read otherwise than it says
(notes the node warns) is not stored. With that, the two-view template's sync runs as a
task of its own on the idle worker from a split shot's start, and the files stay the same."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from test_batch_templates import (
    TWO_VIEW,
    files_of,
    two_view_cluster_shot,
    two_view_reference,
    two_view_split_payload,
)

import nodes.store_types as store_types
from nodegraph import Graph
from nodegraph.batch import chunking, sinks, tasks
from nodegraph.batch import value_codec as codec
from nodegraph.batch.store import ResultStore
from nodegraph.hashing import value_hash
from nodes.rotoscope import sync
from nodes.rotoscope.video_source import StaleFootage, open_source

GRAPHS = Path(__file__).resolve().parents[1] / "graphs"
DATA = GRAPHS / "data"


@pytest.fixture(autouse=True)
def _codecs():
    store_types.install()


def _views(front: str, side: str) -> sync.Views:
    return sync.views_in_sync({"front": open_source(front), "side": open_source(side)},
                              sync.Sync("front", {"front": 0, "side": 3}))


def test_views_round_trip_as_references_to_the_same_frames(tmp_path):
    front, side = shutil.copy(DATA / "walk_front.mp4", tmp_path), \
        shutil.copy(DATA / "walk_side.mp4", tmp_path)
    views = _views(front, side)
    value = {"views": views, "front": views["front"], "video": views["front"].source}
    tree, arrays = codec.encode(value)
    assert not arrays and "walk_front.mp4" in str(tree)  # a path and identity, no pixels
    back = codec.decode(tree, arrays)
    # one object met twice stays one (the sync's front output is its views' front)
    assert back["front"] is back["views"]["front"] and back["video"] is back["front"].source
    assert value_hash(back["views"]) == value_hash(views)
    assert back["views"]["side"].offset == 3 and list(back["views"]) == ["front", "side"]
    for n in (0, 17, 40):
        assert np.array_equal(back["views"]["side"].frame(n), views["side"].frame(n))


def test_a_reference_to_changed_or_missing_footage_is_a_miss(tmp_path):
    front, side = shutil.copy(DATA / "walk_front.mp4", tmp_path), \
        shutil.copy(DATA / "walk_side.mp4", tmp_path)
    encoded = codec.encode({"views": _views(front, side)})
    st = os.stat(side)
    os.utime(side, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # the same bytes, touched
    with pytest.raises(StaleFootage, match="changed"):
        codec.decode(*encoded)
    os.remove(side)
    with pytest.raises(StaleFootage, match="not found"):
        codec.decode(*encoded)
    # through the store: a miss (the entry goes), never a failed evaluation or old frames
    store = ResultStore(tmp_path / "store")
    shutil.copy(DATA / "walk_side.mp4", side)
    views = _views(front, side)
    key = bytes(16)
    store.put("sync", "rotoscope.sync", key, {"views": views}, {"views": value_hash(views)})
    got = store.get("sync", "rotoscope.sync", key)
    assert got is not None and value_hash(got[0]["views"]) == value_hash(views)
    Path(side).write_bytes(Path(front).read_bytes())  # another video under the same name
    assert store.get("sync", "rotoscope.sync", key) is None
    assert store.counts["sync"]["misses"] == 1


def test_pictures_keep_their_rate_and_footage_with_notes_is_not_stored(tmp_path):
    for i in (1, 2, 3, 5):  # picture 4 missing: the sequence holds picture 3 there
        cv2.imwrite(str(tmp_path / f"f_{i:04d}.png"), np.full((8, 8, 3), 40 * i, np.uint8))
    seq = open_source(str(tmp_path / "f_%04d.png"), fps=12.0)
    assert seq.notes()  # it warns of the missing picture in every run
    with pytest.raises(codec.Uncodable):
        codec.encode(seq)
    (tmp_path / "f_0005.png").unlink()
    seq = open_source(str(tmp_path / "f_%04d.png"), fps=12.0)
    back = codec.decode(*codec.encode(seq))
    assert (back.kind, back.fps, back.n_frames) == ("sequence", 12.0, 3)
    assert np.array_equal(back.frame(2), seq.frame(2))
    guessed = open_source(str(tmp_path / "f_%04d.png"))  # no rate given: says it guessed
    assert guessed.notes()
    with pytest.raises(codec.Uncodable):
        codec.encode(guessed)
    still = open_source(str(DATA / "walk_drawings.png"))
    assert codec.decode(*codec.encode(still)).content_key() == still.content_key()


def _rid() -> str:
    g = Graph.load(TWO_VIEW)
    return tasks._region_id(g, chunking.find_region(g))


def _sync_read_after_the_region(payload: dict) -> dict:
    """The payload with interpolation's rate read from the synced view (as the template
    had it before 2026-12-18, and a user's graph may): the sync is then needed before the
    writers, so it goes ahead at the shot's start."""
    doc = json.loads(payload["document"])
    doc["links"] = [["sync.front", dst] if dst == "interpolate.video" else [src, dst]
                    for src, dst in doc["links"]]
    return {**payload, "document": json.dumps(doc)}


def _marks(res: dict) -> list[str]:
    return [e[0] for e in res["timeline"]]


def test_the_sync_as_a_task_of_its_own_gives_the_same_files(tmp_path, monkeypatch):
    """Once the side nodes are known to cost enough, a split shot sends them as a task of
    their own (run in turn here: the same code as on a worker); on the template only the
    preview reads the sync, so it goes after the chunk tasks (the video source the
    interpolation reads its rate from is opened here). The shot's task reads the sync's
    values (footage reopened) and plot from the store, and the files equal
    `rotograph run`'s."""
    monkeypatch.setattr(tasks, "_SIDE_COST", {_rid(): 0.2})
    monkeypatch.setattr(tasks, "_REGION_RATE", {})
    monkeypatch.setattr(tasks, "_SPLIT_COST", {})
    monkeypatch.setattr(sinks, "_COSTS", {})  # the writers unmeasured: shared by inputs
    res = tasks.run_shot(two_view_split_payload(tmp_path))
    assert res["status"] == "done" and res["chunks"] == 2 and not res["chunk_errors"]
    assert res["side_remote"] == res["side_stored"] == ["side", "sync"]
    assert _marks(res).index("submit") < _marks(res).index("side_submit")
    assert not res["side_errors"]
    # the shot's task did not evaluate the sync: it read it (and its plot) from the store
    assert res["stats"]["sync"]["evals"] == 0 and res["stats"]["sync"]["store_hits"] == 1
    assert res["split_cpu_seconds"]["side"] < 0.01
    assert res["sinks_remote"] == ["bvh", "gltf"] and res["sinks_local"] == ["preview"]
    assert tasks._SIDE_COST[_rid()] == pytest.approx(res["side_task_cpu_seconds"], abs=1e-3)
    assert "sync_sync.png" in files_of(tmp_path / "tv")
    assert files_of(tmp_path / "tv") == two_view_reference(tmp_path / "ref")


def test_a_sync_read_before_the_writers_goes_ahead_at_the_start(tmp_path, monkeypatch):
    """Where a node after the region reads the sync, the side task is sent at the shot's
    start, before the upstream and the chunk tasks, with every side node; the files are
    those of the same graph run whole."""
    monkeypatch.setattr(tasks, "_SIDE_COST", {_rid(): 0.2})
    monkeypatch.setattr(tasks, "_REGION_RATE", {})
    monkeypatch.setattr(tasks, "_SPLIT_COST", {})
    monkeypatch.setattr(sinks, "_COSTS", {})
    payload = _sync_read_after_the_region(two_view_split_payload(tmp_path))
    res = tasks.run_shot(payload)
    assert res["status"] == "done" and res["chunks"] == 2 and not res["chunk_errors"]
    assert res["side_remote"] == res["side_stored"] == ["front", "side", "sync"]
    assert _marks(res).index("side_submit") < _marks(res).index("upstream")
    whole = tasks.run_shot({**payload, "out_dir": str(tmp_path / "whole"),
                            "config": {**payload["config"], "store": str(tmp_path / "s2")},
                            "chunking": None})
    assert whole["status"] == "done"
    assert files_of(tmp_path / "tv") == files_of(tmp_path / "whole")


def test_a_shot_not_worth_splitting_still_sends_the_sync_to_an_idle_worker(tmp_path,
                                                                           monkeypatch):
    """Judged not worth splitting, the shot still sends the side nodes only writers read
    as a task of their own (run in turn here, when awaited) and evaluates the region and
    what follows it meanwhile; it reads the sync from the store, and the files equal
    `rotograph run`'s."""
    monkeypatch.setattr(tasks, "_SIDE_COST", {_rid(): 0.2})
    monkeypatch.setattr(tasks, "_REGION_RATE", {_rid(): 1e-3})
    monkeypatch.setattr(tasks, "_SPLIT_COST", {})
    payload = two_view_split_payload(tmp_path)
    payload["chunking"] = {**payload["chunking"], "min_gain": 100.0}
    res = tasks.run_shot(payload)
    assert res["status"] == "done" and res["split"].startswith("not worth it")
    assert "chunks" not in res and res["side_remote"] == res["side_stored"] == ["side", "sync"]
    marks = _marks(res)
    assert marks.index("side_submit") < marks.index("beside_side") < marks.index("side_wait")
    assert res["stats"]["sync"]["evals"] == 0 and res["stats"]["sync"]["store_hits"] == 1
    assert res["stats"]["solve"]["keys"] > 0  # the region was computed here, whole
    assert files_of(tmp_path / "tv") == two_view_reference(tmp_path / "ref")


def test_only_side_nodes_no_node_but_a_writer_reads_go_late():
    """The template: the preview alone reads the sync (and its side view); interpolation
    reads the front video's rate, so that source stays with the shot."""
    g = Graph.load(TWO_VIEW)
    assert tasks._writers_side(g) == ["side", "sync"]
    g.disconnect("interpolate.video")
    g.connect("sync.front", "interpolate.video")
    assert tasks._writers_side(g) == []


def test_side_nodes_go_ahead_only_once_known_to_cost_enough(tmp_path, monkeypatch):
    """Unmeasured, or cheaper than a task's round trip: evaluated here beside the chunks."""
    g = Graph.load(TWO_VIEW)
    store = ResultStore(tmp_path / "store")
    payload = {"shot": "s", "config": {}}
    tl = tasks.Timeline()
    monkeypatch.setattr(tasks, "_SIDE_COST", {})
    monkeypatch.setattr(tasks, "_REGION_RATE", {"x": 1e-3})  # loads no rates from the store
    assert tasks._fork_side(payload, g, store, tl) is None
    monkeypatch.setitem(tasks._SIDE_COST, _rid(), tasks.SIDE_TASK_MIN_S / 2)
    assert tasks._fork_side(payload, g, store, tl) is None
    g.set_param("inbetween", "mode", "track")  # in-betweening then reads the sync
    monkeypatch.setitem(tasks._SIDE_COST, _rid(), 1.0)
    assert tasks._fork_side(payload, g, store, tl) is None


def test_a_chunk_task_behind_the_side_task_takes_fewer_keys(monkeypatch):
    """The side nodes ahead on the chunk task's worker delay its chunk by what is left of
    them: the task's own chunk takes that many seconds' more keys, both still ending
    together; the saving no longer counts the side as serial (it runs beside either way)."""
    monkeypatch.setitem(tasks._REGION_RATE, "r", 1e-3)
    monkeypatch.setitem(tasks._SPLIT_COST, "r", {"chunk_key": 1.5e-3, "prime_key": 1e-4})
    monkeypatch.setitem(tasks._SIDE_COST, "r", 0.2)
    here = tasks._own_weight("r", 476, 2)
    w = tasks._own_weight("r", 476, 2, away=0.1)
    task_keys = 476 / (w + 1)
    assert w > here
    assert 1e-3 * w * task_keys == pytest.approx(1.5e-3 * task_keys + tasks.CHUNK_TASK_S + 0.1)
    saving = tasks._split_saving("r", 476, 2, away=0.1)
    assert saving == pytest.approx(0.476 - 1e-3 * w * task_keys - 1e-4 * task_keys
                                   - tasks.SPLIT_FIXED_S)


def test_on_a_cluster_the_sync_goes_ahead_to_the_other_worker(client, tmp_path):
    """Two worker processes: with the region's side cost kept in the store (as an earlier
    shot measured it), the shot's worker sends its chunk task to the other worker, then
    the sync, which only the preview reads, to queue there behind it, and then, before it
    waits for the sync, the writers that do not read it (the exporters), to queue behind
    the sync; the files equal `rotograph run`'s."""
    res = two_view_cluster_shot(client, tmp_path, {f"{_rid()}.json": {"rate": 1e-3,
                                                                       "side": 0.2}})
    assert res["status"] == "done" and res["chunks"] == 2 and not res["chunk_errors"]
    assert res["side_remote"] == res["side_stored"] == ["side", "sync"]
    # sent after the chunk task, to queue behind it (loose: on this short clip the shot's
    # worker, waiting for the chunk, may take it over, so where it ran is not asserted)
    assert _marks(res).index("submit") < _marks(res).index("side_submit")
    assert _marks(res).index("sinks_submit") < _marks(res).index("side_wait")
    assert res["sinks_remote"] == ["bvh", "gltf"] and res["sinks_local"] == ["preview"]
    assert res["stats"]["sync"]["evals"] == 0 and res["stats"]["sync"]["store_hits"] == 1
    assert res["stats"]["bvh"]["evals"] == res["stats"]["gltf"]["evals"] == 0
    assert files_of(tmp_path / "out" / "tv") == two_view_reference(tmp_path / "ref")


def test_one_thread_reading_a_reference_twice_gets_one_source(tmp_path):
    """A source's entry and the sync's views of it, read in one shot, share one decoder (as
    computed); a file changed in between is opened again, or refused."""
    front = shutil.copy(DATA / "walk_front.mp4", tmp_path)
    encoded = codec.encode(open_source(front))
    a, b = codec.decode(*encoded), codec.decode(*encoded)
    assert a is b
    st = os.stat(front)
    os.utime(front, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    with pytest.raises(StaleFootage):
        codec.decode(*encoded)


def test_side_nodes_the_store_could_not_hold_are_not_sent_ahead_again(tmp_path, monkeypatch):
    """Footage with notes is not stored, so a sync of it that ran ahead would run again in
    the shot's task: once seen, this process evaluates that region's side nodes here."""
    g = Graph.load(TWO_VIEW)
    rid = _rid()
    monkeypatch.setattr(tasks, "_SIDE_COST", {rid: 0.2})
    monkeypatch.setattr(tasks, "_REGION_RATE", {rid: 1e-3})
    monkeypatch.setattr(tasks, "_SIDE_UNSTORED", set())
    job = tasks._SideJob(rid, ["front", "side", "sync"], None, None, None,
                         {"status": "done", "stored": ["front", "side"], "cpu_seconds": 0.3,
                          "errors": []})
    job.finish(tasks.Timeline())
    store = ResultStore(tmp_path / "store")
    assert tasks._fork_side({"shot": "s", "config": {}}, g, store, tasks.Timeline()) is None
