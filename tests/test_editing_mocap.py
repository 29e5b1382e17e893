"""The editing chain on real mocap (CMU walk): keys every 8th frame of a 120 fps clip."""

from pathlib import Path

import numpy as np
import pytest

from nodes.anim import Pose, PoseSet
from nodes.anim.bvh import read_bvh
from nodes.anim.timing import TimingControls, retime_clip
from nodes.editing.exaggerate import exaggerate_clip
from nodes.editing.fine_tune import fine_tune_clip
from nodes.editing.interpolate import interpolate_poses, keys_timing, pose_values
from nodes.editing.timing_curve import timing_for_clip

BVH = Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap" / "walk_02_01.bvh"
pytestmark = pytest.mark.skipif(not BVH.exists(), reason="shared mocap not present")


@pytest.fixture(scope="module")
def mocap():
    skel, clip = read_bvh(BVH)
    frames = np.arange(0, clip.n_frames, 8)
    poses = PoseSet({int(f): Pose(skel, int(f), clip.root[f], clip.quats[f]) for f in frames})
    return clip, poses


def test_interpolated_keys_rebuild_the_mocap(mocap):
    clip, poses = mocap
    fps = clip.fps
    cr = interpolate_poses(poses, "catmull_rom", source_fps=fps, fps=fps)
    flat = np.concatenate([cr.root, cr.channels.reshape(cr.n_frames, -1)], 1)
    assert np.abs(flat[poses.frames] - pose_values(poses)).max() < 1e-6
    bs = interpolate_poses(poses, source_fps=fps, fps=fps)
    n = bs.n_frames
    # positions, not Euler angles: the same pose may be written with other angles
    err = np.linalg.norm(bs.positions() - clip.positions()[:n], axis=-1)
    assert np.percentile(err, 95) < 0.05  # within 5 cm for 95% of joint samples


def test_chain_on_mocap(mocap):
    clip, poses = mocap
    fps = clip.fps
    bs = interpolate_poses(poses, source_fps=fps, fps=fps)
    tm = keys_timing(poses.frames, fps, fps, bs.n_frames)
    ident = retime_clip(bs, timing_for_clip(bs, TimingControls(()), tm))
    assert np.abs(ident.channels - bs.channels).max() < 1e-9
    slopes = np.ones(len(poses) - 1)
    slopes[10] = 2.5
    curve = timing_for_clip(bs, TimingControls(tuple(slopes)), tm)
    retimed = retime_clip(bs, curve)
    tuned = fine_tune_clip(retimed, poses, curve, "all")
    # with every key re-solved, frames that show a key show the keyed pose
    src = curve.source_frames(curve.times)
    on_key = np.nonzero(np.abs(src - np.round(src)) < 1e-9)[0]
    on_key = [i for i in on_key if int(round(src[i])) % 8 == 0]
    assert len(on_key) > 20
    flat = np.concatenate([tuned.clip.root, tuned.clip.channels.reshape(len(src), -1)], 1)
    keyed = pose_values(poses)[[int(round(src[i])) // 8 for i in on_key]]
    assert np.abs(flat[on_key] - keyed).max() < 1e-6
    out = exaggerate_clip(tuned.clip, 1.0, "all")
    assert np.abs(out.channels - tuned.clip.channels).max() < 1e-12
