"""Many runs: the randomised bench and the measured claims of the paper.

Owns: ``softarm bench`` (:mod:`.bench`) and the claims matrix (:mod:`.claims`).

May import: every layer below it (bottom, world, controller, fmu, fmi, evaluation, sim).
"""
