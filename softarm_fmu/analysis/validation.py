"""Predicted against co-simulated: small steps and the critical gain multiplier.

Co-simulation runs go through the project's master (:func:`softarm_fmu.sim.cosim.simulate`)
with the FMU in the loop.  The controller is :class:`ContractController`: the six steps of
the controller contract for the PD stop and the null space and nothing else (no goal
switching, avoidance or anti-windup, none of which acts near a goal without obstacles),
with the null-space targets either fixed (``q_T``, as the loops are analysed) or computed
each step by a callback (e.g. the project's :func:`softarm_fmu.controller.redundancy.targets`).
The tests check that with the project's targets it reproduces
:class:`softarm_fmu.controller.core.Controller` step for step, so what is validated here is the
project's controller.

Metrics (of a response ``y`` normalised so that it goes from 0 to 1):

* overshoot: ``max(y) - 1`` (0 if the response never exceeds 1);
* settling time: the first sample time after which ``|y - 1| <= band`` (2 %) for good.

Critical gain: the loop-gain multiplier ``k`` (``K_P -> k K_P`` or ``K_Pz -> k K_Pz``) at
which the co-simulated closed loop stops decaying, found by bisection on the sign of the
growth rate of the response envelope after a small step.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Sequence

import numpy as np

from ..errors import ParameterError
from ..fmi import FMUFile, load_fmu
from ..sim.cosim import ControllerBase
from .loops import NullGains, PDGains
from .operating import LoopModel

if TYPE_CHECKING:  # pragma: no cover - annotations only
    from ..sim.cosim import CosimResult

__all__ = [
    "ContractController",
    "StepMetrics",
    "step_metrics",
    "Validation",
    "simulate_contract",
    "pd_step",
    "null_step",
    "growth_rate",
    "critical_gain_cosim",
    "validate",
    "CRITICAL_RUN_S",
]

#: Length of each co-simulated trial of the critical-gain bisection [s].  Near the limit the
#: critical mode grows or decays by only ~0.01/s; the other modes must have died out first
#: (6 s left 15 % errors at a bent configuration, 20 s leaves < 0.5 %).
CRITICAL_RUN_S = 20.0
#: A trial whose error exceeds this multiple of its initial step has diverged (beyond it the
#: actuator ranges clamp and the envelope would stop growing).
DIVERGED = 50.0


class ContractController(ControllerBase):
    """The controller contract for the PD stop and the null space (see :mod:`.loops`).

    Parameters
    ----------
    pd, ns : PDGains, NullGains
    dt : float
    goal : 3 floats
    scale : 6 floats
        ``q_max - q_min`` (the pseudo-inverse's scaling).
    q_target : 6 floats, optional
        Fixed null-space target; or
    targets : callable ``(q, kappa) -> q_T``, optional
        Targets computed each step from the measured ``q`` and ``kappa``.
    """

    def __init__(self, pd: PDGains, ns: NullGains, dt: float, goal: Sequence[float], scale: Sequence[float],
                 q_target: Sequence[float] | None = None,
                 targets: Callable[[np.ndarray, float], np.ndarray] | None = None) -> None:
        if (q_target is None) == (targets is None):
            raise ParameterError("give exactly one of q_target (fixed) and targets (callback)")
        self.pd, self.ns, self.dt = pd, ns, float(dt)
        self.goal = np.asarray(goal, float).reshape(3)
        self.S = np.diag(np.asarray(scale, float).reshape(6))
        self._q_target = None if q_target is None else np.asarray(q_target, float).reshape(6)
        self._targets = targets
        self.reset(np.zeros(6), np.zeros(3))

    def reset(self, q0: np.ndarray, x_tip0: np.ndarray) -> None:
        """``q_cmd := q0``, ``xdot := 0``, ``z := 0``."""
        self.u = np.asarray(q0, float).copy()
        self.xdot = np.zeros(3)
        self.z = np.zeros(6)

    def step(self, q: np.ndarray, x_tip: np.ndarray, J: np.ndarray, kappa: float) -> np.ndarray:
        """Steps 1-6 of the contract; returns the new ``q_cmd``."""
        dt, pd, ns = self.dt, self.pd, self.ns
        r_g = self.goal - x_tip                                     # (1)
        F = pd.K_P * r_g - pd.K_D * self.xdot                       # (2)
        self.xdot = self.xdot + F * dt                              # (3)
        Jp = self.S @ np.linalg.pinv(J @ self.S)                    # (4)
        qdot = Jp @ self.xdot + ns.lam * (self.z - Jp @ (J @ self.z))
        q_T = self._q_target if self._targets is None else self._targets(q, kappa)
        zdot = -ns.K_Pz * (q - q_T) - ns.K_Dz * qdot                # (5)
        self.z = qdot + zdot * dt
        self.u = self.u + qdot * dt                                 # (6)
        return self.u.copy()


@dataclass
class StepMetrics:
    """Overshoot (fraction of the step) and 2 % settling time [s] of a normalised response."""

    overshoot: float
    settling_s: float

    @classmethod
    def of(cls, t: np.ndarray, y: np.ndarray, band: float = 0.02) -> "StepMetrics":
        """Metrics of the response ``y(t)`` normalised to go from 0 to 1."""
        y = np.asarray(y, float)
        os_ = max(0.0, float(np.max(y)) - 1.0)
        out = np.nonzero(np.abs(y - 1.0) > band)[0]
        if out.size == 0:
            ts = float(t[0])
        elif out[-1] == len(y) - 1:
            ts = math.inf
        else:
            ts = float(t[out[-1] + 1])
        return cls(overshoot=os_, settling_s=ts)


def step_metrics(t: np.ndarray, y: np.ndarray, band: float = 0.02) -> StepMetrics:
    """See :meth:`StepMetrics.of`."""
    return StepMetrics.of(t, y, band)


def simulate_contract(fmu: str | Path | FMUFile, model: LoopModel, q0: np.ndarray, goal: np.ndarray,
                      duration: float, pd: PDGains | None = None, ns: NullGains | None = None,
                      q_target: np.ndarray | None = None) -> CosimResult:
    """Co-simulate :class:`ContractController` with the FMU through the project's master.

    Returns the master's :class:`~softarm_fmu.sim.cosim.CosimResult`.
    """
    from ..sim.cosim import simulate

    pd = model.pd if pd is None else pd
    ns = model.ns if ns is None else ns
    qT = model.op.q if q_target is None else q_target
    scale = model.plant.scale
    f = fmu if isinstance(fmu, FMUFile) else load_fmu(fmu)

    def build(values: object) -> ContractController:
        return ContractController(pd, ns, model.plant.dt, goal, scale, q_target=qT)

    return simulate(f, q0, duration, model.plant.dt, build, model.plant_params, stop_when_done=False)


@dataclass
class StepComparison:
    """A predicted and a co-simulated normalised step response."""

    t: np.ndarray
    predicted: np.ndarray
    simulated: np.ndarray
    predicted_metrics: StepMetrics
    simulated_metrics: StepMetrics
    what: str


def pd_step(fmu: str | Path | FMUFile, model: LoopModel, axis: int | None = 0, delta: float = 1e-3,
            duration: float = 8.0) -> StepComparison:
    """Goal step of ``delta`` [m] along task axis ``axis`` (``None``: along (1, 1, 1)/sqrt(3))
    from rest at the operating point.

    The null-space target stays at the operating point (constant ``q_T``).  Response: the tip
    displacement along the step direction divided by ``delta``.
    """
    if axis is None:
        d = np.ones(3) / math.sqrt(3.0)
        name = "PD stop, goal step along (1,1,1)/√3"
    elif axis in (0, 1, 2):
        d = np.zeros(3)
        d[axis] = 1.0
        name = f"PD stop, goal step along {'xyz'[axis]}"
    else:
        raise ParameterError(f"task axis must be 0, 1, 2 or None, got {axis!r}")
    from .loops import closed_loop_matrix

    n = int(round(duration / model.plant.dt))
    e = delta * d
    cl = closed_loop_matrix(model.plant, model.pd, model.ns)  # constant targets, as simulated
    pred = (cl.simulate(np.concatenate([e, np.zeros(6)]), n)[:, :3] @ d) / delta
    res = simulate_contract(fmu, model, model.op.q, model.op.x_tip + e, duration)
    sim = ((res.rec.x_tip - model.op.x_tip) @ d) / delta
    t = res.rec.t
    return StepComparison(t=t, predicted=pred[:len(t)], simulated=sim, what=name,
                          predicted_metrics=StepMetrics.of(t, pred[:len(t)]),
                          simulated_metrics=StepMetrics.of(t, sim))


def null_step(fmu: str | Path | FMUFile, model: LoopModel, direction: int = 0, delta: float = 0.01,
              duration: float = 15.0) -> StepComparison:
    """Null-space target step of ``delta`` (fraction of the ranges) along a null direction.

    The controller holds the goal at the operating point's tip and is given the target
    ``q_T = q_op + delta W[:, i]``.  Response: the null coordinate ``W_L[i] (q - q_op)``
    divided by ``delta``.
    """
    if not 0 <= direction < 3:
        raise ParameterError(f"null direction must be 0, 1 or 2, got {direction!r}")
    from .loops import closed_loop_matrix

    dt = model.plant.dt
    n = int(round(duration / dt))
    W, W_L = model.plant.null_basis()
    dq = delta * W[:, direction]
    cl = closed_loop_matrix(model.plant, model.pd, model.ns)
    out = cl.simulate(np.concatenate([np.zeros(3), dq]), n)
    pred = (out[:, 3:] @ W_L[direction]) / delta
    res = simulate_contract(fmu, model, model.op.q, model.op.x_tip, duration, q_target=model.op.q + dq)
    sim = ((res.rec.q - model.op.q) @ W_L[direction]) / delta
    t = res.rec.t
    return StepComparison(t=t, predicted=pred[:len(t)], simulated=sim, what=f"null space, direction {direction}",
                          predicted_metrics=StepMetrics.of(t, pred[:len(t)]),
                          simulated_metrics=StepMetrics.of(t, sim))


def growth_rate(y: np.ndarray, dt: float, skip: float = 0.3) -> float:
    """Growth rate [1/s] of the envelope of an oscillating error signal.

    The signal (``y`` minus its final target, e.g. the tip error) is split after the first
    ``skip`` fraction into 4 windows; the rate is the least-squares slope of the logarithm
    of the windows' peak magnitudes against time.  Positive: growing (unstable).
    """
    y = np.abs(np.asarray(y, float))
    n0 = int(skip * len(y))
    seg = y[n0:]
    m = len(seg) // 4
    if m < 2:
        raise ParameterError(f"signal too short ({len(y)} samples) to estimate a growth rate")
    peaks = np.array([np.max(seg[i * m:(i + 1) * m]) for i in range(4)])
    peaks = np.maximum(peaks, 1e-300)
    tc = (n0 + m * (np.arange(4) + 0.5)) * dt
    return float(np.polyfit(tc, np.log(peaks), 1)[0])


def critical_gain_cosim(fmu: str | Path | FMUFile, model: LoopModel, loop: str, k_lo: float, k_hi: float,
                        duration: float, rtol: float = 0.005, delta: float = 5e-4,
                        max_iter: int = 40) -> tuple[float, list[tuple[float, float]]]:
    """Bisect the loop-gain multiplier at which the co-simulated loop stops decaying.

    Parameters
    ----------
    loop : {"pd_stop", "nullspace"}
        ``pd_stop``: ``K_P -> k K_P``, goal step ``delta`` [m] along (1, 1, 1)/sqrt(3),
        error = |tip - goal|.
        ``nullspace``: ``K_Pz -> k K_Pz``, null-target step ``delta`` (fraction of the
        ranges) along the sum of the three null directions, error = |null coordinates - target|.
    k_lo, k_hi : float
        A bracket: the loop must decay at ``k_lo`` and grow at ``k_hi`` (checked).

    Returns
    -------
    (k_critical, trials) : float and list of (k, growth rate [1/s])
    """
    if loop not in ("pd_stop", "nullspace"):
        raise ParameterError(f"loop must be 'pd_stop' or 'nullspace', got {loop!r}")
    W, W_L = model.plant.null_basis()
    trials: list[tuple[float, float]] = []

    def rate(k: float) -> float:
        # every channel is excited (the first to go unstable may be any axis / direction)
        if loop == "pd_stop":
            e = delta * np.ones(3) / math.sqrt(3.0)
            res = simulate_contract(fmu, model, model.op.q, model.op.x_tip + e, duration, pd=model.pd.scaled(k))
            err = np.linalg.norm(res.rec.x_tip - (model.op.x_tip + e), axis=1)
        else:
            dq = delta * W @ (np.ones(3) / math.sqrt(3.0))
            res = simulate_contract(fmu, model, model.op.q, model.op.x_tip, duration, ns=model.ns.scaled(k),
                                    q_target=model.op.q + dq)
            err = np.linalg.norm((res.rec.q - model.op.q - dq) @ W_L.T, axis=1)
        if not np.all(np.isfinite(err)) or np.max(err) > DIVERGED * delta:
            # grew far beyond the small-signal range (and into the actuator ranges): diverged
            g = math.inf
        else:
            g = growth_rate(err, model.plant.dt)
        trials.append((k, g))
        return g

    if rate(k_lo) >= 0:
        raise ParameterError(f"the co-simulated {loop} loop does not decay at k = {k_lo} (bracket low end)")
    if rate(k_hi) <= 0:
        raise ParameterError(f"the co-simulated {loop} loop does not grow at k = {k_hi} (bracket high end)")
    lo, hi = k_lo, k_hi
    for _ in range(max_iter):
        if hi - lo <= rtol * hi:
            break
        mid = math.sqrt(lo * hi)
        if rate(mid) < 0:
            lo = mid
        else:
            hi = mid
    return math.sqrt(lo * hi), trials


@dataclass
class Validation:
    """The ``validation`` object of report.json for one loop."""

    predicted_overshoot: float
    simulated_overshoot: float
    predicted_settling_s: float
    simulated_settling_s: float
    predicted_critical_gain: float
    simulated_critical_gain: float
    step: str = ""
    critical_trials: list = field(default_factory=list)

    def as_dict(self) -> dict:
        """JSON-ready dict."""
        return asdict(self)


def validate(fmu: str | Path | FMUFile, model: LoopModel, loop: str, predicted_critical: float,
             quick: bool = False) -> tuple[Validation, StepComparison]:
    """Small step and critical gain, predicted and co-simulated, for ``loop``.

    ``predicted_critical`` is the analysis' critical multiplier (from the closed loop's
    poles); the co-simulated bisection brackets it by a factor 0.7 .. 1.4 and runs each trial
    for :data:`CRITICAL_RUN_S` (long enough for the slowest growth it must resolve).
    """
    rtol = 0.02 if quick else 0.005
    if loop == "pd_stop":
        cmp_ = pd_step(fmu, model, axis=None)
        kc, trials = critical_gain_cosim(fmu, model, "pd_stop", 0.7 * predicted_critical, 1.4 * predicted_critical,
                                         duration=CRITICAL_RUN_S, rtol=rtol)
    elif loop == "nullspace":
        cmp_ = null_step(fmu, model)
        kc, trials = critical_gain_cosim(fmu, model, "nullspace", 0.7 * predicted_critical,
                                         1.4 * predicted_critical, duration=CRITICAL_RUN_S, rtol=rtol)
    else:
        raise ParameterError(f"loop must be 'pd_stop' or 'nullspace', got {loop!r}")
    v = Validation(
        predicted_overshoot=cmp_.predicted_metrics.overshoot, simulated_overshoot=cmp_.simulated_metrics.overshoot,
        predicted_settling_s=cmp_.predicted_metrics.settling_s, simulated_settling_s=cmp_.simulated_metrics.settling_s,
        predicted_critical_gain=float(predicted_critical), simulated_critical_gain=float(kc), step=cmp_.what,
        critical_trials=[[float(k), float(g)] for k, g in trials],
    )
    return v, cmp_
