"""natmo for Blender: how natural does the active armature's action look?

Scores the action through a running natmo-server (address, TLS, model in the add-on's
preferences) or offline with `natmo score --model-file` when no server is set, and shows the
answer where an animator looks: timeline markers at the start and end of each unnatural
span, the per-frame score as a curve on the scene (Graph Editor, property natmo_frame_score),
flagged bones in red, the verdict and worst joints in a panel of the 3-D view's and the Dope
Sheet's sidebars (tab "natmo") and first in Properties > Scene, and a button that jumps to
the worst frame.
Install: Edit > Preferences > Add-ons > Install..., pick natmo_blender.zip (built by cmake
as build/natmo_blender.zip).
"""
import json

import bpy

from . import scoring

bl_info = {
    "name": "natmo: motion naturalness",
    "author": "natmo",
    "version": (0, 6, 0),
    "blender": (3, 4, 0),
    "location": "3D View / Dope Sheet > Sidebar > natmo; Properties > Scene",
    "description": "Scores how natural the active armature's action looks, with natmo",
    "category": "Animation",
}


class NatmoPreferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    server: bpy.props.StringProperty(name="Server", default="127.0.0.1:50051",
                                     description="natmo-server host:port; empty: score offline with the model file")
    model: bpy.props.StringProperty(name="Model", default="", description="Model name (empty: the server's default)")
    tls_ca: bpy.props.StringProperty(name="TLS CA", subtype="FILE_PATH", description="PEM CA (enables TLS)")
    tls_cert: bpy.props.StringProperty(name="TLS certificate", subtype="FILE_PATH", description="PEM client certificate")
    tls_key: bpy.props.StringProperty(name="TLS key", subtype="FILE_PATH", description="PEM client key")
    model_file: bpy.props.StringProperty(name="Model file", subtype="FILE_PATH",
                                         description="Offline scoring (no server): a .natmo model bundle")
    natmo_path: bpy.props.StringProperty(name="natmo command", default="natmo", subtype="FILE_PATH",
                                         description="The natmo command line (on PATH, or its path)")
    timeout: bpy.props.FloatProperty(name="Timeout (s)", default=60.0, min=1.0)

    def draw(self, context):
        col = self.layout.column()
        for name in ("server", "model", "tls_ca", "tls_cert", "tls_key", "model_file", "natmo_path", "timeout"):
            col.prop(self, name)


def prefs(context):
    return context.preferences.addons[__package__].preferences


class NATMO_OT_score_action(bpy.types.Operator):
    """Score the active armature's action with natmo"""
    bl_idname = "natmo.score_action"
    bl_label = "Score action"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        try:
            summary = scoring.score_action(context, prefs(context))
        except scoring.ScoringError as e:
            self.report({"ERROR"}, f"natmo: {e}")
            return {"CANCELLED"}
        self.report({"INFO"}, f"natmo: {'natural' if summary['natural'] else 'UNNATURAL'} "
                              f"{summary['score']:.2f} (threshold {summary['threshold']:.2f})")
        return {"FINISHED"}


class NATMO_OT_jump_to_worst(bpy.types.Operator):
    """Go to the frame natmo scored worst"""
    bl_idname = "natmo.jump_to_worst"
    bl_label = "Jump to worst frame"

    @classmethod
    def poll(cls, context):
        return scoring.RESULT_KEY in context.scene

    def execute(self, context):
        context.scene.frame_set(json.loads(context.scene[scoring.RESULT_KEY])["worst_frame"])
        return {"FINISHED"}


class NATMO_OT_clear(bpy.types.Operator):
    """Remove natmo's markers, score curve and bone colours"""
    bl_idname = "natmo.clear"
    bl_label = "Clear"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        scoring.clear(context.scene, context.active_object)
        return {"FINISHED"}


def draw_panel(layout, context):
    layout.operator(NATMO_OT_score_action.bl_idname, icon="ARMATURE_DATA")
    scene = context.scene
    if scoring.RESULT_KEY not in scene:
        layout.label(text="Not scored yet")
        return
    r = json.loads(scene[scoring.RESULT_KEY])
    box = layout.box()
    box.label(text="Natural" if r["natural"] else "UNNATURAL", icon="CHECKMARK" if r["natural"] else "ERROR")
    box.label(text=f"Score {r['score']:.2f} (threshold {r['threshold']:.2f})")
    box.label(text=f"Worst: {r['worst_member']}")
    box.label(text=r["model"], icon="INFO")
    if r["flagged"]:
        col = layout.column(align=True)
        col.label(text="Flagged:")
        for f in r["flagged"][:8]:
            col.label(text=f"  {f['name']} ({f['kind']}) {f['score']:.1f}")
    if r["spans"]:
        col = layout.column(align=True)
        col.label(text="Unnatural frames:")
        for s in r["spans"][:8]:
            col.label(text=f"  {s['start']}-{s['end']}: {s['member']} {s['score']:.1f}")
    row = layout.row(align=True)
    row.operator(NATMO_OT_jump_to_worst.bl_idname, icon="NEXT_KEYFRAME")
    row.operator(NATMO_OT_clear.bl_idname, icon="X")


class _NatmoPanel:
    bl_label = "natmo"

    def draw(self, context):
        draw_panel(self.layout, context)


class NATMO_PT_view3d(_NatmoPanel, bpy.types.Panel):
    bl_idname, bl_space_type, bl_region_type, bl_category = "NATMO_PT_view3d", "VIEW_3D", "UI", "natmo"


class NATMO_PT_dopesheet(_NatmoPanel, bpy.types.Panel):
    bl_idname, bl_space_type, bl_region_type, bl_category = "NATMO_PT_dopesheet", "DOPESHEET_EDITOR", "UI", "natmo"


class NATMO_PT_scene(_NatmoPanel, bpy.types.Panel):
    """The same panel first in Properties > Scene, where it needs no sidebar tab."""
    bl_idname, bl_space_type, bl_region_type, bl_context, bl_order = "NATMO_PT_scene", "PROPERTIES", "WINDOW", "scene", 0


CLASSES = (NatmoPreferences, NATMO_OT_score_action, NATMO_OT_jump_to_worst, NATMO_OT_clear, NATMO_PT_view3d,
           NATMO_PT_dopesheet, NATMO_PT_scene)


def register():
    for c in CLASSES:
        bpy.utils.register_class(c)


def unregister():
    for c in reversed(CLASSES):
        bpy.utils.unregister_class(c)
