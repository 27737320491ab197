"""Two FMUs in one loop: the SoftArm plant and the SoftArmNav controller FMU.

* :func:`nav_parameters` -- the SoftArmNav parameters that make the FMU the same controller as
  a Python :class:`~softarm_fmu.controller.core.Controller` configuration (gains, plant
  values, goals, obstacles, field, clearance radius, start set-points); a scenario with more
  goals or obstacles than the FMU holds is a :class:`~softarm_fmu.errors.ParameterError`
  naming the count and the capacity.
* :func:`run_pair` -- the minimal Gauss-Seidel master of the two FMUs.  Per step ``t_k``:
  read the plant outputs (``q, x_tip, J, kappa``; body avoidance also ``phi, length, J_body``,
  :func:`plant_outputs`), set them as the controller's inputs, step
  the controller (it computes from the inputs at ``t_k``), read its ``q_cmd``, set the
  plant's ``q_cmd``, step the plant.  This is the Python master's order
  (:mod:`softarm_fmu.sim.cosim`), so both give the same trajectories.
* :class:`NavFMUController` -- SoftArmNav behind the Python master's controller protocol
  (:class:`~softarm_fmu.sim.cosim.ControllerLike`), so ``cosim.simulate`` /
  ``run.execute(make_controller=...)`` run it with their recording and metrics.

The importer of :mod:`softarm_fmu.fmi` transfers Float64 only; the few Int32 / Boolean
values (counts, kinds, ``goal_index``, ``done``) go through the FMI functions of the same
instance (:class:`_Typed`).
"""
from __future__ import annotations

import ctypes
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..controller.gains import Gains
from ..errors import FMUError, ParameterError, ScenarioError
from ..fmi import FMUFile, FMUInstance, load_fmu
from ..fmu import nav_variables as nv
from ..telemetry import Channel
from ..world.obstacles import Box, Rectangle, Sphere

__all__ = ["nav_parameters", "NavFMUController", "compiled_loop", "run_pair", "PairResult", "PLANT_OUTPUTS",
           "plant_outputs"]

#: Plant outputs the controller FMU reads (its inputs of the same names) in tip mode.
PLANT_OUTPUTS: tuple[str, ...] = ("q", "x_tip", "J", "kappa")


def plant_outputs(avoidance: str = "tip") -> tuple[str, ...]:
    """The plant outputs SoftArmNav reads in ``avoidance`` mode (tip: :data:`PLANT_OUTPUTS`; body: also
    ``phi``, ``length``, ``J_body``), in the order of :meth:`Controller.step
    <softarm_fmu.controller.core.Controller.step>`'s arguments.

    Raises
    ------
    ParameterError
        For an unknown mode.
    """
    if avoidance not in nv.AVOIDANCE:
        raise ParameterError(f"avoidance must be one of {list(nv.AVOIDANCE)}, got {avoidance!r}")
    return PLANT_OUTPUTS + (nv.BODY_INPUTS if avoidance == "body" else ())


def _mode_of(params: Mapping[str, Any]) -> str:
    """The avoidance mode of SoftArmNav parameter values (tip when not given)."""
    code = int(np.asarray(params.get("avoidance", [nv.AVOIDANCE["tip"]])).reshape(-1)[0])
    for k, c in nv.AVOIDANCE.items():
        if c == code:
            return k
    raise ParameterError(f"avoidance = {code} is not an avoidance mode code {nv.AVOIDANCE}")


def _check_body_plant(f: FMUFile, mode: str) -> None:
    """Body mode needs the plant outputs phi, length and J_body of SoftArmNav's shape."""
    if mode != "body":
        return
    missing = [n for n in nv.BODY_INPUTS if not f.has(n) or f.variable(n).causality != "output"]
    if missing:
        raise ParameterError(f"body avoidance needs the plant outputs {list(nv.BODY_INPUTS)}; FMU "
                             f"{f.path.name!r} lacks {missing}")
    shape = tuple(f.variable("J_body").shape)
    if shape != (nv.N_BODY, 3, 6):
        raise ParameterError(f"SoftArmNav reads J_body of shape {(nv.N_BODY, 3, 6)}; FMU {f.path.name!r} "
                             f"has {shape}")
#: Controller outputs read after each of its steps.
NAV_OUTPUTS: tuple[str, ...] = ("q_cmd", "xdot", "r_o", "goal_time")


def nav_parameters(gains: Gains, plant: Any, goals: Sequence[Any], obstacles: Sequence[Any], q0: Sequence[float],
                   kind: str = "mfi", clearance_radius: float | None = None, avoidance: str = "tip",
                   safety: bool = True, d_stop: float | None = None,
                   k_safe: float | None = None) -> dict[str, np.ndarray]:
    """SoftArmNav parameter values (name -> flat array) of a Python controller configuration.

    Parameters
    ----------
    gains : Gains
    plant : PlantInfo or similar
        ``r, E, p0, l0, q_min, q_max``.
    goals : sequence of Goal
    obstacles : sequence of Sphere, Rectangle, Box
    q0 : 6 floats
        Start set-points (the plant's start state).
    kind : {"mfi", "efp"}
    clearance_radius : float, optional
        Default the plant's ``r`` (as :class:`~softarm_fmu.controller.core.Controller`).
    avoidance : {"tip", "body"}
        The controller's ``avoidance`` (body: the FMU then reads ``phi``, ``length``, ``J_body``).
    safety : bool
        Body mode: the safety layer (``Controller(safety=...)``).
    d_stop, k_safe : float, optional
        Body mode: the safety layer's constants (default :data:`~softarm_fmu.controller.body.D_STOP`,
        :data:`~softarm_fmu.controller.body.K_SAFE`, the values ``Controller`` uses).

    Raises
    ------
    ParameterError
        More goals or obstacles than the FMU holds, no goal, an unknown kind, mode or obstacle type.
    """
    if kind not in nv.FIELDS:
        raise ParameterError(f"controller kind must be one of {list(nv.FIELDS)}, got {kind!r}")
    if avoidance not in nv.AVOIDANCE:
        raise ParameterError(f"avoidance must be one of {list(nv.AVOIDANCE)}, got {avoidance!r}")
    if not 1 <= len(goals) <= nv.MAX_GOALS:
        raise ParameterError(f"the scenario has {len(goals)} goals; SoftArmNav holds 1 to {nv.MAX_GOALS}")
    if len(obstacles) > nv.MAX_OBSTACLES:
        raise ParameterError(f"the scenario has {len(obstacles)} obstacles; SoftArmNav holds at most "
                             f"{nv.MAX_OBSTACLES}")
    p: dict[str, Any] = {
        "r": plant.r, "E": plant.E, "p0": plant.p0, "l0": plant.l0,
        "q_min": np.asarray(plant.q_min, dtype=float), "q_max": np.asarray(plant.q_max, dtype=float),
        **{k: getattr(gains, "lambda_" if k == "lambda" else k) for k in nv.GAIN_DEFAULTS},
        "r_ref": np.asarray(gains.r_ref, dtype=float),
        "clearance_radius": float(plant.r) if clearance_radius is None else float(clearance_radius),
        "field": nv.FIELDS[kind], "avoidance": nv.AVOIDANCE[avoidance], "safety": 1 if safety else 0,
        "d_stop": nv.BODY_DEFAULTS["d_stop"] if d_stop is None else float(d_stop),
        "k_safe": nv.BODY_DEFAULTS["k_safe"] if k_safe is None else float(k_safe),
        "q0": np.asarray(q0, dtype=float),
        "n_goals": len(goals), "n_obstacles": len(obstacles),
    }
    G, O = nv.MAX_GOALS, nv.MAX_OBSTACLES
    pos, tol = np.zeros((G, 3)), np.full(G, nv.GOAL_TOLERANCE_DEFAULT)
    for i, g in enumerate(goals):
        pos[i] = np.asarray(g.position, dtype=float)
        tol[i] = float(g.tolerance)
    kinds = np.zeros(O, dtype=int)
    center, radius, size = np.zeros((O, 3)), np.zeros(O), np.zeros((O, 3))
    u, v = np.tile([1.0, 0.0, 0.0], (O, 1)), np.tile([0.0, 0.0, 1.0], (O, 1))
    for i, ob in enumerate(obstacles):
        center[i] = ob.center
        if isinstance(ob, Sphere):
            kinds[i], radius[i] = nv.OBSTACLE_KINDS["sphere"], ob.radius
        elif isinstance(ob, Rectangle):
            kinds[i] = nv.OBSTACLE_KINDS["rectangle"]
            u[i], v[i], size[i, :2] = ob.u, ob.v, ob.size  # Rectangle's orthonormalised axes
        elif isinstance(ob, Box):
            kinds[i], size[i] = nv.OBSTACLE_KINDS["box"], ob.size
        else:
            raise ParameterError(f"obstacle {i + 1} is a {type(ob).__name__}; SoftArmNav knows spheres, "
                                 "rectangles and boxes")
    p.update(goal_pos=pos, goal_tol=tol, obs_kind=kinds, obs_center=center, obs_radius=radius, obs_u=u,
             obs_v=v, obs_size=size)
    return {k: np.atleast_1d(np.asarray(x)).reshape(-1) for k, x in p.items()}


class _Typed:
    """Int32 / Boolean transfers of one instance (FMI 2.0 Integer/Boolean, FMI 3.0 Int32/Boolean)."""

    def __init__(self, inst: FMUInstance) -> None:
        self.inst = inst
        v = inst.fmi_version
        if v == 2:
            self.int_t, self.bool_t = ctypes.c_int, ctypes.c_int
            names = ("fmi2SetInteger", "fmi2GetInteger", "fmi2GetBoolean")
        else:
            self.int_t, self.bool_t = ctypes.c_int32, ctypes.c_bool
            names = ("fmi3SetInt32", "fmi3GetInt32", "fmi3GetBoolean")
        self.names = names
        self.fns = [inst._f[n] for n in names]  # the instance's bound FMI functions

    def _vrs(self, refs: Sequence[Any]) -> tuple[Any, int, int]:
        vrs = [vr for r in refs for vr in r.vrs]
        return (ctypes.c_uint32 * len(vrs))(*vrs), len(vrs), sum(r.size for r in refs)

    def _call(self, k: int, refs: Sequence[Any], buf: Any) -> None:
        vrs, nvr, nval = self._vrs(refs)
        args = (self.inst.component, vrs, nvr, buf) + ((nval,) if self.inst.fmi_version == 3 else ())
        st = self.fns[k](*args)
        if st >= 3:
            raise self.inst.call_error(self.names[k], refs, st)

    def set_int(self, ref: Any, values: Sequence[int]) -> None:
        buf = (self.int_t * ref.size)(*[int(x) for x in values])
        self._call(0, [ref], buf)

    def getter(self, refs: Sequence[Any], boolean: bool) -> Any:
        """A function returning the current values (a ctypes buffer, reused)."""
        n = sum(r.size for r in refs)
        buf = ((self.bool_t if boolean else self.int_t) * n)()
        vrs, nvr, nval = self._vrs(refs)
        fn = self.fns[2 if boolean else 1]
        comp = self.inst.component
        extra = (nval,) if self.inst.fmi_version == 3 else ()
        name = self.names[2 if boolean else 1]

        def get() -> Any:
            st = fn(comp, vrs, nvr, buf, *extra)
            if st >= 3:
                raise self.inst.call_error(name, refs, st)
            return buf
        return get


#: The FMU's message when a body-mode start touches an obstacle (nav_fmu.c).
_START_TOUCH = "the start body touches obstacle"


def _start_error(exc: FMUError, mode: str, k: int) -> BaseException:
    """A first-step body-mode start error as :class:`ScenarioError` (the FMU's message), else ``exc``."""
    log = str(getattr(exc, "log", "") or "")
    if mode == "body" and k == 0 and _START_TOUCH in log:
        line = next(x for x in log.splitlines() if _START_TOUCH in x)
        return ScenarioError(line.strip())
    return exc


def _open_nav(fmu: FMUFile, params: Mapping[str, np.ndarray], name: str, t0: float) -> tuple[FMUInstance, _Typed]:
    """Instantiate SoftArmNav, set ``params``, initialise (Step Mode on return)."""
    if fmu.model_identifier != nv.MODEL_IDENTIFIER:
        raise FMUError(f"{fmu.path.name!r} is {fmu.model_identifier!r}, not the controller FMU "
                       f"{nv.MODEL_IDENTIFIER!r}")
    inst = fmu.instantiate(name)
    try:
        typed = _Typed(inst)
        floats: dict[str, np.ndarray] = {}
        for k, values in params.items():
            ref = fmu.variable(k)
            if ref.type == "Int32":
                typed.set_int(ref, values)
            else:
                floats[k] = values
        inst.set_float64_many(floats)  # one call (after the sizes and counts they are checked against)
        inst.enter_initialization(t0)
        inst.exit_initialization()
    except BaseException:
        inst.free()
        raise
    return inst, typed


class NavFMUController:
    """SoftArmNav as a controller of the Python master (:class:`~softarm_fmu.sim.cosim.ControllerLike`).

    Parameters
    ----------
    fmu : path or FMUFile
        A SoftArmNav FMU (FMI 2.0 or 3.0).
    params : mapping
        Its parameters (:func:`nav_parameters`); ``q0`` is replaced at :meth:`reset`.  Their
        ``avoidance`` decides the plant outputs read (:attr:`inputs`, :func:`plant_outputs`) and
        the telemetry (body mode: also ``body_point``, ``body_s``, as the Python controller's).

    Each :meth:`step` is one ``doStep`` of the FMU at ``t_k = k dt`` with the plant outputs
    as inputs; ``goals_reached_at`` comes from the FMU's ``goal_time``.  Call :meth:`close`
    (or use ``with``) to free the instance.  In body mode a start body touching an obstacle
    (the FMU's error at its first ``doStep``) is a :class:`~softarm_fmu.errors.ScenarioError`
    with the FMU's message, as the Python controller raises it.
    """

    inputs: tuple[str, ...] = PLANT_OUTPUTS
    telemetry: dict[str, Channel] = {"xdot": Channel((3,)), "goal_index": Channel((), -1, "int64"),
                                     "r_o": Channel((3,))}

    def __init__(self, fmu: str | Path | FMUFile, params: Mapping[str, np.ndarray], name: str = "softarmnav") -> None:
        self.fmu = fmu if isinstance(fmu, FMUFile) else load_fmu(fmu)
        self.params = dict(params)
        self.name = name
        self.dt = float(self.params["dt"][0])
        self.n_goals = int(self.params["n_goals"][0])
        self.avoidance = _mode_of(self.params)
        self.inputs = plant_outputs(self.avoidance)
        if self.avoidance == "body":
            self.telemetry = {**NavFMUController.telemetry, "body_point": Channel((3,)), "body_s": Channel(())}
        self.inst: FMUInstance | None = None
        self.done = False
        self.goals_reached_at: list[float | None] = [None] * self.n_goals
        self._k = 0

    def reset(self, q0: np.ndarray, x_tip0: np.ndarray) -> None:
        """(Re)instantiate with ``q0`` as the start set-points."""
        self.close()
        self.params["q0"] = np.asarray(q0, dtype=float).reshape(6)
        inst, typed = _open_nav(self.fmu, self.params, self.name, 0.0)
        self.inst = inst
        f = self.fmu
        self._w = inst.writer(self.inputs)
        self._views = [self._w[n] for n in self.inputs]
        outs = NAV_OUTPUTS + (("body_point", "body_s") if self.avoidance == "body" else ())
        self._r = inst.reader(outs)
        self._qc, self._xd, self._ro, self._gt = (self._r[n] for n in NAV_OUTPUTS)
        self.exchange = inst.exchange(self._w, self._r)
        self._exchange = self.exchange.step
        if self.avoidance == "body":
            self._bp, self._bs = self._r["body_point"], self._r["body_s"]
        self._gi = typed.getter([f.variable("goal_index")], boolean=False)
        self._bo = typed.getter([f.variable("done"), f.variable("sensed")], boolean=True)
        self._k = 0
        self.done = False
        self.goals_reached_at = [None] * self.n_goals
        self._tele: tuple[Any, ...] = (None, -1, None) + ((None, None) if self.avoidance == "body" else ())

    def step(self, q: np.ndarray, x_tip: np.ndarray, J: np.ndarray, kappa: Any, phi: Any = None,
             length: Any = None, J_body: np.ndarray | None = None) -> np.ndarray:
        """One ``doStep`` of the controller FMU from the plant outputs at ``t_k``; returns ``q_cmd``.

        Raises
        ------
        ParameterError
            Body mode without ``phi``, ``length`` or ``J_body``.
        ScenarioError
            Body mode, first step: the start body touches an obstacle (the FMU's message).
        """
        assert self.inst is not None, "reset() first"
        vals: tuple[Any, ...] = (q, x_tip, J, kappa)
        if self.avoidance == "body":
            if phi is None or length is None or J_body is None:
                raise ParameterError("body avoidance needs the plant's phi, length and J_body at every step")
            vals += (phi, length, J_body)
        for view, val in zip(self._views, vals):
            view[...] = val
        try:
            self._exchange(self._k * self.dt, self.dt)  # set the inputs, doStep, read the outputs
        except FMUError as exc:
            raise _start_error(exc, self.avoidance, self._k) from exc
        self._k += 1
        gi = self._gi()[0]
        done, sensed = self._bo()
        if bool(done) != self.done or gi != self._tele[1]:  # a goal was reached
            self.goals_reached_at = [float(t) if t >= 0 else None for t in self._gt[: self.n_goals]]
        self.done = bool(done)
        tele: tuple[Any, ...] = (self._xd.copy(), int(gi), self._ro.copy() if sensed else None)
        if self.avoidance == "body":
            has = bool(np.isfinite(self._bs[()]))
            tele += (self._bp.copy() if has else None, float(self._bs[()]) if has else None)
        self._tele = tele
        return self._qc.copy()

    def telemetry_values(self) -> tuple[Any, ...]:
        """``xdot``, ``goal_index``, ``r_o`` (``None`` when nothing is sensed) after the last step;
        body mode also ``body_point``, ``body_s`` (``None`` when no body reading acted)."""
        return self._tele

    def finish(self) -> None:
        """Read ``goal_time`` into ``goals_reached_at``."""
        if self.inst is not None:
            gt = self._gt[: self.n_goals]
            self.goals_reached_at = [float(t) if t >= 0 else None for t in gt]

    def close(self) -> None:
        """Free the FMU instance (idempotent)."""
        if self.inst is not None:
            self.finish()
            self.inst.free()
            self.inst = None

    def __enter__(self) -> "NavFMUController":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


#: Steps per call of the compiled loop: the progress bar moves and Ctrl-C is served between calls.
CHUNK = 512
#: SoftArmNav's Int32 and Boolean outputs the compiled loop records each step, in its flags row.
_FLAGS_INT, _FLAGS_BOOL = ("goal_index",), ("done", "sensed")
_GOAL_INDEX, _DONE, _SENSED = 0, 1, 2


def _offsets(refs: Sequence[Any]) -> dict[str, tuple[int, int]]:
    """Name -> (first, end) of each variable's values in a transfer buffer of ``refs``."""
    out, off = {}, 0
    for r in refs:
        out[r.name] = (off, off + r.size)
        off += r.size
    return out


def compiled_loop(inst: FMUInstance, ctrl: "NavFMUController", names: Sequence[str], rec: Any, result: Any,
                  n_steps: int, dt: float, stop_when_done: bool, hold_s: float, bar: Any) -> None:
    """The step loop of :func:`softarm_fmu.sim.cosim.simulate` for SoftArmNav, both FMUs stepped from C.

    Pass it as ``simulate(..., loop=compiled_loop)`` (or ``execute(..., loop=compiled_loop)``) with a
    :class:`NavFMUController` from ``make_controller``.  The calls, their order and the
    recording are those of the master's own loop with that controller
    (:class:`~softarm_fmu.fmi.exchange.PairLoop`): every channel, ``q_cmd`` and the
    telemetry (``r_o`` NaN where nothing is sensed, ``body_point`` / ``body_s`` NaN where no
    body reading acted) are the same bit for bit, and so are the errors (an FMU's
    :class:`~softarm_fmu.errors.FMUError`, a body-mode start touching an obstacle, a
    non-finite set-point) and the part recorded before them.  Without the compiled kernel
    (no C compiler), or for a plant and a controller FMU of two FMI versions, it is the
    master's own loop.

    Raises
    ------
    ParameterError
        ``ctrl`` is not a :class:`NavFMUController`; a non-finite set-point (as the master
        raises it).
    """
    from ..fmi import exchange
    from .cosim import INPUT, _loop, _nonfinite_setpoint

    if not isinstance(ctrl, NavFMUController):
        raise ParameterError(f"the compiled loop steps the controller FMU (a NavFMUController), not a "
                             f"{type(ctrl).__name__}")
    if exchange.library() is None or ctrl.fmu.fmi_version != inst.fmi_version:
        _loop(inst, ctrl, names, rec, result, n_steps, dt, stop_when_done, hold_s, bar)
        return
    rd, wr = inst.reader(names), inst.writer([INPUT])
    rd.read()
    rec.t[0] = 0.0
    for n in names:
        rec.channels[n][0] = rd[n]
    rec.n = 1
    ctrl.reset(rec.q[0].copy(), rec.x_tip[0].copy())
    p_off, c_off = _offsets(rd.refs), _offsets(ctrl._r.refs)
    cfp = [i for n in ctrl.inputs for i in range(*p_off[n])]
    pfc = list(range(*c_off["q_cmd"]))
    f = ctrl.fmu
    pl = exchange.PairLoop(inst.exchange(wr, rd), ctrl.exchange, cfp, pfc, [f.variable(n) for n in _FLAGS_INT],
                           [f.variable(n) for n in _FLAGS_BOOL], n_steps, dt,
                           _DONE if stop_when_done else None, int(round(hold_s / dt)))
    rc, err = exchange.P_NONE, None
    try:
        while not pl.finished:
            rc = pl.run(min(pl.k + CHUNK, n_steps))
            result.steps = pl.k
            if bar is not None:
                bar.update(pl.k - bar.n)
            if rc != exchange.P_NONE:
                break
    except FMUError as exc:
        err = _start_error(exc, ctrl.avoidance, pl.k)
        if err is not exc:
            err.__cause__ = exc
    except BaseException:  # Ctrl-C between two calls: what was made is recorded
        _scatter(pl, ctrl, rec, names, p_off, c_off)
        raise
    k = pl.k
    _scatter(pl, ctrl, rec, names, p_off, c_off)
    if rc == exchange.P_NONFINITE:
        raise _nonfinite_setpoint(rec.channels[INPUT][k], k * dt)
    if err is not None:
        raise err
    if k:  # the final sample's telemetry: the last step's
        for name in ctrl.telemetry:
            rec.channels[name][k] = rec.channels[name][k - 1]


def _scatter(pl: Any, ctrl: "NavFMUController", rec: Any, names: Sequence[str], p_off: dict[str, tuple[int, int]],
             c_off: dict[str, tuple[int, int]]) -> None:
    """Copy the loop's rows into the recording as the master's loop writes them, and set the
    controller's ``done`` and goal times.

    Steps ``0 .. k - 1`` (``k = pl.k``) were made: samples ``0 .. k``, their ``q_cmd`` and
    telemetry.  When the loop stopped at step ``k`` after the controller's step there
    (``pl.ctrl_step_made``), that step's ``q_cmd`` too, and its telemetry if it was the
    plant's call that failed (the master records the telemetry before stepping the plant,
    after checking the set-point).
    """
    from ..fmi.exchange import P_PLANT

    P, C, F = pl.plant_rows, pl.ctrl_rows, pl.flag_rows
    k = pl.k
    m = k + 1 if pl.ctrl_step_made else k
    t = k + 1 if pl.last == P_PLANT else k
    rec.t[: k + 1] = np.arange(k + 1) * pl.dt
    for n in names:
        a, b = p_off[n]
        ch = rec.channels[n]
        ch[1: k + 1] = P[1: k + 1, a:b].reshape((k,) + ch.shape[1:])
    rec.n = k + 1
    a, b = c_off["q_cmd"]
    rec.channels["q_cmd"][:m] = C[:m, a:b]
    sensed = F[:t, _SENSED].astype(bool)
    a, b = c_off["xdot"]
    rec.channels["xdot"][:t] = C[:t, a:b]
    rec.channels["goal_index"][:t] = F[:t, _GOAL_INDEX]
    a, b = c_off["r_o"]
    rec.channels["r_o"][:t][sensed] = C[:t, a:b][sensed]
    if ctrl.avoidance == "body":
        s_a = c_off["body_s"][0]
        has = np.isfinite(C[:t, s_a])
        a, b = c_off["body_point"]
        rec.channels["body_point"][:t][has] = C[:t, a:b][has]
        rec.channels["body_s"][:t][has] = C[:t, s_a][has]
    ctrl._k = m
    if m:  # the goal times the controller's last step read
        ctrl.done = bool(F[m - 1, _DONE])
        ctrl.goals_reached_at = [float(x) if x >= 0 else None for x in ctrl._gt[: ctrl.n_goals]]


@dataclass
class PairResult:
    """What :func:`run_pair` recorded: sample ``k`` at ``t[k] = k dt`` (``q_cmd``: sent at ``t[k]``)."""

    t: np.ndarray
    q: np.ndarray
    x_tip: np.ndarray
    q_cmd: np.ndarray
    xdot: np.ndarray
    goal_index: np.ndarray
    done: bool
    goals_reached_at: list[float | None]
    steps: int
    wall_time_s: float
    extra: dict[str, Any] = field(default_factory=dict)


def run_pair(plant: str | Path | FMUFile, controller: str | Path | FMUFile, nav_params: Mapping[str, np.ndarray],
             q_start: Sequence[float], duration: float, plant_params: Mapping[str, Any] | None = None, *,
             stop_when_done: bool = True, hold_s: float = 0.5) -> PairResult:
    """Co-simulate the plant FMU with the SoftArmNav FMU (Gauss-Seidel, step ``dt`` of ``nav_params``).

    The plant starts at ``q_start`` with ``q_cmd = q_start``; the controller's ``q0`` is set to
    it.  Stops ``hold_s`` after the controller reports ``done`` (as the Python master).
    The plant outputs passed are those of ``nav_params``' avoidance mode (:func:`plant_outputs`);
    body mode records the telemetry ``body_point`` and ``body_s`` in ``extra``.

    Raises
    ------
    ParameterError
        A bad duration; body mode on a plant without ``phi``, ``length``, ``J_body``.
    ScenarioError
        Body mode: the start body touches an obstacle (the controller FMU's first step).
    """
    pf = plant if isinstance(plant, FMUFile) else load_fmu(plant)
    cf = controller if isinstance(controller, FMUFile) else load_fmu(controller)
    mode = _mode_of(nav_params)
    _check_body_plant(pf, mode)
    names = plant_outputs(mode)
    body = mode == "body"
    dt = float(np.asarray(nav_params["dt"]).reshape(-1)[0])
    if not (math.isfinite(duration) and duration >= 0):
        raise ParameterError(f"duration = {duration!r} must be a non-negative number of seconds")
    n = int(round(duration / dt))
    q0 = np.asarray(q_start, dtype=float).reshape(6)
    params = {**nav_params, "q0": q0}
    t_rec = np.full(n + 1, np.nan)
    rec = {k: np.full((n + 1, s), np.nan) for k, s in (("q", 6), ("x_tip", 3), ("q_cmd", 6), ("xdot", 3))}
    gidx = np.full(n + 1, -1, dtype=np.int64)
    bpt, bs = (np.full((n + 1, 3), np.nan), np.full(n + 1, np.nan)) if body else (None, None)
    wall0 = time.perf_counter()
    p = pf.instantiate("plant")
    c = None
    try:
        if plant_params:
            p.set_parameters(plant_params)
        p.set_float64("q", q0)
        p.set_float64("q_cmd", q0)
        p.enter_initialization(0.0, n * dt)
        p.exit_initialization()
        c, typed = _open_nav(cf, params, "controller", 0.0)
        p_out = p.reader(names)        # plant -> controller, one call each way
        c_in = c.writer(names)
        c_out = c.reader(("q_cmd", "xdot", "goal_time") + (("body_point", "body_s") if body else ()))
        p_in = p.writer(("q_cmd",))
        get_gi = typed.getter([cf.variable("goal_index")], boolean=False)
        get_done = typed.getter([cf.variable("done")], boolean=True)
        step_c = c.exchange(c_in, c_out).step  # set, doStep, get in one call each
        step_p = p.exchange(p_in, p_out).step
        hold = int(round(hold_s / dt))
        done_at = -1
        k = 0
        p_out.read()
        while True:
            t_rec[k] = k * dt
            rec["q"][k], rec["x_tip"][k] = p_out["q"], p_out["x_tip"]
            if k == n:
                break
            c_in.values[:] = p_out.values
            try:
                step_c(k * dt, dt)
            except FMUError as exc:
                raise _start_error(exc, mode, k) from exc
            p_in.values[:] = c_out["q_cmd"]
            rec["q_cmd"][k], rec["xdot"][k] = c_out["q_cmd"], c_out["xdot"]
            if body:
                bpt[k], bs[k] = c_out["body_point"], c_out["body_s"]
            gidx[k] = get_gi()[0]
            step_p(k * dt, dt)  # p_out: the plant's outputs at t_k+1
            k += 1
            if stop_when_done and done_at < 0 and get_done()[0]:
                done_at = k - 1
            if done_at >= 0 and k - 1 - done_at >= hold:
                t_rec[k] = k * dt
                rec["q"][k], rec["x_tip"][k] = p_out["q"], p_out["x_tip"]
                break
        gt = c_out["goal_time"][: int(np.asarray(params["n_goals"]).reshape(-1)[0])]
        done = bool(get_done()[0])
        p.terminate()
        c.terminate()
    finally:
        p.free()
        if c is not None:
            c.free()
    m = k + 1
    extra: dict[str, Any] = {"body_point": bpt[:m], "body_s": bs[:m]} if body else {}
    return PairResult(t_rec[:m], rec["q"][:m], rec["x_tip"][:m], rec["q_cmd"][:m], rec["xdot"][:m], gidx[:m],
                      done, [float(x) if x >= 0 else None for x in gt], k, time.perf_counter() - wall0, extra)
