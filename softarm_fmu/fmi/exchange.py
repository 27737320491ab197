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

from ..errors import ParameterError

if TYPE_CHECKING:  # pragma: no cover
    from .instance import FMUInstance
    from .transfer import Float64Reader, Float64Writer

__all__ = ["Exchange", "NAME", "PairLoop", "library", "status"]

#: The kernel: ``fmu_src/kernels/fmi_exchange.c``.
NAME = "fmi_exchange"
#: ``sa_exchange.failed`` codes of the kernel.
X_NONE, X_SET, X_STEP, X_GET, X_TERMINATE, X_VERSION = range(6)

_U = ctypes.POINTER(ctypes.c_uint32)
_D = ctypes.POINTER(ctypes.c_double)


class _Struct(ctypes.Structure):
    """``sa_exchange`` of the kernel (the function pointers as addresses)."""

    _fields_ = [("fmi_version", ctypes.c_int), ("failed", ctypes.c_int), ("status", ctypes.c_int),
                ("instance", ctypes.c_void_p),
                ("set2", ctypes.c_void_p), ("step2", ctypes.c_void_p), ("get2", ctypes.c_void_p),
                ("set3", ctypes.c_void_p), ("step3", ctypes.c_void_p), ("get3", ctypes.c_void_p),
                ("vr_in", _U), ("nvr_in", ctypes.c_size_t), ("in_", _D), ("nval_in", ctypes.c_size_t),
                ("vr_out", _U), ("nvr_out", ctypes.c_size_t), ("out", _D), ("nval_out", ctypes.c_size_t)]


_I = ctypes.POINTER(ctypes.c_int)
_Z = ctypes.POINTER(ctypes.c_size_t)


class _PairStruct(ctypes.Structure):
    """``sa_pair`` of the kernel."""

    _fields_ = [("plant", ctypes.POINTER(_Struct)), ("ctrl", ctypes.POINTER(_Struct)),
                ("geti2", ctypes.c_void_p), ("getb2", ctypes.c_void_p), ("geti3", ctypes.c_void_p),
                ("getb3", ctypes.c_void_p), ("vr_int", _U), ("n_int", ctypes.c_size_t), ("vr_bool", _U),
                ("n_bool", ctypes.c_size_t), ("ctrl_from_plant", _Z), ("plant_from_ctrl", _Z),
                ("rec_plant", _D), ("rec_ctrl", _D), ("rec_flags", _I), ("n_steps", ctypes.c_long),
                ("stop_flag", ctypes.c_long), ("hold", ctypes.c_long), ("dt", ctypes.c_double),
                ("k", ctypes.c_long), ("done_at", ctypes.c_long), ("finished", ctypes.c_int),
                ("failed", ctypes.c_int), ("status", ctypes.c_int)]


#: ``sa_pair.failed`` codes of the kernel.
P_NONE, P_CTRL, P_INT, P_BOOL, P_NONFINITE, P_PLANT, P_SETUP = range(7)
#: Most Int32 + Boolean outputs of the controller :class:`PairLoop` records per step.
MAX_FLAGS = 64

_status: dict[str, str] = {}


@functools.lru_cache(maxsize=1)
def library() -> Any:
    """The loaded kernel (built if needed: ``softarm_exchange``, ``softarm_pair_run``), or ``None``
    (see :func:`status`)."""
    from ..kernel_build import load
    from ..resources import fmi_headers_dir

    lib, _status["reason"] = load(NAME, ("softarm_exchange", "softarm_pair_run"), include_dirs=[fmi_headers_dir()])
    if lib is None:
        return None
    ex, pair = lib.softarm_exchange, lib.softarm_pair_run
    ex.restype = ctypes.c_int
    ex.argtypes = [ctypes.POINTER(_Struct), ctypes.c_double, ctypes.c_double]
    pair.restype = ctypes.c_int
    pair.argtypes = [ctypes.POINTER(_PairStruct), ctypes.c_long]
    return lib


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
        lib = library() if kernel else None
        fn = None if lib is None else lib.softarm_exchange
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
            raise inst.step_error(t, h, x.status)
        if x.failed == X_GET:
            raise self.reader.error(inst.get_name, x.status)
        raise RuntimeError(f"the exchange kernel has no functions of FMI {x.fmi_version}")  # pragma: no cover


class PairLoop:
    """A plant and a controller instance stepped together from C, ``n_steps`` steps of ``dt``.

    Per step ``k`` (``t_k = k dt``): the controller's inputs are set from the plant's outputs
    at ``t_k`` (``ctrl_from_plant``: for each value of ``ctrl.writer``, its index in
    ``plant.reader.values``), the controller exchanges (set, doStep, get), its Int32 and
    Boolean outputs are read, the plant's inputs are set from the controller's outputs
    (``plant_from_ctrl``, indices into ``ctrl.reader.values``; they must be finite) and the
    plant exchanges.  That is the Python master's order for a controller that is an FMU.
    Recorded: :attr:`plant_rows` ``[k]`` the plant's outputs at ``t_k`` (row 0: the values in
    ``plant.reader`` when made), :attr:`ctrl_rows` ``[k]`` the controller's Float64 outputs
    after its step at ``t_k``, :attr:`flag_rows` ``[k]`` its Int32 outputs then its Booleans
    (0/1).  ``stop_flag`` (an index into a flags row, or ``None``) ends the loop ``hold``
    steps after the step it is first true.

    Parameters
    ----------
    plant, ctrl : Exchange
        Compiled exchanges (:attr:`Exchange.compiled`) of instances of one FMI version.
    ctrl_from_plant, plant_from_ctrl : sequence of int
    int_refs, bool_refs : sequence of VarRef
        The controller's Int32 / Boolean outputs recorded each step (their getters' errors
        name them as :mod:`softarm_fmu.sim.pair`'s getters do).
    n_steps : int
    dt : float
    stop_flag : int or None
    hold : int

    Raises
    ------
    ParameterError
        An exchange that is not compiled, instances of two FMI versions, an index out of range,
        more than :data:`MAX_FLAGS` flags.
    """

    def __init__(self, plant: Exchange, ctrl: Exchange, ctrl_from_plant: Any, plant_from_ctrl: Any,
                 int_refs: Any, bool_refs: Any, n_steps: int, dt: float, stop_flag: int | None, hold: int) -> None:
        import numpy as np

        lib = library()
        if lib is None or not (plant.compiled and ctrl.compiled):
            raise ParameterError(f"the compiled pair loop needs the exchange kernel ({status()}) and "
                                 "two compiled exchanges")
        if plant.inst.fmi_version != ctrl.inst.fmi_version:
            raise ParameterError(f"the pair loop steps instances of one FMI version, got FMI "
                                 f"{plant.inst.fmi_version}.0 and {ctrl.inst.fmi_version}.0")
        self.plant, self.ctrl, self.n_steps, self.dt = plant, ctrl, int(n_steps), float(dt)
        n_in_c, n_out_p = ctrl.writer._nval, plant.reader._nval
        n_in_p, n_out_c = plant.writer._nval, ctrl.reader._nval
        self._cfp = np.ascontiguousarray(ctrl_from_plant, dtype=np.uintp)
        self._pfc = np.ascontiguousarray(plant_from_ctrl, dtype=np.uintp)
        if (self._cfp.shape != (n_in_c,) or self._pfc.shape != (n_in_p,)
                or (n_in_c and self._cfp.max() >= n_out_p) or (n_in_p and self._pfc.max() >= n_out_c)):
            raise ParameterError(f"pair loop maps: {n_in_c} indices below {n_out_p} and {n_in_p} below {n_out_c} "
                                 f"expected, got {self._cfp.tolist()} and {self._pfc.tolist()}")
        self.int_refs, self.bool_refs = list(int_refs), list(bool_refs)
        n_int = sum(r.size for r in self.int_refs)
        n_bool = sum(r.size for r in self.bool_refs)
        if n_int + n_bool > MAX_FLAGS:
            raise ParameterError(f"the pair loop records at most {MAX_FLAGS} Int32 and Boolean values, "
                                 f"got {n_int + n_bool}")
        n = self.n_steps
        self.plant_rows = np.full((n + 1, n_out_p), np.nan)
        self.plant_rows[0] = plant.reader.values
        self.ctrl_rows = np.full((max(n, 1), n_out_c), np.nan)
        self.flag_rows = np.zeros((max(n, 1), max(n_int + n_bool, 1)), dtype=np.intc)
        self._vr_int = (ctypes.c_uint32 * max(n_int, 1))(*[v for r in self.int_refs for v in r.vrs])
        self._vr_bool = (ctypes.c_uint32 * max(n_bool, 1))(*[v for r in self.bool_refs for v in r.vrs])
        x = _PairStruct()
        x.plant, x.ctrl = ctypes.pointer(plant._x), ctypes.pointer(ctrl._x)
        f = ctrl.inst._f
        if ctrl.inst.fmi_version == 2:
            self._getters = ("fmi2GetInteger", "fmi2GetBoolean")
            x.geti2, x.getb2 = (_address(f[n]) for n in self._getters)
        else:
            self._getters = ("fmi3GetInt32", "fmi3GetBoolean")
            x.geti3, x.getb3 = (_address(f[n]) for n in self._getters)
        x.vr_int, x.n_int = ctypes.cast(self._vr_int, _U), n_int
        x.vr_bool, x.n_bool = ctypes.cast(self._vr_bool, _U), n_bool
        x.ctrl_from_plant = self._cfp.ctypes.data_as(_Z)
        x.plant_from_ctrl = self._pfc.ctypes.data_as(_Z)
        x.rec_plant = self.plant_rows.ctypes.data_as(_D)
        x.rec_ctrl = self.ctrl_rows.ctypes.data_as(_D)
        x.rec_flags = self.flag_rows.ctypes.data_as(_I)
        x.n_steps, x.hold, x.dt = n, int(hold), self.dt
        x.stop_flag = -1 if stop_flag is None else int(stop_flag)
        x.k, x.done_at, x.finished = 0, -1, 1 if n == 0 else 0
        self._x, self._ref, self._fn = x, ctypes.byref(x), lib.softarm_pair_run
        #: The code of the last :meth:`run` (``P_*``).
        self.last = P_NONE

    @property
    def ctrl_step_made(self) -> bool:
        """The last :meth:`run` ended at step :attr:`k` after the controller's step and flags
        (the plant's inputs were not finite, or a plant call failed)."""
        return self.last in (P_NONFINITE, P_PLANT)

    @property
    def k(self) -> int:
        """The next step (after a failure: the step that failed)."""
        return int(self._x.k)

    @property
    def finished(self) -> bool:
        """The loop is over: all steps made, or ``hold`` steps after the stop flag."""
        return bool(self._x.finished)

    @property
    def done_at(self) -> int | None:
        """The step the stop flag was first true, or ``None``."""
        return None if self._x.done_at < 0 else int(self._x.done_at)

    def run(self, k_end: int) -> int:
        """Make the steps up to ``k_end`` (exclusive; fewer if the loop finishes).

        Returns
        -------
        int
            :data:`P_NONE`, or :data:`P_NONFINITE` when the plant's inputs at step :attr:`k`
            were not finite (nothing of that step was sent to the plant).

        Raises
        ------
        FMUError
            A call of step :attr:`k` failed: the error of that call, as from Python.
        """
        rc = self._fn(self._ref, int(k_end))
        self.last = rc
        if rc in (P_NONE, P_NONFINITE):
            return rc
        t = self.k * self.dt
        if rc == P_CTRL:
            self.ctrl._raise(t, self.dt)
        if rc == P_PLANT:
            self.plant._raise(t, self.dt)
        if rc in (P_INT, P_BOOL):
            refs = self.int_refs if rc == P_INT else self.bool_refs
            raise self.ctrl.inst.call_error(self._getters[rc - P_INT], refs, self._x.status)
        raise RuntimeError(f"the pair loop kernel refused its set-up (code {rc})")  # pragma: no cover
