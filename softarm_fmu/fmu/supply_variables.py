"""The SoftArmSupply FMU's variables, declared once.

``SoftArmSupply`` is the pneumatic supply of the soft arm -- a pressure regulator, a valve
and a volume (the bladder plus its hose) -- as a Co-Simulation FMU (FMI 2.0 and 3.0, C
sources in ``fmu_src/SoftArmSupply``, equations in ``docs/supply.md``).  This table is its
single source of truth: both ``modelDescription.xml`` files and the C value references
``fmu_src/SoftArmSupply/supply_vr.h`` are generated from it
(:mod:`softarm_fmu.fmu.supply_build`); ``tests/test_supply_fmu.py`` fails when the committed
header drifts from it.

:data:`BOUNDS` gives every parameter its physical range: it is written as FMI ``min`` /
``max`` and generated into the header, and the FMU refuses a value outside it at set time
(an FMI error whose message names the variable); relations between parameters
(``p_atm < p_supply``, ``p_start`` between them) are checked when initialisation ends.

Value references: Float64 from 1 (0 is ``time``, declared in FMI 3.0 only), then Int32,
then Boolean, each type contiguous, as in :mod:`softarm_fmu.fmu.nav_variables`.
"""
from __future__ import annotations

import math

from . import cs_layout
from .cs_layout import layout
from ..variables import Q_START_DEFAULT, TABLE1, Variable

#: ``modelIdentifier`` / ``modelName`` of the supply FMU.
MODEL_IDENTIFIER = "SoftArmSupply"

#: Specific gas constant of dry air [J/(kg K)] and room temperature [K].
R_AIR = 287.05
T_ROOM = 293.15
#: The bladder's volume at the relaxed length: pi r^2 l0 of the plant (Table 1) [m^3].
V_BLADDER = math.pi * TABLE1["r"] ** 2 * TABLE1["l0"]
#: A 1 m hose of 4 mm bore [m^3].
V_HOSE = math.pi * 0.002 ** 2 * 1.0
#: Time constant of the linear orifice + volume, V / (R T G) [s], that the default G gives.
TAU_VALVE = 0.05

#: Parameter defaults: name -> (value, unit, meaning).
PARAMETERS: dict[str, tuple[float, str, str]] = {
    "p_supply": (3.0e5, "Pa", "supply pressure: upper bound of the regulator's outlet (absolute)"),
    "p_atm": (TABLE1["p0"], "Pa", "ambient pressure the regulator vents to: lower bound of its outlet "
                                  "(the plant's relaxed pressure p0)"),
    "tau_reg": (0.03, "s", "time constant of the regulator's set-point tracking; 0 = ideal regulator"),
    "G": (round((V_BLADDER + V_HOSE) / (R_AIR * T_ROOM * TAU_VALVE), 13), "kg/(s.Pa)",
          "conductance of the linearised orifice: m_dot = G (p_reg - p) below the flow limit"),
    "m_dot_max": (1.0e-4, "kg/s", "flow limit of the valve (choked flow; about 5 normal litres per minute)"),
    "V_bladder": (round(V_BLADDER, 12), "m3", "bladder volume (pi r^2 l0 of the plant)"),
    "V_hose": (round(V_HOSE, 12), "m3", "hose volume (1 m of 4 mm bore)"),
    "R": (R_AIR, "J/(kg.K)", "specific gas constant (dry air)"),
    "T": (T_ROOM, "K", "gas temperature (isothermal)"),
    "p_start": (Q_START_DEFAULT[5], "Pa", "start pressure of the regulator outlet and of the volume "
                                          "(the plant's start q[6])"),
}

#: Physical range of each parameter (min, max), inclusive; ``G``, ``m_dot_max``, ``V_bladder``
#: must be > 0 (their min is a small positive number, checked as ``> 0`` by the C code too).
BOUNDS: dict[str, tuple[float, float]] = {
    "p_supply": (1.0e4, 1.0e7),
    "p_atm": (1.0e4, 2.0e5),
    "tau_reg": (0.0, 10.0),
    "G": (1.0e-15, 1.0e-3),
    "m_dot_max": (1.0e-9, 1.0),
    "V_bladder": (1.0e-9, 1.0),
    "V_hose": (0.0, 1.0),
    "R": (100.0, 5000.0),
    "T": (150.0, 500.0),
    "p_start": (1.0e4, 1.0e7),
}

#: ``valve_state`` codes.
VALVE_STATES: dict[str, int] = {"venting_limited": -1, "linear": 0, "filling_limited": 1}


def _f(name: str, causality: str, variability: str, unit: str, description: str,
       start: float | None = None, initial: str | None = None) -> Variable:
    return Variable(name, "Float64", causality, variability, (), (unit,), description,  # type: ignore[arg-type]
                    None if start is None else (float(start),), initial)


_DECLARED: tuple[Variable, ...] = (
    *(_f(k, "parameter", "fixed", u, d, v, "exact") for k, (v, u, d) in PARAMETERS.items()),
    _f("p_set", "input", "continuous", "Pa",
       "pressure set-point (the controller's q_cmd[6]), held over a step; clamped into [p_atm, p_supply]",
       Q_START_DEFAULT[5]),
    _f("p", "output", "continuous", "Pa", "delivered pressure: the volume's (to the plant's q_cmd[6])",
       None, "calculated"),
    _f("p_reg", "output", "continuous", "Pa", "regulator outlet pressure", None, "calculated"),
    _f("m_dot", "output", "continuous", "kg/s", "mass flow through the valve into the volume", None, "calculated"),
    _f("t_flow_limited", "output", "continuous", "s", "time the valve was at its flow limit since the start",
       None, "calculated"),
    _f("t_supply_limited", "output", "continuous", "s",
       "time the set-point lay outside [p_atm, p_supply] since the start", None, "calculated"),
    Variable("valve_state", "Int32", "output", "discrete", (), ("",),  # type: ignore[arg-type]
             "valve regime at the end of the last step: -1 venting at the flow limit, 0 linear orifice, "
             "+1 filling at the flow limit", None, "calculated"),
    Variable("saturated", "Boolean", "output", "discrete", (), ("",),
             "during the last step the set-point was clamped or the flow was limited", None, "calculated"),
)

#: The value-reference layout (:mod:`.cs_layout`): type order, the variables with their value
#: references, the time's, first value reference and count per type, the variable of a name.
TYPES, VR_TIME = cs_layout.TYPES, cs_layout.VR_TIME
VARIABLES, FIRST_VR, COUNT, by_name = layout("SoftArmSupply", _DECLARED).exports()


def defaults() -> dict[str, float]:
    """Parameter name -> default value."""
    return {k: v for k, (v, _, _) in PARAMETERS.items()}


__all__ = ["MODEL_IDENTIFIER", "PARAMETERS", "BOUNDS", "VALVE_STATES", "VARIABLES", "VR_TIME", "FIRST_VR",
           "COUNT", "TYPES", "by_name", "defaults", "R_AIR", "T_ROOM", "V_BLADDER", "V_HOSE", "TAU_VALVE"]
