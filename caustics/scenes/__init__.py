"""Pictures through a camera (:mod:`.camera`): the pool of Figures 7 and 8 with
its tile albedo (:mod:`.pool`, :mod:`.albedo`; the scene as read from its folders,
GL-free, :mod:`.pool_scene`, and its draw as data, GL-free, :mod:`.pool_draw`,
which the exports read too) and the open sea of Figure 9
(:mod:`.ocean`; its light and shallow floor :mod:`.sea`, its levels of detail
:mod:`.levels`), each into a render folder.

May import: core, tiling, light, water, model, io, formats, gl, transport, bake, mapping, pool.
"""
