"""check_report with the solve's rows for some keys: each key's angles as its own path's."""

import numpy as np
from scipy.spatial.transform import Rotation

from nodes.anim.rig import ideal_trace_key, two_view_rig
from nodes.anim.skeleton import humanoid17
from nodes.rotoscope.analytic_solve import check_report, plan_for, solve_windowed
from nodes.rotoscope.triangulate import triangulate_keys


def _scene(n=9, seed=4):
    sk = humanoid17()
    quats = Rotation.random(n * len(sk), random_state=seed).as_quat().reshape(n, len(sk), 4)
    for i, jp in enumerate(plan_for(sk).joints):
        if jp.kind == "fixed":
            quats[:, i] = [0, 0, 0, 1]
    roots = np.random.default_rng(seed).normal(scale=0.3, size=(n, 3)) + [0, 1.0, 0]
    rig = two_view_rig("perspective")
    frames = list(range(0, 5 * n, 5))
    keys = [ideal_trace_key(rig, sk, f, roots[k], quats[k], twist_for="all")
            for k, f in enumerate(frames)]
    segs = dict(zip(frames, triangulate_keys(rig, keys, sk.links), strict=True))
    kept: dict = {}
    poses = solve_windowed(sk, segs, frames, frames, None, "segment", kept=kept)
    return sk, frames, segs, poses, kept


def test_some_rows_kept_give_each_key_its_own_paths_angles():
    sk, frames, segs, poses, kept = _scene()
    args = (sk, [segs[f] for f in frames], [poses[f] for f in frames])
    with_rows = check_report(*args, kept)["per_key"]
    without = check_report(*args)["per_key"]
    half = {f: kept[f] for f in frames[::2]}
    mixed = check_report(*args, half)
    for f in frames:
        want = with_rows[f] if f in half else without[f]
        assert mixed["per_key"][f] == want
    assert mixed["keyframes"] == len(frames)
    angles = [a for e in mixed["per_key"].values() for a in e["check_deg"].values()]
    assert mixed["check_deg_max"] == max(angles)


def test_traced_vectors_are_the_observations_own():
    from nodes.rotoscope.analytic_solve import observations, traced_vectors

    sk, frames, segs, _, _ = _scene(n=5, seed=6)
    rows = [segs[f] for f in frames]
    plan = plan_for(sk)
    obs = observations(plan, rows)
    valid, vec = traced_vectors(plan, rows)
    assert valid.tobytes() == obs.valid.tobytes()
    assert vec.tobytes() == (obs.ends - obs.starts).tobytes()
    v0, e0 = traced_vectors(plan, [])
    assert v0.shape == (0, len(plan.links)) and e0.shape == (0, len(plan.links), 3)
