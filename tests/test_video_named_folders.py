"""A folder named like a video (`cam04.mp4/`: the video unpacked from an archive into a
folder of its name, a browser's download folder) was read as a picture folder: the view
source failed with "no image files match", and a glob `*.mp4` over the shoot took it as a
view named `cam04.mp4` that then failed to open. Now such a folder holding pictures is an
image sequence named by its stem (cam04), and one holding none is refused, naming what it
holds (the video inside it to give instead)."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from nodegraph import NodeError
from nodes.rotoscope.video_source import open_source
from nodes.rotoscope.view_files import video_paths

DEMO = Path(__file__).resolve().parents[1] / "graphs" / "data" / "real"


def _pictures(folder: Path, n: int) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        cv2.imwrite(str(folder / f"frame.{1001 + i}.png"), np.full((24, 32, 3), i, np.uint8))


def test_a_folder_named_like_a_video_holding_the_video_names_it(tmp_path) -> None:
    box = tmp_path / "cam04.mp4"
    box.mkdir()
    shutil.copy(DEMO / "cam04.mp4", box / "cam04.mp4")
    with pytest.raises(NodeError, match=r"cam04\.mp4: a folder named like a video, not a "
                       r"video file; it holds cam04\.mp4: give that file instead"):
        open_source(str(box))
    shutil.copy(DEMO / "cam01.mp4", tmp_path / "cam01.mp4")
    with pytest.raises(NodeError, match=r"^videos: .*cam04\.mp4: a folder named like a "
                       "video.*give that file instead"):
        video_paths(str(tmp_path / "*.mp4"))
    with pytest.raises(NodeError, match="a folder named like a video"):
        video_paths(str(tmp_path))  # the shoot folder: its videos and folders


def test_an_empty_folder_named_like_a_video_is_refused_clearly(tmp_path) -> None:
    (tmp_path / "cam02.MOV").mkdir()
    (tmp_path / "cam02.MOV" / "notes.txt").write_text("take 2")
    with pytest.raises(NodeError, match=r"a folder named like a video, not a video file "
                       r"\(it holds 1 other file\(s\) and no pictures"):
        open_source(str(tmp_path / "cam02.MOV"))
    (tmp_path / "plain").mkdir()
    with pytest.raises(NodeError, match=r"plain: a folder with no pictures"):
        open_source(str(tmp_path / "plain"))


def test_a_folder_of_pictures_named_like_a_video_is_that_views_pictures(tmp_path) -> None:
    _pictures(tmp_path / "cam03.mp4", 5)
    src = open_source(str(tmp_path / "cam03.mp4"), 25.0)
    assert (src.kind, src.n_frames, src.size) == ("sequence", 5, (32, 24))
    shutil.copy(DEMO / "cam01.mp4", tmp_path / "cam01.mp4")
    got = video_paths(str(tmp_path / "*.mp4"))
    assert got == {"cam01": tmp_path / "cam01.mp4", "cam03": tmp_path / "cam03.mp4"}
