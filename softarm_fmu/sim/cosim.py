"""The co-simulation master: the plant FMU stepped at the controller's period.

One run is::

    instantiate -> set plant parameters, start q (and q_cmd = start q) -> initialise
    -> loop k = 0 .. n-1:  read the plant outputs at t_k (one FMI call)
                           q_cmd = controller.step(*outputs the controller declares)
                           record the controller's declared telemetry
                           write q_cmd; doStep(t_k, dt)
    -> read the outputs at t_n -> terminate -> free

Everything is recorded in preallocated numpy arrays (:class:`Recording`), nothing on
disk per step.  ``wall_time_s`` spans instantiation to termination.  The recording is
bounded: a run that would need more than ``max_record_bytes`` is refused before it
starts, with the limit and ``duration / dt`` in the message.

The controller is anything with the attributes of :class:`ControllerLike`: the plant
outputs it reads (``inputs``), the telemetry channels it reports (``telemetry`` and
``telemetry_values()``), ``done`` and ``goals_reached_at``, ``reset`` and ``step``.
:class:`ControllerBase` gives the defaults.  The master reads nothing else of it.

A run that ends early (an FMU error, a controller error, Ctrl-C) raises
:class:`~softarm_fmu.errors.RunIncomplete` (:class:`~softarm_fmu.errors.RunInterrupted`
for Ctrl-C) whose ``partial`` is the :class:`CosimResult` of the recorded part and whose
``__cause__`` is the original error.
"""
from __future__ import annotations

import math
import numbers
import time
import weakref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Protocol, Sequence

import numpy as np

from ..controller.core import PlantInfo
from ..errors import FMUError, ParameterError, RunIncomplete, RunInterrupted, VariableError
from ..fmi import FMUFile, FMUInstance, load_fmu
from ..fmi.names import parse_element_name
from ..telemetry import Channel
from ..variables import by_name

__all__ = [
    "RECORDED",
    "INPUT",
    "Channel",
    "ControllerLike",
    "ControllerBase",
    "Recording",
    "CosimResult",
    "check_interface",
    "simulate",
    "MAX_RECORD_BYTES",
]

#: Plant outputs the master records every step (besides those the controller reads).
RECORDED: tuple[str, ...] = ("q", "x_tip", "J", "kappa", "length", "body")
#: The input the master writes every step.
INPUT = "q_cmd"
#: Parameters the master reads after initialisation to describe the plant to the controller.
PLANT_PARAMETERS: tuple[str, ...] = ("r", "E", "p0", "l0", "q_min", "q_max")
#: Default bound of one run's recording [bytes].
MAX_RECORD_BYTES = 2 * 1024**3


class ControllerLike(Protocol):
    """What the master needs of a controller (and all it reads of one)."""

    #: Plant outputs passed to :meth:`step`, in order (element ``k`` of each recorded output).
    inputs: tuple[str, ...]
    #: Telemetry channels, name -> :class:`Channel`; recorded after every step.
    telemetry: Mapping[str, Channel]
    #: All goals reached (the master then stops after ``hold_s``).
    done: bool
    #: Time each goal was reached (``None`` when not), or ``None`` if the controller has no goals.
    goals_reached_at: Sequence[float | None] | None

    def reset(self, q0: np.ndarray, x_tip0: np.ndarray) -> None:  # pragma: no cover - protocol
        """Start a run at the measured actuator state ``q0`` and tip ``x_tip0``."""

    def step(self, *values: Any) -> np.ndarray:  # pragma: no cover - protocol
        """One control period: the declared ``inputs`` at ``t_k`` -> ``q_cmd`` (6)."""

    def telemetry_values(self) -> Sequence[Any]:  # pragma: no cover - protocol
        """The telemetry after the last step, in the order of ``telemetry`` (``None``: nothing)."""


class ControllerBase:
    """Defaults of :class:`ControllerLike`: reads ``q, x_tip, J, kappa``, reports no telemetry."""

    inputs: tuple[str, ...] = ("q", "x_tip", "J", "kappa")
    telemetry: Mapping[str, Channel] = {}
    done: bool = False
    goals_reached_at: Sequence[float | None] | None = None

    def reset(self, q0: np.ndarray, x_tip0: np.ndarray) -> None:
        """Nothing to reset."""

    def step(self, *values: Any) -> np.ndarray:  # pragma: no cover - to be overridden
        """Subclasses compute ``q_cmd``."""
        raise NotImplementedError

    def telemetry_values(self) -> Sequence[Any]:
        """No telemetry."""
        return ()


class Recording:
    """The recorded run: sample ``k`` is at ``t[k] = t0 + k dt``.

    Channels (attributes, ``rec.q``, ``rec.body`` ...): the plant outputs read every step,
    ``q_cmd`` (the set-point sent at ``t[k]``, held over ``[t[k], t[k+1]]``; NaN on the last
    sample, where none was sent), and the controller's telemetry after its step at ``t[k]``
    (for the navigation controller ``xdot``, ``goal_index``, ``r_o``: NaN / -1 where nothing
    was reported).  Only the first ``n`` rows are valid; :meth:`trimmed` returns views.
    """

    def __init__(self, t: np.ndarray, channels: dict[str, np.ndarray], n: int = 0) -> None:
        self.t = t
        self.channels = channels
        self.n = n

    def __getattr__(self, name: str) -> np.ndarray:
        ch = self.__dict__.get("channels")
        if ch is not None and name in ch:
            return ch[name]
        raise AttributeError(f"the recording has no channel {name!r}; it has {sorted(ch or ())}")

    @staticmethod
    def nbytes(n_samples: int, shapes: Mapping[str, tuple[int, ...]]) -> int:
        """Bytes a recording of ``n_samples`` rows of these channel shapes needs (plus ``t``)."""
        per = 1 + sum(math.prod(s) for s in shapes.values())  # 1 for a scalar's shape ()
        return int(n_samples) * per * 8

    @classmethod
    def allocate(cls, n_samples: int, shapes: Mapping[str, tuple[int, ...]],
                 telemetry: Mapping[str, Channel] | None = None) -> "Recording":
        """Preallocate ``n_samples`` rows: NaN-filled float channels, telemetry at its fill value."""
        ch = {name: np.full((n_samples, *shape), np.nan) for name, shape in shapes.items()}
        for name, c in (telemetry or {}).items():
            ch[name] = np.full((n_samples, *c.shape), c.fill, dtype=c.dtype)
        return cls(np.full(n_samples, np.nan), ch, 0)

    def trimmed(self) -> "Recording":
        """The valid part (views, no copy)."""
        n = self.n
        return Recording(self.t[:n], {k: v[:n] for k, v in self.channels.items()}, n)


@dataclass
class CosimResult:
    """Outcome of :func:`simulate`.

    Attributes
    ----------
    rec : Recording
        The recorded samples (trimmed to the valid part).
    dt : float
        Communication step (= controller period) [s].
    steps : int
        Number of ``doStep`` calls completed.
    sim_time_s : float
        Simulated time reached [s].
    wall_time_s : float
        Wall-clock time from FMU instantiation to termination [s].
    fmi_version : int
    fmu_path : str
    plant : PlantInfo or None
        The plant parameters as the FMU holds them after initialisation.
    goals_reached_at : list of float or None
        From the controller.
    done : bool
        Whether the controller reported all goals reached.
    error : str or None
        Message of the error that ended the run early, if any.
    plant_values : dict
        The FMU's values, read back after initialisation, of every parameter that was set
        (base name -> list of all elements): what the plant really ran with.
    """

    rec: Recording
    dt: float
    steps: int
    sim_time_s: float
    wall_time_s: float
    fmi_version: int
    fmu_path: str
    plant: PlantInfo | None
    goals_reached_at: list[float | None] | None = None
    done: bool = False
    error: str | None = None
    plant_values: dict[str, list[float]] = field(default_factory=dict)


#: The loaded FMUs that passed :func:`check_interface` (a loaded FMU's variables do not change):
#: a study's thousands of runs of one FMU check it once (70 us a run).
_INTERFACE_OK: "weakref.WeakSet[FMUFile]" = weakref.WeakSet()


def check_interface(fmu: FMUFile) -> None:
    """Check that ``fmu`` has the variables the master uses (once per loaded FMU).

    Raises
    ------
    FMUError
        Naming every missing or mistyped variable and the expected interface.
    """
    if fmu in _INTERFACE_OK:
        return
    problems = []
    for name in (*RECORDED, INPUT, *PLANT_PARAMETERS):
        try:
            ref = fmu.variable(name)
        except VariableError:
            problems.append(f"missing {name!r}")
            continue
        if ref.type != "Float64":
            problems.append(f"{name!r} is {ref.type}, expected Float64")
    # the SoftArm declaration's shapes; body may have any number of points
    shapes = {n: by_name(n).shape for n in ("q", "q_cmd", "x_tip", "J", "q_min", "q_max")}
    for name, shape in shapes.items():
        if fmu.has(name) and fmu.variable(name).shape != shape:
            problems.append(f"{name!r} has shape {list(fmu.variable(name).shape)}, expected {list(shape)}")
    if fmu.has("body"):
        b = fmu.variable("body").shape
        if len(b) != 2 or b[1] != 3:
            problems.append(f"'body' has shape {list(b)}, expected [N, 3]")
    if problems:
        raise FMUError(
            f"FMU {fmu.path.name!r} does not have the SoftArm interface: " + "; ".join(problems)
            + f". Expected Float64 outputs {list(RECORDED)}, input {INPUT!r}[6] and parameters "
            f"{list(PLANT_PARAMETERS)}"
        )
    _INTERFACE_OK.add(fmu)


def _check_controller(fmu: FMUFile, ctrl: Any) -> tuple[str, ...]:
    """The outputs the master reads: the recorded ones plus what the controller declares it reads."""
    missing = [n for n in ctrl.inputs if not fmu.has(n)]
    if missing:
        raise VariableError(f"the controller reads {missing}, which FMU {fmu.path.name!r} does not have "
                            f"(the controller's inputs: {list(ctrl.inputs)})")
    return tuple(dict.fromkeys((*RECORDED, *ctrl.inputs)))


def _plant_info(inst: FMUInstance) -> PlantInfo:
    g = inst.get_float64
    return PlantInfo(r=float(g("r")), E=float(g("E")), p0=float(g("p0")), l0=float(g("l0")),
                     q_min=g("q_min").reshape(6), q_max=g("q_max").reshape(6))


def _check_record_size(n_samples: int, shapes: Mapping[str, tuple[int, ...]], limit: int,
                       duration: float, dt: float) -> None:
    need = Recording.nbytes(n_samples, shapes)
    if need > limit:
        raise ParameterError(
            f"duration / dt = {duration!r} / {dt!r} = {n_samples - 1} steps would need "
            f"{need / 2**20:.0f} MiB of recording, above the limit of {limit / 2**20:.0f} MiB; "
            "shorten the duration or lengthen dt (or raise max_record_bytes)")


def simulate(
    fmu: str | Path | FMUFile,
    q_start: Sequence[float],
    duration: float,
    dt: float,
    make_controller: Callable[[PlantInfo], ControllerLike],
    plant_params: Mapping[str, Any] | None = None,
    *,
    stop_when_done: bool = True,
    hold_s: float = 0.5,
    progress: bool = False,
    instance_name: str = "softarm",
    max_record_bytes: int = MAX_RECORD_BYTES,
    loop: Callable[..., None] | None = None,
) -> CosimResult:
    """Co-simulate the FMU with a controller.

    Parameters
    ----------
    fmu : path or FMUFile
        Any Co-Simulation FMU (FMI 2.0 or 3.0) with the SoftArm interface.
    q_start : sequence of 6 floats
        Start actuator state; also the first set-point.
    duration : float
        Simulated time [s]; ``round(duration / dt)`` steps.
    dt : float
        Communication step = controller period [s].
    make_controller : callable
        Builds the controller from the plant's values (read from the FMU after
        initialisation, so plant parameter overrides are seen).
    plant_params : mapping, optional
        FMU parameters by name, ``"tau[3]"`` style allowed (see
        :meth:`FMUInstance.set_parameters`).
    stop_when_done : bool
        Stop ``hold_s`` seconds after the controller's ``done`` becomes true.
    hold_s : float
        See ``stop_when_done`` [s], non-negative.
    progress : bool
        Show a tqdm progress bar.
    max_record_bytes : int
        Bound of the recording; a longer run is refused before it starts.
    loop : callable, optional
        The step loop, called as the default one is (``loop(inst, ctrl, names, rec, result,
        n_steps, dt, stop_when_done, hold_s, bar)``, after the controller is made): for a
        controller FMU, :func:`softarm_fmu.sim.pair.compiled_loop` steps both FMUs from C.

    Returns
    -------
    CosimResult

    Raises
    ------
    RunIncomplete
        The run ended early (FMU or controller error; :class:`RunInterrupted` for
        Ctrl-C): ``exc.partial`` holds what was recorded, ``exc.__cause__`` the error.
    ParameterError
        For a bad plant parameter, ``dt``, ``duration``, ``hold_s`` or a recording too large.
    FMUError
        If the FMU cannot be used at all (missing interface, cannot be instantiated).
    """
    if not (isinstance(dt, numbers.Real) and math.isfinite(dt) and dt > 0):
        raise ParameterError(f"dt = {dt!r} must be a positive finite number of seconds")
    if not (isinstance(duration, numbers.Real) and math.isfinite(duration) and duration >= 0):
        raise ParameterError(f"duration = {duration!r} must be a non-negative number of seconds")
    if not (isinstance(hold_s, numbers.Real) and math.isfinite(hold_s) and hold_s >= 0):
        raise ParameterError(f"hold_s = {hold_s!r} must be a non-negative number of seconds")
    q0 = np.asarray(q_start, dtype=float).reshape(-1)
    if q0.shape != (6,) or not np.all(np.isfinite(q0)):
        raise ParameterError(f"start q = {list(np.ravel(q_start))} must be 6 finite numbers")
    f = fmu if isinstance(fmu, FMUFile) else load_fmu(fmu)
    check_interface(f)
    steps_f = duration / dt
    if not math.isfinite(steps_f) or steps_f > 2**53:
        raise ParameterError(f"duration / dt = {duration!r} / {dt!r} = {steps_f:.3g} steps, far above what the "
                             f"recording limit of {max_record_bytes / 2**20:.0f} MiB allows; shorten the duration "
                             "or lengthen dt")
    n_steps = int(round(steps_f))
    shapes = {n: f.variable(n).shape for n in RECORDED}
    shapes[INPUT] = (6,)
    _check_record_size(n_steps + 1, shapes, max_record_bytes, duration, dt)
    result = CosimResult(rec=Recording.allocate(0, {}), dt=float(dt), steps=0, sim_time_s=0.0,
                         wall_time_s=0.0, fmi_version=f.fmi_version, fmu_path=str(f.path), plant=None)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_steps, unit="step", desc=instance_name, leave=False)
    wall0 = time.perf_counter()
    inst: FMUInstance | None = None
    ctrl: Any = None
    rec = result.rec
    try:
        inst = f.instantiate(instance_name)
        if plant_params:
            inst.set_parameters(plant_params)
        inst.set_float64("q", q0)  # apart: a plant whose output q cannot be set is named as such
        inst.set_float64(INPUT, q0)
        inst.enter_initialization(0.0, n_steps * dt)
        inst.exit_initialization()
        plant = _plant_info(inst)
        result.plant = plant
        for base in dict.fromkeys(parse_element_name(str(k))[0] for k in (plant_params or {})):
            result.plant_values[base] = np.asarray(inst.get_float64(base), dtype=float).reshape(-1).tolist()
        ctrl = make_controller(plant)
        names = _check_controller(f, ctrl)
        shapes = {n: f.variable(n).shape for n in names}
        shapes[INPUT] = (6,)
        _check_record_size(n_steps + 1, {**shapes, **{k: c.shape for k, c in ctrl.telemetry.items()}},
                           max_record_bytes, duration, dt)
        rec = Recording.allocate(n_steps + 1, shapes, ctrl.telemetry)
        result.rec = rec
        (loop or _loop)(inst, ctrl, names, rec, result, n_steps, float(dt), stop_when_done, hold_s, bar)
        inst.terminate()
    except BaseException as exc:
        result.error = f"{type(exc).__name__}: {exc}"
        _finish(result, rec, ctrl, inst, wall0)
        if isinstance(exc, KeyboardInterrupt):
            raise RunInterrupted(f"interrupted after {result.steps} steps", result) from exc
        if isinstance(exc, Exception) and rec.n > 0:
            raise RunIncomplete(f"the run ended after {result.steps} of {n_steps} steps: {result.error}",
                                result) from exc
        raise
    finally:
        if bar is not None:
            bar.close()
    _finish(result, rec, ctrl, inst, wall0)
    return result


def _finish(result: CosimResult, rec: Recording, ctrl: Any, inst: FMUInstance | None, wall0: float) -> None:
    if inst is not None:
        inst.free()
    if not result.wall_time_s:
        result.wall_time_s = time.perf_counter() - wall0
    result.rec = rec.trimmed()
    result.steps = max(rec.n - 1, 0)
    result.sim_time_s = float(rec.t[rec.n - 1]) if rec.n else 0.0
    if ctrl is not None:
        reached = ctrl.goals_reached_at
        result.goals_reached_at = list(reached) if reached is not None else None
        result.done = bool(ctrl.done)


def _nonfinite_setpoint(u: np.ndarray, t: float) -> ParameterError:
    """The error of a controller step whose set-point is not finite (NaN or infinite).

    It is the controller's output, not a bad FMU input: the gains or plant parameters
    made its arithmetic overflow.  ``exc.nonfinite_setpoint`` is ``True`` (the scenario
    runner adds the values that were set).
    """
    j = int(np.flatnonzero(~np.isfinite(u))[0])
    exc = ParameterError(f"the controller produced a non-finite set-point q_cmd[{j + 1}] = {u[j]} at t = {t:.6g} s; "
                         "check the gains and plant parameters (values far from the defaults overflow)")
    exc.nonfinite_setpoint = True  # type: ignore[attr-defined]
    return exc


def _loop(inst: FMUInstance, ctrl: Any, names: Sequence[str], rec: Recording, result: CosimResult,
          n_steps: int, dt: float, stop_when_done: bool, hold_s: float, bar: Any) -> None:
    """The hot loop (kept free of per-step allocation beyond the controller's own).

    Per step the set-point is written, the FMU stepped and its outputs read in one call
    (:meth:`FMUInstance.exchange <softarm_fmu.fmi.instance.FMUInstance.exchange>`): the next
    sample copies the values that call read.
    """
    rd = inst.reader(names)
    wr = inst.writer([INPUT])
    exchange = inst.exchange(wr, rd).step
    pairs = [(rec.channels[n], rd[n]) for n in names]
    args = [rec.channels[n] for n in ctrl.inputs]
    u_v = wr[INPUT]
    T, QC = rec.t, rec.channels[INPUT]
    tele = [rec.channels[n] for n in ctrl.telemetry]
    tele_values = ctrl.telemetry_values
    step = ctrl.step
    isfinite, all_finite = math.isfinite, np.isfinite

    def sample(k: int, t: float) -> None:
        T[k] = t
        for buf, view in pairs:
            buf[k] = view
        rec.n = k + 1

    def record_telemetry(k: int) -> None:
        for buf, v in zip(tele, tele_values()):
            if v is not None:
                buf[k] = v

    def advance(k: int, t: float) -> None:
        u = step(*[a[k] for a in args])
        QC[k] = u
        u_v[:] = u
        # a finite sum means finite values (NaN and infinities propagate); an overflowing sum
        # of finite values is told apart by the element-wise test
        if not isfinite(sum(u_v.tolist())) and not all_finite(u_v).all():
            raise _nonfinite_setpoint(QC[k], t)
        if tele:
            record_telemetry(k)
        exchange(t, dt)

    rd.read()
    sample(0, 0.0)
    ctrl.reset(rec.q[0].copy(), rec.x_tip[0].copy())
    run_steps(n_steps, dt, sample, advance, record_telemetry if tele else None, result, bar,
              (lambda: ctrl.done) if stop_when_done else None, int(round(hold_s / dt)))


def run_steps(n_steps: int, dt: float, sample: Callable[[int, float], None], advance: Callable[[int, float], None],
              record_telemetry: Callable[[int], None] | None, result: CosimResult, bar: Any,
              done: Callable[[], bool] | None, hold_steps: int) -> None:
    """The step loop of both masters (this one and :mod:`softarm_fmu.sim.system`).

    Per step ``k`` (time ``t = k dt``): ``sample(k, t)`` (but for ``k = 0``, sampled before
    the controller's reset), ``advance(k, t)`` (set-points, telemetry, the FMUs' steps),
    ``result.steps = k + 1``, the progress bar every 64 steps.  ``done`` (``None``: run to
    the end) ends the loop ``hold_steps`` steps after it first returns true.  After the loop
    the final sample at ``n dt`` and its telemetry, and the bar completed.
    """
    done_at = -1
    for k in range(n_steps):
        t = k * dt
        if k:
            sample(k, t)
        advance(k, t)
        result.steps = k + 1
        if bar is not None and (k & 63) == 63:
            bar.update(64)
        if done is not None and done_at < 0 and done():
            done_at = k
        if done_at >= 0 and k - done_at >= hold_steps:
            n_steps = k + 1
            break
    sample(n_steps, n_steps * dt)
    if record_telemetry is not None:
        record_telemetry(n_steps)
    if bar is not None:
        bar.update(n_steps - bar.n)
