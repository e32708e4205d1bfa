# Converts BVH files to FBX, Collada and glb with Blender's own importer and exporters, as a
# user would in Blender (run headless):
#   blender -b --factory-startup -P scripts/blender-convert.py -- OUT_DIR SCALE FILE.bvh [SCALE FILE.bvh ...]
# SCALE: meters per BVH unit (Blender works in meters; its FBX exporter writes centimetres
# with the unit in the file). Writes OUT_DIR/<name>.fbx, .dae and .glb for each file.
# Blender 3.4's BVH importer opens files with mode 'rU', which Python 3.11 refuses: open()
# is wrapped to drop the 'U' before the importer loads.
import builtins
import os
import sys

_open = builtins.open


def _open_without_u(file, mode="r", *args, **kwargs):
    return _open(file, mode.replace("U", ""), *args, **kwargs)


builtins.open = _open_without_u

import bpy  # noqa: E402  (after the open() wrapper)


def convert(path, scale, out_dir):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_anim.bvh(filepath=path, global_scale=scale, update_scene_fps=True, update_scene_duration=True)
    scene = bpy.context.scene
    armature = next(o for o in scene.objects if o.type == "ARMATURE")
    start, end = armature.animation_data.action.frame_range
    scene.frame_start, scene.frame_end = int(start), int(end)  # the Collada exporter samples the scene's range
    base = os.path.join(out_dir, os.path.splitext(os.path.basename(path))[0])
    # FBX keeps a node's rest as its Lcl transform, which Blender writes from the pose at
    # export time: with the action unassigned and the bones at rest, that is the armature's
    # rest (the BVH's zero pose); the action is baked all the same (use_all_actions).
    action = armature.animation_data.action
    armature.animation_data.action = None
    for bone in armature.pose.bones:
        bone.location = (0, 0, 0)
        bone.rotation_quaternion = (1, 0, 0, 0)
        bone.rotation_euler = (0, 0, 0)
        bone.scale = (1, 1, 1)
    bpy.context.view_layer.update()
    bpy.ops.export_scene.fbx(filepath=base + ".fbx", bake_anim=True, bake_anim_use_nla_strips=False,
                             bake_anim_use_all_actions=True, bake_anim_simplify_factor=0.0)
    armature.animation_data.action = action
    bpy.ops.wm.collada_export(filepath=base + ".dae")
    bpy.ops.export_scene.gltf(filepath=base + ".glb", export_format="GLB")
    print(f"blender-convert: {path} -> {base}.fbx/.dae/.glb ({int(end - start + 1)} frames)", flush=True)


def main():
    args = sys.argv[sys.argv.index("--") + 1:]
    if len(args) < 3 or len(args) % 2 != 1:
        sys.exit("usage: blender -b -P scripts/blender-convert.py -- OUT_DIR SCALE FILE.bvh [SCALE FILE.bvh ...]")
    out_dir = args[0]
    os.makedirs(out_dir, exist_ok=True)
    for i in range(1, len(args), 2):
        convert(os.path.abspath(args[i + 1]), float(args[i]), out_dir)


main()
