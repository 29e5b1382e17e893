"""Foot contacts in captured motion: heel strike to toe-off, from how the foot moves.

Captured feet never sit exactly at a height (markers ride above the skin, floors are not
at zero, the take drifts), so a height threshold finds few contacts. What does not
mislead is speed over the floor: a foot that is down barely moves, a swinging foot moves
at two to three times the walking speed. A foot is down while its heel (the ankle) OR its
toe (the tips of the links below the ankle) moves slower than `SLOW` times the body's
typical speed over the floor (at least `MIN_SPEED` m/s) — the heel arrives first (heel
strike), the foot rolls onto the toe, and contact ends when the toe leaves (toe-off).
Toe-off is then moved back to where the toe's final rise in speed began (down to `LIFT`
times the threshold). Speeds are smoothed over `SMOOTH_S` seconds; gaps shorter than
`GAP_S` are closed and contacts shorter than `MIN_S` dropped (at the clip's end, where a
stride may be cut, three frames do).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.ndimage import uniform_filter1d

from .motion import Clip, forward_kinematics

SLOW = 0.6
MIN_SPEED = 0.25  # m/s: the threshold never drops below this (a figure standing still)
SMOOTH_S = 0.075
GAP_S = 0.05
MIN_S = 0.1
LIFT = 0.5  # toe-off: the toe's rise in speed is followed back to this share of the threshold


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1, strict=True))


def _planar_speed(points: np.ndarray, fps: float, window: int) -> np.ndarray:
    v = np.linalg.norm(np.gradient(points[..., [0, 2]], axis=0), axis=-1) * fps
    return uniform_filter1d(v, max(window, 1), axis=0, mode="nearest")


def _toe_points(clip: Clip, foot: int, tips: np.ndarray) -> np.ndarray:
    """(F, 3) the foot's lowest-at-rest link tip below the ankle (the toe)."""
    sk = clip.skeleton
    sub, stack = [], [foot]
    while stack:
        j = stack.pop()
        sub.append(j)
        stack.extend(sk.child_lists[j])
    links = [j for j in sub if np.linalg.norm(sk.tip_offsets[j]) > 1e-9] or [foot]
    far = max(links, key=lambda j: float(np.linalg.norm(sk.rest_tips[j] - sk.rest_positions[foot])))
    return tips[:, far]


def contact_runs(clip: Clip, feet: Sequence[str]) -> dict[str, list[tuple[int, int]]]:
    """foot -> inclusive (heel strike, toe-off) frame ranges of each contact."""
    sk = clip.skeleton
    pos, tips = forward_kinematics(sk, clip.root, clip.quats, with_tips=True)
    window = int(round(SMOOTH_S * clip.fps))
    body = _planar_speed(pos[:, 0], clip.fps, window)
    threshold = max(SLOW * float(np.median(body)), MIN_SPEED)
    gap, shortest = int(round(GAP_S * clip.fps)), max(int(round(MIN_S * clip.fps)), 1)
    out: dict[str, list[tuple[int, int]]] = {}
    for name in feet:
        f = sk.index(name)
        heel = _planar_speed(pos[:, f], clip.fps, window)
        toe = _planar_speed(_toe_points(clip, f, tips), clip.fps, window)
        down = (heel < threshold) | (toe < threshold)
        for a, b in _runs(~down):  # close short gaps inside a contact
            if a > 0 and b < len(down) - 1 and b - a + 1 <= gap:
                down[a:b + 1] = True
        runs = []
        last = len(down) - 1
        for a, b in _runs(down):
            if b - a + 1 < (3 if b == last else shortest):  # the clip may end mid-stride
                continue
            while b > a and toe[b - 1] < toe[b] and toe[b] > LIFT * threshold:
                b -= 1  # toe-off: where the toe's final rise in speed began
            runs.append((int(a), int(b)))
        out[name] = runs
    return out


def footfalls(clip: Clip, feet: Sequence[str]) -> dict[str, list[int]]:
    """foot -> heel-strike frames (starts of contacts; a contact already going at frame 0
    is not a footfall)."""
    return {n: [a for a, _ in runs if a > 0] for n, runs in contact_runs(clip, feet).items()}
