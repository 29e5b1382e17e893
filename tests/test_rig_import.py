"""Calibrations from other systems: Qualisys, Pose2Sim TOML, EasyMocap; world axes, image
size fits, rig/trace name checks."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest
from calibration_files import write_easymocap

from nodes.anim.camera import Camera, fit_camera, orbit_camera
from nodes.anim.rig import CameraRig, check_views, write_rig
from nodes.anim.rig import read_rig as read_rig_json
from nodes.anim.trace import TraceKey, ViewInfo
from nodes.rotoscope.rig_import import Z_UP_TO_Y_UP, RigImportError, read_rig
from nodes.rotoscope.triangulate import rig_for_trace, triangulate_points

REAL = Path(__file__).resolve().parents[1] / "graphs" / "data" / "real"
QCA, TOML = REAL / "Calib.qca.txt", REAL / "Calib_pose2sim.toml"


def test_qualisys_agrees_with_pose2sim_on_k_and_centres_not_distortion() -> None:
    q, t = read_rig(QCA), read_rig(TOML)
    assert q.names == t.names == ["cam01", "cam02", "cam03", "cam04"]
    for a, b in zip(q.cameras, t.cameras, strict=True):
        assert a.size == b.size == (1088, 1920)
        assert np.abs(a.K - b.K).max() <= 0.5
        assert np.linalg.norm(a.center - b.center) <= 1e-3
        assert np.abs(a.R - b.R).max() < 1e-6
        # the converter divided the distortion by 64; the qca's values are undivided
        assert np.allclose(a.dist[:4], 64 * b.dist[:4], atol=1e-6)
        assert -0.05 < a.dist[0] < -0.04
    assert q.imported["format"] == "qualisys-qca" and t.imported["format"] == "opencv-toml"
    assert np.allclose(q.imported["world_rotation"], Z_UP_TO_Y_UP)


def test_z_up_world_becomes_y_up() -> None:
    q = read_rig(QCA)
    raw = q.imported
    # Qualisys cam01 stands at z = 1896.5 mm (height): in rotograph that is +Y
    c = q.camera("cam01").center
    assert np.allclose(c, [1.4602324, 1.8965059, 1.9091590], atol=1e-6)
    # every camera looks down a little at the actor (optical axis has -Y)
    for cam in q.cameras:
        assert cam.R[2, 1] < 0
    # the same file read as Y-up keeps the file's axes (TOML)
    kept = read_rig(TOML, up="y")
    assert np.allclose(kept.camera("cam01").center, Z_UP_TO_Y_UP.T @ c)
    assert raw["world"] == "Z-up -> Y-up"


def test_a_world_point_projects_the_same_through_both_readers() -> None:
    q, t = read_rig(QCA), read_rig(TOML)
    X = np.array([[0.3, 1.0, -0.2], [-0.5, 0.2, 0.4]])
    for a, b in zip(q.cameras, t.cameras, strict=True):
        assert np.abs(a.project(X, distort=False) - b.project(X, distort=False)).max() < 0.5


def test_rig_file_round_trip_keeps_the_import_record(tmp_path) -> None:
    q = read_rig(QCA)
    p = write_rig(q, tmp_path / "demo.rig.json")
    back = read_rig(p)
    assert back.imported["source"].endswith("Calib.qca.txt")
    assert back.imported["world_rotation"] == q.imported["world_rotation"]
    assert np.allclose(back.camera("cam03").dist, q.camera("cam03").dist)
    assert read_rig_json(p).names == q.names


def test_easymocap_pair_reads_as_the_same_cameras(tmp_path) -> None:
    q = read_rig(QCA)
    # EasyMocap files are Z-up: write the qca's cameras in their Z-up world
    zcams = [Camera(c.name, c.K, c.R @ Z_UP_TO_Y_UP, c.t, c.size, c.dist) for c in q.cameras]
    write_easymocap(tmp_path, zcams)
    e = read_rig(tmp_path / "extri.yml")
    assert e.names == q.names and e.imported["format"] == "easymocap-yml"
    for a, b in zip(e.cameras, q.cameras, strict=True):
        assert a.size == b.size
        assert np.allclose(a.K, b.K) and np.allclose(a.dist, b.dist)
        assert np.linalg.norm(a.center - b.center) < 1e-9
    # without H_/W_ the size is guessed and said
    (tmp_path / "old").mkdir()
    write_easymocap(tmp_path / "old", zcams, sizes=False)
    old = read_rig(tmp_path / "old" / "intri.yml")
    assert old.imported["size_guessed"] == q.names
    (tmp_path / "lone").mkdir()
    shutil.copy(tmp_path / "intri.yml", tmp_path / "lone" / "intri.yml")
    with pytest.raises(RigImportError, match="extri.yml"):
        read_rig(tmp_path / "lone" / "intri.yml")


@pytest.mark.parametrize("text, match", [
    ("not a calibration\n", "not a calibration"),
    ("[cam01]\nmatrix = [[1, 0], [0, 1]]\nsize = [10, 10]\nrotation = [0, 0, 0]\n"
     "translation = [0, 0, 0]\n", "matrix"),
    ("[cam01]\nmatrix = [[1,0,0],[0,1,0],[0,0,1]]\nsize = [10, 10]\nrotation = [0, 0, 0]\n"
     "translation = [0, 0, 0]\ndistortions = [0, 0, 0, 0, 0]\nfisheye = true\n",
     r"\[cam01\]: a fisheye lens.*needs 4"),
    ("<calibration><cameras><camera serial='a'><transform/></camera></cameras>"
     "</calibration>", "intrinsic"),
])
def test_bad_calibrations_say_what_and_where(tmp_path, text: str, match: str) -> None:
    p = tmp_path / "c.txt"
    p.write_text(text)
    with pytest.raises(RigImportError, match=match) as info:
        read_rig(p)
    assert str(p) in str(info.value)


def test_image_size_fit_moves_the_principal_point() -> None:
    cam = read_rig(QCA).camera("cam01")
    fitted, note = fit_camera(cam, (1080, 1920), "centre")
    assert fitted.size == (1080, 1920) and np.isclose(fitted.K[0, 2], cam.K[0, 2] - 4)
    assert "1088x1920" in note and "1080x1920" in note
    same, note = fit_camera(cam, (1088, 1920), "centre")
    assert same is cam and note == ""
    scaled, _ = fit_camera(cam, (544, 960), "scale")
    assert np.isclose(scaled.K[0, 0], cam.K[0, 0] / 2)
    with pytest.raises(ValueError, match="image_fit"):
        fit_camera(cam, (1080, 1920), "error")


def test_rig_for_trace_fits_sizes_and_refuses_unknown_views() -> None:
    rig = read_rig(QCA)
    meta = {"views": {n: ViewInfo(n, "", (1080 if n in ("cam01", "cam02") else 1088, 1920))
                      for n in rig.names}}
    fitted, notes = rig_for_trace(rig, meta)
    assert len(notes) == 2 and fitted.camera("cam01").size == (1080, 1920)
    assert fitted.camera("cam03") is rig.camera("cam03")
    with pytest.raises(ValueError, match=r"no camera for \['front'\]"):
        rig_for_trace(rig, {"views": {"front": ViewInfo("front", "", (1088, 1920)),
                                      "cam01": ViewInfo("cam01", "", (1088, 1920))}})
    with pytest.raises(ValueError, match="two views.*rotoscope.single_view"):
        check_views(rig, ["cam01"])  # one camera's footage: say what to do with one view


def test_triangulate_node_names_itself_on_a_mismatch(tmp_path) -> None:
    import nodes
    from nodegraph import EvaluationError, Graph, Registry

    reg = Registry()
    nodes.register(reg)

    cams = (orbit_camera("a", 0), orbit_camera("b", 90))
    rig_path = write_rig(CameraRig("calibrated", cams), tmp_path / "r.rig.json")
    key = TraceKey(0, {"front": {"Hips": np.array([[1.0, 2], [3, 4]])},
                       "side": {"Hips": np.array([[1.0, 2], [3, 4]])}})
    trace = {"format": "rotograph.trace", "version": 1, "skeleton": "humanoid17",
             "views": {"front": {"source": "", "size": [1280, 720]},
                       "side": {"source": "", "size": [1280, 720]}},
             "keyframes": [{"frame": 0, "segments": {
                 v: {n: s.tolist() for n, s in segs.items()}
                 for v, segs in key.segments.items()}}]}
    g = Graph(reg)
    t = g.add_node("rotoscope.stick_trace", params={"trace": trace})
    r = g.add_node("rotoscope.camera_rig", params={"method": "calibrated",
                                                  "file": str(rig_path)})
    tri = g.add_node("rotoscope.triangulate")
    g.connect(f"{t}.trace", f"{tri}.trace")
    g.connect(f"{r}.rig", f"{tri}.rig")
    said = r"the rig's cameras \['a', 'b'\] do not match the trace's views \['front', 'side'\]"
    with pytest.raises(EvaluationError, match=rf"{tri}: (key 0: )?{said}"):
        g.evaluate()


def test_distorted_views_triangulate_exactly() -> None:
    rig = read_rig(QCA)
    rng = np.random.default_rng(3)
    X = rng.uniform([-1, 0, -1], [1, 1.8, 1], (40, 3))
    px = np.stack([c.project(X) for c in rig.cameras])
    pts, err, mm, ok = triangulate_points(rig, px, np.ones(px.shape[:2], bool))
    assert ok.all() and np.abs(pts - X).max() < 1e-6 and err.max() < 1e-5


def test_camera_rig_node_renames_cameras_to_the_views() -> None:
    import nodes
    from nodegraph import EvaluationError, Graph, Registry

    reg = Registry()
    nodes.register(reg)
    g = Graph(reg)
    r = g.add_node("rotoscope.camera_rig", params={
        "method": "calibrated", "file": str(TOML),
        "rename": {"cam01": "left", "cam02": "right"}})
    g.evaluate()
    rig = g.value(f"{r}.rig")
    assert rig.names == ["left", "right", "cam03", "cam04"]
    rep = g.value(f"{r}.report")
    assert rep["cameras"][0]["camera"] == "left" and rep["import"]["format"] == "opencv-toml"
    g.set_param(r, "rename", {"cam09": "x"})
    with pytest.raises(EvaluationError, match=r"cam09.*it has \['cam01'"):
        g.evaluate()
    g.set_param(r, "rename", {"cam01": "cam02"})
    with pytest.raises(EvaluationError, match="unique"):
        g.evaluate()


def test_qualisys_video_resolution_scales_the_camera(tmp_path) -> None:
    text = QCA.read_text().replace('serial="cam02"', 'serial="cam02" video_resolution="540p"')
    p = tmp_path / "half.qca.txt"
    p.write_text(text)
    half, full = read_rig(p).camera("cam02"), read_rig(QCA).camera("cam02")
    assert half.size == (544, 960) and np.isclose(half.K[0, 0], full.K[0, 0] / 2)
    assert np.isclose(half.K[0, 2], (full.K[0, 2] + 0.5) / 2 - 0.5)
    X = np.array([[0.2, 1.1, 0.3]])
    assert np.allclose(half.project(X), (full.project(X) + 0.5) / 2 - 0.5, atol=1e-6)
    assert read_rig(p).imported["video_resolution"] == {"cam02": "540p"}


def test_a_calibration_with_impossible_numbers_is_refused_naming_the_camera(tmp_path) -> None:
    text = QCA.read_text().replace('focalLengthU="107118.695313"', 'focalLengthU="nan"')
    p = tmp_path / "nan.qca.txt"
    p.write_text(text)
    with pytest.raises(RigImportError, match=r"nan.qca.txt.*'cam02'"):
        read_rig(p)


def test_triangulate_node_fits_the_calibration_to_the_footage_in_every_key() -> None:
    import nodes
    from nodegraph import Graph, Registry
    from nodes.anim.rig import fit_rig

    reg = Registry()
    nodes.register(reg)
    rig = read_rig(QCA)
    sizes = {"cam01": (1080, 1920), "cam02": (1080, 1920), "cam03": (1088, 1920),
             "cam04": (1088, 1920)}
    fitted, _ = fit_rig(rig, sizes)
    ends = np.array([[0.1, 1.4, 0.0], [0.15, 1.1, 0.05]])  # a forearm-like segment
    keys = [{"frame": f, "segments": {c.name: {"LeftForeArm": c.project(ends + 0.01 * f)
                                               .tolist()} for c in fitted.cameras}}
            for f in range(3)]
    trace = {"format": "rotograph.trace", "version": 1, "skeleton": "humanoid17",
             "views": {n: {"source": "", "size": list(s)} for n, s in sizes.items()},
             "keyframes": keys}
    g = Graph(reg)
    t = g.add_node("rotoscope.stick_trace", params={"trace": trace})
    r = g.add_node("rotoscope.camera_rig", params={"method": "calibrated", "file": str(QCA)})
    tri = g.add_node("rotoscope.triangulate")
    g.connect(f"{t}.trace", f"{tri}.trace")
    g.connect(f"{r}.rig", f"{tri}.rig")
    g.evaluate()
    segs = g.value(f"{tri}.segments")
    for f in range(3):  # the 1080 px views seen through the fitted (-4 px) cameras: exact
        assert np.abs(segs[f].segments["LeftForeArm"] - (ends + 0.01 * f)).max() < 1e-6
        assert segs[f].reproj_px["LeftForeArm"] < 1e-4
    assert len(g.value(f"{tri}.report")["image_fit"]) == 2


def test_changing_image_fit_changes_the_rig_hash() -> None:
    from nodes.anim.rig import CameraRig

    rig = read_rig(QCA)
    other = CameraRig(rig.method, rig.cameras, rig.focal_point, "centre", rig.imported)
    assert rig.content_key() != other.content_key()


# --- Vicon .xcp ------------------------------------------------------------------------

def _xcp_camera(device: str, R_z: np.ndarray, centre_mm: np.ndarray, f: float,
                pp: tuple[float, float], size: tuple[int, int], radial: str = "",
                system: str = "DV", keyframes: int = 1, skew: float = 0.0) -> str:
    """One <Camera> as Vicon documents the layout (quaternion x y z w, centre in mm)."""
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(R_z).as_quat()
    kf = (f'<KeyFrame FRAME="0" FOCAL_LENGTH="{f}" IMAGE_ERROR="0.2" WORLD_ERROR="0.3" '
          f'ORIENTATION="{" ".join(str(float(x)) for x in q)}" '
          f'POSITION="{" ".join(str(float(x)) for x in centre_mm)}" '
          f'PRINCIPAL_POINT="{pp[0]} {pp[1]}"'
          + (f' VICON_RADIAL2="{radial}"' if radial else "") + "/>")
    kind = "VideoInputDevice:Test" if system == "DV" else "Vantage V5"
    return (f'<Camera DEVICEID="{device}" USERID="{device[-1]}" SYSTEM="{system}" '
            f'DISPLAY_TYPE="{kind}" SENSOR_SIZE="{size[0]} {size[1]}" '
            f'PIXEL_ASPECT_RATIO="1" SKEW="{skew:g}"><KeyFrames>{kf * keyframes}'
            '</KeyFrames></Camera>')


def _write_xcp(path: Path, cams: list[str]) -> Path:
    path.write_text('<?xml version="1.0" encoding="UTF-8"?>\n<Cameras VERSION="1.0">'
                    + "".join(cams) + "</Cameras>")
    return path


def test_vicon_xcp_by_hand_geometry(tmp_path) -> None:
    # camera 1 at (0, -3 m, 1 m) in Vicon's Z-up world looking along +Y, image down = -Z:
    # world -> camera rows are the camera's x (right), y (down), z (forward) axes
    R1 = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    # camera 2 at (3 m, 0, 1 m) looking along -X
    R2 = np.array([[0.0, 1, 0], [0, 0, -1], [-1, 0, 0]])
    p = _write_xcp(tmp_path / "cal.xcp", [
        _xcp_camera("2108001", R1, np.array([0.0, -3000, 1000]), 1500, (960, 540), (1920, 1080)),
        _xcp_camera("2108002", R2, np.array([3000.0, 0, 1000]), 1400, (955, 545), (1920, 1080)),
        _xcp_camera("61", np.eye(3), np.zeros(3), 1000, (512, 512), (1024, 1024), system="MX"),
    ])
    rig = read_rig(p)
    assert rig.names == ["2108001", "2108002"]  # the marker camera has no footage
    assert rig.imported["format"] == "vicon-xcp"
    assert rig.imported["skipped_marker_cameras"] == ["61"]
    c1, c2 = rig.cameras
    assert c1.size == (1920, 1080) and c1.K[0, 0] == 1500 and tuple(c1.K[:2, 2]) == (960, 540)
    # Z-up (0, -3, 1) m is Y-up (0, 1, 3) m
    assert np.allclose(c1.center, [0.0, 1.0, 3.0]) and np.allclose(c2.center, [3.0, 1.0, 0.0])
    # the world origin's point 1 m up (Z-up (0, 0, 1), Y-up (0, 1, 0)) is straight ahead of
    # both; a point 0.5 m higher images above the centre, one at +X right of camera 1's
    assert np.allclose(c1.project(np.array([0.0, 1.0, 0.0])), [960, 540])
    assert np.allclose(c2.project(np.array([0.0, 1.0, 0.0])), [955, 545])
    up = c1.project(np.array([0.0, 1.5, 0.0]))
    assert np.isclose(up[0], 960) and np.isclose(up[1], 540 - 1500 * 0.5 / 3)
    assert c1.project(np.array([0.5, 1.0, 0.0]))[0] > 960


def test_vicon_radial_model_is_fitted_in_its_own_direction(tmp_path) -> None:
    from nodes.rotoscope.rig_import import vicon_undistort

    cam = orbit_camera("x", 30.0, distance=4.0, size=(1920, 1080))
    R_z = cam.R @ Z_UP_TO_Y_UP  # the same camera in a Z-up world
    centre_mm = Z_UP_TO_Y_UP.T @ cam.center * 1000
    w = np.array([-4e-8, 1.5e-14, 0.0])  # in pixels: the correction is -4% at r = 1000 px
    radial = "ViconRadial2 960 540 " + " ".join(str(float(x)) for x in w)
    p = _write_xcp(tmp_path / "cal.xcp", [
        _xcp_camera("a", R_z, centre_mm, cam.K[0, 0], (960, 540), (1920, 1080), radial),
        _xcp_camera("b", R_z @ np.diag([1.0, 1, 1]), centre_mm + 500, cam.K[0, 0],
                    (960, 540), (1920, 1080), radial, keyframes=2)])
    rig = read_rig(p)
    a = rig.camera("a")
    assert np.allclose(a.R, cam.R, atol=1e-9) and np.allclose(a.center, cam.center)
    assert rig.imported["cameras"]["a"]["distortion_fit_px"] < 0.1
    assert "moving camera" in rig.imported["cameras"]["b"]["keyframes"]
    # an image point undistorts (OpenCV model, fitted) to where Vicon's correction puts it
    rng = np.random.default_rng(3)
    pix = rng.uniform([0, 0], [1919, 1079], (200, 2))
    want = vicon_undistort(pix, np.array([960.0, 540.0]), w, 1.0)
    assert np.abs(a.undistort(pix) - want).max() < 0.1
    # Vicon's correction pulls points in, so the lens pushed them out: OpenCV's k1 (which
    # distorts) is positive; copying w0 as k1 would get the sign (and the units) wrong
    assert a.dist[0] > 0


def test_a_skewed_camera_with_a_lens_keeps_its_skew(tmp_path) -> None:
    """Vicon's SKEW (Qualisys', Bouguet's alpha_c, MATLAB's) beside a lens model: OpenCV's
    lens functions leave K's skew out, so a distorted camera's pixels were up to 20 px off
    the file's model (its fit's residual said 10.7 px) while the same camera without a
    lens kept it. Now both are the file's K, and a pixel's ray goes through the point it images."""
    from nodes.rotoscope.rig_import import vicon_undistort

    cam = orbit_camera("x", 30.0, distance=4.0, size=(1920, 1080))
    R_z, centre_mm = cam.R @ Z_UP_TO_Y_UP, Z_UP_TO_Y_UP.T @ cam.center * 1000
    w = np.array([-4e-8, 1.5e-14, 0.0])
    radial = "ViconRadial2 960 540 " + " ".join(str(float(x)) for x in w)
    p = _write_xcp(tmp_path / "cal.xcp", [
        _xcp_camera(n, R_z, centre_mm + k * 300, cam.K[0, 0], (960, 540), (1920, 1080),
                    radial if n == "a" else "", skew=40.0) for k, n in enumerate("ab")])
    rig = read_rig(p)
    a, b = rig.camera("a"), rig.camera("b")
    assert a.K[0, 1] == 40.0 and a.skewed and not b.distorted
    # Vicon's correction is radial in pixels, OpenCV's in skewed normalised coordinates:
    # the fit is as near as the two models come (0.18 px), where it said 10.7 px
    assert rig.imported["cameras"]["a"]["distortion_fit_px"] < 0.25
    rng = np.random.default_rng(5)
    pix = rng.uniform([0, 0], [1919, 1079], (200, 2))
    assert np.abs(a.undistort(pix) - vicon_undistort(pix, np.array([960.0, 540.0]), w,
                                                      1.0)).max() < 0.25
    X = rng.uniform([-1, 0, -1], [1, 2, 1], (50, 3))
    assert np.abs(a.undistort(a.project(X)) - a.project(X, distort=False)).max() < 1e-6
    origin, dirs = a.ray(a.project(X))
    assert np.abs(np.cross(dirs, X - origin)).max() < 1e-9
    # a lens that barely bends images as the same camera without one (it was 20 px off)
    barely = dataclasses.replace(b, dist=np.array([1e-9, 0, 0, 0, 0]))
    assert np.abs(barely.project(X) - b.project(X)).max() < 1e-6
    fish = dataclasses.replace(b, dist=np.zeros(4), model="fisheye")
    assert np.abs(fish.undistort(fish.project(X)) - fish.project(X, distort=False)).max() < 1e-6


@pytest.mark.parametrize(("body", "match"), [
    ('<Camera DEVICEID="1" SENSOR_SIZE="10 10"></Camera>', "no <KeyFrames>"),
    ('<Camera DEVICEID="1" SENSOR_SIZE="10 10"><KeyFrames><KeyFrame FOCAL_LENGTH="9" '
     'PRINCIPAL_POINT="5 5" ORIENTATION="0 0 0 3" POSITION="0 0 0"/></KeyFrames></Camera>',
     "not a unit quaternion"),
    ('<Camera DEVICEID="1" SENSOR_SIZE="10 10"><KeyFrames><KeyFrame FOCAL_LENGTH="x" '
     '/></KeyFrames></Camera>', "FOCAL_LENGTH"),
    ('<Camera DEVICEID="1" SENSOR_SIZE="10 10"><KeyFrames><KeyFrame FOCAL_LENGTH="9" '
     'PRINCIPAL_POINT="5 5" ORIENTATION="0 0 0 1" POSITION="0 0 0" VICON_RADIAL="1 2"/>'
     '</KeyFrames></Camera>', "VICON_RADIAL2"),
])
def test_bad_vicon_files_say_what_and_where(tmp_path, body: str, match: str) -> None:
    p = tmp_path / "bad.xcp"
    p.write_text(f"<Cameras>{body}</Cameras>")
    with pytest.raises(RigImportError, match=match) as err:
        read_rig(p)
    assert "bad.xcp" in str(err.value)


# --- OptiTrack Motive .mcal ------------------------------------------------------------

def _mcal_camera(serial: str, M: np.ndarray, centre: np.ndarray, size=(1920, 1080),
                 k=(0.1, -0.12, 0.0003, 0.0002, 0.001)) -> str:
    om = " ".join(f'OrientMatrix{i}="{float(v)}"' for i, v in enumerate(M.ravel()))
    return (f'<Camera Serial="{serial}"><Properties CameraID="1"/>'
            f'<Attributes ImagerPixelWidth="{size[0]}" ImagerPixelHeight="{size[1]}"/>'
            '<Intrinsic LensCenterX="1" LensCenterY="1" HorizontalFocalLength="1" '
            'VerticalFocalLength="1"/>'
            f'<IntrinsicStandardCameraModel LensCenterX="961.5" LensCenterY="538.5" '
            f'HorizontalFocalLength="1250.0" VerticalFocalLength="1249.0" k1="{k[0]}" '
            f'k2="{k[1]}" k3="{k[4]}" TangentialX="{k[2]}" TangentialY="{k[3]}"/>'
            f'<Extrinsic X="{centre[0]}" Y="{centre[1]}" Z="{centre[2]}" {om}/></Camera>')


def _write_mcal(path: Path, cams: list[str]) -> Path:
    text = ('<?xml version="1.0" encoding="UTF-16"?>\n<calibrationProfile><Calibration>'
            f'<Cameras Count="{len(cams)}">' + "".join(cams) +
            "</Cameras></Calibration></calibrationProfile>")
    path.write_bytes(text.encode("utf-16"))  # Motive's encoding, with a byte-order mark
    return path


def test_optitrack_mcal_by_hand_geometry(tmp_path) -> None:
    # camera 1 at (0, 2, -4) m in Motive's Y-up world looking along +Z, image up = +Y;
    # OrientMatrix is camera -> world for axes x right, y up, z back: its columns are the
    # camera's right (-X here), up (+Y) and back (-Z) directions in the world
    M1 = np.array([[-1.0, 0, 0], [0, 1, 0], [0, 0, -1]])
    # camera 2 at (4, 2, 0) looking along -X: right = -Z, back = +X
    M2 = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])
    p = _write_mcal(tmp_path / "cal.mcal", [
        _mcal_camera("C1", M1, np.array([0.0, 2.0, -4.0])),
        _mcal_camera("C2", M2, np.array([4.0, 2.0, 0.0])),
        '<Camera Serial="M9"><Properties CameraID="9"/></Camera>'])
    rig = read_rig(p)
    assert rig.names == ["C1", "C2"] and rig.imported["format"] == "optitrack-mcal"
    assert rig.imported["skipped_cameras"] == ["M9"]
    assert rig.imported["world"] == "as in file"  # Motive's world is already Y-up
    c1, c2 = rig.cameras
    assert c1.size == (1920, 1080) and np.allclose(c1.K[:2, :], [[1250, 0, 961.5],
                                                                 [0, 1249, 538.5]])
    assert np.allclose(c1.dist, [0.1, -0.12, 0.0003, 0.0002, 0.001])  # k1 k2 p1 p2 k3
    assert np.allclose(c1.center, [0, 2, -4]) and np.allclose(c2.center, [4, 2, 0])
    ahead = np.array([0.0, 2.0, 0.0])  # in front of both, at their height
    assert np.allclose(c1.project(ahead), [961.5, 538.5])
    assert np.allclose(c2.project(ahead), [961.5, 538.5])
    assert c1.project(ahead + [0, 0.5, 0])[1] < 538.5  # higher in the world: up the image
    assert c1.project(ahead + [-0.5, 0, 0])[0] > 961.5  # camera 1's right is world -X
    assert c2.project(ahead + [0, 0, -0.5])[0] > 961.5  # camera 2's right is world -Z


def test_optitrack_reading_puts_a_real_camera_facing_the_volume(tmp_path) -> None:
    # a PrimeColor camera's Extrinsic as quoted in public notes on projecting Motive
    # markers into its video ("OptiTrack Marker 3D-to-2D Projection Guide"): mounted 2.7 m
    # up at the edge of the volume. Read our way, it looks at the volume's middle and sees
    # the world upright; the notes found this reading (their "negative fx" method, the same
    # maths) the only one that lined the markers up with the footage
    M = np.array([[-0.995356, -0.046982, 0.084021], [0.000355, 0.871016, 0.491255],
                  [-0.096264, 0.489003, -0.866954]])
    centre = np.array([-0.268640, 2.655145, -3.509723])
    other = _mcal_camera("C2", np.eye(3), np.ones(3))  # a rig has two cameras at least
    p = _write_mcal(tmp_path / "c.mcal", [_mcal_camera("C11764", M, centre), other])
    cam = read_rig(p).camera("C11764")
    forward = cam.R[2]  # OpenCV's optical axis in the world
    to_middle = np.array([0.0, 1.0, 0.0]) - centre
    angle = np.degrees(np.arccos(forward @ to_middle / np.linalg.norm(to_middle)))
    assert angle < 15.0
    assert cam.R[1] @ [0, 1, 0] < -0.8  # image down is world down: upright
    assert np.linalg.det(cam.R) == pytest.approx(1.0)


def test_bad_optitrack_file_names_the_camera(tmp_path) -> None:
    bad = _mcal_camera("C1", np.eye(3), np.zeros(3)).replace('VerticalFocalLength="1249.0" ',
                                                             "")
    with pytest.raises(RigImportError, match="C1.*VerticalFocalLength"):
        read_rig(_write_mcal(tmp_path / "b.mcal", [bad, bad.replace("C1", "C2")]))
    skew = _mcal_camera("C1", np.diag([1.0, 1.0, 2.0]), np.zeros(3))
    with pytest.raises(RigImportError, match="not a rotation"):
        read_rig(_write_mcal(tmp_path / "c.mcal", [skew, skew.replace("C1", "C2")]))


def test_a_camera_keeps_its_lens_limit_without_changing_what_it_is() -> None:
    """A distorted camera works out where its lens model stops holding once and keeps it:
    its pixels are those of a fresh copy (which works it out again), and its content hash,
    which the engine's caches key on, is the same before and after."""
    from dataclasses import replace

    from nodegraph.hashing import value_hash

    cam = read_rig(QCA).cameras[0]
    assert cam.distorted
    before = value_hash(cam)
    pts = np.random.default_rng(3).normal(size=(50, 3)) * [2.0, 1.0, 2.0] + [0, 1, 0]
    pts[0] = cam.center + 50 * cam.R[2] + 40 * cam.R[0]  # far outside the picture
    first = cam.project(pts)
    assert np.array_equal(cam.project(pts), first)
    assert np.array_equal(replace(cam).project(pts), first)
    assert value_hash(cam) == before
