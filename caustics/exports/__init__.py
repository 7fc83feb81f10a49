"""Folders for other programs: a bake's tile set for render-time mapping with
its examples (:mod:`.tiles`) and the library's ports to HLSL, WGSL and MSL
(:mod:`.ports`), a pool frame as glTF (:mod:`.gltf`), a pool's loop
as a Blender scene (:mod:`.blender`, with bpy only in :mod:`.blender_scene` and the
add-on :mod:`.blender_addon`), the pool scene as a WebGL 2 page (:mod:`.web`, its
page in web_page/) and the water surface tiles (:mod:`.surface`).

May import: core, tiling, light, water, model, io, formats, gl, transport, bake,
mapping, pool, scenes.
"""
