"""``caustics pool``: a pool laid on the seed's tiling, its floor drawn by the
mapping shader a window at a time (:mod:`.floor`), its walls lit, its outputs
and manifest (:mod:`.make`), its frames encoded on background threads while the
next ones are drawn (:mod:`.pipeline`), and the numbers that judge a floor
(:mod:`.metrics`).

May import: core, tiling, light, water, model, io, formats, gl, transport, bake, mapping.
"""
