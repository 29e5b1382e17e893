"""Engine: refusals, evaluation counts, cutoff, keyed recompute, bypass/mute, errors, undo."""

import threading

import pytest
from engine_nodes import BATCH_CALLS, BATCH_SIZES, CALLS, KEY_CALLS, STOP

from nodegraph import (
    Cancelled,
    CancelToken,
    ConnectionRefused,
    EvaluationError,
    Graph,
    NodeGraphError,
    ParamError,
)


def chain(reg, n=4):
    g = Graph(reg)
    g.add_node("test.const", "c0", {"value": 1.0})
    for i in range(1, n):
        g.add_node("test.add", f"c{i}", {"offset": 1.0})
        g.connect(f"c{i-1}.out", f"c{i}.a")
    return g


def test_type_mismatch_names_both_ends(engine_registry):
    g = Graph(engine_registry)
    g.add_node("test.const", "a")
    g.add_node("test.text", "t")
    with pytest.raises(ConnectionRefused, match=r"a.out \(float\) -> t.s \(str\)"):
        g.connect("a.out", "t.s")


def test_subtype_and_any_accepted(engine_registry):
    engine_registry.add_port_type("posint", "float")
    g = Graph(engine_registry)
    g.add_node("test.const", "a")
    g.add_node("test.view", "v")
    g.connect("a.out", "v.x")  # any accepts everything
    assert engine_registry.accepts("float", "posint")
    assert not engine_registry.accepts("posint", "float")


def test_unknown_port_and_second_input_and_cycle(engine_registry):
    g = chain(engine_registry, 3)
    with pytest.raises(ConnectionRefused, match="no output 'nope'"):
        g.connect("c0.nope", "c1.b")
    with pytest.raises(ConnectionRefused, match="no input 'zz'"):
        g.connect("c0.out", "c1.zz")
    with pytest.raises(ConnectionRefused, match="c1.a is already linked from c0.out"):
        g.connect("c0.out", "c1.a")
    with pytest.raises(ConnectionRefused, match=r"cycle \(c1 -> c2 -> c1\)"):
        g.connect("c2.out", "c1.b")
    assert g.check_connect("c2.out", "c1.b") is not None
    assert g.check_connect("c0.out", "c2.b") is None


def test_chain_counts_after_edits(engine_registry):
    g = chain(engine_registry, 4)
    assert g.evaluate("c3.out") == 4.0
    assert [CALLS[f"c{i}"] for i in range(4)] == [1, 1, 1, 1]
    g.evaluate("c3.out")
    assert [CALLS[f"c{i}"] for i in range(4)] == [1, 1, 1, 1]
    g.set_param("c2", "offset", 5.0)
    assert g.evaluate("c3.out") == 8.0
    assert [CALLS[f"c{i}"] for i in range(4)] == [1, 1, 2, 2]


def test_diamond_and_side_branch(engine_registry):
    g = Graph(engine_registry)
    g.add_node("test.const", "src", {"value": 2.0})
    g.add_node("test.add", "left", {"offset": 1.0})
    g.add_node("test.add", "right", {"offset": 2.0})
    g.add_node("test.add", "join")
    g.add_node("test.const", "side", {"value": 7.0})
    g.add_node("test.add", "side2")
    g.connect("src.out", "left.a")
    g.connect("src.out", "right.a")
    g.connect("left.out", "join.a")
    g.connect("right.out", "join.b")
    g.connect("side.out", "side2.a")
    g.evaluate()
    assert g.value("join.out") == 7.0
    g.set_param("right", "offset", 3.0)
    g.evaluate()
    assert g.value("join.out") == 8.0
    assert dict(CALLS) == {"src": 1, "left": 1, "right": 2, "join": 2, "side": 1, "side2": 1}


def test_pull_evaluates_only_what_is_needed(engine_registry):
    g = chain(engine_registry, 3)
    g.add_node("test.add", "other")
    g.connect("c0.out", "other.a")
    g.evaluate("c1.out")
    assert CALLS["c2"] == 0 and CALLS["other"] == 0


def test_early_cutoff(engine_registry):
    g = Graph(engine_registry)
    g.add_node("test.const", "a", {"value": 50.0})
    g.add_node("test.clamp", "clamp", {"limit": 10.0})
    g.add_node("test.add", "b", {"offset": 1.0})
    g.add_node("test.add", "c", {"offset": 1.0})
    g.connect("a.out", "clamp.x")
    g.connect("clamp.out", "b.a")
    g.connect("b.out", "c.a")
    assert g.evaluate("c.out") == 12.0
    g.set_param("a", "value", 60.0)  # clamp still gives 10: b and c must not re-run
    assert g.evaluate("c.out") == 12.0
    assert (CALLS["a"], CALLS["clamp"], CALLS["b"], CALLS["c"]) == (2, 2, 1, 1)
    assert g.stats["b"]["cutoffs"] == 1


def keyed_graph(reg, n=50, node="test.double"):
    g = Graph(reg)
    g.add_node("test.keys", "src", {"values": {str(k): float(k) for k in range(n)}})
    g.add_node(node, "k1")
    g.connect("src.out", "k1.k")
    return g


LOCAL_TYPES = pytest.mark.parametrize("local", ["test.double", "test.double_batch"])
WINDOW_TYPES = pytest.mark.parametrize("win", ["test.smooth", "test.smooth_batch"])


@LOCAL_TYPES
def test_local_recomputes_only_the_edited_key(engine_registry, local):
    g = keyed_graph(engine_registry, node=local)
    g.add_node(local, "k2")
    g.connect("k1.out", "k2.k")
    out = g.evaluate("k2.out")
    assert out[7] == 28.0 and len(out) == 50
    assert sum(v for (n, _), v in KEY_CALLS.items() if n == "k2") == 50
    values = {str(k): float(k) for k in range(50)}
    values["7"] = 100.0
    g.set_param("src", "values", values)
    out = g.evaluate("k2.out")
    assert out[7] == 400.0
    assert KEY_CALLS[("k1", 7)] == 2 and KEY_CALLS[("k2", 7)] == 2
    assert sum(KEY_CALLS[("k2", k)] for k in range(50)) == 51
    assert g.changed_keys("k2.out") == [7]
    assert g.stats["k2"]["keys"] == 51
    assert out.meta == "m"  # meta follows the keyed input


@LOCAL_TYPES
def test_local_param_change_recomputes_all_keys(engine_registry, local):
    g = keyed_graph(engine_registry, 10, local)
    g.evaluate("k1.out")
    g.set_param("k1", "factor", 3.0)
    assert g.evaluate("k1.out")[4] == 12.0
    assert all(KEY_CALLS[("k1", k)] == 2 for k in range(10))


@LOCAL_TYPES
def test_finish_output_follows_keys(engine_registry, local):
    g = keyed_graph(engine_registry, 4, local)
    assert g.evaluate("k1.total") == 2.0 * (0 + 1 + 2 + 3)


@WINDOW_TYPES
def test_window_recomputes_neighbours(engine_registry, win):
    g = keyed_graph(engine_registry, 50, win)
    out = g.evaluate("k1.out")
    assert out[0] == 0.5 and out[10] == 10.0
    values = {str(k): float(k) for k in range(50)}
    values["20"] = 23.0
    g.set_param("src", "values", values)
    out = g.evaluate("k1.out")
    recomputed = sorted(k for (n, k), v in KEY_CALLS.items() if v == 2)
    assert recomputed == [19, 20, 21]
    assert out[19] == (18 + 19 + 23) / 3 and out[22] == 22.0


@LOCAL_TYPES
def test_key_added_and_removed(engine_registry, local):
    g = keyed_graph(engine_registry, 5, local)
    g.evaluate("k1.out")
    values = {str(k): float(k) for k in range(5) if k != 2}
    values["9"] = 9.0
    g.set_param("src", "values", values)
    out = g.evaluate("k1.out")
    assert list(out) == [0, 1, 3, 4, 9]
    assert KEY_CALLS[("k1", 9)] == 1 and KEY_CALLS[("k1", 3)] == 1


def test_batched_node_called_once_per_dirty_batch(engine_registry):
    g = keyed_graph(engine_registry, 200, "test.double_batch")
    g.add_node("test.smooth_batch", "k2")
    g.connect("k1.out", "k2.k")
    g.evaluate("k2.out")
    assert BATCH_CALLS == {"k1": 1, "k2": 1}  # the whole clip in one call each
    assert BATCH_SIZES == [("k1", 200), ("k2", 200)]
    values = {str(k): float(k) for k in range(200)}
    values["50"], values["120"] = -1.0, -2.0
    g.set_param("src", "values", values)
    out = g.evaluate("k2.out")
    assert BATCH_CALLS == {"k1": 2, "k2": 2}
    # the edit: the two edited keys upstream, their windows downstream, one call each
    assert BATCH_SIZES[2:] == [("k1", 2), ("k2", 6)]
    assert g.changed_keys("k2.out") == [49, 50, 51, 119, 120, 121]
    assert out[50] == 2.0 * (49 - 1 + 51) / 3
    g.evaluate("k2.out")  # nothing dirty: no call at all
    assert BATCH_CALLS == {"k1": 2, "k2": 2}


def test_batched_and_per_key_nodes_agree(engine_registry):
    values = {str(k): float(k * k % 17) for k in range(0, 90, 3)}
    outs = []
    for local, win in (("test.double", "test.smooth"), ("test.double_batch", "test.smooth_batch")):
        g = Graph(engine_registry)
        g.add_node("test.keys", "src", {"values": values})
        g.add_node(local, "a")
        g.add_node(win, "b")
        g.connect("src.out", "a.k")
        g.connect("a.out", "b.k")
        outs.append((g.evaluate("b.out"), g.evaluate("a.total")))
    assert dict(outs[0][0]) == dict(outs[1][0]) and outs[0][1] == outs[1][1]


def test_batched_node_cancelled_mid_batch(engine_registry):
    g = keyed_graph(engine_registry, 100, "test.double_batch")
    token = CancelToken()

    def progress(node, done, total, msg):
        if node == "k1" and msg == "batch" and done >= 10:
            token.cancel()

    with pytest.raises(Cancelled):
        g.evaluate("k1.out", progress=progress, cancel=token)
    assert g.status("k1") == "dirty"
    assert len(g.evaluate("k1.out")) == 100


def test_batched_node_missing_key_is_an_error(engine_registry):
    reg = engine_registry
    from nodegraph import LOCAL, Input, NodeType, Output

    reg.add(NodeType("test.lossy", "test", "Drops a key.", inputs=(Input("k", "keys", keyed=True),),
                     outputs=(Output("out", "keys"),), keying=LOCAL,
                     compute_keys=lambda c, keys, i, p: {k: {"out": 1.0} for k in keys[1:]}))
    g = keyed_graph(reg, 3, "test.lossy")
    g.evaluate(raise_errors=False)
    assert "no result for keys [0]" in g.errors["k1"].message


def test_bypass_and_mute(engine_registry):
    g = chain(engine_registry, 3)
    assert g.evaluate("c2.out") == 3.0
    g.set_bypass("c1")
    assert g.evaluate("c2.out") == 2.0
    assert g.status("c1") == "bypassed"
    g.set_bypass("c1", False)
    g.set_mute("c1")
    assert g.evaluate("c2.out") == 1.0  # c2.a gets None -> 0
    assert g.status("c1") == "muted"


@LOCAL_TYPES
def test_keyed_bypass_passes_input(engine_registry, local):
    g = keyed_graph(engine_registry, 3, local)
    g.set_bypass("k1")
    assert dict(g.evaluate("k1.out")) == {0: 0.0, 1: 1.0, 2: 2.0}


def test_error_isolated_and_reported(engine_registry):
    g = Graph(engine_registry)
    g.add_node("test.const", "a")
    g.add_node("test.fail", "bad")
    g.add_node("test.add", "after")
    g.add_node("test.add", "indep", {"offset": 4.0})
    g.connect("a.out", "bad.x")
    g.connect("bad.out", "after.a")
    g.connect("a.out", "indep.a")
    g.evaluate(raise_errors=False)
    errs = g.errors
    assert errs["bad"].message == "asked to fail"
    assert errs["after"].message == "upstream failed: bad"
    assert g.value("indep.out") == 5.0
    with pytest.raises(EvaluationError, match="bad: asked to fail"):
        g.evaluate("after.out")
    g.set_param("bad", "fail", False)
    assert g.evaluate("after.out") == 1.0
    assert g.errors == {}


def test_unexpected_exception_keeps_traceback(engine_registry):
    g = Graph(engine_registry)
    g.add_node("test.clamp", "c")  # input not connected
    g.evaluate(raise_errors=False)
    assert "not connected" in g.errors["c"].message


def test_cancellation_leaves_node_dirty(engine_registry):
    g = Graph(engine_registry)
    g.add_node("test.const", "a")
    g.add_node("test.slow", "slow", {"steps": 1000})
    g.connect("a.out", "slow.x")
    token = CancelToken()
    seen = threading.Event()

    def progress(node, done, total, msg):
        if node == "slow" and done >= 3:
            seen.set()
            token.cancel()

    with pytest.raises(Cancelled):
        g.evaluate("slow.out", progress=progress, cancel=token)
    assert seen.is_set()
    assert g.status("slow") == "dirty"
    STOP.set()
    try:
        assert g.evaluate("slow.out") == 1.0
    finally:
        STOP.clear()


@LOCAL_TYPES
def test_progress_reported(engine_registry, local):
    g = keyed_graph(engine_registry, 5, local)
    seen = []
    g.evaluate("k1.out", progress=lambda n, d, t, m: seen.append((n, d, t)))
    assert ("k1", 4, 5) in seen and ("", 2, 2) in seen


def test_undo_redo_round_trip(engine_registry):
    g = Graph.from_document(chain(engine_registry, 3).to_document(), registry=engine_registry)
    assert not g.undo()  # a loaded graph starts with no history
    before = g.to_document()
    g.set_param("c1", "offset", 9.0)
    g.move_node("c1", (100, 50))
    g.disconnect("c2.a")
    g.add_node("test.const", "extra")
    g.connect("extra.out", "c2.a")
    g.remove_node("c0")
    g.set_bypass("c2")
    after = g.to_document()
    for _ in range(7):
        assert g.undo()
    assert not g.undo()
    assert g.to_document() == before
    assert g.evaluate("c2.out") == 3.0
    for _ in range(7):
        assert g.redo()
    assert g.to_document() == after


def test_param_validation(engine_registry):
    g = chain(engine_registry, 2)
    with pytest.raises(ParamError, match="c0.value: .* above the maximum"):
        g.set_param("c0", "value", 1e12)
    with pytest.raises(ParamError, match="no parameter 'nope'"):
        g.set_param("c0", "nope", 1)
    with pytest.raises(ParamError, match="expected a number"):
        g.set_param("c0", "value", "abc")
    g.set_param("c0", "value", "2.5", from_text=True)
    assert g.node("c0").params["value"] == 2.5
    with pytest.raises(NodeGraphError, match="unknown node type"):
        g.add_node("test.nothing")


class DictStore:
    def __init__(self):
        self.data, self.gets, self.puts = {}, 0, 0

    def get(self, node, type_name, key):
        self.gets += 1
        return self.data.get((type_name, key))

    def put(self, node, type_name, key, outputs, hashes, warnings):
        self.puts += 1
        self.data[(type_name, key)] = (outputs, hashes, warnings)


def test_result_store_shares_work_between_graphs(engine_registry):
    store = DictStore()
    g1 = chain(engine_registry, 3)
    g1.result_store = store
    assert g1.evaluate("c2.out") == 3.0
    assert store.puts == 3
    g2 = chain(engine_registry, 3)
    g2.result_store = store
    assert g2.evaluate("c2.out") == 3.0
    assert [CALLS[f"c{i}"] for i in range(3)] == [1, 1, 1]  # nothing re-ran
    g2.set_param("c2", "offset", 4.0)
    assert g2.evaluate("c2.out") == 6.0
    assert CALLS["c2"] == 2 and CALLS["c1"] == 1


def test_file_writing_nodes_rerun_for_a_new_output_folder(engine_registry, tmp_path):
    from nodegraph import NodeType, Output

    def write(ctx, inputs, params):
        CALLS[ctx.node_id] += 1
        return {"files": [str(ctx.out_dir / "x.txt")]}

    engine_registry.add(NodeType("test.writer", "test", "writes",
                                 outputs=(Output("files", "files"),), compute=write))
    g = Graph(engine_registry)
    g.add_node("test.writer", "w")
    g.out_dir = tmp_path / "a"
    g.evaluate()
    g.evaluate()
    g.out_dir = tmp_path / "b"
    assert g.evaluate("w.files") == [str(tmp_path / "b" / "x.txt")]
    assert CALLS["w"] == 2


def test_writes_files_declared_by_params(engine_registry, tmp_path):
    from nodegraph import NodeType, Output, Param

    def compute(ctx, inputs, params):
        CALLS[ctx.node_id] += 1
        return {"files": [str(ctx.out_dir / "p.png")] if params["plot"] else []}

    engine_registry.add(NodeType("test.maybe", "test", "plots on request",
                                 outputs=(Output("files", "files"),),
                                 params=(Param("plot", "bool", False),), compute=compute,
                                 writes_files=lambda p: p["plot"]))
    g = Graph(engine_registry)
    g.add_node("test.maybe", "m")
    g.out_dir = tmp_path / "a"
    g.evaluate()
    g.out_dir = tmp_path / "b"
    g.evaluate()
    assert CALLS["m"] == 1  # writes nothing: the output folder does not matter
    g.set_param("m", "plot", True)
    g.evaluate()
    g.out_dir = tmp_path / "c"
    assert g.evaluate("m.files") == [str(tmp_path / "c" / "p.png")]
    assert CALLS["m"] == 3


def test_what_was_alive_is_frozen_while_evaluating(engine_registry):
    """A full collection inside an evaluation walks only what it made: the objects alive
    before it are frozen over it and unfrozen after (nodegraph.collector)."""
    import gc

    assert gc.get_freeze_count() == 0
    seen = []
    g = keyed_graph(engine_registry, 5)
    g.evaluate("k1.out", progress=lambda n, d, t, m: n and seen.append(gc.get_freeze_count()))
    assert seen and min(seen) > 0
    assert gc.get_freeze_count() == 0
    g.set_param("k1", "factor", -1.0)
    with pytest.raises(Cancelled):
        token = CancelToken()
        token.cancel()
        g.evaluate("k1.out", cancel=token)
    assert gc.get_freeze_count() == 0  # unfrozen when an evaluation stops early too


def test_a_process_that_froze_objects_keeps_them_frozen(engine_registry):
    import gc

    gc.freeze()
    try:
        assert gc.get_freeze_count() > 0
        keyed_graph(engine_registry, 3).evaluate("k1.out")
        # not unfrozen by the evaluation (a frozen object freed by its refcount leaves it)
        assert gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()


def test_collector_quieter_while_evaluating(engine_registry):
    import gc

    from nodegraph.collector import GC_YOUNG_THRESHOLD

    before = gc.get_threshold()
    seen = []
    g = keyed_graph(engine_registry, 5)
    g.evaluate("k1.out", progress=lambda n, d, t, m: n and seen.append(gc.get_threshold()[0]))
    assert seen and min(seen) >= GC_YOUNG_THRESHOLD  # every report from inside a node
    assert gc.get_threshold() == before
    g.set_param("k1", "factor", -1.0)
    with pytest.raises(Cancelled):
        token = CancelToken()
        token.cancel()
        g.evaluate("k1.out", cancel=token)
    assert gc.get_threshold() == before  # restored when an evaluation stops early too
