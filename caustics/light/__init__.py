"""Light in numpy (:mod:`.optics`): the sun's direction, Snell refraction,
Fresnel transmittance, floor hits, the first focus of a curved surface, the
light path a renderer follows (:class:`.optics.Optics`) and a map's flux; the
scenes' clear sky, Preetham 1999 (:mod:`.sky`).  Knows nothing about water, files
or GL.

May import: core, tiling. No GL.
"""
