"""The model in numpy: :class:`.params.BakeParams` (everything that decides a
bake's pixels, and the one rule for the viewing IOR and absorption that the
renders and exports share), the water a bake refracts, and the independent
CPU implementations the tests compare the GL path against (:mod:`.reference`,
:mod:`.reference_box`), and the pool's box, its walls' places (:mod:`.box`).

May import: core, tiling, light, water. No GL.
"""
