"""The SoftArmNav controller FMU's variables, declared once.

``SoftArmNav`` is the navigation controller of :mod:`softarm_fmu.controller` (tip or
whole-body avoidance, parameter ``avoidance``) as a Co-Simulation FMU (FMI 2.0 and 3.0, C sources in
``fmu_src/SoftArmNav``).  This table is its single source of truth, as
:mod:`softarm_fmu.variables` is the plant's: both ``modelDescription.xml`` files and the
C value references ``fmu_src/SoftArmNav/nav_vr.h`` are generated from it
(:mod:`softarm_fmu.fmu.nav_build`); ``tests/test_nav_fmu.py`` fails when the committed
header drifts from it and when a default here differs from
:class:`~softarm_fmu.controller.gains.Gains` or the plant's declaration (this module
sits in the ``fmu`` layer and may not import the controller).

Value references: Float64 from 1 (0 is ``time``, declared in FMI 3.0 only), then Int32,
then Boolean, each type contiguous; element ``k`` (row-major, 0-based) of an array
lives at ``vr + k``.  FMI 2.0 declares one scalar per element (``goal_pos[2,3]``,
1-based); FMI 3.0 one array.

Capacity: :data:`MAX_GOALS` goals and :data:`MAX_OBSTACLES` obstacles (the parameter
arrays have that many rows; ``n_goals`` / ``n_obstacles`` say how many are used).
Obstacle kinds (``obs_kind``): :data:`OBSTACLE_KINDS`.  Goal indices are 0-based.
Avoidance modes (``avoidance``): :data:`AVOIDANCE`; body mode reads the plant outputs
``phi``, ``length`` and ``J_body`` (:data:`BODY_INPUTS`, ``J_body`` of the plant's shape
``(N_BODY, 3, 6)``), tip mode ignores them.
"""
from __future__ import annotations

from typing import Sequence

from . import cs_layout
from .cs_layout import layout
from ..variables import N_BODY, Q_MAX_DEFAULT, Q_MIN_DEFAULT, Q_START_DEFAULT, Q_UNITS, TABLE1, Variable

#: ``modelIdentifier`` / ``modelName`` of the controller FMU.
MODEL_IDENTIFIER = "SoftArmNav"
#: Goals and obstacles the FMU holds at most (rows of the parameter arrays).
MAX_GOALS = 8
MAX_OBSTACLES = 16
#: ``obs_kind`` codes (0: unused row).
OBSTACLE_KINDS: dict[str, int] = {"none": 0, "sphere": 1, "rectangle": 2, "box": 3}
#: ``field`` codes: the avoidance field.
FIELDS: dict[str, int] = {"mfi": 0, "efp": 1}
#: ``avoidance`` codes: the paper's (tip only, the default) and the whole body
#: (docs/body_avoidance.md).
AVOIDANCE: dict[str, int] = {"tip": 0, "body": 1}
#: Plant outputs body mode reads besides the tip mode's (inputs of the same names).
BODY_INPUTS: tuple[str, ...] = ("phi", "length", "J_body")
#: Body-mode defaults: :mod:`softarm_fmu.controller.body` ``D_STOP`` [m] and ``K_SAFE`` [1/s]
#: (a test checks they agree).
BODY_DEFAULTS: dict[str, float] = {"d_stop": 0.004, "k_safe": 2.0}

#: Gain defaults: :class:`softarm_fmu.controller.gains.Gains` (a test checks they agree).
GAIN_DEFAULTS: dict[str, float] = {
    "K_omega": 10.0, "K_v": 50.0, "c": 1.5, "v_d": 0.025, "r_gl": 0.05, "r_l": 0.04,
    "K_P": 6.0, "K_D": 4.5, "K_Pz": 1.0, "K_Dz": 1.8, "lambda": 1.0, "c_e": 2.0e-5,
    "dt": 0.02, "f_min": 0.0, "f_max": 5.0,
}
#: Units and meaning of each gain.
_GAIN_DOC: dict[str, tuple[str, str]] = {
    "K_omega": ("1/s", "geometric (direction) control gain, eq. 8"),
    "K_v": ("1/s", "speed control gain, eq. 10"),
    "c": ("m/s", "magnetic-field (MFI) avoidance gain, eq. 13"),
    "v_d": ("m/s", "desired tip speed"),
    "r_gl": ("m", "goal distance below which the PD stop acts, eq. 11"),
    "r_l": ("m", "sensor range (the avoidance fields vanish beyond it)"),
    "K_P": ("1/s2", "PD-stop gain on the goal error"),
    "K_D": ("1/s", "PD-stop gain on the commanded velocity"),
    "K_Pz": ("1/s2", "null-space target gain, eq. 18"),
    "K_Dz": ("1/s", "null-space damping gain, eq. 18"),
    "lambda": ("1", "null-space weight of eq. 14 (0: targets off)"),
    "c_e": ("m3/s2", "electric-field (EFP) baseline constant"),
    "dt": ("s", "control period; every doStep must have this length"),
    "f_min": ("N", "lower tendon tension of the tendon target's mid-value"),
    "f_max": ("N", "upper tendon tension of the tendon target's mid-value"),
}
#: Default goal (row 1 of goal_pos; the other rows are 0) and tolerance.
GOAL_DEFAULT = (0.15, 0.0, 0.12)
GOAL_TOLERANCE_DEFAULT = 0.002

_G, _O = MAX_GOALS, MAX_OBSTACLES


def _f(name: str, causality: str, variability: str, shape: tuple[int, ...], units: Sequence[str] | str,
       description: str, start: Sequence[float] | None = None, initial: str | None = None) -> Variable:
    n = 1
    for d in shape:
        n *= d
    u = (units,) * n if isinstance(units, str) else tuple(units)
    return Variable(name, "Float64", causality, variability, shape, u, description,  # type: ignore[arg-type]
                    None if start is None else tuple(float(x) for x in start), initial)


def _i(name: str, causality: str, variability: str, shape: tuple[int, ...], description: str,
       start: Sequence[int] | None = None, initial: str | None = None) -> Variable:
    n = 1
    for d in shape:
        n *= d
    return Variable(name, "Int32", causality, variability, shape, ("",) * n, description,  # type: ignore[arg-type]
                    None if start is None else tuple(int(x) for x in start), initial)


def _b(name: str, description: str) -> Variable:
    return Variable(name, "Boolean", "output", "discrete", (), ("",), description, None, "calculated")


_J_UNITS = tuple(u for _ in range(3) for u in ("1", "1", "m/N", "m/N", "m/N", "m/Pa"))
_J_BODY_UNITS = _J_UNITS * N_BODY
_P = ("parameter", "fixed")

_DECLARED: tuple[Variable, ...] = (
    # --- plant values the controller needs (the plant FMU's parameters of the same names)
    _f("r", *_P, (), "m", "plant cross-sectional radius", (TABLE1["r"],), "exact"),
    _f("E", *_P, (), "Pa", "plant Young's modulus", (TABLE1["E"],), "exact"),
    _f("p0", *_P, (), "Pa", "plant relaxed pressure", (TABLE1["p0"],), "exact"),
    _f("l0", *_P, (), "m", "plant relaxed length", (TABLE1["l0"],), "exact"),
    _f("q_min", *_P, (6,), Q_UNITS, "plant actuator range, lower bounds", Q_MIN_DEFAULT, "exact"),
    _f("q_max", *_P, (6,), Q_UNITS, "plant actuator range, upper bounds", Q_MAX_DEFAULT, "exact"),
    # --- gains (softarm_fmu.controller.gains.Gains)
    *(_f(k, *_P, (), _GAIN_DOC[k][0], _GAIN_DOC[k][1], (v,), "exact") for k, v in GAIN_DEFAULTS.items()),
    _f("r_ref", *_P, (3,), "1", "unit reference direction of eq. 7-9", (1.0, 0.0, 0.0), "exact"),
    _f("clearance_radius", *_P, (), "m",
       "radius subtracted from the sensed distance by both fields (Python default: the plant's r)",
       (TABLE1["r"],), "exact"),
    _i("field", *_P, (), "avoidance field: 0 = MFI (eq. 12-13), 1 = EFP baseline", (0,), "exact"),
    _i("avoidance", *_P, (),
       "avoidance mode: 0 = tip (the paper's), 1 = whole body (reads phi, length, J_body)", (0,), "exact"),
    _i("safety", *_P, (), "body mode: 1 = safety layer on (task-priority inversion near contact), 0 = off",
       (1,), "exact"),
    _f("d_stop", *_P, (), "m", "body mode, safety layer: tube clearance at which a body point may no longer "
       "approach (>= 0)", (BODY_DEFAULTS["d_stop"],), "exact"),
    _f("k_safe", *_P, (), "1/s", "body mode, safety layer: gain of the allowed approach speed "
       "k_safe (d - d_stop) (> 0)", (BODY_DEFAULTS["k_safe"],), "exact"),
    _f("q0", *_P, (6,), Q_UNITS, "set-points at the start (the plant's start state q)",
       Q_START_DEFAULT, "exact"),
    # --- goals, visited in order
    _i("n_goals", *_P, (), f"number of goals used (1..{_G})", (1,), "exact"),
    _f("goal_pos", *_P, (_G, 3), "m", "goal positions, one row per goal",
       GOAL_DEFAULT + (0.0,) * (3 * _G - 3), "exact"),
    _f("goal_tol", *_P, (_G,), "m", "goal tolerances (> 0)", (GOAL_TOLERANCE_DEFAULT,) * _G, "exact"),
    # --- obstacles, seen through the tip sensor
    _i("n_obstacles", *_P, (), f"number of obstacles used (0..{_O})", (0,), "exact"),
    _i("obs_kind", *_P, (_O,), "obstacle kind: 1 = sphere, 2 = rectangle (plate), 3 = box (axis-aligned)",
       (0,) * _O, "exact"),
    _f("obs_center", *_P, (_O, 3), "m", "obstacle centres", (0.0,) * (3 * _O), "exact"),
    _f("obs_radius", *_P, (_O,), "m", "sphere radius (spheres only)", (0.0,) * _O, "exact"),
    _f("obs_u", *_P, (_O, 3), "1", "rectangle in-plane unit axis u (rectangles only)",
       (1.0, 0.0, 0.0) * _O, "exact"),
    _f("obs_v", *_P, (_O, 3), "1", "rectangle in-plane unit axis v, perpendicular to u (rectangles only)",
       (0.0, 0.0, 1.0) * _O, "exact"),
    _f("obs_size", *_P, (_O, 3), "m",
       "side lengths: rectangle along u, v (third unused); box along x, y, z", (0.0,) * (3 * _O), "exact"),
    # --- inputs: the plant outputs read at the start of each step
    _f("q", "input", "continuous", (6,), Q_UNITS, "measured actuator state (plant output q)", Q_START_DEFAULT),
    _f("x_tip", "input", "continuous", (3,), "m", "measured tip position (plant output x_tip)", (0.0,) * 3),
    _f("J", "input", "continuous", (3, 6), _J_UNITS, "tip Jacobian (plant output J, row-major)", (0.0,) * 18),
    _f("kappa", "input", "continuous", (), "1/m", "measured curvature (plant output kappa)", (0.0,)),
    _f("phi", "input", "continuous", (), "rad", "measured bending-plane angle (plant output phi; body mode)",
       (0.0,)),
    _f("length", "input", "continuous", (), "m", "measured arm length (plant output length; body mode)",
       (TABLE1["l0"],)),
    _f("J_body", "input", "continuous", (N_BODY, 3, 6), _J_BODY_UNITS,
       "backbone Jacobians d body[k]/dq (plant output J_body, row-major; body mode)", (0.0,) * (N_BODY * 18)),
    # --- outputs: after doStep(t, h), the values computed from the inputs at t
    _f("q_cmd", "output", "discrete", (6,), Q_UNITS, "actuator set-points to hold over the step",
       None, "calculated"),
    _f("xdot", "output", "discrete", (3,), "m/s", "commanded tip velocity", None, "calculated"),
    _f("r_o", "output", "discrete", (3,), "m",
       "sensed tip-to-obstacle vector (0 when nothing is in range, see sensed)", None, "calculated"),
    _f("goal_time", "output", "discrete", (_G,), "s", "time each goal was reached (-1: not yet)",
       None, "calculated"),
    _f("body_point", "output", "discrete", (3,), "m",
       "body mode: arc point of the nearest body reading that acted in the step (NaN: none; tip mode: NaN)",
       None, "calculated"),
    _f("body_s", "output", "discrete", (), "m", "body mode: its arc length (NaN: none; tip mode: NaN)",
       None, "calculated"),
    _i("goal_index", "output", "discrete", (), "current goal (0-based)", None, "calculated"),
    _b("done", "every goal reached (the PD stop holds the last)"),
    _b("sensed", "an obstacle is within the sensor range (r_o valid)"),
)

#: The value-reference layout (:mod:`.cs_layout`): type order, the variables with their value
#: references, the time's, first value reference and count per type, the variable of a name.
TYPES, VR_TIME = cs_layout.TYPES, cs_layout.VR_TIME
VARIABLES, FIRST_VR, COUNT, by_name = layout("SoftArmNav", _DECLARED).exports()


__all__ = ["MODEL_IDENTIFIER", "MAX_GOALS", "MAX_OBSTACLES", "OBSTACLE_KINDS", "FIELDS", "AVOIDANCE", "BODY_INPUTS",
           "BODY_DEFAULTS", "N_BODY", "GAIN_DEFAULTS",
           "VARIABLES", "VR_TIME", "FIRST_VR", "COUNT", "TYPES", "by_name"]
