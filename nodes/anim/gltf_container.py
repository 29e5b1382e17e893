"""A glTF document and its buffer as the files to write: one .glb, or .gltf JSON + .bin."""

from __future__ import annotations

import json
from pathlib import Path

import pygltflib


def gltf_container_files(gltf: pygltflib.GLTF2, blob: bytes | bytearray,
                         path: Path) -> dict[Path, bytes]:
    """{path: bytes} for .glb, {path: JSON, path.bin: buffer} for .gltf; nothing touches
    the disk. Raises ValueError for any other suffix."""
    suffix = path.suffix.lower()
    if suffix == ".glb":
        gltf.buffers[0].uri = None
        gltf.set_binary_blob(bytes(blob))
        return {path: b"".join(gltf.save_to_bytes())}
    if suffix != ".gltf":
        raise ValueError(f"glTF file must end in .gltf or .glb, got {path.name!r}")
    bin_path = path.with_suffix(".bin")
    gltf.buffers[0].uri = bin_path.name
    text = json.dumps(json.loads(gltf.gltf_to_json()), indent=1)
    return {path: text.encode("utf-8"), bin_path: bytes(blob)}
