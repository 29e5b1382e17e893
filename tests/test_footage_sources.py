"""Video source: every source kind, cache hits, each bad-input error, node errors."""

import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from nodegraph import Graph
from nodes.rotoscope.video_source import FootageError, open_capture, open_source

DATA = Path(__file__).resolve().parents[1] / "graphs" / "data"


def _frames(n=5):
    return [np.full((48, 64, 3), 20 * i, np.uint8) for i in range(n)]


def test_video_file_random_access_and_cache():
    src = open_source(str(DATA / "walk_front.mp4"), cache_frames=4)
    assert (src.kind, src.n_frames, src.size, src.fps) == ("video", 60, (640, 360), 24.0)
    a = src.frame(30)
    assert src.frame(30) is a and src.hits == 1  # by reference, from the cache
    assert not a.flags.writeable
    seq = [src.frame(i) for i in range(5)]
    assert len(src._cache) == 4  # bounded
    again = src.frame(2)
    assert np.array_equal(again, seq[2])
    back = src.frame(30)  # evicted: decoded again after a seek, same picture
    assert np.abs(back.astype(int) - a.astype(int)).max() <= 2


def test_image_sequence_folder_pattern_and_glob(tmp_path):
    for i, f in enumerate(_frames()):
        cv2.imwrite(str(tmp_path / f"frame_{i + 1:04d}.png"), f)
    for path in (str(tmp_path), str(tmp_path / "frame_%04d.png"), str(tmp_path / "frame_*.png")):
        src = open_source(path)
        assert (src.kind, src.n_frames, src.size) == ("sequence", 5, (64, 48))
        assert src.frame(3)[0, 0, 0] == 60


def test_still_image_is_one_frame():
    src = open_source(str(DATA / "walk_drawings.png"))
    assert (src.kind, src.n_frames, src.size) == ("still", 1, (1200, 420))
    with pytest.raises(FootageError, match="out of range"):
        src.frame(1)


def test_content_key_is_file_identity(tmp_path):
    p = tmp_path / "a.png"
    cv2.imwrite(str(p), _frames(1)[0])
    k1 = open_source(str(p)).content_key()
    assert open_source(str(p)).content_key() == k1
    cv2.imwrite(str(p), _frames(3)[2])
    assert open_source(str(p)).content_key() != k1


def _file(d, name, data):
    (d / name).write_bytes(data)
    return str(d / name)


@pytest.mark.parametrize("make,match", [
    (lambda d: str(d / "missing.mp4"), "not found"),
    (lambda d: _file(d, "empty.mp4", b""), "empty"),
    (lambda d: _file(d, "junk.mp4", b"not a video" * 50), "cannot decode"),
    (lambda d: _file(d, "bad.png", b"xx"), "cannot decode"),
    (lambda d: str(d / "none_*.png"), "no image files"),
])
def test_bad_inputs_raise_clear_errors(tmp_path, make, match):
    with pytest.raises(FootageError, match=match):
        open_source(make(tmp_path))


def test_node_reports_error_on_the_node(tmp_path):
    g = Graph()
    n = g.add_node("rotoscope.video_source", params={"file": str(tmp_path / "nope.mp4")})
    with pytest.raises(Exception, match="not found"):
        g.evaluate(f"{n}.video")
    g.set_param(n, "file", str(DATA / "walk_side.mp4"))
    assert g.evaluate(f"{n}.info")["frames"] == 63


def test_where_opencv_runs_on_one_thread_ffmpeg_decodes_on_one_too():
    """A farm's workers run OpenCV on one thread (nodegraph.batch.preload); FFmpeg's own
    decode threads then follow: the same frames, decoded on the caller's thread."""
    path = str(DATA / "walk_front.mp4")
    before = cv2.getNumThreads()

    def frames() -> list[bytes]:
        cap = open_capture(path)
        out = []
        while (got := cap.read())[0]:
            out.append(got[1].tobytes())
        return out

    try:
        cv2.setNumThreads(1)
        assert open_capture(path).get(cv2.CAP_PROP_N_THREADS) == 1
        one = frames()
        assert not open_capture(str(DATA / "no such.mp4")).isOpened()
        cv2.setNumThreads(max(2, before))
        if (os.cpu_count() or 1) > 1:  # FFmpeg's own choice: a thread per core
            assert open_capture(path).get(cv2.CAP_PROP_N_THREADS) != 1
        assert frames() == one and len(one) > 10
    finally:
        cv2.setNumThreads(before)
