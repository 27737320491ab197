"""The world the arm moves in: obstacles, scenarios, exact clearances.

Owns: obstacle shapes and their signed distances (:mod:`.obstacles`), scenario files
(:mod:`.scenario`: goals, obstacles, start, duration), exact distances between the
arm's arc (or tube) and obstacles (:mod:`.clearance`).

May import: the bottom layer only (:mod:`softarm_fmu.errors`, :mod:`softarm_fmu.resources`,
:mod:`softarm_fmu.variables`, :mod:`softarm_fmu.telemetry`).
"""
