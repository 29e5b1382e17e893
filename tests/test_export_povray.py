"""POV-Ray export: structure and numbers of the scene files; a real render when installed."""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pytest

from nodes.anim import Clip, humanoid17
from nodes.output.export_povray import povray_files
from nodes.output.render import framing_camera

VEC = re.compile(r"<(-?[\d.]+), (-?[\d.]+), (-?[\d.]+)>")


def _clip(frames: int = 4) -> Clip:
    from nodes.rotoscope.sample_motions import walk_motion

    skel = humanoid17()
    root, ch = walk_motion(np.arange(frames) / 24, skel)
    return Clip(skel, 24.0, root, ch)


def _balanced(text: str) -> bool:
    depth = 0
    for ch in re.sub(r'"[^"]*"|//[^\n]*', "", text):
        depth += {"{": 1, "}": -1}.get(ch, 0)
        if depth < 0:
            return False
    return depth == 0


def test_include_mode_files_and_data(tmp_path):
    clip = _clip()
    files = povray_files(clip, tmp_path / "walk.pov")
    assert sorted(p.name for p in files) == ["walk.inc", "walk.ini", "walk.pov"]
    inc, pov, ini = (files[tmp_path / n] for n in ("walk.inc", "walk.pov", "walk.ini"))
    assert inc.startswith("// rotograph") and pov.startswith("// rotograph")
    assert all(_balanced(t) for t in (inc, pov))
    for word in ("camera {", "light_source {", "plane { y, 0", '#include "walk.inc"',
                 "RG_Figure(RG_Frame)", "clock"):
        assert word in pov
    assert "Final_Frame=3" in ini and "Final_Clock=3" in ini and "Input_File_Name=walk.pov" in ini
    # RG_Pos holds our FK, z flipped into POV-Ray's left-handed frame
    block = inc.split("#declare RG_Pos")[1].split("#declare RG_Tip")[0]
    vals = np.array(VEC.findall(block), float).reshape(4, 17, 3)
    ours = clip.positions()
    assert np.allclose(vals, ours * [1, 1, -1], atol=1e-5)
    parents = inc.split("#declare RG_Parent")[1].split("{")[1].split("}")[0]
    assert [int(v) for v in parents.split(",")] == [j.parent for j in clip.skeleton.joints]


def test_frames_mode_one_scene_per_frame(tmp_path):
    clip = _clip(3)
    files = povray_files(clip, tmp_path / "w.pov", mode="frames")
    assert [p.name for p in files] == ["w_00000.pov", "w_00001.pov", "w_00002.pov"]
    text = files[tmp_path / "w_00002.pov"]
    assert _balanced(text)
    n_bones = sum(1 for i, j in enumerate(clip.skeleton.joints) if j.parent >= 0) + \
        sum(1 for j in clip.skeleton.joints if j.end_site is not None)
    assert text.count("cylinder {") == n_bones and text.count("sphere {") == 17


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_povray_renders_the_figure_where_we_project_it(tmp_path):
    exe = shutil.which("povray")
    if exe is None:
        pytest.skip("povray not installed (Debian: apt-get install -y povray)")
    import cv2

    clip = _clip(6)
    size = (160, 120)
    for p, text in povray_files(clip, tmp_path / "walk.pov", size=size).items():
        p.write_text(text)
    run = subprocess.run([exe, "+Iwalk.pov", "+Oframe.png", f"+W{size[0]}", f"+H{size[1]}",
                          "-D", "+K3", "-GA"], cwd=tmp_path, capture_output=True, text=True,
                         timeout=100)
    assert run.returncode == 0, run.stderr[-2000:]
    img = cv2.imread(str(tmp_path / "frame.png")).astype(float)
    pos = clip.positions()
    pts = np.concatenate([pos.reshape(-1, 3), [[pos[..., 0].min(), 0, pos[..., 2].min()]]])
    cam = framing_camera("front", pts, size, 40.0, 30.0)  # the camera the exporter writes
    uv = np.round(cam.project(pos[3])).astype(int)  # clock 3 -> frame 3
    figure = np.array([0.25, 0.5, 0.85]) * 255  # BGR of the figure's pigment, before light
    hits = 0
    for u, v in uv:
        patch = img[max(v - 1, 0):v + 2, max(u - 1, 0):u + 2].reshape(-1, 3)
        # the figure is orange: red well above blue, unlike the grey floor and sky
        hits += bool(np.any(patch[:, 2] - patch[:, 0] > 40))
    assert hits >= 0.9 * len(uv), (hits, len(uv), figure)
