"""`rotograph run` refused a bad output name only when its writer ran: after the whole
solve, and after the other writers had written their files. `rotograph batch` said it
before a shot ran; `run` now does too (one helper, `outputs.output_name_problems`, serves
`check`, `run` and `batch`), and a name Windows reserves for a device is refused by all."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from nodegraph import Graph
from nodegraph.cli import main
from nodegraph.outputs import output_name_problem, output_name_problems, output_path

ROOT = Path(__file__).resolve().parents[1]
WALK = ROOT / "graphs" / "walk_cycle.graph.json"
BAD = ["../x.bvh", ".", "renders/", "x" * 5000 + ".bvh", "a\x00b.bvh", "CON", "aux.bvh",
       "renders/nul/walk.bvh", "Com1 .bvh", "/tmp/elsewhere.bvh"]


@pytest.mark.parametrize("name", BAD)
def test_run_refuses_a_bad_output_name_before_it_evaluates_anything(tmp_path, capsys, name,
                                                                    monkeypatch):
    ran = []
    monkeypatch.setattr(Graph, "evaluate", lambda *a, **k: ran.append(1))
    doc = json.loads(WALK.read_text())
    doc["nodes"]["bvh"]["params"]["filename"] = name  # NUL: only a graph file can hold it
    graph = tmp_path / "g.graph.json"
    graph.write_text(json.dumps(doc))
    out = tmp_path / "out"
    assert main(["run", str(graph), "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert not ran and not out.exists()
    assert err.startswith("error: bvh.filename: ") and "nothing evaluated" in err
    assert "Traceback" not in err and "File name too long" not in err


def test_run_with_allow_outside_refuses_only_what_it_cannot_allow(tmp_path, capsys,
                                                                   monkeypatch):
    ran = []
    monkeypatch.setattr(Graph, "evaluate", lambda *a, **k: ran.append(1))
    args = ["run", str(WALK), "--out", str(tmp_path / "out"), "--quiet", "--allow-outside"]
    assert main([*args, "--set", "bvh.filename=renders/"]) == 1
    assert "names a folder" in capsys.readouterr().err and not ran
    assert main([*args, "--set", f"bvh.filename={tmp_path / 'aux' / 'w.bvh'}"]) == 0
    assert ran == [1]  # the user's own folder named aux is theirs to name


def test_a_muted_writer_is_not_refused(tmp_path, monkeypatch):
    ran = []
    monkeypatch.setattr(Graph, "evaluate", lambda *a, **k: ran.append(1))
    doc = json.loads(WALK.read_text())
    doc["nodes"]["bvh"]["params"]["filename"] = "."
    doc["nodes"]["bvh"]["mute"] = True
    graph = tmp_path / "g.graph.json"
    graph.write_text(json.dumps(doc))
    assert main(["run", str(graph), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    assert ran == [1]


@pytest.mark.parametrize("name", ["CON", "prn.bvh", "Aux.tar.gz", "NUL .glb", "com7.mp4",
                                  "LPT0.png", "renders/con/walk.bvh", "CONOUT$.csv"])
def test_a_windows_device_name_is_refused_as_an_output(tmp_path, name):
    outside, why = output_name_problem(name)
    assert not outside and "Windows reserves" in why and "give another name" in why
    with pytest.raises(Exception, match="Windows reserves"):
        output_path(tmp_path, "bvh", name, ".bvh", allow_outside=True)


@pytest.mark.parametrize("name", ["console.bvh", "auxiliary.glb", "walk.con.bvh", "com10.bvh",
                                  "nul_walk.bvh", "renders/lpt/walk.bvh"])
def test_names_that_only_begin_like_a_device_are_plain(name):
    assert output_name_problem(name) is None


def test_check_run_and_batch_share_one_list_of_refused_names():
    g = Graph.load(WALK)
    g.set_param("bvh", "filename", "../x.bvh")
    g.set_param("gltf", "filename", "renders/")
    assert output_name_problems(g.nodes["bvh"]) == [
        ("filename", True, "output '../x.bvh' leaves the output folder")]
    assert output_name_problems(g.nodes["bvh"], allow_outside=True) == []
    (name, outside, why), = output_name_problems(g.nodes["gltf"], allow_outside=True)
    assert name == "filename" and not outside and "names a folder" in why
    from nodegraph.batch.runner import output_problems

    assert [nid for nid, _ in output_problems(g)] == ["bvh", "gltf"]


@pytest.mark.parametrize("how", ["mute", "bypass"])
def test_a_writer_that_will_not_run_is_not_refused_by_run_or_batch(tmp_path, how):
    from nodegraph.batch.runner import output_problems

    g = Graph.load(WALK)
    g.set_param("bvh", "filename", ".")
    assert [nid for nid, _ in output_problems(g)] == ["bvh"]
    setattr(g.nodes["bvh"], how, True)
    assert output_problems(g) == []


@pytest.mark.parametrize("second", ["walk_cycle.bvh", "Walk_Cycle.BVH", "./walk_cycle.bvh"])
def test_two_writers_naming_one_file_are_refused_before_the_solve(tmp_path, capsys,
                                                                   monkeypatch, second):
    """Two export nodes given one name (or names differing only in letter case: one file
    on SMB, macOS, Windows): the second writer failed after the solve; the one whose
    file landed first was silently the one kept on a case-insensitive share."""
    doc = json.loads(WALK.read_text())
    doc["nodes"]["bvh_m"] = {"type": "output.export_bvh",
                             "params": {"filename": second, "unit": "m"}}
    doc["links"].append(["hip_sway.clip", "bvh_m.clip"])
    graph = tmp_path / "g.graph.json"
    graph.write_text(json.dumps(doc))
    assert main(["check", str(graph)]) == 1
    said = capsys.readouterr().out
    assert "bvh_m.filename: output " in said and "is also written by bvh.filename" in said
    ran = []
    monkeypatch.setattr(Graph, "evaluate", lambda *a, **k: ran.append(1))
    assert main(["run", str(graph), "--out", str(tmp_path / "out"), "--quiet"]) == 1
    assert "give each writer its own file name" in capsys.readouterr().err and not ran
    if second.startswith("./"):
        return
    monkeypatch.undo()
    g = Graph.load(WALK)  # from a script, the second writer still refuses, after the solve
    g.out_dir = tmp_path / "lib"
    for nid in ("gltf", "preview"):
        g.remove_node(nid)
    g.add_node("output.export_bvh", id="bvh_m", params={"filename": second, "unit": "m"})
    g.connect("hip_sway.clip", "bvh_m.clip")
    g.evaluate(raise_errors=False)
    failed = [n for n in ("bvh", "bvh_m") if n in g.errors]
    assert len(failed) == 1 and "also written by node" in g.errors[failed[0]].message
    if second != "walk_cycle.bvh":
        assert "differs only in letter case" in g.errors[failed[0]].message


@pytest.mark.parametrize("param, name, said", [
    ("bvh.filename", "walk.glb", "this writes .bvh files"),
    ("preview.filename", "walk.mov", "this writes .mp4 or .png files"),
    ("gltf.filename", "walk.fbx", "this writes .glb or .gltf files"),
    ("footprints.png", "plot.jpg", "this writes .png files")])
def test_a_name_with_a_suffix_its_writer_does_not_write_is_refused_first(tmp_path, capsys,
                                                                        monkeypatch, param,
                                                                        name, said):
    ran = []
    monkeypatch.setattr(Graph, "evaluate", lambda *a, **k: ran.append(1))
    assert main(["run", str(WALK), "--out", str(tmp_path / "out"), "--quiet",
                 "--set", f"{param}={name}"]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"error: {param}: output file name {name!r}: {said}") and not ran
    g = Graph.load(WALK)
    nid, p = param.split(".")
    for ok in (name.rsplit(".", 1)[0], name.rsplit(".", 1)[0] + said.split()[2].upper()):
        g.set_param(nid, p, ok)  # no suffix: the writer's own; its own in any case
        assert output_name_problems(g.nodes[nid]) == [], ok
