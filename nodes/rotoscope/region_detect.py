"""Detection inside a box of a view's frame, for person_select's `redetect`: the footage
opened once per view, every answer cached on disk by (video content, frame, model, box)
beside the whole-frame detections (pose_detector.RegionCache), so a re-run costs only
the reading."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from .pose_detector import (
    Box,
    FrameDetection,
    Polygon,
    RegionCache,
    detect_in_box,
    detections_key,
)
from .video_source import FootageError, open_source


class RegionDetector:
    """`(view, source frame, box) -> FrameDetection` over the views' videos; the model
    loads only when a box is not cached. `run` counts the boxes the model ran on."""

    def __init__(self, paths: Mapping[str, Path], cache_dir: Path,
                 detector: Callable[[], Callable[[Any], FrameDetection]]):
        self.paths, self.cache_dir, self.detector = dict(paths), cache_dir, detector
        self._open: dict[str, tuple[Any, RegionCache]] = {}
        self.run = 0
        self.asked = 0

    def _view(self, view: str) -> tuple[Any, RegionCache]:
        if view not in self._open:
            src = open_source(str(self.paths[view]))
            key = detections_key(self.paths[view], src)  # as the whole frames are keyed
            self._open[view] = (src, RegionCache(self.cache_dir, key))
        return self._open[view]

    def __call__(self, view: str, frame: int, box: Box,
                 mask: Polygon | None = None) -> FrameDetection:
        src, cache = self._view(view)
        self.asked += 1
        hit = cache.get(frame, box, mask)
        if hit is None:
            try:
                img = src.frame(frame)
            except FootageError:  # a damaged frame: nobody found there (not cached)
                return FrameDetection(None, None)
            hit = detect_in_box(self.detector(), img, box, mask)
            cache.put(frame, box, hit, mask)
            self.run += 1
            if self.run % 25 == 0:
                cache.save()  # an interrupted run keeps what it detected
        return hit

    def close(self) -> None:
        for src, cache in self._open.values():
            cache.save()
            src.close()
        self._open.clear()
