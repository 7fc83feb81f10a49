"""The ground every layer stands on: the errors users see and their exit codes
(:mod:`.errors`), the bounds checked before anything is allocated (:mod:`.limits`),
frame selections (:mod:`.frames`), the progress line (:mod:`.progress`) and the
interrupts held back while native libraries start (:mod:`.interrupts`) and the
background workers' close-or-abort lifecycle (:mod:`.closing`).

May import: nothing from caustics. No GL.
"""
