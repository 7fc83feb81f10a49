"""``caustics bake``: maps made from parameters (:mod:`.maps`: margins from a
bound, a tile's maps, finished maps found again), the run with resume and
``--jobs`` worker processes (:mod:`.run`, its map writes off the critical path on
:mod:`caustics.core.writer`) and Dask clusters (:mod:`.cluster`, the only importer
of Dask).

May import: core, tiling, light, water, model, io, formats, gl, transport.
"""
