"""Run inside Blender: add Rigify's human metarig (159 bones: spine .. spine.006, whose
neck and head are more "spine", shoulder.L clavicles, face and finger bones) as a user
starts a character, bind a cube to it, key one bone, and export it with Blender's own BVH
and glTF exporters.

blender -b --factory-startup -noaudio --python-exit-code 6 --python \
    tests/blender_rigify.py -- OUT_STEM     (writes OUT_STEM.bvh and OUT_STEM.glb)

Debian's numpy 1.24 lacks `numpy.bool`, which the glTF exporter uses. The cube's vertices
go to every bone's group (with empty groups, Blender 3.4's exporter fails on the skin)."""

import math
import sys

import addon_utils
import bpy
import numpy

numpy.bool = bool
out = sys.argv[sys.argv.index("--") + 1]
for o in list(bpy.data.objects):
    bpy.data.objects.remove(o, do_unlink=True)
addon_utils.enable("rigify")
bpy.ops.object.armature_human_metarig_add()
arm = bpy.context.view_layer.objects.active
bpy.ops.mesh.primitive_cube_add(size=0.3, location=(0, 0, 1.0))
cube = bpy.context.view_layer.objects.active
cube.select_set(True)
arm.select_set(True)
bpy.context.view_layer.objects.active = arm
bpy.ops.object.parent_set(type="ARMATURE_NAME")
for g in cube.vertex_groups:
    g.add(list(range(len(cube.data.vertices))), 1.0 / len(cube.vertex_groups), "REPLACE")
bpy.ops.object.mode_set(mode="POSE")
for f in (1, 10):
    bpy.context.scene.frame_set(f)
    pb = arm.pose.bones["forearm.L"]
    pb.rotation_mode = "XYZ"
    pb.rotation_euler = (0, 0, math.radians(f * 3))
    pb.keyframe_insert("rotation_euler")
bpy.ops.object.mode_set(mode="OBJECT")
bpy.context.scene.frame_start, bpy.context.scene.frame_end = 1, 10
bpy.ops.object.select_all(action="DESELECT")
arm.select_set(True)
bpy.context.view_layer.objects.active = arm
bpy.ops.export_anim.bvh(filepath=out + ".bvh", frame_start=1, frame_end=10)
bpy.ops.object.select_all(action="SELECT")
bpy.ops.export_scene.gltf(filepath=out + ".glb", export_format="GLB")
