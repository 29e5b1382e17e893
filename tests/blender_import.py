"""Run inside Blender: import a BVH and a glTF, print world bone heads per frame as JSON.

blender -b --factory-startup -noaudio --python-exit-code 6 --python tests/blender_import.py \
    -- OUT.json FPS A.bvh A.gltf [B.bvh B.gltf ...]

OUT.json gets {"A.bvh": {bone: [[x, y, z] per frame]}, "A.gltf": {...}, "meshes": {...}}.

BVH is imported with axis_forward='Y', axis_up='Z', global_scale=1 so file coordinates
arrive 1:1 (file frame i lands on Blender frame 1 + i). glTF import always turns +Y up
into +Z up, (x, y, z) -> (x, -z, y); its key at time t lands on frame t * scene fps.
Works around two Debian faults (see shared notes): the BVH add-on opens files with mode
'rU', and Debian's numpy 1.24 lacks the `numpy.bool` alias the glTF add-on uses.
"""

import builtins
import json
import sys

import bpy
import numpy

numpy.bool = bool  # Debian numpy 1.24 dropped the alias the glTF importer still uses


def _patch_bvh_open() -> None:
    import io_anim_bvh.import_bvh as mod

    real_open = builtins.open

    def open_without_u(file, mode="r", *args, **kwargs):
        return real_open(file, mode.replace("U", ""), *args, **kwargs)

    mod.open = open_without_u  # module-level name lookup finds this before the builtin


def _heads(obj, frames):
    scene = bpy.context.scene
    out = {}
    for f in frames:
        scene.frame_set(f)
        bpy.context.view_layer.update()
        for pb in obj.pose.bones:
            out.setdefault(pb.name, []).append(list(obj.matrix_world @ pb.head))
    return out


def _import_pair(bvh_path: str, gltf_path: str, result: dict) -> None:
    scene = bpy.context.scene
    for obj in list(scene.objects):
        bpy.data.objects.remove(obj, do_unlink=True)
    bpy.ops.import_anim.bvh(filepath=bvh_path, axis_forward="Y", axis_up="Z", global_scale=1.0,
                            rotate_mode="NATIVE")
    bvh_obj = bpy.context.view_layer.objects.active
    n_frames = int(open(bvh_path).read().split("Frames:")[1].split()[0])
    result[bvh_path] = _heads(bvh_obj, [1 + i for i in range(n_frames)])

    before = set(scene.objects)
    bpy.ops.import_scene.gltf(filepath=gltf_path)
    arm = [o for o in scene.objects if o not in before and o.type == "ARMATURE"]
    if len(arm) != 1:
        raise RuntimeError(f"expected one armature from {gltf_path}, got {len(arm)}")
    result[gltf_path] = _heads(arm[0], list(range(n_frames)))
    result.setdefault("meshes", {})[gltf_path] = sum(
        1 for o in scene.objects if o not in before and o.type == "MESH")


def main() -> None:
    argv = sys.argv[sys.argv.index("--") + 1:]
    out_path, fps, pairs = argv[0], int(argv[1]), argv[2:]
    scene = bpy.context.scene
    scene.render.fps = fps
    scene.render.fps_base = 1.0
    _patch_bvh_open()
    result: dict = {}
    for k in range(0, len(pairs), 2):
        _import_pair(pairs[k], pairs[k + 1], result)
    with open(out_path, "w") as fh:
        json.dump(result, fh)


main()
