"""The split's pool: the last keys, in pieces whichever chunk is done first takes next."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from test_batch_templates import files_of, two_view_reference, two_view_split_payload
from test_batch_units import _payload

from nodegraph.batch import chunking, tasks
from nodegraph.batch.store import ResultStore


@pytest.fixture(autouse=True)
def _no_rates(monkeypatch):
    """Each test starts with no region measured in this process (a split learns rates
    that would decide the next test's pool otherwise)."""
    for name in ("_REGION_RATE", "_SPLIT_COST", "_SIDE_COST"):
        monkeypatch.setattr(tasks, name, {})


def test_the_pool_is_the_last_keys_in_pieces_of_decreasing_size_with_their_halos():
    keys = list(range(100, 200))
    pool = chunking.plan_pool(keys, 70, 2, 4)
    assert [p["keys"] for p in pool] == [keys[70:82], keys[82:91], keys[91:97], keys[97:]]
    assert pool[1]["slice"] == keys[80:93] and pool[-1]["slice"] == keys[95:]
    assert chunking.plan_pool(keys, 98, 0, 4) == [{"keys": [198], "slice": [198]},
                                                  {"keys": [199], "slice": [199]}]
    assert chunking.plan_pool(keys, 100, 1, 4) == []
    # the chunks before it own the rest, their halos reaching into it
    chunks = chunking.plan_chunks(keys, 2, 2, stop=70)
    assert [c["keys"] for c in chunks] == [keys[:35], keys[35:70]]
    assert chunks[1]["slice"] == keys[33:72]


def test_a_piece_is_claimed_once_and_again_only_by_the_same_claimant(tmp_path):
    store = ResultStore(tmp_path / "store")
    assert store.claim("shot-1-pool0", "shot-1-1")
    assert store.claim("shot-1-pool0", "shot-1-1")  # its task run again after a lost worker
    assert not store.claim("shot-1-pool0", "shot")
    assert store.claim("shot-1-pool1", "shot") and not store.claim("shot-1-pool1", "shot-1-1")
    store.drop_chunks("shot-1-pool0")
    assert [p.name for p in (tmp_path / "store" / "chunks").iterdir()] == ["shot-1-pool1.claim"]


def test_a_claim_the_store_cannot_make_is_no_ones(tmp_path):
    (tmp_path / "store").mkdir()
    (tmp_path / "store" / "chunks").write_text("not a folder")
    assert not ResultStore(tmp_path / "store").claim("x-pool0", "shot")


def _reference(tmp_path: Path, p: dict) -> bytes:
    g = tasks.build_graph(p)
    g.out_dir = tmp_path / "ref"
    g.evaluate()
    return (tmp_path / "ref/series.txt").read_bytes()


def test_the_chunk_task_takes_the_pieces_the_shots_task_leaves(tmp_path, monkeypatch):
    """Run in turn here, the shot's task takes every piece first; with it taking none, the
    chunk task computes them after its own keys, all but the last (the shot's: a chunk
    task's keys must still be stored and sent back), and the shot is the same."""
    monkeypatch.setattr(tasks, "_take_pool", lambda *a: [])
    p = _payload(tmp_path, {"src.frames": "40"}, chunking={"chunks": 2, "min_keys": 3})
    final = tasks.run_shot(p)
    assert final["status"] == "done" and not final["chunk_errors"]
    assert final["pool_keys"] == [5, 3, 3, 1] and final["pool_taken"] == [1, 1, 1, None]
    assert final["primed_keys"] == {"solve": 39, "smooth": 39}
    assert final["stats"]["solve"]["keys"] == 1  # the last piece, left to the shot: here
    assert final["chunk_owned_keys"][1] == 39 - final["chunk_owned_keys"][0]
    assert Path(final["files"][0]).read_bytes() == _reference(tmp_path, p)
    assert not list((tmp_path / "store" / "chunks").iterdir())  # claims dropped too


def test_a_chunk_task_run_again_takes_its_own_pieces_and_no_others(tmp_path, monkeypatch):
    monkeypatch.setattr(tasks, "_take_pool", lambda *a: [])
    runs: list[dict] = []
    run_chunk = tasks.run_chunk

    def twice(payload: dict) -> dict:
        runs.append(run_chunk(payload))
        runs.append(run_chunk({**payload, "name": payload["name"] + "-other"}))
        runs.append(run_chunk(payload))  # as Dask runs it again after losing its worker
        return runs[-1]

    monkeypatch.setattr(tasks, "run_chunk", twice)
    p = _payload(tmp_path, {"src.frames": "40"}, chunking={"chunks": 2, "min_keys": 3})
    final = tasks.run_shot(p)
    assert [r["pool_taken"] for r in runs] == [[0, 1, 2], [], [0, 1, 2]]
    assert runs[1]["owned_keys"] == 40 - 12 - final["chunk_owned_keys"][0]
    assert Path(final["files"][0]).read_bytes() == _reference(tmp_path, p)


def test_a_piece_nobody_took_is_computed_by_the_shot(tmp_path, monkeypatch):
    """A claim nobody gets (a store folder it cannot write): the shot's own evaluation
    computes those keys, and the files are the same."""
    monkeypatch.setattr(ResultStore, "claim", lambda self, name, who: False)
    p = _payload(tmp_path, {"src.frames": "40"}, chunking={"chunks": 2, "min_keys": 3})
    final = tasks.run_shot(p)
    assert final["pool_taken"] == [None] * 4
    assert final["stats"]["solve"]["keys"] == 12  # the pool's keys
    assert Path(final["files"][0]).read_bytes() == _reference(tmp_path, p)


@pytest.mark.parametrize("share", [0.0, 2.0, -1.0])
def test_the_plans_pool_share_is_kept_within_bounds(tmp_path, share):
    p = _payload(tmp_path, {"src.frames": "40"},
                 chunking={"chunks": 2, "min_keys": 2, "pool": share})
    final = tasks.run_shot(p)
    assert final["status"] == "done" and final["primed_keys"] == {"solve": 40, "smooth": 40}
    assert sum(final["pool_keys"]) == {0.0: 0, 2.0: 36, -1.0: 0}[share]
    assert Path(final["files"][0]).read_bytes() == _reference(tmp_path, p)


def test_the_two_view_templates_pool_taken_by_its_chunk_task_gives_the_same_files(
        tmp_path, monkeypatch):
    monkeypatch.setattr(tasks, "_take_pool", lambda *a: [])
    final = tasks.run_shot(two_view_split_payload(tmp_path))
    assert final["status"] == "done" and final["chunks"] == 2 and not final["chunk_errors"]
    assert final["pool_taken"][:-1] == [1] * (len(final["pool_taken"]) - 1)
    assert final["stats"]["solve"]["keys"] == final["pool_keys"][-1]  # the shot's piece
    assert files_of(tmp_path / "tv") == two_view_reference(tmp_path / "ref")


def test_warnings_given_for_keys_a_chunk_computed_are_the_shots(tmp_path, monkeypatch):
    """A keyed node's per-key warnings (in compute_key) reach the shot's result, and the
    store's entry, whichever chunk or pool piece computed the key: as when run whole."""
    monkeypatch.setattr(tasks, "_take_pool", lambda *a: [])  # the chunk task takes them
    over = {"src.frames": "40", "solve.warn_every": "7"}
    whole = tasks.run_shot(_payload(tmp_path / "w", over))
    want = [f"key {k} warned" for k in range(0, 40, 7)]
    assert whole["warnings"]["solve"] == want
    p = _payload(tmp_path, over, chunking={"chunks": 2, "min_keys": 3})
    split = tasks.run_shot(p)
    assert split["chunks"] == 2 and split["stats"]["solve"]["keys"] == 1  # the last piece
    assert sorted(split["warnings"]["solve"]) == sorted(want)
    again = tasks.run_shot(p)  # served by the store: its entry kept them
    assert again["stats"]["solve"]["store_hits"] == 1
    assert sorted(again["warnings"]["solve"]) == sorted(want)


def test_a_claim_a_crashed_shot_left_is_removed_with_the_stale_chunks(tmp_path):
    from nodegraph.batch import eviction

    store = ResultStore(tmp_path / "store")
    assert store.claim("old-pool0", "shot") and store.claim("new-pool0", "shot")
    chunks = tmp_path / "store" / "chunks"
    (chunks / "old.in").mkdir()
    for name in ("old-pool0.claim", "old.in"):
        os.utime(chunks / name, (1.0, 1.0))
    eviction.evict(tmp_path / "store", None)
    assert [p.name for p in chunks.iterdir()] == ["new-pool0.claim"]


def _worth_taking(*args: object) -> bool:
    """Whether a chunk task takes the piece (`tasks._pool_weighing`: way back < left)."""
    back, left = tasks._pool_weighing(*args)
    return back < left


RULE = {"own_key": 1e-3, "own_start": 100.0, "own_cpu": 0.0, "put_key": 1e-4, "delay": 0.01,
        "away": 0.0}
PIECES = [{"keys": list(range(n))} for n in (40, 30, 20, 10)]


def test_a_piece_is_worth_taking_while_the_rest_would_keep_the_shot_busier():
    """Left to the shot, the 100 keys take it 0.1 s; taken, the 40 keys delay the chunk's
    way back by 40 of its keys' work, the puts of its 140 and the way: 0.064 s here."""
    assert _worth_taking(RULE, PIECES, 100, 1e-3, 1.0, 100.0)
    # dearer keys in the chunk task (0.002 s): its way back is longer than 0.1 s
    assert not _worth_taking(RULE, PIECES, 100, 2e-3, 1.0, 100.0)
    # the last piece alone: 10 keys here, 10 keys' way back there plus the puts and delay
    assert not _worth_taking(RULE, PIECES[3:], 100, 1e-3, 1.0, 100.0)
    # a late side task's excess on the chunk's worker counts against taking
    assert not _worth_taking({**RULE, "away": 0.05}, PIECES, 100, 1e-3, 1.0, 100.0)


def test_the_shots_own_chunk_still_running_counts_as_its_work():
    rule = {**RULE, "own_cpu": 0.05}  # its own chunk ends at 100.05 (on an idle machine)
    assert _worth_taking(rule, PIECES[3:], 100, 1e-3, 1.0, 100.0)
    assert not _worth_taking(rule, PIECES[3:], 100, 1e-3, 1.0, 100.05)
    # a machine twice as slow stretches the shot's chunk as much: still busy at 100.05
    assert _worth_taking(rule, PIECES[3:], 100, 1e-3, 2.0, 100.05)
    # a clock far behind the shot's (another machine's) counts its chunk once at most
    assert not _worth_taking(rule, PIECES[3:], 100, 5e-3, 1.0, 90.0)


def test_the_late_side_tasks_excess_is_what_it_takes_beyond_the_chain_after_the_region():
    rid = "r"
    tasks._SIDE_COST[rid] = 0.2
    tasks._SPLIT_COST[rid] = {"chunk_key": 1e-3, "prime_key": 1e-4, "delay": 0.01}
    assert tasks._late_away(rid, 400, 2) == 0.0  # the chain after it not measured yet
    tasks.record_after(rid, 0.12, 400)
    # 0.2 s of side task against 0.12 s of chain, 0.02 s of priming 200 keys, 0.01 s way
    assert tasks._late_away(rid, 400, 2) == pytest.approx(0.05)
    # the chain grows with the clip, the side task (a sync's scan) does not
    assert tasks._late_away(rid, 800, 2) == 0.0
    tasks.record_after(rid, 0.3, 400)
    assert tasks._late_away(rid, 400, 2) == 0.0
    # the shot's own chunk takes more keys when the chunk task's worker has that to do
    tasks._REGION_RATE[rid] = 1e-3
    tasks.record_after(rid, 0.12, 400)
    assert tasks._own_weight(rid, 400, 2, tasks._late_away(rid, 400, 2)) > \
        tasks._own_weight(rid, 400, 2, 0.0)


def test_a_split_learns_what_a_chunk_tasks_keys_cost_to_store_and_keeps_it(tmp_path):
    rid = "r"
    tasks.record_after(rid, 0.1, 1000)
    done = {"status": "done", "keys_computed": {"solve": 120}, "owned_keys": 100,
            "cpu_seconds": 0.2, "timeline": [["evaluate", 0, 1, 0.15, 0.15],
                                             ["put", 1, 2, 0.02, 0.02]]}
    tasks.record_split_cost(rid, [done], 0.005, 0.01)
    cost = tasks._SPLIT_COST[rid]
    assert cost["put_key"] == pytest.approx(2e-4) and cost["after_key"] == pytest.approx(1e-4)
    assert cost["delay"] == 0.01
    tasks._REGION_RATE[rid] = 1e-3
    store = ResultStore(tmp_path / "store")
    tasks.save_rates(store, rid)
    tasks._REGION_RATE.clear()
    tasks._SPLIT_COST.clear()
    tasks.load_rates(store, rid)
    assert tasks._SPLIT_COST[rid]["put_key"] == pytest.approx(2e-4)
    assert tasks._SPLIT_COST[rid]["after_key"] == pytest.approx(1e-4)
    rule = tasks._pool_rule(rid, True, 400, 2, 150)
    assert rule["own_key"] == 1e-3 and rule["own_cpu"] == pytest.approx(0.15)
    assert rule["put_key"] == pytest.approx(2e-4) and rule["delay"] == 0.01


def test_a_chunk_task_leaves_the_pool_to_the_shot_when_its_way_back_is_longer(
        tmp_path, monkeypatch):
    """With the region's rates known, a chunk task takes a piece only where that ends the
    split sooner; here its way back is long, so the shot's evaluation computes every
    piece (its task taking none), and the files are the same."""
    monkeypatch.setattr(tasks, "_take_pool", lambda *a: [])
    monkeypatch.setattr(tasks, "_pool_rule", lambda *a: {**RULE, "delay": 10.0})
    p = _payload(tmp_path, {"src.frames": "40"}, chunking={"chunks": 2, "min_keys": 3})
    final = tasks.run_shot(p)
    assert final["status"] == "done" and final["pool_taken"] == [None] * 4
    assert final["stats"]["solve"]["keys"] == sum(final["pool_keys"])
    assert Path(final["files"][0]).read_bytes() == _reference(tmp_path, p)


def test_a_chunk_task_whose_way_back_is_short_takes_the_last_piece_too(tmp_path, monkeypatch):
    monkeypatch.setattr(tasks, "_take_pool", lambda *a: [])
    monkeypatch.setattr(tasks, "_pool_rule", lambda *a: {**RULE, "own_key": 10.0})
    p = _payload(tmp_path, {"src.frames": "40"}, chunking={"chunks": 2, "min_keys": 3})
    final = tasks.run_shot(p)
    assert final["status"] == "done" and final["pool_taken"] == [1] * 4
    assert final["stats"]["solve"]["keys"] == 0
    assert Path(final["files"][0]).read_bytes() == _reference(tmp_path, p)


def test_a_piece_the_shot_took_keeps_it_busy_until_it_is_computed():
    """A claim's time and the piece's keys at the shot's rate: how long the shot's task is
    still busy with it (never more than the piece's length, whatever the clocks say)."""
    piece = {"keys": list(range(40))}  # 0.04 s at RULE's 1 ms a key
    assert tasks._busy_until(RULE, piece, 100.0, 1.0, 100.01) == pytest.approx(100.04)
    assert tasks._busy_until(RULE, piece, 100.0, 2.0, 100.01) == pytest.approx(100.08)
    assert tasks._busy_until(RULE, piece, 100.0, 1.0, 100.5) == pytest.approx(100.5)
    assert tasks._busy_until(RULE, piece, 150.0, 1.0, 100.0) == pytest.approx(100.04)
    # the last piece alone is not worth taking, but with the shot busy for 0.05 s it is
    last = PIECES[3:]
    assert not _worth_taking(RULE, last, 100, 1e-3, 1.0, 100.0)
    assert _worth_taking(RULE, last, 100, 1e-3, 1.0, 100.0, 100.05)
