"""Calibrations other tools write, as a user brings them: Anipose's TOML in its board's
millimetres, OpenCV FileStorage XML, FileStorage files of another layout, bad values."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import cv2
import numpy as np
import pytest
from calibration_files import write_easymocap

from nodes.anim.rig import CameraRig, ideal_trace_key
from nodes.anim.skeleton import humanoid17
from nodes.rotoscope.rig_checks import scale_problems
from nodes.rotoscope.rig_import import RigImportError, read_rig
from nodes.rotoscope.triangulate import triangulate_key

TOML = Path(__file__).resolve().parents[1] / "graphs" / "data" / "real" / "Calib_pose2sim.toml"


def _write_toml(path: Path, tables: dict) -> Path:
    lines = []
    for section, table in tables.items():
        lines.append(f"[{section}]")
        lines += [f"{k} = {json.dumps(v)}" if not isinstance(v, bool)
                  else f"{k} = {str(v).lower()}" for k, v in table.items()]
        lines.append("")
    path.write_text("\n".join(lines))
    return path


def anipose_toml(path: Path, metres_per_unit: float) -> Path:
    """The demo's cameras in aniposelib's layout (`CameraGroup.dump`): tables cam_0 …,
    five distortions, integer sizes, a [metadata] table, lengths in the board's unit."""
    cams = {k: v for k, v in tomllib.loads(TOML.read_text()).items() if k != "metadata"}
    tables = {}
    for i, c in enumerate(cams.values()):
        tables[f"cam_{i}"] = {"name": c["name"], "size": [int(v) for v in c["size"]],
                              "matrix": c["matrix"], "distortions": c["distortions"] + [0.0],
                              "rotation": c["rotation"],
                              "translation": [v / metres_per_unit for v in c["translation"]]}
    tables["metadata"] = {"adjusted": True, "error": 0.8}
    return _write_toml(path, tables)


def test_an_anipose_calibration_in_millimetres_reads_in_metres(tmp_path) -> None:
    ref = read_rig(TOML)
    mm = read_rig(anipose_toml(tmp_path / "calibration.toml", 0.001))
    assert mm.names == ref.names and mm.imported["units"] == "mm -> m"
    for a, b in zip(mm.cameras, ref.cameras, strict=True):
        assert np.linalg.norm(a.center - b.center) < 1e-9 and np.allclose(a.K, b.K)
    metres = read_rig(anipose_toml(tmp_path / "m.toml", 1.0))
    assert metres.imported["units"] == "m"
    cm = read_rig(anipose_toml(tmp_path / "cm.toml", 0.01), unit="cm")
    assert np.linalg.norm(cm.cameras[2].center - ref.cameras[2].center) < 1e-9
    with pytest.raises(RigImportError, match="unit 'mm' is for TOML and EasyMocap"):
        read_rig(TOML.with_name("Calib.qca.txt"), unit="mm")


def _rest_keys(rig: CameraRig, n: int = 3) -> list:
    sk = humanoid17()
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (len(sk), 1))
    return [triangulate_key(rig, ideal_trace_key(rig, sk, f, np.array([0.1 * f, 0.95, 0]),
                                                 quats), sk.links) for f in range(n)]


def test_a_calibration_read_in_the_wrong_unit_is_refused_naming_the_param(tmp_path) -> None:
    sk = humanoid17()
    good = read_rig(TOML)
    assert scale_problems(good, _rest_keys(good), sk) == (None, None)
    mm_as_m = read_rig(anipose_toml(tmp_path / "c.toml", 0.001), unit="m")
    # the actor as the millimetre cameras film it: 1000 file units tall
    big = [triangulate_key(mm_as_m, ideal_trace_key(
        mm_as_m, _scaled(sk, 1000.0), 0, np.array([0.0, 950.0, 0]),
        np.tile([0.0, 0.0, 0.0, 1.0], (len(sk), 1))), sk.links)]
    error, warning = scale_problems(mm_as_m, big, sk)
    assert "1e+03 times the skeleton's" in error and "millimetres" in error \
        and "camera_rig's `unit`" in error and warning is None
    small = [triangulate_key(good, ideal_trace_key(
        good, _scaled(sk, 0.1), 0, np.array([0.0, 0.095, 0]),
        np.tile([0.0, 0.0, 0.0, 1.0], (len(sk), 1))), sk.links)]
    error, warning = scale_problems(good, small, sk)
    assert error is None and "0.1 times" in warning and "fits" not in warning


def test_a_centimetre_calibration_read_as_millimetres_names_the_unit(tmp_path) -> None:
    sk = humanoid17()
    cm_as_mm = read_rig(anipose_toml(tmp_path / "cm.toml", 0.01))  # auto: 669 units apart
    assert cm_as_mm.imported["units"] == "mm -> m"
    seen = [triangulate_key(cm_as_mm, ideal_trace_key(
        cm_as_mm, _scaled(sk, 0.1), 0, np.array([0.0, 0.095, 0]),
        np.tile([0.0, 0.0, 0.0, 1.0], (len(sk), 1))), sk.links)]
    error, warning = scale_problems(cm_as_mm, seen, sk)
    assert error is None and "it was read in mm, cm fits" in warning


def _scaled(sk, k: float):
    import dataclasses

    return dataclasses.replace(sk, joints=tuple(
        dataclasses.replace(j, offset=tuple(k * v for v in j.offset),
                            end_site=None if j.end_site is None
                            else tuple(k * v for v in j.end_site)) for j in sk.joints))


def test_the_camera_rig_node_says_it_read_millimetres(tmp_path) -> None:
    import nodes
    from nodegraph import Graph, Registry

    reg = Registry()
    nodes.register(reg)
    g = Graph(reg)
    r = g.add_node("rotoscope.camera_rig", params={
        "method": "calibrated", "file": str(anipose_toml(tmp_path / "calibration.toml", 1e-3))})
    g.evaluate()
    assert any("read as millimetres" in w and "set unit" in w for w in g.warnings(r))
    assert g.value(f"{r}.report")["import"]["units"] == "mm -> m"


def test_easymocap_in_filestorage_xml_reads_like_yml(tmp_path) -> None:
    ref = read_rig(TOML, up="y")
    (tmp_path / "xml").mkdir()
    write_easymocap(tmp_path / "xml", ref.cameras, suffix=".xml")
    got = read_rig(tmp_path / "xml" / "intri.xml", up="y")
    assert got.names == ref.names
    for a, b in zip(got.cameras, ref.cameras, strict=True):
        assert np.linalg.norm(a.center - b.center) < 1e-9 and a.size == b.size


@pytest.mark.parametrize("suffix", [".yml", ".xml"])
def test_an_opencv_filestorage_of_another_layout_names_what_it_holds(tmp_path, suffix) -> None:
    p = tmp_path / f"stereo{suffix}"
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
    for k, v in (("M1", np.eye(3)), ("D1", np.zeros((1, 5))), ("R", np.eye(3)),
                 ("T", np.zeros((3, 1)))):
        fs.write(k, v)
    fs.release()
    with pytest.raises(RigImportError, match=r"stereo\..*FileStorage.*holds: M1, D1, R, T.*"
                                             r"EasyMocap"):
        read_rig(p)


def test_words_where_numbers_belong_name_the_camera_and_key(tmp_path) -> None:
    tables = {k: v for k, v in tomllib.loads(TOML.read_text()).items() if k != "metadata"}
    tables["cam02"]["distortions"] = ["a", "b", "c", "d"]
    with pytest.raises(RigImportError, match=r"\[cam02\] distortions: expected finite numbers"):
        read_rig(_write_toml(tmp_path / "c.toml", tables))
