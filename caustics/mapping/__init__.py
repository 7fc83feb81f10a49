"""Render-time mapping: the atlas packing of a bake's maps and their means
(:mod:`.atlas`, GL-free) and
``glsl/library/caustics_mapping.glsl`` run on the GPU from Python: its tables, the
variant cache, and the lookups into textures (:mod:`.lookup`).

May import: core, tiling, light, water, model, io, formats, gl, transport, bake.
"""
