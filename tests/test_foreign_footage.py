"""Footage as a user points the real-capture template at it: manual offsets that put a
view outside its footage, a frame range outside the shot, the preview's footage left on
another file than the one detected."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from nodegraph import NodeError
from nodes.anim.trace import ViewInfo
from nodes.output.preview import check_footage_is_traced
from nodes.rotoscope.detect_pose import check_coverage


class Ctx:
    def __init__(self) -> None:
        self.warnings: list[str] = []

    def warn(self, message: str) -> None:
        self.warnings.append(message)

    def resolve(self, path: str) -> Path:
        return Path(path)


def test_an_offset_outside_a_views_footage_is_refused_not_dropped() -> None:
    sizes = {"cam01": 100, "cam02": 100}
    want = list(range(0, 99, 2))
    manual = {"sync": "manual", "first": 0, "last": -1}
    with pytest.raises(NodeError, match=r"offset -500 .*view 'cam02' films 0 of the 50 wanted "
                                        r"sync frames 0\.\.98 .*frames 0\.\.99.*check the offsets"):
        check_coverage(Ctx(), manual, want, {"cam01": 0, "cam02": -500}, sizes)
    ctx = Ctx()
    check_coverage(ctx, manual, want, {"cam01": 0, "cam02": 60}, sizes)
    assert len(ctx.warnings) == 1 and "films 20 of the 50" in ctx.warnings[0]
    ctx = Ctx()
    check_coverage(ctx, manual, want, {"cam01": 0, "cam02": 3}, sizes)
    assert ctx.warnings == []
    # a phone's clip half as long as the others': half the keys from the other views,
    # said (a view filming half was not)
    ctx = Ctx()
    check_coverage(ctx, manual, want, {"cam01": 0, "cam02": 0}, {"cam01": 100, "cam02": 50})
    assert ctx.warnings == ["at offset 0 (its source frame for sync frame 0), view 'cam02' "
                            "films 25 of the 50 wanted sync frames 0..98 (its footage has "
                            "frames 0..49): the frames it misses are solved from the other "
                            "views"]
    with pytest.raises(NodeError, match=r"no frame to detect: first 500"):
        check_coverage(Ctx(), {**manual, "first": 500}, [], {"cam01": 0, "cam02": 0}, sizes)


def test_the_preview_says_when_its_footage_is_not_the_detected_file(tmp_path) -> None:
    shot, demo = tmp_path / "take3_cam01.mp4", tmp_path / "cam01.mp4"
    shot.write_bytes(b"a")
    demo.write_bytes(b"b")
    trace = SimpleNamespace(meta={"views": {"cam01": ViewInfo("cam01", str(shot), (8, 8))}})
    ctx = Ctx()
    check_footage_is_traced(ctx, trace, SimpleNamespace(path=str(demo)), "cam01")
    assert len(ctx.warnings) == 1 and str(shot) in ctx.warnings[0] \
        and "footage.file" in ctx.warnings[0]
    ctx = Ctx()
    (tmp_path / "link.mp4").symlink_to(shot)
    check_footage_is_traced(ctx, trace, SimpleNamespace(path=str(tmp_path / "link.mp4")),
                            "cam01")
    check_footage_is_traced(ctx, trace, SimpleNamespace(path=str(demo)), "cam02")  # untraced
    check_footage_is_traced(ctx, None, SimpleNamespace(path=str(demo)), "cam01")
    assert ctx.warnings == []
    # a trace drawn on other pictures (the template's sample trace over a new shoot)
    check_footage_is_traced(ctx, trace, SimpleNamespace(path=str(shot), size=(1080, 1920)),
                            "cam01")
    assert len(ctx.warnings) == 1 and "traced on 8x8 px pictures" in ctx.warnings[0]


def _avi(path: Path, frames: int, fourcc: str = "MJPG") -> Path:
    import cv2
    import numpy as np

    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), 24, (64, 48))
    if not vw.isOpened():
        pytest.skip(f"this OpenCV writes no {fourcc} AVI")
    for i in range(frames):
        vw.write(np.full((48, 64, 3), 4 * i, np.uint8))
    vw.release()
    return path


@pytest.mark.parametrize("fourcc", ["MJPG", "XVID"])
def test_a_truncated_video_is_cut_to_what_decodes_with_a_warning(tmp_path, fourcc) -> None:
    import cv2

    from nodes.rotoscope.video_source import open_source

    whole = _avi(tmp_path / "whole.avi", 50, fourcc)
    cut = tmp_path / "cam02.avi"
    cut.write_bytes(whole.read_bytes()[: int(whole.stat().st_size * 0.6)])
    cap = cv2.VideoCapture(str(cut))
    assert cap.get(cv2.CAP_PROP_FRAME_COUNT) == 50  # the header still claims them all
    decoded = 0
    while cap.grab():
        decoded += 1
    src = open_source(str(cut))
    assert 10 < src.n_frames == decoded < 50
    assert f"claims 50 frames but only frames 0..{decoded - 1} decode" in src.cut
    assert src.info()["cut"] == src.cut
    for n in range(src.n_frames):  # every frame it offers decodes, in order and by seeking
        src.frame(n)
    src.frame(decoded // 2)
    assert open_source(str(whole)).cut == "" and open_source(str(whole)).n_frames == 50


def test_the_detector_warns_naming_the_view_and_frame_and_runs_on(tmp_path) -> None:
    import nodes
    from nodegraph import Graph, Registry

    whole = _avi(tmp_path / "whole.avi", 40)
    (tmp_path / "views").mkdir()
    good = tmp_path / "views" / "cam01.avi"
    good.write_bytes(whole.read_bytes())
    cut = tmp_path / "views" / "cam02.avi"
    cut.write_bytes(whole.read_bytes()[: int(whole.stat().st_size * 0.5)])
    reg = Registry()
    nodes.register(reg)
    g = Graph(reg)
    v = g.add_node("rotoscope.video_source", params={"file": str(cut)})
    g.evaluate()
    (warning,) = g.warnings(v)
    assert str(cut) in warning and "claims 40 frames" in warning
    from nodes.rotoscope.sync import open_views

    ctx = Ctx()
    views = open_views(str(tmp_path / "views" / "*.avi"), ctx)
    assert views["cam02"].n_frames < 40 == views["cam01"].n_frames
    assert len(ctx.warnings) == 1 and ctx.warnings[0].startswith("view 'cam02': ")


def test_an_mp4_cut_before_its_index_says_so(tmp_path) -> None:
    from nodes.rotoscope.video_source import FootageError, open_source

    demo = Path(__file__).resolve().parents[1] / "graphs" / "data" / "real" / "cam01.mp4"
    cut = tmp_path / "cam01.mp4"
    cut.write_bytes(demo.read_bytes()[: demo.stat().st_size * 6 // 10])
    with pytest.raises(FootageError, match=r"cam01\.mp4: an MP4/MOV file without its index "
                                           r"\(no 'moov' box\).*Copy the file again"):
        open_source(str(cut))
    assert open_source(str(demo)).cut == ""


def test_a_damaged_frame_inside_a_video_is_no_detection_and_said(tmp_path) -> None:
    """One frame whose data is damaged (the rest decode): the detector takes it as a frame
    without a person and the node warns naming the view and the frame, every run."""
    import numpy as np

    from nodes.rotoscope.detect_pose import detect_view
    from nodes.rotoscope.pose_detector import FrameDetection

    whole = _avi(tmp_path / "whole.avi", 30)
    data = bytearray(whole.read_bytes())
    starts = [i for i in range(len(data) - 1) if data[i] == 0xFF and data[i + 1] == 0xD8]
    # frame 12's JPEG headers zeroed after its start marker (the packet stays a packet)
    data[starts[12] + 20:starts[12] + 220] = bytes(200)
    p = tmp_path / "cam03.avi"
    p.write_bytes(bytes(data))
    seen: list[tuple] = []

    def detector():
        def model(img):
            seen.append(img.shape)
            return FrameDetection(np.zeros((33, 2)), np.ones(33))
        return model

    class Reporting(Ctx):
        def report(self, *args) -> None:
            pass

    for _ in range(2):  # the second run reads the cache: the damage is said again
        ctx = Reporting()
        view, _ = detect_view(ctx, "cam03", p, list(range(30)), tmp_path / "cache",
                               detector, [0], 30)
        assert not view.found[12] and view.found[11] and view.found[13]
        (warning,) = ctx.warnings
        assert warning.startswith("view 'cam03': 1 frame(s)") and "frame 12 taken as no " \
            "detection" in warning
    assert len(seen) == 29  # every decodable frame once (the second run from the cache)


REAL = Path(__file__).resolve().parents[1] / "graphs" / "data" / "real"


def _ffmpeg(*args: str) -> None:
    """Make a test input with ffmpeg, the tool a user's footage comes from (skip without)."""
    import shutil
    import subprocess

    if not shutil.which("ffmpeg"):
        pytest.skip("ffmpeg is not installed")
    subprocess.run(["ffmpeg", "-v", "error", "-y", *args], check=True, timeout=120)


def _grey(img) -> float:
    return float(img.mean())


def test_a_variable_rate_video_is_read_at_its_constant_rate_and_said(tmp_path) -> None:
    """A phone drops frames in low light and keeps their times (variable frame rate): read
    frame by frame, every view after the gap would run early against the others. The file
    is read at its usual rate, each frame the one nearest its time, and warned."""
    from nodes.rotoscope.video_source import open_source

    _avi(tmp_path / "cfr.avi", 50)  # grey level 4 * frame
    vfr = tmp_path / "phone.mp4"
    _ffmpeg("-i", str(tmp_path / "cfr.avi"), "-vf", "select='not(between(n,20,27))'",
            "-fps_mode", "passthrough", "-c:v", "libx264", "-preset", "ultrafast",
            "-qp", "0", str(vfr))
    src = open_source(str(vfr))
    assert (src.n_frames, src.fps) == (50, 24.0)
    (note,) = src.notes()
    assert str(vfr) in note and "variable frame rate" in note and "after frame 19" in note \
        and "fps=24" in note and src.info()["retimed"] == note
    for n, shown in ((19, 19), (22, 19), (25, 28), (28, 28), (49, 49)):
        assert abs(_grey(src.frame(n)) - 4 * shown) < 1.5, n
    assert open_source(str(tmp_path / "cfr.avi")).notes() == []


def test_even_frame_times_are_not_a_variable_rate() -> None:
    import numpy as np

    from nodes.rotoscope.video_source import constant_rate

    mkv = np.round(np.arange(100) * 1000 / 60)  # Matroska keeps whole milliseconds
    assert constant_rate(mkv, 100) is None
    assert constant_rate(np.zeros(0), 0) is None and constant_rate(mkv[:50], 100) is None
    rate, nearest, said = constant_rate(np.delete(mkv, [10, 11, 12]), 97)
    assert rate == pytest.approx(60, abs=0.5) and len(nearest) == 100 and "after frame 9" in said


def test_matroska_and_other_containers_read_the_real_footage_whole(tmp_path) -> None:
    """The demo's phone video re-encoded as a user's tools do: H.265 in Matroska (whose
    header holds no frame count: OpenCV's estimate is 5 frames over), VP9 WebM, MJPEG AVI,
    a MOV. Each reads its 100 frames, none 'cut short or damaged'."""
    from nodes.rotoscope.video_source import open_source

    for name, codec in (("cam02.mkv", ["-c:v", "libx265", "-x265-params", "log-level=error"]),
                        ("cam02.webm", ["-c:v", "libvpx-vp9", "-deadline", "realtime",
                                        "-cpu-used", "8"]),
                        ("cam01.avi", ["-c:v", "mjpeg"]), ("cam02.mov", ["-c:v", "libx264"])):
        out = tmp_path / name
        _ffmpeg("-i", str(REAL / f"{out.stem}.mp4"), "-frames:v", "100", *codec, "-preset",
                "ultrafast", str(out))
        src = open_source(str(out))
        assert (src.n_frames, src.fps, src.notes()) == (100, 60.0, []), name
        src.frame(99)


def test_a_phone_video_stored_turned_reads_upright(tmp_path) -> None:
    """Phones store a portrait take as landscape pixels with a rotation in the header: the
    frames come upright, as every player shows them (and as the calibration was made)."""
    import numpy as np

    from nodes.rotoscope.video_source import open_source

    demo = REAL / "cam01.mp4"
    stored = tmp_path / "stored.mp4"
    _ffmpeg("-i", str(demo), "-frames:v", "10", "-vf", "transpose=1", "-c:v", "libx264",
            "-preset", "ultrafast", "-qp", "0", str(stored))
    phone = tmp_path / "cam01.mov"
    _ffmpeg("-i", str(stored), "-c", "copy", "-metadata:s:v:0", "rotate=90", str(phone))
    src, ref = open_source(str(phone)), open_source(str(demo))
    assert src.size == ref.size == (1080, 1920)
    assert np.abs(src.frame(5).astype(int) - ref.frame(5)).mean() < 3


def _pictures(folder: Path, numbers, name: str = "frame.{:04d}.png") -> None:
    import cv2
    import numpy as np

    folder.mkdir(parents=True, exist_ok=True)
    for i in numbers:
        cv2.imwrite(str(folder / name.format(i)), np.full((24, 32, 3), 2 * (i % 100), np.uint8))


def test_image_sequences_numbered_as_render_farms_write_them(tmp_path) -> None:
    """Renders and scans start at 1001, name their padding #### (Nuke, Houdini, Blender)
    and lose a frame now and then: each reads from its first number, and a missing number
    shows the picture before it (frames keep their times) with a warning naming it."""
    from nodes.rotoscope.video_source import open_source

    _pictures(tmp_path / "plate", [n for n in range(1001, 1021) if n not in (1007, 1008)])
    (tmp_path / "plate" / "notes.txt").write_text("take 3")
    for spec in ("frame.%04d.png", "frame.####.png", "frame.*.png", ""):
        src = open_source(str(tmp_path / "plate" / spec).rstrip("/"), 25.0)
        assert (src.n_frames, src.fps) == (20, 25.0), spec
        assert [_grey(src.frame(n)) for n in (5, 6, 7, 8)] == [12, 12, 12, 18], spec
        (note,) = src.notes()
        assert "2 numbered picture(s) missing (1007-1008)" in note, spec
    _pictures(tmp_path / "whole", range(0, 5), "f_{}.jpg")
    assert open_source(str(tmp_path / "whole" / "f_%d.jpg"), 25.0).n_frames == 5
    with pytest.raises(NodeError, match=r"no image files match"):
        open_source(str(tmp_path / "plate" / "other.####.png"))


def test_a_file_named_like_a_pattern_is_that_file(tmp_path) -> None:
    from nodes.rotoscope.video_source import VIDEO_SOURCE, open_source
    from nodes.rotoscope.view_files import video_paths

    take = tmp_path / "shoot [take #2]" / "cam01 [A].avi"
    take.parent.mkdir()
    _avi(take, 5)
    assert open_source(str(take)).n_frames == 5
    assert video_paths(str(take)) == {"cam01 [A]": take}
    assert VIDEO_SOURCE.fingerprint({"file": str(take)})[1] == take.stat().st_size


def test_views_as_folders_of_pictures_and_a_glob_over_a_shoot_folder(tmp_path) -> None:
    from nodes.rotoscope.sync import open_views
    from nodes.rotoscope.view_files import video_paths

    shoot = tmp_path / "shoot"
    for cam in ("cam01", "cam02"):
        _pictures(shoot / cam, range(1001, 1011))
    (shoot / "notes.txt").write_text("cam02 ran at 50 fps")
    (shoot / "calib.toml").write_text("")
    assert video_paths(str(shoot)) == {"cam01": shoot / "cam01", "cam02": shoot / "cam02"}
    assert video_paths(str(shoot / "*")) == video_paths(str(shoot))
    # one view an image sequence beside the others' videos: the folder holds all three (it
    # took the videos alone, cam02 dropping out of the solve with only "rig camera 'cam02'
    # has no view" said), in the glob's order
    mixed = tmp_path / "mixed"
    _pictures(mixed / "cam02", range(1, 11))
    for cam in ("cam01", "cam03"):
        _avi(mixed / f"{cam}.avi", 5)
    assert video_paths(str(mixed)) == video_paths(str(mixed / "*")) == {
        "cam01": mixed / "cam01.avi", "cam02": mixed / "cam02", "cam03": mixed / "cam03.avi"}
    # the pictures' rate is a guess (warned as such), not a rate mismatch with the videos
    from nodes.rotoscope.detect_pose import footage_rates
    from nodes.rotoscope.video_source import open_source, warn_views

    opened = {n: open_source(str(q)) for n, q in video_paths(str(mixed)).items()}
    assert opened["cam02"].rate_guessed
    assert footage_rates(opened) == {"cam01": 24.0, "cam03": 24.0}
    # and what is said of it is the pairing with the videos, not a source_fps to set
    said_mixed = Ctx()
    warn_views(said_mixed, opened)
    (note,) = said_mixed.warnings
    assert note.startswith("view 'cam02' is a picture sequence, which carries no frame rate: "
                           "paired frame by frame with the videos (24 fps)")
    assert "source_fps" not in note
    _pictures(mixed / "cam01", range(1, 4))  # frames pulled from cam01.avi beside it
    with pytest.raises(NodeError, match="two views named 'cam01'"):
        video_paths(str(mixed))
    with pytest.raises(NodeError, match=r"no video matches .*\*\.toml \(1 files match, none"):
        video_paths(str(shoot / "*.toml"))
    ctx = Ctx()
    views = open_views(str(shoot), ctx)
    assert views["cam02"].n_frames == 10
    # said once for the shoot, naming its views (it was once per view)
    (said,) = ctx.warnings
    assert said.startswith("views 'cam01', 'cam02' are pictures, which carry no frame rate")


def test_a_damaged_frame_under_the_preview_is_drawn_without_footage_and_said(tmp_path):
    """The preview over footage meets the damaged frame the detector already skips: that
    frame is drawn on the plain background (the figure still there), the rest over the
    footage, and the node warns naming the file and the frame instead of failing."""
    from test_export_nodes import export_registry

    from nodegraph import Graph

    whole = _avi(tmp_path / "whole.avi", 30)
    data = bytearray(whole.read_bytes())
    starts = [i for i in range(len(data) - 1) if data[i] == 0xFF and data[i + 1] == 0xD8]
    data[starts[12] + 20:starts[12] + 220] = bytes(200)  # as in the detector's test above
    damaged = tmp_path / "front.avi"
    damaged.write_bytes(bytes(data))
    from nodes.rotoscope.camera_rig import NODE_TYPES as RIG
    from nodes.rotoscope.video_source import NODE_TYPES as FOOTAGE

    reg = export_registry()
    for nt in RIG + FOOTAGE:
        reg.add(nt)
    g = Graph(registry=reg, base_dir=tmp_path)
    g.out_dir = tmp_path / "out"
    g.add_node("test.clip", id="src", params={"frames": 24})
    g.add_node("rotoscope.video_source", id="footage", params={"file": str(damaged)})
    g.add_node("rotoscope.camera_rig", id="cams", params={"width": 64, "height": 48})
    g.add_node("output.preview", id="preview", params={
        "view": "source", "source_view": "front", "format": "png", "frames": "11-13",
        "width": 64, "height": 48})
    g.connect("src.clip", "preview.clip")
    g.connect("footage.video", "preview.video")
    g.connect("cams.rig", "preview.camera_rig")
    out = g.evaluate()
    files = out["preview"]["files"]
    assert len(files) == 3
    (warning,) = [w for w in g.warnings("preview") if "decode" in w]
    assert str(damaged) in warning and "frame 12 drawn without the footage" in warning


@pytest.mark.parametrize("name, mode", [("cam01.mts", "1"), ("cam01.ts", "0")])
def test_a_camcorder_transport_stream_reads_every_frame_in_any_order(tmp_path, name,
                                                                      mode) -> None:
    """AVCHD camcorders write MPEG transport streams (.mts, 192-byte packets), broadcast
    tools .ts (188): they seek by byte, not frame, so every seek failed as 'frame N could
    not be decoded ... truncated or damaged'. They are read in order instead (on from
    where the decoder is), and a views folder takes them."""
    import numpy as np

    from nodes.rotoscope.video_source import open_source
    from nodes.rotoscope.view_files import video_paths

    _avi(tmp_path / "grey.avi", 30)  # grey level 4 * frame
    out = tmp_path / "views" / name
    out.parent.mkdir()
    _ffmpeg("-i", str(tmp_path / "grey.avi"), "-c:v", "libx264", "-preset", "ultrafast",
            "-qp", "0", "-f", "mpegts", "-mpegts_m2ts_mode", mode, str(out))
    src = open_source(str(out))
    assert src.n_frames == 30
    for n in (3, 10, 25, 5, 29, 0, 1, 2, 12, 14):
        assert abs(float(np.mean(src.frame(n))) - 4 * n) < 1.5, n
    assert video_paths(str(out.parent)) == {"cam01": out}


def test_a_variable_rate_views_detections_are_cached_apart_and_offsets_are_checked(
        tmp_path) -> None:
    """Detections cached per frame of a variable-rate video before it was retimed are of
    other frames: the retimed file keys its cache apart. Manual offsets that are not
    {view: whole frames} are named (were 'no view a, b, c' for the text 'abc')."""
    import numpy as np

    from nodes.rotoscope.detect_pose import detect_view
    from nodes.rotoscope.pose_detector import FrameDetection, file_digest

    _avi(tmp_path / "cfr.avi", 30)
    vfr = tmp_path / "cam01.mp4"
    _ffmpeg("-i", str(tmp_path / "cfr.avi"), "-vf", "select='not(between(n,10,14))'",
            "-fps_mode", "passthrough", "-c:v", "libx264", "-preset", "ultrafast", str(vfr))

    class Reporting(Ctx):
        def report(self, *args) -> None:
            pass

    def detector():
        return lambda img: FrameDetection(np.zeros((33, 2)), np.ones(33))

    cache = tmp_path / "cache"
    detect_view(Reporting(), "cam01", vfr, list(range(30)), cache, detector, [0], 30)
    (made,) = cache.iterdir()
    assert made.name.startswith(file_digest(vfr) + "-constant-rate.")


def test_a_transport_streams_header_is_read_once_per_file_version(tmp_path, monkeypatch):
    """Every open of a view asked twice whether it is a transport stream or Matroska, each
    time reading its first bytes; now once per file version (a file rewritten in place is
    asked again)."""
    import builtins

    from nodes.rotoscope.video_source import open_source

    _avi(tmp_path / "grey.avi", 10)
    ts = tmp_path / "cam01.ts"
    _ffmpeg("-i", str(tmp_path / "grey.avi"), "-c:v", "libx264", "-preset", "ultrafast",
            "-f", "mpegts", str(ts))
    opened: list[str] = []
    real_open = builtins.open

    def counting(file, *args, **kwargs):
        if str(file) == str(ts):
            opened.append(str(file))
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", counting)
    for _ in range(3):
        assert open_source(str(ts)).n_frames == 10
    assert len(opened) == 1
    ts.write_bytes(ts.read_bytes() + bytes(188 * 2))  # another version of the file
    opened.clear()
    open_source(str(ts))
    assert len(opened) == 1  # read again: the file changed


def test_the_files_of_a_footage_are_one_answer_for_its_key_and_its_content_hash(tmp_path):
    """Which files make up a footage was decided three times (a view's key, the footage
    node's key, the detections' content hash), each its own way: a pattern's pictures
    were the folder's for one and no file at all for the hash."""
    from nodes.rotoscope.pose_detector import file_digest
    from nodes.rotoscope.video_source import VIDEO_SOURCE, footage_files, footage_identity

    _pictures(tmp_path / "cam01", range(1001, 1005))
    (tmp_path / "cam01" / "notes.txt").write_text("not a picture")
    folder, pattern = tmp_path / "cam01", tmp_path / "cam01" / "frame.####.png"
    files = footage_files(folder)
    assert [Path(f).name for f in files] == [f"frame.{n}.png" for n in range(1001, 1005)]
    assert footage_files(pattern) == footage_files(str(folder / "frame.*.png")) == files
    assert file_digest(pattern) == file_digest(folder)
    assert footage_identity(pattern) == footage_identity(folder)
    assert VIDEO_SOURCE.fingerprint({"file": str(pattern)}) == repr(footage_identity(folder))
    video = _avi(tmp_path / "one.avi", 3)
    assert footage_files(video) == [str(video)]


def test_damaged_frames_of_several_views_are_said_once_naming_each(tmp_path) -> None:
    """Each view warned of its own damaged frames, and again when the frames the sync
    shifted were detected: one warning now, naming every view, file and frame."""
    import numpy as np

    from nodes.rotoscope.detect_pose import detect_view, warn_damaged
    from nodes.rotoscope.pose_detector import DetectionCache, FrameDetection, detect_frames
    from nodes.rotoscope.video_source import open_source

    def damage(path: Path, frame: int) -> Path:
        data = bytearray(_avi(tmp_path / "whole.avi", 20).read_bytes())
        starts = [i for i in range(len(data) - 1) if data[i] == 0xFF and data[i + 1] == 0xD8]
        data[starts[frame] + 20:starts[frame] + 220] = bytes(200)
        path.write_bytes(bytes(data))
        return path

    paths = {"cam01": damage(tmp_path / "cam01.avi", 4),
             "cam02": damage(tmp_path / "cam02.avi", 7)}

    def detector():
        return lambda img: FrameDetection(np.zeros((33, 2)), np.ones(33))

    class Reporting(Ctx):
        def report(self, *args) -> None:
            pass

    ctx, damaged = Reporting(), {}
    for name, p in paths.items():
        for frames in (range(10), range(20)):  # the sync's second pass meets frame 4 again
            detect_view(ctx, name, p, list(frames), tmp_path / "cache", detector, [0], 40,
                        damaged)
    assert ctx.warnings == [] and damaged == {"cam01": {4}, "cam02": {7}}
    warn_damaged(ctx, damaged, paths)
    (said,) = ctx.warnings
    assert said.startswith("2 frame(s) of 2 views do not decode")
    assert f"view 'cam01' ({paths['cam01']}): frame 4" in said and "'cam02'" in said
    # detect_frames itself takes such a frame as no person, uncached, and says which
    bad: list[int] = []
    cache = DetectionCache(tmp_path / "c2", "cam01")
    got, ran = detect_frames(open_source(str(paths["cam01"])).frame, [3, 4, 5], cache,
                             detector, damaged=bad)
    assert bad == [4] and not got[4].found and got[3].found and ran == 2
    assert cache.get(4) is None and cache.get(3) is not None
