"""Node `output.export_bvh`: the clip as a BVH file (DESIGN §4 "Motion out")."""

from __future__ import annotations

from typing import Any

from nodegraph import Context, Input, NodeError, NodeType, Output, Param
from nodes.anim.bvh import bvh_text

from .common import (
    OVERWRITE_PARAM,
    ctx_output_path,
    filename_param,
    remember_written,
    write_files,
    written_fingerprint,
)

NAME = "output.export_bvh"


def _compute(ctx: Context, inputs: dict[str, Any], params: dict[str, Any]) -> dict[str, Any]:
    clip = inputs["clip"]
    if clip is None:
        raise NodeError("no clip to export")
    path = ctx_output_path(ctx, params["filename"], ".bvh")
    if path.suffix.lower() != ".bvh":
        raise NodeError(f"a BVH file name must end in .bvh, got {path.name!r}")
    ctx.report(0, 1, "formatting")
    files = write_files({path: bvh_text(clip, params["unit"])}, ctx.node_id,
                        params["overwrite"], ctx.report)
    remember_written(NAME, params, files)
    return {"files": files}


EXPORT_BVH = NodeType(
    name=NAME, category="output",
    doc="Write the clip as BVH: OFFSETs are the rest pose, root CHANNELS 6, joints CHANNELS 3 "
        "in each joint's order, an End Site on every leaf, Y-up, Frame Time = 1/fps.",
    inputs=(Input("clip", "clip", doc="motion to write"),),
    outputs=(Output("files", "files", doc="the written .bvh path"),),
    params=(filename_param(), Param("unit", "choice", "cm", choices=("cm", "m"),
                                    doc="file units"), OVERWRITE_PARAM),
    compute=_compute, fingerprint=written_fingerprint(NAME))

NODE_TYPES = [EXPORT_BVH]
