"""Node `rotoscope.fit_figure`: the skeleton scaled bone by bone to the actor.

A real person's proportions are not `humanoid17`'s. From the triangulated segments of every
keyframe, each link's length is measured; its robust value is the median over the clip
(left and right sides pooled, so the figure stays symmetric), and the spread is reported
as 1.4826 x MAD / median (a robust coefficient of variation). The shoulder and hip widths,
which are no links, come from the distance between the left and right arms' (legs') joint
ends. The fitted skeleton's bones have those lengths — each link's tip offset scaled along
its own direction, each width pair's lateral offsets scaled together — and it is held
fixed for the solve downstream (the constrained solve keeps bone lengths rigid).

Links seen in fewer than `min_keys` keyframes keep their length and are reported.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from nodegraph import Input, NodeError, NodeType, Output, Param
from nodes.anim.skeleton import Joint, Skeleton

MAD_TO_SIGMA = 1.4826


def mirror_name(name: str) -> str | None:
    """The other side's joint name (LeftArm <-> RightArm, lShldr <-> rShldr), or None."""
    for a, b in (("Left", "Right"), ("left", "right"), ("Right", "Left"), ("right", "left")):
        if a in name:
            return name.replace(a, b, 1)
    if len(name) > 1 and name[0] in "lr" and name[1].isupper():
        return ("r" if name[0] == "l" else "l") + name[1:]
    for a, b in ((".L", ".R"), (".R", ".L"), ("_l", "_r"), ("_r", "_l"), ("_L", "_R"),
                 ("_R", "_L")):
        if name.endswith(a):
            return name[: -len(a)] + b
    # a side letter between separators: Bip01 L UpperArm, J_Bip_L_UpperArm, L_Elbow
    m = re.search(r"(?:^|[ _:.|\-])([LlRr])[ _:.|\-]", name)
    if m:
        i = m.start(1)
        return name[:i] + {"L": "R", "R": "L", "l": "r", "r": "l"}[name[i]] + name[i + 1:]
    return None


def _robust(x: np.ndarray) -> tuple[float, float]:
    med = float(np.median(x))
    mad = float(np.median(np.abs(x - med)))
    return med, (100.0 * MAD_TO_SIGMA * mad / med if med > 0 else float("nan"))


def link_lengths(segs: Sequence[Any], links: Sequence[str]) -> dict[str, np.ndarray]:
    """Per link the lengths of its triangulated segments over the keyframes."""
    out: dict[str, list[float]] = {n: [] for n in links}
    for s in segs:
        for n, seg in s.segments.items():
            if n in out:
                out[n].append(float(np.linalg.norm(seg[1] - seg[0])))
    return {n: np.array(v) for n, v in out.items()}


def _width_pairs(skeleton: Skeleton) -> list[tuple[str, str]]:
    """Left/right joints hanging off one parent (shoulders off the chest, hips off the
    pelvis): the widths the fit measures."""
    pairs = []
    for j in skeleton.joints:
        other = mirror_name(j.name)
        if other and other in skeleton and j.name < other and j.parent >= 0 \
                and skeleton.joints[skeleton.index(other)].parent == j.parent \
                and j.name in skeleton.links:
            pairs.append((j.name, other))
    return pairs


def fit_lengths(skeleton: Skeleton, segs: Sequence[Any], min_keys: int = 5
                ) -> tuple[dict[str, float], dict[str, float], dict[str, Any]]:
    """(link -> fitted length m, width pair "A|B" -> fitted width m, report)."""
    lengths = link_lengths(segs, skeleton.links)
    rest = dict(zip(skeleton.links, np.linalg.norm(
        skeleton.tip_offsets[skeleton.link_indices], axis=1), strict=True))
    fitted, spread, kept = {}, {}, {}
    for n in skeleton.links:
        other = mirror_name(n)
        pool = lengths[n]
        if other in lengths:
            pool = np.concatenate([pool, lengths[other]])
        if len(pool) < min_keys:
            kept[n] = f"seen in {len(pool)} keyframes (< {min_keys}): rest length kept"
            continue
        fitted[n], spread[n] = _robust(pool)
    widths, wspread = {}, {}
    for a, b in _width_pairs(skeleton):
        d = [float(np.linalg.norm(s.segments[a][0] - s.segments[b][0])) for s in segs
             if a in s.segments and b in s.segments]
        if len(d) >= min_keys:
            widths[f"{a}|{b}"], wspread[f"{a}|{b}"] = _robust(np.array(d))
    # before the fit: each side's own spread (what the issue calls the bones' spread)
    raw = {n: _robust(v)[1] for n, v in lengths.items() if len(v) >= min_keys}
    report = {
        "fitted_m": {n: round(v, 4) for n, v in fitted.items()},
        "rest_m": {n: round(float(rest[n]), 4) for n in fitted},
        "scale": {n: round(fitted[n] / rest[n], 3) for n in fitted if rest[n] > 0},
        "spread_pct": {n: round(v, 2) for n, v in raw.items()},
        "bone_spread_pct": round(float(np.median(list(raw.values()))), 2) if raw else None,
        "widths_m": {k: round(v, 4) for k, v in widths.items()},
        "width_spread_pct": {k: round(v, 2) for k, v in wspread.items()},
        "kept_rest": kept,
    }
    return fitted, widths, report


def scaled_skeleton(skeleton: Skeleton, lengths: Mapping[str, float],
                    widths: Mapping[str, float]) -> Skeleton:
    """The skeleton with link i's tip offset (child offset or end site) rescaled to
    lengths[i], and each width pair's lateral (x) offsets scaled to widths[pair]."""
    joints: list[Joint] = list(skeleton.joints)
    tip_off = skeleton.tip_offsets
    for n, L in lengths.items():
        i = skeleton.index(n)
        rest = float(np.linalg.norm(tip_off[i]))
        if rest <= 1e-9:
            continue
        s = L / rest
        tip = skeleton.tip_index(i)
        if tip is not None:
            joints[tip] = dataclasses.replace(joints[tip], offset=tuple(
                float(v) * s for v in joints[tip].offset))
        elif joints[i].end_site is not None:
            joints[i] = dataclasses.replace(joints[i], end_site=tuple(
                float(v) * s for v in joints[i].end_site))
    for pair, W in widths.items():
        a, b = pair.split("|")
        ia, ib = skeleton.index(a), skeleton.index(b)
        oa, ob = np.array(joints[ia].offset), np.array(joints[ib].offset)
        rest_w = abs(oa[0] - ob[0])
        if rest_w <= 1e-9:
            continue
        # the joints' rest distance includes any non-lateral part; scale only x so that
        # the rest distance becomes W (when W is at least that part)
        other = np.linalg.norm((oa - ob)[1:])
        want_x = np.sqrt(max(W ** 2 - other ** 2, 0.0))
        s = want_x / rest_w
        joints[ia] = dataclasses.replace(joints[ia], offset=(oa[0] * s, oa[1], oa[2]))
        joints[ib] = dataclasses.replace(joints[ib], offset=(ob[0] * s, ob[1], ob[2]))
    return Skeleton(name=skeleton.name, joints=tuple(joints), unit_scale=skeleton.unit_scale)


# --- node ------------------------------------------------------------------

def _compute(ctx: Any, inputs: dict, params: dict) -> dict:
    sk = inputs["skeleton"]
    keyed = inputs["segments"]
    segs = [keyed[f] for f in sorted(keyed) if keyed[f] is not None]
    if segs and segs[0].units != "m":
        raise NodeError("fit_figure needs metric segments (a calibrated or perspective rig); "
                        f"these are in {segs[0].units}")
    lengths, widths, report = fit_lengths(sk, segs, int(params["min_keys"]))
    if not lengths:
        raise NodeError(f"no link was triangulated in {int(params['min_keys'])} keyframes or "
                        "more: nothing to fit the figure to")
    if not params["widths"]:
        widths = {}
    report["keyframes"] = len(segs)
    return {"skeleton": scaled_skeleton(sk, lengths, widths), "report": report}


FIT_FIGURE = NodeType(
    name="rotoscope.fit_figure", category="rotoscope",
    doc="Scale the skeleton bone by bone to the actor: each link's length is the median "
        "of its triangulated lengths over the clip (left and right pooled: symmetric), "
        "shoulder and hip widths likewise; reports fitted lengths and their spread. The "
        "fitted skeleton is held fixed by the solve downstream.",
    inputs=(Input("segments", "segments3d", doc="triangulated keyframes (metres)"),
            Input("skeleton", "skeleton")),
    outputs=(Output("skeleton", "skeleton", doc="the figure with the actor's bones"),
             Output("report", "report", doc="fitted lengths, spread, what was kept")),
    params=(Param("min_keys", "int", 5, min=1, max=100000,
                  doc="a link seen in fewer keyframes keeps its length"),
            Param("widths", "bool", True, doc="fit shoulder and hip widths too")),
    compute=_compute,
)


NODE_TYPES = [FIT_FIGURE]
