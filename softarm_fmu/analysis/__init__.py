"""Stability analysis of the PD-stop and null-space loops, checked against co-simulation.

Modules
-------
linearize
    The plant linearised from the FMU itself (Model Exchange directional derivatives).
loops
    The loops of the controller contract as discrete-time systems at ``dt``, with the
    actuator lags and the delays the co-simulation's exchange order introduces.
margins
    Gain, phase, delay, stability (1/Ms) and disk margins; closed-loop poles.
operating
    Operating points (the controller at rest at a goal) and the loop model there.
maps
    Stability maps over the gain planes.
validation
    Predicted against co-simulated small steps and critical gain multipliers.
report, cli
    ``softarm analyze``: report.md, report.json and the figures.

May import: every layer below it except studies (bottom, world, controller, fmu, fmi,
evaluation, sim).  Computation (linearize ... validation) is kept apart from rendering
(figures, report).
"""
from __future__ import annotations

__all__ = ["linearize", "loops", "margins", "operating", "maps", "validation", "report", "cli"]
