"""Batch pieces without Dask: codec, store, shots, region detection, in-process chunking."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
import test_batch_pack as pack

from nodegraph import Graph, Keyed, Registry
from nodegraph.batch import chunking, tasks
from nodegraph.batch import value_codec as codec
from nodegraph.batch.manifest import shot_digest
from nodegraph.batch.shots import ShotsError, read_shots, resolve_overrides
from nodegraph.batch.store import ENTRY_SUFFIX, ResultStore

TESTS = str(Path(__file__).parent)


def _registry() -> Registry:
    reg = Registry()
    pack.register(reg)
    return reg


def _payload(tmp_path: Path, overrides: dict, name: str = "a", **extra) -> dict:
    cfg = {"packs": ["test_batch_pack:register"], "sys_path": [TESTS],
           "store": str(tmp_path / "store")}
    return {"shot": name, "document": json.dumps(pack.template_document()),
            "base_dir": str(tmp_path), "overrides": overrides,
            "out_dir": str(tmp_path / "out" / name), "config": cfg, **extra}


def test_codec_round_trips_values_and_their_hashes():
    from nodegraph.hashing import value_hash

    pack.register(Registry())
    value = {"f": 0.1, "nan": math.nan, "t": (1, "x", None), "b": b"\x00\xff", 3: [True],
             "big": np.arange(3000.0).reshape(1000, 3), "small": np.eye(3, dtype=np.float32),
             "k": Keyed({2: np.ones(2), 5: 1.5}, meta={"n": 2}),
             "s": pack.Series("walk", np.zeros((2, 3))), "g": np.float32(2.5), "set": {1, 2}}
    tree, arrays = codec.encode(value)
    back = codec.decode(json.loads(json.dumps(tree)), arrays)
    assert len(arrays) == 1  # only the big array goes to its own .npy
    for key in value:
        if key != "nan":
            assert value_hash(back[key]) == value_hash(value[key]), key
    assert math.isnan(back["nan"]) and isinstance(back["s"], pack.Series)
    assert back["small"].dtype == np.float32 and back["t"] == (1, "x", None)


def test_codec_tree_format_and_registered_subclasses_of_builtins():
    """The tree the store writes (exact types first is only faster, never another format);
    a registered subclass of dict goes through its codec, one of Keyed stays a Keyed."""
    tree, _ = codec.encode({"a": [1.5, math.inf, None], 2: ("x", True)})
    assert tree == {"$": "dict", "k": ["a", 2],
                    "v": [[1.5, {"$": "float", "v": "inf"}, None],
                          {"$": "tuple", "v": ["x", True]}]}
    # flat dicts, lists and tuples (no call per item) give the same tree as item by item
    assert codec.encode({"a": 1.0, "b": "x", 3: None, "t": True})[0] == \
        {"$": "dict", "k": ["a", "b", 3, "t"], "v": [1.0, "x", None, True]}
    assert codec.encode([1, 2.5, "z"])[0] == [1, 2.5, "z"]
    assert codec.encode({"n": math.nan})[0] == {"$": "dict", "k": ["n"],
                                                "v": [{"$": "float", "v": "nan"}]}
    assert codec.encode({"i": np.int64(3)})[0]["v"] == [{"$": "np", "dtype": "<i8", "v": 3}]

    class Tagged(dict):
        pass

    codec.register_codec(Tagged, lambda v: {"never": "used"}, lambda d: Tagged(), "test.Tagged")
    assert codec.encode(Tagged(a=1))[0] == {"$": "obj", "t": "test.Tagged", "n": 0,
                                              "v": {"$": "dict", "k": ["never"], "v": ["used"]}}

    class TaggedKeys(Keyed):
        pass

    codec.register_codec(TaggedKeys, lambda v: None, lambda d: None, "test.TaggedKeys")
    assert codec.encode(TaggedKeys({1: 2.0}))[0]["$"] == "keyedc"  # as a Keyed, by column


def test_codec_packs_a_dict_of_small_arrays_of_one_shape_into_one_block():
    """A key's segments per link are one base64 block, decoded to equal, separate,
    writable arrays (hashes equal); mixed shapes, dtypes or an odd value stay per entry."""
    from nodegraph.hashing import value_hash

    segs = {"Hips": np.arange(4.0).reshape(2, 2), "Spine": np.eye(2)[:, ::-1],
            "Head": np.full((2, 2), -0.5)}
    tree, arrays = codec.encode(segs)
    assert tree["$"] == "ndd" and tree["k"] == ["Hips", "Spine", "Head"] and not arrays
    back = codec.decode(json.loads(json.dumps(tree)), arrays)
    assert list(back) == list(segs) and value_hash(back) == value_hash(segs)
    back["Hips"][0, 0] = 9.0  # its own memory, not a view of a neighbour's
    assert back["Spine"][0, 1] == 1.0 and back["Hips"].flags.c_contiguous
    for mixed in ({"a": np.zeros(2), "b": np.zeros(3)}, {"a": np.zeros(2), "b": 1.0},
                  {"a": np.zeros(2), "b": np.zeros(2, np.float32)}, {"a": np.zeros(2)},
                  {"a": np.zeros(0), "b": np.zeros(0)}):
        tree, arrays = codec.encode(mixed)
        assert tree["$"] == "dict"
        assert value_hash(codec.decode(json.loads(json.dumps(tree)), arrays)) == \
            value_hash(mixed)


def test_codec_refuses_what_it_cannot_store_safely():
    class Opaque:
        pass

    for bad in (Opaque(), np.array([object()], dtype=object), [1, Opaque()]):
        with pytest.raises(codec.Uncodable):
            codec.encode(bad)
    with pytest.raises(ValueError, match="no codec registered"):
        codec.decode({"$": "obj", "t": "os.system", "v": "echo"}, [])


def test_store_put_get_is_keyed_by_content_and_skips_uncodable(tmp_path):
    from nodegraph.hashing import value_hash

    store = ResultStore(tmp_path, skip_types={"bt.write"})
    key = bytes(range(16))
    first, second = np.arange(5), np.arange(9)
    store.put("n", "bt.collect", key, {"x": first}, {"x": value_hash(first)})
    store.put("other", "bt.collect", key, {"x": second}, {"x": value_hash(second)})  # first wins
    outs, hashes, warned = store.get("m", "bt.collect", key)
    assert list(outs["x"]) == [0, 1, 2, 3, 4] and hashes == {"x": value_hash(first)}
    assert warned == []
    assert store.get("m", "bt.solve", key) is None  # same key, other type: not served
    store.put("w", "bt.write", key[::-1], {"files": []}, {})
    store.put("u", "bt.collect", key[::-1], {"x": object()}, {"x": b"0" * 16})
    # A value that does not come back as the engine hashed it is never served: the check
    # is made on reading (once; the entry is marked and is a miss from then on).
    store.put("v", "bt.collect", bytes(16), {"x": first}, {"x": b"not its hash...."})
    assert store.keys() == [bytes(16).hex(), key.hex()] and store.counts["u"]["uncodable"] == 1
    assert store.get("v", "bt.collect", bytes(16)) is None
    assert store.get("v", "bt.collect", bytes(16)) is None
    assert store.counts["v"]["unfaithful"] == 1 and store.counts["v"]["misses"] == 2
    assert store.get_output(bytes(16), "x") is None  # nor handed to a chunk
    assert list(store.get_output(key, "x")[0]) == [0, 1, 2, 3, 4]
    assert not list((tmp_path / "tmp").iterdir())  # no half-written entries left behind
    entry = tmp_path / "objects" / key.hex()[:2] / f"{key.hex()}{ENTRY_SUFFIX}" / "entry.json"
    entry.write_text(entry.read_text()[:-5])  # a damaged entry is a miss, not a failure
    assert store.get("m", "bt.collect", key) is None and store.counts["m"]["misses"] == 2


def test_shots_csv_and_folder(tmp_path):
    (tmp_path / "shots.csv").write_text("shot,src.frames,src.file\nwalk1,5,\nwalk2,,t.json\n")
    shots = read_shots(tmp_path / "shots.csv")
    assert [s.name for s in shots] == ["walk1", "walk2"]
    assert shots[0].overrides == {"src.frames": "5"}
    g = Graph.from_document(pack.template_document(), tmp_path, _registry())
    resolved = resolve_overrides(g, shots[1], {"solve.gain": "2"})
    assert resolved == {"solve.gain": "2", "src.file": str((tmp_path / "t.json").resolve())}
    d = tmp_path / "dir"
    d.mkdir()
    (d / "s1.json").write_text(json.dumps({"format": "rotograph.shot", "version": 1,
                                           "set": {"src.seed": 3.0}}))
    assert [(s.name, s.overrides) for s in read_shots(d)] == [("s1", {"src.seed": 3.0})]
    (tmp_path / "bad.csv").write_text("shot,frames\na,1\n")
    with pytest.raises(ShotsError, match="neither"):
        read_shots(tmp_path / "bad.csv")


def test_region_stops_at_the_first_global_node():
    g = Graph.from_document(pack.template_document(), None, _registry())
    region = chunking.find_region(g)
    assert region.nodes == ("solve", "smooth") and region.roots == (("src.out", "solve.k"),)
    assert region.halo == 1
    for nid, t in (("after", "bt.solve"), ("whole", "bt.whole"), ("late", "bt.solve")):
        g.add_node(t, nid)
    g.connect("smooth.out", "after.k")  # keyed from keyed: joins
    g.connect("smooth.out", "whole.k")
    g.connect("whole.out", "late.k")  # fed by a GLOBAL node after the region: does not
    assert chunking.find_region(g).nodes == ("solve", "smooth", "after")
    chunks = chunking.plan_chunks(list(range(10)), 3, 1)
    assert [c["keys"] for c in chunks] == [[0, 1, 2], [3, 4, 5, 6], [7, 8, 9]]
    assert chunks[1]["slice"] == [2, 3, 4, 5, 6, 7]


def test_chunked_shot_equals_direct_evaluation(tmp_path):
    # Outside a Dask worker the chunk tasks run in turn in this process: same code path.
    p = _payload(tmp_path, {"src.frames": "30", "solve.gain": "1.5"},
                 chunking={"chunks": 3, "min_keys": 5})
    final = tasks.run_shot(p)
    assert final["status"] == "done" and final["chunks"] == 3 and not final["chunk_errors"]
    assert final["primed_keys"] == {"solve": 30, "smooth": 30}
    # 30 + a halo key each side of the 3 inner edges: 3 chunks, then the pool's one piece
    assert final["pool_keys"] == [9] and final["pool_taken"] == [0]  # (in turn: this task)
    assert final["chunk_keys_computed"] == {"solve": 36, "smooth": 36}
    assert final["stats"]["solve"]["keys"] == 0 and final["stats"]["smooth"]["keys"] == 0
    assert final["stats"]["src"]["evals"] == 1  # the upstream ran once, in the shot's task
    assert not list((tmp_path / "store" / "chunks").iterdir())  # the split's files are gone
    g = tasks.build_graph(p)
    g.out_dir = tmp_path / "ref"
    g.evaluate()
    assert (tmp_path / "ref/series.txt").read_bytes() == Path(final["files"][0]).read_bytes()
    before = Path(final["files"][0]).read_bytes()
    again = tasks.run_shot(p)  # everything is in the store now: no split, no compute,
    assert again["status"] == "done" and "chunks" not in again  # the writer's file placed
    assert {n: s["evals"] for n, s in again["stats"].items()} == {
        "src": 0, "solve": 0, "smooth": 0, "collect": 0, "write": 0}
    assert again["stats"]["write"]["store_hits"] == 1
    assert Path(again["files"][0]).read_bytes() == before


def test_a_split_is_made_only_while_it_moves_enough_work(tmp_path):
    """The first shot splits (its region's cost is not known yet) and measures it; a shot
    of the same region whose split would move less CPU time than `min_gain` runs whole,
    saying why; other params are another region."""
    plan = {"chunks": 2, "min_keys": 5, "min_gain": 1e6}
    first = tasks.run_shot(_payload(tmp_path, {"src.frames": "30", "solve.gain": "1.25"},
                                    name="a", chunking=plan))
    assert first["status"] == "done" and first["chunks"] == 2
    second = tasks.run_shot(_payload(tmp_path, {"src.frames": "31", "solve.gain": "1.25"},
                                     name="b", chunking=plan))
    assert second["status"] == "done" and "chunks" not in second
    assert second["split"].startswith("not worth it")
    assert second["stats"]["solve"]["keys"] == 31  # computed here, whole
    other = tasks.run_shot(_payload(tmp_path, {"src.frames": "30", "solve.gain": "1.75"},
                                    name="c", chunking=plan))
    assert other["chunks"] == 2
    eager = tasks.run_shot(_payload(tmp_path, {"src.frames": "32", "solve.gain": "1.25"},
                                    name="d", chunking={**plan, "min_gain": 0.0}))
    assert eager["chunks"] == 2


def test_failed_shot_keeps_the_previous_outputs(tmp_path):
    good = tasks.run_shot(_payload(tmp_path, {}))
    before = Path(good["files"][0]).read_bytes()
    bad = tasks.run_shot(_payload(tmp_path, {"src.file": str(tmp_path / "missing.json")}))
    assert bad["status"] == "failed" and bad["errors"][0]["node"] == "src"
    assert "cannot read" in bad["errors"][0]["message"]
    assert Path(good["files"][0]).read_bytes() == before
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["a"]  # no staging left


def test_digest_follows_input_files(tmp_path):
    f = tmp_path / "v.json"
    f.write_text("[1, 2]")
    g = tasks.build_graph(_payload(tmp_path, {"src.file": str(f)}), _registry())
    d1 = shot_digest(g, [])
    f.write_text("[1, 2, 3]")
    assert shot_digest(g, []) != d1


def test_codec_writes_a_keyed_value_by_column_and_reads_any_slice_back():
    """A Keyed is one array per field for all its keys (keys of another structure are
    another group), decoded to values of the same types that hash alike; a slice of the
    keys reads only those; a value it cannot take is written per key, as before."""
    from nodegraph.hashing import value_hash

    def key(k: int) -> dict:
        v = {"seg": {"a": np.full((2, 2), k, float), "b": np.eye(2) * k},
             "err": {"a": k / 3, "b": math.nan if k == 4 else -0.0}, "name": f"k{k}",
             "n": k, "big": 2**70 + k, "ok": k % 2 == 0, "pair": (0.5 * k, 1.5),
             "f32": np.float32(k), "zero_d": np.array(k * 1.0), "none": None,
             "ids": np.arange(3, dtype=np.int16) + k, "words": ["x", "y"]}
        if k >= 5:  # a second structure: a link more
            v["seg"]["c"] = np.zeros((2, 2))
        return v

    value = Keyed({k: key(k) for k in range(8)}, {"views": ["front"]})
    tree, arrays = codec.encode(value)
    assert tree["$"] == "keyedc" and len(tree["g"]) == 2
    back = codec.decode(json.loads(json.dumps(tree)), arrays)
    assert list(back) == list(value) and back.meta == value.meta
    assert value_hash(back) == value_hash(value)
    for k in value:
        assert value_hash(back[k]) == value.key_hash(k) == back.key_hash(k)
        b, v = back[k], value[k]
        assert {n: type(x) for n, x in b.items()} == {n: type(x) for n, x in v.items()}
        assert type(b["f32"]) is np.float32 and b["zero_d"].shape == () and b["big"] == 2**70 + k
        assert b["ids"].dtype == np.int16 and b["seg"]["a"].flags.writeable
    back[1]["seg"]["a"][0, 0] = 9.0  # each key's array its own rows: no neighbour changes
    assert back[2]["seg"]["a"][0, 0] == 2.0 and back[1]["seg"]["b"][0, 0] == 1.0
    part = codec.decode_part({"$": "dict", "k": ["v"], "v": [tree]}, arrays, "v", [3, 6])
    assert list(part) == [3, 6] and part.key_hash(6) == value.key_hash(6)
    assert value_hash(part[6]) == value.key_hash(6) and part.meta == value.meta
    # a long plain dict of structured values (a report's entry per keyframe) too
    report = {"per_key": {k: {"px": {"a": k / 7, "b": 1.0}, "missing": ["x"] * (k % 2)}
                          for k in range(40)},
              "by_name": {f"n{k}": [k, "t"] for k in range(40)}}
    tree, arrays = codec.encode(report)
    assert [v["$"] for v in tree["v"]] == ["dictc", "dictc"]
    back = codec.decode(json.loads(json.dumps(tree)), arrays)
    assert back == report and value_hash(back) == value_hash(report)
    for odd in ({0: {1, 2}}, {0: b"raw"}, {0: {(1, 2): 0.0}}, {0: Keyed({1: 1.0})}):
        tree, arrays = codec.encode(Keyed(odd))
        assert tree["$"] == "keyed"  # per key
        assert value_hash(codec.decode(tree, arrays)) == value_hash(Keyed(odd))


def test_a_damaged_columnar_value_is_an_error_never_a_wrong_value():
    value = Keyed({k: {"p": np.full(600, float(k))} for k in range(4)})
    tree, arrays = codec.encode(value)
    assert tree["b"].keys() == {"i"} and arrays[0].dtype == np.uint8  # the block: raw bytes
    for damage in (lambda t: t["g"][0][2][0].__setitem__(3, 10**9),  # outside the block
                   lambda t: t["g"][0][2][0].__setitem__(1, "|O"),  # objects
                   lambda t: t["g"][0][2][0].__setitem__(1, "<f4"),  # not the shape's dtype
                   lambda t: t["g"][0].__setitem__(0, ["o", "os.system", "f"]),
                   lambda t: t.__setitem__("n", 9)):
        bad = json.loads(json.dumps(tree))
        damage(bad)
        with pytest.raises(ValueError):
            codec.decode(bad, arrays)


def test_store_entries_of_another_format_version_are_misses_and_evicted_first(tmp_path):
    from nodegraph.batch import store as store_mod
    from nodegraph.hashing import value_hash

    store = ResultStore(tmp_path)
    key, x = bytes(range(16)), np.arange(5)
    old = tmp_path / "objects" / key.hex()[:2] / key.hex()  # version 1's folder: no suffix
    old.mkdir(parents=True)
    (old / "entry.json").write_text(json.dumps(
        {"format": store_mod.FORMAT, "version": 1, "type": "bt.collect", "arrays": 0,
         "hashes": {"x": value_hash(x).hex()},
         "value": {"$": "dict", "k": ["x"], "v": [[0, 1, 2, 3, 4]]}, "pad": "x" * 20000}))
    assert store.get("n", "bt.collect", key) is None and store.keys() == []
    store.put("n", "bt.collect", key, {"x": x}, {"x": value_hash(x)})  # not in the way
    assert list(store.get("n", "bt.collect", key)[0]["x"]) == [0, 1, 2, 3, 4]
    assert store.keys() == [key.hex()]
    os.utime(old / "entry.json", (1.0, 1.0))  # never used since the upgrade
    new_size = sum(f.stat().st_size
                   for f in (old.parent / f"{key.hex()}{store_mod.ENTRY_SUFFIX}").iterdir())
    assert new_size < 10000
    assert store_mod.eviction.evict(tmp_path, 2 * new_size)["evicted"] == 1
    assert not old.exists() and store.keys() == [key.hex()]


def test_codec_writes_a_shared_object_once_and_decodes_parts(tmp_path):
    from nodegraph.hashing import value_hash

    pack.register(Registry())
    shared = pack.Series("s", np.zeros((2, 3)))
    keyed = Keyed({k: pack.Series(f"k{k}", np.full((1, 3), k)) for k in range(6)}, {"n": 6})
    value = {"a": [shared, shared], "keys": keyed, "refs": Keyed({0: shared, 1: shared})}
    tree, arrays = codec.encode(value)
    # `shared` once, then refs; the keyed Series by column: their tag once, in its shape
    assert json.dumps(tree).count('"bt.Series"') == 1 + 1
    back = codec.decode(tree, arrays)
    assert back["a"][0] is back["a"][1] is back["refs"][1]
    part = codec.decode_part(tree, arrays, "keys", [2, 3])
    assert list(part) == [2, 3] and part.key_hash(2) == keyed.key_hash(2)
    assert part[3].name == "k3" and part.meta == {"n": 6}
    # `refs` refers to `shared`, written in a part left out: the whole value is decoded.
    assert list(codec.decode_part(tree, arrays, "refs", [1])) == [0, 1]
    # A chunk's per-key outputs ({key: {port: value}}): each key's own object in the
    # columns, one every key shares written once (and one object again when decoded).
    outs = {k: {"s": pack.Series(f"k{k}", np.full((1, 3), k)), "all": shared}
            for k in range(40)}
    tree, arrays = codec.encode(outs)
    assert tree["$"] == "dictc" and json.dumps(tree).count('"bt.Series"') == 2
    back = codec.decode(json.loads(json.dumps(tree)), arrays)
    assert len({id(v["all"]) for v in back.values()}) == 1 and back[7]["s"].name == "k7"
    assert value_hash(back) == value_hash(outs)


def test_second_batch_into_one_out_is_refused_and_the_lock_dies_with_its_holder(tmp_path):
    import subprocess
    import sys

    from nodegraph.batch.runner import BatchOptions, run_batch
    from nodegraph.errors import NodeGraphError
    from nodegraph.outputs import run_lock

    out = tmp_path / "out"
    holder = subprocess.Popen(  # another batch (or run), in its own process, holding OUT
        [sys.executable, "-c", "import sys, time; from pathlib import Path; "
         "from nodegraph.batch.runner import run_lock\n"
         f"with run_lock(Path({str(out)!r})):\n print('held', flush=True); time.sleep(60)"],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        shots = tmp_path / "shots.csv"
        shots.write_text("shot,src.frames\na,8\n")
        opts = BatchOptions(template=tmp_path / "t.graph.json", shots=shots, out=out,
                            progress=False)
        with pytest.raises(NodeGraphError, match=f"another rotograph run .pid {holder.pid} "):
            run_batch(opts)
        assert not (out / "batch-manifest.json").exists()  # refused before anything ran
    finally:
        holder.kill()
        holder.wait()
    with run_lock(out):  # a killed holder leaves no stale lock
        pass


def test_store_places_a_writers_files_only_where_the_write_path_allows(tmp_path):
    from nodegraph.outputs import read_manifest

    store = ResultStore(tmp_path / "store", files_ports={"bt.write": ["files"]})
    a = tmp_path / "a"
    a.mkdir()
    (a / "series.txt").write_text("x 1\n")
    key = bytes(range(16))
    store.put_written("write", "bt.write", key, {"files": [str(a / "series.txt")]},
                      {"files": b"h" * 16}, a)
    outs, hashes, _ = store.get_written("write", "bt.write", key, tmp_path / "b")
    assert outs == {"files": [str((tmp_path / "b/series.txt").resolve())]}
    assert (tmp_path / "b/series.txt").read_text() == "x 1\n"
    assert read_manifest(tmp_path / "b")["series.txt"]["node"] == "write"
    (tmp_path / "c").mkdir()
    (tmp_path / "c/series.txt").write_text("the user's own")  # never overwritten by a hit
    assert store.get_written("write", "bt.write", key, tmp_path / "c") is None
    assert (tmp_path / "c/series.txt").read_text() == "the user's own"
    outside = tmp_path / "elsewhere.txt"  # written outside its folder: never stored
    outside.write_text("y")
    store.put_written("write", "bt.write", key[::-1], {"files": [str(outside)]}, {}, a)
    assert store.counts["write"]["unplaceable"] == 1 and len(store.keys()) == 1
    (a / "scene.txt").write_text(f"include {a.resolve()}/series.txt\n")  # names its folder
    store.put_written("write", "bt.write", bytes(16), {"files": [str(a / "scene.txt")]}, {}, a)
    assert store.counts["write"]["unplaceable"] == 2 and len(store.keys()) == 1


def test_worker_preload_runs_opencv_on_one_thread_unless_the_user_chose(monkeypatch):
    import cv2

    from nodegraph.batch import preload

    before = cv2.getNumThreads()
    try:
        monkeypatch.setenv("OPENCV_FOR_THREADS_NUM", "2")
        assert not preload.one_opencv_thread() and cv2.getNumThreads() == before
        monkeypatch.delenv("OPENCV_FOR_THREADS_NUM")
        assert preload.one_opencv_thread() and cv2.getNumThreads() == 1
    finally:
        cv2.setNumThreads(before)


def test_worker_preload_keeps_the_heap_dasks_nanny_would_trim(monkeypatch):
    """Dask's nanny starts workers with MALLOC_TRIM_THRESHOLD_=65536, which would switch
    the engine's heap setting off in every worker: the preload drops exactly that value
    and keeps the heap; a value the user chose stands."""
    import platform

    from nodegraph.batch import preload
    from nodegraph.heap import keep_freed_memory

    dask_value = preload.dask_trim_default()
    assert dask_value == "65536"  # distributed's own default (pre-spawn-environ)
    monkeypatch.setenv(preload.TRIM_VAR, dask_value)
    keep_freed_memory.cache_clear()
    try:
        assert preload.keep_worker_heap() is (platform.libc_ver()[0] == "glibc")
        assert preload.TRIM_VAR not in os.environ
        monkeypatch.setenv(preload.TRIM_VAR, "131072")
        keep_freed_memory.cache_clear()
        assert preload.keep_worker_heap() is False
        assert os.environ[preload.TRIM_VAR] == "131072"
    finally:
        monkeypatch.delenv(preload.TRIM_VAR, raising=False)
        keep_freed_memory.cache_clear()


def test_store_entries_are_not_fsynced_and_a_torn_entry_is_a_miss_written_again(tmp_path,
                                                                              monkeypatch):
    """Entries skip the fsyncs (wall time every shot waited for): what a crash can leave
    torn is caught on reading, the values by their hashes and a writer's files by their
    digests; it is a miss that recomputes, never a wrong file, and is taken out so the
    recomputed value is stored again."""
    from nodegraph.hashing import value_hash

    synced = []
    monkeypatch.setattr(os, "fsync", lambda fd: synced.append(fd))
    store = ResultStore(tmp_path / "store", files_ports={"bt.write": ["files"]})
    a = tmp_path / "a"
    a.mkdir()
    (a / "series.txt").write_text("x 1\n")
    key = bytes(range(16))
    store.put_written("write", "bt.write", key, {"files": [str(a / "series.txt")]}, {}, a)
    assert not synced and len(store.keys()) == 1
    doc = next((tmp_path / "store/objects").glob("*/*/entry.json"))
    text = doc.read_text()  # a small file's bytes are inline: base64 of "x 1\n"
    assert "eCAxCg==" in text
    doc.write_text(text.replace("eCAxCg==", "eCAyCg=="))  # "x 2\n": same size, other bytes
    assert store.get_written("write", "bt.write", key, tmp_path / "b") is None
    assert not (tmp_path / "b/series.txt").exists()
    assert store.counts["write"]["damaged"] == 1 and not store.keys()  # taken out
    store.put_written("write", "bt.write", key, {"files": [str(a / "series.txt")]}, {}, a)
    assert store.get_written("write", "bt.write", key, tmp_path / "b") is not None
    assert (tmp_path / "b/series.txt").read_text() == "x 1\n"
    # a value entry left unreadable (an empty entry.json) is a miss and is written again
    vkey = bytes(range(1, 17))
    store.put("n", "bt.value", vkey, {"v": 1.5}, {"v": value_hash(1.5)})
    doc = store._entry_dir(vkey) / "entry.json"
    doc.write_text("")
    assert store.get("n", "bt.value", vkey) is None and not doc.exists()
    store.put("n", "bt.value", vkey, {"v": 1.5}, {"v": value_hash(1.5)})
    assert store.get("n", "bt.value", vkey)[0] == {"v": 1.5}


def test_split_estimate_counts_the_splits_own_costs_and_balances_the_chunks(monkeypatch):
    """The saving is the keyed work less the longer chunk, reading the moved keys back and
    a fixed cost: a short region's split costs more than it saves; the task's own share
    is chosen so its chunk takes as long as a chunk task with its dearer keys."""
    monkeypatch.setitem(tasks._REGION_RATE, "r", 1e-3)
    monkeypatch.setitem(tasks._SPLIT_COST, "r", {"chunk_key": 2e-3, "prime_key": 1e-4})
    w = tasks._own_weight("r", 2000, 2)
    task_keys = 2000 / (w + 1)
    assert 1e-3 * w * task_keys == pytest.approx(2e-3 * task_keys + tasks.CHUNK_TASK_S)
    saving = tasks._split_saving("r", 2000, 2)
    assert saving == pytest.approx(2.0 - 1e-3 * w * task_keys - 1e-4 * task_keys
                                   - tasks.SPLIT_FIXED_S)
    assert 0.5 < saving < 1.0  # far from the 2 s of keyed work: a chunk is not free
    assert tasks._split_saving("r", 150, 2) < 0  # the fixed costs eat a short region
    assert tasks._split_saving("unmeasured", 2000, 2) is None
    assert tasks._own_weight("unmeasured", 2000, 2) == tasks.OWN_CHUNK_WEIGHT
    # a heavy region's keys hardly cost more in a chunk task: about an even split
    monkeypatch.setitem(tasks._REGION_RATE, "heavy", 35e-3)
    assert 1.0 <= tasks._own_weight("heavy", 476, 2) < 1.2


def test_the_nodes_beside_the_chunks_take_keys_off_the_tasks_own_chunk(monkeypatch):
    """What the task evaluates beside its chunk tasks (the sync) is on its own side of the
    parallel phase: its own chunk takes fewer keys, both sides still ending together, and
    the saving counts that work as taken off the serial path."""
    monkeypatch.setitem(tasks._REGION_RATE, "r", 1e-3)
    monkeypatch.setitem(tasks._SPLIT_COST, "r", {"chunk_key": 1.5e-3, "prime_key": 1e-4})
    monkeypatch.setitem(tasks._SIDE_COST, "r", 0.3)
    w = tasks._own_weight("r", 476, 2)
    task_keys = 476 / (w + 1)
    assert w < 1.0  # fewer keys than the chunk task
    assert 1e-3 * w * task_keys + 0.3 == pytest.approx(1.5e-3 * task_keys + tasks.CHUNK_TASK_S)
    with_side = tasks._split_saving("r", 476, 2)
    monkeypatch.setitem(tasks._SIDE_COST, "r", 0.0)
    assert with_side > tasks._split_saving("r", 476, 2)
    monkeypatch.setitem(tasks._SIDE_COST, "r", 50.0)  # never less than a floor of keys
    assert tasks._own_weight("r", 476, 2) == tasks.MIN_OWN_WEIGHT


def test_a_chunk_tasks_time_on_the_way_gives_the_tasks_own_chunk_more_keys(monkeypatch):
    """The wall seconds a chunk task spends between its submission and its start, and
    between its end and its result being back (measured from its timeline), are on its
    side of the parallel phase: the task's own chunk takes that many seconds' more keys,
    and the saving counts them."""
    monkeypatch.setitem(tasks._REGION_RATE, "r", 1e-3)
    monkeypatch.setitem(tasks._SPLIT_COST, "r", {"chunk_key": 1.5e-3, "prime_key": 1e-4})
    monkeypatch.setitem(tasks._SIDE_COST, "r", 0.3)
    before = tasks._own_weight("r", 476, 2), tasks._split_saving("r", 476, 2)
    monkeypatch.setitem(tasks._SPLIT_COST, "r", {"chunk_key": 1.5e-3, "prime_key": 1e-4,
                                                 "delay": 0.05})
    w = tasks._own_weight("r", 476, 2)
    task_keys = 476 / (w + 1)
    assert w > before[0]
    assert 1e-3 * w * task_keys + 0.3 == pytest.approx(
        1.5e-3 * task_keys + tasks.CHUNK_TASK_S + 0.05)
    assert tasks._split_saving("r", 476, 2) < before[1]
    # submitted at 10.0, started at 10.02, ended at 10.5; this task waited from 10.4 and
    # had the result at 10.53: 0.02 + 0.03 on the way
    timeline = [["build", 10.02, 10.03, 0, 0], ["put", 10.4, 10.5, 0, 0]]
    assert tasks._transit(timeline, 10.0, 10.4, 10.53) == pytest.approx(0.05)
    # this task was still busy when the chunk ended: only its wait counts
    assert tasks._transit(timeline, 10.0, 10.6, 10.61) == pytest.approx(0.03)
    assert tasks._transit(None, 10.0, 10.6, 10.61) == 0.0


def test_the_side_nodes_of_the_two_view_template():
    """In-betweening that interpolates does not read the footage, so the sync is needed
    only after the region: a split evaluates it beside the chunks. Tracking reads it."""
    g = Graph.load(Path(__file__).resolve().parents[1] / "graphs" / "two_view_capture.graph.json")
    region = chunking.find_region(g)
    assert set(chunking.side_nodes(g, region)) == {"front", "side", "sync"}
    assert "sync" not in g.needs("inbetween")
    g.set_param("inbetween", "mode", "track")
    assert {"sync", "front", "side"} <= g.needs("inbetween")
    assert chunking.side_nodes(g, region) == []


def test_a_regions_rates_are_kept_with_the_store_for_other_workers(tmp_path, monkeypatch):
    """A worker that measured a region leaves its rates in the store; another process
    (empty tables) takes them instead of splitting blind; a damaged file is ignored."""
    from nodegraph.batch.store import ResultStore

    store = ResultStore(tmp_path / "store")
    monkeypatch.setattr(tasks, "_REGION_RATE", {"r": 2e-3})
    monkeypatch.setattr(tasks, "_SPLIT_COST", {"r": {"chunk_key": 3e-3, "prime_key": 2e-4,
                                                     "delay": 0.04}})
    monkeypatch.setattr(tasks, "_SIDE_COST", {"r": 0.25})
    tasks.save_rates(store, "r")
    monkeypatch.setattr(tasks, "_REGION_RATE", {})
    monkeypatch.setattr(tasks, "_SPLIT_COST", {})
    monkeypatch.setattr(tasks, "_SIDE_COST", {})
    tasks.load_rates(store, "r")
    assert tasks._REGION_RATE == {"r": 2e-3}
    assert tasks._SPLIT_COST == {"r": {"chunk_key": 3e-3, "prime_key": 2e-4, "delay": 0.04}}
    assert tasks._SIDE_COST == {"r": 0.25}
    (tmp_path / "store/rates/bad.json").write_text('{"rate": "NaN"}')
    tasks.load_rates(store, "bad")
    (tmp_path / "store/rates/worse.json").write_text("[1, 2")
    tasks.load_rates(store, "worse")
    assert "bad" not in tasks._REGION_RATE and "worse" not in tasks._REGION_RATE


def test_a_failed_chunk_teaches_no_split_cost(monkeypatch) -> None:
    """A chunk task whose region node failed (the shot then recomputes its keys) returns
    early and cheap: its CPU is not taken as what a moved key costs, which would hand the
    next split's chunk task ever more keys. A clean chunk task's is."""
    monkeypatch.setattr(tasks, "_SPLIT_COST", {})
    failed = {"status": "done", "keys_computed": {"solve": 250, "refine": 5},
              "cpu_seconds": 0.3, "errors": [{"node": "refine", "message": "broadcast"}]}
    tasks.record_split_cost("r", [failed], 0.01)
    assert "r" not in tasks._SPLIT_COST
    clean = {**failed, "cpu_seconds": 4.12, "errors": []}
    tasks.record_split_cost("r", [clean], 0.01)
    assert tasks._SPLIT_COST["r"]["chunk_key"] == pytest.approx((4.12 - tasks.CHUNK_TASK_S) / 250)


def test_a_result_served_from_the_store_keeps_its_warnings(tmp_path):
    """A stored hit used to come back with no warnings: a re-run from the shared store,
    or a shot whose sync ran on another worker, said less than the same shot computed."""
    from nodegraph import NodeType, Output, Param

    calls = []

    def warn(ctx, inputs, params):
        calls.append(1)
        ctx.warn(f"odd value {params['v']}")
        return {"out": params["v"]}

    reg = Registry()
    reg.add(NodeType("bt.warn", "test", "warns", outputs=(Output("out", "float"),),
                     params=(Param("v", "float", 1.0),), compute=warn))
    store = ResultStore(tmp_path)
    for _ in range(2):  # computed, then served from the store by a fresh graph
        g = Graph(reg)
        g.add_node("bt.warn", "w", {"v": 2.0})
        g.result_store = store
        assert g.evaluate("w.out") == 2.0
        assert g.warnings("w") == ["odd value 2.0"]
    assert len(calls) == 1 and store.counts["w"]["hits"] == 1
    # entries that keep warnings are format version 3: a version-2 entry (none kept) is
    # never read, so a hit can never drop a warning
    key = bytes.fromhex(store.keys()[0])
    entry = next((tmp_path / "objects").rglob("entry.json"))
    assert entry.parent.name.endswith("-v3") and json.loads(entry.read_text())["version"] == 3
    assert store.get("w", "bt.warn", key)[2] == ["odd value 2.0"]
