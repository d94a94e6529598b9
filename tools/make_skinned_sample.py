"""Writes tests/data/blender_two_bone.glb and its reference poses with Blender's own glTF
exporter, so that the skinning in unicalib is checked against a third-party tool.

Run: blender -b --factory-startup --python tools/make_skinned_sample.py
(Debian: apt-get install blender; made with Blender 3.4.1.)

The model: an open tube 2 m long along +z (9 rings of 12 vertices) skinned to a two-bone
armature ("upper" 0..1 m, "lower" 1..2 m) with weights blended over 0.75..1.25 m. The armature
object walks 1.2 m along +x in one second while the bones bend about x (upper to 30 deg, lower
to 60 deg and back). The reference file holds, for a few frames, every vertex of the tube as
Blender's depsgraph evaluates it (world coordinates, z up: the frame unicalib's loader maps
glTF's y-up back to).
"""
import json
import math
import os

import bpy

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "data")
FPS = 24

bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.preferences.addon_enable(module="io_scene_gltf2")
scene = bpy.context.scene
scene.render.fps = FPS
scene.frame_start = 0
scene.frame_end = FPS

# The tube.
rings, around, radius = 9, 12, 0.25
verts = [
    (radius * math.cos(2 * math.pi * k / around), radius * math.sin(2 * math.pi * k / around), 2.0 * r / (rings - 1))
    for r in range(rings)
    for k in range(around)
]
faces = [
    (r * around + k, r * around + (k + 1) % around, (r + 1) * around + (k + 1) % around, (r + 1) * around + k)
    for r in range(rings - 1)
    for k in range(around)
]
mesh = bpy.data.meshes.new("tube")
mesh.from_pydata(verts, [], faces)
mesh.update()
tube = bpy.data.objects.new("tube", mesh)
scene.collection.objects.link(tube)
mat = bpy.data.materials.new("cloth")
mat.use_nodes = True
mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (0.2, 0.3, 0.8, 1.0)
mesh.materials.append(mat)

# The armature.
arm_data = bpy.data.armatures.new("skeleton")
arm = bpy.data.objects.new("walker", arm_data)
scene.collection.objects.link(arm)
bpy.context.view_layer.objects.active = arm
bpy.ops.object.mode_set(mode="EDIT")
upper = arm_data.edit_bones.new("upper")
upper.head, upper.tail = (0, 0, 0), (0, 0, 1)
lower = arm_data.edit_bones.new("lower")
lower.head, lower.tail = (0, 0, 1), (0, 0, 2)
lower.parent = upper
lower.use_connect = True
bpy.ops.object.mode_set(mode="OBJECT")

# Weights: all "upper" below 0.75 m, all "lower" above 1.25 m, linear between.
g_upper = tube.vertex_groups.new(name="upper")
g_lower = tube.vertex_groups.new(name="lower")
for i, (_, _, z) in enumerate(verts):
    w = min(1.0, max(0.0, (z - 0.75) / 0.5))
    if w < 1.0:
        g_upper.add([i], 1.0 - w, "REPLACE")
    if w > 0.0:
        g_lower.add([i], w, "REPLACE")
tube.parent = arm
mod = tube.modifiers.new("skin", "ARMATURE")
mod.object = arm

# The animation.
arm.location = (0, 0, 0)
arm.keyframe_insert("location", frame=0)
arm.location = (1.2, 0, 0)
arm.keyframe_insert("location", frame=FPS)
for name, bends in (("upper", (0, 15, 30)), ("lower", (0, 60, 0))):
    pb = arm.pose.bones[name]
    pb.rotation_mode = "XYZ"
    for frame, deg in zip((0, FPS // 2, FPS), bends):
        pb.rotation_euler = (math.radians(deg), 0, 0)
        pb.keyframe_insert("rotation_euler", frame=frame)

os.makedirs(OUT, exist_ok=True)
bpy.ops.export_scene.gltf(
    filepath=os.path.join(OUT, "blender_two_bone.glb"),
    export_format="GLB",
    export_animations=True,
    export_skins=True,
    export_yup=True,
    export_apply=False,
)

poses = []
for frame in (0, 5, 12, 17, FPS):
    scene.frame_set(frame)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    ev = tube.evaluated_get(depsgraph)
    m = ev.to_mesh()
    world = ev.matrix_world
    poses.append(
        {
            "frame": frame,
            "time": frame / FPS,
            "vertices": [list(world @ v.co) for v in m.vertices],
        }
    )
    ev.to_mesh_clear()
with open(os.path.join(OUT, "blender_two_bone_poses.json"), "w") as f:
    json.dump({"generator": "Blender " + bpy.app.version_string, "fps": FPS, "poses": poses}, f)
print("wrote", OUT)
