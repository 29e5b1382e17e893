"""Node `rotoscope.camera_rig`: the cameras for triangulation (the rig type is nodes.anim.rig)."""

from __future__ import annotations

from typing import Any

from nodes.anim.rig import METHODS, CameraRig, read_rig, two_view_rig


def _compute(ctx: Any, inputs: dict, params: dict) -> dict:
    from nodegraph import NodeError

    method = params["method"]
    if method == "calibrated":
        if not params["file"]:
            raise NodeError("a calibrated rig needs a rig file (rotograph.rig JSON)")
        try:
            rig = read_rig(params["file"])
        except (OSError, ValueError, KeyError) as exc:
            raise NodeError(f"cannot read rig file {params['file']}: {exc}") from exc
        return {"rig": CameraRig("calibrated", rig.cameras, rig.focal_point)}
    size = (int(params["width"]), int(params["height"]))
    return {"rig": two_view_rig(method, float(params["distance"]), float(params["fov"]), size,
                                focal_point=tuple(params["focal_point"]))}


def _node_types() -> list:
    from nodegraph import NodeType, Output, Param, file_identity

    return [NodeType(
        name="rotoscope.camera_rig", category="rotoscope",
        doc="Cameras for triangulation: orthogonal or perspective front/side pair from "
            "distance and field of view, or a calibrated rig file (rotograph.rig JSON).",
        inputs=(),
        outputs=(Output("rig", "camera_rig"),),
        params=(
            Param("method", "choice", "perspective", choices=METHODS,
                  doc="orthogonal: thesis view frame in pixels; perspective: distance + FOV; "
                      "calibrated: rig file"),
            Param("distance", "float", 4.0, min=0.1, max=100.0, doc="camera to focal point, m"),
            Param("fov", "float", 50.0, min=1.0, max=170.0, doc="horizontal field of view, deg"),
            Param("width", "int", 1280, min=1, max=16384, doc="image width, px"),
            Param("height", "int", 720, min=1, max=16384, doc="image height, px"),
            Param("focal_point", "vec3", [0.0, 0.0, 0.0],
                  doc="the point both cameras aim at (the taped cross), world metres"),
            Param("file", "path", "", widget="file", doc="calibrated rig JSON"),
        ),
        compute=_compute,
        fingerprint=lambda params: file_identity(params["file"]),
    )]


NODE_TYPES = _node_types()
