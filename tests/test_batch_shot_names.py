"""Shot names that name no folder a farm can share: a name Windows reserves for a device
(`CON`, `aux.take1`: its folder cannot be opened from the Windows machines reading a
shared output folder), one ending in '.' (Windows drops it: `take1.` is `take1` there),
one too long for its staging folder (the OS's "File name too long" once the shot ran).
They were taken; each is refused now when the shots are read, naming the row."""

from __future__ import annotations

import tempfile

import pytest
from shots_csv import write_shots

from nodegraph.batch.shots import MAX_SHOT_NAME, ShotsError, read_shots


@pytest.mark.parametrize("name, said", [
    ("CON", "Windows reserves for a device"), ("aux.take1", "Windows reserves"),
    ("Lpt1", "Windows reserves"), ("take1.", "ends in '.', which Windows drops"),
    ("s" * (MAX_SHOT_NAME + 1), f"bytes long; at most {MAX_SHOT_NAME} fit")])
def test_a_shot_name_no_shared_folder_can_hold_is_refused_naming_the_row(tmp_path, name,
                                                                         said):
    shots = write_shots(tmp_path / "shots.csv", {"ok": {}, name: {}})
    with pytest.raises(ShotsError, match=r"shots\.csv:3: shot name .*" + said):
        read_shots(shots)


def test_names_like_a_device_or_at_the_limit_are_plain(tmp_path):
    longest = "s" * MAX_SHOT_NAME
    shots = write_shots(tmp_path / "shots.csv", {"console": {}, "con_take1": {},
                                                 "take.1": {}, longest: {}})
    assert [s.name for s in read_shots(shots)] == ["console", "con_take1", "take.1", longest]
    # the staging and old folders a shot is published through fit beside it
    for prefix in (f".{longest}.partial-", f".{longest}.old-"):
        assert tempfile.mkdtemp(prefix=prefix, dir=tmp_path)
    (tmp_path / longest).mkdir()
