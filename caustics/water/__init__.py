"""The water: the sea's parameters and spectra (:mod:`.waves`), the space-time
kernel, field operator and statistics (:mod:`.kernel`), the noise partition
that makes any local operator seamless on tile variants (:mod:`.noise`), and
water tiles and whole tilings' surfaces (:mod:`.surface`).  Only
:mod:`.surface` uses light, to resolve amplitude "auto" (where the light focuses).

May import: core, tiling, light. No GL.
"""
