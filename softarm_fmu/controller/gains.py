"""Controller gains: Table 1 of the paper plus the values the paper leaves open.

Table 1 (legible part): ``K_omega = 10``, ``K_v = 50``, ``c = 1.5``,
``dt = 0.02 s``, ``v_d = 0.025 m/s``, ``r_gl = 0.05 m``, ``r_l = 0.04 m``.

The PD-stop gains, the null-space gains, ``lambda`` and the electric-field
constant are illegible or absent in the paper.  The defaults below are the
ones recommended by the stability analysis (``softarm analyze``), which
verified the controller's initial choice and tightened it:

``K_P = 6 1/s^2, K_D = 4.5 1/s`` (PD stop, ``F_pd = K_P r_g - K_D xdot``)
    From the stability analysis (``softarm analyze``, docs/gains.md,
    FMU-linearised at the straight start, default actuator lags, dt = 0.02 s):
    gain margin 22 dB, phase margin 68 deg, delay margin 47 samples, 1.4 %
    overshoot, 2 % settling in 1.7 s; the margins hold with every tau scaled
    up to ~5.7x.  The initial choice (K_P = K_D = 4: critically damped at
    2 rad/s, a force jump of only ``K_P r_gl - K_D v_d = 0.1 m/s^2`` at the
    switch from the speed controller) also passed, settling in 2.5 s.
``K_Pz = 1 1/s^2, K_Dz = 1.8 1/s, lambda = 1`` (null space, eq. 14 and 18)
    With ``lambda = 1`` the null-space motion obeys
    ``q_n'' = -K_Pz (q - q_T)_n - K_Dz q_n'``; the analysis gives 30 dB / 72 deg,
    settling in 4.5 s, about 2.7 times slower than the PD stop on purpose
    (time-scale separation; the base must not exceed its 0.1 m/s rate limit and
    fast null-space motion through actuators with different lags -- 0.05 s
    tendons, 0.1 s base and pressure -- disturbs the tip).  ``lambda < 1`` makes
    ``z`` leak by ``1 - lambda`` per step and turns the loop into a very slow
    first-order one; ``K_Dz > 0`` is required (a double pole at 1 otherwise).
``c_e = 2e-5 m^3/s^2`` (electric-field baseline)
    ``|F_e| = c_e (1/rho - 1/r_l) / rho^2`` balances the speed controller's
    pull ``K_v v_d = 1.25 m/s^2`` at ``rho = 0.02 m``, half the sensing range:
    the baseline keeps a clearance comparable to MFI's, and its peak field
    there is close to MFI's ``c v_d / (2 rho) = 0.94 m/s^2``, so the two are
    compared at matched strength.  (Not covered by the stability analysis.)

``r_ref = (1, 0, 0)``: the fixed reference direction of R_v and R_g (eq. 7-9).
It lies in the horizontal plane in which the scenarios mostly move, so that
for horizontal ``xdot`` and ``r_g`` the geometric controller turns within that
plane; its antipode (moving along -x) is a coordinate singularity of the
Rodrigues form (handled, see :mod:`softarm_fmu.controller.geometry`).

``f_min, f_max`` are the tendon tensions whose mid-value is the tendon target
of the null space (eq. 16's ``f_T``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Mapping

from ..errors import ParameterError


@dataclass(frozen=True)
class Gains:
    """All controller parameters (SI units).

    Attributes
    ----------
    K_omega : float
        Geometric (direction) control gain, eq. 8 [1/s].
    K_v : float
        Speed control gain, eq. 10 [1/s].
    c : float
        Magnetic-field avoidance gain, eq. 13 [m/s].
    v_d : float
        Desired tip speed [m/s].
    r_gl : float
        Distance to the goal below which the PD stop takes over, eq. 11 [m].
    r_l : float
        Range of the avoidance fields [m] (beyond it they vanish).
    K_P, K_D : float
        PD-stop gains [1/s^2], [1/s].
    K_Pz, K_Dz : float
        Null-space target gains, eq. 18 [1/s^2], [1/s].
    lambda_ : float
        Null-space weight of eq. 14 (CLI/TOML name ``lambda``); 0 disables the targets.
    c_e : float
        Electric-field baseline constant [m^3/s^2].
    dt : float
        Control period and integration step [s].
    f_min, f_max : float
        Tendon tension bounds whose mid-value is the tendon target [N].
    r_ref : tuple of 3 float
        Unit reference direction of eq. 7-9.
    """

    K_omega: float = 10.0
    K_v: float = 50.0
    c: float = 1.5
    v_d: float = 0.025
    r_gl: float = 0.05
    r_l: float = 0.04
    K_P: float = 6.0
    K_D: float = 4.5
    K_Pz: float = 1.0
    K_Dz: float = 1.8
    lambda_: float = 1.0
    c_e: float = 2.0e-5
    dt: float = 0.02
    f_min: float = 0.0
    f_max: float = 5.0
    r_ref: tuple[float, float, float] = (1.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "r_ref":
                continue
            val = getattr(self, f.name)
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
                raise ParameterError(f"gain {_cli_name(f.name)} must be a finite number, got {val!r}")
            if f.name in _POSITIVE and not val > 0:
                raise ParameterError(f"gain {_cli_name(f.name)} must be > 0, got {val!r}")
            if f.name in _NON_NEGATIVE and not val >= 0:
                raise ParameterError(f"gain {_cli_name(f.name)} must be >= 0, got {val!r}")
            if f.name in UPPER_BOUNDS and not val <= UPPER_BOUNDS[f.name]:
                raise ParameterError(f"gain {_cli_name(f.name)} = {val!r} is above its bound "
                                     f"{UPPER_BOUNDS[f.name]:g} (see softarm_fmu.controller.gains.UPPER_BOUNDS)")
        if not self.f_max > self.f_min:
            raise ParameterError(f"f_max must exceed f_min, got f_min={self.f_min!r}, f_max={self.f_max!r}")
        r = self.r_ref
        try:
            ok = len(r) == 3 and all(math.isfinite(x) for x in r)
        except TypeError:
            ok = False
        if not ok or abs(math.sqrt(sum(x * x for x in r)) - 1.0) > 1e-9:
            raise ParameterError(f"r_ref must be a unit 3-vector, got {r!r}")


#: Gains that must be strictly positive.
_POSITIVE = frozenset({"K_v", "v_d", "r_l", "dt"})
#: Gains that must be non-negative (0 switches the term off).
_NON_NEGATIVE = frozenset({"K_omega", "c", "r_gl", "K_P", "K_D", "K_Pz", "K_Dz", "lambda_", "c_e"})

#: Upper bounds of the gains (SI units, as in :class:`Gains`), far beyond any useful value
#: (the defaults are 10-1000 times smaller) and low enough that the controller's arithmetic
#: stays finite: ``K_v = 1e308`` or ``v_d = 1e300`` made the set-point NaN.  ``dt`` is
#: bounded below by the recording bound of the master (``duration / dt`` steps).
UPPER_BOUNDS: dict[str, float] = {
    "K_omega": 1e4, "K_v": 1e4, "c": 1e3, "v_d": 10.0, "r_gl": 10.0, "r_l": 10.0,
    "K_P": 1e6, "K_D": 1e4, "K_Pz": 1e6, "K_Dz": 1e4, "lambda_": 10.0, "c_e": 1e3, "dt": 10.0,
}

#: Names accepted by :func:`gains_from_overrides` (CLI ``--param`` and TOML) -> field name.
OVERRIDE_NAMES: dict[str, str] = {
    "K_omega": "K_omega", "K_v": "K_v", "c": "c", "v_d": "v_d", "r_gl": "r_gl", "r_l": "r_l",
    "K_P": "K_P", "K_D": "K_D", "K_Pz": "K_Pz", "K_Dz": "K_Dz", "lambda": "lambda_",
    "c_e": "c_e", "dt": "dt",
}


def _cli_name(field_name: str) -> str:
    return "lambda" if field_name == "lambda_" else field_name


def gains_from_overrides(overrides: Mapping[str, float | str], base: Gains = Gains()) -> Gains:
    """Return ``base`` with the named gains replaced.

    Parameters
    ----------
    overrides : mapping of str to float (or a string holding a number)
        Keys are the CLI names :data:`OVERRIDE_NAMES` (``lambda`` for ``lambda_``).
    base : Gains
        Values of the gains not overridden.

    Raises
    ------
    ParameterError
        For an unknown name (the message lists the known ones), a value that
        is not a finite number, or a value outside the gain's allowed range.
    """
    changes: dict[str, float] = {}
    for name, raw in overrides.items():
        if name not in OVERRIDE_NAMES:
            raise ParameterError(f"unknown controller gain {name!r}; known: {', '.join(OVERRIDE_NAMES)}")
        try:
            if isinstance(raw, bool):
                raise ValueError
            val = float(raw)
        except (TypeError, ValueError):
            raise ParameterError(f"controller gain {name} must be a number, got {raw!r}") from None
        if not math.isfinite(val):
            raise ParameterError(f"controller gain {name} must be finite, got {raw!r}")
        changes[OVERRIDE_NAMES[name]] = val
    return replace(base, **changes) if changes else base  # frozen: base is the same gains
