"""Model Exchange instances (FMI 2.0 and 3.0) in continuous-time mode.

States, derivatives, outputs and directional derivatives by variable name, on FMPy's
``FMU2Model`` / ``FMU3Model``.  The states are found from the model structure
(``<Derivatives>`` / ``<ContinuousStateDerivative>``).  Used by the linearisation in
:mod:`softarm_fmu.analysis.linearize`.
"""
from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from ..errors import FMUError, ParameterError, SoftArmError
from .description import FMUFile, VarRef, load_fmu

__all__ = ["MEInstance"]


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
                 instance_name: str = "model-exchange") -> None:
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
        return self.fmu.variable(name)  # VariableError names the FMU and the variable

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
        # the FMI call, then the library unloaded once: FMPy's freeInstance() unloads it too, so
        # freeInstance() and freeLibrary() would close the handle twice (and with it the handle
        # of anyone else who has the library open: the FMU file's shared library)
        try:
            if self._m.component is not None:
                getattr(self._m, f"fmi{self.version}FreeInstance")(self._m.component)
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
