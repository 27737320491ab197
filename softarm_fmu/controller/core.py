"""The navigation controller of the paper (docs/model.md#navigation), one call per step.

The controller runs outside the FMU.  Each communication step the master
reads the plant's measured actuator state ``q``, tip position ``x_tip``,
Jacobian ``J`` and curvature ``kappa``, calls :meth:`Controller.step` and
writes the returned set-points to the FMU's ``q_cmd``.  It senses obstacles
only through its :class:`~softarm_fmu.controller.sensor.Sensor`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .avoidance import EFP_CAP, HEAD_ON_RULES, MFI_CURRENTS, CurrentMemory, efp_force, mfi_turn
from .body import (D_STOP, K_SAFE, TIP_END, BodyReading, BodySensor, approach_limit, guarded_correction,
                   jacobian_at, safety_correction)
from ..errors import ParameterError, ScenarioError
from .gains import Gains
from .navigation import go_to_goal_force
from .redundancy import TargetState, resolve, target_bounds, targets
from ..world.scenario import Goal
from .sensor import Sensor
from ..telemetry import Channel
from ..variables import Q_MAX_DEFAULT, Q_MIN_DEFAULT, TABLE1

#: A goal counts as reached only if the commanded speed is also below this
#: fraction of v_d (the tip is being stopped there, not passing through).
REACHED_SPEED_FRACTION = 0.2
#: The set-points are kept within the range widened by this fraction of its
#: width at each end (anti-windup for unreachable requests; a set-point
#: outside the range itself stays visible to the master as saturation).
WINDUP_MARGIN = 0.1
#: Body mode: body readings at this length fraction or above also act on the tip's velocity.
DISTAL = 0.5
#: Body mode, PD-stop zone: clearance [m] the straight way to the goal must leave the tube
#: for the tip's field to fade out, and the width of the fade (:meth:`Controller._goal_in_front`).
GOAL_CLEAR_M = 0.003
GOAL_CLEAR_RAMP_M = 0.005
#: Avoidance modes: the paper's (tip only) and the whole body (docs/body_avoidance.md).
AVOIDANCE_MODES: tuple[str, ...] = ("tip", "body")
#: Plant outputs :meth:`Controller.step` reads, in its argument order, per avoidance mode.
STEP_INPUTS: dict[str, tuple[str, ...]] = {
    "tip": ("q", "x_tip", "J", "kappa"),
    "body": ("q", "x_tip", "J", "kappa", "phi", "length", "J_body"),
}
#: Telemetry the controller reports after each step (recorded by the master).
TELEMETRY: dict[str, Channel] = {
    "xdot": Channel((3,)),                        # commanded tip velocity [m/s]
    "goal_index": Channel((), -1, "int64"),       # current goal (-1 before the first step)
    "r_o": Channel((3,)),                         # sensed tip-to-obstacle vector (NaN: nothing in range)
}
#: Body mode adds the body point that avoided in the step (the nearest acting reading).
TELEMETRY_BODY: dict[str, Channel] = {
    **TELEMETRY,
    "body_point": Channel((3,)),                  # arc point of the nearest acting body reading (NaN: none)
    "body_s": Channel(()),                        # its arc length [m] (NaN: none)
}


@dataclass
class PlantInfo:
    """Plant parameters the controller needs (read from the FMU by the master).

    Attributes
    ----------
    r, E, p0, l0 : float
        Radius [m], Young's modulus [Pa], relaxed pressure [Pa], relaxed length [m].
    q_min, q_max : ndarray, shape (6,)
        Actuator ranges (base x, y [m], tendons [N], pressure [Pa]).
    """

    r: float = TABLE1["r"]
    E: float = TABLE1["E"]
    p0: float = TABLE1["p0"]
    l0: float = TABLE1["l0"]
    q_min: NDArray[np.float64] = field(default_factory=lambda: np.array(Q_MIN_DEFAULT))
    q_max: NDArray[np.float64] = field(default_factory=lambda: np.array(Q_MAX_DEFAULT))

    @classmethod
    def from_values(cls, values: Any) -> "PlantInfo":
        """The controller's view of the plant values the master read from the FMU.

        Parameters
        ----------
        values : PlantInfo or similar
            Anything with ``r``, ``E``, ``p0``, ``l0``, ``q_min`` and ``q_max``
            (what the master passes to the controller factory); the ranges are copied.

        Raises
        ------
        ParameterError
            If a value is out of range (see the class).
        """
        return cls(r=values.r, E=values.E, p0=values.p0, l0=values.l0,
                   q_min=np.array(values.q_min, dtype=float), q_max=np.array(values.q_max, dtype=float))

    def __post_init__(self) -> None:
        self.q_min = np.asarray(self.q_min, dtype=float)
        self.q_max = np.asarray(self.q_max, dtype=float)
        for name in ("r", "E", "l0"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(f"plant parameter {name} must be > 0, got {v!r}")
        if not math.isfinite(self.p0):
            raise ParameterError(f"plant parameter p0 must be finite, got {self.p0!r}")
        if self.q_min.shape != (6,) or self.q_max.shape != (6,):
            raise ParameterError(f"q_min and q_max must have 6 entries, got {self.q_min!r}, {self.q_max!r}")
        if not np.all(np.isfinite(self.q_min)) or not np.all(np.isfinite(self.q_max)) \
                or np.any(self.q_max <= self.q_min):
            raise ParameterError(f"need finite q_min < q_max, got q_min={self.q_min.tolist()}, "
                                 f"q_max={self.q_max.tolist()}")


class Controller:
    """MFI (or EFP-baseline) navigation with null-space redundancy resolution.

    Parameters
    ----------
    gains : Gains
    plant : PlantInfo
    goals : sequence of Goal
        Reached in order.
    sensor : Sensor
        The controller's only view of the obstacles.
    kind : {"mfi", "efp"}
        Avoidance field: magnetic-field-inspired (eq. 12-13) or the electric
        field baseline.
    clearance_radius : float, optional
        Radius subtracted from the sensed distance by both avoidance fields
        (:mod:`softarm_fmu.controller.avoidance`: they work with the clearance of the
        arm's tube, ``|r_o| - r``).  Default: the plant's ``r``; 0 gives the
        paper's point tip.  Must satisfy ``0 <= clearance_radius < r_l``.
    avoidance : {"tip", "body"}
        ``"tip"`` (default): the paper's avoidance, the tip only (bit for bit
        the behaviour before body mode existed).  ``"body"``: every part of the
        arm that senses an obstacle also acts, through its own Jacobian, in the
        null space of the tip task (:mod:`softarm_fmu.controller.body`);
        :meth:`step` then needs ``phi``, ``length`` and ``J_body``.
    body_sensor : BodySensor, optional
        The body's view of the obstacles (body mode); default a
        :class:`~softarm_fmu.controller.body.BodySensor` over the tip sensor's
        obstacles with its range.
    mfi_current : {"eq12", "unit"}
        MFI's artificial current: eq. 12 as printed (default) or normalised (the first
        author's public code); every MFI field of the controller uses it
        (:func:`~softarm_fmu.controller.avoidance.mfi_turn`).  A sensitivity variant.
    head_on : {"project", "author"}
        The head-on rule of the tip's MFI field: the project's cone (default) or the
        author's code's (reuse the last current, no field before one exists).  Body
        readings keep the project's rule.  A sensitivity variant.
    safety : bool
        Body mode: the safety layer (default on): a body point closer to an obstacle
        than its approach limit allows takes priority over the tip task
        (:func:`~softarm_fmu.controller.body.safety_correction`, docs/body_avoidance.md).
        ``False``: the far-field null-space correction only (an ablation).

    Notes
    -----
    One :meth:`step` (period ``dt``), in this order -- the stability analysis
    models exactly this sequence:

    1. ``r_g = x_g - x_tip`` with the measured tip.  Goal switching: if
       ``|r_g| < tolerance`` and ``|xdot| < REACHED_SPEED_FRACTION * v_d``
       the goal is reached: its time (``k dt`` for the k-th step since
       :meth:`reset`, i.e. the time of the measurement) is recorded and, if
       another goal follows, it becomes the current one, ``xdot`` is reset to
       0 (the approach to the next goal starts from rest, eq. 10 then points
       it at the goal) and ``r_g`` is recomputed.  After the last goal
       :attr:`done` is set and the PD stop keeps holding the last goal.
    2. ``F = F_tg + F_o`` (mfi) or ``F_tg + F_e`` (efp), with ``r_o`` from the
       sensor at the measured tip (eq. 10-13); both fields use the
       clearance ``|r_o| - clearance_radius`` of the arm's tube.  ``F_o`` is eq. 13 integrated
       exactly over the step on the velocity after the go-to-goal increment:
       ``F_o dt = mfi_turn(xdot + F_tg dt) - (xdot + F_tg dt)``
       (:func:`~softarm_fmu.controller.avoidance.mfi_turn`: a pure turn, first-order
       equal to ``F_o dt`` of eq. 13, which the explicit step would overshoot
       within ``c dt`` = 3 cm of a surface; it acts only while the tip
       approaches the obstacle).  ``F_e`` is added explicitly, its norm
       capped at ``EFP_CAP K_v v_d``.
    3. ``xdot <- xdot + F dt``.
    4. ``qdot = J+ xdot + lambda (I - J+ J) z`` with the range-scaled
       pseudo-inverse (eq. 14, :mod:`softarm_fmu.controller.redundancy`).
       Body mode only (4b): every obstacle the backbone senses below the tip
       end gives its arc point's wanted velocity change (the same field as the
       tip, applied to that point's velocity ``J_i qdot``), realised in the
       null space of ``J`` by damped least squares and scaled so that no
       set-point is pushed out of the target band
       (:func:`~softarm_fmu.controller.body.null_space_correction`,
       :func:`~softarm_fmu.controller.body.limit_scale`); ``J qdot`` is unchanged.
    5. ``zdot = -K_Pz (q - q_T) - K_Dz qdot``, ``z <- qdot + zdot dt``
       (eq. 18; ``q`` = measured state, ``q_T`` from eq. 15-17 with the
       measured ``q`` and ``kappa``; the tendon target also takes the
       pressure set-point sent in the previous step, ``q_cmd[5]``, see
       :func:`~softarm_fmu.controller.redundancy.tendon_target`).
    6. ``q_cmd <- q_cmd + qdot dt``: the controller integrates its own
       set-points, starting from ``q0`` (:meth:`reset`).  They are kept
       within the range widened by ``WINDUP_MARGIN`` (anti-windup); the
       plant clamps them into the range.

    Nothing here raises for an unreachable goal: the tip then keeps pushing
    towards it with bounded set-points and the goal stays unreached.
    """

    def __init__(self, gains: Gains, plant: PlantInfo, goals: Sequence[Goal], sensor: Sensor,
                 kind: Literal["mfi", "efp"] = "mfi", clearance_radius: float | None = None,
                 avoidance: Literal["tip", "body"] = "tip", body_sensor: BodySensor | None = None,
                 mfi_current: str = "eq12", head_on: str = "project", safety: bool = True) -> None:
        if kind not in ("mfi", "efp"):
            raise ParameterError(f"controller kind must be 'mfi' or 'efp', got {kind!r}")
        if mfi_current not in MFI_CURRENTS or head_on not in HEAD_ON_RULES:
            raise ParameterError(f"mfi_current {mfi_current!r} / head_on {head_on!r}: expected one of "
                                 f"{list(MFI_CURRENTS)} / {list(HEAD_ON_RULES)}")
        self.mfi_current, self.head_on = mfi_current, head_on
        if avoidance not in AVOIDANCE_MODES:
            raise ParameterError(f"avoidance must be one of {list(AVOIDANCE_MODES)}, got {avoidance!r}")
        self.avoidance = avoidance
        #: Body mode: the safety layer is on (docs/body_avoidance.md); False: far field only.
        self.safety = bool(safety)
        self._d_stop, self._k_safe = float(D_STOP), float(K_SAFE)
        #: Plant outputs passed to :meth:`step`, in order (what the master reads for it).
        self.inputs: tuple[str, ...] = STEP_INPUTS[avoidance]
        #: Declared telemetry channels (see :meth:`telemetry_values`).
        self.telemetry: dict[str, Channel] = TELEMETRY_BODY if avoidance == "body" else TELEMETRY
        if avoidance == "body" and body_sensor is None:
            body_sensor = BodySensor(sensor.obstacles, sensor.r_l)
        self.body_sensor = body_sensor
        rad = float(plant.r) if clearance_radius is None else float(clearance_radius)
        if not (math.isfinite(rad) and 0.0 <= rad < gains.r_l):
            raise ParameterError(f"clearance radius must be in [0, r_l = {gains.r_l!r}), got {rad!r}")
        self.clearance_radius = rad
        if len(goals) == 0:
            raise ParameterError("the controller needs at least one goal, got none")
        self.gains = gains
        self.plant = plant
        self.goals = list(goals)
        self.sensor = sensor
        self.kind = kind
        self._goal_pos = [tuple(float(x) for x in g.position) for g in self.goals]
        self._goal_tol = [float(g.tolerance) for g in self.goals]
        span = [float(b - a) for a, b in zip(plant.q_min, plant.q_max)]
        self._s2 = [s * s for s in span]
        self._t_lo, self._t_hi = target_bounds(plant.q_min.tolist(), plant.q_max.tolist())
        self._c_lo = [float(a) - WINDUP_MARGIN * s for a, s in zip(plant.q_min, span)]
        self._c_hi = [float(b) + WINDUP_MARGIN * s for b, s in zip(plant.q_max, span)]
        g = gains
        n = math.sqrt(sum(x * x for x in g.r_ref))
        #: go_to_goal_force's gains in its parameter order (passed by position: no keyword dict per step)
        self._nav = (g.K_omega, g.K_v, g.v_d, g.r_gl, g.K_P, g.K_D, tuple(x / n for x in g.r_ref))
        self._v_reached = REACHED_SPEED_FRACTION * g.v_d
        self._efp_cap = EFP_CAP * g.K_v * g.v_d
        self._span = np.array(span)
        self.reset(np.zeros(6), np.zeros(3))

    # ------------------------------------------------------------------ state
    def reset(self, q0: ArrayLike, x_tip0: ArrayLike) -> None:
        """Start a run: ``q_cmd := q0``, ``xdot := 0``, ``z := 0``, first goal, time 0.

        Parameters
        ----------
        q0 : array_like, shape (6,)
            Initial actuator state (the set-points start there).
        x_tip0 : array_like, shape (3,)
            Initial tip position (unused: the first :meth:`step`
            measures the tip itself).
        """
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (6,):
            raise ParameterError(f"q0 must have 6 entries, got shape {q0.shape}")
        self._q_cmd = q0.tolist()
        self._xdot = [0.0, 0.0, 0.0]
        self._z = [0.0] * 6
        self._qdot = [0.0] * 6
        self._q_T: list[float] = list(self._q_cmd)
        self._r_o: tuple[float, float, float] | None = None
        self._body_active: list[BodyReading] = []
        self._body_alpha = 1.0
        self._safety_active = 0
        self._targets = TargetState()
        self._memory = CurrentMemory()
        self._k = 0
        self.goal_index = 0
        self.goals_reached_at: list[float | None] = [None] * len(self.goals)
        self.done = False

    def telemetry_values(self) -> tuple[Any, ...]:
        """Telemetry after the last step, in the order of :data:`TELEMETRY` (``None``: nothing sensed)."""
        if self.avoidance == "body":
            b = self._body_active[0] if self._body_active else None
            return (self._xdot, self.goal_index, self._r_o, None if b is None else b.point,
                    None if b is None else b.s)
        return (self._xdot, self.goal_index, self._r_o)

    @property
    def xdot(self) -> NDArray[np.float64]:
        """Commanded tip velocity (after the last step) [m/s]."""
        return np.array(self._xdot)

    @property
    def last_r_o(self) -> NDArray[np.float64] | None:
        """The sensor reading of the last step (tip to closest obstacle point), or None."""
        return None if self._r_o is None else np.array(self._r_o)

    @property
    def body_readings(self) -> list[BodyReading]:
        """Body mode: the body readings that acted in the last step (empty in tip mode)."""
        return list(self._body_active)

    @property
    def body_limit_scale(self) -> float:
        """Body mode: the factor ``alpha`` the last body correction was scaled by (1: none needed)."""
        return self._body_alpha

    @property
    def qdot(self) -> NDArray[np.float64]:
        """Actuator velocity of the last step (eq. 14)."""
        return np.array(self._qdot)

    @property
    def q_target(self) -> NDArray[np.float64]:
        """Null-space target ``q_T`` of the last step (eq. 15-17)."""
        return np.array(self._q_T)

    @property
    def z(self) -> NDArray[np.float64]:
        """Null-space vector ``z`` after the last step."""
        return np.array(self._z)

    @property
    def q_cmd(self) -> NDArray[np.float64]:
        """Set-points after the last step."""
        return np.array(self._q_cmd)

    @property
    def time(self) -> float:
        """Time of the next measurement, ``k dt``."""
        return self._k * self.gains.dt

    # ------------------------------------------------------------------- step
    def step(self, q: ArrayLike, x_tip: ArrayLike, J: ArrayLike, kappa: float, phi: float | None = None,
             length: float | None = None, J_body: ArrayLike | None = None) -> NDArray[np.float64]:
        """One control period (see the class notes for the order of operations).

        Parameters
        ----------
        q : ndarray, shape (6,)
            Measured actuator state.
        x_tip : ndarray, shape (3,)
            Measured tip position.
        J : ndarray, shape (3, 6)
            Tip Jacobian at ``q``.
        kappa : float
            Measured curvature [1/m].
        phi, length : float, optional
            Measured bending-plane angle [rad] and arm length [m] (body mode).
        J_body : ndarray, shape (N, 3, 6), optional
            The plant's backbone Jacobians ``d body[k] / d q`` (body mode; any ``N >= 2``).

        Returns
        -------
        ndarray, shape (6,)
            The set-points ``q_cmd`` to send (a new array each call).

        Raises
        ------
        ParameterError
            In body mode, when ``phi``, ``length`` or ``J_body`` is missing.
        """
        g = self.gains
        dt = g.dt
        ql = q.tolist() if isinstance(q, np.ndarray) else list(q)
        Jl = J.tolist() if isinstance(J, np.ndarray) else J
        xd = self._xdot

        # (1) goal error, goal switching
        x0, x1, x2 = x_tip.tolist() if isinstance(x_tip, np.ndarray) else x_tip
        gp = self._goal_pos[self.goal_index]
        r_g = e0, e1, e2 = (gp[0] - x0, gp[1] - x1, gp[2] - x2)
        if not self.done:
            dist = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            u0, u1, u2 = xd
            speed = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
            while dist < self._goal_tol[self.goal_index] and speed < self._v_reached:
                self.goals_reached_at[self.goal_index] = self._k * dt
                if self.goal_index + 1 == len(self.goals):
                    self.done = True
                    break
                self.goal_index += 1
                xd[0] = xd[1] = xd[2] = 0.0
                speed = 0.0
                gp = self._goal_pos[self.goal_index]
                r_g = e0, e1, e2 = (gp[0] - x0, gp[1] - x1, gp[2] - x2)
                dist = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)

        # (2) task-space force and (3) its integration into xdot
        F0, F1, F2 = go_to_goal_force(r_g, xd, *self._nav)
        xd[0] += F0 * dt
        xd[1] += F1 * dt
        xd[2] += F2 * dt
        r_o = self.sensor.sense_xyz(x0, x1, x2)
        self._r_o = r_o
        readings: list[BodyReading] = []
        body = self.avoidance == "body"
        if body:
            if phi is None or length is None or J_body is None:
                raise ParameterError("body avoidance needs the plant's phi, length and J_body at every step")
            assert self.body_sensor is not None
            readings = self.body_sensor.sense(ql[0], ql[1], float(kappa), float(phi), float(length))
            if self._k == 0:
                self._check_start(readings)
            self._distal_field(readings, float(length), xd, r_g)
        if r_o is not None:
            w = self._goal_in_front(r_o, r_g) if body else 1.0
            if w <= 0.0:
                pass  # body mode: the straight way to the goal keeps the tube clear of this obstacle
            elif self.kind == "mfi":
                # F_o dt = mfi_turn(xdot + F_tg dt) - (xdot + F_tg dt)
                xd[0], xd[1], xd[2] = mfi_turn(r_o, xd, r_g, w * g.c if w < 1.0 else g.c, g.r_l, dt,
                                               radius=self.clearance_radius, current=self.mfi_current,
                                               head_on=self.head_on, memory=self._memory)
            else:
                Fa = efp_force(r_o, g.c_e, g.r_l, self._efp_cap, radius=self.clearance_radius)
                xd[0] += w * Fa[0] * dt
                xd[1] += w * Fa[1] * dt
                xd[2] += w * Fa[2] * dt

        # (4) redundancy resolution
        lam = g.lambda_
        qdot = resolve(Jl, self._s2, xd, self._z, lam)
        if body:
            qdot = self._body_step(readings, float(length), J_body, Jl, qdot, r_g, ql)
        self._qdot = qdot

        # (5) null-space targets
        pl = self.plant
        q_T = targets(ql, gp, float(kappa), r=pl.r, E=pl.E, p0=pl.p0, l0=pl.l0,
                      f_min=g.f_min, f_max=g.f_max, lo=self._t_lo, hi=self._t_hi,
                      state=self._targets, p_cmd=self._q_cmd[5])
        self._q_T = q_T
        kp, kd = g.K_Pz, g.K_Dz
        # z_j <- qd_j + (-kp (q_j - qT_j) - kd qd_j) dt, written out per actuator on unpacked lists
        # (the same operations as a comprehension over zip, without its iterator and call)
        qd0, qd1, qd2, qd3, qd4, qd5 = qdot
        q0, q1, q2, q3, q4, q5 = ql
        t0, t1, t2, t3, t4, t5 = q_T
        self._z = [qd0 + (-kp * (q0 - t0) - kd * qd0) * dt, qd1 + (-kp * (q1 - t1) - kd * qd1) * dt,
                   qd2 + (-kp * (q2 - t2) - kd * qd2) * dt, qd3 + (-kp * (q3 - t3) - kd * qd3) * dt,
                   qd4 + (-kp * (q4 - t4) - kd * qd4) * dt, qd5 + (-kp * (q5 - t5) - kd * qd5) * dt]

        # (6) integrate the set-points (anti-windup bounds): v_j = q_cmd_j + qd_j dt clamped into
        # [lo_j, hi_j], written out as (5)
        c0, c1, c2, c3, c4, c5 = self._q_cmd
        lo0, lo1, lo2, lo3, lo4, lo5 = self._c_lo
        hi0, hi1, hi2, hi3, hi4, hi5 = self._c_hi
        v0, v1, v2 = c0 + qd0 * dt, c1 + qd1 * dt, c2 + qd2 * dt
        v3, v4, v5 = c3 + qd3 * dt, c4 + qd4 * dt, c5 + qd5 * dt
        qc = self._q_cmd = [
            lo0 if v0 < lo0 else (hi0 if v0 > hi0 else v0), lo1 if v1 < lo1 else (hi1 if v1 > hi1 else v1),
            lo2 if v2 < lo2 else (hi2 if v2 > hi2 else v2), lo3 if v3 < lo3 else (hi3 if v3 > hi3 else v3),
            lo4 if v4 < lo4 else (hi4 if v4 > hi4 else v4), lo5 if v5 < lo5 else (hi5 if v5 > hi5 else v5)]
        self._k += 1
        return np.array(qc, dtype=float)  # the dtype given: no type discovery over the floats

    def _goal_in_front(self, r_o: tuple[float, float, float], r_g: tuple[float, float, float]) -> float:
        """Body mode, PD-stop zone: weight in [0, 1] of the tip's field (0: not needed).

        With ``n`` the unit vector from the tip to the sensed obstacle point, the
        obstacle (convex) lies beyond the plane through that point normal to ``n``;
        every point of the straight segment from the tip to the goal is then at least
        ``|r_o| - max(0, r_g . n)`` from it.  Inside the PD-stop zone (``|r_g| < r_gl``,
        where the tip goes straight to the goal) the field is faded out while that
        bound leaves the tube a clearance of ``GOAL_CLEAR_M`` and more
        (linearly over ``GOAL_CLEAR_RAMP_M``): near a goal beside an obstacle the
        field would only turn the tip round the goal (it circles at a few mm).
        Outside the zone: 1.
        """
        gg = r_g[0] * r_g[0] + r_g[1] * r_g[1] + r_g[2] * r_g[2]
        if gg >= self.gains.r_gl * self.gains.r_gl:
            return 1.0
        rho = math.sqrt(r_o[0] * r_o[0] + r_o[1] * r_o[1] + r_o[2] * r_o[2])
        if rho == 0.0:
            return 1.0
        g_n = max(0.0, (r_g[0] * r_o[0] + r_g[1] * r_o[1] + r_g[2] * r_o[2]) / rho)
        spare = rho - g_n - float(self.plant.r) - GOAL_CLEAR_M
        if spare <= 0.0:
            return 1.0
        return max(0.0, 1.0 - spare / GOAL_CLEAR_RAMP_M)

    def _check_start(self, readings: list[BodyReading]) -> None:
        """The start body must not touch an obstacle (its tube of radius ``r`` clear)."""
        r = float(self.plant.r)
        for rd in readings:
            d = rd.distance
            ob = self.body_sensor.obstacles[rd.index] if self.body_sensor is not None else None
            # r_o points into the material; inside a solid the centre line is past the surface
            solid_inside = ob is not None and hasattr(ob, "signed_distance") and \
                float(ob.signed_distance(np.asarray(rd.point))) < 0.0
            if solid_inside or d < r:
                raise ScenarioError(
                    f"the start body touches obstacle {rd.index} ({type(ob).__name__.lower()} centred at "
                    f"{np.round(np.asarray(ob.center), 4).tolist()}): the arm's tube (radius {r} m) is "
                    f"{d - r if not solid_inside else -(d + r):.4g} m from it at arc length {rd.s:.4g} m")

    def _distal_field(self, readings: list[BodyReading], length: float, xd: list[float],
                      r_g: tuple[float, float, float]) -> None:
        """Step 2b (body mode): readings on the distal segment also act on the tip's velocity.

        A reading at length fraction ``sigma >= DISTAL`` acts on ``xdot`` with
        the tip's field weighted by ``w = (sigma - DISTAL) / (1 - DISTAL)``
        (MFI: ``c w``; EFP: ``w F_e``): near the tip the null space cannot move
        a body point apart from the tip, so the tip's path must.
        """
        if not readings or DISTAL >= 1.0:
            return
        g = self.gains
        dt = g.dt
        for rd in readings:
            sig = rd.s / length if length > 0 else 0.0
            if sig < DISTAL or sig >= 1.0 - TIP_END:
                continue
            w = (sig - DISTAL) / (1.0 - DISTAL)
            if self.kind == "mfi":
                xd[0], xd[1], xd[2] = mfi_turn(rd.r_o, xd, r_g, w * g.c, g.r_l, dt, radius=self.clearance_radius,
                                               current=self.mfi_current)
            else:
                Fa = efp_force(rd.r_o, g.c_e, g.r_l, self._efp_cap, radius=self.clearance_radius)
                xd[0] += w * Fa[0] * dt
                xd[1] += w * Fa[1] * dt
                xd[2] += w * Fa[2] * dt

    def _body_step(self, readings: list[BodyReading], length: float, J_body: ArrayLike,
                   Jl: Any, qdot0: list[float], r_g: tuple[float, float, float],
                   ql: list[float]) -> list[float]:
        """Step 4b (body mode): the far-field null-space correction of ``qdot0``, then the safety layer."""
        g = self.gains
        dt = g.dt
        self._body_active = []
        self._body_alpha = 1.0
        self._safety_active = 0
        if not readings:
            return qdot0
        s_max = (1.0 - TIP_END) * length
        rows, errs, used, jac = [], [], [], []
        q0 = np.asarray(qdot0)
        for rd in readings:
            if rd.s >= s_max:
                continue  # the tip end: the tip's own sensor acts
            Ji = jacobian_at(J_body, rd.s / length if length > 0 else 0.0)
            jac.append((rd, Ji))
            v = Ji @ q0
            if self.kind == "mfi":
                v2 = mfi_turn(rd.r_o, v.tolist(), r_g, g.c, g.r_l, dt, radius=self.clearance_radius,
                              current=self.mfi_current)
                e = np.asarray(v2) - v
            else:
                e = np.asarray(efp_force(rd.r_o, g.c_e, g.r_l, self._efp_cap, radius=self.clearance_radius)) * dt
            if not np.any(e):
                continue
            rows.append(Ji)
            errs.append(e)
            used.append(rd)
        qdot = qdot0
        if rows:
            Jm = np.asarray(Jl, dtype=float)
            delta, alpha, _ = guarded_correction(Jm, self._span, np.vstack(rows), np.concatenate(errs),
                                                 self._q_cmd, qdot0, dt, self._t_lo, self._t_hi)
            if delta is not None:
                self._body_alpha = alpha
                self._body_active = used
                qdot = [qdot0[j] + float(delta[j]) for j in range(6)]
        if self.safety and jac:
            qdot = self._safety_step(jac, Jl, qdot, ql)
        return qdot

    def _safety_step(self, jac: list[tuple[BodyReading, NDArray[np.float64]]], Jl: Any, qdot: list[float],
                     ql: list[float]) -> list[float]:
        """The safety layer (docs/body_avoidance.md): a body point closer than it may be takes priority.

        For every body reading, with ``n`` the unit vector towards the obstacle, ``d`` the
        tube's clearance less what the set-points already sent but not yet reached will
        still move the point towards it (``n . J_i (q_cmd - q)``, the actuators' lag), the
        approach speed ``n . J_i qdot`` may be at most :func:`~softarm_fmu.controller.body.approach_limit`
        ``(d)``.  The violated ones are corrected first
        (:func:`~softarm_fmu.controller.body.safety_correction`), the tip task restored in
        their null space; nothing changes while every limit holds.
        """
        r = float(self.plant.r)
        qd = np.asarray(qdot)
        lead = np.asarray(self._q_cmd) - np.asarray(ql)
        Nrows, deficits, acting = [], [], []
        for rd, Ji in jac:
            rho = rd.distance
            if rho <= 0.0:
                continue
            n = np.asarray(rd.r_o) / rho
            a = n @ Ji
            d = (-rho if rd.inside else rho) - r
            d -= max(0.0, float(a @ lead))
            excess = float(a @ qd) - approach_limit(d, self._d_stop, self._k_safe)
            if excess > 0.0:
                Nrows.append(a)
                deficits.append(excess)
                acting.append(rd)
        if not Nrows:
            return qdot
        dq, _ = safety_correction(np.asarray(Jl, dtype=float), self._span, np.vstack(Nrows), deficits,
                                  self._q_cmd, qdot, self.gains.dt, self.plant.q_min.tolist(),
                                  self.plant.q_max.tolist())
        if dq is None:
            return qdot
        self._safety_active = len(acting)
        self._body_active = acting + [b for b in self._body_active if b not in acting]
        return [qdot[j] + float(dq[j]) for j in range(6)]
