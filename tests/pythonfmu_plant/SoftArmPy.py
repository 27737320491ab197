"""A SoftArm plant exported by another tool: pythonfmu (FMI 2.0 Co-Simulation).

The same variable names as the SoftArm FMU (``q_cmd[1..6]`` in, ``q[1..6]``, ``x_tip``,
``J``, ``kappa``, ``phi``, ``length``, ``body`` out, parameters ``r, E, p0, l0, tau,
rate_max, q_min, q_max``), but written independently from ``tests/reference_model.py``
(the kinematics, the complex-step Jacobian, the actuator lags in closed form), and
exported the way such FMUs often are: the state output ``q`` has **no start value**
(initial = calculated).  At the end of initialisation the state starts at the clamped
set-point, so a master imposes a start state through ``q_cmd``.
"""
from __future__ import annotations

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

import reference_model as ref

_DEF = {"r": 0.015, "E": 60000.0, "p0": 100000.0, "l0": 0.09}
_VEC = {"tau": ref.Actuators.tau, "rate_max": ref.Actuators.rate_max,
        "q_min": ref.Actuators.q_min, "q_max": ref.Actuators.q_max}
_Q_START = (0.0, 0.0, 0.5, 0.5, 0.5, 1.2e5)


class SoftArmPy(Fmi2Slave):
    author = "softarm-fmu tests"
    description = "SoftArm stand-in exported by pythonfmu (reference equations, first-order lags)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.par = dict(_DEF)
        self.vec = {k: np.array(v, dtype=float) for k, v in _VEC.items()}
        self.q = np.array(_Q_START, dtype=float)
        self.q_cmd = np.array(_Q_START, dtype=float)
        self.out: dict[str, np.ndarray] = {}
        self._dirty = True
        P, F, I = Fmi2Causality.parameter, Fmi2Variability.fixed, Fmi2Causality.input
        O, C = Fmi2Causality.output, Fmi2Variability.continuous
        for k in _DEF:
            self.register_variable(Real(k, causality=P, variability=F, start=_DEF[k],
                                        getter=self._pget(k), setter=self._pset(k)))
        for k in _VEC:
            for j in range(6):
                self.register_variable(Real(f"{k}[{j + 1}]", causality=P, variability=F, start=float(_VEC[k][j]),
                                            getter=self._vget(k, j), setter=self._vset(k, j)))
        for j in range(6):
            self.register_variable(Real(f"q_cmd[{j + 1}]", causality=I, variability=C, start=_Q_START[j],
                                        getter=self._uget(j), setter=self._uset(j)))
        for j in range(6):  # the state output: no start value (initial calculated)
            self.register_variable(Real(f"q[{j + 1}]", causality=O, variability=C, getter=self._qget(j)))
        outs = [("kappa", ()), ("phi", ()), ("length", ()), ("x_tip", (3,)), ("J", (3, 6)), ("body", (11, 3))]
        for name, shape in outs:
            n = int(np.prod(shape)) if shape else 1
            for k in range(n):
                if not shape:
                    label = name
                else:
                    idx = np.unravel_index(k, shape)
                    label = f"{name}[{','.join(str(int(i) + 1) for i in idx)}]"
                self.register_variable(Real(label, causality=O, variability=C, getter=self._oget(name, k)))

    # accessors
    def _pget(self, k):
        return lambda: self.par[k]

    def _pset(self, k):
        def s(v):
            self.par[k] = float(v)
            self._dirty = True
        return s

    def _vget(self, k, j):
        return lambda: float(self.vec[k][j])

    def _vset(self, k, j):
        def s(v):
            self.vec[k][j] = float(v)
        return s

    def _uget(self, j):
        return lambda: float(self.q_cmd[j])

    def _uset(self, j):
        def s(v):
            self.q_cmd[j] = float(v)
        return s

    def _qget(self, j):
        return lambda: float(self.q[j])

    def _oget(self, name, k):
        def g():
            self._update()
            return float(np.asarray(self.out[name]).reshape(-1)[k])
        return g

    # model
    def _plant(self):
        return ref.Plant(**self.par)

    def _act(self):
        return ref.Actuators(**{k: tuple(float(x) for x in v) for k, v in self.vec.items()})

    def _update(self):
        if not self._dirty:
            return
        kin = ref.kinematics(self.q, self._plant())
        kin["J"] = ref.jacobian_complex_step(self.q, self._plant())
        self.out = kin
        self._dirty = False

    def exit_initialization_mode(self):
        self.q = ref.clamp_setpoint(self.q_cmd, self._act())  # the state starts at its set-point
        self._dirty = True
        return True

    def do_step(self, current_time, step_size):
        self.q = ref.actuator_exact(self.q, self.q_cmd, step_size, self._act())
        self._dirty = True
        return True
