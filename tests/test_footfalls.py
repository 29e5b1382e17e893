"""Footfalls on the shared CMU walks: every heel strike and toe-off, against frames read
by hand off plots of the feet's heights and speeds over the floor (ankle and toe,
smoothed over 9 frames; read at 10-frame gridlines, so to within a few frames).

Read by hand (not by the detector), per foot: heel strikes = where the foot's speed
drops from the swing to the stance level; toe-offs = where the toe's speed starts its
rise into the swing. walk_02_01 starts with a T-pose that blends into the walk by frame
~9 (its first left contact is already going) and ends with small shuffles of the left
foot (frames 290-344), which were not read as footfalls."""

from __future__ import annotations

import warnings

import pytest
from mocap_walks import CLIPS, MOCAP

from nodes.anim.bvh import read_bvh
from nodes.anim.contacts import contact_runs
from nodes.editing.footprints import find_footprints

BY_HAND = {
    "walk_05_01": {
        "LeftFoot": {"strikes": [110, 248, 392, 540], "toe_offs": [45, 187, 327, 471]},
        "RightFoot": {"strikes": [40, 180, 320, 465], "toe_offs": [121, 264, 403]},
    },
    "walk_02_01": {
        "lFoot": {"strikes": [138, 268], "toe_offs": [80, 213]},
        "rFoot": {"strikes": [75, 205, 338], "toe_offs": [146, 280]},
    },
}
TOL = 10  # frames at 120 fps (83 ms)
BLEND = {"walk_02_01": 10}  # frames 0-9 blend from the T-pose: no step starts there


def _clip(name: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_bvh(MOCAP / f"{name}.bvh", scale=CLIPS[name])[1]


def score(name: str) -> tuple[int, int, int]:
    """(footfalls found, footfalls expected, detected strikes not read by hand)."""
    clip = _clip(name)
    runs = contact_runs(clip, list(BY_HAND[name]))
    found = expected = extra = 0
    for foot, want in BY_HAND[name].items():
        starts = [a for a, _ in runs[foot] if a > BLEND.get(name, 0)]
        ends = [b for _, b in runs[foot] if b < clip.n_frames - 1]
        for s in want["strikes"]:
            expected += 1
            found += any(abs(s - a) <= TOL for a in starts)
        for t in want["toe_offs"]:
            assert any(abs(t - b) <= TOL for b in ends), (name, foot, "toe-off", t, ends)
        extra += sum(all(abs(a - s) > TOL for s in want["strikes"]) for a in starts)
    return found, expected, extra


@pytest.mark.parametrize("name", list(BY_HAND))
def test_every_footfall_heel_strike_to_toe_off(name) -> None:
    found, expected, extra = score(name)
    assert found == expected
    assert extra <= 1  # walk_02_01's end shuffle may count as a step


def test_footprints_node_function_uses_motion_contacts() -> None:
    clip = _clip("walk_02_01")
    by_height = find_footprints(clip, feet=("lFoot", "rFoot"))
    by_motion = find_footprints(clip, feet=("lFoot", "rFoot"), contact="motion")
    strikes = sum(len(v["strikes"]) for v in BY_HAND["walk_02_01"].values())
    assert len(by_motion.prints) >= strikes + 1 > len(by_height.prints)
