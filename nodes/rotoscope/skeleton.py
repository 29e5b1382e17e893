"""Skeleton sources — node `rotoscope.skeleton`: the default humanoid or a BVH hierarchy.

An imported skeleton is first turned into rotograph's frame (Y-up metres, facing +Z; the
file's up axis and unit are read off the rest pose unless given, see nodes.anim.skeleton_frame),
then mapped onto what an animator can trace:
- a link's tip is the child continuing the limb (`nodes.anim.skeleton.limb_tips`), or the
  one the `tips` param names;
- a joint whose bone to its tip has zero length is not a link (Skeleton.links skips it);
- joints the `exclude` param names (or matches) are not traced;
- in a file that carries motion (several frames, some joint's channels change), a joint
  with no motion (every rotation channel constant) is not traced: it stays at its rest
  rotation. A constant non-zero rotation on a leaf is frozen into its end site so the
  figure keeps the file's shape; on an inner joint it is dropped and reported. A rest
  skeleton (no motion, one frame, all channels constant) traces every joint with a bone;
- near-vertical upward links (within 30° of +Y at rest: pelvis, spine, neck, head) take a
  hand-entered twist, as in the thesis.
"""

from __future__ import annotations

import dataclasses
import fnmatch
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from nodegraph import NodeError, NodeType, Output, Param, file_identity
from nodes.anim.motion import Clip
from nodes.anim.skeleton import Skeleton, humanoid17
from nodes.anim.skeleton_frame import UP_CHOICES

MOTION_TOL_DEG = 1e-3  # peak-to-peak below this is "no motion"
# a file "carries motion" when at least this many of its bones move, and this share of
# them: mocap moves the whole body (CMU 24 of 30, Daz 17 of 43); a rig exported with a
# test pose or a few keys (Blender: one bone of 158) is a rest skeleton with every bone
MIN_MOVING_BONES = 8
MIN_MOVING_SHARE = 0.1
TWIST_CONE_DEG = 30.0  # links this close to straight up take a hand-entered twist


def moving_bones(clip: Clip | None) -> tuple[list[str], int]:
    """(names of the joints with a bone whose rotation channels vary, joints with a bone)."""
    if clip is None or clip.n_frames < 2 or len(clip.skeleton) < 2:
        return [], 0
    sk = clip.skeleton
    bone = np.linalg.norm(sk.tip_offsets, axis=1) > 1e-9
    moves = np.ptp(clip.channels, axis=0).max(axis=1) >= MOTION_TOL_DEG
    return [sk.names[i] for i in np.flatnonzero(bone & moves)], int(bone.sum())


def carries_motion(clip: Clip | None) -> bool:
    """Whether a file's clip is motion to take joints' stillness from: more than one frame
    and at least MIN_MOVING_BONES bones moving, MIN_MOVING_SHARE of them. A rest skeleton
    (no motion, one frame, all channels constant, or a few bones keyed) does not, and then
    every joint with a bone is traced."""
    moving, bones = moving_bones(clip)
    return len(moving) >= max(MIN_MOVING_BONES, MIN_MOVING_SHARE * bones)


def _patterns(exclude: str | Sequence[str]) -> list[str]:
    if isinstance(exclude, str):
        return [p for p in exclude.replace(",", " ").split() if p]
    return [str(p) for p in exclude]


def with_tips(skeleton: Skeleton, tips: Mapping[str, str]) -> Skeleton:
    """The skeleton with per-link tip overrides {joint: child joint}."""
    if not tips:
        return skeleton
    joints = list(skeleton.joints)
    for name, child in tips.items():
        if name not in skeleton:
            raise ValueError(f"tips: the skeleton has no joint {name!r}")
        i = skeleton.index(name)
        kids = {skeleton.joints[c].name: c for c in skeleton.child_lists[i]}
        if child not in kids:
            raise ValueError(f"tips: {child!r} is not a child of {name!r} "
                             f"(children: {', '.join(kids) or 'none'})")
        if np.linalg.norm(skeleton.offsets[kids[child]]) < 1e-12:
            raise ValueError(f"tips: {child!r} starts where {name!r} does (zero-length link)")
        joints[i] = dataclasses.replace(joints[i], tip=kids[child])
    return Skeleton(name=skeleton.name, joints=tuple(joints), unit_scale=skeleton.unit_scale)


def link_map(skeleton: Skeleton) -> dict[str, str]:
    """Traced link -> what its tip is (a child joint's name, or "end site")."""
    out = {}
    for i in skeleton.link_indices:
        t = skeleton.joints[i].tip
        out[skeleton.joints[i].name] = skeleton.joints[t].name if t is not None else "end site"
    return out


def traceable_mapping(skeleton: Skeleton, clip: Clip | None = None,
                      exclude: str | Sequence[str] = ()
                      ) -> tuple[Skeleton, Clip | None, dict[str, Any]]:
    """Mark untraceable joints; returns the mapped skeleton, the clip re-expressed on it
    (frozen joints at rest) and a report {traced, not_traced: {joint: reason}, twist_links,
    link_map, motion}. `exclude`: joint names or fnmatch patterns not to trace."""
    reasons: dict[str, str] = {}
    frozen: dict[int, np.ndarray] = {}
    joints = list(skeleton.joints)
    lengths = np.linalg.norm(skeleton.tip_offsets, axis=1)
    has_children = {j.parent for j in joints}
    moving = carries_motion(clip)
    pats = _patterns(exclude)
    for i, j in enumerate(joints):
        if lengths[i] < 1e-9:
            reasons[j.name] = "zero-length bone"
        if pats and any(fnmatch.fnmatchcase(j.name, p) for p in pats):
            reasons.setdefault(j.name, "excluded by the 'exclude' param")
        if not moving:
            continue
        ch = clip.channels[:, i]
        if np.ptp(ch, axis=0).max() < MOTION_TOL_DEG:
            reasons.setdefault(j.name, "no motion in the file")
            const = ch[0]
            if np.abs(const).max() > MOTION_TOL_DEG:
                if i in has_children:
                    reasons[j.name] += f" (constant rotation {np.round(const, 2).tolist()} dropped)"
                else:
                    frozen[i] = const
    for i, j in enumerate(joints):
        kw: dict[str, Any] = {}
        if j.name in reasons:
            kw["traceable"] = False
        if i in frozen and j.end_site is not None:
            r = Rotation.from_euler(j.order, frozen[i], degrees=True)
            kw["end_site"] = tuple(float(v) for v in r.apply(j.end_site))
        if lengths[i] > 1e-9 and j.name not in reasons:
            up = skeleton.tip_offsets[i][1] / lengths[i]
            kw["twist_link"] = bool(up > np.cos(np.deg2rad(TWIST_CONE_DEG))) or j.twist_link
        joints[i] = dataclasses.replace(j, **kw) if kw else j
    mapped = Skeleton(name=skeleton.name, joints=tuple(joints), unit_scale=skeleton.unit_scale)
    new_clip = None
    if clip is not None:
        channels = clip.channels.copy()
        for i in frozen:
            channels[:, i] = 0.0
        new_clip = Clip(mapped, clip.fps, clip.root, channels)
    if clip is None:
        motion = "none (built-in figure)"
    elif moving:
        motion = (f"carries motion ({clip.n_frames} frames): joints whose channels never "
                  "change are not traced")
    else:
        few, bones = moving_bones(clip)
        motion = (f"rest skeleton ({clip.n_frames} frame(s), no joint moves): every joint "
                  "with a bone is traced") if not few else (
            f"rest skeleton: only {len(few)} of {bones} bones move ({_listed(few)}), too few "
            "for motion capture: every joint with a bone is traced")
    report = {"skeleton": mapped.name, "joints": len(mapped), "traced": mapped.links,
              "not_traced": reasons, "motion": motion, "link_map": link_map(mapped),
              "twist_links": [j.name for j in mapped.joints if j.twist_link and j.traceable]}
    return mapped, new_clip, report


SOURCES = ("humanoid17", "bvh", "gltf")


def load_skeleton(source: str, file: str = "", scale: float = 0.0, up: str = "auto",
                  exclude: str | Sequence[str] = (), tips: Mapping[str, str] | None = None
                  ) -> tuple[Skeleton, dict[str, Any]]:
    """`source` "humanoid17" or "bvh" (with `file`; `scale` metres per unit, 0 = read
    off the rest height; `up` the file's up axis, "auto" = read off the rest pose)."""
    if source == "humanoid17":
        sk, _, report = traceable_mapping(with_tips(humanoid17(), tips or {}),
                                          exclude=exclude)
        return sk, report
    if source == "gltf":
        from nodes.anim.gltf_rig import read_gltf_rig

        rig = read_gltf_rig(file)
        sk, _, report = traceable_mapping(with_tips(rig.skeleton, tips or {}), exclude=exclude)
        report["gltf"] = rig.report
        report["file_notes"] = list(rig.report.get("notes", []))
        report["unit"] = {"metres_per_unit": 1.0, "name": "m (glTF)", "detected": False,
                          "height_m": round(sk.height(), 4)}
        return sk, report
    from nodes.anim.bvh import read_bvh_data

    data = read_bvh_data(file, scale=scale or "auto", up=up, need_motion=False)
    sk = with_tips(data.skeleton, tips or {})
    mapped, _, report = traceable_mapping(sk, data.clip.replace(skeleton=sk), exclude)
    report["up"] = {"file_axis": data.up, "detected": up.lower() == "auto",
                    "file_facing": data.facing, "converted_to": "Y-up, facing +Z"}
    report["unit"] = {"metres_per_unit": data.scale,
                      "name": data.unit or "given by the 'scale' param",
                      "detected": not scale, "height_m": round(mapped.height(), 4)}
    report["file_notes"] = list(data.warnings)
    if report["motion"].startswith("rest skeleton: only"):
        report["file_notes"].append(report["motion"])
    return mapped, report


# --- node ------------------------------------------------------------------

def _compute(ctx: Any, inputs: dict, params: dict) -> dict:
    if params["source"] != "humanoid17" and not params["file"]:
        raise NodeError(f"source {params['source']!r} needs a file")
    if params["source"] == "humanoid17" and params["file"]:
        # the user's own rig named but not chosen: say so, not a silent built-in figure
        kind = sniff_kind(params["file"])
        ctx.warn(f"file {params['file']!r} is not read: source is humanoid17, the built-in "
                 f"figure; set source to {kind or 'bvh or gltf'} to use the file")
    tips = params["tips"] or {}
    if not isinstance(tips, Mapping) or not all(isinstance(v, str) for v in tips.values()):
        raise NodeError("tips must be {joint: child joint}")
    try:
        sk, report = load_skeleton(params["source"], params["file"], float(params["scale"]),
                                   params["up"], params["exclude"], dict(tips))
    except (OSError, ValueError) as exc:
        kind = sniff_kind(params["file"])
        hint = (f" — the file is {kind.upper() if kind == 'bvh' else 'glTF'}: set source "
                f"to {kind}" if kind and kind != params["source"] else "")
        raise NodeError(f"cannot import skeleton: {exc}{hint}") from exc
    if not sk.links:
        raise NodeError(f"skeleton {sk.name!r} has no traceable link: "
                        f"{_why(report['not_traced'])}")
    for note in report.get("file_notes", []):
        ctx.warn(note)
    return {"skeleton": sk, "report": report}


def _listed(names: Sequence[str], most: int = 4) -> str:
    return ", ".join(names[:most]) + (f" and {len(names) - most} more" if len(names) > most
                                      else "")


def sniff_kind(path: str) -> str | None:
    """"bvh" or "gltf" by a file's first bytes (None: neither, or unreadable), so a file
    given under the other `source` is named for what it is."""
    from nodegraph.fileio import UnreadableFile, check_regular

    try:
        check_regular(path, "skeleton file")
        with open(path, "rb") as fh:
            head = fh.read(256)
    except (OSError, UnreadableFile):
        return None
    if head[:2] in (b"\xff\xfe", b"\xfe\xff"):  # UTF-16 text (PowerShell's `>`)
        head = head.decode("utf-16", errors="replace").encode("utf-8", errors="replace")
    head = head.lstrip(b"\xef\xbb\xbf \t\r\n")
    if head[:9].upper() == b"HIERARCHY":
        return "bvh"
    if head[:4] == b"glTF" or (head[:1] == b"{" and b'"asset"' in head):
        return "gltf"
    return None


def _why(reasons: Mapping[str, str]) -> str:
    counts: dict[str, int] = {}
    for r in reasons.values():
        counts[r] = counts.get(r, 0) + 1
    return "; ".join(f"{n} joint(s) {r}" for r, n in counts.items()) or "no joints"


SKELETON = NodeType(
    name="rotoscope.skeleton", category="rotoscope",
    doc="The articulated figure: the default 17-link humanoid, any BVH hierarchy or a "
        "glTF character's skin, turned to Y-up metres (up axis and unit read off the "
        "rest pose unless given) "
        "and mapped to traceable links: zero-length bones, excluded joints and, in a "
        "file that carries motion, motionless joints are not traced; a rest skeleton "
        "traces every bone. Reports the link map (each link's tip).",
    inputs=(),
    outputs=(Output("skeleton", "skeleton"), Output("report", "report")),
    params=(
        Param("source", "choice", "humanoid17", choices=SOURCES,
              doc="gltf: the joints of a .glb/.gltf character's skin (e.g. from Blender); "
                  "output.export_gltf_rig puts the motion back onto that file"),
        Param("file", "path", "", widget="file", doc="BVH or glTF file"),
        Param("scale", "float", 0.0, min=0.0, max=100.0,
              doc="metres per file unit; 0 = read off the rest height (m, cm, mm or "
                  "CMU's 0.056444)"),
        Param("up", "choice", "auto", choices=UP_CHOICES,
              doc="the file's up axis; auto: Z when the rest pose stands along Z "
                  "(Blender's BVH export), else Y"),
        Param("exclude", "str", "",
              doc="joints not to trace: names or patterns (LeftHand*, *Eye), "
                  "comma or space separated"),
        Param("tips", "json", {}, widget="multiline",
              doc="{joint: child} tip overrides; default tip: the child continuing the "
                  "limb (hand -> middle finger, chest -> neck, hips -> spine)"),
    ),
    compute=_compute,
    fingerprint=lambda params: file_identity(params["file"]),
)


NODE_TYPES = [SKELETON]
