"""The real-capture path on captures other than the shipped demo: fewer videos than the
rig has cameras, a calibration read with the wrong up axis, other image sizes and
rates, broken files. Synthetic detections where the detector is not the point; the
demo's on-disk detection cache (or a few frames) where it is."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from calibration_files import write_easymocap
from scipy.spatial.transform import Rotation
from test_detect_swaps import ARM_GROUP, _detections, _landmarks_3d, _rig, _swap

from nodes.anim.rig import CameraRig
from nodes.rotoscope.detect_pose import check_actor_up, frame_ranges
from nodes.rotoscope.detections import Detections
from nodes.rotoscope.lr_swaps import actor_up, resolve_swaps
from nodes.rotoscope.rig_import import Z_UP_TO_Y_UP

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "graphs" / "data" / "real"


class _Ctx:
    def __init__(self) -> None:
        self.warnings: list[str] = []

    def warn(self, msg: str) -> None:
        self.warnings.append(msg)


def _only(d: Detections, names: list[str]) -> Detections:
    return Detections({n: d.views[n] for n in names})


def test_two_videos_of_a_four_camera_rig_resolve_swaps():
    # the rig file lists every camera of the stage; only two filmed this take
    rig = _rig()
    clean = _only(_detections(rig, _landmarks_3d()), ["cam0", "cam1"])
    bad = _swap(clean, "cam1", [4, 5, 6], ARM_GROUP)
    fixed, rep = resolve_swaps(bad, rig)
    assert rep["per_view"]["cam1"]["arms"] == 3
    assert set(fixed.views) == {"cam0", "cam1"}
    for v in ("cam0", "cam1"):
        assert np.allclose(fixed.views[v].points, clean.views[v].points)


def test_the_actor_stands_up_in_a_right_rig_and_not_in_a_turned_one():
    rig = _rig()
    dets = _detections(rig, _landmarks_3d())
    up = actor_up(dets, rig)
    assert up is not None and up[1] > 0.95
    ctx = _Ctx()
    assert check_actor_up(ctx, dets, rig)["tilt_deg"] < 20 and not ctx.warnings
    # the same cameras read with the wrong up axis (a Y-up file taken as Z-up): the world
    # turns by (x, y, z) -> (x, z, -y) and the actor lies along -Z
    turned = CameraRig("calibrated", tuple(
        type(c)(c.name, c.K, c.R @ Z_UP_TO_Y_UP.T, c.t, c.size, c.dist) for c in rig.cameras),
        imported={"source": "calib.toml"})
    up = actor_up(dets, turned)
    assert up is not None and up[2] < -0.95
    ctx = _Ctx()
    assert check_actor_up(ctx, dets, turned)["tilt_deg"] > 80
    assert len(ctx.warnings) == 1 and "calib.toml" in ctx.warnings[0]
    assert "up" in ctx.warnings[0] and "cameras' up" in ctx.warnings[0]


def test_an_actor_lying_under_upright_cameras_is_a_take_not_a_wrong_axis():
    # floor work: the spine lies along the floor, the phones stand upright on tripods
    rig = _rig()
    P = _landmarks_3d()
    centre = np.array([0.0, 0.3, 1.2])
    lying = (P - centre) @ Rotation.from_euler("x", 90, degrees=True).as_matrix().T + centre
    ctx = _Ctx()
    rep = check_actor_up(ctx, _detections(rig, lying), rig)
    assert rep["tilt_deg"] > 80 and rep["cameras_tilt_deg"] < 30
    assert rep["actor_lying"] and not ctx.warnings
    # the same lying actor under cameras read with the wrong up axis is still warned
    turned = CameraRig("calibrated", tuple(
        type(c)(c.name, c.K, c.R @ Z_UP_TO_Y_UP.T, c.t, c.size, c.dist) for c in rig.cameras))
    ctx = _Ctx()
    rep = check_actor_up(ctx, _detections(rig, P), turned)
    assert not rep["actor_lying"] and len(ctx.warnings) == 1


def _clip(path, frames: list[int], blank: set[int], scale: float = 0.5) -> None:
    """Some frames of the demo's cam01, downscaled (fast to detect), some blacked out."""
    import cv2

    src = cv2.VideoCapture(str(DEMO / "cam01.mp4"))
    out = None
    for i in range(max(frames) + 1):
        ok, img = src.read()
        assert ok
        if i not in frames:
            continue
        img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        if i in blank:
            img[:] = 0
        if out is None:
            h, w = img.shape[:2]
            out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 60.0, (w, h))
        out.write(img)
    out.release()


def test_frames_without_a_person_are_warned_with_their_ranges(tmp_path):
    pytest.importorskip("mediapipe")
    from nodegraph.document import graph_from_document

    folder = tmp_path / "views"
    folder.mkdir()
    _clip(folder / "cam01.mp4", list(range(10)), blank={3, 4, 5, 8})
    doc = {"format": "rotograph.graph", "version": 1, "links": [], "nodes": {"detect": {
        "type": "rotoscope.detect_pose", "params": {
            "videos": str(folder / "*.mp4"), "frames": "all", "sync": "none",
            "swaps": "time", "cache_dir": str(tmp_path / "cache")}}}}
    g = graph_from_document(doc, ROOT)
    g.allow_outside = True  # a test's own cache folder, outside any output folder
    g.evaluate("detect.report")
    assert g.outputs("detect")["report"]["no_person"]["cam01"] == [3, 4, 5, 8]
    said = [w for w in g.warnings("detect") if "no person" in w]
    assert len(said) == 1 and "4 of its 10 frames" in said[0] and "3-5, 8" in said[0]


def test_frame_ranges_reads_as_runs():
    assert frame_ranges([9, 3, 4, 5, 11, 12]) == "3-5, 9, 11-12"
    assert frame_ranges(list(range(0, 40, 2)), most=3) == "0, 2, 4 and 17 more runs"


def test_videos_at_different_frame_rates_are_said_once():
    from nodes.rotoscope.detect_pose import note_rates
    from nodes.rotoscope.view_clock import view_clock

    ctx = _Ctx()
    note_rates(ctx, view_clock({"cam01": 59.94, "cam02": 60.0}, "cam01"))
    assert not ctx.warnings
    note_rates(ctx, view_clock({"cam01": 60.0, "cam02": 30.0}, "cam01"))
    assert len(ctx.warnings) == 1 and "different frame rates (cam02 30 fps beside the " \
        "clock's 60): views are paired by time" in ctx.warnings[0]
    # (tests/test_mixed_rates.py: a 30 fps view of the demo synced and paired by time)


# --- the demo's calibration written by other systems' layouts ---------------------------
# Writers by hand from each format's documented layout (docs/calibration.md); a reader that
# mixed up an axis, a transpose or a unit would move the projections by metres/pixels.

def _toml(path, cams, z_up: bool) -> None:
    import cv2

    M = Z_UP_TO_Y_UP if z_up else np.eye(3)
    rows = []
    for c in cams:
        def nums(a):
            return ", ".join(repr(float(x)) for x in np.ravel(a))
        rows += [f"[{c.name}]", f'name = "{c.name}"', f"size = [{nums(c.size)}]",
                 "matrix = [" + ", ".join(f"[{nums(r)}]" for r in c.K) + "]",
                 f"distortions = [{nums(np.ravel(c.dist)[:4])}]",
                 f"rotation = [{nums(cv2.Rodrigues(c.R @ M)[0])}]",
                 f"translation = [{nums(c.t)}]", "fisheye = false", ""]
    path.write_text("\n".join(rows))


def _vicon_radial(c) -> str:
    """Vicon's correcting radial model (p_u = c + (1 + w0 r^2 + w1 r^4 + w2 r^6)(p_d - c),
    pixels) least-squares fitted to the camera's OpenCV distortion."""
    import cv2

    u, v = np.meshgrid(np.linspace(0, c.size[0] - 1, 30), np.linspace(0, c.size[1] - 1, 50))
    pd = np.column_stack([u.ravel(), v.ravel()])
    pu = cv2.undistortPoints(pd[:, None], c.K, np.ravel(c.dist), P=c.K)[:, 0]
    cen = c.K[:2, 2]
    d = pd - cen
    s = float(c.K[0, 0])  # fit in focal lengths: r^6 in pixels swamps the least squares
    r2 = (d**2).sum(1) / s**2
    A = np.column_stack([(d * (r2**k)[:, None]).ravel() for k in (1, 2, 3)])
    w = np.linalg.lstsq(A, (pu - pd).ravel(), rcond=None)[0] / s ** np.array([2, 4, 6])
    return " ".join(["ViconRadial2", *(repr(float(x)) for x in (*cen, *w))])


def _xcp(path, cams) -> None:
    from scipy.spatial.transform import Rotation

    out = []
    for c in cams:
        R = c.R @ Z_UP_TO_Y_UP
        centre = Z_UP_TO_Y_UP.T @ (-c.R.T @ np.ravel(c.t)) * 1000.0
        q = " ".join(repr(float(x)) for x in Rotation.from_matrix(R).as_quat())
        kf = (f'<KeyFrame FRAME="0" FOCAL_LENGTH="{float(c.K[0, 0])!r}" ORIENTATION="{q}" '
              f'POSITION="{" ".join(repr(float(x)) for x in centre)}" '
              f'PRINCIPAL_POINT="{float(c.K[0, 2])!r} {float(c.K[1, 2])!r}" '
              f'VICON_RADIAL2="{_vicon_radial(c)}"/>')
        out.append(f'<Camera DEVICEID="{c.name}" SYSTEM="DV" DISPLAY_TYPE="VideoInputDevice:x" '
                   f'SENSOR_SIZE="{c.size[0]} {c.size[1]}" SKEW="0" PIXEL_ASPECT_RATIO='
                   f'"{float(c.K[0, 0] / c.K[1, 1])!r}"><KeyFrames>{kf}</KeyFrames></Camera>')
    path.write_text('<?xml version="1.0"?>\n<Cameras VERSION="1.0">' + "".join(out) + "</Cameras>")


def _mcal(path, cams) -> None:
    out = []
    for c in cams:
        Mo = c.R.T @ np.diag([1.0, -1.0, -1.0])  # camera (x right, y up, z back) -> world
        x, y, z = -c.R.T @ np.ravel(c.t)
        k = [float(v) for v in np.ravel(c.dist)]
        om = " ".join(f'OrientMatrix{i}="{float(v)!r}"' for i, v in enumerate(Mo.ravel()))
        out.append(
            f'<Camera Serial="{c.name}"><Attributes ImagerPixelWidth="{c.size[0]}" '
            f'ImagerPixelHeight="{c.size[1]}"/><IntrinsicStandardCameraModel '
            f'LensCenterX="{float(c.K[0, 2])!r}" LensCenterY="{float(c.K[1, 2])!r}" '
            f'HorizontalFocalLength="{float(c.K[0, 0])!r}" VerticalFocalLength='
            f'"{float(c.K[1, 1])!r}" k1="{k[0]!r}" k2="{k[1]!r}" k3="{k[4]!r}" '
            f'TangentialX="{k[2]!r}" TangentialY="{k[3]!r}"/><Extrinsic X="{float(x)!r}" '
            f'Y="{float(y)!r}" Z="{float(z)!r}" {om}/></Camera>')
    text = ('<?xml version="1.0" encoding="UTF-16"?>\n<calibrationProfile><Calibration>'
            f'<Cameras Count="{len(cams)}">' + "".join(out) + "</Cameras></Calibration>"
            "</calibrationProfile>")
    path.write_bytes(text.encode("utf-16"))


# Vicon's radial model has no tangential terms: the phones' p1, p2 (~1e-3) cost ~2 px there
@pytest.mark.parametrize("fmt, px", [("toml_z", 1e-6), ("toml_y", 1e-6), ("easymocap", 1e-6),
                                     ("xcp", 2.5), ("mcal", 1e-6)])
def test_the_demo_calibration_in_every_layout_projects_the_same(tmp_path, fmt, px):
    from nodes.rotoscope.rig_import import read_rig

    ref = read_rig(DEMO / "Calib.qca.txt")
    cams = ref.cameras
    if fmt.startswith("toml"):
        f, up = tmp_path / "calib.toml", "z" if fmt == "toml_z" else "y"
        _toml(f, cams, z_up=up == "z")
    elif fmt == "easymocap":
        f, up = tmp_path / "intri.yml", "auto"
        # EasyMocap files are Z-up: the cameras in that world
        write_easymocap(tmp_path, [type(c)(c.name, c.K, c.R @ Z_UP_TO_Y_UP, c.t, c.size, c.dist)
                                   for c in cams])
    else:
        f, up = tmp_path / f"calib.{fmt}", "auto"
        (_xcp if fmt == "xcp" else _mcal)(f, cams)
    got = read_rig(f, up)
    assert got.names == ref.names
    # points around the actor's volume and over the whole image (distortion included)
    rng = np.random.default_rng(1)
    P = rng.uniform([-1.5, 0.0, -1.5], [1.5, 2.0, 1.5], (200, 3))
    for a, b in zip(ref.cameras, got.cameras, strict=True):
        assert np.allclose(a.K, b.K, atol=1e-6) and a.size == b.size
        assert np.allclose(a.R.T @ a.t, b.R.T @ b.t, atol=1e-6)  # the same centre, metres
        pa, pb = a.project(P), b.project(P)
        inside = np.all((pa > 0) & (pa < a.size), axis=1)
        assert np.abs(pa - pb)[inside].max() < px, (fmt, a.name)


def test_manual_offsets_detect_each_view_at_its_own_shifted_frames(tmp_path):
    # a flash sync's offsets typed in by hand: cam03 runs 3 frames behind, keys every 2nd
    # frame; cam03's own frames 3, 5, 7 ... must be detected, not its 0, 2, 4 ...
    pytest.importorskip("mediapipe")
    from nodegraph.document import graph_from_document

    doc = {"format": "rotograph.graph", "version": 1, "links": [], "nodes": {"detect": {
        "type": "rotoscope.detect_pose", "params": {
            "videos": str(DEMO / "cam0[13].mp4"), "frames": "stride", "stride": 2,
            "last": 6, "sync": "manual", "offsets": {"cam03": 3}, "swaps": "time",
            "cache_dir": str(tmp_path / "cache")}}}}
    g = graph_from_document(doc, ROOT)
    g.allow_outside = True  # a test's own cache folder, outside any output folder
    g.evaluate("detect.trace")
    out = g.outputs("detect")
    assert {3, 5, 7, 9} <= set(out["detections"].views["cam03"].frames.tolist())
    keys = out["trace"]
    assert sorted(keys) == [0, 2, 4, 6]
    for f in keys:
        assert "cam03" in keys[f].segments and "cam01" in keys[f].segments



def test_a_video_that_cannot_be_decoded_is_named_with_what_to_do(tmp_path):
    import shutil

    from nodegraph import EvaluationError
    from nodegraph.document import graph_from_document

    folder = tmp_path / "views"
    folder.mkdir()
    shutil.copy(DEMO / "cam01.mp4", folder / "cam01.mp4")
    (folder / "cam02.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42" + bytes(range(256)) * 8)
    doc = {"format": "rotograph.graph", "version": 1, "links": [], "nodes": {"detect": {
        "type": "rotoscope.detect_pose", "params": {
            "videos": str(folder / "*.mp4"), "cache_dir": str(tmp_path / "cache")}}}}
    g = graph_from_document(doc, ROOT)
    g.allow_outside = True  # a test's own cache folder, outside any output folder
    with pytest.raises(EvaluationError, match=r"detect: view 'cam02': .*cam02\.mp4: OpenCV "
                       r"cannot decode this file as video: re-encode it"):
        g.evaluate("detect.report")


def test_footage_resampled_or_turned_from_the_calibration_is_not_taken_as_a_crop():
    from nodes.anim.camera import fit_camera
    from nodes.rotoscope.rig_import import read_rig

    cam = read_rig(DEMO / "Calib.qca.txt").camera("cam01")  # 1088 x 1920
    assert fit_camera(cam, (1080, 1920), "origin")[1].endswith("principal point kept")
    with pytest.raises(ValueError, match="resampled by 0.5.*set the rig's image_fit to scale"):
        fit_camera(cam, (544, 960), "origin")  # the video downscaled by 2, K not
    half, note = fit_camera(cam, (544, 960), "scale")
    assert half.K[0, 0] == pytest.approx(cam.K[0, 0] / 2) and "rescaled" in note
    with pytest.raises(ValueError, match="turned by 90 degrees"):
        fit_camera(cam, (1920, 1088), "scale")  # a landscape copy of the portrait phone
    # a real crop (a 4:3 sensor's calibration on its 16:9 video) still fits as one
    assert "cropped" in fit_camera(cam, (1088, 612), "origin")[1]


def test_a_preview_over_footage_at_another_rate_than_the_clip_warns():
    # 30 fps footage with the template's interpolate left at 60: the BVH plays twice as
    # fast and nothing upstream can tell; the preview over the footage sees both rates
    from types import SimpleNamespace

    from nodes.output.preview import check_footage_rate

    ctx = _Ctx()
    check_footage_rate(ctx, SimpleNamespace(video=SimpleNamespace(fps=30.0),
                                     clip=SimpleNamespace(fps=60.0)))
    assert len(ctx.warnings) == 1 and "source_fps" in ctx.warnings[0]
    ctx = _Ctx()
    check_footage_rate(ctx, SimpleNamespace(video=SimpleNamespace(fps=29.97),
                                     clip=SimpleNamespace(fps=30.0)))
    assert not ctx.warnings


def test_a_clip_too_short_to_sync_says_how_to_sync_by_hand():
    from nodes.rotoscope.detections import ViewDetections
    from nodes.rotoscope.keypoint_sync import keypoint_offsets

    full = _detections(_rig(), _landmarks_3d())
    short = Detections({n: ViewDetections(v.name, v.source, v.size, v.fps, v.frames[:8],
                                          v.points[:8], v.conf[:8])
                        for n, v in full.views.items()})
    with pytest.raises(ValueError, match=r"only 8 frames.*sync = manual with `offsets`"):
        keypoint_offsets(short, None, 15)


def test_a_name_mismatch_suggests_the_rename_to_paste():
    from nodes.rotoscope.detect_pose import rename_hint

    assert rename_hint(["cam01", "cam02"], ["int_cam01_img", "int_cam02_img"]) == \
        'e.g. {"int_cam01_img": "cam01", "int_cam02_img": "cam02"}'  # Pose2Sim's names
    assert rename_hint(["cam01", "cam02"], ["camera_2", "camera_1"]) == \
        'e.g. {"camera_1": "cam01", "camera_2": "cam02"}'
    # nothing pairs plainly (or two views would take one camera): the format only
    assert "e.g." not in rename_hint(["take1_A", "take1_B"], ["cam01", "cam02"])
    assert "e.g." not in rename_hint(["cam1", "cam01"], ["cam01", "cam02"])


def test_a_preview_over_a_view_the_rig_lacks_says_which_it_has():
    from types import SimpleNamespace

    from nodegraph import NodeError
    from nodes.output.preview import source_size

    rig = _rig()
    scene = SimpleNamespace(rig=rig, video=None, clip=SimpleNamespace(fps=60.0))
    with pytest.raises(NodeError, match=r"source_view 'cam01': the rig has no such camera "
                       r"\(cameras: cam0, cam1, cam2, cam3\); set source_view"):
        source_size(_Ctx(), scene, "cam01")


@pytest.mark.parametrize("attr, value, said", [
    ("r11", "nan", "rotation has values that are not finite"),
    ("focalLengthU", "nan", "K is not a finite"),
    ("radialDistortion1", "inf", "distortion coefficients are not finite"),
])
def test_a_qualisys_file_with_nan_names_the_camera(tmp_path, attr, value, said):
    import re

    from nodes.rotoscope.rig_import import RigImportError, read_rig

    text = (DEMO / "Calib.qca.txt").read_text()
    f = tmp_path / "Calib.qca.txt"
    f.write_text(re.sub(rf' {attr}="[^"]+"', f' {attr}="{value}"', text, count=1))
    with pytest.raises(RigImportError, match=rf"Calib\.qca\.txt.*camera 'cam01'.*{said}"):
        read_rig(f)


@pytest.mark.parametrize("offsets, said", [
    ("abc", r"offsets: expected \{view: frames\} such as \{\"cam02\": -3\}, got 'abc'"),
    ({"cam03": "late"}, r"offsets: a view's offset is a whole number of frames, got "
                        r"cam03: 'late'"),
    ({"cam03": 2.5}, r"whole number of frames, got cam03: 2\.5")])
def test_manual_offsets_that_are_not_whole_frames_per_view_are_named(tmp_path, offsets,
                                                                      said):
    from nodegraph import EvaluationError
    from nodegraph.document import graph_from_document

    doc = {"format": "rotograph.graph", "version": 1, "links": [], "nodes": {"detect": {
        "type": "rotoscope.detect_pose", "params": {
            "videos": str(DEMO / "cam0[13].mp4"), "sync": "manual", "offsets": offsets,
            "cache_dir": str(tmp_path / "cache")}}}}
    g = graph_from_document(doc, ROOT)
    g.allow_outside = True  # a test's own cache folder, outside any output folder
    with pytest.raises(EvaluationError, match=said):
        g.evaluate("detect.trace")


def test_a_view_the_motion_sync_cannot_place_but_the_epipolar_check_fits_is_noted(
        detection_cache):
    """The demo's cam02 matches no view's motion (peaks 0.07-0.11): its offset is the
    epipolar check's alone, whose distances to the other views (6.2-12.0 px) are within
    the synced pairs' (9.5-16.1 px): placed as well as they are, so the report says so and
    the sample graph raises no warning on every run."""
    from nodegraph import Graph

    g = Graph.load(ROOT / "graphs" / "real_capture.graph.json")
    g.set_param("detect", "cache_dir", str(detection_cache))
    g.evaluate("detect.report")
    assert not [w for w in g.warnings("detect") if w.startswith("keypoint sync:")]
    sync = g.outputs("detect")["report"]["sync"]
    assert sync["notes"] == [
        "keypoint sync: view 'cam02' matches no other view's motion within ±15 frames; the "
        "epipolar check placed it at offset 1 (median 6.2–12.0 px against the other views, "
        "within the 9.5–16.1 px of the views the motion synced)"]
    assert sync["offsets"]["cam02"] == 1


def test_a_view_started_later_than_the_search_is_not_synced_silently():
    """cam02 trimmed by 30 frames (a phone started half a second late, beyond the template's
    max_lag 15): the motion finds no peak, the epipolar check settles on -4 with 19-27 px
    where the synced pairs give 9.5-16: the warning says so and how to fix it (before, the
    person selection then dropped half of cam02's frames as another person, unexplained)."""
    from nodes.rotoscope.keypoint_sync import unsynced_notes

    motion = {"max_lag": 15, "unsynced": {"cam02": "no clear motion-correlation peak"}}
    pairs = {"cam01-cam02": 18.68, "cam01-cam03": 16.06, "cam01-cam04": 9.53,
             "cam02-cam03": 26.55, "cam02-cam04": 26.76, "cam03-cam04": 15.15}
    epi = {"pairs": {k: {"lag": 0.0, "epipolar_px": v} for k, v in pairs.items()}}
    offsets = {"cam01": 0, "cam02": -4, "cam03": 4, "cam04": 0}
    (note,), noted = unsynced_notes(motion, epi, offsets, 15, 60.0)
    assert noted == []
    assert "its offset -4 is the epipolar check's alone (median 18.7–26.8 px against the " \
        "other views; 9.5–16.1 px between the views the motion synced)" in note
    assert "raise max_lag or give the offsets by hand (sync manual" in note
    # no rig to check it: left at 0, said; a search the clip's length cut short, said
    (note,), _ = unsynced_notes({"max_lag": 12, "unsynced": {"cam02": "-"}}, None,
                                {"cam01": 0, "cam02": 0}, 60, 30.0)
    assert "within ±12 frames (all a clip this short allows" in note
    assert "(0.40 s at 30 fps): its offset is left at 0" in note
    assert unsynced_notes({"max_lag": 15, "unsynced": {}}, epi, offsets, 15, 60.0) == ([], [])
    # every pair of the view within the synced pairs' distances: placed, noted not warned
    fits = {"pairs": {k: {"lag": 0.0, "epipolar_px": min(v, 12.0) if "cam02" in k else v}
                      for k, v in pairs.items()}}
    warned, (noted,) = unsynced_notes(motion, fits, offsets, 15, 60.0)
    assert warned == [] and "placed it at offset -4 (median 12.0–12.0 px" in noted


def test_a_video_of_a_camera_the_calibration_lacks_names_its_file_and_the_way_out(tmp_path):
    """Four videos, a calibration of three (cam04 left out of it): said before anything is
    detected, naming the video, the calibration and how to go on without the camera."""
    from nodegraph import EvaluationError, Graph

    toml = (DEMO / "Calib_pose2sim.toml").read_text()
    three = tmp_path / "three.toml"
    three.write_text(toml[:toml.index("[cam04]")] + toml[toml.index("[metadata]"):])
    g = Graph.load(ROOT / "graphs" / "real_capture.graph.json")
    g.set_param("cameras", "file", str(three))
    with pytest.raises(EvaluationError) as err:
        g.evaluate("detect.report")
    msg = str(err.value)
    assert (f"the rig has no camera for view(s) cam04 ({DEMO / 'cam04.mp4'}) (rig cameras in "
            f"{three}: cam01, cam02, cam03)") in msg
    assert msg.endswith("a camera the calibration lacks: leave its video out of `videos`")


class _Warned:
    def __init__(self) -> None:
        self.said: list[str] = []

    def warn(self, msg: str) -> None:
        self.said.append(msg)


def test_a_view_whose_person_is_left_out_in_most_frames_names_its_camera(tmp_path,
                                                                          detection_cache):
    """cam02's rotation off by 23° in the calibration: its person was left out in 78 of
    its 100 frames as "another person" and "no person detected" there; the camera that
    does not fit is named now, and the frames are said to be left out. In every frame (a
    K, pose or unit far off), refused."""
    pytest.importorskip("mediapipe")
    from nodegraph import Graph
    from nodegraph.errors import NodeError
    from nodes.rotoscope.detect_pose import check_actor_kept

    src = (DEMO / "Calib_pose2sim.toml").read_text()
    old = "rotation = [ 1.34975875, 1.5963809099999993,"
    assert old in src
    bad = tmp_path / "turned.toml"
    bad.write_text(src.replace(old, "rotation = [ 1.34975875, 1.9963809099999993,"))
    g = Graph.load(ROOT / "graphs" / "real_capture.graph.json")
    g.set_param("cameras", "file", str(bad))
    g.set_param("detect", "cache_dir", str(detection_cache))
    g.evaluate("detect.report")
    said = [w for w in g.warnings("detect") if "away from where the other views put" in w]
    assert len(said) == 1 and said[0].startswith("view 'cam02': the person detected in 78 "
                                                 "of its 100 frames")
    assert f"camera 'cam02' of {bad} may not fit {DEMO / 'cam02.mp4'}" in said[0]
    # and its frames without a person are those left out, not "no person detected"
    assert any(w.startswith("view 'cam02': no person kept in 78 (78 left out as another "
                            "person, report.people; 0 with none detected)")
               for w in g.warnings("detect"))
    # every frame left out: nothing of the view is kept, so it is an error
    dets = g.outputs("detect")["detections"]
    v = dets.views["cam02"]
    gone = Detections({**dets.views, "cam02": v.__class__(
        v.name, v.source, v.size, v.fps, v.frames, v.points * np.nan, v.conf * 0, v.swapped)})
    report = {"views": {"cam02": {"left_out": v.frames.tolist()}}}
    rig = g.outputs("cameras")["rig"]
    with pytest.raises(NodeError, match=rf"view 'cam02': the person detected in its "
                       rf"{int(v.found.sum())} frames is, in every one, away from where the "
                       "other views put the actor"):
        check_actor_kept(None, dets, (gone, report), rig, {"cam02": DEMO / "cam02.mp4"})
    ok = _Warned()
    check_actor_kept(ok, dets, (dets, {"views": {}}), rig, {})  # the demo: nothing said
    assert ok.said == []
