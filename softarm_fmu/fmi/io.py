"""A thin, fast wrapper around a Co-Simulation FMU (FMI 2.0 or FMI 3.0) on top of FMPy.

FMPy loads the shared library and declares the C signatures; this module resolves
variables **by name** from the model description and, in the simulation loop,
calls the raw C functions (``fmi2GetReal``/``fmi2SetReal``/``fmi2DoStep`` or
``fmi3GetFloat64``/``fmi3SetFloat64``/``fmi3DoStep``) on preallocated ctypes arrays,
so that no Python lists are built per call.  The values are exposed as numpy views
on those ctypes buffers.

Arrays are addressed by their base name in both FMI versions:

* FMI 2.0 has only scalars; an array ``q`` is the set of structured names
  ``q[1]`` ... ``q[6]`` (``J[1,1]`` ... ``J[3,6]``, 1-based, row-major), each with its
  own value reference.
* FMI 3.0 declares ``q`` as one array variable (one value reference, ``Dimension``
  elements); its values are transferred row-major.

Nothing here is specific to the SoftArm model: any Co-Simulation FMU that declares
the variables a caller asks for works (see :func:`load_fmu`).

Error handling: every FMI call's status is checked; a status worse than
``Warning`` raises :class:`~softarm_fmu.errors.FMUError` whose message holds the
function, the status and the FMU's most recent log messages.
"""
from __future__ import annotations

import atexit
import ctypes
import re
import shutil
import weakref
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from ..errors import FMUError, ParameterError

__all__ = [
    "VarRef",
    "FMUFile",
    "FMUInstance",
    "Float64Reader",
    "Float64Writer",
    "load_fmu",
    "parse_element_name",
]

_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
#: Statuses at or above this one are errors (Discard included: the step was not done).
_ERROR_STATUS = 2
_MAX_MESSAGES = 200

_ELEMENT_RE = re.compile(r"^(?P<base>[^\[\]]+)\[(?P<idx>\s*\d+\s*(?:,\s*\d+\s*)*)\]$")
#: FMI 2.0 derivative of an array element: ``der(q[3])`` is element 3 of ``der(q)``.
_DER_ELEMENT_RE = re.compile(r"^der\((?P<base>[^\[\]()]+)\[(?P<idx>\d+(?:,\d+)*)\]\)$")


def parse_element_name(name: str) -> tuple[str, tuple[int, ...] | None]:
    """Split ``"tau[3]"`` into ``("tau", (3,))`` and ``"r"`` into ``("r", None)``.

    Indices are 1-based, as in FMI 2.0 structured names.

    Raises
    ------
    ParameterError
        If the brackets are malformed or an index is < 1.
    """
    name = name.strip()
    if "[" not in name and "]" not in name:
        return name, None
    m = _ELEMENT_RE.match(name)
    if m is None:
        raise ParameterError(
            f"malformed variable name {name!r}; expected NAME or NAME[i] or NAME[i,j] (1-based)"
        )
    idx = tuple(int(s) for s in m.group("idx").split(","))
    if any(i < 1 for i in idx):
        raise ParameterError(f"index in {name!r} must be >= 1 (FMI structured names are 1-based)")
    return m.group("base").strip(), idx


# --------------------------------------------------------------------------- variables


@dataclass(frozen=True)
class VarRef:
    """A (scalar or array) variable of an FMU, resolved by name.

    Attributes
    ----------
    name : str
        Base name (``"q"``, ``"J"``, ``"r"``).
    type : str
        ``"Float64"`` (FMI 2.0 ``Real``), ``"Boolean"``, or another FMI type name.
    shape : tuple of int
        ``()`` for scalars.
    vrs : tuple of int
        FMI 2.0: one value reference per element (row-major).
        FMI 3.0: the single value reference of the (array) variable.
    causality, variability : str
        As declared in the model description.
    start : numpy.ndarray or None
        Start values (flattened, row-major) or ``None`` if not all elements have one.
    """

    name: str
    type: str
    shape: tuple[int, ...]
    vrs: tuple[int, ...]
    causality: str
    variability: str
    start: np.ndarray | None

    @property
    def size(self) -> int:
        """Number of scalar elements."""
        return int(np.prod(self.shape)) if self.shape else 1

    def flat_index(self, idx: tuple[int, ...] | None) -> int | None:
        """Row-major 0-based index of the 1-based element ``idx`` (``None`` -> ``None``).

        Raises
        ------
        ParameterError
            If ``idx`` has the wrong rank or lies outside the shape.
        """
        if idx is None:
            return None
        shape = self.shape if self.shape else (1,)
        if len(idx) != len(shape) or any(not 1 <= i <= n for i, n in zip(idx, shape)):
            raise ParameterError(
                f"index {list(idx)} out of range for {self.name!r} of shape {list(self.shape)} "
                "(1-based)"
            )
        return int(np.ravel_multi_index(tuple(i - 1 for i in idx), shape))


def _fmi_type(t: str) -> str:
    return {"Real": "Float64", "Integer": "Int32"}.get(t, t)


def _parse_start(values: Sequence[str | None]) -> np.ndarray | None:
    if any(v is None for v in values):
        return None
    try:
        out: list[float] = []
        for v in values:
            out.extend(float(s) for s in str(v).split())
    except ValueError:
        return None
    return np.asarray(out, dtype=float)


# --------------------------------------------------------------------------- logging

_SINKS: dict[int, "weakref.ReferenceType[FMUInstance]"] = {}
_NEXT_ENV = [1]


def _sink(env: int | None, status: int, category: bytes | None, message: bytes | None) -> None:
    ref = _SINKS.get(int(env or 0))
    inst = ref() if ref is not None else None
    text = message.decode("utf-8", "replace") if message else ""
    cat = category.decode("utf-8", "replace") if category else ""
    if inst is None:  # not one of ours (or already gone): keep fmpy's behaviour
        print(f"[{_STATUS[status] if 0 <= status < len(_STATUS) else status}] {text}")
        return
    inst.messages.append((int(status), cat, text))


def _fmi2_logger_py(env, instance_name, status, category, message):  # noqa: ANN001
    _sink(env, status, category, message)


def _fmi3_logger_py(env, status, category, message):  # noqa: ANN001
    _sink(env, status, category, message)


_FMI2_LOGGER = None
_FMI3_LOGGER = None


def _fmi2_callbacks(env: int):
    """An ``fmi2CallbackFunctions`` routing the FMU's log to instance ``env``.

    FMPy's native proxy formats the variadic message; it keeps a single Python
    target, which is :func:`_fmi2_logger_py` here, and that one dispatches on the
    ``componentEnvironment`` pointer.
    """
    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )
    from fmpy.logging import addLoggerProxy

    global _FMI2_LOGGER
    if _FMI2_LOGGER is None:
        _FMI2_LOGGER = (
            fmi2CallbackLoggerTYPE(_fmi2_logger_py),
            fmi2CallbackAllocateMemoryTYPE(calloc),
            fmi2CallbackFreeMemoryTYPE(free),
        )
    cb = fmi2CallbackFunctions()
    cb.logger = _FMI2_LOGGER[0]
    cb.allocateMemory = _FMI2_LOGGER[1]
    cb.freeMemory = _FMI2_LOGGER[2]
    cb.componentEnvironment = env
    addLoggerProxy(ctypes.byref(cb))
    return cb


# --------------------------------------------------------------------------- FMU file


_CLEANUP: list[Path] = []


def _cleanup_all() -> None:  # pragma: no cover - at interpreter exit
    for d in _CLEANUP:
        shutil.rmtree(d, ignore_errors=True)


atexit.register(_cleanup_all)


class FMUFile:
    """An FMU read and extracted once; instantiate it as often as needed.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file (or an already extracted folder).

    Attributes
    ----------
    path : Path
    model_description : fmpy.model_description.ModelDescription
    fmi_version : int
        2 or 3.
    unzipdir : Path
        Folder the FMU was extracted to.

    Raises
    ------
    FMUError
        If the file does not exist, cannot be read, or has no Co-Simulation interface.
    """

    def __init__(self, path: str | Path) -> None:
        from fmpy import extract, read_model_description

        self.path = Path(path).resolve()
        if not self.path.exists():
            raise FMUError(f"FMU {str(self.path)!r} does not exist")
        try:
            md = read_model_description(str(self.path), validate=False)
        except Exception as exc:  # fmpy raises plain Exceptions
            raise FMUError(f"cannot read the model description of {str(self.path)!r}: {exc}") from exc
        if md.coSimulation is None:
            raise FMUError(f"FMU {str(self.path)!r} has no Co-Simulation interface (expected one)")
        ver = str(md.fmiVersion)
        if ver.startswith("2."):
            self.fmi_version = 2
        elif ver.startswith("3."):
            self.fmi_version = 3
        else:
            raise FMUError(f"FMU {str(self.path)!r} is FMI {ver}; expected FMI 2.0 or 3.0")
        self.model_description = md
        if self.path.is_dir():
            self.unzipdir = self.path
        else:
            try:
                self.unzipdir = Path(extract(str(self.path)))
            except Exception as exc:
                raise FMUError(f"cannot extract {str(self.path)!r}: {exc}") from exc
            _CLEANUP.append(self.unzipdir)
        self._by_name = {v.name: v for v in md.modelVariables}
        self._elements: dict[str, list[tuple[tuple[int, ...], object]]] = {}
        if self.fmi_version == 2:
            for v in md.modelVariables:
                m = _DER_ELEMENT_RE.match(v.name)
                base = f"der({m.group('base')})" if m else None
                if m is None:
                    m = _ELEMENT_RE.match(v.name)
                    base = m.group("base") if m else None
                if m:
                    idx = tuple(int(s) for s in m.group("idx").split(","))
                    self._elements.setdefault(str(base), []).append((idx, v))
        self._cache: dict[str, VarRef] = {}

    @property
    def model_identifier(self) -> str:
        """The Co-Simulation model identifier (name of the shared library)."""
        return self.model_description.coSimulation.modelIdentifier

    def has(self, name: str) -> bool:
        """Whether the FMU declares a variable (scalar or array) called ``name``."""
        try:
            self.variable(name)
        except KeyError:
            return False
        return True

    def variable(self, name: str) -> VarRef:
        """Resolve the variable ``name`` (base name, no index).

        Raises
        ------
        KeyError
            If the FMU has no such variable (the message names the FMU).
        FMUError
            If an FMI 2.0 array's structured names do not form a complete array.
        """
        if name in self._cache:
            return self._cache[name]
        ref = self._resolve(name)
        self._cache[name] = ref
        return ref

    def _resolve(self, name: str) -> VarRef:
        sv = self._by_name.get(name)
        if sv is not None:
            shape = tuple(int(n) for n in (getattr(sv, "shape", None) or ()))
            start = _parse_start([sv.start])  # FMI 3.0 arrays: space-separated list
            if start is not None and start.size != (int(np.prod(shape)) if shape else 1):
                start = None
            return VarRef(name, _fmi_type(sv.type), shape, (int(sv.valueReference),),
                          str(sv.causality), str(sv.variability), start)
        elems = self._elements.get(name)
        if not elems:
            raise KeyError(f"FMU {self.path.name!r} has no variable {name!r}")
        rank = {len(i) for i, _ in elems}
        if len(rank) != 1:
            raise FMUError(f"FMU {self.path.name!r}: elements of {name!r} have mixed ranks {sorted(rank)}")
        shape = tuple(max(i[d] for i, _ in elems) for d in range(rank.pop()))
        n = int(np.prod(shape))
        table: dict[int, object] = {}
        for idx, v in elems:
            table[int(np.ravel_multi_index(tuple(i - 1 for i in idx), shape))] = v
        if len(table) != n:
            raise FMUError(
                f"FMU {self.path.name!r}: array {name!r} of shape {list(shape)} has "
                f"{len(table)} of its {n} elements declared"
            )
        svs = [table[k] for k in range(n)]
        types = {_fmi_type(v.type) for v in svs}
        if len(types) != 1:
            raise FMUError(f"FMU {self.path.name!r}: elements of {name!r} have mixed types {sorted(types)}")
        first = svs[0]
        return VarRef(name, types.pop(), shape, tuple(int(v.valueReference) for v in svs),
                      str(first.causality), str(first.variability), _parse_start([v.start for v in svs]))

    def parameter_names(self) -> list[str]:
        """Base names of all variables with causality ``parameter``."""
        names: list[str] = []
        for v in self.model_description.modelVariables:
            base = v.name
            m = _ELEMENT_RE.match(v.name) if self.fmi_version == 2 else None
            if m:
                base = m.group("base")
            if str(v.causality) == "parameter" and base not in names:
                names.append(base)
        return names

    def resolve_parameters(self, params: Mapping[str, float | Sequence[float]]) -> dict[str, np.ndarray]:
        """Check parameter assignments and turn them into whole-variable values.

        Keys are ``NAME`` (a scalar, or a whole array: one value broadcast to all
        elements or one value per element) or ``NAME[i]`` / ``NAME[i,j]`` (one
        element, 1-based as in FMI 2.0 structured names; for an FMI 3.0 array the
        other elements keep their start values or earlier assignments).  Later keys
        override earlier ones.

        Returns
        -------
        dict
            Base name -> flat array of all its elements' values.

        Raises
        ------
        ParameterError
            If a name is unknown or not a Float64 parameter, an index is out of
            range, or a value is not a finite number; the message names it.
        """
        arrays: dict[str, np.ndarray] = {}
        for key, value in params.items():
            base, idx = parse_element_name(str(key))
            try:
                ref = self.variable(base)
            except KeyError:
                raise ParameterError(
                    f"unknown plant parameter {key!r}; the FMU {self.path.name!r} has {self.parameter_names()}"
                ) from None
            if ref.causality != "parameter":
                raise ParameterError(
                    f"{key!r} is not a parameter of {self.path.name!r} (causality {ref.causality!r}); "
                    f"parameters: {self.parameter_names()}"
                )
            if ref.type != "Float64":
                raise ParameterError(f"plant parameter {key!r} is {ref.type}; only Float64 can be set")
            try:
                vals = np.asarray(value, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                raise ParameterError(f"plant parameter {key!r} = {value!r} is not a number") from None
            if vals.size == 0 or not np.all(np.isfinite(vals)):
                raise ParameterError(f"plant parameter {key!r} = {value!r} is not a finite number")
            cur = arrays.get(base)
            if cur is None:
                cur = ref.start.copy() if ref.start is not None else np.full(ref.size, np.nan)
            k = ref.flat_index(idx)
            if k is not None:
                if vals.size != 1:
                    raise ParameterError(f"{key!r} is one element; got {vals.size} values")
                cur[k] = vals[0]
            elif vals.size == 1:
                cur[:] = vals[0]
            elif vals.size == ref.size:
                cur[:] = vals
            else:
                raise ParameterError(
                    f"{key!r} has {ref.size} elements; got {vals.size} values (give 1 or {ref.size})"
                )
            arrays[base] = cur
        for base, cur in arrays.items():
            if np.any(np.isnan(cur)):
                raise ParameterError(
                    f"array parameter {base!r} has no start values for all elements; set it whole"
                )
        return arrays

    def instantiate(self, instance_name: str = "instance", logging_on: bool = False) -> "FMUInstance":
        """Load the shared library and instantiate a Co-Simulation slave."""
        return FMUInstance(self, instance_name, logging_on)


_LOADED: dict[tuple[str, float], FMUFile] = {}


def load_fmu(path: str | Path) -> FMUFile:
    """Read and extract the FMU at ``path`` (cached per process by path and mtime)."""
    p = Path(path).resolve()
    try:
        key = (str(p), p.stat().st_mtime)
    except OSError as exc:
        raise FMUError(f"FMU {str(p)!r} does not exist") from exc
    f = _LOADED.get(key)
    if f is None:
        f = FMUFile(p)
        _LOADED[key] = f
    return f


# --------------------------------------------------------------------------- instance


class FMUInstance:
    """One instantiated Co-Simulation slave.

    Lifecycle: ``FMUInstance(...)`` (instantiated) -> :meth:`set_parameters` /
    :meth:`set_float64` -> :meth:`enter_initialization` -> :meth:`exit_initialization`
    -> loop of :meth:`do_step` with :class:`Float64Reader` / :class:`Float64Writer`
    -> :meth:`terminate` -> :meth:`free`.

    Attributes
    ----------
    fmu : FMUFile
    messages : collections.deque of (status, category, message)
        The FMU's log (most recent last, at most 200 entries).
    """

    def __init__(self, fmu: FMUFile, instance_name: str = "instance", logging_on: bool = False) -> None:
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave

        self.fmu = fmu
        self.messages: deque[tuple[int, str, str]] = deque(maxlen=_MAX_MESSAGES)
        self._env = _NEXT_ENV[0]
        _NEXT_ENV[0] += 1
        _SINKS[self._env] = weakref.ref(self)
        self._terminated = False
        self._freed = False
        self.component = None
        md = fmu.model_description
        cls = FMU2Slave if fmu.fmi_version == 2 else FMU3Slave
        try:
            self._slave = cls(guid=md.guid, unzipDirectory=str(fmu.unzipdir),
                              modelIdentifier=fmu.model_identifier, instanceName=instance_name)
        except Exception as exc:
            raise FMUError(f"cannot load the binary of {fmu.path.name!r}: {exc}") from exc
        f = self._slave._functions
        self._f = f
        name = instance_name.encode("utf-8")
        guid = md.guid.encode("utf-8")
        if fmu.fmi_version == 2:
            self._callbacks = _fmi2_callbacks(self._env)
            res = (Path(fmu.unzipdir) / "resources").as_uri().encode("utf-8")
            comp = f["fmi2Instantiate"](name, 1, guid, res, ctypes.byref(self._callbacks), 0,
                                        1 if logging_on else 0)
        else:
            from fmpy.fmi3 import fmi3IntermediateUpdateCallback, fmi3LogMessageCallback, fmi3ValueReference

            global _FMI3_LOGGER
            if _FMI3_LOGGER is None:
                _FMI3_LOGGER = fmi3LogMessageCallback(_fmi3_logger_py)
            self._intermediate = fmi3IntermediateUpdateCallback()
            self._req = (fmi3ValueReference * 0)()
            res = (str(Path(fmu.unzipdir) / "resources") + "/").encode("utf-8")
            comp = f["fmi3InstantiateCoSimulation"](name, guid, res, False, bool(logging_on), False,
                                                    False, self._req, 0, self._env, _FMI3_LOGGER,
                                                    self._intermediate)
        if not comp:
            self._slave.freeLibrary()
            self._freed = True
            raise FMUError(self._describe(f"fmi{fmu.fmi_version}Instantiate", None))
        self.component = comp
        if fmu.fmi_version == 2:
            self._get = f["fmi2GetReal"]
            self._set = f["fmi2SetReal"]
            self._step = f["fmi2DoStep"]
        else:
            from fmpy.fmi3 import fmi3Boolean, fmi3Float64

            self._get = f["fmi3GetFloat64"]
            self._set = f["fmi3SetFloat64"]
            self._step = f["fmi3DoStep"]
            self._ev = fmi3Boolean()
            self._term = fmi3Boolean()
            self._early = fmi3Boolean()
            self._last = fmi3Float64()
            self._step_refs = tuple(ctypes.byref(x) for x in (self._ev, self._term, self._early, self._last))

    # ------------------------------------------------------------------ helpers

    @property
    def fmi_version(self) -> int:
        """2 or 3."""
        return self.fmu.fmi_version

    def log_text(self, last: int = 20) -> str:
        """The FMU's most recent log messages, one per line."""
        items = list(self.messages)[-last:]
        return "\n".join(f"  [{_STATUS[s] if 0 <= s < len(_STATUS) else s}] {c}: {m}" for s, c, m in items)

    def _describe(self, fname: str, status: int | None) -> str:
        st = "failed" if status is None else f"returned {_STATUS[status] if 0 <= status < len(_STATUS) else status}"
        log = self.log_text()
        return (f"{fname} of {self.fmu.path.name!r} {st}"
                + (f"; the FMU logged:\n{log}" if log else "; the FMU logged nothing"))

    def _check(self, fname: str, status: int) -> None:
        if status >= _ERROR_STATUS:
            raise FMUError(self._describe(fname, status))

    def _float64(self, name: str) -> VarRef:
        try:
            ref = self.fmu.variable(name)
        except KeyError as exc:
            raise FMUError(str(exc.args[0])) from None
        if ref.type != "Float64":
            raise FMUError(f"variable {name!r} of {self.fmu.path.name!r} is {ref.type}, expected Float64")
        return ref

    # ------------------------------------------------------------------ slow path

    def get_float64(self, name: str) -> np.ndarray:
        """Current value of a Float64 variable (shaped like the variable; a 0-d array for scalars)."""
        r = self.reader([name])
        r.read()
        return r[name].copy()

    def set_float64(self, name: str, values: float | Sequence[float] | np.ndarray) -> None:
        """Set a whole Float64 variable; a scalar is broadcast to all elements."""
        ref = self._float64(name)
        arr = np.broadcast_to(np.asarray(values, dtype=float), (ref.size,)) if np.ndim(values) == 0 \
            else np.asarray(values, dtype=float).reshape(-1)
        if arr.size != ref.size:
            raise ParameterError(f"{name!r} has {ref.size} elements, got {arr.size} values")
        w = self.writer([name])
        w.values[:] = arr
        w.write()

    def set_parameters(self, params: Mapping[str, float | Sequence[float]]) -> None:
        """Set parameters by name before initialisation (see :meth:`FMUFile.resolve_parameters`).

        Raises
        ------
        ParameterError
            For an unknown name, an index out of range or a bad value (named in the message).
        """
        for base, values in self.fmu.resolve_parameters(params).items():
            self.set_float64(base, values)

    # ------------------------------------------------------------------ fast path

    def reader(self, names: Iterable[str]) -> "Float64Reader":
        """A preallocated reader of several Float64 variables in one FMI call."""
        return Float64Reader(self, [self._float64(n) for n in names])

    def writer(self, names: Iterable[str]) -> "Float64Writer":
        """A preallocated writer of several Float64 variables in one FMI call."""
        return Float64Writer(self, [self._float64(n) for n in names])

    def enter_initialization(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        """``fmi2SetupExperiment`` + ``fmi2EnterInitializationMode`` (or the FMI 3.0 call)."""
        f = self._f
        if self.fmi_version == 2:
            self._check("fmi2SetupExperiment",
                        f["fmi2SetupExperiment"](self.component, 0, 0.0, float(start_time),
                                                 0 if stop_time is None else 1,
                                                 0.0 if stop_time is None else float(stop_time)))
            self._check("fmi2EnterInitializationMode", f["fmi2EnterInitializationMode"](self.component))
        else:
            self._check("fmi3EnterInitializationMode",
                        f["fmi3EnterInitializationMode"](self.component, False, 0.0, float(start_time),
                                                         stop_time is not None,
                                                         0.0 if stop_time is None else float(stop_time)))

    def exit_initialization(self) -> None:
        """Leave initialisation mode (FMI 3.0: into Step Mode, event mode not used)."""
        fn = f"fmi{self.fmi_version}ExitInitializationMode"
        self._check(fn, self._f[fn](self.component))

    def do_step(self, t: float, h: float) -> None:
        """One communication step from ``t`` of length ``h``.

        Raises
        ------
        FMUError
            On a status worse than Warning, or when an FMI 3.0 FMU asks to terminate.
        """
        if self.fmi_version == 2:
            st = self._step(self.component, t, h, 1)
            if st >= _ERROR_STATUS:
                raise FMUError(self._describe(f"fmi2DoStep(t={t:.6g}, h={h:.6g})", st))
        else:
            st = self._step(self.component, t, h, True, *self._step_refs)
            if st >= _ERROR_STATUS:
                raise FMUError(self._describe(f"fmi3DoStep(t={t:.6g}, h={h:.6g})", st))
            if self._term.value:
                raise FMUError(self._describe(f"fmi3DoStep(t={t:.6g}) asked to terminate", st))

    def terminate(self) -> None:
        """``fmiXTerminate`` (idempotent)."""
        if self._terminated or self.component is None:
            return
        self._terminated = True
        fn = f"fmi{self.fmi_version}Terminate"
        self._check(fn, self._f[fn](self.component))

    def free(self) -> None:
        """Free the instance and unload the library (idempotent, never raises)."""
        if self._freed:
            return
        self._freed = True
        try:
            if self.component is not None:
                self._f[f"fmi{self.fmi_version}FreeInstance"](self.component)
        finally:
            self.component = None
            try:
                self._slave.freeLibrary()
            finally:
                _SINKS.pop(self._env, None)

    def __enter__(self) -> "FMUInstance":
        return self

    def __exit__(self, *exc: object) -> None:
        self.free()


class _Transfer:
    """Preallocated value references and value buffer for several Float64 variables."""

    def __init__(self, inst: FMUInstance, refs: Sequence[VarRef]) -> None:
        self.inst = inst
        self.refs = list(refs)
        n_values = sum(r.size for r in refs)
        vrs = [vr for r in refs for vr in r.vrs]
        self._vrs = (ctypes.c_uint32 * len(vrs))(*vrs)
        self._nvr = len(vrs)
        self._nval = n_values
        self._buf = (ctypes.c_double * max(n_values, 1))()
        #: numpy view on the whole ctypes buffer (shares memory).
        self.values = np.ctypeslib.as_array(self._buf)[:n_values]
        self._views: dict[str, np.ndarray] = {}
        off = 0
        for r in refs:
            v = self.values[off:off + r.size]
            self._views[r.name] = v.reshape(r.shape) if r.shape else v.reshape(())
            off += r.size

    def __getitem__(self, name: str) -> np.ndarray:
        """numpy view (shaped like the variable) on the buffer part of ``name``."""
        return self._views[name]


class Float64Reader(_Transfer):
    """Reads several Float64 variables with one ``fmi2GetReal`` / ``fmi3GetFloat64`` call.

    After :meth:`read`, ``reader["q"]`` is a numpy view of shape ``(6,)`` on the
    ctypes buffer (overwritten by the next :meth:`read`: copy what you keep).
    """

    def read(self) -> np.ndarray:
        """Fetch the current values into the buffer; return the flat view."""
        inst = self.inst
        if inst.fmi_version == 2:
            st = inst._get(inst.component, self._vrs, self._nvr, self._buf)
        else:
            st = inst._get(inst.component, self._vrs, self._nvr, self._buf, self._nval)
        if st >= _ERROR_STATUS:
            raise FMUError(inst._describe(f"fmi{inst.fmi_version}Get{'Real' if inst.fmi_version == 2 else 'Float64'}"
                                          f"({[r.name for r in self.refs]})", st))
        return self.values


class Float64Writer(_Transfer):
    """Writes several Float64 variables with one ``fmi2SetReal`` / ``fmi3SetFloat64`` call.

    Fill ``writer.values`` (or ``writer["q_cmd"]``) in place, then :meth:`write`.
    """

    def write(self) -> None:
        """Send the buffer's values to the FMU."""
        inst = self.inst
        if inst.fmi_version == 2:
            st = inst._set(inst.component, self._vrs, self._nvr, self._buf)
        else:
            st = inst._set(inst.component, self._vrs, self._nvr, self._buf, self._nval)
        if st >= _ERROR_STATUS:
            raise FMUError(inst._describe(f"fmi{inst.fmi_version}Set{'Real' if inst.fmi_version == 2 else 'Float64'}"
                                          f"({[r.name for r in self.refs]})", st))
