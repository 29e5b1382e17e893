"""Node `output.export_gltf_rig`: the motion onto the user's own glTF character.

The clip must be on the skeleton `rotoscope.skeleton` read from that same file (source
`gltf`): its joints and rest pose are the file's, so this is retargeting by construction.
The file is copied with its meshes, skin weights, materials and other animations, and the
motion is added as one more animation (`nodes.anim.gltf_rig`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from nodegraph import NodeError, Param, file_identity

from .common import export_node


def _render(clip: Any, path: Path, params: Any) -> dict[Path, bytes]:
    from nodes.anim.gltf_rig import GltfRigError, animate_rig_files

    if not params["rig"]:
        raise NodeError("no rig file: give the .glb/.gltf the skeleton was read from")
    try:
        files = animate_rig_files(params["rig_path"], clip, path, params["name"] or "rotograph")
    except (GltfRigError, OSError) as exc:
        raise NodeError(str(exc)) from None
    return dict(sorted(files.items(), key=lambda kv: kv[0].suffix != ".bin"))


def _with_rig_path(p: Any) -> dict:
    d = dict(p)
    d["rig_path"] = d["rig"]
    return d


_EXPORT = export_node(
    "output.export_gltf_rig",
    doc="Write the clip onto the user's own glTF character (the file the skeleton was "
        "read from): its meshes, skin weights and materials kept, the motion added as an "
        "animation. .glb, or .gltf with a .bin beside it.",
    render=lambda clip, path, p: _render(clip, path, _with_rig_path(p)),
    ext=lambda p: "." + p["format"], suffixes=(".glb", ".gltf"),
    files_doc="written paths (.glb, or .gltf and .bin)",
    params=(Param("rig", "path", "", widget="file",
                  doc="the character's .glb/.gltf (rotoscope.skeleton source 'gltf')"),
            Param("format", "choice", "glb", choices=("glb", "gltf"),
                  doc="used when the file name has no suffix"),
            Param("name", "str", "", doc="animation name; empty = rotograph")))
# the character file is read too: a changed rig re-runs the export
EXPORT_GLTF_RIG = dataclasses.replace(_EXPORT, fingerprint=lambda p: file_identity(p["rig"]))


NODE_TYPES = [EXPORT_GLTF_RIG]
