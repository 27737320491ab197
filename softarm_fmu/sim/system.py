"""The master for systems: N FMUs and Python components, connected by name.

A :class:`System` lists its components in order (the order is the Gauss-Seidel order)
and its connections, element-wise where needed (``plant.q_cmd[6]``: element 6, 1-based;
an FMI 2.0 structured name ``q[3]`` and element 3 of an FMI 3.0 array ``q`` are the
same connector).  One run is::

    load every FMU; check every connection between FMUs (names, shapes, types,
        causalities, units) -> one SystemDefinitionError naming both ends
    instantiate; set parameters and start values:
        a parameter or an input: set;
        an output / local with initial = "exact" or "approx": set;
        any other output (initial = "calculated", e.g. a plant exported without a start
        for its state): its declared set-point (``setpoints = {"q": "q_cmd"}``) is set
        to the requested value instead and, after initialisation, the state is checked
        (a clear error when it is not the requested start)
    enter initialisation; propagate FMU -> FMU connections in the declared order;
        exit initialisation
    build the Python components (from the plant's parameters, see PythonComponent);
        check their connections
    loop k = 0 .. n-1 at t_k = k dt:
        gauss-seidel: for each component in order: set its inputs from the latest
                      outputs, step it, read its outputs
        jacobi:       every component's inputs from the outputs at t_k, then step all
    terminate; free

The recording is the one of :mod:`softarm_fmu.sim.cosim` (:class:`~.cosim.Recording`):
the ``primary`` component's outputs under their own names (``q``, ``x_tip`` ...), its
input ``q_cmd`` as sent, the telemetry of the component named ``monitor`` (a Python
controller's declared channels, or the FMU outputs it maps), and any further recorded
output as ``component.variable``.  With the Python navigation controller and the SoftArm
FMU (:func:`closed_loop`) the run is the one of :func:`softarm_fmu.sim.cosim.simulate`,
bit for bit (``tests/test_system.py``).

A Python component wraps a :class:`~.cosim.ControllerLike`: its inputs are the
controller's declared ``inputs``, its one output ``q_cmd`` (the set-point the last
``step`` returned, held over the step); ``done`` and ``goals_reached_at`` are read as
declared (no probing).  An FMU controller gives the same through named outputs
(``done``: Boolean, ``goal_times``: Float64 with -1 for not reached, ``n_goals``: the
parameter saying how many are used).
"""
from __future__ import annotations

import ctypes
import math
import numbers
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..controller.core import PlantInfo
from ..errors import FMUError, ParameterError, RunIncomplete, RunInterrupted, SoftArmError, VariableError
from ..fmi import FMUFile, FMUInstance, load_fmu, parse_element_name
from ..fmi.names import ERROR_STATUS, element_of
from ..fmi.params import assign_elements
from ..telemetry import Channel
from .cosim import MAX_RECORD_BYTES, PLANT_PARAMETERS, RECORDED, ControllerLike, CosimResult, Recording, \
    run_steps

__all__ = ["SystemDefinitionError", "StartValueError", "FMUComponent", "PythonComponent", "Connection",
           "connect", "System", "simulate_system", "closed_loop", "nav_loop", "plant_values", "ALGORITHMS"]

#: Co-simulation algorithms (SSP 1.0 leaves the master algorithm to the tool).
ALGORITHMS = ("gauss-seidel", "jacobi")


class SystemDefinitionError(SoftArmError, ValueError):
    """A system that cannot run as declared (a connection, a component, a start value)."""


class StartValueError(SystemDefinitionError):
    """A start value the master cannot impose on an FMU."""


# --------------------------------------------------------------------------- declaration
@dataclass(frozen=True)
class FMUComponent:
    """An FMU in a system.

    Attributes
    ----------
    name : str
        The component's name in the system (``plant``, ``controller``, ``supply``).
    fmu : path or FMUFile
    parameters : mapping
        Parameter values by name (``tau``, ``tau[6]``; Float64, Int32 or Boolean).
    starts : mapping
        Start values of inputs and states (``q``, ``q_cmd``), see the module docstring.
    setpoints : mapping
        State output -> the input that drives it (``{"q": "q_cmd"}``): used to impose a
        start on a state the FMU declares ``initial="calculated"``.
    record : mapping
        Recording channel -> output variable of this component.
    done, goal_times, n_goals : str or None
        A controller FMU's Boolean output "all goals reached", its Float64 output of the
        time each goal was reached (-1: not yet) and the Int32 parameter with the number
        of goals used.
    """

    name: str
    fmu: str | Path | FMUFile
    parameters: Mapping[str, Any] = field(default_factory=dict)
    starts: Mapping[str, Any] = field(default_factory=dict)
    setpoints: Mapping[str, str] = field(default_factory=dict)
    record: Mapping[str, str] = field(default_factory=dict)
    done: str | None = None
    goal_times: str | None = None
    n_goals: str | None = None


@dataclass(frozen=True)
class PythonComponent:
    """A Python controller (:class:`~.cosim.ControllerLike`) in a system.

    Attributes
    ----------
    name : str
    factory : callable
        ``factory(PlantInfo) -> ControllerLike``, called after initialisation with the
        parameters of the component ``plant`` (so plant parameter overrides are seen).
    plant : str
        The FMU component whose parameters ``r, E, p0, l0, q_min, q_max`` the controller gets.
    output : str
        Name of its output (the set-point ``step`` returns), 6 elements.
    """

    name: str
    factory: Callable[[PlantInfo], ControllerLike]
    plant: str = "plant"
    output: str = "q_cmd"


@dataclass(frozen=True)
class Connection:
    """``start_element.start_connector -> end_element.end_connector`` (connectors may be elements: ``q[3]``)."""

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str

    def __str__(self) -> str:
        return f"{self.start_element}.{self.start_connector} -> {self.end_element}.{self.end_connector}"


def connect(start: str, end: str) -> Connection:
    """``connect("controller.q_cmd", "plant.q_cmd[6]")``: split each end at its first dot."""
    parts = []
    for s in (start, end):
        el, dot, conn = str(s).partition(".")
        if not dot or not el or not conn:
            raise SystemDefinitionError(f"connection end {s!r} is not COMPONENT.VARIABLE")
        parts += [el, conn]
    return Connection(*parts)


@dataclass(frozen=True)
class System:
    """A system of components: the declared order is the Gauss-Seidel order.

    ``primary`` is the plant whose outputs the recording holds under their own names;
    ``monitor`` the controller whose ``done`` stops the run ``hold_s`` after it becomes
    true and whose telemetry is recorded.
    """

    name: str
    components: Sequence[FMUComponent | PythonComponent]
    connections: Sequence[Connection]
    dt: float
    duration: float
    algorithm: str = "gauss-seidel"
    primary: str = "plant"
    monitor: str | None = "controller"
    stop_when_done: bool = True
    hold_s: float = 0.5

    def component(self, name: str) -> FMUComponent | PythonComponent:
        for c in self.components:
            if c.name == name:
                return c
        raise SystemDefinitionError(f"system {self.name!r} has no component {name!r}; "
                                    f"components: {[c.name for c in self.components]}")


# --------------------------------------------------------------------------- ports of an FMU
_DEFAULT_INITIAL = {"parameter": "exact", "calculatedParameter": "calculated", "input": None,
                    "output": "calculated", "local": "calculated", "independent": None}


@dataclass(frozen=True)
class _Port:
    """A connector resolved on an FMU: variable, selected flat elements, their units and initial."""

    var: Any  # VarRef
    flat: tuple[int, ...]
    shape: tuple[int, ...]
    units: tuple[str | None, ...]
    initial: str | None


def _scalar_variables(f: FMUFile, ref: Any) -> list[Any]:
    """The model description's variable of each element of ``ref`` (FMI 3.0: the array, repeated)."""
    by_name = f._by_name
    if f.fmi_version == 3 or not ref.shape:
        return [by_name[ref.name]] * ref.size
    out = []
    for k in range(ref.size):
        idx = np.unravel_index(k, ref.shape)
        out.append(by_name[f"{ref.name}[{','.join(str(int(i) + 1) for i in idx)}]"])
    return out


def _unit(sv: Any) -> str | None:
    u = getattr(sv, "unit", None)
    if u is None and getattr(sv, "declaredType", None) is not None:
        u = getattr(sv.declaredType, "unit", None)
    return str(u) if u else None


def resolve_port(f: FMUFile, connector: str, where: str) -> _Port:
    """Resolve ``q``, ``q[3]`` or ``J[2,5]`` on the FMU ``f`` (``where`` names it in errors)."""
    try:
        base, idx = parse_element_name(connector)
    except ParameterError as exc:
        raise SystemDefinitionError(f"{where}: {exc}") from None
    try:
        ref = f.variable(base)
    except VariableError:
        names = sorted({(element_of(v.name) or (v.name,))[0] for v in f.model_description.modelVariables})
        raise SystemDefinitionError(f"{where}: {f.path.name!r} has no variable {base!r} (it has {names})") from None
    svs = _scalar_variables(f, ref)
    if idx is None:
        flat = tuple(range(ref.size))
        shape = ref.shape
    else:
        try:
            flat = (ref.flat_index(idx),)
        except ParameterError as exc:
            raise SystemDefinitionError(f"{where}: {exc}") from None
        shape = ()
    units = tuple(_unit(svs[k]) for k in flat)
    inits = {getattr(svs[k], "initial", None) for k in flat}
    initial = inits.pop() if len(inits) == 1 else None
    if initial is None:
        initial = _DEFAULT_INITIAL.get(ref.causality)
    return _Port(ref, flat, shape, units, initial)


def _check_pair(c: Connection, src: _Port | None, dst: _Port | None,
                src_shape: tuple[int, ...] | None = None) -> None:
    """Shape, type, causality and unit of one connection; one error naming both ends."""
    a, b = f"{c.start_element}.{c.start_connector}", f"{c.end_element}.{c.end_connector}"
    head = f"connection {a} -> {b}: "
    if src is not None:
        if src.var.causality != "output":
            raise SystemDefinitionError(head + f"{a} has causality {src.var.causality!r}; a connection starts at an output")
        if src.var.type != "Float64":
            raise SystemDefinitionError(head + f"{a} is {src.var.type}; only Float64 connections are supported")
    if dst is not None:
        if dst.var.causality != "input":
            raise SystemDefinitionError(head + f"{b} has causality {dst.var.causality!r}; a connection ends at an input")
        if dst.var.type != "Float64":
            raise SystemDefinitionError(head + f"{b} is {dst.var.type}; only Float64 connections are supported")
    sa = src.shape if src is not None else src_shape
    if dst is not None and sa is not None:
        na = int(np.prod(sa)) if sa else 1
        if na != len(dst.flat) or (sa and dst.shape and tuple(sa) != tuple(dst.shape)):
            raise SystemDefinitionError(head + f"{a} has shape {list(sa)} ({na} element(s)), "
                                        f"{b} has shape {list(dst.shape)} ({len(dst.flat)} element(s))")
    if src is not None and dst is not None:
        for k, (ua, ub) in enumerate(zip(src.units, dst.units)):
            if ua is not None and ub is not None and ua != ub:
                el = f" (element {k + 1})" if len(src.flat) > 1 else ""
                raise SystemDefinitionError(head + f"unit {ua!r} of {a} differs from unit {ub!r} of {b}{el}")


# --------------------------------------------------------------------------- other FMI types
def _typed_call(inst: FMUInstance, kind: str, get: bool, vrs: Sequence[int], values: np.ndarray | None,
                n: int) -> np.ndarray:
    """Get or set Int32 / Boolean values by value reference (FMI 2.0 Integer / Boolean)."""
    v3 = inst.fmi_version == 3
    ctype = {"Int32": ctypes.c_int32, "Boolean": ctypes.c_bool if v3 else ctypes.c_int}[kind]
    fname = (f"fmi3{'Get' if get else 'Set'}{kind}" if v3 else
             f"fmi2{'Get' if get else 'Set'}{'Integer' if kind == 'Int32' else 'Boolean'}")
    vr = (ctypes.c_uint32 * len(vrs))(*vrs)
    buf = (ctype * max(n, 1))()
    if not get:
        for i, x in enumerate(np.asarray(values).reshape(-1)):
            buf[i] = ctype(bool(x)) if kind == "Boolean" else ctype(int(x))
    fn = inst._f[fname]
    st = fn(inst.component, vr, len(vrs), buf, n) if v3 else fn(inst.component, vr, len(vrs), buf)
    if st >= ERROR_STATUS:
        raise inst._error(fname, st)
    return np.array([buf[i] for i in range(n)], dtype=float)


def _set_values(inst: FMUInstance, ref: Any, values: np.ndarray) -> None:
    if ref.type == "Float64":
        inst.set_float64(ref.name, values)
    elif ref.type in ("Int32", "Boolean"):
        _typed_call(inst, ref.type, False, ref.vrs, values, ref.size)
    else:
        raise SystemDefinitionError(f"cannot set {ref.name!r} of {inst.fmu.path.name!r}: type {ref.type}")


def _get_values(inst: FMUInstance, ref: Any) -> np.ndarray:
    if ref.type == "Float64":
        return inst.get_float64(ref.name).reshape(-1)
    return _typed_call(inst, ref.type, True, ref.vrs, None, ref.size)


# --------------------------------------------------------------------------- runtime
class _FMURun:
    """One FMU component while the system runs: instance, one reader, one writer."""

    def __init__(self, comp: FMUComponent, f: FMUFile, stop: float) -> None:
        self.comp, self.f, self.name = comp, f, comp.name
        self.inst: FMUInstance | None = None
        self.stop = stop
        self.in_names: list[str] = []       # input variables written (whole), in writer order
        self.out_names: list[str] = []      # output variables read (whole), in reader order
        self.raw: list[tuple[_Port, str | None, np.ndarray, Any]] = []  # dst port, src variable, src elements, src run
        self.gathers: list[tuple[Any, Any, Any]] = []  # writer index, src run, src cache index
        self.checks: list[tuple[str, np.ndarray, str]] = []  # (state, wanted, via set-point)

    def use_output(self, name: str) -> None:
        if name not in self.out_names:
            self.out_names.append(name)

    def use_input(self, name: str) -> None:
        if name not in self.in_names:
            self.in_names.append(name)

    # ---- set-up
    def instantiate(self) -> None:
        self.inst = self.f.instantiate(self.name)

    def _value(self, ref: Any, key: str, value: Any, what: str, cur: np.ndarray | None = None) -> np.ndarray:
        """Whole-variable values of ``ref`` after the assignment ``key = value`` (onto ``cur``)."""
        _, idx = parse_element_name(key)
        return assign_elements(ref, idx, value, cur, f"{what} {self.name}.{key}", SystemDefinitionError)

    def apply_parameters_and_starts(self) -> None:
        """Parameters, then start values (see the module docstring), before initialisation."""
        assert self.inst is not None
        merged: dict[str, tuple[Any, np.ndarray]] = {}
        for key, value in self.comp.parameters.items():
            ref = resolve_port(self.f, key, f"parameter {self.name}.{key}").var
            if ref.causality != "parameter":
                raise SystemDefinitionError(f"parameter {self.name}.{key}: {ref.name!r} of {self.f.path.name!r} has "
                                            f"causality {ref.causality!r}, not 'parameter'")
            prev = merged.get(ref.name)
            merged[ref.name] = (ref, self._value(ref, key, value, "parameter", None if prev is None else prev[1]))
        for name, (ref, vals) in merged.items():
            if np.any(np.isnan(vals)):
                raise SystemDefinitionError(f"parameter {self.name}.{name} of {self.f.path.name!r} has no start value "
                                            "for every element; set it whole")
            _set_values(self.inst, ref, vals)
        for key, value in self.comp.starts.items():
            where = f"start {self.name}.{key}"
            port = resolve_port(self.f, key, where)
            ref = port.var
            vals = self._value(ref, key, value, "start")
            if np.any(np.isnan(vals)):
                raise StartValueError(f"{where}: {ref.name!r} of {self.f.path.name!r} has no start value for every "
                                      "element; give it whole")
            if ref.causality in ("parameter", "input") or port.initial in ("exact", "approx"):
                _set_values(self.inst, ref, vals)
                continue
            via = self.comp.setpoints.get(ref.name)
            if via is None:
                raise StartValueError(
                    f"{where}: cannot impose a start on {ref.name!r} of {self.f.path.name!r}: it is an {ref.causality} "
                    f"declared initial={port.initial!r} (only 'exact' or 'approx' starts can be set) and no set-point "
                    f"is declared for it (setpoints = {{{ref.name!r}: INPUT}})")
            vref = resolve_port(self.f, via, f"set-point {self.name}.{via} of {ref.name!r}").var
            if vref.causality != "input" or vref.size != ref.size:
                raise StartValueError(f"{where}: the set-point {via!r} of {ref.name!r} is not an input of "
                                      f"{ref.size} elements in {self.f.path.name!r}")
            if via not in self.comp.starts:
                _set_values(self.inst, vref, vals)
            self.checks.append((ref.name, vals.copy(), via))

    def check_states(self) -> None:
        """After initialisation: each start imposed through a set-point is the state now."""
        assert self.inst is not None
        for name, want, via in self.checks:
            got = self.inst.get_float64(name).reshape(-1)
            tol = 1e-9 * (1.0 + np.abs(want))
            if not np.all(np.abs(got - want) <= tol):
                j = int(np.argmax(np.abs(got - want) - tol))
                raise StartValueError(
                    f"start {self.name}.{name}: {self.f.path.name!r} declares {name!r} without an exact/approx start, "
                    f"so its set-point {via!r} was set to {list(map(float, want))} before initialisation; after "
                    f"initialisation {name} = {list(map(float, got))} ({name}[{j + 1}] = {float(got[j])!r}, wanted "
                    f"{float(want[j])!r}): the start cannot be imposed on this FMU")

    def bind(self) -> None:
        assert self.inst is not None
        self.reader = self.inst.reader(self.out_names) if self.out_names else None
        self.writer = self.inst.writer(self.in_names) if self.in_names else None
        self.cache = self.reader.values if self.reader is not None else np.zeros(0)
        self.offsets: dict[str, int] = {}
        off = 0
        for n in self.out_names:
            self.offsets[n] = off
            off += self.f.variable(n).size
        self.in_offsets: dict[str, int] = {}
        off = 0
        for n in self.in_names:
            self.in_offsets[n] = off
            off += self.f.variable(n).size
        if self.writer is not None:  # start from the values the inputs have (unfed elements keep them)
            for n in self.in_names:
                o = self.in_offsets[n]
                self.writer.values[o:o + self.f.variable(n).size] = self.inst.get_float64(n).reshape(-1)
        self.do_step = self.inst.do_step
        self._read = self.reader.read if self.reader is not None else (lambda: None)
        self._write = self.writer.write if self.writer is not None else (lambda: None)

    def link(self) -> None:
        """Once every run is bound: (writer index, source run, source cache index) per connection."""
        out = []
        for dp, src_name, src_flat, s in self.raw:
            dst = _index(self.in_offsets[dp.var.name] + np.asarray(dp.flat))
            src = _index((s.offsets[src_name] if src_name is not None else 0) + np.asarray(src_flat))
            out.append((dst, s, src))
        self.gathers = out

    # ---- loop
    def pull(self) -> None:
        if self.writer is None:
            return
        w = self.writer.values
        for dst, run, src in self.gathers:
            c = run.cache
            if c is not None:  # a Python component has no output before its first step
                w[dst] = c[src]
        self._write()

    def push(self) -> None:
        self._read()

    def step(self, t: float, h: float) -> None:
        self.do_step(t, h)


class _PyRun:
    """A Python controller while the system runs."""

    def __init__(self, comp: PythonComponent) -> None:
        self.comp, self.name = comp, comp.name
        self.ctrl: Any = None
        self.cache: np.ndarray | None = None      # the output, 6 values (None before the first step)
        self.sources: dict[str, tuple[Any, np.ndarray, tuple[int, ...]]] = {}  # input -> (run, src idx, shape)
        self.args: list[Any] = []

    def out_shape(self) -> tuple[int, ...]:
        return (6,)

    def pull(self) -> None:
        args = []
        for name in self.ctrl.inputs:
            run, idx, shape = self.sources[name]
            v = run.cache[idx]
            args.append(np.float64(v[0]) if not shape else v.reshape(shape).copy())
        self.args = args

    def step(self, t: float, h: float) -> None:
        u = np.asarray(self.ctrl.step(*self.args), dtype=float).reshape(-1)
        if u.shape != (6,):
            raise ParameterError(f"the controller {self.name!r} returned {u.size} set-points, expected 6")
        if not np.all(np.isfinite(u)):
            j = int(np.flatnonzero(~np.isfinite(u))[0])
            exc = ParameterError(f"the controller produced a non-finite set-point {self.comp.output}[{j + 1}] = {u[j]} "
                                 f"at t = {t:.6g} s; check the gains and plant parameters")
            exc.nonfinite_setpoint = True  # type: ignore[attr-defined]
            raise exc
        self.next = u

    def push(self) -> None:
        self.cache = self.next


def _check_number(name: str, x: Any, positive: bool) -> float:
    if not (isinstance(x, numbers.Real) and math.isfinite(x) and (x > 0 if positive else x >= 0)):
        raise ParameterError(f"{name} = {x!r} must be a {'positive' if positive else 'non-negative'} finite number")
    return float(x)


def _plant_info(run: _FMURun) -> PlantInfo:
    g = run.inst.get_float64  # type: ignore[union-attr]
    return PlantInfo(r=float(g("r")), E=float(g("E")), p0=float(g("p0")), l0=float(g("l0")),
                     q_min=g("q_min").reshape(6), q_max=g("q_max").reshape(6))


def simulate_system(system: System, *, progress: bool = False,
                    max_record_bytes: int = MAX_RECORD_BYTES) -> CosimResult:
    """Run ``system``; the :class:`~.cosim.CosimResult` of its primary component.

    Raises
    ------
    SystemDefinitionError
        A connection, component or start value that cannot work (before any step).
    RunIncomplete
        The run ended early (``partial``: the recorded part; ``__cause__``: the error).
    ParameterError, FMUError
        Bad ``dt`` / ``duration``; an FMU that cannot be used.
    """
    dt = _check_number("dt", system.dt, True)
    duration = _check_number("duration", system.duration, False)
    hold_s = _check_number("hold_s", system.hold_s, False)
    if system.algorithm not in ALGORITHMS:
        raise SystemDefinitionError(f"algorithm {system.algorithm!r} is not one of {list(ALGORITHMS)}")
    names = [c.name for c in system.components]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise SystemDefinitionError(f"system {system.name!r}: component name(s) {dup} used twice")
    n_steps = int(round(duration / dt))
    runs: dict[str, _FMURun | _PyRun] = {}
    for c in system.components:
        if isinstance(c, FMUComponent):
            f = c.fmu if isinstance(c.fmu, FMUFile) else load_fmu(c.fmu)
            runs[c.name] = _FMURun(c, f, n_steps * dt)
        elif isinstance(c, PythonComponent):
            runs[c.name] = _PyRun(c)
        else:
            raise SystemDefinitionError(f"component {c!r} is neither an FMUComponent nor a PythonComponent")
    primary = runs.get(system.primary)
    if not isinstance(primary, _FMURun):
        raise SystemDefinitionError(f"system {system.name!r}: the primary component {system.primary!r} must be an FMU "
                                    f"component (components: {names})")
    monitor = runs.get(system.monitor) if system.monitor else None
    if system.monitor and monitor is None:
        raise SystemDefinitionError(f"system {system.name!r}: no monitor component {system.monitor!r} (components: {names})")

    # ---- connections between FMUs (and the FMU ends of those to Python components)
    ends: dict[tuple[str, str, int], Connection] = {}
    py_in: list[tuple[Connection, _PyRun, Any, _Port]] = []
    for c in system.connections:
        for el in (c.start_element, c.end_element):
            if el not in runs:
                raise SystemDefinitionError(f"connection {c}: no component {el!r} (components: {names})")
        s, d = runs[c.start_element], runs[c.end_element]
        sp = resolve_port(s.f, c.start_connector, f"connection {c}") if isinstance(s, _FMURun) else None
        dp = resolve_port(d.f, c.end_connector, f"connection {c}") if isinstance(d, _FMURun) else None
        if isinstance(s, _PyRun):
            if c.start_connector.split("[")[0] != s.comp.output:
                raise SystemDefinitionError(f"connection {c}: the Python component {s.name!r} has one output, "
                                            f"{s.comp.output!r}")
            base, idx = parse_element_name(c.start_connector)
            if idx is not None and not (len(idx) == 1 and 1 <= idx[0] <= 6):
                raise SystemDefinitionError(f"connection {c}: {s.name}.{base} has 6 elements")
            src_flat = np.arange(6) if idx is None else np.array([idx[0] - 1])
            _check_pair(c, None, dp, (6,) if idx is None else ())
        else:
            src_flat = np.asarray(sp.flat)  # type: ignore[union-attr]
            _check_pair(c, sp, dp)
            s.use_output(sp.var.name)  # type: ignore[union-attr]
        if isinstance(d, _PyRun):
            if isinstance(s, _PyRun):
                raise SystemDefinitionError(f"connection {c}: two Python components cannot be connected")
            py_in.append((c, d, s, sp))  # type: ignore[arg-type]
            continue
        for k in dp.flat:  # type: ignore[union-attr]
            key = (d.name, dp.var.name, k)  # type: ignore[union-attr]
            if key in ends:
                raise SystemDefinitionError(f"connection {c}: {d.name}.{dp.var.name}[{k + 1}] is already the end "  # type: ignore[union-attr]
                                            f"of {ends[key]}")
            ends[key] = c
        d.use_input(dp.var.name)  # type: ignore[union-attr]
        d.raw.append((dp, None if isinstance(s, _PyRun) else sp.var.name, src_flat, s))  # type: ignore[union-attr]
    for c in system.components:
        if isinstance(c, FMUComponent):
            r = runs[c.name]
            for ch, var in c.record.items():
                resolve_port(r.f, var, f"recorded channel {ch!r} of {c.name}")  # type: ignore[union-attr]
                r.use_output(var)  # type: ignore[union-attr]
            if c.goal_times:
                r.use_output(c.goal_times)  # type: ignore[union-attr]
    for n in RECORDED:
        try:
            primary.f.variable(n)
        except VariableError:
            raise SystemDefinitionError(f"the primary component {primary.name!r} ({primary.f.path.name!r}) has no "
                                        f"output {n!r}; expected the SoftArm interface {list(RECORDED)}") from None
        primary.use_output(n)

    # ---- run
    result = CosimResult(rec=Recording.allocate(0, {}), dt=dt, steps=0, sim_time_s=0.0, wall_time_s=0.0,
                         fmi_version=primary.f.fmi_version, fmu_path=str(primary.f.path), plant=None)
    rec = result.rec
    fmus = [r for r in runs.values() if isinstance(r, _FMURun)]
    pys = [r for r in runs.values() if isinstance(r, _PyRun)]
    wall0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_steps, unit="step", desc=system.name, leave=False)
    try:
        for r in fmus:
            r.instantiate()
            r.apply_parameters_and_starts()
        for r in fmus:
            r.inst.enter_initialization(0.0, n_steps * dt)  # type: ignore[union-attr]
        for r in fmus:
            r.bind()
        for r in fmus:
            r.link()
        order = [runs[c.name] for c in system.components]
        for r in fmus:
            r.push()
        for r in fmus:  # initial values along the FMU -> FMU connections, in the declared order
            r.pull()
            r.push()
        for r in fmus:
            r.inst.exit_initialization()  # type: ignore[union-attr]
        for r in fmus:
            r.check_states()
        for r in fmus:
            r.push()
        plant_cache: dict[str, PlantInfo] = {}
        for p in pys:
            pl = runs.get(p.comp.plant)
            if not isinstance(pl, _FMURun):
                raise SystemDefinitionError(f"the Python component {p.name!r} takes its plant values from "
                                            f"{p.comp.plant!r}, which is not an FMU component of the system")
            if pl.name not in plant_cache:
                plant_cache[pl.name] = _plant_info(pl)
            p.ctrl = p.comp.factory(plant_cache[pl.name])
            _bind_python(p, py_in)
        result.plant = plant_cache.get(primary.name) or _plant_info(primary)
        rec = _allocate(system, primary, runs, monitor, n_steps, max_record_bytes, duration, dt)
        result.rec = rec
        _loop(system, order, primary, monitor, rec, result, n_steps, dt, hold_s, bar)
        for r in fmus:
            r.inst.terminate()  # type: ignore[union-attr]
    except BaseException as exc:
        result.error = f"{type(exc).__name__}: {exc}"
        _finish(result, rec, monitor, fmus, wall0)
        if isinstance(exc, KeyboardInterrupt):
            raise RunInterrupted(f"interrupted after {result.steps} steps", result) from exc
        if isinstance(exc, Exception) and rec.n > 0:
            raise RunIncomplete(f"the run ended after {result.steps} of {n_steps} steps: {result.error}", result) from exc
        raise
    finally:
        if bar is not None:
            bar.close()
    _finish(result, rec, monitor, fmus, wall0)
    return result


def _bind_python(p: _PyRun, py_in: list[tuple[Connection, _PyRun, Any, _Port]]) -> None:
    ctrl = p.ctrl
    declared = tuple(ctrl.inputs)
    for c, d, s, sp in py_in:
        if d is not p:
            continue
        base, idx = parse_element_name(c.end_connector)
        if base not in declared:
            raise SystemDefinitionError(f"connection {c}: the controller {p.name!r} reads {list(declared)}, not {base!r}")
        if idx is not None:
            raise SystemDefinitionError(f"connection {c}: a Python controller's input is connected whole")
        if base in p.sources:
            raise SystemDefinitionError(f"connection {c}: {p.name}.{base} is already connected")
        if sp.var.type != "Float64" or sp.var.causality != "output":
            raise SystemDefinitionError(f"connection {c}: {c.start_element}.{c.start_connector} is not a Float64 output")
        offs = s.offsets[sp.var.name]
        p.sources[base] = (s, _index(offs + np.asarray(sp.flat)), sp.shape)
    missing = [n for n in declared if n not in p.sources]
    if missing:
        raise SystemDefinitionError(f"the controller {p.name!r} reads {missing}, which no connection provides "
                                    f"(its inputs: {list(declared)})")


def _index(idx: np.ndarray) -> Any:
    """A slice for contiguous indices (a view, no copy), else the index array."""
    idx = np.asarray(idx, dtype=int)
    if idx.size and np.all(np.diff(idx) == 1):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


def _allocate(system: System, primary: _FMURun, runs: Mapping[str, Any], monitor: Any, n_steps: int,
              limit: int, duration: float, dt: float) -> Recording:
    shapes: dict[str, tuple[int, ...]] = {n: primary.f.variable(n).shape for n in RECORDED}
    shapes["q_cmd"] = (6,)
    tele: dict[str, Channel] = {}
    if isinstance(monitor, _PyRun):
        for n in monitor.ctrl.inputs:  # what the controller reads is recorded too (as the old master)
            if n not in shapes:
                run, idx, shp = monitor.sources[n]
                shapes[n] = shp
        tele = dict(monitor.ctrl.telemetry)
    for c in system.components:
        if isinstance(c, FMUComponent):
            r = runs[c.name]
            for ch, var in c.record.items():
                shapes[ch] = r.f.variable(parse_element_name(var)[0]).shape
    need = Recording.nbytes(n_steps + 1, {**shapes, **{k: ch.shape for k, ch in tele.items()}})
    if need > limit:
        raise ParameterError(f"duration / dt = {duration!r} / {dt!r} = {n_steps} steps would need "
                             f"{need / 2**20:.0f} MiB of recording, above the limit of {limit / 2**20:.0f} MiB")
    return Recording.allocate(n_steps + 1, shapes, tele)


def _loop(system: System, order: Sequence[Any], primary: _FMURun, monitor: Any, rec: Recording,
          result: CosimResult, n_steps: int, dt: float, hold_s: float, bar: Any) -> None:
    # sampling plan: (recording buffer, source cache, index array)
    plan: list[tuple[np.ndarray, Any, np.ndarray, tuple[int, ...]]] = []
    ch = rec.channels
    for n in RECORDED:
        plan.append((ch[n], primary, _index(primary.offsets[n] + np.arange(primary.f.variable(n).size)),
                     ch[n].shape[1:]))
    if isinstance(monitor, _PyRun):
        for n in monitor.ctrl.inputs:
            if n in RECORDED:
                continue
            run, idx, shp = monitor.sources[n]
            plan.append((ch[n], run, idx, shp))
    after: list[tuple[np.ndarray, Any, Any, tuple[int, ...]]] = []  # the monitor's, sampled after its step
    for c in system.components:
        if isinstance(c, FMUComponent):
            r = next(x for x in order if x.name == c.name)
            for chn, var in c.record.items():
                port = resolve_port(r.f, var, chn)
                (after if r is monitor else plan).append(
                    (ch[chn], r, _index(r.offsets[port.var.name] + np.asarray(port.flat)), ch[chn].shape[1:]))
    T = rec.t
    QC = ch["q_cmd"]
    qcmd_off = primary.in_offsets.get("q_cmd")
    tele_bufs: list[Any] = [ch[n] for n in monitor.ctrl.telemetry] if isinstance(monitor, _PyRun) else []
    tele_values = monitor.ctrl.telemetry_values if isinstance(monitor, _PyRun) else None
    done_fn = _done_reader(monitor)
    has_tele = bool(tele_bufs or after)  # the monitor FMU's channels are recorded with the telemetry
    hold_steps = int(round(hold_s / dt))
    gs = system.algorithm == "gauss-seidel"
    stop_when_done = system.stop_when_done

    def sample(k: int, t: float) -> None:
        T[k] = t
        for buf, run, idx, shp in plan:
            v = run.cache[idx]
            buf[k] = v.reshape(shp) if shp else v[0]
        rec.n = k + 1

    def record_telemetry(k: int) -> None:
        if tele_values is not None:
            for buf, v in zip(tele_bufs, tele_values()):
                if v is not None:
                    buf[k] = v
        for buf, run, idx, shp in after:
            v = run.cache[idx]
            buf[k] = v.reshape(shp) if shp else v[0]

    sample(0, 0.0)
    if isinstance(monitor, _PyRun):
        r0 = {n: rec.channels[n][0].copy() for n in ("q", "x_tip") if n in rec.channels}
        monitor.ctrl.reset(r0["q"], r0["x_tip"])

    def advance(k: int, t: float) -> None:
        if gs:
            for r in order:
                r.pull()
                if r is primary and qcmd_off is not None:
                    QC[k] = primary.writer.values[qcmd_off:qcmd_off + 6]
                r.step(t, dt)
                r.push()
                if r is monitor and has_tele:
                    record_telemetry(k)
        else:
            for r in order:
                r.pull()
            if qcmd_off is not None:
                QC[k] = primary.writer.values[qcmd_off:qcmd_off + 6]
            for r in order:
                r.step(t, dt)
            for r in order:
                r.push()
            if has_tele:
                record_telemetry(k)

    run_steps(n_steps, dt, sample, advance, record_telemetry if has_tele else None, result, bar,
              done_fn if stop_when_done else None, hold_steps)


def _done_reader(monitor: Any) -> Callable[[], bool]:
    if isinstance(monitor, _PyRun):
        return lambda: bool(monitor.ctrl.done)
    if isinstance(monitor, _FMURun) and monitor.comp.done:
        ref = monitor.f.variable(monitor.comp.done)
        return lambda: bool(_typed_call(monitor.inst, ref.type, True, ref.vrs, None, ref.size)[0]) \
            if ref.type != "Float64" else bool(monitor.inst.get_float64(ref.name).reshape(-1)[0])
    return lambda: False


def _finish(result: CosimResult, rec: Recording, monitor: Any, fmus: Sequence[_FMURun], wall0: float) -> None:
    if isinstance(monitor, _PyRun) and monitor.ctrl is not None:
        reached = monitor.ctrl.goals_reached_at
        result.goals_reached_at = list(reached) if reached is not None else None
        result.done = bool(monitor.ctrl.done)
    elif isinstance(monitor, _FMURun) and monitor.inst is not None and monitor.inst.component is not None:
        try:
            c = monitor.comp
            if c.goal_times:
                gt = monitor.inst.get_float64(c.goal_times).reshape(-1)
                n = gt.size
                if c.n_goals:
                    n = int(_get_values(monitor.inst, monitor.f.variable(c.n_goals))[0])
                result.goals_reached_at = [float(x) if x >= 0 else None for x in gt[:n]]
            result.done = _done_reader(monitor)()
        except (FMUError, SoftArmError):
            pass
    for r in fmus:
        if r.inst is not None:
            r.inst.free()
    result.wall_time_s = time.perf_counter() - wall0
    result.rec = rec.trimmed()
    result.steps = max(rec.n - 1, 0)
    result.sim_time_s = float(rec.t[rec.n - 1]) if rec.n else 0.0


# --------------------------------------------------------------------------- the closed loop
def closed_loop(scenario: Any, controller: str = "mfi", fmi: int | str = 2,
                params: Sequence[str] | Mapping[str, Any] | None = None, ideal: bool = False,
                fmu: str | Path | FMUFile | None = None, *, algorithm: str = "gauss-seidel",
                make_controller: Callable[[PlantInfo], Any] | None = None,
                stop_when_done: bool = True, avoidance: str = "tip") -> tuple[System, Any, Any]:
    """The scenario's closed loop as a :class:`System`: ``controller`` (Python) then ``plant`` (FMU).

    The same run as :func:`softarm_fmu.sim.run.execute` (same parameters; ``avoidance`` is
    the default controller's mode, ignored with ``make_controller``).  Returns
    ``(system, scenario, gains)``.
    """
    from .run import _default_controller_factory, resolve_inputs

    ri = resolve_inputs(scenario, params, fmu, fmi, ideal)
    sc, gains, f, plant_params = ri.scenario, ri.gains, ri.fmu, ri.plant_params
    q0 = [float(x) for x in np.asarray(sc.q_start, dtype=float).reshape(-1)]
    factory = make_controller or _default_controller_factory(controller, gains, sc, avoidance)
    comps = [
        PythonComponent("controller", factory),
        FMUComponent("plant", f, parameters=plant_params, starts={"q": q0, "q_cmd": q0},
                     setpoints={"q": "q_cmd"}),
    ]
    conns = [connect("controller.q_cmd", "plant.q_cmd")]
    # the controller reads what it declares (a controller built from the FMU's start values says what)
    for n in controller_inputs(factory, f, plant_params):
        conns.append(connect(f"plant.{n}", f"controller.{n}"))
    system = System(f"{sc.name}-{controller}", comps, conns, float(gains.dt), float(sc.duration),
                    algorithm=algorithm, stop_when_done=stop_when_done)
    return system, sc, gains


def controller_inputs(factory: Callable[[PlantInfo], Any], f: FMUFile,
                      plant_params: Mapping[str, Any] | None = None) -> tuple[str, ...]:
    """The ``inputs`` a controller from ``factory`` declares, built with the FMU's start parameters."""
    return tuple(factory(plant_values(f, plant_params)).inputs)


def nav_loop(scenario: Any, controller: str = "mfi", fmi: int | str = 2,
             params: Sequence[str] | Mapping[str, Any] | None = None, ideal: bool = False,
             fmu: str | Path | FMUFile | None = None, nav_fmu: str | Path | FMUFile | None = None, *,
             algorithm: str = "gauss-seidel", stop_when_done: bool = True,
             avoidance: str = "tip") -> tuple[System, Any, Any]:
    """The scenario's closed loop of two FMUs: ``controller`` (SoftArmNav) then ``plant`` (SoftArm).

    The controller's parameters are :func:`softarm_fmu.sim.pair.nav_parameters` of the
    scenario, the gains (``params``) and the plant's values (its start values with the
    ``plant.`` overrides); more goals or obstacles than SoftArmNav holds is a
    :class:`~softarm_fmu.errors.ParameterError` naming the count and the capacity.
    ``avoidance="body"``: whole-body avoidance (docs/body_avoidance.md); the plant's ``phi``,
    ``length`` and ``J_body`` are connected too and the controller's ``body_point``, ``body_s``
    recorded.
    """
    from .pair import nav_parameters, plant_outputs
    from .run import resolve_inputs

    ri = resolve_inputs(scenario, params, fmu, fmi, False)
    sc, gains, f, plant = ri.scenario, ri.gains, ri.fmu, ri.plant_overrides
    if nav_fmu is None:
        from ..fmu.nav_build import build_nav_fmu

        nav_fmu = build_nav_fmu(int(fmi))
    nf = nav_fmu if isinstance(nav_fmu, FMUFile) else load_fmu(nav_fmu)
    plant_params: dict[str, Any] = {}
    if ideal:
        plant_params["tau"] = 0.0
    plant_params.update(plant)
    q0 = [float(x) for x in np.asarray(sc.q_start, dtype=float).reshape(-1)]
    info = plant_values(f, plant_params)
    reads = plant_outputs(avoidance)
    nav = nav_parameters(gains, info, sc.goals, sc.obstacles, q0, kind=controller, avoidance=avoidance)
    record = {"xdot": "xdot", "r_o": "r_o"}
    if avoidance == "body":
        record.update(body_point="body_point", body_s="body_s")
    comps = [
        FMUComponent("controller", nf, parameters=nav, done="done", goal_times="goal_time", n_goals="n_goals",
                     record=record),
        FMUComponent("plant", f, parameters=plant_params, starts={"q": q0, "q_cmd": q0}, setpoints={"q": "q_cmd"}),
    ]
    conns = [connect("controller.q_cmd", "plant.q_cmd")] + [connect(f"plant.{n}", f"controller.{n}")
                                                             for n in reads]
    name = f"{sc.name}-{controller}" + ("-body" if avoidance == "body" else "")
    system = System(name, comps, conns, float(gains.dt), float(sc.duration),
                    algorithm=algorithm, stop_when_done=stop_when_done)
    return system, sc, gains


def plant_values(f: FMUFile, plant_params: Mapping[str, Any] | None = None) -> PlantInfo:
    """The plant's :class:`PlantInfo` from its start values and ``plant_params`` (no instance)."""
    vals: dict[str, Any] = {}
    over = f.resolve_parameters(dict(plant_params or {}))
    for n in PLANT_PARAMETERS:
        ref = f.variable(n)
        v = over.get(n, ref.start)
        if v is None:
            raise SystemDefinitionError(f"{f.path.name!r}: parameter {n!r} has no start value")
        vals[n] = float(v[0]) if not ref.shape else np.asarray(v, dtype=float).reshape(ref.shape)
    return PlantInfo(**vals)
