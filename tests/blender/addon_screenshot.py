"""Runs in Blender's UI (under Xvfb): the scored, glitched armature's .blend is open; shows
the natmo panel in the 3-D view's sidebar, the bones in pose mode (flagged in red) and the
markers in the timeline, takes a screenshot of the window and checks it is not blank.
  blender --factory-startup FILE.blend --python addon_screenshot.py -- ZIP OUT.png
Prints "SHOT OUT.png std=..." on success."""
import sys

import bpy

ZIP, OUT = sys.argv[sys.argv.index("--") + 1:]


def arrange():
    """The 3-D view split in two: the armature in pose mode on the left (bones coloured by
    the add-on), a Dope Sheet with the markers on the right, and the natmo panel in
    Properties > Scene (a sidebar opens on its first tab, and Blender 3.4 has no API to pick
    another)."""
    bpy.ops.preferences.addon_install(filepath=ZIP, overwrite=True)
    bpy.ops.preferences.addon_enable(module="natmo_blender")
    window = bpy.context.window_manager.windows[0]
    screen = window.screen
    scene = bpy.context.scene
    obj = next(o for o in scene.objects if o.type == "ARMATURE")
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    view = next(a for a in screen.areas if a.type == "VIEW_3D")
    region = next(r for r in view.regions if r.type == "WINDOW")
    with bpy.context.temp_override(window=window, screen=screen, area=view, region=region):
        bpy.ops.screen.area_split(direction="VERTICAL", factor=0.55)
    views = sorted((a for a in screen.areas if a.type == "VIEW_3D"), key=lambda a: a.x)
    left, right = views[0], views[-1]
    right.type = "DOPESHEET_EDITOR"
    right.spaces.active.show_region_ui = False
    for area in screen.areas:  # the panel, first in Properties > Scene
        if area.type == "PROPERTIES":
            area.spaces.active.context = "SCENE"
    region = next(r for r in left.regions if r.type == "WINDOW")
    with bpy.context.temp_override(window=window, screen=screen, area=left, region=region):
        bpy.ops.object.mode_set(mode="POSE")
        bpy.ops.pose.select_all(action="SELECT")
        obj.data.bones[0].select = False  # the static root bone far below the body
        bpy.ops.view3d.view_axis(type="FRONT")
        bpy.ops.view3d.view_selected()
        bpy.ops.pose.select_all(action="DESELECT")
    dope = next(r for r in right.regions if r.type == "WINDOW")
    with bpy.context.temp_override(window=window, screen=screen, area=right, region=dope):
        bpy.ops.action.view_all()
    return screen


def shoot():
    try:
        window = bpy.context.window_manager.windows[0]
        with bpy.context.temp_override(window=window, screen=window.screen, area=window.screen.areas[0]):
            bpy.ops.screen.screenshot(filepath=OUT)
        img = bpy.data.images.load(OUT)
        px = list(img.pixels)
        lum = [0.3 * px[i] + 0.59 * px[i + 1] + 0.11 * px[i + 2] for i in range(0, len(px), 4)]
        mean = sum(lum) / len(lum)
        std = (sum((v - mean) ** 2 for v in lum) / len(lum)) ** 0.5
        if std < 0.02:
            print(f"BLANK screenshot: std {std:.4f}", flush=True)
            sys.exit(1)
        print(f"SHOT {OUT} {img.size[0]}x{img.size[1]} std={std:.3f}", flush=True)
    except Exception as e:  # a failed screenshot is a failed test, not a hung Blender
        print(f"SCREENSHOT FAILED: {e!r}", flush=True)
        sys.exit(1)
    bpy.ops.wm.quit_blender()


arrange()
bpy.app.timers.register(shoot, first_interval=3.0)
