"""Import a character into Blender (as a module, `bpy`) and report what Blender made of it.

Runs inside the bpy environment made by tools/setup_consumers.sh, not the project's:

    ~/.cache/wakeup/consumers/bpy/bin/python tools/blender_import.py ASSET --out report.json
        [--frames 0,5,10] [--points points.npz] [--render render.png] [--fps 30]

ASSET is .usd/.usda/.usdc/.usdz (bpy.ops.wm.usd_import) or .glb/.gltf
(bpy.ops.import_scene.gltf). The JSON report lists armatures and their bones, meshes with
their modifiers, vertex groups, UV layers and image textures, actions with their keyframes,
how far the bones move over the action, the scene's frame rate and range. `--points` saves
the evaluated (armature-deformed) world vertex positions at each `--frames` frame, converted
back to the asset's +Y-up axes, so the caller can compare them with its own skinning.
`--render` writes a headless render of the imported character; `--export-glb` exports the
imported scene again with Blender's own glTF exporter.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import bpy
import numpy as np
from mathutils import Vector


def _import(path: Path, fps: float | None) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if fps:  # the glTF importer keys frames at seconds x scene fps
        bpy.context.scene.render.fps = round(fps)
        bpy.context.scene.render.fps_base = round(fps) / fps
    ext = path.suffix.lower()
    if ext in (".usd", ".usda", ".usdc", ".usdz"):
        result = bpy.ops.wm.usd_import(filepath=str(path))
    elif ext in (".glb", ".gltf"):
        import addon_utils

        addon_utils.enable("io_scene_gltf2", default_set=True)
        result = bpy.ops.import_scene.gltf(filepath=str(path))
    else:
        raise SystemExit(f"blender_import: unsupported asset type {ext}")
    if "FINISHED" not in result:
        raise SystemExit(f"blender_import: import of {path} returned {result}")


def _images(obj: bpy.types.Object) -> list[dict]:
    out = []
    for slot in obj.material_slots:
        mat = slot.material
        if mat is None or mat.node_tree is None:
            continue
        for node in mat.node_tree.nodes:
            if node.type == "TEX_IMAGE" and node.image is not None:
                img = node.image
                links = [lk.to_socket.name for lk in node.outputs["Color"].links]
                out.append(
                    {
                        "material": mat.name,
                        "image": img.name,
                        "size": list(img.size),
                        "has_data": bool(img.has_data or img.size[0] > 0),
                        "colorspace": img.colorspace_settings.name,
                        "links": links,
                    }
                )
    return out


def _fcurves(action: bpy.types.Action) -> list:
    """All F-curves of an action (Blender 4.4+ layered actions, or the legacy list)."""
    curves = []
    for layer in getattr(action, "layers", []):
        for strip in layer.strips:
            for bag in getattr(strip, "channelbags", []):
                curves.extend(bag.fcurves)
    if not curves and hasattr(action, "fcurves"):
        curves = list(action.fcurves)
    return curves


def _pose_matrices(arm: bpy.types.Object) -> np.ndarray:
    return np.array([np.array(pb.matrix) for pb in arm.pose.bones])


# Blender is Z-up; our assets are +Y up. Importers rotate +Y up to +Z up (x, y, z) -> (x, -z, y).
TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def _evaluated_points(obj: bpy.types.Object) -> np.ndarray:
    depsgraph = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(depsgraph)
    mesh = ev.to_mesh()
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float64)
    mesh.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    m = np.array(ev.matrix_world)
    world = co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3]
    return world @ TO_Y_UP.T


def _render(path: Path, meshes: list[bpy.types.Object], frame: int) -> str:
    scene = bpy.context.scene
    scene.frame_set(frame)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    pts = []
    for obj in meshes:
        ev = obj.evaluated_get(depsgraph)
        pts.extend(ev.matrix_world @ v.co for v in ev.to_mesh().vertices)
        ev.to_mesh_clear()
    lo = Vector((min(p.x for p in pts), min(p.y for p in pts), min(p.z for p in pts)))
    hi = Vector((max(p.x for p in pts), max(p.y for p in pts), max(p.z for p in pts)))
    centre, size = (lo + hi) / 2, max((hi - lo).length, 1e-3)
    cam_data = bpy.data.cameras.new("RenderCam")
    cam_data.lens = 50
    cam = bpy.data.objects.new("RenderCam", cam_data)
    scene.collection.objects.link(cam)
    # three-quarter front view: the character faces +Z in its own frame = -Y in Blender
    direction = Vector((0.45, -1.0, 0.25)).normalized()
    cam.location = centre + direction * size * 1.5
    cam.rotation_euler = (centre - cam.location).to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam
    sun_data = bpy.data.lights.new("Sun", "SUN")
    sun_data.energy = 3.0
    sun = bpy.data.objects.new("Sun", sun_data)
    sun.rotation_euler = (math.radians(50), 0, math.radians(30))
    scene.collection.objects.link(sun)
    world = bpy.data.worlds.new("World")
    world.color = (0.25, 0.25, 0.28)
    scene.world = world
    scene.render.resolution_x, scene.render.resolution_y = 360, 480
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = str(path)
    engine = "BLENDER_WORKBENCH"
    try:
        scene.render.engine = engine
        scene.display.shading.light = "STUDIO"
        scene.display.shading.color_type = "TEXTURE"
        bpy.ops.render.render(write_still=True)
    except RuntimeError:
        engine = "CYCLES"
        scene.render.engine = engine
        scene.cycles.device = "CPU"
        scene.cycles.samples = 16
        bpy.ops.render.render(write_still=True)
    return engine


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("asset", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--frames", default="")
    parser.add_argument("--points", type=Path)
    parser.add_argument("--render", type=Path)
    parser.add_argument("--fps", type=float, help="scene frame rate to import at")
    parser.add_argument("--export-glb", type=Path, help="then export the scene with Blender")
    args = parser.parse_args(argv)

    _import(args.asset.resolve(), args.fps)
    scene = bpy.context.scene
    armatures = [o for o in scene.objects if o.type == "ARMATURE"]
    # meshes used only to draw bones (the glTF importer's bone shapes) are not content
    shapes = {pb.custom_shape.name for a in armatures for pb in a.pose.bones if pb.custom_shape}
    meshes = [o for o in scene.objects if o.type == "MESH" and o.name not in shapes]
    report: dict = {
        "blender": bpy.app.version_string,
        "fps": scene.render.fps / scene.render.fps_base,
        "frame_start": scene.frame_start,
        "frame_end": scene.frame_end,
        "armatures": [],
        "meshes": [],
        "actions": [],
        "objects": sorted(o.name for o in scene.objects),
    }
    for arm in armatures:
        anim = arm.animation_data
        action = anim.action if anim else None
        entry = {
            "name": arm.name,
            "bones": [b.name for b in arm.data.bones],
            "action": action.name if action else None,
            "nla_tracks": [t.name for t in anim.nla_tracks] if anim else [],
        }
        if action is not None:
            start, end = (round(x) for x in action.frame_range)
            scene.frame_set(start)
            a = _pose_matrices(arm)
            motion = 0.0
            for f in np.linspace(start, end, 9).round().astype(int):
                scene.frame_set(int(f))
                motion = max(motion, float(np.abs(_pose_matrices(arm) - a).max()))
            entry["action_range"] = [start, end]
            entry["pose_motion"] = motion
        report["armatures"].append(entry)
    for obj in meshes:
        report["meshes"].append(
            {
                "name": obj.name,
                "vertices": len(obj.data.vertices),
                "polygons": len(obj.data.polygons),
                "modifiers": [
                    {"type": m.type, "object": getattr(m.object, "name", None)}
                    for m in obj.modifiers
                ],
                "parent": obj.parent.name if obj.parent else None,
                "vertex_groups": [g.name for g in obj.vertex_groups],
                "uv_layers": [u.name for u in obj.data.uv_layers],
                "images": _images(obj),
            }
        )
    for action in bpy.data.actions:
        curves = _fcurves(action)
        keys = sum(len(c.keyframe_points) for c in curves)
        moving = sum(
            1
            for c in curves
            if len(c.keyframe_points) > 1
            and max(k.co[1] for k in c.keyframe_points) - min(k.co[1] for k in c.keyframe_points)
            > 1e-6
        )
        report["actions"].append(
            {
                "name": action.name,
                "fcurves": len(curves),
                "keyframes": keys,
                "moving_fcurves": moving,
                "frame_range": list(action.frame_range),
            }
        )
    frames = [int(f) for f in args.frames.split(",") if f.strip()]
    if args.points is not None and meshes:
        arrays = {}
        for f in frames:
            scene.frame_set(f)
            for i, obj in enumerate(meshes):
                arrays[f"mesh{i}_frame{f}"] = _evaluated_points(obj)
        np.savez(args.points, **arrays)
        report["points"] = sorted(arrays)
    if args.export_glb is not None:
        # Blender's own glTF exporter, for round trips back into our reader
        scene.frame_set(scene.frame_start)
        bpy.ops.export_scene.gltf(
            filepath=str(args.export_glb), export_format="GLB", export_animations=True
        )
    if args.render is not None and meshes:
        report["render_engine"] = _render(args.render, meshes, frames[0] if frames else 0)
    args.out.write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    argv = sys.argv[1:]
    if "--" in argv:
        argv = argv[argv.index("--") + 1 :]
    main(argv)
