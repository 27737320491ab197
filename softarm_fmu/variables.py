"""The SoftArm FMU's variables, declared once.

This table is the single source of truth for the FMU's interface.  Both
``modelDescription.xml`` files (FMI 2.0 and FMI 3.0), the C value-reference
header ``fmu_src/SoftArm/vr.h`` and the variable table in ``README.md`` are
generated from it (see :mod:`softarm_fmu.fmu.codegen`); a test fails when the
committed generated files drift from it.

Value references
----------------
Float64 storage is one flat array of doubles inside the C model.  Every
variable has a *base* value reference ``vr``; element ``k`` (row-major, 0-based)
of an array variable lives at ``vr + k``.

* FMI 2.0 declares one scalar per element, named with the structured naming
  convention (``q[3]``, ``J[2,5]``, 1-based), with value reference ``vr + k``.
* FMI 3.0 declares one array variable with value reference ``vr``.

Value reference 0 is the independent variable ``time`` (declared in FMI 3.0
only, as FMI 2.0 has no variable for it).  Boolean variables have their own
storage; their value references follow the Float64 ones.

Index order of ``q`` (and of every 6-vector): base x, base y, f1, f2, f3, p.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Literal, Sequence

#: Names of the six actuators, in the order used everywhere.
ACTUATORS: tuple[str, ...] = ("base_x", "base_y", "f1", "f2", "f3", "p")

#: SI unit of each actuator coordinate.
Q_UNITS: tuple[str, ...] = ("m", "m", "N", "N", "N", "Pa")

#: Table 1 of the paper (as far as legible, see docs/model.md#parameters).
TABLE1 = {"r": 0.015, "E": 60000.0, "p0": 100000.0, "l0": 0.09}

#: Default actuator dynamics and ranges (docs/model.md#kinematics and #actuator-dynamics).
TAU_DEFAULT = (0.10, 0.10, 0.05, 0.05, 0.05, 0.10)
RATE_MAX_DEFAULT = (0.10, 0.10, 20.0, 20.0, 20.0, 1.0e5)
Q_MIN_DEFAULT = (-1.0, -1.0, 0.0, 0.0, 0.0, 1.0e5)
Q_MAX_DEFAULT = (1.0, 1.0, 5.0, 5.0, 5.0, 2.5e5)

#: Default start configuration: base at the origin, equal (straight) tendon
#: tensions, pressure inside its range.
Q_START_DEFAULT = (0.0, 0.0, 0.5, 0.5, 0.5, 1.2e5)

#: Number of backbone points in ``body`` and ``J_body`` (s = 0, l/(N-1), ..., l), N >= 2.
#: The C model takes it from the generated ``vr.h`` (``SOFTARM_N_BODY``), so changing it
#: here (and regenerating) is all a build with another number of points needs.
N_BODY = 11

Causality = Literal["parameter", "input", "output", "local"]
Variability = Literal["fixed", "tunable", "continuous", "discrete"]


@dataclass(frozen=True)
class Variable:
    """One (scalar or array) variable of the FMU.

    Parameters
    ----------
    name : str
        Name as seen by FMI tools (FMI 3.0 array name; FMI 2.0 prefix).
    type : {"Float64", "Boolean"}
        Data type.
    causality, variability : str
        FMI causality and variability.
    shape : tuple of int
        ``()`` for a scalar, ``(n,)``, ``(n, m)`` or ``(n, m, k)`` for arrays (row-major).
    units : tuple of str
        One unit per element (``""`` for Booleans).  FMI 2.0 writes the
        element's unit; FMI 3.0 writes the common unit when all elements
        share one, and none otherwise (an FMI 3.0 array has a single unit).
    start : tuple of float or None
        Start values, one per element, or ``None`` (calculated).
    initial : str or None
        FMI ``initial`` attribute, or ``None`` for the default.
    description : str
        Human-readable meaning.
    vr : int
        Base value reference (assigned by :func:`_layout`).
    derivative_of : str or None
        For a state derivative, the name of the state.
    min, max : float or None
        Declared bounds (scalar variables): written as ``min`` / ``max`` into both model
        descriptions and, as ``SOFTARM_MIN_<name>`` / ``SOFTARM_MAX_<name>``, into ``vr.h``,
        where the FMU's setters check them (an Error naming the value otherwise).  They are
        numerical-safety bounds, far outside any arm the model describes; the toolbox's
        own, tighter ranges for runs are ``softarm_fmu.sim.params.PLANT_BOUNDS``.
    """

    name: str
    type: Literal["Float64", "Boolean"]
    causality: Causality
    variability: Variability
    shape: tuple[int, ...]
    units: tuple[str, ...]
    description: str
    start: tuple[float, ...] | None = None
    initial: str | None = None
    derivative_of: str | None = None
    vr: int = field(default=-1)
    min: float | None = None
    max: float | None = None

    @property
    def size(self) -> int:
        """Number of scalar elements."""
        n = 1
        for d in self.shape:
            n *= d
        return n

    def element_names(self) -> list[str]:
        """FMI 2.0 structured names of the elements (1-based indices)."""
        if not self.shape:
            return [self.name]
        if self.derivative_of is not None:
            base = self.derivative_of
            return [f"der({n})" for n in _names(base, self.shape)]
        return _names(self.name, self.shape)

    def common_unit(self) -> str | None:
        """The unit shared by all elements, or ``None`` if they differ."""
        u = set(self.units)
        return self.units[0] if len(u) == 1 else None


def _names(base: str, shape: Sequence[int]) -> list[str]:
    """Row-major structured names, 1-based: ``q[3]``, ``J[2,5]``, ``J_body[11,3,6]``."""
    return [f"{base}[{','.join(str(i + 1) for i in idx)}]"
            for idx in itertools.product(*(range(n) for n in shape))]


def _rep(u: str, n: int) -> tuple[str, ...]:
    return (u,) * n


#: Units of d x / d q for one position component x [m]: base x, base y, f1, f2, f3, p.
_DXDQ_UNITS = ("1", "1", "m/N", "m/N", "m/N", "m/Pa")
_J_UNITS = tuple(u for _ in range(3) for u in _DXDQ_UNITS)
_J_BODY_UNITS = tuple(u for _ in range(N_BODY * 3) for u in _DXDQ_UNITS)
_RATE_UNITS = ("m/s", "m/s", "N/s", "N/s", "N/s", "Pa/s")
_DER_UNITS = _RATE_UNITS

_DECLARED: tuple[Variable, ...] = (
    Variable("r", "Float64", "parameter", "fixed", (), ("m",),
             "cross-sectional radius (tendon offset)", (TABLE1["r"],), "exact", min=1e-9, max=1e3),
    Variable("E", "Float64", "parameter", "fixed", (), ("Pa",),
             "Young's modulus of the arm", (TABLE1["E"],), "exact", min=1.0, max=1e13),
    Variable("p0", "Float64", "parameter", "fixed", (), ("Pa",),
             "initial (relaxed) pressure", (TABLE1["p0"],), "exact", min=-1e10, max=1e10),
    Variable("l0", "Float64", "parameter", "fixed", (), ("m",),
             "initial (relaxed) length", (TABLE1["l0"],), "exact", min=1e-9, max=1e3),
    Variable("tau", "Float64", "parameter", "fixed", (6,), _rep("s", 6),
             "actuator time constants; 0 = ideal actuator", TAU_DEFAULT, "exact"),
    Variable("rate_max", "Float64", "parameter", "fixed", (6,), _RATE_UNITS,
             "actuator rate limits; 0 = no limit", RATE_MAX_DEFAULT, "exact"),
    Variable("q_min", "Float64", "parameter", "fixed", (6,), Q_UNITS,
             "actuator range, lower bounds", Q_MIN_DEFAULT, "exact"),
    Variable("q_max", "Float64", "parameter", "fixed", (6,), Q_UNITS,
             "actuator range, upper bounds", Q_MAX_DEFAULT, "exact"),
    Variable("q_cmd", "Float64", "input", "continuous", (6,), Q_UNITS,
             "actuator set-points", Q_START_DEFAULT),
    Variable("q", "Float64", "output", "continuous", (6,), Q_UNITS,
             "actuator states (base x, base y, f1, f2, f3, p)", Q_START_DEFAULT, "exact"),
    Variable("der(q)", "Float64", "local", "continuous", (6,), _DER_UNITS,
             "time derivative of the actuator states", None, "calculated",
             derivative_of="q"),
    Variable("kappa", "Float64", "output", "continuous", (), ("1/m",), "curvature"),
    Variable("phi", "Float64", "output", "continuous", (), ("rad",),
             "bending plane angle (0 when straight)"),
    Variable("length", "Float64", "output", "continuous", (), ("m",), "arm length"),
    Variable("x_tip", "Float64", "output", "continuous", (3,), _rep("m", 3),
             "tip position in the world frame"),
    Variable("t_tip", "Float64", "output", "continuous", (3,), _rep("1", 3),
             "unit tangent at the tip"),
    Variable("J", "Float64", "output", "continuous", (3, 6), _J_UNITS,
             "Jacobian d x_tip / d q (row-major, exact)"),
    Variable("body", "Float64", "output", "continuous", (N_BODY, 3), _rep("m", N_BODY * 3),
             "backbone points from base (s = 0) to tip (s = l), row-major"),
    Variable("J_body", "Float64", "output", "continuous", (N_BODY, 3, 6), _J_BODY_UNITS,
             "backbone Jacobian d body[k] / d q (row-major, exact; the last point, the tip, "
             "equals J; computed when read)"),
    Variable("saturated", "Boolean", "output", "discrete", (6,), _rep("", 6),
             "set-point clamped into range or rate limit active"),
)


def _layout(decl: Sequence[Variable]) -> tuple[Variable, ...]:
    """Assign base value references: Float64 first (from 1), then Boolean."""
    out: list[Variable] = []
    vr = 1  # 0 is time
    for v in decl:
        if v.type == "Float64":
            out.append(_replace_vr(v, vr))
            vr += v.size
    for v in decl:
        if v.type == "Boolean":
            out.append(_replace_vr(v, vr))
            vr += v.size
    order = {v.name: i for i, v in enumerate(decl)}
    return tuple(sorted(out, key=lambda v: order[v.name]))


def _replace_vr(v: Variable, vr: int) -> Variable:
    from dataclasses import replace

    return replace(v, vr=vr)


#: All variables with their value references, in declaration order.
VARIABLES: tuple[Variable, ...] = _layout(_DECLARED)

#: Value reference of the independent variable (FMI 3.0 only).
VR_TIME = 0

#: Total number of Float64 scalars in the C model's storage (index 0 = time).
N_FLOAT64 = 1 + sum(v.size for v in VARIABLES if v.type == "Float64")
#: Total number of Boolean scalars.
N_BOOLEAN = sum(v.size for v in VARIABLES if v.type == "Boolean")


def by_name(name: str) -> Variable:
    """Return the variable called ``name``.

    Raises
    ------
    KeyError
        If no variable has that name; the message lists the known names.
    """
    for v in VARIABLES:
        if v.name == name:
            return v
    raise KeyError(f"no FMU variable {name!r}; known: {[v.name for v in VARIABLES]}")
