"""Colours: node states, viewer strokes (RGBA 0-255); node title colours come from the
categories the packs declare (Registry.add_category), else OTHER_CATEGORY."""

from __future__ import annotations

OTHER_CATEGORY = (100, 100, 110)
STATUS = {
    "cached": (120, 200, 120), "dirty": (220, 190, 80), "idle": (150, 150, 170),
    "evaluating": (90, 170, 250),
    "error": (240, 80, 70), "bypassed": (170, 170, 170), "muted": (120, 120, 120),
    "placeholder": (200, 120, 220),
}
STATUS_BADGE = {"cached": "ok", "dirty": "dirty", "idle": "idle: Export runs it",
                "evaluating": "running", "error": "ERROR", "bypassed": "bypass", "muted": "muted",
                "placeholder": "unknown type"}
LEVEL = {"info": (200, 200, 200), "warning": (230, 190, 80), "error": (250, 110, 100)}
STROKE = (255, 220, 60, 255)
SELECTED = (80, 255, 255, 255)
ONION = (200, 200, 200, 90)
SUGGESTED = (255, 160, 60, 255)
GRID = (90, 90, 100, 255)
