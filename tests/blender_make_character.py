"""Run inside Blender: build a small character the way a user would (an armature of 14
bones, Z-up, facing -Y; a body of cylinders bound with automatic weights; a material)
and export it with Blender's own glTF exporter, skins on, no animation.

blender -b --factory-startup -noaudio --python-exit-code 6 --python \
    tests/blender_make_character.py -- OUT.glb
"""

import sys

import bpy
import numpy
from mathutils import Vector

numpy.bool = bool
out = sys.argv[sys.argv.index("--") + 1]  # the .glb to write
for o in list(bpy.data.objects):
    bpy.data.objects.remove(o, do_unlink=True)
arm_data = bpy.data.armatures.new("Rig")
arm = bpy.data.objects.new("Rig", arm_data)
bpy.context.scene.collection.objects.link(arm)
bpy.context.view_layer.objects.active = arm
bpy.ops.object.mode_set(mode="EDIT")
# Blender Z-up: (x, y, z) with the figure facing -Y
spec = [
    ("pelvis", None, (0, 0, 1.0), (0, 0, 1.12)),
    ("spine", "pelvis", (0, 0, 1.12), (0, 0, 1.35)),
    ("neck", "spine", (0, 0, 1.35), (0, 0, 1.5)),
    ("head", "neck", (0, 0, 1.5), (0, 0, 1.72)),
    ("arm.L", "spine", (0.18, 0, 1.42), (0.45, 0, 1.42)),
    ("forearm.L", "arm.L", (0.45, 0, 1.42), (0.7, 0, 1.42)),
    ("arm.R", "spine", (-0.18, 0, 1.42), (-0.45, 0, 1.42)),
    ("forearm.R", "arm.R", (-0.45, 0, 1.42), (-0.7, 0, 1.42)),
    ("thigh.L", "pelvis", (0.1, 0, 0.95), (0.1, 0, 0.52)),
    ("shin.L", "thigh.L", (0.1, 0, 0.52), (0.1, 0, 0.1)),
    ("foot.L", "shin.L", (0.1, 0, 0.1), (0.1, -0.15, 0.02)),
    ("thigh.R", "pelvis", (-0.1, 0, 0.95), (-0.1, 0, 0.52)),
    ("shin.R", "thigh.R", (-0.1, 0, 0.52), (-0.1, 0, 0.1)),
    ("foot.R", "shin.R", (-0.1, 0, 0.1), (-0.1, -0.15, 0.02)),
]
eb = arm_data.edit_bones
for name, parent, head, tail in spec:
    b = eb.new(name)
    b.head, b.tail = head, tail
    if parent:
        b.parent = eb[parent]
        b.use_connect = tuple(eb[parent].tail) == tuple(head)
bpy.ops.object.mode_set(mode="OBJECT")
# a body: one cylinder per bone, joined, bound with automatic weights
parts = []
for _name, _parent, head, tail in spec:
    h, t = numpy.array(head), numpy.array(tail)
    L = float(numpy.linalg.norm(t - h))
    bpy.ops.mesh.primitive_cylinder_add(vertices=12, radius=0.05, depth=L,
                                        location=tuple((h + t) / 2))
    ob = bpy.context.active_object
    d = (t - h) / L
    ob.rotation_mode = "QUATERNION"
    ob.rotation_quaternion = Vector((0, 0, 1)).rotation_difference(Vector(tuple(d)))
    parts.append(ob)
bpy.ops.object.select_all(action="DESELECT")
for ob in parts:
    ob.select_set(True)
bpy.context.view_layer.objects.active = parts[0]
bpy.ops.object.join()
body = bpy.context.active_object
body.name = "Body"
mat = bpy.data.materials.new("Skin")
mat.diffuse_color = (0.8, 0.6, 0.5, 1)
body.data.materials.append(mat)
body.select_set(True)
arm.select_set(True)
bpy.context.view_layer.objects.active = arm
bpy.ops.object.parent_set(type="ARMATURE_AUTO")
bpy.ops.export_scene.gltf(filepath=out, export_format="GLB", export_skins=True,
                          export_animations=False)
