"""Real client: Blender imports our BVH and glTF headless; its bone heads equal our FK.

Needs `blender` (Debian: apt-get install -y blender python3-numpy). Skips locally when it
is missing, fails under CI (environment variable CI set)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from nodes.anim import Clip, humanoid17
from nodes.anim.bvh import write_bvh
from nodes.output.export_gltf import write_gltf

SCRIPT = Path(__file__).with_name("blender_import.py")


def _blender() -> str:
    exe = shutil.which("blender")
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("blender is not installed (CI: apt-get install -y blender python3-numpy)")
        pytest.skip("blender not installed")
    return exe


def _blender_env() -> dict[str, str]:
    """Our environment without pyenv/venv on PATH: Debian's Blender finds its Python home
    from the first `python3` on PATH, and a different Python's stdlib breaks it."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("PYENV", "VIRTUAL_ENV", "PYTHONHOME", "PYTHONPATH"))}
    drop = (".pyenv", os.environ.get("VIRTUAL_ENV") or "\0")
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep)
                                  if not any(d in p for d in drop))
    return env


def _clip() -> Clip:
    skel = humanoid17()
    rng = np.random.default_rng(11)
    F = 8
    root = skel.rest_positions[0] + np.cumsum(rng.normal(0, 0.05, (F, 3)), axis=0)
    return Clip(skel, 30.0, root, rng.uniform(-120, 120, (F, len(skel), 3)))


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_blender_bone_heads_match_our_fk(tmp_path):
    exe = _blender()
    clip = _clip()
    bvh = write_bvh(clip, tmp_path / "walk.bvh", unit="cm")
    gltf = write_gltf(clip, tmp_path / "walk.gltf")[0]
    out = tmp_path / "heads.json"
    cmd = [exe, "-b", "--factory-startup", "-noaudio", "--python-exit-code", "6",
           "--python", str(SCRIPT), "--", str(bvh), str(gltf), "30", str(out)]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=100, env=_blender_env())
    assert run.returncode == 0 and out.exists(), run.stdout[-2000:] + run.stderr[-2000:]
    heads = json.loads(out.read_text())
    ours = clip.positions()
    names = clip.skeleton.names

    # BVH imported 1:1 in file units (cm)
    bvh_heads = np.array([heads["bvh"][n] for n in names]).transpose(1, 0, 2) * 0.01
    assert bvh_heads.shape == ours.shape
    assert np.abs(bvh_heads - ours).max() < 1e-4

    # glTF: Blender's Z-up (x, -z, y) back to our Y-up
    g = np.array([heads["gltf"][n] for n in names]).transpose(1, 0, 2)
    gltf_heads = np.stack([g[..., 0], g[..., 2], -g[..., 1]], axis=-1)
    assert np.abs(gltf_heads - ours).max() < 1e-4
    assert heads["gltf_meshes"] == 1  # the skinned figure came in too
