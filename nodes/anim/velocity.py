"""The `velocity` port value V(t) (distance travelled along the direction of travel) and
the support-foot method that measures it from poses (thesis §4.3, Fig. 4.6)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.interpolate import PchipInterpolator

from .motion import Clip, PoseSet, forward_kinematics
from .skeleton import Skeleton

ARROWS, POSES, TRAJECTORY = "arrows", "poses", "trajectory"  # where a curve came from


AXES3 = {"+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0), "+x": (1.0, 0.0, 0.0),
         "-x": (-1.0, 0.0, 0.0)}


DEFAULT_FEET = ("LeftFoot", "RightFoot")


@dataclass(frozen=True, eq=False)
class Velocity:
    """V(t): distance travelled (metres) at source frames, with the root's floor height."""

    frames: np.ndarray  # (K,) source frames, increasing
    distance: np.ndarray  # (K,) accumulated distance, V(frames[0]) = 0
    fps: float = 30.0
    height: np.ndarray | None = None  # (K,) root height above the floor
    support: tuple[str, ...] = ()  # support foot of each interval (K-1), "" when unknown
    source: str = POSES

    def __post_init__(self) -> None:
        f = np.asarray(self.frames, dtype=np.float64).ravel()
        d = np.asarray(self.distance, dtype=np.float64).ravel()
        if f.size < 2 or f.shape != d.shape:
            raise ValueError(f"a velocity curve needs >= 2 matching frames and distances, "
                             f"got {f.shape} and {d.shape}")
        if np.any(np.diff(f) <= 0):
            raise ValueError("velocity curve frames must increase")
        object.__setattr__(self, "frames", f)
        object.__setattr__(self, "distance", d)
        if self.height is not None:
            object.__setattr__(self, "height", np.asarray(self.height, float).ravel())

    @property
    def times(self) -> np.ndarray:
        return (self.frames - self.frames[0]) / self.fps

    @property
    def stride(self) -> float:
        """Distance covered from the first keyframe to the last."""
        return float(self.distance[-1] - self.distance[0])

    @cached_property
    def _curve(self) -> PchipInterpolator:
        # Monotone cubic: a forward-only walk never appears to step back between keys.
        return PchipInterpolator(self.frames, self.distance, extrapolate=True)

    def distance_at(self, frames: np.ndarray | float) -> np.ndarray:
        return self._curve(np.asarray(frames, dtype=np.float64))

    def speed_at(self, frames: np.ndarray | float) -> np.ndarray:
        """dV/dt in metres per second."""
        return self._curve(np.asarray(frames, dtype=np.float64), nu=1) * self.fps

    def height_at(self, frames: np.ndarray | float) -> np.ndarray | None:
        if self.height is None:
            return None
        return PchipInterpolator(self.frames, self.height)(np.asarray(frames, float))

    def content_key(self) -> bytes:
        h = b"" if self.height is None else self.height.tobytes()
        return (self.frames.tobytes() + self.distance.tobytes() + h
                + repr((self.fps, self.support, self.source)).encode())


def foot_indices(skeleton: Skeleton, feet: tuple[str, ...] = DEFAULT_FEET) -> list[int]:
    missing = [f for f in feet if f not in skeleton]
    if missing:
        raise ValueError(f"skeleton {skeleton.name!r} has no foot joint(s) {', '.join(missing)}")
    return [skeleton.index(f) for f in feet]


def foot_contact(skeleton: Skeleton, pos: np.ndarray, tips: np.ndarray,
                 feet: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Ground points (F, nf, 3) (the ankles) and contact heights (F, nf).

    A foot touches down with its heel (the ankle dropped by the foot's rest height) or
    its toe (the link's tip), whichever is lower."""
    drop = np.array([abs(min(0.0, float(skeleton.tip_offsets[i][1]))) for i in feet])
    ankles = pos[:, feet]
    heel = ankles[..., 1] - drop
    toe = tips[:, feet, 1]
    return ankles, np.minimum(heel, toe)


def travel_from_feet(root: np.ndarray, feet_pos: np.ndarray, feet_h: np.ndarray,
                     direction: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """V at each sample with the support foot fixed (thesis Fig. 4.6).

    root (K, 3), feet_pos (K, nf, 3), feet_h (K, nf), direction (3,). For each interval
    the support foot is the one whose higher end stays lowest; the body advanced by as
    much as that foot fell behind it."""
    rel = np.einsum("kfi,i->kf", feet_pos - root[:, None, :], direction)
    worst = np.maximum(feet_h[:-1], feet_h[1:])  # (K-1, nf)
    support = np.argmin(worst, axis=1)
    idx = np.arange(len(support))
    step = rel[idx, support] - rel[idx + 1, support]
    return np.concatenate([[0.0], np.cumsum(step)]), support.tolist()


def _fk(skeleton: Skeleton, root: np.ndarray, quats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return forward_kinematics(skeleton, root, quats, with_tips=True)  # type: ignore[return-value]


def velocity_from_poses(poses: PoseSet, *, axis: str = "+z", fps: float = 30.0,
                        feet: tuple[str, ...] = DEFAULT_FEET) -> Velocity:
    """V(t) from the keyframe poses, support foot fixed; heights put the lower foot on
    the floor."""
    skel = poses.skeleton
    fi = foot_indices(skel, feet)
    pos, tips = _fk(skel, poses.roots(), poses.quats())
    ankles, h = foot_contact(skel, pos, tips, fi)
    dist, sup = travel_from_feet(pos[:, 0], ankles, h, np.array(AXES3[axis]))
    height = pos[:, 0, 1] - h.min(axis=1)
    return Velocity(poses.frames, dist, fps, height, tuple(feet[i] for i in sup), POSES)


def velocity_from_clip(clip: Clip, direction2: tuple[float, float] = (0.0, 1.0),
                       feet: tuple[str, ...] = DEFAULT_FEET) -> Velocity:
    """V at every frame of a clip: its root's travel when the root moves, else (a cycle
    animated in place) the support-foot method."""
    d3 = np.array([direction2[0], 0.0, direction2[1]])
    along = clip.root @ d3
    if abs(along[-1] - along[0]) > 1e-3:
        return Velocity(np.arange(clip.n_frames), along - along[0], clip.fps, source="root")
    skel = clip.skeleton
    fi = foot_indices(skel, feet)
    pos, tips = _fk(skel, clip.root, clip.quats)
    ankles, h = foot_contact(skel, pos, tips, fi)
    dist, sup = travel_from_feet(pos[:, 0], ankles, h, d3)
    return Velocity(np.arange(clip.n_frames), dist, clip.fps, None,
                    tuple(feet[i] for i in sup), POSES)
