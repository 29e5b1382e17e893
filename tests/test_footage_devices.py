"""Footage paths that name no file: a device or a pipe (a symlink a user's script left,
`cam04.mp4 -> /dev/zero`) was "the file is empty (zero frames)"; a pipe handed to the
decoder would block for a writer."""

from __future__ import annotations

import os

import pytest

from nodes.rotoscope.video_source import FootageError, open_source


def test_a_device_or_a_pipe_is_no_footage(tmp_path):
    (tmp_path / "cam04.mp4").symlink_to("/dev/zero")
    os.mkfifo(tmp_path / "cam05.mp4")
    for name in ("cam04.mp4", "cam05.mp4"):
        with pytest.raises(FootageError, match="not a regular file"):
            open_source(str(tmp_path / name))
    (tmp_path / "cam06.mp4").write_bytes(b"")
    with pytest.raises(FootageError, match="the file is empty"):
        open_source(str(tmp_path / "cam06.mp4"))
