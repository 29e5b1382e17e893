"""Node `output.export_bvh`: the clip as a BVH file (docs/design.md §5 "File formats")."""

from __future__ import annotations

from nodegraph import Param
from nodes.anim.bvh import bvh_text

from .common import export_node

EXPORT_BVH = export_node(
    "output.export_bvh",
    doc="Write the clip as BVH: OFFSETs are the rest pose, root CHANNELS 6, joints CHANNELS 3 "
        "in each joint's order, an End Site on every leaf, Y-up, Frame Time = 1/fps.",
    render=lambda clip, path, p: {path: bvh_text(clip, p["unit"])},
    ext=".bvh", suffixes=(".bvh",), files_doc="the written .bvh path",
    params=(Param("unit", "choice", "cm", choices=("cm", "m"), doc="file units"),))

NODE_TYPES = [EXPORT_BVH]
