"""Integer combinatorics of the tiling: Ammann's 16 Wang tiles, their substitution
and one infinite tiling per seed by random access (:mod:`.ammann`), and the tile
variants legal tilings have with the vertex stars at their corners
(:mod:`.variants`).  Knows nothing about water or light.

May import: core. No GL.
"""
