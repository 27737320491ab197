"""The navigation controller: the readable reference and the design surface of the toolbox.

Owns: gains (:mod:`.gains`), vector geometry (:mod:`.geometry`), geometric and speed
control with the PD stop (:mod:`.navigation`), the MFI and EFP fields
(:mod:`.avoidance`), null-space redundancy resolution with actuator targets
(:mod:`.redundancy`), the local obstacle sensor (:mod:`.sensor`), whole-body avoidance
(:mod:`.body`), and :class:`~softarm_fmu.controller.core.Controller`, one call per step.

May import: the bottom layer and :mod:`softarm_fmu.world`; never fmu, fmi or sim (a
controller knows nothing of how the plant is simulated).
"""
