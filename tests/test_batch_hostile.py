"""Shots files and output folders a user hands `rotograph batch` that it must refuse
before running anything, or read without losing a shot: a shot named like the batch's
own manifest, two shots one case-insensitive folder, a column given twice, a manifest a
newer rotograph wrote or someone edited by hand."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from nodegraph.batch import manifest as mf
from nodegraph.batch.shots import ShotsError, read_shots

ROOT = Path(__file__).resolve().parents[1]


def _csv(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "shots.csv"
    p.write_text(text, encoding="utf-8")
    return p


def test_a_shot_named_like_the_manifest_is_refused(tmp_path):
    # its folder stood where the manifest goes: every shot ran, then the manifest's write
    # failed ("Is a directory") and the batch exited 2 with no record of them
    for name in ("batch-manifest.json", "Batch-Manifest.JSON"):
        with pytest.raises(ShotsError, match="the batch's own manifest"):
            read_shots(_csv(tmp_path, f"shot,a.b\n{name},1\n"))
    shots = tmp_path / "shots"
    shots.mkdir()
    (shots / "x.json").write_text(json.dumps({"format": "rotograph.shot", "version": 1,
                                              "shot": "batch-manifest.json", "set": {}}))
    with pytest.raises(ShotsError, match="the batch's own manifest"):
        read_shots(shots)


def test_shots_one_case_insensitive_folder_holds_are_refused(tmp_path):
    with pytest.raises(ShotsError, match="'Walk' and 'walk' differ only in letter case"):
        read_shots(_csv(tmp_path, "shot,a.b\nWalk,1\nrun,2\nwalk,3\n"))
    with pytest.raises(ShotsError, match="'walk' appears twice"):
        read_shots(_csv(tmp_path, "shot,a.b\nwalk,1\nwalk,3\n"))
    assert [s.name for s in read_shots(_csv(tmp_path, "shot,a.b\nwalk1,1\nwalk2,2\n"))] \
        == ["walk1", "walk2"]


def test_a_column_given_twice_is_refused_not_half_read(tmp_path):
    # a row's cells are read by column name: one of the two values was silently dropped
    with pytest.raises(ShotsError, match="'hip_sway.factor' appear more than once"):
        read_shots(_csv(tmp_path, "shot,hip_sway.factor,bvh.unit,hip_sway.factor\na,1,m,2\n"))


def test_shots_files_that_are_no_text_are_refused_by_name(tmp_path):
    # each was a traceback (UnicodeDecodeError, RecursionError) or "no such shots file"
    (tmp_path / "bin.csv").write_bytes(bytes(range(128, 256)) * 8)
    with pytest.raises(ShotsError, match="bin.csv: not UTF-8 text"):
        read_shots(tmp_path / "bin.csv")
    with pytest.raises(ShotsError, match="not a regular file"):
        read_shots("/dev/zero")
    deep = tmp_path / "deep"
    deep.mkdir()
    (deep / "s.json").write_text('{"format": "rotograph.shot", "version": 1, "set": '
                                 + "[" * 100_000 + "]" * 100_000 + "}")
    with pytest.raises(ShotsError, match="s.json: nested too deeply"):
        read_shots(deep)
    # a BOM (Excel's "CSV UTF-8") is no part of the first column's name
    (tmp_path / "bom.csv").write_bytes("\ufeffshot,a.b\nx,1\n".encode())
    assert [(s.name, s.overrides) for s in read_shots(tmp_path / "bom.csv")] == \
        [("x", {"a.b": "1"})]


def test_a_shots_csv_of_many_columns_is_read_whole(tmp_path):
    cols = [f"n{i}.p" for i in range(50_000)]  # the column check once took n² steps
    p = _csv(tmp_path, "shot," + ",".join(cols) + "\na," + ",".join("1" * len(cols)) + "\n")
    (shot,) = read_shots(p)
    assert len(shot.overrides) == 50_000


def test_a_manifest_a_newer_rotograph_wrote_is_refused_and_kept(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    newer = json.dumps({"format": mf.FORMAT, "version": mf.VERSION + 1,
                        "shots": {"a": {"status": "done", "files": ["a/x.bvh"]}}})
    (out / mf.NAME).write_text(newer)
    with pytest.raises(mf.NodeGraphError, match="newer than this rotograph writes"):
        mf.load_manifest(out)
    (tmp_path / "shots.csv").write_text("shot,hip_sway.factor\na,1\n")
    r = subprocess.run([sys.executable, "-m", "nodegraph.cli", "batch",
                        str(ROOT / "graphs" / "walk_cycle.graph.json"), "--shots",
                        str(tmp_path / "shots.csv"), "--out", str(out), "--workers", "1"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    assert "newer than this rotograph writes" in r.stderr and "Traceback" not in r.stderr
    assert (out / mf.NAME).read_text() == newer  # not written over with what we know
    assert not (out / "a").exists()


@pytest.mark.parametrize("doc", [
    [1, 2], {"format": mf.FORMAT, "version": mf.VERSION, "shots": []},
    {"format": mf.FORMAT, "version": mf.VERSION, "shots": {"a": [1]}},
    {"format": mf.FORMAT, "version": mf.VERSION,
     "shots": {"a": {"status": "done", "digest": "d", "files": [3, None]}}},
    {"format": mf.FORMAT, "version": "1", "shots": {}}])
def test_a_hand_edited_manifest_runs_its_shots_again(tmp_path, doc):
    (tmp_path / mf.NAME).write_text(json.dumps(doc))
    m = mf.load_manifest(tmp_path)
    assert isinstance(m["shots"], dict)
    assert not mf.is_finished(m["shots"].get("a"), "d", tmp_path)


def test_a_failed_shot_keeps_its_last_good_files_and_says_whose_they_are(client, tmp_path):
    """A shot that fails publishes nothing, so the files of its last good run stay in its
    folder: the manifest said `failed` with `files: []` beside them, and nobody could
    tell the stale BVH from a result. Now `kept` names them with that run's digest and
    time, carried over further failures, and the summary says it."""
    from shots_csv import write_shots

    from nodegraph.batch.runner import BatchOptions, run_batch, summary_table

    template = ROOT / "graphs" / "walk_cycle.graph.json"
    small = ["preview.width=32", "preview.height=24", "preview.frames=0-4"]
    out = tmp_path / "out"

    def batch(overrides: dict[str, str]):
        shots = write_shots(tmp_path / "shots.csv", {"a": overrides})
        return run_batch(BatchOptions(template=template, shots=shots, out=out, sets=small,
                                      progress=False), client=client)

    assert batch({}).outcomes[0].status == "done"
    good = json.loads((out / mf.NAME).read_text())["shots"]["a"]
    before = {f: (out / f).read_bytes() for f in good["files"]}
    for _ in range(2):
        report = batch({"trace.file": "missing.trace.json"})
        assert report.outcomes[0].status == "failed"
        entry = json.loads((out / mf.NAME).read_text())["shots"]["a"]
        assert entry["status"] == "failed" and entry["files"] == []
        assert entry["kept"] == {"status": "done", "files": good["files"],
                                 "digest": good["digest"], "finished": good["finished"]}
        assert {f: (out / f).read_bytes() for f in good["files"]} == before
        assert (f"a: failed; its folder still holds the {len(before)} files of its run "
                f"finished {good['finished']}") in summary_table(report)
    # run good again: done, and nothing kept is said any more
    assert batch({}).outcomes[0].status == "done"
    assert "kept" not in json.loads((out / mf.NAME).read_text())["shots"]["a"]


def test_a_template_or_manifest_that_is_no_file_is_never_read_forever(tmp_path):
    import os

    (tmp_path / "shots.csv").write_text("shot,a.b\nx,1\n")
    for template, said in (("/dev/zero", "not a regular file"), (str(tmp_path), "a folder")):
        r = subprocess.run([sys.executable, "-m", "nodegraph.cli", "batch", template,
                            "--shots", str(tmp_path / "shots.csv"), "--out",
                            str(tmp_path / "out"), "--workers", "1"],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 2 and said in r.stderr and "Traceback" not in r.stderr
    out = tmp_path / "fifo"
    out.mkdir()
    os.mkfifo(out / mf.NAME)  # read_text blocked on it for a writer that never came
    assert mf.load_manifest(out)["shots"] == {}


def test_a_shot_whose_outputs_would_be_refused_fails_before_it_runs(tmp_path):
    """A shot naming an output outside its folder (another shot's, or anywhere) ran its
    whole solve, then its writer refused the name, suggesting a --allow-outside the batch
    does not have. It fails at once now, naming the node; no shot is started (nor a
    cluster: every shot failed before)."""
    from shots_csv import write_shots

    from nodegraph.batch.runner import BatchOptions, run_batch

    shots = write_shots(tmp_path / "shots.csv", {
        "A": {"bvh.filename": "../B/walk_cycle.bvh"},
        "C": {"gltf.filename": str(tmp_path / "elsewhere.glb")},
        "D": {"preview.filename": "renders/"}})
    out = tmp_path / "out"
    report = run_batch(BatchOptions(template=ROOT / "graphs" / "walk_cycle.graph.json",
                                    shots=shots, out=out, progress=False))
    said = {o.name: (o.status, o.seconds, o.errors) for o in report.outcomes}
    assert said["A"] == ("failed", 0.0, [{"node": "bvh", "message": (
        "output '../B/walk_cycle.bvh' leaves the output folder (a batch writes each shot "
        "into its own folder)")}])
    assert said["C"][2][0]["node"] == "gltf" and "outside the output folder" in \
        said["C"][2][0]["message"]
    assert said["D"][2][0]["node"] == "preview" and "names a folder" in said["D"][2][0]["message"]
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [mf.NAME]
    assert not (tmp_path / "elsewhere.glb").exists()


def test_an_error_too_long_for_the_summary_table_is_given_whole_below_it(tmp_path):
    """A failed shot's error past the table's width was cut mid-path ("file not found:
    .../data/real/cam01" for cam01.mp4,cam02.mp4): the cell now ends in an ellipsis and
    the whole error follows the table; a short one stays in the cell alone."""
    from nodegraph.batch.runner import NOTE_WIDTH, BatchReport, ShotOutcome, summary_table
    long_msg = "videos: file not found: " + "/shoot/day1/" * 8 + "cam01.mp4,cam02.mp4"
    report = BatchReport([
        ShotOutcome("front2", "failed", errors=[{"node": "detect", "message": long_msg}]),
        ShotOutcome("short", "failed", errors=[{"node": "src", "message": "cannot read x"}])],
        1.0, tmp_path / "batch-manifest.json")
    text = summary_table(report)
    row = next(line for line in text.splitlines() if line.startswith("front2 "))
    assert row.endswith("  " + f"detect: {long_msg}"[:NOTE_WIDTH - 1] + "…")
    assert f"front2: detect: {long_msg}" in text.splitlines()
    assert "src: cannot read x" in text and "short: src" not in text
