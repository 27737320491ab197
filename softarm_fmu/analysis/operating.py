"""Operating points of the analysis and the linear model of the whole loop at one.

An operating point is where the PD stop and the null-space loop act in practice: the tip
held at a goal with the null-space targets settled, everything at rest.  It is found by
co-simulating the project's controller (:class:`softarm_fmu.controller.core.Controller`, no
obstacles) with the FMU through the project's master (:func:`softarm_fmu.sim.cosim.simulate`)
until the arm is at rest at the goal.  Any configuration can be passed instead.

The controller's null-space targets depend on the measured ``q`` and ``kappa`` and on the
goal (eq. 15-17); their Jacobians ``T = dq_T/dq`` (through ``kappa(q)`` too, with
``dkappa/dq`` from the FMU's linearisation) and ``G = dq_T/dx_g`` are taken by central
differences of the controller's own :func:`softarm_fmu.controller.redundancy.targets`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Mapping, Sequence

import numpy as np

from ..errors import ParameterError, SoftArmError
from ..fmi import FMUFile, load_fmu
from ..controller.gains import Gains
from .linearize import discrete_plant, linearize
from .loops import ClosedLoop, DiscretePlant, NullGains, PDGains, closed_loop_matrix

if TYPE_CHECKING:  # pragma: no cover - annotations only
    from ..controller.core import Controller, PlantInfo

__all__ = [
    "OperatingPoint",
    "LoopModel",
    "pd_gains",
    "null_gains",
    "plant_info",
    "make_controller",
    "rest_configuration",
    "target_jacobians",
    "loop_model",
    "operating_point_at",
]


def pd_gains(g: Gains) -> PDGains:
    """The PD-stop gains of a :class:`~softarm_fmu.controller.gains.Gains`."""
    return PDGains(K_P=g.K_P, K_D=g.K_D)


def null_gains(g: Gains) -> NullGains:
    """The null-space gains of a :class:`~softarm_fmu.controller.gains.Gains`."""
    return NullGains(K_Pz=g.K_Pz, K_Dz=g.K_Dz, lam=g.lambda_)


@dataclass(frozen=True)
class OperatingPoint:
    """A configuration at rest with the tip at ``goal``.

    Attributes
    ----------
    q : ndarray (6,)
        Actuator states (= set-points).
    goal : ndarray (3,)
        The goal the controller holds (the tip position at ``q``, to the settling error).
    x_tip : ndarray (3,)
        Tip position at ``q`` (from the FMU).
    kappa : float
        Curvature at ``q`` (from the FMU).
    note : str
        How the point was found.
    """

    q: np.ndarray
    goal: np.ndarray
    x_tip: np.ndarray
    kappa: float
    note: str = ""


def plant_info(values: object) -> PlantInfo:
    """The controller's :class:`~softarm_fmu.controller.core.PlantInfo` from the master's plant values
    (:meth:`~softarm_fmu.controller.core.PlantInfo.from_values`)."""
    from ..controller.core import PlantInfo

    return PlantInfo.from_values(values)


def make_controller(gains: Gains, goal: Sequence[float]) -> Callable[[object], Controller]:
    """Factory for :func:`softarm_fmu.sim.cosim.simulate`: the project's controller, no obstacles."""
    from ..controller.core import Controller
    from ..world.scenario import Goal
    from ..controller.sensor import Sensor

    def build(values: object) -> Controller:
        return Controller(gains, plant_info(values), [Goal(np.asarray(goal, float))],
                          Sensor([], gains.r_l), kind="mfi")

    return build


def rest_configuration(fmu: str | Path | FMUFile, goal: Sequence[float], gains: Gains,
                       q_start: Sequence[float], duration: float = 40.0,
                       plant_params: Mapping[str, object] | None = None,
                       tol_m: float = 1e-6, tol_rate: float = 1e-6) -> OperatingPoint:
    """Co-simulate the project's controller towards ``goal`` until the arm is at rest.

    Raises
    ------
    SoftArmError
        If after ``duration`` the tip is not within ``tol_m`` of the goal or the scaled
        actuator velocity is above ``tol_rate`` (fractions of the range per second).
    """
    from ..sim.cosim import simulate

    f = fmu if isinstance(fmu, FMUFile) else load_fmu(fmu)
    g = np.asarray(goal, float)
    res = simulate(f, q_start, duration, gains.dt, make_controller(gains, g), plant_params,
                   stop_when_done=False)
    rec = res.rec
    span = np.asarray(res.plant.q_max) - np.asarray(res.plant.q_min)
    q = rec.q[-1].copy()
    err = float(np.linalg.norm(rec.x_tip[-1] - g))
    rate = float(np.max(np.abs(rec.q[-1] - rec.q[-2]) / span) / gains.dt)
    if not (err < tol_m and rate < tol_rate):
        raise SoftArmError(
            f"the arm is not at rest at goal {g.tolist()} after {duration} s: tip error {err:.3g} m "
            f"(expected < {tol_m}), scaled actuator rate {rate:.3g} 1/s (expected < {tol_rate}); "
            "choose another goal or a longer duration")
    return OperatingPoint(q=q, goal=g, x_tip=rec.x_tip[-1].copy(), kappa=float(rec.kappa[-1]),
                          note=f"rest of the controller at the goal after {duration:g} s from q = "
                               f"{[float(x) for x in q_start]}")


def _targets_fn(gains: Gains, values: object):
    from ..controller.redundancy import TargetState, target_bounds, targets

    lo, hi = target_bounds(list(values.q_min), list(values.q_max))

    def fn(q: np.ndarray, goal: np.ndarray, kappa: float, direction: tuple[float, float]) -> np.ndarray:
        st = TargetState(direction=direction)
        return np.array(targets(list(q), list(goal), float(kappa), r=values.r, E=values.E, p0=values.p0,
                                l0=values.l0, f_min=gains.f_min, f_max=gains.f_max, lo=lo, hi=hi, state=st))

    return fn


def target_jacobians(gains: Gains, values: object, q: np.ndarray, goal: np.ndarray, kappa: float,
                     dkappa_dq: np.ndarray, rel_step: float = 1e-6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(q_T, T, G)``: the controller's targets and their Jacobians at ``(q, goal)``.

    ``T = dq_T/dq`` includes the measured curvature's dependence on ``q``
    (``dq_T/dkappa dkappa/dq``); ``G = dq_T/dx_g``.  Central differences with steps
    ``rel_step`` of each actuator's range (``rel_step`` m for the goal).
    """
    fn = _targets_fn(gains, values)
    span = np.asarray(values.q_max, float) - np.asarray(values.q_min, float)
    q = np.asarray(q, float)
    goal = np.asarray(goal, float)
    d = q[:2] - goal[:2]
    n = float(np.hypot(*d))
    direction = (float(d[0] / n), float(d[1] / n)) if n > 1e-9 else (-1.0, 0.0)
    qT = fn(q, goal, kappa, direction)
    T = np.empty((6, 6))
    for j in range(6):
        h = rel_step * span[j]
        e = np.zeros(6)
        e[j] = h
        dk = dkappa_dq[j] * h
        T[:, j] = (fn(q + e, goal, kappa + dk, direction) - fn(q - e, goal, kappa - dk, direction)) / (2 * h)
    G = np.empty((6, 3))
    for i in range(3):
        e = np.zeros(3)
        e[i] = rel_step
        G[:, i] = (fn(q, goal + e, kappa, direction) - fn(q, goal - e, kappa, direction)) / (2 * rel_step)
    return qT, T, G


@dataclass(frozen=True)
class LoopModel:
    """Everything the analysis needs at one operating point.

    Attributes
    ----------
    op : OperatingPoint
    plant : DiscretePlant
        FMU linearisation sampled at ``dt``.
    pd : PDGains
    ns : NullGains
    T, G : ndarray
        Target Jacobians ``dq_T/dq`` (6x6) and ``dq_T/dx_g`` (6x3) of the controller.
    q_T : ndarray (6,)
        The controller's targets at the operating point.
    closed : ClosedLoop
        The exact linear closed loop of the contract (with ``T``).
    gains : Gains
    plant_params : dict
    """

    op: OperatingPoint
    plant: DiscretePlant
    pd: PDGains
    ns: NullGains
    T: np.ndarray
    G: np.ndarray
    q_T: np.ndarray
    closed: ClosedLoop
    gains: Gains
    plant_params: dict

    def with_gains(self, pd: PDGains | None = None, ns: NullGains | None = None) -> "LoopModel":
        """The same point with other loop gains."""
        from dataclasses import replace

        pd = self.pd if pd is None else pd
        ns = self.ns if ns is None else ns
        return replace(self, pd=pd, ns=ns, closed=closed_loop_matrix(self.plant, pd, ns, self.T))

    def goal_step_reference(self, dx_g: np.ndarray) -> np.ndarray:
        """Reference ``[x_g, q_T]`` of :class:`ClosedLoop` for a goal step ``dx_g``."""
        dx_g = np.asarray(dx_g, float)
        return np.concatenate([dx_g, self.G @ dx_g])


def loop_model(fmu: str | Path | FMUFile, op: OperatingPoint, gains: Gains,
               plant_params: Mapping[str, object] | None = None, with_targets: bool = True) -> LoopModel:
    """Linearise the FMU at ``op`` and assemble the loops with the controller's target law.

    ``with_targets=False`` treats ``q_T`` as constant (``T = G = 0``).
    """
    from ..controller.core import PlantInfo

    f = fmu if isinstance(fmu, FMUFile) else load_fmu(fmu)
    params = dict(plant_params or {})
    plant = discrete_plant(f, op.q, gains.dt, params)
    lin = linearize(f, op.q, params=_me_params(f, params), outputs=("x_tip", "kappa"))
    res = f.resolve_parameters(params)

    def value(name: str) -> np.ndarray:
        return np.asarray(res[name] if name in res else f.variable(name).start, float)

    values = PlantInfo(r=float(value("r")[0]), E=float(value("E")[0]), p0=float(value("p0")[0]),
                         l0=float(value("l0")[0]), q_min=value("q_min"), q_max=value("q_max"))
    if with_targets:
        q_T, T, G = target_jacobians(gains, values, op.q, op.goal, float(lin.y[3]), lin.C[3])
    else:
        q_T, T, G = np.asarray(op.q, float).copy(), np.zeros((6, 6)), np.zeros((6, 3))
    pd, ns = pd_gains(gains), null_gains(gains)
    return LoopModel(op=op, plant=plant, pd=pd, ns=ns, T=T, G=G, q_T=q_T,
                     closed=closed_loop_matrix(plant, pd, ns, T), gains=gains, plant_params=params)


def _me_params(f: FMUFile, params: dict) -> dict:
    """Parameters for a Model Exchange instance (ideal actuators get a placeholder lag)."""
    res = f.resolve_parameters(params)
    tau = np.asarray(res["tau"] if "tau" in res else f.variable("tau").start, float)
    out = dict(res)
    if np.any(tau == 0):
        out["tau"] = np.where(tau == 0, 1.0, tau)
    return out


def operating_point_at(fmu: str | Path | FMUFile, q: Sequence[float], goal: Sequence[float] | None = None,
                       plant_params: Mapping[str, object] | None = None, note: str = "") -> OperatingPoint:
    """An operating point at a given configuration (goal = its tip unless given)."""
    f = fmu if isinstance(fmu, FMUFile) else load_fmu(fmu)
    lin = linearize(f, q, params=_me_params(f, dict(plant_params or {})), outputs=("x_tip", "kappa"))
    x = lin.y[:3].copy()
    g = x.copy() if goal is None else np.asarray(goal, float)
    if not math.isfinite(float(lin.y[3])):
        raise ParameterError(f"curvature at q = {list(q)} is not finite")
    return OperatingPoint(q=np.asarray(q, float).copy(), goal=g, x_tip=x, kappa=float(lin.y[3]),
                          note=note or "given configuration")
