"""An MP4 or MOV with no video track (a phone's audio recording, an audio export named
.mp4, the sound of a take saved beside its video) was "OpenCV cannot decode this file as
video", as a damaged file is. Its index says what it holds: said, with what to give."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from nodegraph import NodeError
from nodes.rotoscope.video_source import mp4_tracks, open_source

DEMO = Path(__file__).resolve().parents[1] / "graphs" / "data" / "real"
pytestmark = pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="needs ffmpeg")


def _ffmpeg(*args: str) -> None:
    subprocess.run(["ffmpeg", "-y", "-loglevel", "error", *args], check=True)


@pytest.mark.parametrize("suffix", [".mp4", ".mov"])
def test_a_file_of_sound_alone_is_named_for_what_it_holds(tmp_path, suffix) -> None:
    p = tmp_path / f"cam04{suffix}"
    _ffmpeg("-f", "lavfi", "-i", "sine=frequency=440:duration=1", "-c:a", "aac", str(p))
    assert mp4_tracks(str(p)) == ["soun"]
    with pytest.raises(NodeError, match=r"cam04\.(mp4|mov): OpenCV cannot decode this file as "
                       r"video: it holds no video track \(its tracks: audio\); give the "
                       "camera's video file"):
        open_source(str(p))


def test_a_video_with_its_sound_reads_as_before(tmp_path) -> None:
    p = tmp_path / "cam04.mp4"
    _ffmpeg("-i", str(DEMO / "cam04.mp4"), "-f", "lavfi", "-i", "sine=duration=1",
            "-map", "0:v", "-map", "1:a", "-c:v", "copy", "-c:a", "aac", "-shortest", str(p))
    assert sorted(mp4_tracks(str(p))) == ["soun", "vide"]
    assert open_source(str(p)).size == (1088, 1920)
    assert mp4_tracks(str(DEMO / "LICENSE")) is None
