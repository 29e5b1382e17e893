"""Real client: Blender imports our BVH and glTF headless; its bone heads equal our FK.

Needs `blender` (Debian: apt-get install -y blender python3-numpy). Skips locally when it
is missing, fails under CI (environment variable CI set)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pytest

from nodes.anim import Clip, humanoid17
from nodes.anim.bvh import read_bvh, write_bvh
from nodes.output.export_gltf import write_gltf

SCRIPT = Path(__file__).with_name("blender_import.py")


def _blender() -> str:
    exe = shutil.which("blender")
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("blender is not installed (CI: apt-get install -y blender python3-numpy)")
        pytest.skip("blender not installed")
    return exe


def _blender_env(environ: Mapping[str, str] | None = None) -> dict[str, str]:
    """Our environment (or `environ`) without pyenv or any venv on PATH and without the
    variables that point a Python elsewhere: Debian's Blender finds its Python home from
    the first `python3` on PATH, and a different Python's stdlib or numpy breaks it. A venv
    is any PATH entry with a `pyvenv.cfg` one level up (the running one, or another a
    developer activated)."""
    environ = os.environ if environ is None else environ
    env = {k: v for k, v in environ.items()
           if not k.startswith(("PYENV", "VIRTUAL_ENV", "PYTHONHOME", "PYTHONPATH"))}

    def kept(entry: str) -> bool:
        if not entry or ".pyenv" in entry or entry == environ.get("VIRTUAL_ENV"):
            return False
        return not (Path(entry).parent / "pyvenv.cfg").is_file()

    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep) if kept(p))
    return env


def test_blender_runs_without_any_venv_on_its_path(tmp_path) -> None:
    # a developer with another venv activated: Blender imported that venv's numpy
    other, ours = tmp_path / "other", tmp_path / "ours"
    for venv in (other, ours):
        (venv / "bin").mkdir(parents=True)
        (venv / "pyvenv.cfg").write_text("home = /usr/bin\n")
    env = _blender_env({"PATH": os.pathsep.join([str(other / "bin"), "/usr/local/bin",
                                                 str(ours / "bin"), "/usr/bin", ""]),
                        "VIRTUAL_ENV": str(other), "PYTHONPATH": "/x", "PYTHONHOME": "/y",
                        "HOME": "/root"})
    assert env == {"PATH": os.pathsep.join(["/usr/local/bin", "/usr/bin"]), "HOME": "/root"}


def _clip() -> Clip:
    skel = humanoid17()
    rng = np.random.default_rng(11)
    F = 8
    root = skel.rest_positions[0] + np.cumsum(rng.normal(0, 0.05, (F, 3)), axis=0)
    return Clip(skel, 30.0, root, rng.uniform(-120, 120, (F, len(skel), 3)))


def _cmu_clip() -> Clip | None:
    """30 frames of CMU walk_02_01: 43 joints, ZYX on the root and ZXY elsewhere."""
    src = Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap" / "walk_02_01.bvh"
    if not src.exists():
        return None
    _, clip = read_bvh(src)
    # every 4th frame at 30 fps: whole Blender frames for glTF keys
    return Clip(clip.skeleton, 30.0, clip.root[10:130:4], clip.channels[10:130:4])


def _compare(heads: dict, clip: Clip, bvh: Path, gltf: Path) -> tuple[float, float]:
    ours = clip.positions()
    names = clip.skeleton.names
    # BVH imported 1:1 in file units (cm)
    b = np.array([heads[str(bvh)][n] for n in names]).transpose(1, 0, 2) * 0.01
    assert b.shape == ours.shape
    # glTF: Blender's Z-up (x, -z, y) back to our Y-up
    g = np.array([heads[str(gltf)][n] for n in names]).transpose(1, 0, 2)
    g = np.stack([g[..., 0], g[..., 2], -g[..., 1]], axis=-1)
    assert g.shape == ours.shape
    assert heads["meshes"][str(gltf)] == 1  # the skinned figure came in too
    return float(np.abs(b - ours).max()), float(np.abs(g - ours).max())


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_blender_bone_heads_match_our_fk(tmp_path):
    exe = _blender()
    clips = {"humanoid": _clip()}
    cmu = _cmu_clip()
    if cmu is not None:
        clips["cmu"] = cmu
    args, files = [], {}
    for name, clip in clips.items():
        bvh = write_bvh(clip, tmp_path / f"{name}.bvh", unit="cm")
        gltf = write_gltf(clip, tmp_path / f"{name}.gltf")[0]
        files[name] = (bvh, gltf)
        args += [str(bvh), str(gltf)]
    out = tmp_path / "heads.json"
    cmd = [exe, "-b", "--factory-startup", "-noaudio", "--python-exit-code", "6",
           "--python", str(SCRIPT), "--", str(out), "30", *args]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=100, env=_blender_env())
    assert run.returncode == 0 and out.exists(), run.stdout[-2000:] + run.stderr[-2000:]
    heads = json.loads(out.read_text())
    for name, clip in clips.items():
        bvh_err, gltf_err = _compare(heads, clip, *files[name])
        assert bvh_err < 1e-4, (name, "bvh", bvh_err)
        assert gltf_err < 1e-4, (name, "gltf", gltf_err)
