"""Files, knowing nothing of what they mean: atomic writes of files and folders
(:mod:`.atomic`), EXR (:mod:`.exr`), tiled mip-mapped EXR of any size
(:mod:`.tiled_exr`), a deterministic PNG encoder (:mod:`.png`), tone mapping and
sRGB (:mod:`.tone`), looping MP4/GIF (:mod:`.video`) and the contact sheet
(:mod:`.contact_sheet`).

May import: core, tiling, light, water, model. No GL.
"""
