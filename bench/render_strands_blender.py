#!/usr/bin/env python3
"""A Cycles render of a layer's strands, as Blender imports them from USD.

    python render_strands_blender.py LAYER.hair.usda OUT.png [--samples 24] [--size 800]

Run it with a Python that has Blender's ``bpy`` module (``pip install bpy`` in a virtual
environment of its own: the ``bpy`` wheel pins its own NumPy). The layer is imported with
Blender's USD importer as it is (guides, purpose ``guide``, are not imported, as in a render;
the strands, purpose ``render``, are); the sculpt mesh and the flow volume are hidden, the
strands get a Principled Hair BSDF and the head a plain skin material; the camera frames the
head and the strands from the front, three quarters to the side. CPU, a few samples: a
preview, not a beauty render.
"""

from __future__ import annotations

import argparse
import math
import sys

import bpy
from mathutils import Vector


def args_after_dashes() -> list[str]:
    return sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]


def material(name: str, build) -> bpy.types.Material:
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    out = nodes.new("ShaderNodeOutputMaterial")
    links.new(build(nodes).outputs[0], out.inputs["Surface"])
    return mat


def set_inputs(node, **values) -> None:
    """Socket values by socket name (spaces as underscores); by name, not by key: Blender 5
    looks keys up by identifier."""
    for socket in node.inputs:
        key = socket.name.replace(" ", "_")
        if key in values:
            socket.default_value = values[key]


def hair_bsdf(nodes):
    bsdf = nodes.new("ShaderNodeBsdfHairPrincipled")
    bsdf.parametrization = "MELANIN"
    set_inputs(bsdf, Melanin=0.55, Melanin_Redness=0.45, Roughness=0.35, Radial_Roughness=0.4)
    return bsdf


def skin_bsdf(nodes):
    bsdf = nodes.new("ShaderNodeBsdfPrincipled")
    set_inputs(bsdf, Base_Color=(0.8, 0.62, 0.52, 1.0), Roughness=0.6)
    return bsdf


def world_bounds(objects) -> tuple[Vector, Vector]:
    pts = [o.matrix_world @ Vector(c) for o in objects for c in o.bound_box]
    lo = Vector((min(p.x for p in pts), min(p.y for p in pts), min(p.z for p in pts)))
    hi = Vector((max(p.x for p in pts), max(p.y for p in pts), max(p.z for p in pts)))
    return lo, hi


def stage_scene(layer: str) -> tuple[list, list]:
    """Import the layer; the strands (curves) and the head (the mesh that is not the sculpt)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.usd_import(filepath=layer)
    curves = [o for o in bpy.data.objects if o.type == "CURVES"]
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    heads = [o for o in meshes if "head" in o.name.lower()] or meshes[:1]
    for o in bpy.data.objects:
        if o.type == "VOLUME" or (o.type == "MESH" and o not in heads):
            o.hide_render = True
    hair = material("hair", hair_bsdf)
    for o in curves:
        o.data.materials.clear()
        o.data.materials.append(hair)
    skin = material("skin", skin_bsdf)
    for o in heads:
        o.data.materials.clear()
        o.data.materials.append(skin)
    return curves, heads


def camera_and_lights(curves, heads, size: int) -> None:
    lo, hi = world_bounds(curves + heads)
    centre, radius = (lo + hi) / 2, (hi - lo).length / 2
    # the zoo's faces look along -Y once Blender has turned the Y-up stage Z-up
    azimuth, elevation = math.radians(35.0), math.radians(12.0)
    view = Vector((math.sin(azimuth) * math.cos(elevation), -math.cos(azimuth) * math.cos(elevation),
                   math.sin(elevation)))
    cam_data = bpy.data.cameras.new("camera")
    cam_data.lens = 85.0
    cam = bpy.data.objects.new("camera", cam_data)
    bpy.context.scene.collection.objects.link(cam)
    fov = 2 * math.atan(cam_data.sensor_width / (2 * cam_data.lens))
    cam.location = centre + view * (0.75 * radius / math.tan(fov / 2))
    cam.rotation_euler = (centre - cam.location).to_track_quat("-Z", "Y").to_euler()
    bpy.context.scene.camera = cam
    for name, energy, direction in (("key", 4.0, (0.6, -0.8, 0.9)), ("rim", 3.0, (-0.7, 0.9, 0.6))):
        sun = bpy.data.objects.new(name, bpy.data.lights.new(name, "SUN"))
        sun.data.energy = energy
        sun.rotation_euler = Vector(direction).to_track_quat("Z", "Y").to_euler()
        bpy.context.scene.collection.objects.link(sun)
    world = bpy.data.worlds.new("world")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.35, 0.37, 0.4, 1.0)
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.6
    bpy.context.scene.world = world
    r = bpy.context.scene.render
    r.resolution_x = r.resolution_y = size


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("layer")
    parser.add_argument("out")
    parser.add_argument("--samples", type=int, default=24)
    parser.add_argument("--size", type=int, default=800)
    args = parser.parse_args(args_after_dashes())
    curves, heads = stage_scene(args.layer)
    camera_and_lights(curves, heads, args.size)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = args.samples
    scene.cycles.use_denoising = True
    scene.render.filepath = args.out
    bpy.ops.render.render(write_still=True)
    print(f"rendered {sum(len(o.data.curves) for o in curves)} curves to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
