"""The ground every layer stands on: the errors users see and their exit codes
(:mod:`.errors`), the bounds checked before anything is allocated (:mod:`.limits`),
frame selections (:mod:`.frames`), the progress line (:mod:`.progress`) and the
interrupts held back while native libraries start (:mod:`.interrupts`), the
background workers' close-or-abort lifecycle (:mod:`.closing`), the jobs they run
off the critical path (:mod:`.writer`) and the numbers Python and the shaders
share (:mod:`.shared`).

May import: nothing from caustics. No GL.
"""
