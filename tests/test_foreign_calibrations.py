"""Calibrations other tools write, as a user brings them: Anipose's TOML in its board's
millimetres, OpenCV FileStorage XML, FileStorage files of another layout, bad values."""

from __future__ import annotations

import json
import re
import tomllib
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from calibration_files import write_easymocap, write_kalibr, write_multical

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
    # auto reads it in cm (tests/test_calibration_units.py); a unit given wrong is named
    cm_as_mm = read_rig(anipose_toml(tmp_path / "cm.toml", 0.01), unit="mm")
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
    assert any("read as millimetres" in w and "set the camera_rig's `unit`" in w
               for w in g.warnings(r))
    assert g.value(f"{r}.report")["import"]["units"] == "mm -> m"


def test_easymocap_in_filestorage_xml_reads_like_yml(tmp_path) -> None:
    ref = read_rig(TOML, up="y")
    (tmp_path / "xml").mkdir()
    write_easymocap(tmp_path / "xml", ref.cameras, suffix=".xml")
    got = read_rig(tmp_path / "xml" / "intri.xml", up="y")
    assert got.names == ref.names
    for a, b in zip(got.cameras, ref.cameras, strict=True):
        assert np.linalg.norm(a.center - b.center) < 1e-9 and a.size == b.size


def test_easymocap_intrinsics_of_more_cameras_than_were_posed_read_the_posed(tmp_path):
    """A real EasyMocap shoot's intri.yml listed 32 cameras and its extri.yml 11 (the
    intrinsics of every camera, the extrinsics of those posed together; no H_/W_ sizes):
    it was refused ("camera '1': no R_1"). The posed ones are the rig, the rest listed."""
    from dataclasses import replace

    from nodes.anim.rig import fit_rig

    ref = read_rig(TOML, up="y")
    spare = [replace(c, name=f"spare{i}") for i, c in enumerate(ref.cameras[:2])]
    write_easymocap(tmp_path, ref.cameras, sizes=False, unposed=spare)
    got = read_rig(tmp_path / "intri.yml", up="y")
    assert got.names == ref.names
    assert got.imported["skipped_cameras"] == ["spare0", "spare1"]
    # no size in the file: twice the principal point stands in, then the footage's wins
    assert got.imported["size_guessed"] == ref.names
    fitted, notes = fit_rig(got, {"cam01": (1080, 1920)})
    assert fitted.cameras[0].size == (1080, 1920) and np.allclose(fitted.cameras[0].K,
                                                                  ref.cameras[0].K)
    assert "gives no image size" in notes[0] and len(notes) == 1
    # two files of different shoots: nothing to pair, said with both lists
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    write_easymocap(tmp_path / "a", spare)
    write_easymocap(tmp_path / "b", ref.cameras)
    (tmp_path / "b" / "extri.yml").replace(tmp_path / "a" / "extri.yml")
    with pytest.raises(RigImportError, match=r"share no camera: intrinsics for \['spare0'"):
        read_rig(tmp_path / "a" / "intri.yml", up="y")


def _write_fs(p: Path, items: dict) -> Path:
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
    for k, v in items.items():
        fs.write(k, v)
    fs.release()
    return p


@pytest.mark.parametrize("suffix", [".yml", ".xml"])
def test_an_opencv_filestorage_of_another_layout_names_what_it_holds(tmp_path, suffix) -> None:
    # OpenCV's calibration sample: one camera, which is no rig
    p = _write_fs(tmp_path / f"camera{suffix}", {
        "image_width": 1088, "image_height": 1920, "camera_matrix": np.eye(3),
        "distortion_coefficients": np.zeros((5, 1))})
    with pytest.raises(RigImportError, match=r"camera\..*FileStorage.*holds: .*camera_matrix"
                                             r".*EasyMocap.*stereo layout"):
        read_rig(p)
    # half a stereo file: the key it lacks is named
    p = _write_fs(tmp_path / f"stereo{suffix}", {
        "M1": np.eye(3), "D1": np.zeros((1, 5)), "R": np.eye(3), "T": np.zeros((3, 1))})
    with pytest.raises(RigImportError, match=r"stereo\..*stereo layout needs M2"):
        read_rig(p)


def _stereo_files(folder: Path, a, b, k: float = 1.0, suffix: str = ".yml",
                  split: bool = True, keys: str = "M", **extra) -> Path:
    """cv2.stereoCalibrate's results for cameras a, b as OpenCV's stereo_calib sample
    writes them (intrinsics + extrinsics, `keys` M) or in one file with K1/K2; lengths
    in file units of `k` metres."""
    R = b.R @ a.R.T
    T = (b.t - R @ a.t) / k
    intr = {f"{keys}1": a.K, "D1": a.dist.reshape(1, -1), f"{keys}2": b.K,
            "D2": b.dist.reshape(1, -1)}
    extr = {"R": R, "T": T.reshape(3, 1), "R1": np.eye(3), "P1": np.eye(3, 4), **extra}
    if not split:
        return _write_fs(folder / f"stereo{suffix}", {**intr, **extr})
    _write_fs(folder / f"extrinsics{suffix}", extr)
    return _write_fs(folder / f"intrinsics{suffix}", intr)


def _same_pictures(got: CameraRig, ref: CameraRig, to_ref=None) -> float:
    """Worst pixel distance between the two rigs' pictures of points in front of the
    cameras (`to_ref`: got's world -> ref's world)."""
    rng = np.random.default_rng(3)
    X = rng.uniform([-1, 0, -1], [1, 1.8, 1], (50, 3))
    Xg = X if to_ref is None else to_ref(X)
    return max(float(np.abs(g.project(Xg) - r.project(X)).max())
               for g, r in zip(got.cameras, ref.cameras, strict=True))


def _world_map(got: CameraRig, ref: CameraRig):
    """got's world as a turn and shift of ref's, from the first camera (X -> W X + b), and
    how far ref's up (+Y: the demo's floor normal) stands from got's +Y, degrees."""
    W = got.cameras[0].R.T @ ref.cameras[0].R
    b = got.cameras[0].center - W @ ref.cameras[0].center
    return (lambda X: X @ W.T + b), float(np.degrees(np.arccos(np.clip(W[1, 1], -1, 1))))


def _levelled(got: CameraRig, ref: CameraRig) -> float:
    """got holds ref's pictures in a camera-anchored world: the anchor at the origin,
    looking along -Z (no x in its heading), the cameras' mean picture up +Y. Returns how
    far the floor's true normal stands from +Y (degrees)."""
    from nodes.rotoscope.detect_pose import cameras_up

    a = got.cameras[0]
    assert np.allclose(a.center, 0) and abs(a.R[2, 0]) < 1e-9 and a.R[2, 2] < 0
    assert np.allclose(cameras_up(got), [0.0, 1.0, 0.0])
    to_got, tilt = _world_map(got, ref)
    assert _same_pictures(got, ref, to_got) < 1e-6
    return tilt


@pytest.mark.parametrize("suffix", [".yml", ".xml"])
def test_opencv_stereo_files_read_as_a_two_camera_rig(tmp_path, suffix) -> None:
    ref = read_rig(TOML)
    a, b = ref.cameras[0], ref.cameras[2]
    mm = read_rig(_stereo_files(tmp_path, a, b, 0.001, suffix))  # the board in mm
    assert mm.names == ["left", "right"] and mm.imported["format"] == "opencv-stereo"
    assert mm.imported["units"] == "mm -> m" and len(mm.imported["files"]) == 2
    assert mm.imported["size_guessed"] == ["left", "right"]
    assert mm.cameras[0].size == (int(round(2 * a.K[0, 2])), int(round(2 * a.K[1, 2])))
    # the world is the left camera's, picture up = +Y: the same pictures as the demo's
    M = np.diag([1.0, -1.0, -1.0])
    assert _same_pictures(mm, CameraRig("calibrated", (a, b)),
                          lambda X: X @ a.R.T @ M.T + M @ a.t) < 1e-6
    assert np.allclose(mm.cameras[0].center, 0) and abs(np.linalg.norm(
        mm.cameras[1].center) - np.linalg.norm(a.center - b.center)) < 1e-9
    one = read_rig(_stereo_files(tmp_path, a, b, 1.0, suffix, split=False, keys="K",
                                 image_size=np.array([[1088, 1920]], float)))
    assert one.imported["units"] == "m" and "size_guessed" not in one.imported
    assert one.cameras[1].size == (1088, 1920)
    with pytest.raises(RigImportError, match="not a Z-up floor"):
        read_rig(tmp_path / f"stereo{suffix}", up="z")


def test_the_stereo_samples_extrinsics_chosen_reads_the_pair_with_its_intrinsics(tmp_path):
    """Public stereo rigs calibrated with OpenCV's stereo_calib sample: `cameras.file` set
    to extrinsics.yml (R T R1 R2 P1 P2 Q, the intrinsics.yml beside it) was refused as
    "a FileStorage file without the `names` list of EasyMocap's layout". One of those rigs
    used CALIB_RATIONAL_MODEL + thin prism + tilt: 14 coefficients, read and projected as
    cv2.projectPoints does."""
    ref = read_rig(TOML)
    a, b = ref.cameras[0], ref.cameras[2]
    d14 = np.array([-0.128, -0.090, 0.0, 0.0, 0.175, 0.126, 0.099, -0.243] + [0.0] * 6)
    a = type(a)(a.name, a.K, a.R, a.t, a.size, d14)
    _stereo_files(tmp_path, a, b, 0.001, R2=np.eye(3), P2=np.eye(3, 4), Q=np.eye(4))
    got = read_rig(tmp_path / "extrinsics.yml")
    pair = read_rig(tmp_path / "intrinsics.yml")
    assert got.names == ["left", "right"] and got.imported["units"] == "mm -> m"
    for x, y in zip(got.cameras, pair.cameras, strict=True):
        assert np.allclose(x.K, y.K) and np.allclose(x.R, y.R) and np.allclose(x.t, y.t)
    left = got.cameras[0]
    assert len(left.dist) == 14
    X = np.array([[0.1, -0.2, -3.0], [-0.5, 0.3, -2.0]])
    want = cv2.projectPoints(X.reshape(-1, 1, 3), cv2.Rodrigues(left.R)[0], left.t, left.K,
                             left.dist)[0].reshape(-1, 2)
    assert np.abs(left.project(X) - want).max() < 1e-9
    (tmp_path / "intrinsics.yml").unlink()  # alone, it is still named for what it lacks
    with pytest.raises(RigImportError, match="holds: .*R"):
        read_rig(tmp_path / "extrinsics.yml")


FISHEYE_K = np.array([0.08, -0.02, 0.004, -0.0005])


def _fisheye_rig(ref: CameraRig) -> CameraRig:
    from dataclasses import replace

    return CameraRig("calibrated", tuple(replace(c, dist=FISHEYE_K.copy(), model="fisheye")
                                         for c in ref.cameras))


def test_fisheye_cameras_project_and_undistort_through_cv2_fisheye() -> None:
    from nodes.anim.rig import rig_from_dict, rig_to_dict

    fish = _fisheye_rig(read_rig(TOML, up="y"))
    cam = fish.cameras[1]
    rng = np.random.default_rng(0)
    X = rng.uniform([-1, 0, -1], [1, 1.8, 1], (40, 3))
    x_cam = cam.to_camera(X)
    want, _ = cv2.fisheye.projectPoints(x_cam.reshape(-1, 1, 3), np.zeros(3), np.zeros(3),
                                        cam.K, FISHEYE_K.reshape(4, 1))
    assert np.abs(cam.project(X) - want.reshape(-1, 2)).max() < 1e-9
    # a pinhole reading of the same numbers would put the points elsewhere
    from dataclasses import replace

    pin = replace(cam, dist=np.r_[FISHEYE_K, 0.0], model="pinhole")
    assert np.abs(pin.project(X) - cam.project(X)).max() > 5
    assert np.abs(cam.undistort(cam.project(X)) - cam.project(X, distort=False)).max() < 1e-6
    back = rig_from_dict(rig_to_dict(fish))
    assert [c.model for c in back.cameras] == ["fisheye"] * 4
    assert "model" not in read_rig(TOML).cameras[0].to_dict()  # pinhole files as before


def test_a_fisheye_rig_triangulates_its_own_pictures_exactly() -> None:
    sk = humanoid17()
    fish = _fisheye_rig(read_rig(TOML))
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (len(sk), 1))
    key = ideal_trace_key(fish, sk, 0, np.array([0.1, 0.95, 0]), quats)
    got = triangulate_key(fish, key, sk.links)
    assert max(got.reproj_px.values()) < 1e-4
    # the same pictures read as pinhole: the rays miss each other
    from dataclasses import replace

    pin = CameraRig("calibrated", tuple(replace(c, dist=np.r_[c.dist, 0.0], model="pinhole")
                                        for c in fish.cameras))
    assert max(triangulate_key(pin, key, sk.links).reproj_px.values()) > 1


def _fisheye_toml(path: Path, ref: CameraRig, dist: list, layout: str = "anipose") -> Path:
    tables = {}
    for i, c in enumerate(ref.cameras):
        table = {"name": c.name, "size": list(c.size), "matrix": c.K.tolist(),
                 "distortions": dist, "rotation": cv2.Rodrigues(c.R)[0].ravel().tolist(),
                 "translation": c.t.tolist(), "fisheye": True}
        if layout == "caliscope":
            table = {"port": i + 1, "rotation_count": 0, "error": 0.4, "exposure": -7,
                     "grid_count": 40, "ignore": False, **table}
            del table["name"]
        tables[f"cameras.{i + 1}" if layout == "caliscope" else f"cam_{i}"] = table
    if layout == "caliscope":  # a camera caliscope saw but did not calibrate, and one ignored
        tables = {"cameras.0": {"port": 0, "rotation_count": 0, "ignore": True,
                                "size": [1280, 720]}, **tables,
                  "cameras.9": {"port": 9, "size": [640, 480], "ignore": False}}
    else:
        tables["metadata"] = {"adjusted": False, "error": 0.5}
    return _write_toml(path, tables)


def test_anipose_and_caliscope_fisheye_tomls_read_as_fisheye(tmp_path) -> None:
    ref = read_rig(TOML, up="y")
    an = read_rig(_fisheye_toml(tmp_path / "calibration.toml", ref, FISHEYE_K.tolist()),
                  up="y")
    assert an.names == ref.names and all(c.fisheye for c in an.cameras)
    assert _same_pictures(an, _fisheye_rig(ref)) < 1e-6
    cs = read_rig(_fisheye_toml(tmp_path / "camera_array.toml", ref, FISHEYE_K.tolist(),
                                "caliscope"), up="y")
    assert cs.names == ["cam_1", "cam_2", "cam_3", "cam_4"]
    assert cs.imported["skipped_cameras"] == ["cam_0", "cam_9"]
    assert _same_pictures(cs, _fisheye_rig(ref)) < 1e-6
    # five numbers under fisheye = true is no cv2.fisheye lens: named, not read as pinhole
    with pytest.raises(RigImportError, match=r"\[cam_0\]: a fisheye lens.*4 distortion "
                                             r"coefficients k1\.\.k4, got 5"):
        read_rig(_fisheye_toml(tmp_path / "five.toml", ref, FISHEYE_K.tolist() + [0.0]))
    with pytest.raises(RigImportError, match=r"\[cam_0\]: the file says the lens is fisheye"):
        read_rig(tmp_path / "calibration.toml", lens="pinhole")


def test_four_filestorage_coefficients_are_refused_until_the_lens_is_said(tmp_path) -> None:
    from dataclasses import replace

    ref = read_rig(TOML)
    a, b = (replace(c, dist=FISHEYE_K.copy(), model="fisheye") for c in ref.cameras[:2])
    p = _stereo_files(tmp_path, a, b)
    with pytest.raises(RigImportError, match=r"camera 'left'.*4 distortion coefficients.*"
                                             r"set the camera_rig's lens to fisheye or pinhole"):
        read_rig(p)
    fish = read_rig(p, lens="fisheye")
    assert all(c.fisheye for c in fish.cameras)
    M = np.diag([1.0, -1.0, -1.0])
    assert _same_pictures(fish, CameraRig("calibrated", (a, b)),
                          lambda X: X @ a.R.T @ M.T + M @ a.t) < 1e-6
    assert not any(c.fisheye for c in read_rig(p, lens="pinhole").cameras)


def test_the_camera_rig_node_reads_a_fisheye_stereo_pair(tmp_path) -> None:
    from dataclasses import replace

    import nodes
    from nodegraph import EvaluationError, Graph, Registry

    ref = read_rig(TOML)
    a, b = (replace(c, dist=FISHEYE_K.copy(), model="fisheye") for c in ref.cameras[:2])
    p = _stereo_files(tmp_path, a, b)
    reg = Registry()
    nodes.register(reg)
    g = Graph(reg)
    r = g.add_node("rotoscope.camera_rig", params={"method": "calibrated", "file": str(p)})
    with pytest.raises(EvaluationError, match=r"camera 'left'.*lens to fisheye"):
        g.evaluate()
    g.set_param(r, "lens", "fisheye")
    g.set_param(r, "rename", {"left": "cam01", "right": "cam02"})
    g.evaluate()
    report = g.value(f"{r}.report")
    assert [c["lens"] for c in report["cameras"]] == ["fisheye", "fisheye"]
    assert [c["camera"] for c in report["cameras"]] == ["cam01", "cam02"]
    assert g.value(f"{r}.rig").cameras[0].fisheye


def test_words_where_numbers_belong_name_the_camera_and_key(tmp_path) -> None:
    tables = {k: v for k, v in tomllib.loads(TOML.read_text()).items() if k != "metadata"}
    tables["cam02"]["distortions"] = ["a", "b", "c", "d"]
    with pytest.raises(RigImportError, match=r"\[cam02\] distortions: expected finite numbers"):
        read_rig(_write_toml(tmp_path / "c.toml", tables))


def freemocap_toml(path: Path, ref: CameraRig, anchor: int = 0) -> Path:
    """The demo's cameras as FreeMoCap (aniposelib's calibration, no ground plane) writes
    them: the world is camera `anchor`'s frame (its translation 0, its rotation what the
    bundle adjustment left: a few degrees), millimetres (the board's square in mm in
    [metadata]), the videos' names as the cameras', five distortions."""
    from scipy.spatial.transform import Rotation

    a = ref.cameras[anchor]
    tilt = Rotation.from_rotvec([0.04, 0.018, 0.07]).as_matrix()  # FreeMoCap's test data
    to_file = tilt.T @ a.R  # rotograph world -> the file's world (origin at the anchor)
    tables = {}
    for i, c in enumerate(ref.cameras):
        R = c.R @ to_file.T
        t = c.t - R @ (tilt.T @ a.t) if i != anchor else np.zeros(3)
        tables[f"cam_{i}"] = {"name": f"sesh_synced_Cam{i + 1}", "size": list(c.size),
                              "matrix": c.K.tolist(), "distortions": c.dist.tolist(),
                              "rotation": cv2.Rodrigues(R)[0].ravel().tolist(),
                              "translation": (t * 1000).tolist()}
    tables["metadata"] = {"charuco_square_size": 58.0,
                          "date_time_calibrated": "2025-03-11T14:19:33"}
    return _write_toml(path, tables)


def test_a_freemocap_calibration_is_upright_in_its_first_cameras_world(tmp_path) -> None:
    ref = read_rig(TOML)
    fm = read_rig(freemocap_toml(tmp_path / "calibration.toml", ref))
    assert fm.imported["units"] == "mm -> m" and "'sesh_synced_Cam1'" in fm.imported["world"]
    assert "levelled: the 4 cameras' mean picture up" in fm.imported["world"]
    # the same pictures of the same scene, moved to the first camera and levelled by the
    # four phones' mean picture up: the floor 8.6 deg off level, where cam01's own picture
    # up (the world before) is 29 deg off it
    assert 8.0 < _levelled(fm, ref) < 9.0
    # read as Z-up (what auto took before) the figure would stand on its side
    z = read_rig(tmp_path / "calibration.toml", up="z")
    assert _world_map(z, ref)[1] > 60


def test_a_calibration_without_a_floor_is_said_so_by_the_camera_rig(tmp_path):
    """A FreeMoCap / Kalibr / multical world is a camera's frame: y = 0 is that camera's
    height, and the floor node lifts the figure by ~2 m onto it, warning "check the
    solve". The rig says once why, and what gives a floor; floored worlds say nothing."""
    import nodes
    from nodegraph import Graph, Registry

    ref = read_rig(TOML)
    reg = Registry()
    nodes.register(reg)
    g = Graph(reg)
    files = {"freemocap": freemocap_toml(tmp_path / "calibration.toml", ref),
             "kalibr": tmp_path / "camchain.yaml", "pose2sim": TOML,
             "qualisys": TOML.with_name("Calib.qca.txt")}
    write_kalibr(files["kalibr"], ref.cameras)
    for what, path in files.items():
        r = g.add_node("rotoscope.camera_rig", params={"method": "calibrated",
                                                       "file": str(path)})
        g.evaluate()
        said = [w for w in g.warnings(r) if "has no floor" in w]
        if what in ("pose2sim", "qualisys"):
            assert not said, what
            continue
        (note,) = said
        assert "y = 0 is that camera's height" in note and "board laid on the floor" in note
        assert g.outputs(r)["rig"].imported["no_floor"] is True


def test_a_distortion_that_folds_inside_the_picture_is_warned_naming_the_camera(tmp_path):
    """Coefficients no lens has (typed in, pasted from another model, a fit to boards
    seen only mid-picture) can turn back on themselves inside the picture: the camera
    rig warns naming the camera and the radius, where the wrong results would otherwise
    show only as reprojection errors far downstream. Real lenses are not warned."""
    import nodes
    from nodegraph import Graph, Registry
    from nodes.anim.camera import Camera
    from nodes.rotoscope.rig_checks import lens_fold

    tables = tomllib.loads(TOML.read_text())
    tables["cam01"]["distortions"] = [50.0, -300.0, 0.0, 0.0]
    bad = _write_toml(tmp_path / "Calib.toml", tables)
    reg = Registry()
    nodes.register(reg)
    g = Graph(reg)
    for path, warned in ((bad, 1), (TOML, 0), (TOML.with_name("Calib.qca.txt"), 0)):
        r = g.add_node("rotoscope.camera_rig", params={"method": "calibrated",
                                                       "file": str(path)})
        g.evaluate()
        folds = [w for w in g.warnings(r) if "folds back" in w]
        assert len(folds) == warned, path
        if warned:
            # d/dr r (1 + 50 r^2 - 300 r^4) = 0 at r = 0.3257: 548 px at fx 1681
            assert "camera 'cam01'" in folds[0] and re.search(r"folds back 54\d px", folds[0])
    gopro = Camera("wide", np.array([[900.0, 0, 960], [0, 900, 540], [0, 0, 1]]), np.eye(3),
                   np.zeros(3), (1920, 1080), dist=np.array([-0.3, 0.1, 0, 0, -0.02]))
    assert lens_fold(gopro) is None
    folding = Camera("wide", gopro.K, np.eye(3), np.zeros(3), (1920, 1080),
                     dist=np.array([-0.6, 0.0, 0, 0, 0.0]))
    assert 660 < lens_fold(folding) < 680  # d/dr r(1 - 0.6 r^2) = 0 at r = 0.745 (670 px)


def _toml_dump_list(v) -> str:
    """A list as the `toml` package (0.10, what aniposelib's `CameraGroup.dump` calls)
    writes it: `[ 1920, 1080,]`, nested lists the same."""
    return "[ " + " ".join(f"{_toml_dump_list(x) if isinstance(x, list) else repr(x)},"
                           for x in v) + "]"


def aniposelib_drifted_toml(path: Path, ref: CameraRig, drift_deg: float, drift_mm) -> Path:
    """The demo's cameras as aniposelib 0.4/0.5 writes a calibration without a ground plane,
    in the layout of real Anipose output (public Anipose projects' calibration.toml: tables
    cam_0 … with `name`, integer `size`, `matrix`, five `distortions`, Rodrigues `rotation`,
    `translation` in the board's mm, then `[metadata]` `adjusted`, `error`). Its bundle
    adjustment starts camera 0 at R = I, t = 0 and moves it with the others: in the real
    files camera 0 is left turned 0.3–1.2° and 30–80 mm off the origin, not at it."""
    from scipy.spatial.transform import Rotation

    a = ref.cameras[0]
    D = Rotation.from_rotvec(np.radians(drift_deg) * np.array([0.35, 0.1, 0.93])).as_matrix()
    d = np.asarray(drift_mm) / 1000
    lines = []
    for i, c in enumerate(ref.cameras):
        R = c.R @ a.R.T @ D
        t = c.t + c.R @ a.R.T @ (d - a.t)
        lines += [f"[cam_{i}]", f'name = "{i + 1}"', f"size = {_toml_dump_list(list(c.size))}",
                  f"matrix = {_toml_dump_list(c.K.tolist())}",
                  f"distortions = {_toml_dump_list(c.dist.tolist() + [0.0] * (5 - len(c.dist)))}",
                  f"rotation = {_toml_dump_list(cv2.Rodrigues(R)[0].ravel().tolist())}",
                  f"translation = {_toml_dump_list((t * 1000).tolist())}", ""]
    lines += ["[metadata]", "adjusted = false", "error = 0.35952704189937545", ""]
    path.write_text("\n".join(lines))
    return path


@pytest.mark.parametrize("drift_deg, drift_mm", [(1.2, [-0.3, -5.1, 32.0]),
                                                 (0.5, [2.1, -21.2, 81.0])])
def test_an_anipose_calibration_whose_first_camera_drifted_is_its_world(
        tmp_path, drift_deg, drift_mm) -> None:
    ref = read_rig(TOML)
    got = read_rig(aniposelib_drifted_toml(tmp_path / "calibration.toml", ref, drift_deg,
                                           drift_mm))
    assert "camera '1' (near the origin" in got.imported["world"]
    assert got.imported["units"] == "mm -> m"
    # camera 1 near the origin, the world levelled by the cameras; read as Z-up (what auto
    # took) it filmed the ceiling
    a = got.cameras[0]
    assert np.linalg.norm(a.center) < 0.1 and abs(a.R[2, 0]) < 1e-9 and a.R[2, 2] < 0
    to_got, tilt = _world_map(got, ref)
    assert _same_pictures(got, ref, to_got) < 1e-6 and 8.0 < tilt < 9.0
    z = read_rig(tmp_path / "calibration.toml", up="z")
    assert z.cameras[0].R[2] @ [0.0, 1.0, 0.0] > 0.99  # its axis straight up


def test_a_z_up_rig_is_not_taken_for_a_camera_world() -> None:
    """The demo (Z-up, its origin on the floor between the cameras) stays Z-up: no camera
    of a real stage stands at its origin looking along the world's axes."""
    assert read_rig(TOML).imported["world"] == "Z-up -> Y-up"


QCA = TOML.with_name("Calib.qca.txt")


@pytest.mark.parametrize("imu", [False, True])
def test_a_kalibr_camchain_reads_the_rig_in_its_first_cameras_world(tmp_path, imu) -> None:
    """Kalibr's camchain.yaml (kalibr_calibrate_cameras: cam0 … with intrinsics [fu fv pu
    pv], resolution, radtan distortion, T_cn_cnm1 = camera n-1 -> n in metres) and its
    camchain-imucam.yaml posed by T_cam_imu: the demo's four phones in that layout read as
    the same pictures, in cam0's world turned level (was: not a calibration rotograph
    reads)."""
    ref = read_rig(QCA)
    f = tmp_path / ("camchain-imucam.yaml" if imu else "camchain.yaml")
    write_kalibr(f, ref.cameras, imu=imu)
    got = read_rig(f)
    assert got.names == ["cam0", "cam1", "cam2", "cam3"]
    assert got.imported["format"] == "kalibr-camchain" and got.imported["units"] == "m"
    assert got.imported["world"] == "cam0's, levelled: the 4 cameras' mean picture up as +Y"
    assert 8.0 < _levelled(got, ref) < 9.0  # cam0's own up (the world before): 29 deg off
    for g, r in zip(got.cameras, ref.cameras, strict=True):
        assert np.allclose(g.K, r.K) and g.size == r.size and np.allclose(g.dist, r.dist)
    assert np.allclose(read_rig(f, up="y").cameras[0].R, np.eye(3))
    # a stereo pair's two cameras share their tilt: the first's picture up is the world's
    write_kalibr(f, ref.cameras[:2], imu=imu)
    pair = read_rig(f)
    assert np.allclose(pair.cameras[0].R, np.diag([1.0, -1.0, -1.0]))
    assert pair.imported["world"] == "cam0's, its picture up as +Y"
    with pytest.raises(RigImportError, match="first camera's, not a Z-up floor"):
        read_rig(f, up="z")
    with pytest.raises(RigImportError, match="TOML and EasyMocap"):
        read_rig(f, unit="mm")  # Kalibr's lengths are metres by its format


def test_kalibr_lens_models_read_or_are_refused_naming_the_model(tmp_path) -> None:
    ref = read_rig(QCA)
    f = tmp_path / "camchain.yaml"
    write_kalibr(f, ref.cameras[:2])
    text = f.read_text()
    # pinhole-equi (Kannala-Brandt) is cv2.fisheye's k1..k4
    f.write_text(text.replace("radtan", "equidistant"))
    fish = read_rig(f)
    assert [c.model for c in fish.cameras] == ["fisheye", "fisheye"]
    with pytest.raises(RigImportError, match="cam0: the file says the lens is fisheye"):
        read_rig(f, lens="pinhole")
    f.write_text(text.replace("distortion_model: radtan", "distortion_model: none"))
    assert not np.any(read_rig(f).cameras[1].dist)
    refused = {"camera_model: pinhole": ("camera_model: omni", "'omni'.*pinhole-radtan"),
               "distortion_model: radtan": ("distortion_model: fov",
                                            "'fov'.*no OpenCV equivalent")}
    for old, (new, said) in refused.items():
        f.write_text(text.replace(old, new, 1))
        with pytest.raises(RigImportError, match=rf"camchain.yaml cam0: .*{said}"):
            read_rig(f)
    # one camera's intrinsics (kalibr's single-camera run) pose no rig
    f.write_text(text[:text.index("cam1:")])
    with pytest.raises(RigImportError, match="at least two cameras"):
        read_rig(f)
    f.write_text(text.replace("T_cn_cnm1", "T_other"))
    with pytest.raises(RigImportError, match=r"\['cam1'\] have no T_cn_cnm1"):
        read_rig(f)



def test_a_multical_calibration_json_reads_in_its_master_cameras_world(tmp_path) -> None:
    """multical's calibration.json (cameras K / dist / image_size; camera_poses relative to
    the master as `cam2_to_cam1`, the layout of its FORMAT.md and export_calib.py): the
    demo's phones read as the same pictures, in the master's world levelled by the four
    cameras (was refused as a rotograph rig JSON without its format)."""
    ref = read_rig(QCA)
    f = tmp_path / "calibration.json"
    write_multical(f, ref.cameras)
    got = read_rig(f)
    assert got.names == ref.names and got.imported["format"] == "multical-json"
    assert got.imported["world"] == ("that of its master camera 'cam01', levelled: the 4 "
                                     "cameras' mean picture up as +Y")
    assert 8.0 < _levelled(got, ref) < 9.0
    for g, r in zip(got.cameras, ref.cameras, strict=True):
        assert np.allclose(g.K, r.K) and g.size == r.size and np.allclose(g.dist, r.dist)
    assert got.imported["units"] == "m"  # the board's metres: cameras 6.7 m apart
    assert read_rig(f, unit="mm").imported["units"] == "mm -> m"
    # another camera as master, a flat dist list: the same rig up to the world
    write_multical(f, ref.cameras, master=2, nested_dist=False)
    assert _same_pictures(read_rig(f), ref, _world_map(read_rig(f), ref)[0]) < 1e-6
    # absolute poses (no master): the file's own world, kept
    write_multical(f, ref.cameras, master=None)
    assert _same_pictures(read_rig(f), ref) < 1e-6
    # a camera multical could not pose is left out and listed
    write_multical(f, ref.cameras)
    d = json.loads(f.read_text())
    del d["camera_poses"]["cam04_to_cam01"]
    f.write_text(json.dumps(d))
    part = read_rig(f)
    assert part.names == ["cam01", "cam02", "cam03"]
    assert part.imported["skipped_cameras"] == ["cam04"]
    with pytest.raises(RigImportError, match="master camera's, not a Z-up floor"):
        read_rig(f, up="z")
    # some other tool's JSON is named for what it holds
    f.write_text(json.dumps({"intrinsics": {}, "extrinsics": {}}))
    with pytest.raises(RigImportError, match=r"holds: intrinsics, extrinsics\); rotograph "
                       r"reads its own rig JSON and multical"):
        read_rig(f)



def test_a_pickled_calibration_is_refused_unread_naming_what_to_write(tmp_path) -> None:
    """OpenCap and DeepLabCut 3D keep their cameras in pickles; one is never loaded."""
    f = tmp_path / "cameraIntrinsicsExtrinsics.pickle"
    f.write_bytes(b"\x80\x04}\x94.")  # an empty dict as pickle's protocol 4 writes it
    with pytest.raises(RigImportError, match="a Python pickle .* never loads pickles"):
        read_rig(f)


def _jarvis_pixel(folder: Path, name: str, X_mm: np.ndarray) -> np.ndarray:
    """JARVIS-HybridNet's own reprojection (jarvis/utils/reprojection.py): the point row
    [X 1] times cameraMatrix = [R; T] @ intrinsicMatrix, then its radial k1 k2 about the
    principal point, read straight from the file."""
    fs = cv2.FileStorage(str(folder / f"{name}.yaml"), cv2.FILE_STORAGE_READ)
    Km, d = fs.getNode("intrinsicMatrix").mat(), fs.getNode("distortionCoefficients").mat()
    R, T = fs.getNode("R").mat(), fs.getNode("T").mat()
    fs.release()
    P = np.vstack([R, T.reshape(1, 3)]) @ Km
    p = np.hstack([X_mm, np.ones((len(X_mm), 1))]) @ P
    x, y = p[:, 0] / p[:, 2] - Km[2, 0], p[:, 1] / p[:, 2] - Km[2, 1]
    r2 = (x / Km[0, 0]) ** 2 + (y / Km[1, 1]) ** 2
    k = 1 + (d[0, 0] + d[0, 1] * r2) * r2
    return np.stack([x * k + Km[2, 0], y * k + Km[2, 1]], axis=1)


@pytest.mark.parametrize("opencv_layout", [False, True])
def test_jarvis_per_camera_yamls_read_as_the_rig(tmp_path, opencv_layout) -> None:
    """JARVIS-MoCap's calibration (one FileStorage YAML per camera: intrinsicMatrix,
    distortionCoefficients, R, T in MATLAB's row-vector convention, millimetres, the
    primary camera's frame): the demo's four phones so written read as the same pictures
    in the primary camera's world turned level (was: refused, "without the `names` list
    of EasyMocap's layout")."""
    from calibration_files import write_jarvis

    ref = read_rig(QCA)
    folder = tmp_path / "CalibrationParameters"
    write_jarvis(folder, ref.cameras, opencv_layout)
    (folder / "notes.yaml").write_text("%YAML:1.0\n---\nwho: not a camera\n")
    got = read_rig(folder / "cam03.yaml")  # any one of them: the folder's cameras
    assert got.names == ["cam01", "cam02", "cam03", "cam04"]
    assert got.imported["format"] == "jarvis-yaml"
    assert got.imported["units"].startswith("mm")
    assert got.imported["other_files"] == ["notes.yaml"]
    assert got.imported["size_guessed"] == got.names
    assert got.imported["world"].startswith("that of camera 'cam01' (the primary camera)")
    assert 8.0 < _levelled(got, ref) < 9.0  # as Kalibr's: cam01's own up is 29 deg off
    for g, r in zip(got.cameras, ref.cameras, strict=True):
        assert np.allclose(g.K, r.K) and np.allclose(g.dist, r.dist)
    if not opencv_layout:
        # the pixels JARVIS' own formula gives (radial k1 k2 only: p1 p2 k3 written 0)
        radial = [replace(c, dist=np.concatenate([c.dist[:2], np.zeros(3)]))
                  for c in ref.cameras]
        write_jarvis(folder, radial)
        got = read_rig(folder / "cam01.yaml")
        rng = np.random.default_rng(5)
        X_mm = rng.uniform([-800, -800, 3000], [800, 800, 5000], (40, 3))  # before cam01
        X = (X_mm / 1000.0) @ np.asarray(got.imported["world_rotation"]).T
        for c in got.cameras:
            assert np.abs(c.project(X) - _jarvis_pixel(folder, c.name, X_mm)).max() < 1e-6
    # no image size in the files: the footage's is taken, K kept
    from nodes.anim.rig import fit_rig

    fitted, notes = fit_rig(got, {n: (1088, 1920) for n in got.names})
    assert all(c.size == (1088, 1920) for c in fitted.cameras) and len(notes) == 4
    assert all(np.allclose(a.K, b.K) for a, b in zip(fitted.cameras, got.cameras,
                                                     strict=True))


def test_aniposelibs_own_writer_reads_with_its_pictures(tmp_path) -> None:
    """A calibration written by aniposelib itself (`CameraGroup.dump`, lengths in the
    board's millimetres): read in metres, every camera projects as aniposelib's own
    `CameraGroup.project` does (to 1e-9 px), the world turned as the file's axes say."""
    anipose = pytest.importorskip("aniposelib.cameras")
    ref = read_rig(TOML, up="y")  # the demo's cameras in the file's own (Z-up) axes
    group = anipose.CameraGroup([
        anipose.Camera(name=c.name, size=list(c.size), matrix=np.asarray(c.K),
                       dist=np.asarray(c.dist)[:5],
                       rvec=cv2.Rodrigues(np.asarray(c.R))[0].ravel(),
                       tvec=np.ravel(c.t) * 1000.0) for c in ref.cameras])
    f = tmp_path / "calibration.toml"
    group.dump(str(f))
    got = read_rig(f)
    assert got.names == ref.names and got.imported["units"] == "mm -> m"
    X = np.random.default_rng(1).uniform([-1, -1, 0.0], [1, 1, 1.8], (20, 3))
    theirs = group.project(X * 1000.0)
    to_got, _ = _world_map(got, ref)
    for c, px in zip(got.cameras, theirs, strict=True):
        assert np.abs(c.project(to_got(X)) - px.reshape(-1, 2)).max() < 1e-9
