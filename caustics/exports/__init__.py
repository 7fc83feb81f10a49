"""Folders for other programs: a bake's tile set for render-time mapping with
its examples (:mod:`.tiles`), a pool frame as glTF (:mod:`.gltf`) and the water
surface tiles (:mod:`.surface`).

May import: core, tiling, light, water, model, io, formats, gl, transport, bake,
mapping, pool, scenes.
"""
