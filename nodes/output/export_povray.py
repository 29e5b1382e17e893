"""Node `output.export_povray`: the figure as a POV-Ray scene (the thesis rendered with it).

Mode `include` (default) writes three files:
- `<name>.inc`: the motion as data: `RG_Pos[frame][joint]` and `RG_Tip[frame][joint]`
  world positions, `RG_Parent[joint]`, `RG_HasTip[joint]`, and a macro
  `RG_Figure(frame)` that builds the figure from spheres and cylinders;
- `<name>.pov`: camera, lights, checkered floor, and `RG_Figure` at the frame the clock
  picks (`clock` = frame index, rounded and clamped; 0 when rendered alone);
- `<name>.ini`: the animation settings (frames 0..F-1, clock 0..F-1, size), so
  `povray <name>.ini` renders the whole clip.
Mode `frames` writes one self-contained `<name>_00000.pov` per frame instead.

POV-Ray is left-handed (x right, y up, z into the picture): our right-handed world maps
as (x, y, z) -> <x, y, -z>, which keeps the picture the same (front camera: +X right).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nodegraph import Param
from nodes.anim import Clip
from nodes.anim.motion import forward_kinematics

from .common import SIGNATURE, export_node
from .render import VIEWS, framing_camera

NAME = "output.export_povray"
FIGURE_RGB = (0.85, 0.5, 0.25)
PIGMENT = "pigment {{ color rgb <{:.3f}, {:.3f}, {:.3f}> }}".format(*FIGURE_RGB)


def pov_vector(p: np.ndarray) -> str:
    """Our (x, y, z) as a POV-Ray vector in its left-handed frame."""
    return f"<{p[0]:.6f}, {p[1]:.6f}, {-p[2]:.6f}>"


def _array_2d(name: str, values: np.ndarray) -> list[str]:
    F, J = values.shape[:2]
    rows = ["  {" + ", ".join(pov_vector(v) for v in values[f]) + "}" for f in range(F)]
    return [f"#declare {name} = array[{F}][{J}] {{"] + [",\n".join(rows)] + ["}"]


def _figure_macro(radius: float) -> list[str]:
    return [
        f"#declare RG_Radius = {radius:.6f};",
        "#macro RG_Figure(Frame)",
        "  union {",
        "    #local I = 0;",
        "    #while (I < RG_Joints)",
        "      sphere { RG_Pos[Frame][I], RG_Radius * 1.4 }",
        "      #if (RG_Parent[I] >= 0)",
        "        #if (vlength(RG_Pos[Frame][I] - RG_Pos[Frame][RG_Parent[I]]) > 1e-6)",
        "          cylinder { RG_Pos[Frame][RG_Parent[I]], RG_Pos[Frame][I], RG_Radius }",
        "        #end",
        "      #end",
        "      #if (RG_HasTip[I])",
        "        cylinder { RG_Pos[Frame][I], RG_Tip[Frame][I], RG_Radius }",
        "        sphere { RG_Tip[Frame][I], RG_Radius }",
        "      #end",
        "      #local I = I + 1;",
        "    #end",
        "    " + PIGMENT,
        "    finish { phong 0.4 }",
        "  }",
        "#end",
    ]


def include_text(clip: Clip, radius: float) -> str:
    """The .inc: motion data and the RG_Figure macro."""
    skel = clip.skeleton
    joints, tips = forward_kinematics(skel, clip.root, clip.quats, with_tips=True)
    has_tip = [int(j.end_site is not None and np.linalg.norm(j.end_site) > 1e-9)
               for j in skel.joints]
    lines = [f"// {SIGNATURE} POV-Ray include: {skel.name}, {clip.n_frames} frames "
             f"at {clip.fps:g} fps",
             "// joints: " + ", ".join(skel.names),
             f"#declare RG_Frames = {clip.n_frames};",
             f"#declare RG_Joints = {len(skel)};",
             f"#declare RG_FPS = {clip.fps:.6f};",
             f"#declare RG_Parent = array[{len(skel)}] {{"
             + ", ".join(str(j.parent) for j in skel.joints) + "}",
             f"#declare RG_HasTip = array[{len(skel)}] {{" + ", ".join(map(str, has_tip)) + "}"]
    lines += _array_2d("RG_Pos", joints) + _array_2d("RG_Tip", tips) + _figure_macro(radius)
    return "\n".join(lines) + "\n"


def _camera_lines(clip: Clip, view: str, size: tuple[int, int], fov: float) -> list[str]:
    pos = clip.positions()
    pts = np.concatenate([pos.reshape(-1, 3), [[pos[..., 0].min(), 0, pos[..., 2].min()]]])
    cam = framing_camera(view, pts, size, fov, angle_deg=30.0)
    centre = cam.center
    forward = cam.R[2]
    sky = -cam.R[1]  # image up
    w, h = size
    return [f"camera {{ perspective location {pov_vector(centre)}",
            f"  sky {pov_vector(sky)} up y right x * {w / h:.6f} angle {fov:.6f}",
            f"  look_at {pov_vector(centre + forward)} }}"]


def _scene_lines(clip: Clip, view: str, size: tuple[int, int], fov: float) -> list[str]:
    lo = clip.positions().reshape(-1, 3).min(axis=0)
    hi = clip.positions().reshape(-1, 3).max(axis=0)
    c = (lo + hi) / 2
    light = c + [2.0, 4.0, 3.0]
    return ["#version 3.7;",
            "global_settings { assumed_gamma 1.0 }",
            "background { color rgb <0.92, 0.93, 0.95> }",
            *_camera_lines(clip, view, size, fov),
            f"light_source {{ {pov_vector(light)} color rgb 1 }}",
            f"light_source {{ {pov_vector(c + [-3.0, 2.0, -2.0])} color rgb 0.35 shadowless }}",
            "plane { y, 0 pigment { checker color rgb 0.85 color rgb 0.7 scale 0.5 } "
            "finish { diffuse 0.8 } }"]


def povray_files(clip: Clip, path: str | Path, mode: str = "include", view: str = "front",
                 size: tuple[int, int] = (640, 480), fov: float = 40.0) -> dict[Path, str]:
    """{path: text} of the scene files for `path` (a .pov name); nothing is written."""
    path = Path(path)
    radius = max(0.012 * clip.skeleton.height(), 1e-3)
    header = f"// {SIGNATURE} POV-Ray scene: {clip.skeleton.name}"
    if mode == "include":
        inc = path.with_suffix(".inc")
        ini = path.with_suffix(".ini")
        pov = [header, *_scene_lines(clip, view, size, fov), f'#include "{inc.name}"',
               "#declare RG_Frame = min(RG_Frames - 1, max(0, int(clock + 0.5)));",
               "object { RG_Figure(RG_Frame) }"]
        F = clip.n_frames
        ini_text = [f"; {SIGNATURE} POV-Ray animation settings for {path.name}",
                    f"Input_File_Name={path.name}", f"Output_File_Name={path.stem}_",
                    f"Width={size[0]}", f"Height={size[1]}", "Antialias=On",
                    "Initial_Frame=0", f"Final_Frame={F - 1}",
                    "Initial_Clock=0", f"Final_Clock={F - 1}"]
        return {inc: include_text(clip, radius), path: "\n".join(pov) + "\n",
                ini: "\n".join(ini_text) + "\n"}
    if mode != "frames":
        raise ValueError(f"unknown POV-Ray mode {mode!r}; use 'include' or 'frames'")
    joints, tips = forward_kinematics(clip.skeleton, clip.root, clip.quats, with_tips=True)
    out: dict[Path, str] = {}
    scene = _scene_lines(clip, view, size, fov)
    for f in range(clip.n_frames):
        body = _frame_objects(clip, joints[f], tips[f], radius)
        out[path.with_name(f"{path.stem}_{f:05d}.pov")] = "\n".join(
            [f"{header}, frame {f}", *scene, *body]) + "\n"
    return out


def _frame_objects(clip: Clip, joints: np.ndarray, tips: np.ndarray, radius: float) -> list[str]:
    parts = ["union {"]
    for i, j in enumerate(clip.skeleton.joints):
        parts.append(f"  sphere {{ {pov_vector(joints[i])}, {radius * 1.4:.6f} }}")
        if j.parent >= 0 and np.linalg.norm(joints[i] - joints[j.parent]) > 1e-6:
            parts.append(f"  cylinder {{ {pov_vector(joints[j.parent])}, "
                         f"{pov_vector(joints[i])}, {radius:.6f} }}")
        if j.end_site is not None and np.linalg.norm(tips[i] - joints[i]) > 1e-6:
            parts.append(f"  cylinder {{ {pov_vector(joints[i])}, {pov_vector(tips[i])}, "
                         f"{radius:.6f} }}")
    parts += ["  " + PIGMENT,
              "  finish { phong 0.4 }", "}"]
    return parts


EXPORT_POVRAY = export_node(
    NAME,
    doc="Write a POV-Ray scene: the figure as spheres and cylinders, camera, lights and "
        "floor; one include whose data the clock indexes (with an .ini for the animation), "
        "or one .pov per frame.",
    render=lambda clip, path, p: povray_files(clip, path, p["mode"], p["view"],
                                              (int(p["width"]), int(p["height"])),
                                              float(p["fov"])),
    ext=".pov", suffixes=(".pov",), files_doc="written .pov/.inc/.ini paths",
    params=(Param("mode", "choice", "include", choices=("include", "frames")),
            Param("view", "choice", "front", choices=tuple(v for v in VIEWS if v != "source")),
            Param("width", "int", 640, min=16, max=7680),
            Param("height", "int", 480, min=16, max=4320),
            Param("fov", "float", 40.0, min=5.0, max=150.0, doc="horizontal field of view")))

NODE_TYPES = [EXPORT_POVRAY]
