"""``caustics bake``: maps made from parameters (:mod:`.maps`: margins from a
bound, a tile's maps, finished maps found again), the run with resume and
``--jobs`` worker processes (:mod:`.run`), Dask clusters (:mod:`.cluster`, the
only importer of Dask) and writes off the critical path (:mod:`.writer`).

May import: core, tiling, light, water, model, io, formats, gl, transport.
"""
