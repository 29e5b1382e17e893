"""The one write path, tried as a hostile user would: nothing written outside --out,
user files intact (hash before and after), exit status != 0 with the reason named,
modes from the umask, orphan temp files cleaned, one run per folder, per-node rewrites."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from nodegraph import Graph, GraphFormatError, NodeGraphError
from nodegraph.cli import main
from nodegraph.fileio import HOST, clean_orphan_temps
from nodegraph.outputs import MANIFEST, Outputs, run_lock

ROOT = Path(__file__).resolve().parents[1]
WALK = ROOT / "graphs" / "walk_cycle.graph.json"
# The sample walk, small and quick: a 32x24 preview, a few frames.
QUICK = ["--set", "preview.width=32", "--set", "preview.height=24",
         "--set", "preview.frames=0-4", "--quiet"]


def _digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _tree(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): _digest(p) for p in sorted(folder.rglob("*"))
            if p.is_file()}


@pytest.fixture
def shot(tmp_path) -> Path:
    """A copy of the sample walk graph and its data in a folder of its own."""
    d = tmp_path / "shot"
    d.mkdir()
    shutil.copy(WALK, d / WALK.name)
    shutil.copytree(ROOT / "graphs" / "data", d / "data")
    return d


def _run(shot: Path, out: Path, *args: str, capsys=None) -> int:
    return main(["run", str(shot / WALK.name), "--out", str(out), *QUICK, *args])


# --- nothing outside --out; user files intact ------------------------------------------

ESCAPES = [
    ("footprints.png=../../fp_escape.png", "leaves the output folder"),
    ("footprints.png=/tmp/fp_escape_abs.png", "--allow-outside"),
    ("bvh.filename=../walk.bvh", "leaves the output folder"),
    ("gltf.filename=~/walk_escape.glb", "--allow-outside"),
    ("preview.filename=sub/../../x.mp4", "leaves the output folder"),
]


@pytest.mark.parametrize("setting,reason", ESCAPES)
def test_nothing_is_written_outside_out(shot, tmp_path, capsys, setting, reason):
    out = tmp_path / "a" / "out"
    before = _tree(tmp_path)
    assert _run(shot, out, "--set", setting) != 0
    err = capsys.readouterr().err
    assert reason in err
    after = {k: v for k, v in _tree(tmp_path).items() if not k.startswith("a/out/")}
    assert after == before
    assert not Path("/tmp/fp_escape_abs.png").exists()
    assert not (Path.home() / "walk_escape.glb").exists()


def test_absolute_path_with_overwrite_in_a_graph_file_cannot_replace_a_user_file(
        shot, tmp_path, capsys):
    victim = tmp_path / "notes.txt"
    victim.write_text("my notes\n")
    digest = _digest(victim)
    doc = json.loads((shot / WALK.name).read_text())
    doc["nodes"]["bvh"]["params"].update(filename=str(victim.with_suffix(".bvh")),
                                         overwrite=True)
    doc["nodes"]["gltf"]["params"].update(filename=str(victim), overwrite=True)
    (shot / WALK.name).write_text(json.dumps(doc))
    assert _run(shot, tmp_path / "out") != 0
    assert "--allow-outside" in capsys.readouterr().err
    assert _digest(victim) == digest and not victim.with_suffix(".bvh").exists()


def test_allow_outside_is_the_users_choice(shot, tmp_path):
    target = tmp_path / "elsewhere" / "walk.bvh"
    assert _run(shot, tmp_path / "out", "--allow-outside", "--set",
                f"bvh.filename={target}") == 0
    assert target.read_text().startswith("HIERARCHY")


def test_check_names_the_outputs_run_would_refuse(shot, capsys):
    """`check` said nothing of an output outside --out: the run refused it only after the
    solve. Now it says each one, naming the param and the switch that allows it."""
    doc = json.loads((shot / WALK.name).read_text())
    doc["nodes"]["bvh"]["params"]["filename"] = "../walk.bvh"
    doc["nodes"]["footprints"]["params"]["png"] = "/tmp/fp.png"
    doc["nodes"]["gltf"]["params"]["filename"] = "~/walk.glb"
    doc["nodes"]["preview"]["params"]["filename"] = "C:\\shots\\walk.mp4"
    (shot / "hostile.graph.json").write_text(json.dumps(doc))
    assert main(["check", str(shot / "hostile.graph.json")]) == 1
    lines = capsys.readouterr().out.splitlines()
    said = {line.split(":")[0]: line for line in lines[:-1]}
    assert set(said) == {"bvh.filename", "footprints.png", "gltf.filename", "preview.filename"}
    assert "leaves the output folder" in said["bvh.filename"]
    assert "--allow-outside" in said["footprints.png"] and "outside" in said["gltf.filename"]
    assert "Windows path" in said["preview.filename"] and "4 problem(s)" in lines[-1]
    # what the user allows is no problem; a Windows drive means nothing here either way
    assert main(["check", "--allow-outside", str(shot / "hostile.graph.json")]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0] for line in lines[:-1]] == ["preview.filename"]
    assert main(["check", str(shot / WALK.name)]) == 0


def test_a_graph_saved_on_windows_writes_its_subfolders_not_backslashed_names(shot, tmp_path,
                                                                              capsys):
    out = tmp_path / "out"
    assert _run(shot, out, "--set", "bvh.filename=renders\\walk.bvh") == 0
    assert (out / "renders" / "walk.bvh").read_text().startswith("HIERARCHY")
    assert not any("\\" in p.name for p in out.rglob("*"))
    assert _run(shot, out, "--set", "bvh.filename=D:\\shots\\walk.bvh",
                "--allow-outside") != 0
    assert "Windows path" in capsys.readouterr().err


def test_a_graph_saved_on_windows_reads_its_backslashed_inputs(shot, tmp_path, capsys):
    """Notepad's BOM, CRLF lines and `data\\walk_drawings.png`: the inputs were "file not
    found" (a name with backslashes); a drive path is named by `check`."""
    doc = json.loads((shot / WALK.name).read_text())
    doc["nodes"]["drawings"]["params"]["file"] = "data\\walk_drawings.png"
    doc["nodes"]["trace"]["params"]["file"] = "data\\walk_drawings.trace.json"
    text = json.dumps(doc, indent=2).replace("\n", "\r\n")
    (shot / "win.graph.json").write_bytes(text.encode("utf-8-sig"))
    out = tmp_path / "out"
    assert main(["run", str(shot / "win.graph.json"), "--out", str(out), *QUICK]) == 0
    assert _run(shot, tmp_path / "plain") == 0
    assert (out / "walk_cycle.bvh").read_bytes() == (tmp_path / "plain" / "walk_cycle.bvh"
                                                      ).read_bytes()
    doc["nodes"]["trace"]["params"]["file"] = "D:\\shoot\\walk.trace.json"
    (shot / "drive.graph.json").write_text(json.dumps(doc))
    capsys.readouterr()
    assert main(["check", str(shot / "drive.graph.json")]) == 1
    said = capsys.readouterr().out
    assert "trace.file: 'D:\\\\shoot\\\\walk.trace.json' is a Windows path" in said


def test_a_set_file_typed_in_the_shell_is_the_working_folders(shot, tmp_path, monkeypatch,
                                                              capsys):
    """`--set trace.file=mytrace.json` from the folder holding it looked beside the graph
    instead ("trace file not found: <graph folder>/mytrace.json"); a name only the graph's
    folder holds is still that one."""
    here = tmp_path / "work"
    here.mkdir()
    shutil.copy(shot / "data" / "walk_drawings.trace.json", here / "mytrace.json")
    monkeypatch.chdir(here)
    assert _run(shot, tmp_path / "out", "--set", "trace.file=mytrace.json") == 0
    assert _run(shot, tmp_path / "out2", "--set",
                "trace.file=data/walk_drawings.trace.json") == 0  # the graph's folder's
    assert _run(shot, tmp_path / "out3", "--set", "trace.file=nothere.json") != 0
    assert f"{shot / 'nothere.json'}" in capsys.readouterr().err


def test_a_full_disk_keeps_the_previous_files_and_says_so(shot, tmp_path, monkeypatch, capsys):
    import builtins
    import errno

    out = tmp_path / "out"
    assert _run(shot, out) == 0
    before = _tree(out)
    real_open = builtins.open

    def full(file, mode="r", *args, **kwargs):
        if "w" in mode and Path(str(file)).parent == out and ".rg" in Path(str(file)).name:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_open(file, mode, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", full)
    capsys.readouterr()
    assert _run(shot, out, "--set", "bvh.unit=m") != 0
    err = capsys.readouterr().err
    assert "error: bvh: cannot read or write its files: No space left on device" in err
    monkeypatch.setattr(builtins, "open", real_open)
    assert {k: v for k, v in _tree(out).items() if not k.startswith(".")} == \
        {k: v for k, v in before.items() if not k.startswith(".")}
    assert not [p for p in out.iterdir() if ".rg" in p.name]  # no temp file left


USER_FILES = ["footprints.png", "walk_cycle.bvh", "walk_cycle.glb", "walk_cycle.mp4"]


@pytest.mark.parametrize("name", USER_FILES)
def test_a_users_file_in_out_is_refused_not_replaced(shot, tmp_path, capsys, name):
    out = tmp_path / "out"
    out.mkdir()
    mine = out / name
    mine.write_bytes(b"the user's own " + name.encode())
    digest = _digest(mine)
    assert _run(shot, out) != 0
    assert "refusing to overwrite" in capsys.readouterr().err
    assert _digest(mine) == digest


def test_plot_nodes_refuse_a_users_picture(tmp_path):
    """timing_curve's plot (and every node writing through ctx.outputs) guards too."""
    g = Graph.load(WALK)
    g.out_dir = tmp_path / "out"
    g.out_dir.mkdir()
    mine = g.out_dir / "timing_timing.png"
    mine.write_bytes(b"mine")
    g.set_param("timing", "plot", True)
    g.evaluate("timing", raise_errors=False)
    assert "refusing to overwrite" in g.errors["timing"].message
    assert mine.read_bytes() == b"mine"
    mine.unlink()
    g.evaluate("timing")
    assert mine.read_bytes().startswith(b"\x89PNG")


def test_still_preview_never_writes_png_bytes_into_an_mp4(shot, tmp_path, capsys):
    out = tmp_path / "out"
    assert _run(shot, out, "--set", "preview.mode=still") != 0
    assert "must end in .png" in capsys.readouterr().err
    assert not (out / "walk_cycle.mp4").exists()
    assert _run(shot, out, "--set", "preview.mode=still",
                "--set", "preview.filename=still.png") == 0
    assert (out / "still.png").read_bytes().startswith(b"\x89PNG")


def test_out_naming_a_file_is_a_clear_error(shot, tmp_path, capsys):
    f = tmp_path / "out.txt"
    f.write_text("not a folder")
    assert _run(shot, f) == 2
    err = capsys.readouterr().err
    assert "is a file, not a folder" in err and "Traceback" not in err
    assert f.read_text() == "not a folder"


@pytest.mark.parametrize("nid", ["a\nb", "a/b", "..", "a\\b", "x" * 200, "a\r", "a b"])
def test_node_ids_that_are_not_file_names_are_refused(tmp_path, nid):
    doc = {"format": "rotograph.graph", "version": 1,
           "nodes": {nid: {"type": "output.export_bvh"}}, "links": []}
    p = tmp_path / "g.graph.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(GraphFormatError, match="node ids"):
        Graph.load(p)
    with pytest.raises(NodeGraphError):
        Graph().add_node("output.export_bvh", id=nid)


# --- how files land --------------------------------------------------------------------

def test_every_output_follows_the_umask(shot, tmp_path):
    old = os.umask(0o022)
    try:
        out = tmp_path / "out"
        assert _run(shot, out) == 0
    finally:
        os.umask(old)
    files = [p for p in out.rglob("*") if p.is_file() and p.name != ".rotograph.lock"]
    assert {p.suffix for p in files} >= {".bvh", ".glb", ".mp4", ".png", ".json"}
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in files}
    assert set(modes.values()) == {0o644}, modes


def test_orphan_temp_files_of_killed_runs_are_removed_on_the_next_run(shot, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    orphan = out / f".walk_cycle.mp4.rg{dead}-{HOST}-abc123.mp4"
    orphan.write_bytes(b"\0" * 1000)
    live = out / f".walk_cycle.mp4.rg{os.getppid()}-{HOST}-abc124.mp4"  # a live process
    live.write_bytes(b"\0")
    user = out / ".walk_cycle.mp4.rgnotes.mp4"  # not our pattern: left alone
    user.write_bytes(b"x")
    assert _run(shot, out) == 0
    assert not orphan.exists() and live.exists() and user.exists()
    assert clean_orphan_temps(out) == []


def test_a_failed_node_leaves_no_temp_files_and_the_old_files(tmp_path):
    out = tmp_path / "out"
    with Outputs(out, "n") as o:
        o.put(o.path("a.txt", ".txt"), "old\n")
    with pytest.raises(RuntimeError), Outputs(out, "n") as o:
        o.put(o.path("a.txt", ".txt"), "new\n")
        o.put(o.path("b.txt", ".txt"), "new\n")
        raise RuntimeError("render failed")
    assert (out / "a.txt").read_text() == "old\n" and not (out / "b.txt").exists()
    assert sorted(p.name for p in out.iterdir()) == sorted(["a.txt", MANIFEST,
                                                            MANIFEST + ".lock"])


def test_a_crash_between_writing_and_recording_does_not_make_the_rerun_refuse(tmp_path,
                                                                               monkeypatch):
    import nodegraph.outputs as outputs

    out = tmp_path / "out"
    real = outputs._update_manifest
    calls = []

    def crash_after_rename(folder, update):
        calls.append(folder)
        if len(calls) == 2:  # the final record, after the files were renamed into place
            raise KeyboardInterrupt("killed")
        real(folder, update)

    monkeypatch.setattr(outputs, "_update_manifest", crash_after_rename)
    with pytest.raises(KeyboardInterrupt), Outputs(out, "n") as o:
        o.put(o.path("a.bvh", ".bvh"), "HIERARCHY 1\n")
    assert (out / "a.bvh").read_text() == "HIERARCHY 1\n"
    monkeypatch.setattr(outputs, "_update_manifest", real)
    with Outputs(out, "n") as o:  # its own file: replaced without overwrite
        o.put(o.path("a.bvh", ".bvh"), "HIERARCHY 2\n")
    assert (out / "a.bvh").read_text() == "HIERARCHY 2\n"


HOLD = textwrap.dedent("""
    import sys
    from nodegraph.outputs import run_lock
    with run_lock(sys.argv[1]):
        print("held", flush=True)
        sys.stdin.read()
""")


def test_two_runs_into_one_out_the_second_is_refused_before_writing(shot, tmp_path, capsys):
    out = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(out)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert _run(shot, out) != 0
        err = capsys.readouterr().err
        assert "another rotograph run" in err and f"pid {holder.pid}" in err
        assert [p.name for p in out.iterdir() if not p.name.startswith(".")] == []
    finally:
        holder.communicate("", timeout=30)
    assert _run(shot, out) == 0  # released (a kill -9 releases it too: it is a flock)
    with run_lock(out), run_lock(out):  # re-entrant within one process
        pass


# --- the engine notices a written file gone, per node ------------------------------------

def test_two_writers_with_the_same_params_each_rewrite_their_own_deleted_file(tmp_path):
    g = Graph.load(WALK)
    g.out_dir = tmp_path / "out"
    for nid in ("bvh", "gltf", "preview"):
        g.remove_node(nid)
    for nid in ("a", "b"):
        g.add_node("output.export_bvh", id=nid)
        g.connect("hip_sway.clip", f"{nid}.clip")
    g.evaluate()
    fa, fb = g.out_dir / "a.bvh", g.out_dir / "b.bvh"
    assert fa.exists() and fb.exists()
    fa.unlink()
    g.evaluate()
    assert fa.exists(), "the first of two same-param writers must write its file again"
    assert g.stats["a"]["evals"] == 2 and g.stats["b"]["evals"] == 1
    fb.write_text("edited\n")
    g.evaluate(raise_errors=False)
    assert "refusing to overwrite" in g.errors["b"].message
    assert fb.read_text() == "edited\n"


def test_the_sync_plot_refuses_a_users_picture(tmp_path):
    g = Graph.load(ROOT / "graphs" / "two_view_capture.graph.json")
    g.out_dir = tmp_path / "out"
    g.out_dir.mkdir()
    g.set_param("sync", "scan_frames", 40)
    mine = g.out_dir / "sync_sync.png"
    mine.write_bytes(b"mine")
    g.evaluate("sync", raise_errors=False)
    assert "refusing to overwrite" in g.errors["sync"].message
    assert mine.read_bytes() == b"mine"


def test_an_out_folder_that_cannot_be_made_is_a_clear_error(shot, capsys):
    assert _run(shot, Path("/proc/rotograph-cannot-be-here/out")) == 2
    err = capsys.readouterr().err
    assert "cannot read or write" in err and "Traceback" not in err


def test_a_graph_save_removes_the_temp_files_of_a_killed_save(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    orphan = tmp_path / f".g.graph.json.rg{dead}-{HOST}-x1y2z3.tmp"
    orphan.write_text("{half a graph")
    g = Graph()
    g.add_node("output.export_bvh", id="bvh")
    old = os.umask(0o027)
    try:
        g.save(tmp_path / "g.graph.json")
    finally:
        os.umask(old)
    assert not orphan.exists()
    assert stat.S_IMODE((tmp_path / "g.graph.json").stat().st_mode) == 0o640


def test_two_nodes_writing_one_file_in_a_run_is_an_error_not_a_silent_replace(tmp_path):
    g = Graph.load(WALK)
    g.out_dir = tmp_path / "out"
    for nid in ("gltf", "preview"):
        g.remove_node(nid)
    g.add_node("output.export_bvh", id="bvh_m", params={"filename": "walk_cycle.bvh",
                                                        "unit": "m"})
    g.connect("hip_sway.clip", "bvh_m.clip")
    g.evaluate(raise_errors=False)
    failed = [n for n in ("bvh", "bvh_m") if n in g.errors]
    assert len(failed) == 1 and "also written by node" in g.errors[failed[0]].message


def test_a_rename_is_made_durable_by_syncing_its_folder(tmp_path, monkeypatch):
    """atomic_write and a node's outputs fsync the folder after the rename (a crash could
    otherwise lose the rename, the file reading as the previous one)."""
    from nodegraph import fileio

    synced: list[str] = []
    real = os.fsync

    def record(fd: int) -> None:
        if stat.S_ISDIR(os.fstat(fd).st_mode):
            synced.append(os.readlink(f"/proc/self/fd/{fd}"))
        real(fd)

    monkeypatch.setattr(os, "fsync", record)
    fileio.atomic_write(tmp_path / "a" / "x.json", "{}")
    assert synced == [str(tmp_path / "a")]
    synced.clear()
    with Outputs(tmp_path / "b", "n", overwrite=False) as out:
        out.put(tmp_path / "b" / "one.txt", "1")
        out.put(tmp_path / "b" / "two.txt", "2")
    assert str(tmp_path / "b") in synced
    assert (tmp_path / "b" / "two.txt").read_text() == "2"
