"""Camera fields other tools write differently, in a Pose2Sim / Anipose TOML: rotations
typed as Euler angles in degrees (read as a Rodrigues vector turning by 101 rad, the
cameras pointing anywhere, nothing said), a missing rotation ("got array(nan)"), an
empty distortion list (an ideal camera: refused as "expected finite numbers, got []"),
radial-only distortions (k1, or k1 k2: refused as not OpenCV's 4, 5, 8, 12 or 14)."""

from __future__ import annotations

import copy
import tomllib

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_foreign_calibrations import TOML, _write_toml

from nodes.rotoscope.rig_import import RigImportError, read_rig

BASE = {k: v for k, v in tomllib.loads(TOML.read_text()).items() if k != "metadata"}


def _toml(tmp_path, change) -> str:
    tables = copy.deepcopy(BASE)
    for t in tables.values():
        change(t)
    return str(_write_toml(tmp_path / "calib.toml", tables))


def test_euler_angles_in_degrees_are_refused_naming_what_to_give(tmp_path) -> None:
    def euler(t):
        t["rotation"] = Rotation.from_rotvec(t["rotation"]).as_euler("xyz", degrees=True
                                                                    ).tolist()
    with pytest.raises(RigImportError, match=r"\[cam01\] rotation: .* turns by .* rad .* as "
                       r"a Rodrigues vector .*look like Euler angles in degrees.*3x3"):
        read_rig(_toml(tmp_path, euler))


def test_a_rodrigues_vector_past_half_a_turn_is_still_a_rotation(tmp_path) -> None:
    ref = read_rig(TOML)

    def long_way(t):  # the same rotation the other way round: angle 2 pi - a
        v = np.array(t["rotation"])
        a = np.linalg.norm(v)
        t["rotation"] = (-v / a * (2 * np.pi - a)).tolist()
    got = read_rig(_toml(tmp_path, long_way))
    for a, b in zip(got.cameras, ref.cameras, strict=True):
        assert np.allclose(a.R, b.R, atol=1e-9)


def test_a_missing_rotation_is_named(tmp_path) -> None:
    with pytest.raises(RigImportError, match=r"\[cam01\] rotation: missing \(a Rodrigues "
                       r"vector or a 3x3 matrix"):
        read_rig(_toml(tmp_path, lambda t: t.pop("rotation")))


def test_an_empty_distortion_list_is_an_ideal_lens(tmp_path) -> None:
    got = read_rig(_toml(tmp_path, lambda t: t.__setitem__("distortions", [])))
    assert all(not np.any(c.dist) for c in got.cameras)


@pytest.mark.parametrize("n", [1, 2])
def test_radial_only_distortions_are_k1_k2(tmp_path, n) -> None:
    got = read_rig(_toml(tmp_path, lambda t: t.__setitem__("distortions",
                                                           [-0.05, 0.02][:n])))
    assert got.cameras[0].dist.tolist() == [-0.05, 0.02, 0.0, 0.0, 0.0][:n] + [0.0] * (5 - n)


def test_three_or_fifteen_coefficients_are_refused_saying_how_to_write_them(tmp_path) -> None:
    with pytest.raises(RigImportError, match=r"3 distortion coefficients are k1 k2 k3 .*or "
                       r"k1 k2 p1: write them as OpenCV's 5"):
        read_rig(_toml(tmp_path, lambda t: t.__setitem__("distortions", [0.1, 0.0, 0.01])))
    with pytest.raises(RigImportError, match=r"OpenCV's 4, 5, 8, 12 or 14 coefficients .*got "
                       "15"):
        read_rig(_toml(tmp_path, lambda t: t.__setitem__("distortions", [0.0] * 15)))


def test_a_size_written_height_first_is_read_width_first_and_warned(tmp_path) -> None:
    """`size = image.shape[:2]` in a script writing the TOML: [1920, 1088] for the
    portrait phones. The footage check then called every view "the calibrated picture
    turned by 90 degrees" (turn the footage back), which it was not."""
    import nodes
    from nodegraph import Graph, Registry

    ref = read_rig(TOML)
    f = _toml(tmp_path, lambda t: t.__setitem__("size", t["size"][::-1]))
    got = read_rig(f)
    assert [c.size for c in got.cameras] == [c.size for c in ref.cameras]
    assert got.imported["size_swapped"]["cam01"] == [1920, 1088]
    reg = Registry()
    nodes.register(reg)
    g = Graph(reg)
    r = g.add_node("rotoscope.camera_rig", params={"method": "calibrated", "file": f})
    g.evaluate()
    (said,) = [w for w in g.warnings(r) if "height x width" in w]
    assert "'cam01' 1920x1088 -> 1088x1920" in said and "principal point" in said


def test_a_principal_point_off_centre_either_way_keeps_its_size(tmp_path) -> None:
    def shifted(t):  # a shift lens: 30 % off in x, and no better swapped
        t["matrix"][0][2] = 0.8 * t["size"][0]
    got = read_rig(_toml(tmp_path, shifted))
    assert "size_swapped" not in got.imported and "size_swapped" not in read_rig(TOML).imported


def test_a_focal_length_in_millimetres_is_refused_naming_the_camera(tmp_path) -> None:
    """A K written in millimetres (a phone's 4.25 mm for cam02's fx, fy): read, it gave a
    179° view and the person selection later left every cam02 frame out as "another
    person" ("the person is detected in only 0 frames"). Refused by the rig's checks."""
    src = TOML.read_text()
    k = "[ [ 1673.729614265625, 0.0, 534.494567875], [ 0.0, 1673.79724121875,"
    assert k in src
    p = tmp_path / "mm.toml"
    p.write_text(src.replace(k, "[ [ 4.25, 0.0, 534.494567875], [ 0.0, 4.25,"))
    with pytest.raises(RigImportError, match=r"camera 'cam02': focal lengths fx=4\.25, "
                       r"fy=4\.25 px give a 179° field of view across its 1088x1920 picture, "
                       r"wider than any lens: they are probably in millimetres"):
        read_rig(p)
    wide = tmp_path / "wide.toml"  # a 150° view (an action camera's, rectilinear): kept
    wide.write_text(src.replace(k, "[ [ 257.2, 0.0, 534.494567875], [ 0.0, 257.2,"))
    assert read_rig(wide).camera("cam02").K[0, 0] == 257.2


def test_a_tall_picture_of_a_wide_lens_is_no_focal_in_millimetres() -> None:
    # 150° across a 16-px width sees 175° across its 99-px height: a strange pinhole, not
    # a K in mm (the check reads the picture's narrower way; hypothesis found it)
    from nodes.anim.rig import two_view_rig
    from nodes.rotoscope.rig_checks import camera_problems

    for cam in two_view_rig("perspective", 1.0, 150.0, (16, 99)).cameras:
        assert camera_problems(cam) == []
