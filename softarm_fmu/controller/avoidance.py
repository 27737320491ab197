"""Obstacle avoidance fields: magnetic-field-inspired (MFI, eq. 12-13) and the
electric-field baseline (EFP).

``r_o`` is the sensor's vector from the tip to the closest obstacle point
(:mod:`softarm_fmu.controller.sensor`); both fields vanish for ``|r_o| >= r_l``.

MFI (eq. 12-13)
    ``l_a = xdot/|xdot|``, ``l_o = l_a - (l_a . r_o) r_o / |r_o|^2`` (the
    artificial current: ``l_a`` projected on the obstacle's tangent plane) and
    ``F_o = c l_a x (l_o x l_a) |xdot| / |r_o|``.  The field only turns the
    velocity towards the current; it is never repulsive.

    Degenerate case: when the tip heads (almost) straight at the surface,
    ``l_o`` vanishes and so would ``F_o`` -- a head-on collision.  Inside the
    cone ``|l_o| < LO_MIN`` around ``r_o`` (about 3 degrees; only when
    approaching, ``l_a . r_o > 0``: moving straight away needs no current) the
    current is replaced by

        ``l_o' = LO_MIN * unit(l_o + (LO_MIN - |l_o|) t)``,

    where ``t`` is the unit goal direction projected on the tangent plane, or,
    when that projection is shorter than ``LO_MIN`` too (the goal is straight
    behind the obstacle), ``t`` blends towards the fixed perpendicular
    ``p = unit(e_z x r_o)`` (a horizontal detour, which the planar base can
    carry the body around; ``unit(e_y x r_o)`` when ``r_o`` is vertical) in
    the same way.  The blend is continuous at the cone's border, where
    ``l_o' = l_o``, and its direction is decided by the goal and the fixed
    perpendicular rather than by rounding noise in a symmetric head-on
    approach.

EFP baseline (docs/model.md#navigation)
    ``F_e = -c_e (1/|r_o| - 1/r_l) r_o / |r_o|^3``: a repulsive Coulomb-like
    field that vanishes continuously at ``r_l``.

**Clearance of the arm, not of the tip point** (``radius``).  The arm is a
tube of radius ``r``; the paper's fields treat the tip as a point, so they let
the tip pass an obstacle at less than ``r`` and the tube's end touches it (in
the randomised bench every MFI body collision at the tip end had the tip point
6-15 mm from the obstacle).  Both fields therefore take an optional
``radius`` and use, where the paper has ``|r_o|``, the clearance of the
tip's ball of radius ``r`` scaled to the sensing range
(:func:`clearance`):

    ``d = (|r_o| - radius) r_l / (r_l - radius)``  (floored at ``RHO_MIN``),

so that the tube touching the obstacle (``|r_o| = radius``) is where the
paper's point touches it (``d = 0``) and the edge of the sensing range
(``|r_o| = r_l``) stays ``d = r_l``:

* MFI: ``F_o = c l_a x (l_o x l_a) |xdot| / d``, i.e.
  ``f(r_o, v) = c' v / (|r_o| - radius)`` with ``c' = c (1 - radius/r_l)``;
* EFP: ``F_e = -c_e (1/d - 1/r_l) n / d^2`` with ``n = r_o/|r_o|``; it still
  vanishes continuously at ``r_l``.

Why scaled rather than the bare clearance ``|r_o| - radius``: with the bare
clearance MFI's field, which switches on at ``r_l``, starts at
``c/(r_l - r)`` = 60 1/s instead of the paper's ``c/r_l`` = 37.5 1/s, turning
``xdot`` by 70 % in the first step (``exp(-c dt/d)`` = 0.30) -- a jerk spike that
made fig6 with ideal actuators rougher for MFI than for EFP (jerk 49 against
38) -- and the stronger near field drove fig6's detour below the shortest arm
(pressure set-point out of range for 1.5 s).  The scaled clearance keeps the
paper's strength at the range edge and both claims hold.  The sensor range
stays ``r_l`` from the tip point (what the sensor sees is unchanged), the
directions ``l_o`` and ``n`` are unchanged, and ``radius = 0`` gives the
fields as printed.  The controller passes the plant's ``r`` to both fields, so
the MFI/EFP comparison stays at matched treatment.  (Inside a solid the sensor
reports the depth as ``|r_o|``; a depth up to ``radius`` gives the floored,
strongest field; deeper is not told apart from outside.)

``d`` is floored at ``RHO_MIN`` in both fields so a grazing contact gives a
large but finite force.  The controller integrates the MFI field exactly over
each step (:func:`mfi_turn`, a pure turn of the velocity) and adds the EFP
field explicitly (``xdot + F_e dt``, ``|F_e|`` capped at ``EFP_CAP K_v v_d``).

Decisions beyond the paper (docs/model.md#decisions-beyond-the-paper):

* the head-on replacement current above;
* MFI acts only while the tip approaches the obstacle (``xdot . r_o > 0``);
  eq. 13 as printed also acts when leaving (see :func:`mfi_turn`);
* eq. 13 is integrated exactly per step instead of explicitly, which would
  overshoot within ``c dt`` = 3 cm of a surface (see :func:`mfi_turn`);
* ``|F_e|`` is capped (:func:`efp_force`);
* the fields use the arm's clearance ``|r_o| - r`` (scaled to the sensing
  range), not the distance of the tip point (``radius``, above).
"""
from __future__ import annotations

import math
from typing import Sequence

from ..errors import ParameterError
from .geometry import Vec3

#: Half-width of the head-on cone: below this |l_o| the current is replaced.
LO_MIN = 0.05
#: Floor of |r_o| [m] in both fields.
RHO_MIN = 1e-4
#: Cap of |F_e| in units of the speed controller's full pull K_v v_d.
EFP_CAP = 4.0
#: Sensitivity variants of :func:`mfi_turn` (the project's first): the artificial current
#: of eq. 12 as printed or normalised, and the head-on rule.
MFI_CURRENTS: tuple[str, ...] = ("eq12", "unit")
HEAD_ON_RULES: tuple[str, ...] = ("project", "author")
#: ``head_on="author"``: below this |l_o| the current of eq. 12 is not used (the first
#: author's public code, ``epsilon_current``).
AUTHOR_EPS_CURRENT = 3e-6


class CurrentMemory:
    """``head_on="author"``: the last current :func:`mfi_turn` used (``None`` before the first)."""

    __slots__ = ("last",)

    def __init__(self) -> None:
        self.last: Vec3 | None = None


def clearance(rho: float, radius: float, r_l: float) -> float:
    """Scaled clearance ``max((rho - radius) r_l / (r_l - radius), RHO_MIN)`` of both fields.

    The arm's clearance ``rho - radius`` for a sensed distance ``rho``,
    stretched so that the sensed interval ``[radius, r_l]`` maps onto the
    paper's ``[0, r_l]`` (module docstring).  ``radius = 0``: ``max(rho, RHO_MIN)``.

    Raises
    ------
    ParameterError
        Unless ``0 <= radius < r_l``.
    """
    if not 0.0 <= radius < r_l:
        raise ParameterError(f"clearance radius must be in [0, r_l = {r_l!r}), got {radius!r}")
    d = (rho - radius) * (r_l / (r_l - radius)) if radius else rho
    return d if d > RHO_MIN else RHO_MIN


def _unit(x: float, y: float, z: float) -> Vec3 | None:
    n = math.sqrt(x * x + y * y + z * z)
    if n == 0.0:
        return None
    return (x / n, y / n, z / n)


def fixed_perpendicular(n: Sequence[float]) -> Vec3:
    """The documented fallback direction on the tangent plane of unit normal ``n``.

    ``unit(e_z x n)`` (horizontal), or ``unit(e_y x n)`` when ``|e_z x n| < 0.1``.
    """
    x, y = -n[1], n[0]  # e_z x n = (-n_y, n_x, 0)
    if x * x + y * y >= 0.01:
        return _unit(x, y, 0.0)  # type: ignore[return-value]
    return _unit(n[2], 0.0, -n[0])  # type: ignore[return-value]  # e_y x n


def _blend(a: Sequence[float], fallback: Sequence[float], floor: float) -> Vec3:
    """``unit(a + (floor - |a|) fallback)`` for ``|a| < floor`` (else ``unit(a)``)."""
    na = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    if na >= floor:
        return (a[0] / na, a[1] / na, a[2] / na)
    w = floor - na
    u = _unit(a[0] + w * fallback[0], a[1] + w * fallback[1], a[2] + w * fallback[2])
    return tuple(fallback) if u is None else u  # type: ignore[return-value]


def magnetic_current(l_a: Sequence[float], r_o: Sequence[float], r_g: Sequence[float]) -> Vec3:
    """Artificial current ``l_o`` of eq. 12 with the head-on case handled.

    Parameters
    ----------
    l_a : 3 floats
        Unit direction of motion.
    r_o : 3 floats
        Non-zero vector from the tip to the closest obstacle point.
    r_g : 3 floats
        Vector from the tip to the goal (used only inside the head-on cone).

    Returns
    -------
    tuple of 3 float
        ``l_o`` from eq. 12 when ``|l_o| >= LO_MIN`` or when moving away
        from the surface (``l_a . r_o <= 0``); otherwise the
        replacement of the module docstring, of length ``LO_MIN``.
    """
    # on unpacked components (the same operations as on the indexed vectors)
    a0, a1, a2 = l_a
    o0, o1, o2 = r_o
    rr = o0 * o0 + o1 * o1 + o2 * o2
    k = (a0 * o0 + a1 * o1 + a2 * o2) / rr
    lo0, lo1, lo2 = lo = (a0 - k * o0, a1 - k * o1, a2 - k * o2)
    nlo = math.sqrt(lo0 * lo0 + lo1 * lo1 + lo2 * lo2)
    if nlo >= LO_MIN or k <= 0.0:  # not heading at the surface (k <= 0: moving away)
        return lo
    rho = math.sqrt(rr)
    n = (r_o[0] / rho, r_o[1] / rho, r_o[2] / rho)
    p = fixed_perpendicular(n)
    g = _unit(r_g[0], r_g[1], r_g[2])
    if g is None:
        t = p
    else:
        gn = g[0] * n[0] + g[1] * n[1] + g[2] * n[2]
        t = _blend((g[0] - gn * n[0], g[1] - gn * n[1], g[2] - gn * n[2]), p, LO_MIN)
    d = _blend(lo, t, LO_MIN)
    return (LO_MIN * d[0], LO_MIN * d[1], LO_MIN * d[2])


def mfi_force(r_o: Sequence[float] | None, xdot: Sequence[float], r_g: Sequence[float],
              c: float, r_l: float, radius: float = 0.0) -> Vec3:
    """Magnetic-field-inspired field ``F_o = c l_a x (l_o x l_a) |xdot|/d`` (eq. 13).

    ``d`` the scaled clearance of :func:`clearance` (``radius = 0``: eq. 13 as
    printed, ``|r_o|`` floored at ``RHO_MIN``).

    The continuous-time field as written (with the head-on replacement of
    :func:`magnetic_current`).  Zero when nothing is sensed, when
    ``|r_o| >= r_l``, when ``xdot = 0`` (no direction of motion, and
    ``f(r_o, v)`` is proportional to ``v``) or when ``r_o`` is exactly the
    zero vector.  The controller integrates it with :func:`mfi_turn`.
    """
    if r_o is None:
        return (0.0, 0.0, 0.0)
    rho = math.sqrt(r_o[0] * r_o[0] + r_o[1] * r_o[1] + r_o[2] * r_o[2])
    if rho >= r_l or rho == 0.0:
        return (0.0, 0.0, 0.0)
    v = math.sqrt(xdot[0] * xdot[0] + xdot[1] * xdot[1] + xdot[2] * xdot[2])
    if v == 0.0:
        return (0.0, 0.0, 0.0)
    l_a = (xdot[0] / v, xdot[1] / v, xdot[2] / v)
    lo = magnetic_current(l_a, r_o, r_g)
    # l_a x (l_o x l_a) = l_o - (l_a . l_o) l_a   (|l_a| = 1)
    al = l_a[0] * lo[0] + l_a[1] * lo[1] + l_a[2] * lo[2]
    f = c * v / clearance(rho, radius, r_l)
    return (f * (lo[0] - al * l_a[0]), f * (lo[1] - al * l_a[1]), f * (lo[2] - al * l_a[2]))


def mfi_turn(r_o: Sequence[float] | None, xdot: Sequence[float], r_g: Sequence[float],
             c: float, r_l: float, dt: float, approach_only: bool = True,
             radius: float = 0.0, current: str = "eq12", head_on: str = "project",
             memory: CurrentMemory | None = None) -> Vec3:
    """``xdot`` after one step ``dt`` of eq. 13, integrated exactly.

    ``F_o`` is perpendicular to ``xdot``: it turns the direction of motion
    towards the current at the rate ``c sin(d) cos(d) / |r_o|``, ``d`` being the
    angle between ``l_a`` and the obstacle's tangent plane
    (``sin d = l_a . r_o/|r_o|``, ``cos d = |l_o|``), and leaves the speed alone.
    With ``|r_o|`` frozen over the step this has the closed form
    ``tan d(t + dt) = tan d(t) exp(-c dt / |r_o|)`` (``|r_o|`` replaced by the
    scaled clearance of :func:`clearance`); the returned velocity
    has the same speed, lies in the plane of ``l_o`` and ``r_o`` and has
    turned by exactly that amount.

    Why not ``xdot + F_o dt``: the explicit step turns by
    ``(c dt / |r_o|) d`` per step, which overshoots the tangent once
    ``|r_o| < c dt`` (3 cm for Table 1: the tip zig-zags along a surface) and
    diverges below ``c dt / 2``.  The closed form never overshoots, agrees with
    the explicit step to first order in ``dt``, and is applied by the
    controller to the velocity after the go-to-goal increment, so that near a
    surface the field corrects the goal's pull of the same step.

    In the head-on cone the replacement current of :func:`magnetic_current`
    (length ``LO_MIN``) stands for ``cos d``.

    ``approach_only`` (default, the controller's choice): the field acts only
    while the tip moves towards the obstacle (``xdot . r_o > 0``).  Eq. 13 as
    printed also turns a velocity pointing *away* from the surface back
    towards the tangent plane; that holds the tip near obstacles it is
    leaving (in the PD-stop zone it makes the tip circle round a goal next
    to an obstacle) and makes the field jump off at ``r_l`` on the way out.
    The cut is continuous -- eq. 13 vanishes at ``xdot . r_o = 0`` -- and
    only the jump on entering ``r_l`` remains.  Measured on the fig5/fig6
    layouts it reaches the goals sooner with lower jerk and the same
    clearances.  ``approach_only=False`` gives eq. 13 as printed.

    Sensitivity variants (the defaults are the project's, bit for bit):

    * ``current="unit"``: the current normalised, ``l_o/|l_o|`` (the first author's
      public code) instead of eq. 12's ``l_o``.  The turn rate is then
      ``c sin(d) / |r_o|`` and the closed form ``tan(d/2)`` decaying by ``exp(-c dt/|r_o|)``.
    * ``head_on="author"``: instead of the head-on cone, the rule of the author's code:
      a current shorter than :data:`AUTHOR_EPS_CURRENT` is replaced by the last one used
      (kept in ``memory``, required; its length stands for ``cos d`` as the cone's does),
      and before any current exists the field is zero.
    """
    # on unpacked components (the same operations as on the indexed vectors, without the indexing)
    x0, x1, x2 = xdot
    if r_o is None:
        return (x0, x1, x2)
    o0, o1, o2 = r_o
    rho = math.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
    v = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    if rho >= r_l or rho == 0.0 or v == 0.0:
        return (x0, x1, x2)
    if approach_only and x0 * o0 + x1 * o1 + x2 * o2 <= 0.0:
        return (x0, x1, x2)
    a0, a1, a2 = l_a = (x0 / v, x1 / v, x2 / v)
    n0, n1, n2 = o0 / rho, o1 / rho, o2 / rho
    lo = magnetic_current(l_a, r_o, r_g) if head_on == "project" else _author_current(l_a, r_o, memory, head_on)
    if lo is None:  # head_on="author": no current yet, no field
        return (x0, x1, x2)
    lo0, lo1, lo2 = lo
    m = math.sqrt(lo0 * lo0 + lo1 * lo1 + lo2 * lo2)
    if m == 0.0:  # moving straight away from the surface: eq. 13 vanishes
        return (x0, x1, x2)
    t0, t1, t2 = lo0 / m, lo1 / m, lo2 / m
    s = a0 * n0 + a1 * n1 + a2 * n2
    # min(m, 1.0) and max(0.0, 1 - cd^2) as conditional expressions (what the builtins return,
    # NaN included, without their calls)
    cd = 1.0 if 1.0 < m else m
    sd2 = 1.0 - cd * cd
    sd = math.copysign(math.sqrt(sd2 if sd2 > 0.0 else 0.0), s)
    if current == "eq12":
        sd *= math.exp(-c * dt / clearance(rho, radius, r_l))
    elif current == "unit":  # d' = -c sin(d) / |r_o|, so tan(d/2) decays
        dn = 2.0 * math.atan(math.tan(0.5 * math.atan2(sd, cd)) * math.exp(-c * dt / clearance(rho, radius, r_l)))
        cd, sd = math.cos(dn), math.sin(dn)
    else:
        raise ParameterError(f"mfi current {current!r}: expected one of {list(MFI_CURRENTS)}")
    k = v / math.sqrt(cd * cd + sd * sd)
    a, b = k * cd, k * sd
    return (a * t0 + b * n0, a * t1 + b * n1, a * t2 + b * n2)


def _author_current(l_a: Vec3, r_o: Sequence[float], memory: CurrentMemory | None,
                    head_on: str = "author") -> Vec3 | None:
    """``head_on="author"``: eq. 12's current, else the last one used, else ``None``."""
    if memory is None:
        raise ParameterError('head_on="author" needs a CurrentMemory')
    if head_on != "author":
        raise ParameterError(f"head-on rule {head_on!r}: expected one of {list(HEAD_ON_RULES)}")
    rr = r_o[0] * r_o[0] + r_o[1] * r_o[1] + r_o[2] * r_o[2]
    k = (l_a[0] * r_o[0] + l_a[1] * r_o[1] + l_a[2] * r_o[2]) / rr
    lo = (l_a[0] - k * r_o[0], l_a[1] - k * r_o[1], l_a[2] - k * r_o[2])
    if math.sqrt(lo[0] * lo[0] + lo[1] * lo[1] + lo[2] * lo[2]) >= AUTHOR_EPS_CURRENT:
        memory.last = lo
    return memory.last


def efp_force(r_o: Sequence[float] | None, c_e: float, r_l: float,
              max_norm: float | None = None, radius: float = 0.0) -> Vec3:
    """Electric-field baseline ``F_e = -c_e (1/d - 1/r_l) n / d^2`` (zero beyond ``r_l``).

    ``n = r_o/|r_o|`` and ``d`` the scaled clearance of :func:`clearance`
    (``radius = 0``: ``|r_o|``, docs/model.md#efp-baseline: ``-c_e (1/|r_o| - 1/r_l) r_o / |r_o|^3``).

    ``max_norm`` optionally caps ``|F_e|`` (the controller passes
    ``EFP_CAP K_v v_d``, four times the force that stops the tip, so that a
    grazing contact does not command metres per second for a step).
    """
    if r_o is None:
        return (0.0, 0.0, 0.0)
    rho = math.sqrt(r_o[0] * r_o[0] + r_o[1] * r_o[1] + r_o[2] * r_o[2])
    if rho >= r_l or rho == 0.0:
        return (0.0, 0.0, 0.0)
    d = clearance(rho, radius, r_l)
    k = -c_e * (1.0 / d - 1.0 / r_l) / (d * d * rho)
    if max_norm is not None and -k * rho > max_norm:
        k = -max_norm / rho
    return (k * r_o[0], k * r_o[1], k * r_o[2])
