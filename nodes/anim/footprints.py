"""The `footprints` port value: where the feet were planted on the floor, and where they
went through it (found by node `editing.footprints`)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Footprint:
    foot: str  # joint name
    side: str  # "left" | "right" | ""
    start: int  # first planted frame
    end: int  # last planted frame
    position: tuple[float, float]  # [x, z] where the foot was put down (the ankle)
    heading: float  # degrees of yaw about +Y, 0 = toes toward +Z
    at_keyframe: bool  # contact seen at a keyframe (else only between keyframes)


@dataclass(frozen=True)
class Penetration:
    foot: str
    frame: float  # clip frame (fractional between frames) of the deepest point
    time: float  # seconds
    depth: float  # metres below the floor (positive)
    between_frames: bool  # found only at the finer time steps


@dataclass(frozen=True, eq=False)
class Footprints:
    prints: tuple[Footprint, ...]
    penetrations: tuple[Penetration, ...]
    fps: float
    floor: float = 0.0

    def of(self, foot: str) -> list[Footprint]:
        return [p for p in self.prints if p.foot == foot]

    def content_key(self) -> bytes:
        return repr((self.prints, self.penetrations, self.fps, self.floor)).encode()

    def to_json(self) -> dict:
        return {"format": "rotograph.footprints", "version": 1, "fps": self.fps,
                "floor": self.floor,
                "prints": [p.__dict__ for p in self.prints],
                "penetrations": [p.__dict__ for p in self.penetrations]}
