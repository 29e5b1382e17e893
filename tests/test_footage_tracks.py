"""An MP4, MOV, MKV or WebM with no video track (a phone's audio recording, an audio
export named .mp4 or .webm, the sound of a take saved beside its video) was "OpenCV cannot
decode this file as video", as a damaged file is. Its index (MP4's moov, Matroska's Tracks
element) says what it holds: said, with what to give."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from nodegraph import NodeError
from nodes.rotoscope.media_tracks import held_tracks, mkv_tracks, mp4_tracks
from nodes.rotoscope.video_source import open_source

DEMO = Path(__file__).resolve().parents[1] / "graphs" / "data" / "real"
pytestmark = pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="needs ffmpeg")


def _ffmpeg(*args: str) -> None:
    subprocess.run(["ffmpeg", "-y", "-loglevel", "error", *args], check=True)


@pytest.mark.parametrize("suffix, codec, pipe", [
    (".mp4", "aac", False), (".mov", "aac", False), (".mkv", "aac", False),
    (".webm", "libopus", False), (".webm", "libopus", True)])
def test_a_file_of_sound_alone_is_named_for_what_it_holds(tmp_path, suffix, codec,
                                                          pipe) -> None:
    # piped: written to a pipe, as a live stream is, a Matroska segment's size is "unknown"
    p = tmp_path / f"cam04{suffix}"
    form = {".mp4": "mp4", ".mov": "mov", ".mkv": "matroska", ".webm": "webm"}[suffix]
    args = ["-f", "lavfi", "-i", "sine=duration=1", "-c:a", codec, "-f", form]
    if pipe:
        with open(p, "wb") as out:
            subprocess.run(["ffmpeg", "-loglevel", "error", *args, "pipe:1"], stdout=out,
                           check=True)
        assert p.read_bytes()[40:48] == b"\x01" + b"\xff" * 7  # the segment: unknown size
    else:
        _ffmpeg(*args, str(p))
    assert held_tracks(str(p)) == ["audio"]
    assert (mp4_tracks(str(p)) == ["soun"]) == (form in ("mp4", "mov"))
    assert (mkv_tracks(str(p)) == [2]) == (form in ("matroska", "webm"))
    with pytest.raises(NodeError, match=r"cam04\.(mp4|mov|mkv|webm): OpenCV cannot decode this "
                       r"file as video: it holds no video track \(its tracks: audio\); give "
                       "the camera's video file"):
        open_source(str(p))


def test_a_video_with_its_sound_reads_as_before(tmp_path) -> None:
    p = tmp_path / "cam04.mp4"
    _ffmpeg("-i", str(DEMO / "cam04.mp4"), "-f", "lavfi", "-i", "sine=duration=1",
            "-map", "0:v", "-map", "1:a", "-c:v", "copy", "-c:a", "aac", "-shortest", str(p))
    assert sorted(mp4_tracks(str(p))) == ["soun", "vide"]
    assert open_source(str(p)).size == (1088, 1920)
    assert mp4_tracks(str(DEMO / "LICENSE")) is None


def test_a_matroska_video_with_sound_lists_both_and_reads(tmp_path) -> None:
    p = tmp_path / "cam04.mkv"
    _ffmpeg("-i", str(DEMO / "cam04.mp4"), "-f", "lavfi", "-i", "sine=duration=1",
            "-map", "0:v", "-map", "1:a", "-c:v", "copy", "-c:a", "aac", "-shortest", str(p))
    assert held_tracks(str(p)) == ["video", "audio"]
    assert open_source(str(p)).size == (1088, 1920)
    assert held_tracks(str(DEMO / "LICENSE")) is None
    assert mkv_tracks(str(DEMO / "cam04.mp4")) is None
