"""One communication step of a Co-Simulation instance in one call: set, doStep, get.

A master's step is three FMI calls (``fmi2SetReal``, ``fmi2DoStep``, ``fmi2GetReal``, or the
FMI 3.0 ones), and through ctypes each costs microseconds of Python overhead where the FMU's
own work is a fraction of that.  :class:`Exchange` makes the three calls from C
(``fmu_src/kernels/fmi_exchange.c``, compiled on first use by
:func:`softarm_fmu.kernel_build.build` against fmpy's FMI headers) through the function
pointers of the library FMPy loaded, on the same instance, with the buffers of a
:class:`~softarm_fmu.fmi.transfer.Float64Writer` and a
:class:`~softarm_fmu.fmi.transfer.Float64Reader`: the FMU sees the same calls with the same
arguments in the same order, so a run gives the same values bit for bit.  A failed call is
the same :class:`~softarm_fmu.errors.FMUError` as from the Python calls (function, status,
the FMU's log).  Without a compiler (or a build folder that cannot be written),
:func:`status` says why and :class:`Exchange` makes the three calls from Python.
"""
from __future__ import annotations

import ctypes
import functools
from typing import TYPE_CHECKING, Any

from ..errors import BuildError, ParameterError

if TYPE_CHECKING:  # pragma: no cover
    from .instance import FMUInstance
    from .transfer import Float64Reader, Float64Writer

__all__ = ["Exchange", "NAME", "library", "status"]

#: The kernel: ``fmu_src/kernels/fmi_exchange.c``.
NAME = "fmi_exchange"
#: ``sa_exchange.failed`` codes of the kernel.
X_NONE, X_SET, X_STEP, X_GET, X_TERMINATE, X_VERSION = range(6)

_U = ctypes.POINTER(ctypes.c_uint32)
_D = ctypes.POINTER(ctypes.c_double)


class _Struct(ctypes.Structure):
    """``sa_exchange`` of the kernel (the function pointers as addresses)."""

    _fields_ = [("fmi_version", ctypes.c_int), ("failed", ctypes.c_int), ("status", ctypes.c_int),
                ("terminate", ctypes.c_int), ("instance", ctypes.c_void_p),
                ("set2", ctypes.c_void_p), ("step2", ctypes.c_void_p), ("get2", ctypes.c_void_p),
                ("set3", ctypes.c_void_p), ("step3", ctypes.c_void_p), ("get3", ctypes.c_void_p),
                ("vr_in", _U), ("nvr_in", ctypes.c_size_t), ("in_", _D), ("nval_in", ctypes.c_size_t),
                ("vr_out", _U), ("nvr_out", ctypes.c_size_t), ("out", _D), ("nval_out", ctypes.c_size_t)]


_status: dict[str, str] = {}


@functools.lru_cache(maxsize=1)
def library() -> Any:
    """``softarm_exchange`` of the loaded kernel (built if needed), or ``None`` (see :func:`status`)."""
    from ..kernel_build import build
    from ..resources import fmi_headers_dir

    try:
        path = build(NAME, include_dirs=[fmi_headers_dir()])
        fn = ctypes.CDLL(str(path)).softarm_exchange
    except (BuildError, OSError, AttributeError) as exc:
        _status["reason"] = f"{type(exc).__name__}: {exc}"
        return None
    fn.restype = ctypes.c_int
    fn.argtypes = [ctypes.POINTER(_Struct), ctypes.c_double, ctypes.c_double]
    _status["reason"] = f"loaded {path}"
    return fn


def status() -> str:
    """``"loaded <path>"``, or why the kernel is not available (the Python calls are made then)."""
    library()
    return _status.get("reason", "not loaded")


def _address(fn: Any) -> int:
    return int(ctypes.cast(fn, ctypes.c_void_p).value or 0)


class Exchange:
    """``writer.write()``, ``inst.do_step(t, h)``, ``reader.read()`` as one call, :attr:`step`.

    Parameters
    ----------
    inst : FMUInstance
        The instance (Step Mode: initialised).
    writer : Float64Writer
        Its inputs: the values in ``writer.values`` when called are set before the step.
    reader : Float64Reader
        Its outputs: ``reader.values`` holds them after the step.
    kernel : bool
        ``False``: always the Python calls (the compiled kernel is used where it loads).

    ``exchange.step(t, h)`` raises the :class:`~softarm_fmu.errors.FMUError` of the
    first call that fails (the later ones are not made), as the Python calls would.
    """

    def __init__(self, inst: "FMUInstance", writer: "Float64Writer", reader: "Float64Reader",
                 kernel: bool = True) -> None:
        if writer.inst is not inst or reader.inst is not inst:
            raise ParameterError(f"the writer and the reader of an exchange must belong to its instance "
                                 f"{inst.fmu.path.name!r}")
        self.inst, self.writer, self.reader = inst, writer, reader
        fn = library() if kernel else None
        self.compiled = fn is not None
        self._fn = fn
        #: ``step(t, h)``: set the writer's values, step from ``t`` by ``h``, read the reader's values.
        self.step = self._compiled if fn is not None else self._python
        if fn is None:
            return
        x = _Struct()
        v = inst.fmi_version
        x.fmi_version = v
        comp = inst.component
        x.instance = comp.value if isinstance(comp, ctypes.c_void_p) else comp
        addrs = (_address(inst._set), _address(inst._step), _address(inst._get))
        if v == 2:
            x.set2, x.step2, x.get2 = addrs
        else:
            x.set3, x.step3, x.get3 = addrs
        x.vr_in, x.nvr_in, x.nval_in = ctypes.cast(writer._vrs, _U), writer._nvr, writer._nval
        x.in_ = ctypes.cast(writer._buf, _D)
        x.vr_out, x.nvr_out, x.nval_out = ctypes.cast(reader._vrs, _U), reader._nvr, reader._nval
        x.out = ctypes.cast(reader._buf, _D)
        self._x = x
        self._ref = ctypes.byref(x)

    def _python(self, t: float, h: float) -> None:
        self.writer.write()
        self.inst.do_step(t, h)
        self.reader.read()

    def _compiled(self, t: float, h: float) -> None:
        if self._fn(self._ref, t, h):
            self._raise(t, h)

    def _raise(self, t: float, h: float) -> None:
        x, inst = self._x, self.inst
        if x.failed == X_SET:
            raise self.writer.error(inst.set_name, x.status)
        if x.failed in (X_STEP, X_TERMINATE):
            raise inst.step_error(t, h, x.status, x.failed == X_TERMINATE)
        if x.failed == X_GET:
            raise self.reader.error(inst.get_name, x.status)
        raise RuntimeError(f"the exchange kernel has no functions of FMI {x.fmi_version}")  # pragma: no cover
