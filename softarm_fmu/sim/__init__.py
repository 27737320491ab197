"""Running co-simulations: the master, one scenario end to end, its result files.

Owns: the master (:mod:`.cosim`: the FMU stepped at the controller's period, a
recording of named channels, the controller's declared telemetry), ``--param`` parsing
(:mod:`.params`), one scenario run with its metrics (:mod:`.run`), the result files
(:mod:`.results`) and the ``run`` / ``demo`` commands (:mod:`.commands`).

May import: the bottom layer, world, controller, fmu, fmi and evaluation.
"""
