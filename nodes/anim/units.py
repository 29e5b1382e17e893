"""Length units files are written in, as metres per file unit: one table for every reader
(BVH, calibrations, the scale checks), so a unit named in one message means the same
everywhere. Imports nothing of rotograph's, so any module may use it."""

from __future__ import annotations

METRIC = {"m": 1.0, "cm": 0.01, "mm": 0.001}
# skeletons also come in inches (3ds Max and Maya scenes) and CMU's ASF units (1/0.45 in)
FIGURE_UNITS = {**METRIC, "in": 0.0254, "cmu": 0.056444}
