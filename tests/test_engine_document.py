"""Graph documents: round trip, refusals, placeholders, migration, atomic save, fuzzed loads."""

import json
import os

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nodegraph import Graph, GraphFormatError
from nodegraph.document import document_text, parse_document


def sample_doc():
    return {
        "format": "rotograph.graph", "version": 1,
        "nodes": {
            "a": {"type": "test.const", "params": {"value": 3.0}, "pos": [10, 20]},
            "b": {"type": "test.add", "params": {"offset": 0.5}, "pos": [200, 20.5],
                  "bypass": True},
            "k": {"type": "test.keys", "params": {"values": {"1": 2.0}}, "pos": [0, 100]},
        },
        "links": [["a.out", "b.a"]],
        "meta": {"title": "t", "description": "d"},
    }


def test_compact_text_is_the_same_document(tmp_path, engine_registry):
    # the autosave's side file: json's C encoder, no indentation; it loads as the save does
    g = Graph.load(write(tmp_path, sample_doc()), engine_registry)
    compact, indented = document_text(g, compact=True), document_text(g)
    assert json.loads(compact) == json.loads(indented) and "\n " not in compact
    side = tmp_path / "side.graph.json"
    side.write_text(compact)
    assert Graph.load(side, engine_registry).to_document() == g.to_document()


def write(tmp_path, doc, name="g.graph.json"):
    p = tmp_path / name
    p.write_text(json.dumps(doc) if not isinstance(doc, str) else doc)
    return p


def test_save_load_save_is_byte_identical(tmp_path, engine_registry):
    p = write(tmp_path, sample_doc())
    g = Graph.load(p, engine_registry)
    out1 = tmp_path / "one.graph.json"
    g.save(out1)
    g2 = Graph.load(out1, engine_registry)
    out2 = tmp_path / "two.graph.json"
    g2.save(out2)
    assert out1.read_bytes() == out2.read_bytes()
    assert g2.node("b").bypass and g2.node("b").pos == (200.0, 20.5)
    assert g2.evaluate("b.out") == 3.0


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d.update(format="other"), "format is 'other'"),
    (lambda d: d.update(version=99), "newer than this rotograph reads"),
    (lambda d: d.update(version="1"), "version: expected an integer"),
    (lambda d: d["nodes"]["a"].update(params={"value": "x"}),
     r"nodes.a.params.value: expected a number"),
    (lambda d: d["nodes"]["a"].update(pos=[1]), r"nodes.a.pos"),
    (lambda d: d["nodes"]["b"].update(bypass="yes"), r"nodes.b.bypass"),
    (lambda d: d["nodes"].update({"bad id": {"type": "test.const"}}), r"nodes.bad id"),
    (lambda d: d["links"].append(["a.out", "b.zz"]), r"links\[1\].*no input 'zz'"),
    (lambda d: d["links"].append(["b.out", "b.b"]), r"links\[1\].*cycle"),
    (lambda d: d["links"].append(["a.out", "b.a"]), r"links\[1\].*already linked"),
    (lambda d: d["links"].append(["k.out", "b.b"]), r"links\[1\].*type mismatch"),
    (lambda d: d.update(links={}), "links: expected a list"),
])
def test_loader_refusals_name_the_field(tmp_path, engine_registry, mutate, message):
    doc = sample_doc()
    mutate(doc)
    with pytest.raises(GraphFormatError, match=message):
        Graph.load(write(tmp_path, doc), engine_registry)


def _chain_doc(n: int, reverse: bool) -> dict:
    nodes = {"n0": {"type": "test.const", "params": {"value": 1.0}}}
    nodes.update({f"n{i}": {"type": "test.add", "params": {"offset": 1.0}} for i in range(1, n)})
    links = [[f"n{i - 1}.out", f"n{i}.a"] for i in range(1, n)]
    return {"format": "rotograph.graph", "version": 1, "nodes": nodes,
            "links": links[::-1] if reverse else links}


@pytest.mark.parametrize("reverse", [False, True])
def test_long_chain_loads_in_any_link_order(tmp_path, engine_registry, reverse):
    # links listed downstream-first once cost a reachability walk each (quadratic)
    g = Graph.load(write(tmp_path, _chain_doc(300, reverse)), engine_registry)
    assert g.inputs_of("n150") == {"a": "n149.out"} and g.inputs_of("n0") == {}
    assert g.evaluate("n299.out") == 300.0
    g.disconnect("n150.a")
    assert g.inputs_of("n150") == {}


def test_cycle_found_once_for_the_whole_graph(tmp_path, engine_registry):
    doc = _chain_doc(50, True)
    doc["nodes"]["n0"] = {"type": "test.add", "params": {"offset": 1.0}}
    doc["links"].append(["n49.out", "n0.a"])
    with pytest.raises(GraphFormatError, match=r"links\[\d+\].*cycle \(n"):
        Graph.load(write(tmp_path, doc), engine_registry)


def test_not_json_and_missing_file(tmp_path, engine_registry):
    with pytest.raises(GraphFormatError, match="not valid JSON"):
        Graph.load(write(tmp_path, "{nope"), engine_registry)
    with pytest.raises(GraphFormatError, match="no such file"):
        Graph.load(tmp_path / "missing.graph.json", engine_registry)
    with pytest.raises(GraphFormatError, match=r"version: 'NaN' is not a finite number"):
        Graph.load(write(tmp_path, '{"format": "rotograph.graph", "version": NaN}'),
                   engine_registry)


def test_unknown_type_is_a_placeholder_written_back_unchanged(tmp_path, engine_registry):
    doc = sample_doc()
    doc["nodes"]["future"] = {"type": "vendor.magic", "params": {"spell": [1, 2, {"x": "y"}]},
                              "pos": [5, 5], "colour": "red"}
    doc["links"] += [["a.out", "future.in"], ["future.result", "b.b"]]
    g = Graph.load(write(tmp_path, doc), engine_registry)
    assert g.node("future").is_placeholder
    g.evaluate(raise_errors=False)
    assert "unknown node type 'vendor.magic'" in g.errors["future"].message
    assert g.errors["b"].message == "upstream failed: future"
    g.save(tmp_path / "back.graph.json")
    back = json.loads((tmp_path / "back.graph.json").read_text())
    assert back["nodes"]["future"] == doc["nodes"]["future"]
    assert ["future.result", "b.b"] in back["links"]


def test_unknown_param_kept(tmp_path, engine_registry):
    doc = sample_doc()
    doc["nodes"]["a"]["params"]["later"] = 5
    g = Graph.load(write(tmp_path, doc), engine_registry)
    g.save(tmp_path / "x.graph.json")
    assert json.loads((tmp_path / "x.graph.json").read_text())["nodes"]["a"]["params"]["later"] == 5


def test_version_0_is_migrated(tmp_path, engine_registry):
    doc = sample_doc()
    doc["version"] = 0
    doc["links"] = [{"from": "a.out", "to": "b.a"}]
    g = Graph.load(write(tmp_path, doc), engine_registry)
    assert g.links() == [("a.out", "b.a")]
    assert g.to_document()["version"] == 1


@pytest.mark.parametrize("links", [None, "a.out", {"from": "a.out", "to": "b.a"}, 3])
def test_version_0_links_that_are_no_list_are_refused(links):
    doc = {**sample_doc(), "version": 0, "links": links}
    with pytest.raises(GraphFormatError, match="links"):
        parse_document(json.dumps(doc))


def test_failed_save_keeps_previous_file(tmp_path, engine_registry, monkeypatch):
    p = write(tmp_path, sample_doc())
    g = Graph.load(p, engine_registry)
    g.save(p)
    before = p.read_bytes()
    g.set_param("a", "value", 9.0)

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", boom)
    with pytest.raises(OSError):
        g.save(p)
    assert p.read_bytes() == before
    assert [f for f in os.listdir(tmp_path) if f.endswith(".tmp")] == []
    assert g.modified


def test_relative_paths_resolve_against_graph_folder(tmp_path, engine_registry):
    from nodegraph import NodeType, Output, Param

    seen = {}

    def compute(ctx, inputs, params):
        seen["file"] = params["file"]
        return {"out": params["file"]}

    engine_registry.add(NodeType("test.file", "test", "path", outputs=(Output("out", "str"),),
                                 params=(Param("file", "path", ""),), compute=compute))
    sub = tmp_path / "shots"
    sub.mkdir()
    doc = {"format": "rotograph.graph", "version": 1,
           "nodes": {"f": {"type": "test.file", "params": {"file": "data/x.json"}}}, "links": []}
    g = Graph.load(write(sub, doc), engine_registry)
    g.evaluate()
    assert seen["file"] == str(sub / "data" / "x.json")


def test_loading_never_imports_or_runs_what_the_file_names(tmp_path, engine_registry):
    doc = sample_doc()
    doc["nodes"]["evil"] = {"type": "os.system", "params": {"command": "touch pwned"}}
    doc["nodes"]["evil2"] = {"type": "__import__('os').system('touch pwned')"}
    g = Graph.load(write(tmp_path, doc), engine_registry)
    g.evaluate(raise_errors=False)
    assert not (tmp_path / "pwned").exists() and not os.path.exists("pwned")
    assert g.node("evil").is_placeholder


json_leaf = st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.floats(allow_nan=False),
                      st.text(max_size=6))
json_value = st.recursive(json_leaf, lambda c: st.one_of(
    st.lists(c, max_size=4), st.dictionaries(st.text(max_size=5), c, max_size=4)), max_leaves=12)


def _mutations():
    paths = [("format",), ("version",), ("nodes",), ("links",), ("meta",), ("nodes", "a"),
             ("nodes", "a", "type"), ("nodes", "a", "params"), ("nodes", "a", "params", "value"),
             ("nodes", "b", "pos"), ("nodes", "k", "params", "values"), ("links", 0),
             ("links", 0, 1), ("nodes", "b", "mute")]
    return st.lists(st.tuples(st.sampled_from(paths), json_value), min_size=1, max_size=4)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_mutations())
def test_fuzzed_documents_raise_only_graph_format_error(mutations):
    import engine_nodes

    reg = engine_registry_cache()
    doc = sample_doc()
    for path, value in mutations:
        target = doc
        try:
            for key in path[:-1]:
                target = target[key]
            target[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue
    text = json.dumps(doc)
    try:
        g = Graph.from_document(parse_document(text), registry=reg)
    except GraphFormatError:
        return
    g.evaluate(raise_errors=False)
    document_text(g)
    assert engine_nodes  # the registry module stays importable


_REG = []


def engine_registry_cache():
    import engine_nodes

    if not _REG:
        _REG.append(engine_nodes.registry())
    return _REG[0]


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=200))
def test_fuzzed_bytes_raise_only_graph_format_error(data):
    try:
        parse_document(data)
    except GraphFormatError:
        pass


def test_home_relative_paths_are_expanded(tmp_path, engine_registry, monkeypatch):
    from nodegraph import NodeType, Output, Param

    monkeypatch.setenv("HOME", str(tmp_path))
    engine_registry.add(NodeType("test.home", "test", "path", outputs=(Output("out", "str"),),
                                 params=(Param("file", "path", ""),),
                                 compute=lambda c, i, p: {"out": p["file"]}))
    g = Graph(engine_registry, base_dir=tmp_path / "graphs")
    g.add_node("test.home", "h", {"file": "~/shots/a.json"})
    assert g.evaluate("h.out") == str(tmp_path / "shots" / "a.json")
