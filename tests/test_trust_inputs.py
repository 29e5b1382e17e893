"""Hostile input files and params: each is a NodeError / format error naming the node,
file and place (never a raw library exception, never read until memory runs out, never
silently rounded), and the run exits non-zero."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from nodegraph import Graph, GraphFormatError
from nodegraph.cli import main

ROOT = Path(__file__).resolve().parents[1]
WALK = ROOT / "graphs" / "walk_cycle.graph.json"
TRACE = ROOT / "graphs" / "data" / "walk_drawings.trace.json"
RAW = ("Traceback", "LinAlgError", "ZeroDivisionError", "SVD did not converge",
       "Array must not contain", "MemoryError", "Exceeds the limit")


def _sparse(path: Path, size: int) -> Path:
    with open(path, "wb") as fh:
        fh.truncate(size)  # no disk used: a hole
    return path


def _trace_doc() -> dict:
    return json.loads(TRACE.read_text())


def _evaluate_with(tmp_path: Path, node: str, param: str, value) -> str:
    g = Graph.load(WALK)
    g.out_dir = tmp_path / "out"
    g.set_param(node, param, value)
    g.evaluate("solve2d", raise_errors=False)
    assert node in g.errors, f"{node}.{param}={value!r} was accepted"
    msg = g.errors[node].message
    assert not any(r in msg for r in RAW), msg
    return msg


def test_dev_zero_as_a_graph_is_refused_at_once(capsys):
    assert main(["check", "/dev/zero"]) == 2
    err = capsys.readouterr().err
    assert "/dev/zero" in err and "not a regular file" in err


def test_a_huge_graph_file_is_refused_without_reading_it(tmp_path, capsys):
    big = _sparse(tmp_path / "big.graph.json", 3 * 2**30)
    assert main(["run", str(big), "--out", str(tmp_path / "out")]) == 2
    assert "larger than a graph document may be" in capsys.readouterr().err


@pytest.mark.parametrize("source", ["/dev/zero", "huge"])
def test_dev_zero_or_a_huge_file_as_a_trace(tmp_path, source):
    path = "/dev/zero" if source == "/dev/zero" else str(_sparse(tmp_path / "t.json", 2**31))
    msg = _evaluate_with(tmp_path, "trace", "file", path)
    assert path in msg and ("not a regular file" in msg or "larger than" in msg)


@pytest.mark.parametrize("source", ["/dev/zero", "huge"])
def test_dev_zero_or_a_huge_file_as_a_bvh_skeleton(tmp_path, source):
    path = "/dev/zero" if source == "/dev/zero" else str(_sparse(tmp_path / "s.bvh", 2**31))
    g = Graph.load(WALK)
    g.set_param("figure", "source", "bvh")
    g.set_param("figure", "file", path)
    g.evaluate("figure", raise_errors=False)
    msg = g.errors["figure"].message
    assert path in msg and ("not a regular file" in msg or "larger than" in msg), msg


def test_a_bvh_error_never_quotes_the_file_it_was_given(tmp_path):
    secret = tmp_path / "notes.bvh"
    secret.write_text("password=hunter2 and more private words\nsecond line\n")
    g = Graph.load(WALK)
    g.set_param("figure", "source", "bvh")
    g.set_param("figure", "file", str(secret))
    g.evaluate("figure", raise_errors=False)
    msg = g.errors["figure"].message
    assert "not a BVH file" in msg and "hunter2" not in msg and "password" not in msg


def _bad_trace(tmp_path: Path, change) -> str:
    doc = _trace_doc()
    change(doc["keyframes"])
    p = tmp_path / "bad.trace.json"
    p.write_text(json.dumps(doc))
    return _evaluate_with(tmp_path, "trace", "file", str(p))


def _set_frame(value):
    def change(keys):
        keys[1]["frame"] = value
    return change


def _zero_segments(keys):
    for view in keys[1]["segments"].values():
        for link, seg in view.items():
            view[link] = [seg[0], seg[0]]


def _nan_twist(keys):
    keys[0]["twist"] = {"Chest": float("nan")}


TRACE_CASES = [
    ("negative frame", _set_frame(-10), "whole number"),
    ("fractional frame", _set_frame(5.7), "whole number"),
    ("boolean frame", _set_frame(True), "whole number"),
    ("every segment zero length", _zero_segments, "zero length"),
    ("NaN twist", _nan_twist, "not a finite angle"),
]


@pytest.mark.parametrize("name,change,words", TRACE_CASES, ids=[c[0] for c in TRACE_CASES])
def test_a_broken_trace_keyframe_is_refused_naming_the_file(tmp_path, name, change, words):
    msg = _bad_trace(tmp_path, change)
    assert words in msg and "bad.trace.json" in msg, msg


@pytest.mark.parametrize("keys", [[-1, 4], [2.5], [True], ["3"]])
def test_footprint_keyframes_must_be_whole_frame_numbers(tmp_path, keys):
    g = Graph.load(WALK)
    g.out_dir = tmp_path / "out"
    g.set_param("footprints", "keyframes", keys)
    g.evaluate("footprints", raise_errors=False)
    assert "frame number" in g.errors["footprints"].message


def test_a_5000_digit_integer_in_a_param_from_the_command_line(tmp_path, capsys):
    assert main(["run", str(WALK), "--out", str(tmp_path / "out"), "--quiet",
                 "--set", "timing.frames=" + "9" * 5000]) == 2
    err = capsys.readouterr().err
    assert "timing.frames" in err and not any(r in err for r in RAW)


def test_graph_load_errors_name_the_file(tmp_path):
    p = tmp_path / "g.graph.json"
    p.write_text('{"format": "rotograph.graph", "version": 1, "nodes": {"a": '
                 '{"type": "vendor.x", "params": {"n": 1e999}}}}')
    with pytest.raises(GraphFormatError, match=r"g\.graph\.json.*nodes\.a\.params\.n"):
        Graph.load(p)
    assert os.path.getsize(p) > 0
