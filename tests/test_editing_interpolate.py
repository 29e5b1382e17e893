"""editing.interpolate: B-spline / Catmull-Rom / linear, quaternion mode, windowed node."""

import numpy as np
import pytest
from test_editing_data import DATASETS, editing_registry, punch, walk

from nodegraph import Graph
from nodes.anim import PoseSet
from nodes.editing.interpolate import (
    assemble_clip,
    bspline_design,
    interpolate_poses,
    interval_samples,
    pose_values,
)


def _at_keys(clip, poses, source_fps=30.0):
    idx = np.round((poses.frames - poses.frames[0]) * clip.fps / source_fps).astype(int)
    return np.concatenate([clip.root[idx], clip.channels[idx].reshape(len(idx), -1)], 1)


def test_catmull_rom_and_linear_pass_through_their_keys():
    ps = walk()
    for method in ("catmull_rom", "linear"):
        clip = interpolate_poses(ps, method)
        assert np.abs(_at_keys(clip, ps) - pose_values(ps)).max() < 1e-9


def test_bspline_approximates_but_hits_the_end_keys():
    ps = punch()
    clip = interpolate_poses(ps, "bspline")
    vals, got = pose_values(ps), _at_keys(clip, ps)
    assert np.abs(got[[0, -1]] - vals[[0, -1]]).max() < 1e-9
    assert np.abs(got - vals).max() > 10.0  # the punch's peak is flattened
    # at an interior key of evenly spaced keys: (P[k-1] + 4 P[k] + P[k+1]) / 6
    i = int(np.searchsorted(ps.frames, 18))
    col = 3 + 3 * ps.skeleton.index("RightArm") + 1
    expect = (vals[i - 1, col] + 4 * vals[i, col] + vals[i + 1, col]) / 6
    assert got[i, col] == pytest.approx(expect, abs=1e-9)


def test_bspline_design_matches_the_spline():
    ps = walk()
    t = ps.frames / 30.0
    at = np.linspace(t[0], t[-1], 37)
    M = bspline_design(t, at)
    clip_vals = M @ pose_values(ps)
    clip = interpolate_poses(ps, "bspline", fps=30.0)
    idx = np.round(at * 30).astype(int)
    assert np.allclose(clip_vals[np.isclose(at * 30, idx)],
                       np.concatenate([clip.root, clip.channels.reshape(clip.n_frames, -1)],
                                      1)[idx[np.isclose(at * 30, idx)]], atol=1e-9)


def test_frame_rates_and_quaternion_mode():
    ps = walk(n_frames=61, step=4)
    clip = interpolate_poses(ps, fps=24.0)
    assert clip.fps == 24.0 and clip.n_frames == 49  # 2 s of motion at 24 fps
    q = interpolate_poses(ps, "catmull_rom", rotation="quaternion")
    e = interpolate_poses(ps, "catmull_rom")
    assert np.abs(_at_keys(q, ps) - pose_values(ps)).max() < 1e-6  # through the keys too
    assert np.abs(q.channels - e.channels).max() < 5.0  # close on a gentle walk
    assert np.abs(np.diff(q.channels, axis=0)).max() < 30.0  # no Euler flips


def test_windowed_samples_equal_the_global_spline():
    ps = walk(n_frames=81, step=5)
    for method in ("bspline", "catmull_rom", "linear"):
        chunks = [interval_samples({f: ps[f] for f in ps.frames[max(0, i - 3): i + 4]},
                                   int(k), method, "euler", 30.0, 30.0)
                  for i, k in enumerate(ps.frames)]
        a = assemble_clip(chunks, ps.skeleton, 30.0)
        b = interpolate_poses(ps, method)
        assert a.n_frames == b.n_frames
        assert np.abs(a.channels - b.channels).max() < 1e-9
        assert np.abs(a.root - b.root).max() < 1e-12


def test_uneven_keys_stay_smooth():
    ps0 = walk(n_frames=61, step=1)
    keep = [0, 3, 5, 12, 20, 22, 31, 40, 47, 60]
    ps = PoseSet({k: ps0[k] for k in keep})
    clip = interpolate_poses(ps)
    acc = np.diff(clip.channels, 2, axis=0)
    assert np.abs(np.diff(acc, axis=0)).max() < 2.0  # C²: no jumps in the second difference


def test_node_recomputes_only_the_window_of_an_edited_key():
    DATASETS["walk_keyed"] = walk(n_frames=121, step=4, keyed=True)
    g = Graph(editing_registry())
    src = g.add_node("test.poses", params={"name": "walk_keyed"})
    it = g.add_node("editing.interpolate")
    g.connect(f"{src}.poses", f"{it}.poses")
    g.evaluate(f"{it}.clip")
    clip = g.value(f"{it}.clip")
    ref = interpolate_poses(PoseSet(DATASETS["walk_keyed"]))
    assert np.abs(clip.channels - ref.channels).max() < 1e-9
    g.set_param(src, "bump", [60, 0.1])
    g.evaluate(f"{it}.clip")
    changed = g.changed_keys(f"{it}.samples")
    assert changed is not None and sorted(changed) == list(range(48, 73, 4))  # keys 60 ± 3
    clip2 = g.value(f"{it}.clip")
    diff = np.nonzero(np.abs(clip2.root[:, 1] - clip.root[:, 1]) > 0)[0]
    assert diff.min() > 52 and diff.max() < 68  # a control point reaches two keys each way


def _video(path, fps: float, n: int = 4) -> str:
    import cv2
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (64, 48))
    for _ in range(n):
        w.write(np.zeros((48, 64, 3), np.uint8))
    w.release()
    return str(path)


def _footage_graph(tmp_path, footage_fps: float, source_fps: float, fps: float):
    DATASETS["walk_keyed"] = walk(n_frames=61, step=4, keyed=True)
    g = Graph(editing_registry())
    src = g.add_node("test.poses", params={"name": "walk_keyed"})
    vid = g.add_node("rotoscope.video_source",
                     params={"file": _video(tmp_path / "take.mp4", footage_fps)})
    it = g.add_node("editing.interpolate", params={"source_fps": source_fps, "fps": fps})
    g.connect(f"{src}.poses", f"{it}.poses")
    g.connect(f"{vid}.video", f"{it}.video")
    return g, it


@pytest.mark.parametrize("footage_fps", [30.0, 60.0])
def test_source_fps_0_takes_the_footages_rate_so_the_take_plays_at_its_own_speed(
        tmp_path, footage_fps):
    # the same 61 source frames last 2 s at 30 fps and 1 s at 60: the clip must too
    g, it = _footage_graph(tmp_path, footage_fps, 0.0, 0.0)
    g.evaluate(f"{it}.clip")
    clip = g.value(f"{it}.clip")
    assert clip.fps == footage_fps
    assert (clip.n_frames - 1) / clip.fps == pytest.approx(60 / footage_fps)
    assert g.value(f"{it}.timing").source_fps == footage_fps
    assert not g.warnings(it)


def test_an_explicit_rate_other_than_the_footages_is_kept_and_warned(tmp_path):
    g, it = _footage_graph(tmp_path, 30.0, 60.0, 60.0)
    g.evaluate(f"{it}.clip")
    assert g.value(f"{it}.clip").fps == 60.0  # the user's rate is not overridden
    said = " ".join(g.warnings(it))
    assert "runs at 30" in said and "2x its real speed" in said


def test_source_fps_0_without_footage_says_what_to_link():
    from nodegraph import EvaluationError

    DATASETS["walk_keyed"] = walk(n_frames=61, step=4, keyed=True)
    g = Graph(editing_registry())
    src = g.add_node("test.poses", params={"name": "walk_keyed"})
    it = g.add_node("editing.interpolate", params={"source_fps": 0.0})
    g.connect(f"{src}.poses", f"{it}.poses")
    with pytest.raises(EvaluationError, match="link the footage or set source_fps"):
        g.evaluate(f"{it}.clip")


def test_a_source_rate_typed_as_almost_nothing_is_refused_naming_both_rates():
    """`--set interpolate.source_fps=1e-300` failed as numpy's "Maximum allowed size
    exceeded" (it asked for 1e302 output frames): now the node says which rates."""
    from nodegraph import EvaluationError

    DATASETS["walk_keyed"] = walk(n_frames=61, step=4, keyed=True)
    g = Graph(editing_registry())
    src = g.add_node("test.poses", params={"name": "walk_keyed"})
    it = g.add_node("editing.interpolate", params={"source_fps": 1e-300, "fps": 30.0})
    g.connect(f"{src}.poses", f"{it}.poses")
    with pytest.raises(EvaluationError, match=r"source_fps 1e-300 is not a frame rate"):
        g.evaluate(f"{it}.clip")
    g.set_param(it, "source_fps", 0.01)  # a rate, but 20,000 output frames per key frame
    g.set_param(it, "fps", 200.0)
    with pytest.raises(EvaluationError, match=r"fps 200 over source_fps 0.01.*check the two"):
        g.evaluate(f"{it}.clip")
