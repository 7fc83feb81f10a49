"""Blender add-on: File > Import > Caustics pool folder.

It runs :func:`caustics.exports.blender.export_blender` inside Blender on the folder
chosen: the pool's image sequences are written into an export folder (by default
``POOL-blender`` beside the pool) together with its ``pool.blend``, and the same
scene is added to the open file as a new scene, made the window's.  The add-on
holds no scene code of its own, so it needs the caustics package in Blender's
Python; docs/blender.md says how to install both.
"""

from __future__ import annotations

from pathlib import Path

import bpy
from bpy.props import StringProperty

bl_info = {
    "name": "Caustics pool",
    "author": "caustics",
    "version": (0, 1, 0),
    "blender": (4, 2, 0),
    "location": "File > Import > Caustics pool folder",
    "description": "A pool folder of caustics (floor and wall caustics, water) as an "
                   "animated scene",
    "category": "Import-Export",
}

INSTALL = "install the caustics package into Blender's Python, as docs/blender.md says"


def default_out(pool: Path) -> Path:
    """The export folder of ``pool`` when none is given: ``POOL-blender`` beside it."""
    return pool.parent / f"{pool.name}-blender"


class ImportCausticsPool(bpy.types.Operator):
    """Import a folder made by caustics pool as an animated scene"""

    bl_idname = "import_scene.caustics_pool"
    bl_label = "Import Caustics Pool"
    bl_options = {"REGISTER", "UNDO"}

    directory: StringProperty(name="Pool folder", subtype="DIR_PATH")
    out: StringProperty(name="Export folder", subtype="DIR_PATH", default="",
                        description="Where the scene's image sequences and pool.blend are "
                        "written (default: POOL-blender beside the pool)")
    filter_folder: bpy.props.BoolProperty(default=True, options={"HIDDEN"})

    def invoke(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context: bpy.types.Context) -> set[str]:
        try:
            from caustics.core.errors import CausticsError
            from caustics.exports.blender import export_blender
        except ImportError as exc:
            self.report({"ERROR"}, f"caustics cannot be imported ({exc}): {INSTALL}")
            return {"CANCELLED"}
        pool = Path(bpy.path.abspath(self.directory))
        out = Path(bpy.path.abspath(self.out)) if self.out else default_out(pool)
        try:
            manifest = export_blender(pool, out, session="keep")
        except CausticsError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        if context.window is not None:
            context.window.scene = bpy.data.scenes[manifest.scene]
        self.report({"INFO"}, f"caustics pool: {manifest.loop_frames} frames, images in {out}")
        return {"FINISHED"}


def _menu(self: bpy.types.Menu, context: bpy.types.Context) -> None:
    self.layout.operator(ImportCausticsPool.bl_idname, text="Caustics pool folder")


def register() -> None:
    bpy.utils.register_class(ImportCausticsPool)
    bpy.types.TOPBAR_MT_file_import.append(_menu)


def unregister() -> None:
    bpy.types.TOPBAR_MT_file_import.remove(_menu)
    bpy.utils.unregister_class(ImportCausticsPool)
