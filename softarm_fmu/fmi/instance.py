"""Co-Simulation instances: one class per FMI version behind one interface.

:class:`FMUInstance` holds what both versions share (the log, the state checks, the
slow by-name access and the fast preallocated readers and writers);
:class:`FMU2Instance` and :class:`FMU3Instance` make the version's own calls.  In the
simulation loop the raw C functions (``fmi2GetReal``/``fmi2SetReal``/``fmi2DoStep`` or
``fmi3GetFloat64``/``fmi3SetFloat64``/``fmi3DoStep``) are called on preallocated ctypes
arrays, so no Python lists are built per call (see :mod:`softarm_fmu.fmi.transfer`).

Error handling: every FMI call's status is checked; a status worse than ``Warning``
raises :class:`~softarm_fmu.errors.FMUError` with ``function``, ``status`` and the
FMU's most recent log messages.
"""
from __future__ import annotations

import ctypes
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Mapping, Sequence

import numpy as np

from ..errors import FMUError, ParameterError, VariableError
from . import logging as fmu_log
from .names import ERROR_STATUS, status_name
from .transfer import Float64Reader, Float64Writer

if TYPE_CHECKING:  # pragma: no cover
    from .description import FMUFile, VarRef
    from .exchange import Exchange

__all__ = ["FMUInstance", "FMU2Instance", "FMU3Instance", "instantiate"]


class FMUInstance:
    """One instantiated Co-Simulation slave (FMI 2.0 or 3.0).

    Lifecycle: :func:`instantiate` (or :meth:`FMUFile.instantiate`) -> :meth:`set_parameters`
    / :meth:`set_float64` -> :meth:`enter_initialization` -> :meth:`exit_initialization`
    -> loop of :meth:`do_step` with :class:`Float64Reader` / :class:`Float64Writer`
    -> :meth:`terminate` -> :meth:`free`.

    Attributes
    ----------
    fmu : FMUFile
    messages : collections.deque of (status, category, message)
        The FMU's log (most recent last, at most 200 entries).
    """

    fmi_version: int = 0
    _get: Any
    _set: Any
    _step: Any

    def __init__(self, fmu: "FMUFile", instance_name: str = "instance", logging_on: bool = False) -> None:
        self.fmu = fmu
        self._sink = fmu_log.LogSink()
        self.messages = self._sink.messages
        self._env = fmu_log.register(self._sink)
        self._terminated = False
        self._freed = False
        self.component: Any = None
        try:
            self._slave, self._owns_library = self._load(instance_name)
        except Exception as exc:
            fmu_log.unregister(self._env)
            raise FMUError(f"cannot load the binary of {fmu.path.name!r}: {exc}",
                           function="load") from exc
        self._f = self._slave._functions
        comp = self._instantiate(instance_name.encode("utf-8"), fmu.model_description.guid.encode("utf-8"),
                                 bool(logging_on))
        if not comp:
            if self._owns_library:
                self._slave.freeLibrary()
            self._freed = True
            fmu_log.unregister(self._env)
            raise self._error(f"fmi{self.fmi_version}Instantiate", None)
        self.component = comp
        self._bind()

    # ------------------------------------------------------------------ per version

    def _slave_class(self) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def _load(self, instance_name: str) -> tuple[Any, bool]:
        """The loaded library with its FMI functions, and whether this instance unloads it: FMPy's
        slave for the first instance of the FMU file (unloaded with it), then the FMU file's one
        :class:`_Library`, bound with the prototypes FMPy gave them and kept loaded while the
        FMU file lives (:meth:`FMUFile.shared_library`)."""
        f = self.fmu
        if f._prototypes is None:
            md = f.model_description
            slave = self._slave_class()(guid=md.guid, unzipDirectory=str(f.unzipdir),
                                        modelIdentifier=f.model_identifier, instanceName=instance_name)
            f._prototypes = (str(slave.dll._name),
                             {n: (fn.argtypes, fn.restype) for n, fn in slave._functions.items()})
            return slave, True
        return f.shared_library(), False

    def _instantiate(self, name: bytes, token: bytes, logging_on: bool) -> Any:  # pragma: no cover
        raise NotImplementedError

    def _bind(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def enter_initialization(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        """Set up the experiment and enter initialisation mode."""
        raise NotImplementedError  # pragma: no cover

    def do_step(self, t: float, h: float) -> None:
        """One communication step from ``t`` of length ``h``; an error status raises :class:`FMUError`."""
        raise NotImplementedError  # pragma: no cover

    def step_error(self, t: float, h: float, status: int) -> FMUError:
        """The error :meth:`do_step` raises for ``status`` (FMI 3.0: a status below Error means
        the FMU asked to terminate)."""
        raise NotImplementedError  # pragma: no cover

    def call_error(self, fname: str, refs: Sequence["VarRef"], status: int) -> FMUError:
        """The :class:`FMUError` of the transfer call ``fname`` of the variables ``refs`` returning ``status``."""
        return self._error(f"{fname}({[r.name for r in refs]})", status)

    def exchange(self, writer: Float64Writer, reader: Float64Reader) -> "Exchange":
        """One communication step in one call: ``writer.write()``, :meth:`do_step`, ``reader.read()``
        (:class:`~softarm_fmu.fmi.exchange.Exchange`, compiled where a C compiler is available)."""
        from .exchange import Exchange

        return Exchange(self, writer, reader)

    def _transfer_call(self, fn: Any, t: "ctypes.Array[ctypes.c_uint32]", nvr: int,
                       buf: "ctypes.Array[ctypes.c_double]", nval: int) -> int:  # pragma: no cover
        raise NotImplementedError

    # ------------------------------------------------------------------ helpers

    def log_text(self, last: int = 20) -> str:
        """The FMU's most recent log messages, one per line."""
        return self._sink.text(last)

    def _error(self, fname: str, status: int | None) -> FMUError:
        st = "failed" if status is None else f"returned {status_name(status)}"
        log = self.log_text()
        msg = (f"{fname} of {self.fmu.path.name!r} {st}"
               + (f"; the FMU logged:\n{log}" if log else "; the FMU logged nothing"))
        return FMUError(msg, function=fname, status=None if status is None else status_name(status), log=log)

    def _describe(self, fname: str, status: int | None) -> str:
        return str(self._error(fname, status))

    def _check(self, fname: str, status: int) -> None:
        if status >= ERROR_STATUS:
            raise self._error(fname, status)

    def _float64(self, name: str) -> "VarRef":
        ref = self.fmu.variable(name)  # VariableError names the FMU and the variable
        if ref.type != "Float64":
            raise VariableError(f"variable {name!r} of {self.fmu.path.name!r} is {ref.type}, expected Float64")
        return ref

    # ------------------------------------------------------------------ slow path

    def get_float64(self, name: str) -> np.ndarray:
        """Current value of a Float64 variable (shaped like the variable; a 0-d array for scalars)."""
        r = self.reader([name])
        r.read()
        return r[name].copy()

    def set_float64(self, name: str, values: float | Sequence[float] | np.ndarray) -> None:
        """Set a whole Float64 variable; a scalar is broadcast to all elements."""
        self.set_float64_many({name: values})

    def set_float64_many(self, values: Mapping[str, float | Sequence[float] | np.ndarray]) -> None:
        """Set several whole Float64 variables in one FMI call, in the mapping's order (a scalar
        is broadcast to all elements of its variable), without a transfer and a call per
        variable (the controller FMU has 30 parameters).

        Raises
        ------
        VariableError, ParameterError
            For an unknown or non-Float64 name, or a wrong number of values (named), before
            anything is set.
        """
        names = list(values)
        w = self.writer(names)  # each name checked
        off = 0
        for name, ref in zip(names, w.refs):
            v = values[name]
            arr = np.asarray(v, dtype=float).reshape(-1)
            if np.ndim(v) == 0:
                arr = np.broadcast_to(arr, (ref.size,))
            if arr.size != ref.size:
                raise ParameterError(f"{name!r} has {ref.size} elements, got {arr.size} values")
            w.values[off:off + ref.size] = arr
            off += ref.size
        w.write()

    def set_parameters(self, params: Mapping[str, float | Sequence[float]]) -> None:
        """Set parameters by name before initialisation (see :meth:`FMUFile.resolve_parameters`).

        Raises
        ------
        ParameterError
            For an unknown name, an index out of range or a bad value (named in the message).
        """
        self.set_float64_many(self.fmu.resolve_parameters(params))

    # ------------------------------------------------------------------ fast path

    def reader(self, names: Iterable[str]) -> Float64Reader:
        """A preallocated reader of several Float64 variables in one FMI call."""
        return Float64Reader(self, [self._float64(n) for n in names])

    def writer(self, names: Iterable[str]) -> Float64Writer:
        """A preallocated writer of several Float64 variables in one FMI call."""
        return Float64Writer(self, [self._float64(n) for n in names])

    def exit_initialization(self) -> None:
        """Leave initialisation mode (FMI 3.0: into Step Mode, event mode not used)."""
        fn = f"fmi{self.fmi_version}ExitInitializationMode"
        self._check(fn, self._f[fn](self.component))

    def terminate(self) -> None:
        """``fmiXTerminate`` (idempotent)."""
        if self._terminated or self.component is None:
            return
        self._terminated = True
        fn = f"fmi{self.fmi_version}Terminate"
        self._check(fn, self._f[fn](self.component))

    def free(self) -> None:
        """Free the instance, and unload the library if it loaded its own (idempotent, never raises)."""
        if self._freed:
            return
        self._freed = True
        try:
            if self.component is not None:
                self._f[f"fmi{self.fmi_version}FreeInstance"](self.component)
        finally:
            self.component = None
            try:
                if self._owns_library:
                    self._slave.freeLibrary()
            finally:
                fmu_log.unregister(self._env)

    def __enter__(self) -> "FMUInstance":
        return self

    def __exit__(self, *exc: object) -> None:
        self.free()


class _Library:
    """The FMU's shared library (``path``, the one FMPy loaded) loaded again, its FMI functions
    bound with the prototypes FMPy gave them for the first instance (``argtypes``, ``restype``).

    FMPy's slave classes derive every prototype by introspecting their own methods each time
    one is made, about 1.5 ms a slave, and loading the library and binding its functions costs
    another 0.4 ms: together more than a bench run's co-simulation of the controller FMU.  So
    the FMU file holds one of these for all its instances after the first
    (:meth:`~softarm_fmu.fmi.description.FMUFile.shared_library`): the FMI standard has every
    instance of a library independent, and ours keep no global state.  The library is loaded as
    FMPy loads it (from its folder, which is the working directory while it loads) and unloaded
    by :meth:`freeLibrary` when the FMU file is collected.
    """

    def __init__(self, path: str, prototypes: Mapping[str, tuple[Any, Any]]) -> None:
        import os

        cwd = os.getcwd()
        os.chdir(Path(path).parent)
        try:
            self.dll = ctypes.CDLL(path)
        finally:
            os.chdir(cwd)
        self._functions: dict[str, Any] = {}
        for name, (argtypes, restype) in prototypes.items():
            fn = getattr(self.dll, name)
            fn.argtypes, fn.restype = argtypes, restype
            self._functions[name] = fn

    def freeLibrary(self) -> None:
        """Unload the library (FMPy's ``freeLibrary`` of its handle)."""
        from fmpy import freeLibrary

        freeLibrary(self.dll._handle)


class FMU2Instance(FMUInstance):
    """An FMI 2.0 Co-Simulation slave."""

    fmi_version = 2
    get_name = "fmi2GetReal"
    set_name = "fmi2SetReal"

    def _slave_class(self) -> Any:
        from fmpy.fmi2 import FMU2Slave

        return FMU2Slave

    def _instantiate(self, name: bytes, token: bytes, logging_on: bool) -> Any:
        self._callbacks = fmu_log.fmi2_callbacks(self._env)
        res = (Path(self.fmu.unzipdir) / "resources").as_uri().encode("utf-8")
        return self._f["fmi2Instantiate"](name, 1, token, res, ctypes.byref(self._callbacks), 0,
                                          1 if logging_on else 0)

    def _bind(self) -> None:
        self._get, self._set, self._step = (self._f[n] for n in (self.get_name, self.set_name, "fmi2DoStep"))

    def _transfer_call(self, fn: Any, vrs: Any, nvr: int, buf: Any, nval: int) -> int:
        return fn(self.component, vrs, nvr, buf)

    def enter_initialization(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        """``fmi2SetupExperiment`` + ``fmi2EnterInitializationMode``."""
        f = self._f
        self._check("fmi2SetupExperiment",
                    f["fmi2SetupExperiment"](self.component, 0, 0.0, float(start_time),
                                             0 if stop_time is None else 1,
                                             0.0 if stop_time is None else float(stop_time)))
        self._check("fmi2EnterInitializationMode", f["fmi2EnterInitializationMode"](self.component))

    def do_step(self, t: float, h: float) -> None:
        """``fmi2DoStep``; a status worse than Warning raises :class:`FMUError`."""
        st = self._step(self.component, t, h, 1)
        if st >= ERROR_STATUS:
            raise self.step_error(t, h, st)

    def step_error(self, t: float, h: float, status: int) -> FMUError:
        """The :class:`FMUError` of ``fmi2DoStep(t, h)`` returning ``status``."""
        return self._error(f"fmi2DoStep(t={t:.6g}, h={h:.6g})", status)


class FMU3Instance(FMUInstance):
    """An FMI 3.0 Co-Simulation instance (event mode not used)."""

    fmi_version = 3
    get_name = "fmi3GetFloat64"
    set_name = "fmi3SetFloat64"

    def _slave_class(self) -> Any:
        from fmpy.fmi3 import FMU3Slave

        return FMU3Slave

    def _instantiate(self, name: bytes, token: bytes, logging_on: bool) -> Any:
        from fmpy.fmi3 import fmi3IntermediateUpdateCallback, fmi3ValueReference

        self._intermediate = fmi3IntermediateUpdateCallback()
        self._req = (fmi3ValueReference * 0)()
        res = (str(Path(self.fmu.unzipdir) / "resources") + "/").encode("utf-8")
        return self._f["fmi3InstantiateCoSimulation"](name, token, res, False, logging_on, False, False,
                                                      self._req, 0, self._env, fmu_log.fmi3_logger(),
                                                      self._intermediate)

    def _bind(self) -> None:
        from fmpy.fmi3 import fmi3Boolean, fmi3Float64

        self._get, self._set, self._step = (self._f[n] for n in (self.get_name, self.set_name, "fmi3DoStep"))
        self._ev = fmi3Boolean()
        self._term = fmi3Boolean()
        self._early = fmi3Boolean()
        self._last = fmi3Float64()
        self._step_refs = tuple(ctypes.byref(x) for x in (self._ev, self._term, self._early, self._last))

    def _transfer_call(self, fn: Any, vrs: Any, nvr: int, buf: Any, nval: int) -> int:
        return fn(self.component, vrs, nvr, buf, nval)

    def enter_initialization(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        """``fmi3EnterInitializationMode`` (no tolerance)."""
        self._check("fmi3EnterInitializationMode",
                    self._f["fmi3EnterInitializationMode"](self.component, False, 0.0, float(start_time),
                                                           stop_time is not None,
                                                           0.0 if stop_time is None else float(stop_time)))

    def do_step(self, t: float, h: float) -> None:
        """``fmi3DoStep``; an error status, or the FMU asking to terminate, raises :class:`FMUError`."""
        st = self._step(self.component, t, h, True, *self._step_refs)
        if st >= ERROR_STATUS or self._term.value:
            raise self.step_error(t, h, st)

    def step_error(self, t: float, h: float, status: int) -> FMUError:
        """The :class:`FMUError` of ``fmi3DoStep(t, h)`` returning ``status``: an error status, or
        below it ``terminateSimulation`` set."""
        if status >= ERROR_STATUS:
            return self._error(f"fmi3DoStep(t={t:.6g}, h={h:.6g})", status)
        return self._error(f"fmi3DoStep(t={t:.6g}) asked to terminate", status)


def instantiate(fmu: "FMUFile", instance_name: str = "instance", logging_on: bool = False) -> FMUInstance:
    """A Co-Simulation instance of ``fmu`` of the class for its FMI version."""
    cls = FMU2Instance if fmu.fmi_version == 2 else FMU3Instance
    return cls(fmu, instance_name, logging_on)
