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

import ctypes
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

import control as ct
import numpy as np

from ..errors import FMUError, ParameterError, SoftArmError
from ..fmi import FMUFile, VarRef, load_fmu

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


class MEInstance:
    """A Model Exchange instance of an FMI 2.0 or 3.0 FMU in continuous-time mode.

    Parameters
    ----------
    fmu : path or FMUFile
    params : mapping, optional
        Parameters by name (``"tau"`` whole, ``"tau[3]"`` one element, 1-based), set before
        initialisation.
    """

    def __init__(self, fmu: str | Path | FMUFile, params: Mapping[str, float | Sequence[float]] | None = None,
                 instance_name: str = "linearize") -> None:
        from fmpy.fmi2 import FMU2Model
        from fmpy.fmi3 import FMU3Model

        self.fmu = fmu if isinstance(fmu, FMUFile) else load_fmu(fmu)
        md = self.fmu.model_description
        if md.modelExchange is None:
            raise FMUError(f"FMU {self.fmu.path.name!r} has no Model Exchange interface (expected one "
                           "for the linearisation)")
        self.version = self.fmu.fmi_version
        cls = FMU2Model if self.version == 2 else FMU3Model
        self._m = cls(guid=md.guid, unzipDirectory=str(self.fmu.unzipdir),
                      modelIdentifier=md.modelExchange.modelIdentifier, instanceName=instance_name)
        self._freed = False
        self._initialised = False
        self._states, self._ders = self._state_refs()
        self.nx = len(self._states)
        try:
            self._m.instantiate()
            if self.version == 2:
                self._m.setupExperiment(startTime=0.0)
            if params:
                self._set_params(params)
            self._m.enterInitializationMode()
            self._m.exitInitializationMode()
            self._initialised = True
            self._update_discrete()
            self._m.enterContinuousTimeMode()
        except SoftArmError:
            self.free()
            raise
        except Exception as exc:
            self.free()
            raise FMUError(f"Model Exchange initialisation of {self.fmu.path.name!r} failed: {exc}") from exc

    # -- structure

    def _state_refs(self) -> tuple[list[int], list[int]]:
        md = self.fmu.model_description
        states: list[int] = []
        ders: list[int] = []
        for d in md.derivatives:
            dv = d.variable
            sv = dv.derivative
            if sv is None:
                raise FMUError(f"derivative {dv.name!r} of {self.fmu.path.name!r} names no state")
            if self.version == 2:
                states.append(int(sv.valueReference))
                ders.append(int(dv.valueReference))
            else:
                n = self.ref(sv.name).size
                states.extend([int(sv.valueReference)] * n)
                ders.extend([int(dv.valueReference)] * n)
        return states, ders

    def ref(self, name: str) -> VarRef:
        """The variable ``name`` (base name) of the FMU."""
        try:
            return self.fmu.variable(name)
        except KeyError as exc:
            raise FMUError(str(exc.args[0])) from None

    def _set_params(self, params: Mapping[str, float | Sequence[float]]) -> None:
        for base, vals in self.fmu.resolve_parameters(params).items():
            self.set(base, vals)

    def _update_discrete(self) -> None:
        for _ in range(100):
            if self.version == 2:
                need = self._m.newDiscreteStates()[0]
            else:
                need = self._m.updateDiscreteStates()[0]
            if not need:
                return
        raise FMUError(f"{self.fmu.path.name!r} keeps asking for discrete-state updates")

    # -- values

    def get(self, name: str) -> np.ndarray:
        """Values of a Float64 variable (flattened, row-major)."""
        ref = self.ref(name)
        try:
            if self.version == 2:
                return np.array(self._m.getReal(list(ref.vrs)), dtype=float)
            return np.array(self._m.getFloat64(list(ref.vrs), nValues=ref.size), dtype=float)
        except Exception as exc:
            raise FMUError(f"reading {name!r} from {self.fmu.path.name!r} failed: {exc}") from exc

    def set(self, name: str, values: Sequence[float]) -> None:
        """Set a whole Float64 variable."""
        ref = self.ref(name)
        v = [float(x) for x in np.asarray(values, dtype=float).reshape(-1)]
        if len(v) != ref.size:
            raise ParameterError(f"{name!r} has {ref.size} elements, got {len(v)} values")
        try:
            if self.version == 2:
                self._m.setReal(list(ref.vrs), v)
            else:
                self._m.setFloat64(list(ref.vrs), v)
        except Exception as exc:
            raise FMUError(f"setting {name!r} of {self.fmu.path.name!r} failed: {exc}") from exc

    def set_states(self, x: Sequence[float]) -> None:
        """``fmi*SetContinuousStates``."""
        a = (ctypes.c_double * self.nx)(*[float(v) for v in x])
        self._m.setContinuousStates(a, self.nx)

    def get_states(self) -> np.ndarray:
        """``fmi*GetContinuousStates``."""
        a = (ctypes.c_double * self.nx)()
        self._m.getContinuousStates(a, self.nx)
        return np.array(a[:], dtype=float)

    def derivatives(self) -> np.ndarray:
        """``fmi*GetDerivatives``."""
        a = (ctypes.c_double * self.nx)()
        self._m.getDerivatives(a, self.nx) if self.version == 2 else \
            self._m.getContinuousStateDerivatives(a, self.nx)
        return np.array(a[:], dtype=float)

    def directional(self, unknowns: Sequence[str], knowns: Sequence[str], seed: np.ndarray) -> np.ndarray:
        """Directional derivative of the stacked ``unknowns`` along ``seed`` over the ``knowns``.

        Names may be variables or ``"der(STATE)"`` for the state derivatives.
        """
        uv, un = self._vrs(unknowns)
        kv, kn = self._vrs(knowns)
        seed = [float(s) for s in np.asarray(seed, dtype=float).reshape(-1)]
        if len(seed) != kn:
            raise ParameterError(f"seed has {len(seed)} values; the knowns {list(knowns)} have {kn}")
        try:
            if self.version == 2:
                out = self._m.getDirectionalDerivative(uv, kv, seed)
            else:
                out = self._m.getDirectionalDerivative(uv, kv, seed, un)
        except Exception as exc:
            raise FMUError(f"getDirectionalDerivative of {self.fmu.path.name!r} failed "
                           f"(unknowns {list(unknowns)}, knowns {list(knowns)}): {exc}") from exc
        return np.array(out, dtype=float)

    def _vrs(self, names: Sequence[str]) -> tuple[list[int], int]:
        vrs: list[int] = []
        n = 0
        for name in names:
            if name.startswith("der("):
                refs = self._ders
                vrs.extend(refs if self.version == 2 else sorted(set(refs), key=refs.index))
                n += self.nx
            else:
                ref = self.ref(name)
                vrs.extend(ref.vrs)
                n += ref.size
        return vrs, n

    def state_names_match(self, name: str) -> bool:
        """Whether the FMU's continuous states are the variable ``name`` in its order."""
        ref = self.ref(name)
        if self.version == 2:
            return list(ref.vrs) == self._states
        return ref.size == self.nx and set(self._states) == set(ref.vrs)

    def free(self) -> None:
        """Terminate (when possible) and free the instance; never raises."""
        if self._freed:
            return
        self._freed = True
        if self._initialised:
            try:
                self._m.terminate()
            except Exception:
                pass
        try:
            self._m.freeInstance()
        except Exception:
            pass
        try:
            self._m.freeLibrary()
        except Exception:
            pass

    def __enter__(self) -> "MEInstance":
        return self

    def __exit__(self, *exc: object) -> None:
        self.free()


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
