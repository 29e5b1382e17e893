"""The `rotograph` command: run with --set/--stats, check, nodes listings, exit codes."""

import json
import subprocess
import sys

from nodegraph.cli import main, nodes_markdown


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "nodegraph.cli", *args], capture_output=True,
                          text=True, timeout=120)


def test_nodes_listing_formats():
    r = run_cli("nodes", "--json")
    assert r.returncode == 0, r.stderr
    types = json.loads(r.stdout)
    assert all({"name", "category", "inputs", "outputs", "params"} <= set(t) for t in types)
    md = run_cli("nodes", "--markdown").stdout
    assert md.startswith("# Node reference")


def test_markdown_lists_params():
    import engine_nodes

    text = nodes_markdown(engine_nodes.registry().types())
    assert "## `test.const`" in text and "| `value` | float [-1000000000.0..1000000000.0]" in text


def test_check_reports_unknown_types(tmp_path, capsys):
    doc = {"format": "rotograph.graph", "version": 1,
           "nodes": {"x": {"type": "vendor.none", "params": {}}}, "links": []}
    p = tmp_path / "g.graph.json"
    p.write_text(json.dumps(doc))
    assert main(["check", str(p)]) == 1
    assert "unknown node type 'vendor.none'" in capsys.readouterr().out


def test_run_missing_graph_is_a_clear_error(tmp_path, capsys):
    assert main(["run", str(tmp_path / "none.graph.json")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_bad_set_syntax(tmp_path, capsys):
    doc = {"format": "rotograph.graph", "version": 1, "nodes": {}, "links": []}
    p = tmp_path / "g.graph.json"
    p.write_text(json.dumps(doc))
    assert main(["run", str(p), "--set", "oops"]) == 2
    assert "expected NODE.PARAM=VALUE" in capsys.readouterr().err


def test_run_prints_failing_node_and_exits_nonzero(tmp_path, capsys, monkeypatch):
    import engine_nodes

    import nodegraph.registry as registry

    monkeypatch.setattr(registry, "_default", engine_nodes.registry())
    doc = {"format": "rotograph.graph", "version": 1,
           "nodes": {"a": {"type": "test.const", "params": {"value": 2.0}},
                     "bad": {"type": "test.fail", "params": {}},
                     "ok": {"type": "test.add", "params": {"offset": 1.0}}},
           "links": [["a.out", "bad.x"], ["a.out", "ok.a"]]}
    p = tmp_path / "g.graph.json"
    p.write_text(json.dumps(doc))
    assert main(["run", str(p), "--quiet", "--stats", "--set", "ok.offset=5"]) == 1
    out = capsys.readouterr()
    assert "error: bad: asked to fail" in out.err
    stats = json.loads(out.out.strip().splitlines()[-1])
    assert stats["nodes"]["ok"]["evals"] == 1 and stats["nodes"]["bad"]["status"] == "error"
    doc["nodes"]["bad"]["params"]["fail"] = False
    p.write_text(json.dumps(doc))
    assert main(["run", str(p), "--quiet"]) == 0


def test_run_warns_on_a_misspelt_param_and_check_names_it(tmp_path, capsys, monkeypatch):
    # a typo in a param name leaves the default in force: run must say so, not stay silent
    import engine_nodes

    import nodegraph.registry as registry

    monkeypatch.setattr(registry, "_default", engine_nodes.registry())
    doc = {"format": "rotograph.graph", "version": 1,
           "nodes": {"a": {"type": "test.const", "params": {"value": 2.0}},
                     "ok": {"type": "test.add", "params": {"ofset": 1.0}}},
           "links": [["a.out", "ok.a"]]}
    p = tmp_path / "g.graph.json"
    p.write_text(json.dumps(doc))
    assert main(["run", str(p), "--quiet", "--out", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    assert "warning: ok: unknown parameter 'ofset' = 1.0" in err
    assert "did you mean 'offset'?" in err
    assert main(["check", str(p)]) == 1
    assert "ok: unknown parameter 'ofset'" in capsys.readouterr().out
