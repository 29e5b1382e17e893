"""What every export node shares: its declaration (clip in, files out, filename and
overwrite params) and how rotograph recognises its own files without a manifest.

Where files go, whose files may be replaced and how they land is the engine's one write
path (`nodegraph/outputs.py`, reached as `ctx.outputs(...)`); the engine also notices a
written file deleted or edited since and runs the writer again (per node)."""

from __future__ import annotations

import json
import struct
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from nodegraph import Context, Input, NodeError, NodeType, Output, Param
from nodegraph.outputs import MANIFEST, output_path, read_manifest, write_files
from nodegraph.outputs import written_by_us as _written_by_us

__all__ = ["MANIFEST", "OVERWRITE_PARAM", "SIGNATURE", "export_node", "filename_param",
           "has_signature", "output_path", "read_manifest", "write_files", "written_by_us"]

SIGNATURE = "rotograph"  # appears in the first line / generator field of our own files

OVERWRITE_PARAM = Param("overwrite", "bool", False,
                        doc="replace files that rotograph did not write (or that were edited)")


def filename_param(default: str = "", doc: str = "",
                   suffixes: tuple[str, ...] | None = None) -> Param:
    """The output file name param; `suffixes`: those the writer writes, so a name with
    another is refused before the graph runs."""
    return Param("filename", "str", default, widget="file", suffixes=suffixes,
                 doc=doc or "file name under the output folder (--out); empty = <node id>; "
                            "a name outside it needs `rotograph run --allow-outside`")


# --- our own files -------------------------------------------------------------------

def _gltf_generator(path: Path) -> str | None:
    """asset.generator of a .gltf or .glb file, None when it cannot be read."""
    try:
        if path.stat().st_size > 256 * 2**20:
            return None
        raw = path.read_bytes()
        if path.suffix.lower() == ".glb":
            if raw[:4] != b"glTF" or len(raw) < 20:
                return None
            (length,) = struct.unpack_from("<I", raw, 12)
            raw = raw[20:20 + length]
        doc = json.loads(raw.decode("utf-8"))
        return str(doc.get("asset", {}).get("generator"))
    except (OSError, ValueError, UnicodeDecodeError, AttributeError, struct.error):
        return None


def has_signature(path: Path) -> bool:
    """A glTF whose asset.generator is "rotograph", a POV-Ray file whose first line is our
    header comment: ours even where no manifest says so."""
    suffix = path.suffix.lower()
    if suffix in (".glb", ".gltf"):
        return _gltf_generator(path) == SIGNATURE
    if suffix in (".pov", ".inc", ".ini"):
        try:
            with open(path, "rb") as fh:
                first = fh.readline(4096)
        except OSError:
            return False
        return first.startswith(b"; " + SIGNATURE.encode()) \
            or first.startswith(b"// " + SIGNATURE.encode())
    return False


def written_by_us(path: str | Path) -> bool:
    """True when `path` does not exist or holds bytes rotograph wrote."""
    return _written_by_us(path, has_signature)


# --- the export node -----------------------------------------------------------------

Render = Callable[[Any, Path, Mapping[str, Any]], Mapping[Path, bytes | str]]


def export_node(name: str, doc: str, render: Render, ext: str | Callable[[Mapping], str],
                suffixes: tuple[str, ...], files_doc: str,
                params: tuple[Param, ...] = ()) -> NodeType:
    """An `output.*` node: clip in, `files` out; `render(clip, path, params)` gives
    {path: bytes or text} for the chosen file (nothing touches the disk there), and the
    files land through the one write path, all or none."""

    def compute(ctx: Context, inputs: dict[str, Any], p: dict[str, Any]) -> dict[str, Any]:
        clip = inputs["clip"]
        if clip is None:
            raise NodeError("no clip to export")
        with ctx.outputs(p["overwrite"], has_signature) as out:
            path = out.path(p["filename"], ext(p) if callable(ext) else ext, suffixes)
            ctx.report(0, 1, "formatting")
            out.put_many(render(clip, path, p))
        return {"files": out.files}

    return NodeType(
        name=name, category="output", doc=doc,
        inputs=(Input("clip", "clip", doc="motion to write"),),
        outputs=(Output("files", "files", doc=files_doc),),
        params=(filename_param(suffixes=suffixes), *params, OVERWRITE_PARAM),
        compute=compute)
