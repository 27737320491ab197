"""The co-simulation master: the plant FMU stepped at the controller's period.

One run is::

    instantiate -> set plant parameters, start q (and q_cmd = start q) -> initialise
    -> loop k = 0 .. n-1:  read q, x_tip, J, kappa, length, body at t_k
                           q_cmd = controller.step(q, x_tip, J, kappa)
                           write q_cmd; doStep(t_k, dt)
    -> read the outputs at t_n -> terminate -> free

Everything is recorded in preallocated numpy arrays (:class:`Recording`), nothing
on disk per step.  ``wall_time_s`` spans instantiation to termination.

An FMU error (status worse than Warning) raises
:class:`~softarm_fmu.errors.FMUError` carrying the FMU's log; the part already
recorded is attached to the exception as ``exc.result`` (a :class:`CosimResult`
with ``error`` set), so nothing is lost.  The same holds for any exception raised
by the controller.

The controller is anything with ``reset(q0, x_tip0)`` and
``step(q, x_tip, J, kappa) -> q_cmd`` (see :class:`ControllerLike`); by default
:class:`softarm_fmu.controller.core.Controller` is built for the scenario.
"""
from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Callable, Mapping, Protocol, Sequence

import numpy as np

from ..errors import FMUError, ParameterError
from ..fmi import FMUFile, FMUInstance, load_fmu
from ..variables import by_name

__all__ = [
    "OUTPUTS",
    "INPUT",
    "ControllerLike",
    "PlantValues",
    "Recording",
    "CosimResult",
    "check_interface",
    "simulate",
]

#: Outputs the master reads every step (in one FMI call).
OUTPUTS: tuple[str, ...] = ("q", "x_tip", "J", "kappa", "length", "body")
#: The input the master writes every step.
INPUT = "q_cmd"
#: Parameters the master reads after initialisation to describe the plant to the controller.
PLANT_PARAMETERS: tuple[str, ...] = ("r", "E", "p0", "l0", "q_min", "q_max")


class ControllerLike(Protocol):
    """What the master needs of a controller."""

    def reset(self, q0: np.ndarray, x_tip0: np.ndarray) -> None:  # pragma: no cover - protocol
        """Start a run at the measured actuator state ``q0`` and tip ``x_tip0``."""

    def step(self, q: np.ndarray, x_tip: np.ndarray, J: np.ndarray, kappa: float) -> np.ndarray:  # pragma: no cover
        """One control period: the measured ``q`` (6), ``x_tip`` (3), ``J`` (3, 6), ``kappa`` -> ``q_cmd`` (6)."""


@dataclass(frozen=True)
class PlantValues:
    """Plant parameters as the FMU holds them after initialisation."""

    r: float
    E: float
    p0: float
    l0: float
    q_min: np.ndarray
    q_max: np.ndarray


@dataclass
class Recording:
    """The recorded run: sample ``k`` is at ``t[k] = t0 + k dt``.

    ``q_cmd[k]`` is the set-point sent at ``t[k]`` (held over ``[t[k], t[k+1]]``);
    the last sample has none (NaN).  ``xdot``, ``goal_index`` and ``r_o`` are the
    controller's commanded tip velocity, current goal and sensed obstacle vector
    (NaN when nothing is sensed) after its step at ``t[k]``.  Only the first
    ``n`` rows are valid; :meth:`trimmed` returns views of them.
    """

    t: np.ndarray
    q: np.ndarray
    q_cmd: np.ndarray
    x_tip: np.ndarray
    J: np.ndarray
    kappa: np.ndarray
    length: np.ndarray
    body: np.ndarray
    xdot: np.ndarray
    goal_index: np.ndarray
    r_o: np.ndarray
    n: int = 0

    @classmethod
    def allocate(cls, n_samples: int, n_body: int) -> "Recording":
        """Preallocate ``n_samples`` rows (NaN-filled)."""
        f = lambda *s: np.full((n_samples, *s), np.nan)  # noqa: E731
        return cls(t=f(), q=f(6), q_cmd=f(6), x_tip=f(3), J=f(3, 6), kappa=f(), length=f(),
                   body=f(n_body, 3), xdot=f(3), goal_index=np.full(n_samples, -1, dtype=np.int64),
                   r_o=f(3), n=0)

    def trimmed(self) -> "Recording":
        """The valid part (views, no copy)."""
        n = self.n
        return Recording(n=n, **{f.name: getattr(self, f.name)[:n] for f in fields(self) if f.name != "n"})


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
    plant : PlantValues or None
    goals_reached_at : list of float or None
        From the controller (``None`` when it has no such attribute).
    done : bool
        Whether the controller reported all goals reached.
    error : str or None
        Message of the error that ended the run early, if any.
    """

    rec: Recording
    dt: float
    steps: int
    sim_time_s: float
    wall_time_s: float
    fmi_version: int
    fmu_path: str
    plant: PlantValues | None
    goals_reached_at: list[float | None] | None = None
    done: bool = False
    error: str | None = None
    info: dict[str, Any] = field(default_factory=dict)


def check_interface(fmu: FMUFile) -> None:
    """Check that ``fmu`` has the variables the master uses.

    Raises
    ------
    FMUError
        Naming every missing or mistyped variable and the expected interface.
    """
    problems = []
    for name in (*OUTPUTS, INPUT, *PLANT_PARAMETERS):
        try:
            ref = fmu.variable(name)
        except KeyError:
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
            + f". Expected Float64 outputs {list(OUTPUTS)}, input {INPUT!r}[6] and parameters "
            f"{list(PLANT_PARAMETERS)}"
        )


def _plant_values(inst: FMUInstance) -> PlantValues:
    g = inst.get_float64
    return PlantValues(r=float(g("r")), E=float(g("E")), p0=float(g("p0")), l0=float(g("l0")),
                       q_min=g("q_min").reshape(6), q_max=g("q_max").reshape(6))


def simulate(
    fmu: str | Path | FMUFile,
    q_start: Sequence[float],
    duration: float,
    dt: float,
    make_controller: Callable[[PlantValues], ControllerLike],
    plant_params: Mapping[str, Any] | None = None,
    *,
    stop_when_done: bool = True,
    hold_s: float = 0.5,
    progress: bool = False,
    instance_name: str = "softarm",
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

    Returns
    -------
    CosimResult

    Raises
    ------
    FMUError
        On an FMU error; ``exc.result`` holds what was recorded.
    ParameterError
        For a bad plant parameter, ``dt``, ``duration`` or ``hold_s``.
    """
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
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
    n_steps = int(round(duration / dt))
    n_body = f.variable("body").shape[0]
    rec = Recording.allocate(n_steps + 1, n_body)
    result = CosimResult(rec=rec, dt=float(dt), steps=0, sim_time_s=0.0, wall_time_s=0.0,
                         fmi_version=f.fmi_version, fmu_path=str(f.path), plant=None)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_steps, unit="step", desc=instance_name, leave=False)
    wall0 = time.perf_counter()
    inst: FMUInstance | None = None
    ctrl: Any = None
    try:
        inst = f.instantiate(instance_name)
        if plant_params:
            inst.set_parameters(plant_params)
        inst.set_float64("q", q0)
        inst.set_float64(INPUT, q0)
        inst.enter_initialization(0.0, n_steps * dt)
        inst.exit_initialization()
        plant = _plant_values(inst)
        result.plant = plant
        ctrl = make_controller(plant)
        _loop(inst, ctrl, rec, result, n_steps, float(dt), stop_when_done, hold_s, bar)
        inst.terminate()
    except BaseException as exc:
        result.error = f"{type(exc).__name__}: {exc}"
        _finish(result, rec, ctrl, inst, wall0)
        if isinstance(exc, Exception):
            try:
                exc.result = result  # type: ignore[attr-defined]
            except Exception:  # pragma: no cover - exotic exception types
                pass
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
        reached = getattr(ctrl, "goals_reached_at", None)
        result.goals_reached_at = list(reached) if reached is not None else None
        result.done = bool(getattr(ctrl, "done", False))


def _loop(inst: FMUInstance, ctrl: Any, rec: Recording, result: CosimResult, n_steps: int, dt: float,
          stop_when_done: bool, hold_s: float, bar: Any) -> None:
    """The hot loop (kept free of per-step allocation beyond the controller's own)."""
    rd = inst.reader(OUTPUTS)
    wr = inst.writer([INPUT])
    q_v, x_v, J_v, kap_v, len_v, body_v = (rd[n] for n in OUTPUTS)
    u_v = wr[INPUT]
    T, Q, QC, X, JJ, K, L, B = rec.t, rec.q, rec.q_cmd, rec.x_tip, rec.J, rec.kappa, rec.length, rec.body
    XD, GI, RO = rec.xdot, rec.goal_index, rec.r_o
    has_xdot = hasattr(ctrl, "xdot")
    has_goal = hasattr(ctrl, "goal_index")
    has_ro = hasattr(ctrl, "last_r_o")
    read, write, do_step = rd.read, wr.write, inst.do_step
    hold_steps = int(round(hold_s / dt))
    done_at = -1

    def sample(k: int, t: float) -> None:
        read()
        T[k] = t
        Q[k] = q_v
        X[k] = x_v
        JJ[k] = J_v
        K[k] = kap_v
        L[k] = len_v
        B[k] = body_v
        rec.n = k + 1

    sample(0, 0.0)
    ctrl.reset(Q[0].copy(), X[0].copy())
    for k in range(n_steps):
        t = k * dt
        if k:
            sample(k, t)
        u = ctrl.step(Q[k], X[k], JJ[k], float(K[k]))
        QC[k] = u
        u_v[:] = QC[k]
        if has_xdot:
            XD[k] = ctrl.xdot
        if has_goal:
            GI[k] = ctrl.goal_index
        if has_ro:
            ro = ctrl.last_r_o
            if ro is not None:
                RO[k] = ro
        write()
        do_step(t, dt)
        result.steps = k + 1
        if bar is not None and (k & 63) == 63:
            bar.update(64)
        if stop_when_done and done_at < 0 and getattr(ctrl, "done", False):
            done_at = k
        if done_at >= 0 and k - done_at >= hold_steps:
            n_steps = k + 1
            break
    sample(n_steps, n_steps * dt)
    if has_goal:
        GI[n_steps] = ctrl.goal_index
    if has_xdot:
        XD[n_steps] = ctrl.xdot
    if bar is not None:
        bar.update(n_steps - bar.n)
