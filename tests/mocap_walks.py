"""The CMU walks of ../shared/data/mocap as traceable keyframes, for tests and benchmarks."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from nodes.anim.bvh import read_bvh
from nodes.rotoscope.skeleton import traceable_mapping

MOCAP = Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap"
CLIPS = {"walk_05_01": 0.056444, "walk_02_01": 0.01}  # metres per file unit


def load(name: str, step: int = 12):
    """Skeleton, frames, roots (K, 3) and quats (K, J, 4) every `step` frames, path centred."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sk, clip = read_bvh(MOCAP / f"{name}.bvh", scale=CLIPS[name])
    sk, clip, _ = traceable_mapping(sk, clip)
    idx = np.arange(0, clip.n_frames, step)
    roots = clip.root[idx].copy()
    roots[:, [0, 2]] -= (roots[:, [0, 2]].max(0) + roots[:, [0, 2]].min(0)) / 2
    return sk, idx, roots, clip.quats[idx]
