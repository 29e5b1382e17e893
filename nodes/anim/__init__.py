"""Shared animation types, defined once and imported by every stage."""

from .motion import (
    CARRIED,
    HAND_SET,
    REST,
    SOLVED,
    Clip,
    Pose,
    PoseSet,
    euler_to_quats,
    forward_kinematics,
    quats_to_euler,
    unwrap_degrees,
    world_rotations,
)
from .skeleton import DEFAULT_ORDER, SKELETONS, Joint, Skeleton, humanoid17

__all__ = [
    "CARRIED", "HAND_SET", "REST", "SOLVED", "Clip", "Pose", "PoseSet", "euler_to_quats",
    "forward_kinematics", "quats_to_euler", "unwrap_degrees", "world_rotations",
    "DEFAULT_ORDER", "SKELETONS", "Joint", "Skeleton", "humanoid17",
]
