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
