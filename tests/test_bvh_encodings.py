"""BVH files as Windows tools and other locales leave them: UTF-16 with its byte-order mark
(PowerShell's `>` and .NET writers; "not a BVH file (it does not start with 'HIERARCHY')"),
decimal commas from a locale that writes them ("expected a number (OFFSET x), found
'0,0000000'"), and a second ROOT (a prop beside the figure), which is named for what it is."""

from __future__ import annotations

import numpy as np
import pytest
from skeleton_files import rest_bvh

from nodes.anim.bvh import BvhError, read_bvh_data
from nodes.anim.skeleton import humanoid17
from nodes.rotoscope.skeleton import sniff_kind


def _moving() -> str:
    """humanoid17 as a BVH with three frames of motion that is not all zeros."""
    text = rest_bvh(humanoid17(), frames=3)
    head, motion = text.split("MOTION")
    rows = motion.strip().split("\n")
    frames = [" ".join(f"{0.5 * i + 0.25 * k:.4f}" for k, _ in enumerate(r.split()))
              for i, r in enumerate(rows[2:])]
    return head + "MOTION\n" + "\n".join(rows[:2] + frames) + "\n"


@pytest.fixture
def plain(tmp_path):
    p = tmp_path / "plain.bvh"
    p.write_text(_moving())
    return read_bvh_data(p, scale="auto")


def _same(a, b) -> None:
    assert a.skeleton.names == b.skeleton.names
    assert np.allclose(a.skeleton.offsets, b.skeleton.offsets)
    assert np.allclose(a.clip.root, b.clip.root) and np.any(a.clip.channels)
    assert np.allclose(a.clip.channels, b.clip.channels)
    assert a.frame_time == b.frame_time


@pytest.mark.parametrize("encoding", ["utf-16", "utf-16-be"])
def test_a_utf16_bvh_reads_as_the_utf8_one(tmp_path, plain, encoding) -> None:
    p = tmp_path / "walk.bvh"
    text = _moving().replace("\n", "\r\n")
    p.write_bytes(("\ufeff" + text).encode(encoding) if encoding.endswith("be")
                  else text.encode(encoding))
    _same(read_bvh_data(p, scale="auto"), plain)
    assert sniff_kind(str(p)) == "bvh"  # named as BVH when given as source gltf


def test_decimal_commas_read_as_points_with_a_note(tmp_path, plain) -> None:
    p = tmp_path / "walk.bvh"
    p.write_text(_moving().replace(".", ","))
    got = read_bvh_data(p, scale="auto")
    _same(got, plain)
    assert "decimal commas" in got.warnings[0]
    assert not any("decimal" in w for w in plain.warnings)


def test_a_second_root_is_named_for_what_it_is(tmp_path) -> None:
    head, motion = _moving().split("MOTION")
    prop = "ROOT Sword\n{\n\tOFFSET 0 0 0\n\tCHANNELS 3 Zrotation Xrotation Yrotation\n" \
           "\tEnd Site\n\t{\n\t\tOFFSET 0 90 0\n\t}\n}\n"
    p = tmp_path / "duel.bvh"
    p.write_text(head + prop + "MOTION" + motion)
    with pytest.raises(BvhError, match="a second ROOT: the file holds more than one skeleton"
                       r".*export the figure alone"):
        read_bvh_data(p)
