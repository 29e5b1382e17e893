"""CSV export: header, values, both tables, through the node."""

from __future__ import annotations

import csv

import numpy as np

from nodes.anim import Clip, humanoid17
from nodes.output.export_csv import channels_table, csv_text, positions_table


def _clip() -> Clip:
    skel = humanoid17()
    rng = np.random.default_rng(4)
    return Clip(skel, 30.0, rng.normal(size=(5, 3)), rng.uniform(-90, 90, (5, len(skel), 3)))


def _read(text: str) -> tuple[list[str], np.ndarray]:
    rows = list(csv.reader(text.splitlines()))
    return rows[0], np.array(rows[1:], float)


def test_channels_csv_header_and_values():
    clip = _clip()
    header, values = _read(csv_text(*channels_table(clip)))
    assert header[:5] == ["frame", "time", "Hips.Xposition", "Hips.Yposition", "Hips.Zposition"]
    assert header[5:8] == ["Hips.Zrotation", "Hips.Xrotation", "Hips.Yrotation"]
    assert len(header) == 5 + 3 * len(clip.skeleton)
    assert np.array_equal(values[:, 0], np.arange(5))
    assert np.allclose(values[:, 1], clip.times)
    assert np.array_equal(values[:, 2:5], clip.root)  # repr: exact round trip
    col = header.index("LeftLeg.Xrotation")
    assert np.array_equal(values[:, col], clip.channels[:, clip.skeleton.index("LeftLeg"), 1])


def test_positions_csv_is_fk_and_unit_scales():
    clip = _clip()
    header, values = _read(csv_text(*positions_table(clip, unit="cm")))
    assert header[2:5] == ["Hips.x", "Hips.y", "Hips.z"]
    k = clip.skeleton.index("RightHand")
    col = header.index("RightHand.x")
    assert np.allclose(values[:, col:col + 3], clip.positions()[:, k] * 100)


def test_node_writes_both_tables(tmp_path):
    from test_export_nodes import export_registry

    from nodegraph import Graph

    reg = export_registry()
    g = Graph(registry=reg, base_dir=tmp_path)
    g.out_dir = tmp_path
    g.add_node("test.clip", id="src")
    g.add_node("output.export_csv", id="csv", params={"filename": "walk", "table": "both"})
    g.connect("src.clip", "csv.clip")
    files = g.evaluate("csv.files")
    assert [p.rsplit("/", 1)[1] for p in files] == ["walk.csv", "walk_positions.csv"]
    header, values = _read(open(files[1]).read())
    assert values.shape == (6, 2 + 3 * 17)
