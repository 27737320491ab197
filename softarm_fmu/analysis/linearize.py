"""Linearise the plant from the FMU itself (Model Exchange directional derivatives).

At an operating point chosen by the caller (actuator states ``q`` and set-points
``q_cmd``, by default ``q_cmd = q``, i.e. at rest), the FMU's Model Exchange interface is
asked for

    A = d der(q) / d q,   B = d der(q) / d q_cmd,   C = d y / d q,   D = d y / d q_cmd

with ``fmi2GetDirectionalDerivative`` / ``fmi3GetDirectionalDerivative`` (one seed per
column), where ``y`` are the requested outputs (default ``x_tip``).  No second model of the
plant is written down here: everything comes from the FMU.  :func:`linearize_fd` does the
same with central differences of ``fmi*GetDerivatives`` and the outputs, as a cross-check
(the tests compare both).

The FMU's states are found from its model structure (``<Derivatives>`` /
``<ContinuousStateDerivative>``); they must be the output ``q`` in its order (checked).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

import control as ct
import numpy as np

from ..errors import FMUError, ParameterError
from ..fmi import FMUFile, load_fmu
from ..fmi.me import MEInstance

if TYPE_CHECKING:  # pragma: no cover
    from .loops import DiscretePlant

__all__ = ["Linearization", "linearize", "linearize_fd", "MEInstance", "zoh", "discrete_plant"]


@dataclass(frozen=True)
class Linearization:
    """The plant linearised at an operating point.

    Attributes
    ----------
    sys : control.StateSpace
        Continuous-time ``(A, B, C, D)``: states ``q`` (6), inputs ``q_cmd`` (6), outputs
        the requested variables stacked (default ``x_tip``, 3).
    q, q_cmd : ndarray (6,)
        The operating point.
    outputs : tuple of str
        Names of the stacked outputs.
    y : ndarray
        Output values at the operating point (stacked).
    J : ndarray (3, 6)
        The FMU's ``J`` output at the operating point (for the check ``C == J``).
    tau, q_min, q_max : ndarray (6,)
        The FMU's actuator parameters (as set).
    der : ndarray (6,)
        ``der(q)`` at the operating point (zero at rest).
    method : str
        ``"directional"`` or ``"finite-difference"``.
    fmi_version : int
    """

    sys: ct.StateSpace
    q: np.ndarray
    q_cmd: np.ndarray
    outputs: tuple[str, ...]
    y: np.ndarray
    J: np.ndarray
    tau: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    der: np.ndarray
    method: str
    fmi_version: int

    @property
    def A(self) -> np.ndarray:
        """State matrix."""
        return np.asarray(self.sys.A)

    @property
    def B(self) -> np.ndarray:
        """Input matrix."""
        return np.asarray(self.sys.B)

    @property
    def C(self) -> np.ndarray:
        """Output matrix."""
        return np.asarray(self.sys.C)

    @property
    def D(self) -> np.ndarray:
        """Feed-through matrix."""
        return np.asarray(self.sys.D)


def _operating_point(q: Sequence[float], q_cmd: Sequence[float] | None) -> tuple[np.ndarray, np.ndarray]:
    qv = np.asarray(q, dtype=float).reshape(-1)
    if qv.shape != (6,) or not np.all(np.isfinite(qv)):
        raise ParameterError(f"operating point q = {list(np.ravel(q))} must be 6 finite numbers")
    uv = qv.copy() if q_cmd is None else np.asarray(q_cmd, dtype=float).reshape(-1)
    if uv.shape != (6,) or not np.all(np.isfinite(uv)):
        raise ParameterError(f"operating point q_cmd = {list(np.ravel(q_cmd))} must be 6 finite numbers")
    return qv, uv


def _prepare(fmu: str | Path | FMUFile, q: np.ndarray, u: np.ndarray,
             params: Mapping[str, float | Sequence[float]] | None) -> MEInstance:
    inst = MEInstance(fmu, params)
    try:
        if inst.nx != 6 or not inst.state_names_match("q"):
            raise FMUError(f"the continuous states of {inst.fmu.path.name!r} are not the output 'q' "
                           f"(found {inst.nx} states); the linearisation needs states = q")
        inst.set_states(q)
        inst.set("q_cmd", u)
    except BaseException:
        inst.free()
        raise
    return inst


def _result(inst: MEInstance, A, B, C, D, q, u, outputs, method: str) -> Linearization:
    y = np.concatenate([inst.get(n) for n in outputs])
    return Linearization(
        sys=ct.ss(A, B, C, D), q=q, q_cmd=u, outputs=tuple(outputs), y=y,
        J=inst.get("J").reshape(3, 6), tau=inst.get("tau"), q_min=inst.get("q_min"),
        q_max=inst.get("q_max"), der=inst.derivatives(), method=method, fmi_version=inst.version,
    )


def linearize(fmu: str | Path | FMUFile, q: Sequence[float], q_cmd: Sequence[float] | None = None,
              params: Mapping[str, float | Sequence[float]] | None = None,
              outputs: Sequence[str] = ("x_tip",)) -> Linearization:
    """Linearise the FMU at ``(q, q_cmd)`` with its analytic directional derivatives.

    Parameters
    ----------
    fmu : path or FMUFile
        The SoftArm FMU (FMI 2.0 or 3.0, Model Exchange interface), or any FMU whose
        continuous states are an output ``q`` of 6 driven by an input ``q_cmd`` of 6.
    q, q_cmd : sequence of 6 floats
        Operating point (``q_cmd`` defaults to ``q``: the actuators at rest).
    params : mapping, optional
        Plant parameters (e.g. ``{"tau": [...]}`` or ``{"tau[3]": 0.02}``).
    outputs : sequence of str
        Outputs stacked into ``C`` and ``D`` (default ``("x_tip",)``).

    Returns
    -------
    Linearization

    Raises
    ------
    FMUError
        If the FMU cannot be loaded, has no Model Exchange interface, its states are not
        ``q``, or an FMI call fails.
    ParameterError
        For a malformed operating point or parameter.
    """
    qv, uv = _operating_point(q, q_cmd)
    inst = _prepare(fmu, qv, uv, params)
    try:
        ny = sum(inst.ref(n).size for n in outputs)
        A, B = np.empty((6, 6)), np.empty((6, 6))
        C, D = np.empty((ny, 6)), np.empty((ny, 6))
        for j in range(6):
            e = np.zeros(6)
            e[j] = 1.0
            A[:, j] = inst.directional(["der(q)"], ["q"], e)
            B[:, j] = inst.directional(["der(q)"], ["q_cmd"], e)
            C[:, j] = inst.directional(list(outputs), ["q"], e)
            D[:, j] = inst.directional(list(outputs), ["q_cmd"], e)
        return _result(inst, A, B, C, D, qv, uv, outputs, "directional")
    finally:
        inst.free()


def linearize_fd(fmu: str | Path | FMUFile, q: Sequence[float], q_cmd: Sequence[float] | None = None,
                 params: Mapping[str, float | Sequence[float]] | None = None,
                 outputs: Sequence[str] = ("x_tip",), rel_step: float = 1e-6) -> Linearization:
    """Same as :func:`linearize` with central differences of the FMU (cross-check).

    The step of coordinate ``j`` is ``rel_step * (q_max_j - q_min_j)``.
    """
    qv, uv = _operating_point(q, q_cmd)
    inst = _prepare(fmu, qv, uv, params)
    try:
        h = rel_step * (inst.get("q_max") - inst.get("q_min"))

        def evaluate(x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            inst.set_states(x)
            inst.set("q_cmd", u)
            return inst.derivatives(), np.concatenate([inst.get(n) for n in outputs])

        ny = sum(inst.ref(n).size for n in outputs)
        A, B = np.empty((6, 6)), np.empty((6, 6))
        C, D = np.empty((ny, 6)), np.empty((ny, 6))
        for j in range(6):
            e = np.zeros(6)
            e[j] = h[j]
            fp, yp = evaluate(qv + e, uv)
            fm, ym = evaluate(qv - e, uv)
            A[:, j], C[:, j] = (fp - fm) / (2 * h[j]), (yp - ym) / (2 * h[j])
            fp, yp = evaluate(qv, uv + e)
            fm, ym = evaluate(qv, uv - e)
            B[:, j], D[:, j] = (fp - fm) / (2 * h[j]), (yp - ym) / (2 * h[j])
        evaluate(qv, uv)
        return _result(inst, A, B, C, D, qv, uv, outputs, "finite-difference")
    finally:
        inst.free()


def zoh(lin: Linearization, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold sampling ``(Ad, Bd)`` of ``(A, B)`` at ``dt`` (matrix exponential)."""
    from scipy.linalg import expm

    if not (np.isfinite(dt) and dt > 0):
        raise ParameterError(f"dt = {dt!r} must be a positive number of seconds")
    n, m = lin.B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = lin.A
    M[:n, n:] = lin.B
    E = expm(M * dt)
    return E[:n, :n], E[:n, n:]


def discrete_plant(fmu: str | Path | FMUFile, q: Sequence[float], dt: float,
                   params: Mapping[str, float | Sequence[float]] | None = None) -> "DiscretePlant":
    """The plant at rest at ``q``, linearised by the FMU and sampled with a ZOH at ``dt``.

    ``Ad, Bd`` are the ZOH sampling of the FMU's ``A, B``; ``J`` is the FMU's ``C`` for
    ``x_tip``.  An ideal actuator (``tau_j = 0``) has no continuous state in Model
    Exchange (the FMU rejects it), so for those channels the FMU is linearised with
    ``tau_j = 1 s`` (which changes neither ``C`` nor the other channels: the actuators are
    decoupled, see the tests) and the channel is sampled as the Co-Simulation FMU runs it:
    the state equals the set-point after each step (``a_j = 0``, ``b_j = 1``).
    """
    from .loops import DiscretePlant

    f = fmu if isinstance(fmu, FMUFile) else load_fmu(fmu)
    p = f.resolve_parameters(dict(params or {}))
    tau = p["tau"] if "tau" in p else f.variable("tau").start
    if tau is None:
        raise FMUError(f"FMU {f.path.name!r} declares no start values for 'tau'")
    tau = np.asarray(tau, dtype=float)
    ideal = tau == 0.0
    if np.any(ideal):
        p["tau"] = np.where(ideal, 1.0, tau)
    lin = linearize(f, q, params=p)
    Ad, Bd = zoh(lin, dt)
    for j in np.nonzero(ideal)[0]:
        Ad[j, :] = 0.0
        Ad[:, j] = 0.0
        Bd[j, :] = 0.0
        Bd[:, j] = 0.0
        Bd[j, j] = 1.0
    return DiscretePlant(dt=float(dt), Ad=Ad, Bd=Bd, J=lin.C[:3], scale=lin.q_max - lin.q_min, tau=tau,
                         q_op=lin.q, x_op=lin.y[:3])
