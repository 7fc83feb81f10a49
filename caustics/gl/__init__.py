"""The GL plumbing and the only place a context is made: platform choice
(:mod:`.context`), the GLSL files as text (:mod:`.sources`, GL-free) and the
programs and strict uniform setter (:mod:`.shaders`), the text generated from
Python (:mod:`.generated`),
the additive float32 pass every GL stage uses (:mod:`.accumulate`), the scene
renders' float target (:mod:`.target`) and what a context can do (:mod:`.info`).

May import: core, tiling, light, water, model, io, formats.
"""
