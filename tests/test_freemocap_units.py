"""A FreeMoCap calibration of webcams on a desk: its translations are in mm (its file
says so, giving the charuco board's square in mm), but its cameras can stand closer
than the 100 units past which `unit = auto` takes millimetres. Read as metres, a rig
6.7 cm across became one 67 m across (triangulate then refused the figure as 1000 times
too long, naming `unit`); the file's own word is now taken."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from test_foreign_calibrations import TOML, _write_toml, freemocap_toml

from nodes.rotoscope.rig_import import camera_spread, read_rig


def _compact(path, ref, k: float, board: bool):
    """The demo's cameras as FreeMoCap writes them, the whole stage scaled by `k` (the
    same pictures of an actor `k` times the size), its metadata the old or the 2.0 form."""
    tables = tomllib.loads(freemocap_toml(path, ref).read_text())
    for name, t in tables.items():
        if name != "metadata":
            t["translation"] = (np.array(t["translation"]) * k).tolist()
    if board:  # FreeMoCap 2.0's CalibrationResult.dump_anipose_toml
        tables["metadata"] = {"reprojection_error_px": 0.8}
        tables["metadata.board"] = {"squares_x": 5, "squares_y": 3, "square_length_mm": 54.0,
                                    "marker_length_mm": 40.0}
    return _write_toml(path, tables)


@pytest.mark.parametrize("board", [False, True])
def test_a_compact_freemocap_rig_is_read_in_the_millimetres_its_file_gives(tmp_path, board):
    ref = read_rig(TOML)
    full = read_rig(freemocap_toml(tmp_path / "full.toml", ref))
    rig = read_rig(_compact(tmp_path / "calibration.toml", ref, 0.01, board))
    assert camera_spread(rig.cameras) == pytest.approx(0.01 * camera_spread(full.cameras))
    assert camera_spread(rig.cameras) < 0.1  # 6.7 cm across: read as mm, not as m
    assert rig.imported["units"] == "mm -> m" and "FreeMoCap" in rig.imported["unit_read"]
    assert "unit_in_file" not in rig.imported
    # what the user gives still wins
    assert read_rig(tmp_path / "calibration.toml", unit="m").imported["units"] == "m"


def test_a_toml_without_a_unit_in_its_metadata_is_read_as_before(tmp_path):
    tables = {k: v for k, v in tomllib.loads(TOML.read_text()).items() if k != "metadata"}
    tables["metadata"] = {"adjusted": False, "error": 0.0}  # Pose2Sim's / Anipose's
    rig = read_rig(_write_toml(tmp_path / "calib.toml", tables))
    assert rig.imported["units"] == "m" and rig.imported["unit_read"].startswith("auto: ")
