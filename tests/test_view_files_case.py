"""A glob in one letter case over files in the other (a phone's or a GoPro's `.MP4` under
the template's `*.mp4`) matches nothing on a case-sensitive file system: said with the
files that would match and the fix, not a bare "no video matches"."""

from __future__ import annotations

import pytest

from nodegraph import NodeError
from nodes.rotoscope.view_files import video_paths


def test_a_glob_in_the_other_letter_case_says_what_it_missed(tmp_path):
    shoot = tmp_path / "My Shoot"
    shoot.mkdir()
    for n in ("GX010001.MP4", "GX010002.MP4", "notes.TXT"):
        (shoot / n).write_bytes(b"")
    with pytest.raises(NodeError) as err:
        video_paths(str(shoot / "*.mp4"))
    said = str(err.value)
    assert said.startswith(f"videos: no video matches {shoot / '*.mp4'} (the pattern is "
                           "case-sensitive")
    assert "GX010001.MP4, GX010002.MP4" in said and "notes" not in said
    assert "give the folder itself" in said
    # the case that matches, or the folder, reads them
    assert list(video_paths(str(shoot / "*.MP4"))) == ["GX010001", "GX010002"]
    assert list(video_paths(str(shoot))) == ["GX010001", "GX010002"]
    # nothing in any case: the plain message
    with pytest.raises(NodeError, match=r"no video matches .*\*\.avi$"):
        video_paths(str(shoot / "*.avi"))


def test_a_list_of_videos_says_to_pick_the_views_by_a_glob(tmp_path):
    """A TD picking two of four cameras writes them as a list (in a shots CSV cell, in a
    --set): `videos` reads one glob, folder or file, so that is not found; the message
    says how to pick them, and the glob it suggests takes just those views."""
    for n in ("cam01.mp4", "cam02.mp4", "cam03.mp4"):
        (tmp_path / n).write_bytes(b"")
    listed = f"{tmp_path / 'cam01.mp4'},{tmp_path / 'cam02.mp4'}"
    with pytest.raises(NodeError, match=r"not a list: .* cam0\[12\]\.mp4") as err:
        video_paths(listed)
    assert str(err.value).startswith(f"videos: file not found: {listed} (")
    assert list(video_paths(str(tmp_path / "cam0[12].mp4"))) == ["cam01", "cam02"]
    # one missing file is not a list: the plain message
    with pytest.raises(NodeError, match=r"file not found: .*cam09\.mp4$"):
        video_paths(str(tmp_path / "cam09.mp4"))
