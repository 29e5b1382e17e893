"""Synthetic keyed motion for the editing tests and bench (no tests here).

A sinusoidal walk and a step-like punch on the default 17-joint figure, built from Euler
channels so the expected values are known exactly."""

from __future__ import annotations

import numpy as np

from nodegraph import Keyed
from nodes.anim import Pose, PoseSet, euler_to_quats, humanoid17


def poseset_from_channels(frames: np.ndarray, root: np.ndarray, channels: np.ndarray,
                          keyed: bool = False) -> PoseSet | Keyed:
    """Poses at `frames` from (K, 3) root and (K, J, 3) Euler degrees."""
    skel = humanoid17()
    quats = euler_to_quats(skel, channels)
    poses = {int(f): Pose(skel, int(f), root[i].copy(), quats[i]) for i, f in enumerate(frames)}
    return Keyed(poses, meta=skel) if keyed else PoseSet(poses, skel)


def walk_channels(frames: np.ndarray, period: float = 32.0) -> tuple[np.ndarray, np.ndarray]:
    """Root (K, 3) and channels (K, J, 3) of a walk: stride, knee bend, hip sway, arm swing."""
    skel = humanoid17()
    f = np.asarray(frames, float)
    ph = 2 * np.pi * f / period
    ch = np.zeros((len(f), len(skel), 3))  # ZXY: [:, :, 0]=Z, 1=X, 2=Y

    def set_(name: str, axis: int, values: np.ndarray) -> None:
        ch[:, skel.index(name), axis] = values

    set_("Hips", 0, 6.0 * np.sin(ph))  # sway
    set_("Hips", 2, 8.0 * np.sin(ph + 0.3))  # twist
    set_("Chest", 0, -4.0 * np.sin(ph))
    set_("LeftUpLeg", 1, -30.0 * np.sin(ph))
    set_("RightUpLeg", 1, 30.0 * np.sin(ph))
    set_("LeftLeg", 1, 25.0 * (1 + np.sin(ph + 1.2)))
    set_("RightLeg", 1, 25.0 * (1 - np.sin(ph + 1.2)))
    set_("LeftArm", 0, -80.0 + 3 * np.sin(ph))
    set_("RightArm", 0, 80.0 - 3 * np.sin(ph))
    set_("LeftArm", 1, 20.0 * np.sin(ph))
    set_("RightArm", 1, -20.0 * np.sin(ph))
    root = np.stack([0.02 * np.sin(ph), 0.93 + 0.02 * np.cos(2 * ph), 1.2 * f / 30.0], 1)
    return root, ch


def walk(n_frames: int = 61, step: int = 4, keyed: bool = False) -> PoseSet | Keyed:
    frames = np.arange(0, n_frames, step)
    root, ch = walk_channels(frames)
    return poseset_from_channels(frames, root, ch, keyed)


PUNCH_JOINT, PUNCH_AXIS = "RightArm", 1  # the arm swings forward about its X channel
PUNCH_KEYS = np.array([0, 6, 12, 15, 18, 21, 24, 30, 36])
PUNCH_VALUES = np.array([0.0, 0.0, -15.0, -15.0, 85.0, -15.0, -15.0, 0.0, 0.0])


def punch(keyed: bool = False) -> PoseSet | Keyed:
    """Wind up, a one-key jab to 85 degrees, recoil: a step a plain B-spline flattens."""
    skel = humanoid17()
    K = len(PUNCH_KEYS)
    ch = np.zeros((K, len(skel), 3))
    ch[:, skel.index(PUNCH_JOINT), PUNCH_AXIS] = PUNCH_VALUES
    ch[:, skel.index("RightForeArm"), PUNCH_AXIS] = 0.5 * PUNCH_VALUES
    ch[:, skel.index("RightArm"), 0] = 80.0
    root = np.tile([0.0, 0.95, 0.0], (K, 1))
    return poseset_from_channels(PUNCH_KEYS, root, ch, keyed)


# --- a graph source for the node tests --------------------------------------------------------

DATASETS: dict[str, object] = {}


def _poses_source(ctx, inputs, params):
    from nodes.anim import Pose

    keyed = DATASETS[params["name"]]
    bump = params["bump"]
    if bump:  # move one keyframe's root: a single-key edit
        k, dy = int(bump[0]), float(bump[1])
        p = keyed[k]
        keyed = keyed.replace(k, Pose(p.skeleton, p.frame, p.root + [0.0, dy, 0.0], p.quats))
    return {"poses": keyed}


def editing_registry():
    """The real node library plus `test.poses`, which emits a registered Keyed poseset."""
    import nodes
    from nodegraph import NodeType, Output, Param, Registry

    reg = Registry()
    nodes.register(reg)
    reg.add(NodeType("test.poses", "test", "A stored poseset.",
                     outputs=(Output("poses", "poseset"),),
                     params=(Param("name", "str", "walk"), Param("bump", "json", [])),
                     compute=_poses_source))
    return reg
