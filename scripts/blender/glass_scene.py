# Makes the glass_scene example's glTF file with Blender's own exporter, so the tests and the
# example read what a real exporter writes (KHR_materials_transmission, KHR_materials_ior,
# a metallic mirror, a sun through KHR_lights_punctual).
#
#   blender -b --factory-startup --python scripts/blender/glass_scene.py -- assets/models/glass_scene.glb
#
# Debian's blender 3.4.1 made the committed file.
import sys

import bpy

out = sys.argv[sys.argv.index("--") + 1]

bpy.ops.wm.read_factory_settings(use_empty=True)


def principled(name, color, metallic=0.0, roughness=0.5, transmission=0.0, ior=1.45):
    m = bpy.data.materials.new(name)
    m.use_nodes = True
    p = m.node_tree.nodes["Principled BSDF"]
    p.inputs["Base Color"].default_value = (*color, 1.0)
    p.inputs["Metallic"].default_value = metallic
    p.inputs["Roughness"].default_value = roughness
    p.inputs["Transmission"].default_value = transmission
    p.inputs["IOR"].default_value = ior
    return m


def add(obj, material):
    obj.data.materials.append(material)
    return obj


# Blender is Z-up; the exporter turns it into glTF's Y-up.
bpy.ops.mesh.primitive_plane_add(size=8.0, location=(0.0, 0.0, 0.0))
add(bpy.context.object, principled("Floor", (0.45, 0.42, 0.38), roughness=0.8)).name = "Floor"

bpy.ops.mesh.primitive_uv_sphere_add(segments=64, ring_count=32, radius=0.5, location=(-0.7, 0.0, 0.5))
bpy.ops.object.shade_smooth()
add(bpy.context.object, principled("Glass", (1.0, 1.0, 1.0), roughness=0.0, transmission=1.0, ior=1.45)).name = "GlassBall"

bpy.ops.mesh.primitive_uv_sphere_add(segments=64, ring_count=32, radius=0.5, location=(0.7, 0.0, 0.5))
bpy.ops.object.shade_smooth()
add(bpy.context.object, principled("Chrome", (0.95, 0.95, 0.95), metallic=1.0, roughness=0.0)).name = "ChromeBall"

bpy.ops.mesh.primitive_cube_add(size=0.6, location=(0.0, 1.4, 0.3))
add(bpy.context.object, principled("Red", (0.8, 0.05, 0.03), roughness=0.6)).name = "RedCube"

bpy.ops.mesh.primitive_cube_add(size=0.5, location=(0.2, -1.5, 0.25))
add(bpy.context.object, principled("Blue", (0.05, 0.15, 0.8), roughness=0.6)).name = "BlueCube"

bpy.ops.object.light_add(type="SUN", location=(0.0, 0.0, 5.0), rotation=(0.6, 0.3, 0.8))
bpy.context.object.data.energy = 3.0
bpy.context.object.name = "Sun"

bpy.ops.export_scene.gltf(filepath=out, export_format="GLB", export_lights=True, export_apply=True)
