"""Runs inside Blender (tests/blender/blender_addon_test.sh): installs the add-on from its
zip, builds an armature and action from a shared BVH clip with this file's own reader (not
Blender's importer, which fails on Debian's Python 3.11), scores it through the real daemon
with the add-on's operator, then injects a 3-frame glitch into one arm and scores again.
  blender -b --factory-startup --python addon_test.py -- ZIP BVH SERVER NATMO_CLI OUT_DIR
Prints one JSON line "RESULT {...}" and exits 1 on the first failed check."""
import json
import math
import os
import sys

import bpy
from mathutils import Euler, Matrix, Quaternion, Vector

ZIP, BVH, SERVER, NATMO, OUT = sys.argv[sys.argv.index("--") + 1:]
CM = 0.01
GLITCH_START, GLITCH_FRAMES, GLITCH_BONE = 60, 3, "LowerArm_R"


def check(ok, what):
    if not ok:
        print(f"FAILED: {what}", flush=True)
        sys.exit(1)


def read_bvh(path):
    """{joints: [(name, parent, offset, channels, end)], frames: [[values]], frame_time}."""
    tokens = open(path).read().split()
    i, joints, stack = 0, [], []
    while tokens[i] != "MOTION":
        t = tokens[i]
        if t in ("ROOT", "JOINT"):
            joints.append({"name": tokens[i + 1], "parent": stack[-1] if stack else -1, "channels": [], "end": None})
            i += 2
        elif t == "End":
            i += 2  # "End Site"
            assert tokens[i] == "{" and tokens[i + 1] == "OFFSET"
            joints[stack[-1]]["end"] = Vector([float(v) for v in tokens[i + 2:i + 5]])
            i += 6
        elif t == "{":
            stack.append(len(joints) - 1)
            i += 1
        elif t == "}":
            stack.pop()
            i += 1
        elif t == "OFFSET":
            joints[stack[-1]]["offset"] = Vector([float(v) for v in tokens[i + 1:i + 4]])
            i += 4
        elif t == "CHANNELS":
            n = int(tokens[i + 1])
            joints[stack[-1]]["channels"] = tokens[i + 2:i + 2 + n]
            i += 2 + n
        else:
            i += 1
    n_frames = int(tokens[i + 2])
    frame_time = float(tokens[i + 5])
    values = [float(v) for v in tokens[i + 6:]]
    per = sum(len(j["channels"]) for j in joints)
    return joints, [values[f * per:(f + 1) * per] for f in range(n_frames)], frame_time


def local_transforms(joints, values):
    """Per joint: (translation, rotation) of one frame, as natmo's BVH reader reads them."""
    out, c = [], 0
    for j in joints:
        t = j["offset"].copy()
        q = Quaternion()
        for ch in j["channels"]:
            v = values[c]
            c += 1
            axis = ch[0].upper()
            if ch.endswith("position"):
                t["XYZ".index(axis)] = v
            else:
                q = q @ Quaternion(Vector([axis == "X", axis == "Y", axis == "Z"]), math.radians(v))
        out.append((t, q))
    return out


def build_armature(name, joints, frames, frame_time, glitch=False):
    """An armature whose rest is the BVH's zero pose, keyed every frame. Pose-bone rotations
    are relative to each bone's rest orientation R_b: q = R_b^-1 L R_b for a joint's local
    BVH rotation L (the joint frames of a BVH are world-aligned at rest)."""
    scene = bpy.context.scene
    data = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, data)
    scene.collection.objects.link(obj)
    # BVH is Y-up, Blender Z-up: the object stands the body up, as Blender's importers do;
    # the add-on reads world motion, so natmo sees a Z-up rig.
    obj.rotation_euler = (math.pi / 2, 0, 0)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    rest = []
    for j in joints:
        rest.append(j["offset"] * CM + (rest[j["parent"]] if j["parent"] >= 0 else Vector()))
    children = {k: [c for c, j in enumerate(joints) if j["parent"] == k] for k in range(len(joints))}
    bpy.ops.object.mode_set(mode="EDIT")
    for k, j in enumerate(joints):
        b = data.edit_bones.new(j["name"])
        b.head = rest[k]
        if children[k]:
            tail = rest[children[k][0]]
        elif j["end"] is not None:
            tail = rest[k] + j["end"] * CM
        else:
            tail = rest[k] + Vector((0, 0.05, 0))
        if (tail - b.head).length < 1e-3:
            tail = b.head + Vector((0, 0.05, 0))
        b.tail = tail
        if j["parent"] >= 0:
            b.parent = data.edit_bones[joints[j["parent"]]["name"]]
    bpy.ops.object.mode_set(mode="OBJECT")
    rest_rot = {j["name"]: data.bones[j["name"]].matrix_local.to_quaternion() for j in joints}
    fps = round(1.0 / frame_time)
    scene.render.fps, scene.render.fps_base = fps, 1.0
    obj.animation_data_create()
    obj.animation_data.action = bpy.data.actions.new(name + "-action")
    for f, values in enumerate(frames):
        local = local_transforms(joints, values)
        for k, j in enumerate(joints):
            pb = obj.pose.bones[j["name"]]
            pb.rotation_mode = "QUATERNION"
            t, q = local[k]
            if glitch and j["name"] == GLITCH_BONE and GLITCH_START <= f < GLITCH_START + GLITCH_FRAMES:
                q = q @ Quaternion((0, 0, 1), math.radians(70))  # the elbow snaps 70 degrees and back
            r = rest_rot[j["name"]]
            pb.rotation_quaternion = r.inverted() @ q @ r
            pb.keyframe_insert("rotation_quaternion", frame=f + 1)
            if j["channels"] and j["channels"][0].endswith("position"):
                head = t * CM + (rest[j["parent"]] if j["parent"] >= 0 else Vector())
                # In the parent's posed frame for a child with position channels (Bandai's
                # Hips under joint_Root): rest there is world-aligned like the root's.
                pb.location = r.inverted() @ (head - rest[k])
                pb.keyframe_insert("location", frame=f + 1)
    scene.frame_start, scene.frame_end = 1, len(frames)
    return obj


def natmo_markers(scene):
    return sorted((m.frame, m.name) for m in scene.timeline_markers if m.name.startswith("natmo"))


def main():
    bpy.ops.preferences.addon_install(filepath=ZIP, overwrite=True)
    bpy.ops.preferences.addon_enable(module="natmo_blender")
    prefs = bpy.context.preferences.addons["natmo_blender"].preferences
    prefs.server, prefs.natmo_path = SERVER, NATMO
    joints, frames, frame_time = read_bvh(BVH)
    frames = frames[:150]
    scene = bpy.context.scene
    result = {}
    for name, glitch in (("clean", False), ("glitched", True)):
        for o in list(scene.objects):
            bpy.data.objects.remove(o)
        obj = build_armature(name, joints, frames, frame_time, glitch)
        check(bpy.ops.natmo.score_action() == {"FINISHED"}, f"{name}: the operator failed")
        r = json.loads(scene["natmo_result"])
        result[name] = {"natural": r["natural"], "score": r["score"], "spans": r["spans"],
                        "markers": natmo_markers(scene), "flagged": r["flagged"], "bones": r.get("bones", {}),
                        "worst_frame": r["worst_frame"]}
        if not glitch:
            check(r["natural"], f"clean clip called unnatural: {r}")
            check(not natmo_markers(scene), f"markers on the clean clip: {natmo_markers(scene)}")
            continue
        check(not r["natural"], f"glitched clip called natural: {r['score']} vs {r['threshold']}")
        first, last = GLITCH_START + 1, GLITCH_START + GLITCH_FRAMES  # Blender frames of the glitch
        markers = natmo_markers(scene)
        check(len(markers) >= 2, f"no span markers: {markers}")
        spans = [(s["start"], s["end"]) for s in r["spans"]]
        # The span that holds the glitch: it must start within a frame of it and end
        # within the score's window (3 frames) and the velocity's one frame after it.
        hit = [s for s in spans if s[0] <= last and s[1] >= first]
        check(len(hit) == 1, f"spans {spans} vs glitch frames {first}-{last}")
        lo, hi = hit[0]
        check(first - 1 <= lo <= first + 1 and last <= hi <= last + r.get("window_frames", 3) + 1,
              f"span {lo}-{hi} is not the glitch's {first}-{last}")
        check(len(spans) == 1, f"spans besides the glitch: {spans}")
        check(any(m[0] == lo for m in markers) and any(m[0] == hi for m in markers), f"markers {markers} vs span {lo}-{hi}")
        check(first - 1 <= r["worst_frame"] <= hi, f"worst frame {r['worst_frame']} outside the glitch")
        bad = obj.pose.bone_groups.get("natmo flagged")
        red = [pb.name for pb in obj.pose.bones if pb.bone_group == bad]
        check(red, "no bone coloured as flagged")
        bpy.ops.natmo.jump_to_worst()
        check(scene.frame_current == r["worst_frame"], "jump to worst frame did not move the playhead")
        bpy.ops.wm.save_as_mainfile(filepath=os.path.join(OUT, "glitched.blend"))
        result["glitched"]["red_bones"] = red
    print("RESULT " + json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
