"""The split's pool: the last keys, in pieces whichever chunk is done first takes next."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from test_batch_templates import files_of, two_view_reference, two_view_split_payload
from test_batch_units import _payload

from nodegraph.batch import chunking, tasks
from nodegraph.batch.store import ResultStore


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
