"""Output file names a graph file gives that name no file: a folder ('.', 'renders/'),
or a name longer than a file system takes. `check` said nothing of them; `run` failed
after the solve with "ValueError: PosixPath('.') has an empty name", wrote `renders/` as
`renders.bvh`, or got the OS's "File name too long" from the temp file beside it."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from nodegraph.cli import main
from nodegraph.fileio import NAME_MAX, atomic_write, longest_file_name, temp_beside
from nodegraph.outputs import output_name_problem, output_path

ROOT = Path(__file__).resolve().parents[1]
WALK = ROOT / "graphs" / "walk_cycle.graph.json"
FOLDERS = [".", "..", "renders/", "renders/.", "renders/..", "./"]


@pytest.mark.parametrize("name", FOLDERS)
def test_a_folder_is_no_output_file_name(tmp_path, name):
    outside, why = output_name_problem(name)
    assert not outside and "names a folder, not a file" in why  # --allow-outside or not
    with pytest.raises(Exception, match="names a folder, not a file"):
        output_path(tmp_path, "bvh", name, ".bvh", (".bvh",), allow_outside=True)


def test_the_longest_name_a_write_can_place_is_written_and_one_more_is_refused(tmp_path):
    most = longest_file_name()
    assert 150 < most < NAME_MAX
    fits = "x" * (most - 4) + ".bvh"
    assert output_name_problem(fits) is None
    p = output_path(tmp_path, "bvh", fits, ".bvh", (".bvh",))
    atomic_write(p, "HIERARCHY\n")
    temp_beside(p).unlink()  # the other writers' temp file beside it fits too
    assert p.read_text() == "HIERARCHY\n"
    for name in ("x" * (most - 3) + ".bvh", "é" * most + ".bvh", "d" * 256 + "/a.bvh"):
        outside, why = output_name_problem(name)
        assert not outside and "bytes long; at most" in why
    assert output_name_problem("d" * NAME_MAX + "/a.bvh") is None  # a folder may be longer


def test_check_names_them_and_run_refuses_them_clearly(tmp_path, capsys):
    shot = tmp_path / "shot"
    shot.mkdir()
    shutil.copytree(ROOT / "graphs" / "data", shot / "data")
    doc = json.loads(WALK.read_text())
    doc["nodes"]["bvh"]["params"]["filename"] = "."
    doc["nodes"]["gltf"]["params"]["filename"] = "x" * 300 + ".glb"
    (shot / "g.graph.json").write_text(json.dumps(doc))
    assert main(["check", str(shot / "g.graph.json")]) == 1
    lines = capsys.readouterr().out.splitlines()
    said = {line.split(":")[0]: line for line in lines[:-1]}
    assert "names a folder" in said["bvh.filename"]
    assert "…" in said["gltf.filename"] and "304 bytes long" in said["gltf.filename"]
    out = tmp_path / "out"
    assert main(["run", str(shot / "g.graph.json"), "--out", str(out), "--quiet",
                 "--set", "preview.width=32", "--set", "preview.height=24",
                 "--set", "preview.frames=0-4"]) == 1
    err = capsys.readouterr().err
    assert "names a folder, not a file" in err and "bytes long" in err
    assert "ValueError" not in err and "File name too long" not in err
    assert not list(out.glob("*.bvh")) and not list(out.glob("*.glb"))
