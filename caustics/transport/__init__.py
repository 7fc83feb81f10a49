"""Light transport on the GPU: a tile's frames summed from its spectra
(:mod:`.evaluate`), one caustic map from one surface grid (:mod:`.refraction`),
and the four side walls' light from the strips of water next to them
(:mod:`.walls`).

May import: core, tiling, light, water, model, io, formats, gl.
"""
