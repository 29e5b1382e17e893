"""Run inside Blender: import one glTF character, print per key frame the world heads of
its pose bones and the evaluated (deformed) mesh vertices, as JSON.

blender -b --factory-startup -noaudio --python-exit-code 6 --python tests/blender_rig.py \
    -- OUT.json FPS FRAMES A.glb

glTF import turns +Y up into +Z up, (x, y, z) -> (x, -z, y); a key at time t lands on
frame t * scene fps. Debian's numpy 1.24 lacks `numpy.bool`, which the importer uses.
"""

import json
import sys

import bpy
import numpy

numpy.bool = bool


def main() -> None:
    argv = sys.argv[sys.argv.index("--") + 1:]
    out_path, fps, frames, path = argv[0], int(argv[1]), int(argv[2]), argv[3]
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = fps, 1.0
    for obj in list(scene.objects):
        bpy.data.objects.remove(obj, do_unlink=True)
    bpy.ops.import_scene.gltf(filepath=path)
    arm = [o for o in scene.objects if o.type == "ARMATURE"]
    meshes = [o for o in scene.objects if o.type == "MESH"]
    if len(arm) != 1 or not meshes:
        raise RuntimeError(f"expected one armature and a mesh, got {len(arm)}, {len(meshes)}")
    heads, verts = {}, []
    for f in range(frames):
        scene.frame_set(f)
        bpy.context.view_layer.update()
        for pb in arm[0].pose.bones:
            heads.setdefault(pb.name, []).append(list(arm[0].matrix_world @ pb.head))
        dg = bpy.context.evaluated_depsgraph_get()
        ev = meshes[0].evaluated_get(dg)
        mesh = ev.to_mesh()
        verts.append([list(meshes[0].matrix_world @ v.co) for v in mesh.vertices])
        ev.to_mesh_clear()
    result = {"heads": heads, "verts": verts,
              "materials": sorted(m.name for m in bpy.data.materials),
              "actions": sorted(a.name for a in bpy.data.actions)}
    with open(out_path, "w") as fh:
        json.dump(result, fh)


main()
