"""Export speed and fidelity on real mocap (CMU walk_05_01, 598 frames, 31 joints).

python bench/export.py [--json]   (with --json the last line is one JSON object)

Figures: bvh_read_s, bvh_write_s, bvh_roundtrip_max_deg, gltf_write_s, gltf_fk_max_m
(world joint positions from the glTF's node transforms vs our FK), preview_fps (MP4
frames rendered and encoded per second at 640x480), csv_write_s, povray_write_s.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from nodes.anim.bvh import parse_bvh, read_bvh, write_bvh  # noqa: E402
from nodes.output.export_csv import channels_table, csv_text  # noqa: E402
from nodes.output.export_gltf import gltf_document, write_gltf  # noqa: E402
from nodes.output.export_povray import povray_files  # noqa: E402
from nodes.output.render import PreviewOptions, PreviewScene, write_mp4  # noqa: E402

SRC = ROOT.parent / "shared" / "data" / "mocap" / "walk_05_01.bvh"


def _timed(fn, repeat: int = 3):
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def _gltf_fk_error(clip) -> float:
    """Evaluate the document's node hierarchy at every key and compare with our FK."""
    gltf, blob = gltf_document(clip)
    J = len(clip.skeleton)

    def acc(i: int) -> np.ndarray:
        a = gltf.accessors[i]
        v = gltf.bufferViews[a.bufferView]
        width = {"VEC3": 3, "VEC4": 4}[a.type]
        return np.frombuffer(blob, np.float32, a.count * width, v.byteOffset).reshape(-1, width)

    anim = gltf.animations[0]
    rot = {c.target.node: acc(anim.samplers[c.sampler].output) for c in anim.channels
           if c.target.path == "rotation"}
    trans = next(acc(anim.samplers[c.sampler].output) for c in anim.channels
                 if c.target.path == "translation")
    parents = clip.skeleton.parents
    offsets = np.array([gltf.nodes[i].translation for i in range(J)])
    world_r = [None] * J
    pos = np.zeros((clip.n_frames, J, 3))
    for i in range(J):
        r = Rotation.from_quat(rot[i].astype(float))
        if parents[i] < 0:
            world_r[i], pos[:, i] = r, trans
        else:
            world_r[i] = world_r[parents[i]] * r
            pos[:, i] = pos[:, parents[i]] + world_r[parents[i]].apply(offsets[i])
    return float(np.abs(pos - clip.positions()).max())


def main() -> None:
    as_json = "--json" in sys.argv
    figures: dict[str, float] = {}
    figures["bvh_read_s"], (skel, clip) = _timed(lambda: read_bvh(SRC, scale=0.056444))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        figures["bvh_write_s"], path = _timed(lambda: write_bvh(clip, tmp / "w.bvh"))
        back = parse_bvh(path.read_text()).clip
        figures["bvh_roundtrip_max_deg"] = float(np.abs(back.channels - clip.channels).max())
        figures["gltf_write_s"], _ = _timed(lambda: write_gltf(clip, tmp / "w.glb"))
        figures["gltf_fk_max_m"] = _gltf_fk_error(clip)
        figures["csv_write_s"], _ = _timed(lambda: csv_text(*channels_table(clip)))
        figures["povray_write_s"], _ = _timed(lambda: povray_files(clip, tmp / "w.pov"))
        scene = PreviewScene(clip)
        opts = PreviewOptions(view="side", size=(640, 480), label="bench")
        frames = range(0, 240)
        t = time.perf_counter()
        n = write_mp4(tmp / "w.mp4", (scene.render(opts, f) for f in frames), 120.0, (640, 480))
        figures["preview_fps"] = n / (time.perf_counter() - t)
    for k, v in figures.items():
        print(f"{k:24s} {v:.6g}")
    if as_json:
        print(json.dumps(figures))


if __name__ == "__main__":
    main()
