"""Run inside Blender: import a BVH (cm) and export it again with Blender's own BVH
exporter, which has no axis option and writes Blender's Z-up world in metres.

blender -b --factory-startup -noaudio --python-exit-code 6 --python \
    tests/blender_bvh_export.py -- IN.bvh OUT.bvh

Works around Debian's BVH add-on opening files with mode 'rU' (see the shared notes)."""

import builtins
import sys

import bpy
import io_anim_bvh.import_bvh as importer

_open = builtins.open
importer.open = lambda f, mode="r", *a, **k: _open(f, mode.replace("U", ""), *a, **k)


def main() -> None:
    src, dst = sys.argv[sys.argv.index("--") + 1:][:2]
    for obj in list(bpy.context.scene.objects):
        bpy.data.objects.remove(obj, do_unlink=True)
    bpy.ops.import_anim.bvh(filepath=src, global_scale=0.01, frame_start=1,
                            use_fps_scale=False, rotate_mode="NATIVE")
    obj = bpy.context.view_layer.objects.active
    first, last = (int(v) for v in obj.animation_data.action.frame_range)
    bpy.ops.export_anim.bvh(filepath=dst, frame_start=first, frame_end=last,
                            rotate_mode="NATIVE", root_transform_only=False)


main()
