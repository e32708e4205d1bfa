"""Blender-side work of the natmo add-on, apart from the UI: the armature's evaluated pose
as BVH, the natmo command line that scores it, and the result mapped back onto the action.

Why BVH from the evaluated pose: Blender's pose-bone rotations are relative to each bone's
rest orientation (its roll included), not to a file's joint frames; the world orientation of
every bone at every frame, taken from the evaluated pose (constraints, drivers and NLA
included), divided by its rest orientation, is the rotation a BVH joint with an axis-aligned
rest frame carries, whatever rig, roll or importer made the armature. natmo's retargeting
then maps the bones onto its canonical body by name and geometry, as it does for any file.
"""
import json
import math
import os
import shutil
import subprocess
import tempfile

import bpy
from mathutils import Vector

MARKER_PREFIX = "natmo"
RESULT_KEY = "natmo_result"      # scene property: the last result, as JSON
CURVE_KEY = "natmo_frame_score"  # scene property keyed per frame: the windowed score
FLAGGED_GROUP, NATURAL_GROUP = "natmo flagged", "natmo natural"
FEATURE_RATE = 30.0              # natmo scores at 30 Hz
LIMB_JOINTS = {
    "left_arm": ("lhumerus", "lradius", "lwrist"), "right_arm": ("rhumerus", "rradius", "rwrist"),
    "left_leg": ("lfemur", "ltibia", "lmetatarsal"), "right_leg": ("rfemur", "rtibia", "rmetatarsal"),
    "head_neck": ("head", "upperneck", "lowerneck"), "torso_root": ("thorax", "upperback", "lowerback"),
}
CM_PER_M = 100.0  # BVH has no units; centimetres are what most BVH writers use


class ScoringError(Exception):
    pass


def _rotation(m):
    """The rotation of a 4x4 (object scale removed)."""
    return m.to_3x3().normalized().to_quaternion()


def _bones_in_order(armature):
    order = []
    def visit(b):
        order.append(b)
        for c in b.children:
            visit(c)
    for b in armature.data.bones:
        if b.parent is None:
            visit(b)
    return order


def _translated_bones(obj, bones):
    """The root, and the bones whose location the action animates (Bandai-Namco's Hips
    under a static joint_Root): they get position channels."""
    action = obj.animation_data.action if obj.animation_data else None
    animated = set()
    if action is not None:
        for fc in action.fcurves:
            if fc.data_path.startswith('pose.bones["') and fc.data_path.endswith('"].location'):
                animated.add(fc.data_path[len('pose.bones["'):-len('"].location')])
    return {b.name for b in bones if b.parent is None or b.name in animated}


def write_bvh(obj, scene, frame_start, frame_end, path):
    """The armature's evaluated pose over [frame_start, frame_end] as a BVH (centimetres,
    Blender's world axes, ZXY Euler channels, the scene's frame rate)."""
    bones = _bones_in_order(obj)
    if not bones:
        raise ScoringError(f"armature '{obj.name}' has no bones")
    # Several root bones (IK targets, props, a game rig's helpers beside the body): the
    # body is the largest tree; the others are left out, as natmo ignores extra joints.
    roots = [b for b in bones if b.parent is None]
    body = max(roots, key=lambda r: len(r.children_recursive))
    if len(body.children_recursive) < 10:
        raise ScoringError(f"armature '{obj.name}': its largest bone tree ('{body.name}') has "
                           f"{len(body.children_recursive) + 1} bones, too few for a body")
    roots = [body]
    bones = [b for b in bones if b == body or body in b.parent_recursive]  # depth first, as emitted
    world = obj.matrix_world.copy()
    rest_rot = {b.name: _rotation(world @ b.matrix_local) for b in bones}
    rest_head = {b.name: (world @ b.head_local) * CM_PER_M for b in bones}
    moving = _translated_bones(obj, bones)
    # BVH names are single tokens: "Bras droit" is written "Bras_droit" (kept unique).
    bvh_name = {}
    for b in bones:
        name = "_".join(b.name.split()) or "bone"
        while name in bvh_name.values():
            name += "_"
        bvh_name[b.name] = name
    lines = ["HIERARCHY"]

    def emit(b, depth):
        pad = "  " * depth
        offset = rest_head[b.name] - (rest_head[b.parent.name] if b.parent else Vector((0, 0, 0)))
        lines.append(f"{pad}{'ROOT' if b is roots[0] else 'JOINT'} {bvh_name[b.name]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {offset.x:.6f} {offset.y:.6f} {offset.z:.6f}")
        lines.append(f"{pad}  CHANNELS " + ("6 Xposition Yposition Zposition " if b.name in moving else "3 ")
                     + "Zrotation Xrotation Yrotation")
        for c in b.children:
            emit(c, depth + 1)
        if not b.children:
            # A bone's tail is where Blender draws it, not where the body part ends (an
            # importer gives a zero-length End Site some length): the end stays unknown.
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET 0 0 0", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    emit(roots[0], 0)
    fps = scene.render.fps / scene.render.fps_base
    frames = list(range(frame_start, frame_end + 1))
    lines += ["MOTION", f"Frames: {len(frames)}", f"Frame Time: {1.0 / fps:.8f}"]
    previous = {}
    current = scene.frame_current
    try:
        for f in frames:
            scene.frame_set(f)
            posed = {pb.name: world @ pb.matrix for pb in obj.pose.bones}
            joint_world = {b.name: _rotation(posed[b.name]) @ rest_rot[b.name].inverted() for b in bones}
            values = []
            for b in bones:
                head = posed[b.name].translation * CM_PER_M
                if b.parent is None:
                    values += [head.x, head.y, head.z]
                    local = joint_world[b.name]
                else:
                    parent = joint_world[b.parent.name].inverted()
                    if b.name in moving:
                        t = parent @ (head - posed[b.parent.name].translation * CM_PER_M)
                        values += [t.x, t.y, t.z]
                    local = parent @ joint_world[b.name]
                # Blender's order 'YXZ' is R = Rz Rx Ry: BVH's "Zrotation Xrotation Yrotation".
                e = local.to_euler("YXZ", previous[b.name]) if b.name in previous else local.to_euler("YXZ")
                previous[b.name] = e
                values += [math.degrees(e.z), math.degrees(e.x), math.degrees(e.y)]
            lines.append(" ".join(f"{v:.6f}" for v in values))
    finally:
        scene.frame_set(current)
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")
    return fps, {v: k for k, v in bvh_name.items()}


def natmo_command(prefs):
    exe = prefs.natmo_path or "natmo"
    found = shutil.which(exe) or (exe if os.path.isfile(exe) else None)
    if not found:
        raise ScoringError(f"the natmo command line '{exe}' was not found: set its path in the add-on's preferences")
    return found


def score_file(prefs, bvh_path):
    """(score JSON, inspect JSON) of a file, through the daemon at prefs.server, or offline
    with prefs.model_file when no server is set."""
    exe = natmo_command(prefs)
    cmd = [exe, "score", "--json", "--frames"]  # per-frame verdict scores; members' rows go unused
    if prefs.server:
        cmd += ["--server", prefs.server, "--deadline", str(prefs.timeout)]
        if prefs.tls_ca:
            cmd += ["--tls-ca", bpy.path.abspath(prefs.tls_ca)]
        if prefs.tls_cert:
            cmd += ["--tls-cert", bpy.path.abspath(prefs.tls_cert), "--tls-key", bpy.path.abspath(prefs.tls_key)]
        if prefs.model:
            cmd += ["--model", prefs.model]
    elif prefs.model_file:
        cmd += ["--model-file", bpy.path.abspath(prefs.model_file)]
    else:
        raise ScoringError("set a natmo-server address or a model file in the add-on's preferences")
    run = subprocess.run(cmd + [bvh_path], capture_output=True, text=True, timeout=prefs.timeout + 30)
    try:
        entry = json.loads(run.stdout)[0]  # errors too are JSON entries (exit status 2)
    except (ValueError, IndexError, KeyError):
        lines = (run.stderr or run.stdout).strip().splitlines()
        raise ScoringError(lines[-1] if lines else f"natmo score exited with {run.returncode}") from None
    if "error" in entry:
        raise ScoringError(entry["error"] if isinstance(entry["error"], str) else json.dumps(entry["error"]))
    inspect = subprocess.run([exe, "inspect", "--json", bvh_path], capture_output=True, text=True, timeout=120)
    mapping = json.loads(inspect.stdout)[0] if inspect.returncode == 0 else {}
    return entry, mapping


def unnatural_spans(frame_scores, threshold, skip=0):
    """Runs [start, end) of 30 Hz frames whose windowed score is below the threshold, past
    the first `skip` (start-up windows, which the verdict leaves out)."""
    spans, start = [], None
    for t, s in enumerate(frame_scores):
        if t < skip:
            continue
        if s < threshold and start is None:
            start = t
        elif s >= threshold and start is not None:
            spans.append((start, t))
            start = None
    if start is not None:
        spans.append((start, len(frame_scores)))
    return spans


def summarize(entry, frame_start, fps):
    """The panel's view of a result: verdict, worst members, spans in Blender frames."""
    frames = entry.get("frames", [])
    scores = [f["score"] for f in frames]
    to_blender = lambda t: frame_start + int(round(t * fps / FEATURE_RATE))
    spans = []
    # A frame is marked when its window alone makes the clip unnatural (frame_threshold).
    skip = entry.get("window_frames", 3) + 1
    for lo, hi in unnatural_spans(scores, entry.get("frame_threshold", entry["threshold"]), skip):
        worst = min(range(lo, hi), key=lambda t: scores[t])
        spans.append({"start": to_blender(lo), "end": to_blender(hi - 1), "worst_frame": to_blender(worst),
                      "member": frames[worst].get("worst_member", ""), "score": scores[worst]})
    worst_frame = to_blender(min(range(len(scores)), key=lambda t: scores[t])) if scores else frame_start
    members = {m["name"]: m for m in entry["members"]}
    return {"natural": entry["natural"], "score": entry["score"], "threshold": entry["threshold"],
            "worst_member": entry["worst_member"], "model": f"{entry.get('model_name', '?')} v{entry.get('model_version', '?')}", "window_frames": entry.get("window_frames", 3),
            "flagged": [{"name": n, "kind": members.get(n, {}).get("kind", ""), "score": members.get(n, {}).get("score", 0.0)}
                        for n in entry["flagged"]],
            "spans": spans, "worst_frame": worst_frame,
            "frame_scores": scores, "frame_start": frame_start, "fps": fps}


def clear(scene, obj=None):
    for m in [m for m in scene.timeline_markers if m.name.startswith(MARKER_PREFIX)]:
        scene.timeline_markers.remove(m)
    if RESULT_KEY in scene:
        del scene[RESULT_KEY]
    if scene.animation_data and scene.animation_data.action:
        for fc in [fc for fc in scene.animation_data.action.fcurves if fc.data_path == f'["{CURVE_KEY}"]']:
            scene.animation_data.action.fcurves.remove(fc)
    if obj is not None and obj.type == "ARMATURE":
        for name in (FLAGGED_GROUP, NATURAL_GROUP):
            g = obj.pose.bone_groups.get(name)
            if g is not None:
                obj.pose.bone_groups.remove(g)


def apply(scene, obj, summary, mapping):
    """Markers at the start and end of each unnatural span, the per-frame score as a curve
    on the scene, flagged bones in red and the others in green."""
    clear(scene, obj)
    for i, s in enumerate(summary["spans"]):
        scene.timeline_markers.new(f"{MARKER_PREFIX} {i + 1}: {s['member']} {s['score']:.1f}", frame=s["start"])
        scene.timeline_markers.new(f"{MARKER_PREFIX} {i + 1} end", frame=s["end"])
    scene[CURVE_KEY] = 0.0
    for t, v in enumerate(summary["frame_scores"]):
        scene[CURVE_KEY] = v
        scene.keyframe_insert(f'["{CURVE_KEY}"]', frame=summary["frame_start"] + t * summary["fps"] / FEATURE_RATE)
    bone_of = {m["canonical"]: m["joint"] for m in mapping.get("mapping", [])}
    summary["bones"] = {}
    flagged_bones = set()
    for f in summary["flagged"]:
        joints = LIMB_JOINTS.get(f["name"], (f["name"],) if f["kind"] == "joint" else ())
        if f["kind"] == "root" and mapping.get("root"):
            flagged_bones.add(mapping["root"]["joint"])
        for j in joints:
            if j in bone_of:
                flagged_bones.add(bone_of[j])
                summary["bones"][bone_of[j]] = f["name"]
    bad = obj.pose.bone_groups.new(name=FLAGGED_GROUP)
    bad.color_set = "THEME01"  # red
    good = obj.pose.bone_groups.new(name=NATURAL_GROUP)
    good.color_set = "THEME03"  # green
    mapped = set(bone_of.values())
    for pb in obj.pose.bones:
        if pb.name in flagged_bones:
            pb.bone_group = bad
        elif pb.name in mapped:
            pb.bone_group = good
    obj.data.show_group_colors = True
    scene[RESULT_KEY] = json.dumps({k: v for k, v in summary.items() if k != "frame_scores"})


def score_action(context, prefs):
    obj = context.active_object
    if obj is None or obj.type != "ARMATURE":
        raise ScoringError("select an armature (its action is what natmo scores)")
    scene = context.scene
    action = obj.animation_data.action if obj.animation_data else None
    if action is not None:
        start, end = (int(round(v)) for v in action.frame_range)
    else:
        start, end = scene.frame_start, scene.frame_end
    if end - start < 2:
        raise ScoringError(f"the action spans {end - start + 1} frame(s): natmo needs at least 3")
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, bpy.path.clean_name(obj.name) + ".bvh")
        fps, bone_of_joint = write_bvh(obj, scene, start, end, path)
        entry, mapping = score_file(prefs, path)
    for m in mapping.get("mapping", []) + ([mapping["root"]] if mapping.get("root") else []):
        m["joint"] = bone_of_joint.get(m.get("joint"), m.get("joint"))  # the file's joint names back to the bones'
    summary = summarize(entry, start, fps)
    apply(scene, obj, summary, mapping)
    return summary
