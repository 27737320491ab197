"""``softarm run`` and ``softarm demo``: co-simulate scenarios and write their results.

Library use::

    from softarm_fmu.sim.run import run_scenario
    m = run_scenario("fig5", controller="efp", fmi=2, params={"c_e": 3e-5, "plant.tau[3]": 0})
    m["stalled"], m["goals_reached"]

``run_scenario`` returns the metrics dict (:mod:`softarm_fmu.evaluation.metrics`); with ``out``
it also writes ``metrics.json``, ``trajectory.csv`` and the pictures
(``snapshots.png``, ``actuators.png``, ``timeseries.png``) into that folder.

The columns of ``trajectory.csv`` are described in :mod:`softarm_fmu.sim.results`.

Parameters (``--param NAME=VALUE``) are controller gains by their names
(``K_omega``, ``K_v``, ``c``, ``v_d``, ``r_gl``, ``r_l``, ``K_P``, ``K_D``, ``K_Pz``,
``K_Dz``, ``lambda``, ``c_e``, ``dt``) or FMU parameters as ``plant.NAME=VALUE``
(``plant.tau[3]=0``: element 3, 1-based; ``plant.tau=0``: all elements;
``plant.q_max=1,1,5,5,5,2.5e5``: all elements given).  ``--ideal`` sets all ``tau``
to 0 before the explicit ``plant.`` parameters are applied.

If the run ends early (an FMU or controller error, Ctrl-C), :class:`~softarm_fmu.errors.RunIncomplete`
is raised with the :class:`RunOutcome` of the recorded part as ``partial`` (its metrics have
an ``error`` entry), and :func:`run_scenario` writes that part before it propagates.
Parameters are parsed by :mod:`softarm_fmu.sim.params`, files written by
:mod:`softarm_fmu.sim.results`, the commands are in :mod:`softarm_fmu.sim.commands`.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..controller.core import PlantInfo
from ..errors import ParameterError, RunIncomplete
from ..evaluation.metrics import compute_metrics, obstacle_clearances
from ..fmi import FMUFile, load_fmu
from ..world import distance_kernel
from ..world.scenario import DEFAULT_TOLERANCE
from .cosim import CosimResult, simulate
from .params import PLANT_PREFIX, check_plant_parameters, parse_params
from .results import RUN_FILES, write_outputs
from ..outdir import check_out_dir

__all__ = ["RunOutcome", "parse_params", "run_scenario", "execute", "write_outputs", "goals_arrays",
           "resolve_avoidance", "BODY_OUTPUTS"]


@dataclass
class RunOutcome:
    """Everything about one run: metrics, the recording, the inputs, the files written."""

    metrics: dict[str, Any]
    result: CosimResult
    scenario: Any
    gains: Any
    controller: str
    d_tip: np.ndarray | None = None
    d_body: np.ndarray | None = None
    #: Per obstacle: ``(d_tip (M, n), d_body (M, n, K))``
    #: (:func:`~softarm_fmu.evaluation.metrics.obstacle_clearances`); ``None`` without obstacles.
    obstacle_distances: tuple[np.ndarray, np.ndarray] | None = None
    #: ``obstacle_distances[1].min(axis=2)`` (M, n): each sample's closest backbone point per obstacle,
    #: where the compiled kernel computed it with the distances (else ``None``).
    obstacle_body_min: np.ndarray | None = None


def _load_scenario(scenario: Any) -> Any:
    """A scenario object from a built-in name, a TOML path, or a bench scene's name
    (``bench-paper-7``: :func:`~softarm_fmu.evaluation.environments.scene_by_name`, the scene the
    bench and the sweep ran)."""
    if isinstance(scenario, str):
        from ..evaluation.environments import scene_by_name

        sc = scene_by_name(scenario)
        if sc is not None:
            return sc
    if isinstance(scenario, (str, Path)):
        from ..world.scenario import load_scenario

        return load_scenario(scenario)
    return scenario


def goals_arrays(scenario: Any) -> tuple[np.ndarray, np.ndarray]:
    pos = np.array([np.asarray(g.position, dtype=float) for g in scenario.goals]).reshape(-1, 3)
    tol = np.array([float(getattr(g, "tolerance", DEFAULT_TOLERANCE)) for g in scenario.goals])
    return pos, tol


def _default_controller_factory(kind: str, gains: Any, scenario: Any,
                                avoidance: str = "tip") -> Callable[[PlantInfo], Any]:
    """The navigation controller of a run (``avoidance``: ``"tip"`` or ``"body"``)."""
    from ..controller.core import Controller, PlantInfo
    from ..controller.sensor import Sensor

    def make(p: PlantInfo) -> Any:
        return Controller(gains, PlantInfo.from_values(p), scenario.goals, Sensor(scenario.obstacles, gains.r_l),
                          kind=kind, avoidance=avoidance)  # type: ignore[arg-type]

    return make


#: Plant outputs body avoidance reads besides the tip mode's.
BODY_OUTPUTS: tuple[str, ...] = ("phi", "length", "J_body")


def resolve_avoidance(fmu: Any, requested: str | None) -> tuple[str, str | None]:
    """The avoidance mode a run uses on ``fmu``, and a one-line note when it is not the one asked for.

    ``requested`` ``None`` (nothing asked): ``"body"`` when the plant has the body outputs
    (:data:`BODY_OUTPUTS`), else ``"tip"`` with a note.  ``"body"`` asked on a plant without them
    is a :class:`~softarm_fmu.errors.ParameterError` (exit status 2 on the command line).

    Raises
    ------
    ParameterError
        For an unknown mode, or ``"body"`` on a plant without its outputs.
    """
    from ..controller.core import AVOIDANCE_MODES

    if requested is not None and requested not in AVOIDANCE_MODES:
        raise ParameterError(f"avoidance {requested!r}: expected one of {list(AVOIDANCE_MODES)}")
    missing = [n for n in BODY_OUTPUTS if not fmu.has(n)]
    if requested == "tip":
        return "tip", None
    if not missing:
        return "body", None
    if requested == "body":
        raise ParameterError(f"--avoidance body needs the plant outputs {list(BODY_OUTPUTS)}; FMU "
                             f"{fmu.path.name!r} lacks {missing} (use --avoidance tip, or a plant with them)")
    return "tip", (f"note: FMU {fmu.path.name!r} has no {'/'.join(missing)} output: tip avoidance "
                   "(the paper's) instead of body avoidance")


def _fmu_file(fmu: str | Path | FMUFile | None, fmi: int | str) -> FMUFile:
    if isinstance(fmu, FMUFile):
        return fmu
    if fmu is None:
        from ..fmu.build import build_fmu

        fmu = build_fmu(int(fmi))
    return load_fmu(fmu)


@dataclass(frozen=True)
class RunInputs:
    """What one run is made of, resolved from what the caller gave (see :func:`resolve_inputs`)."""

    scenario: Any
    gain_overrides: dict[str, Any]
    plant_overrides: dict[str, Any]
    gains: Any
    fmu: FMUFile
    plant_params: dict[str, Any]


def resolve_inputs(scenario: Any, params: Sequence[str] | Mapping[str, Any] | None, fmu: Any,
                   fmi: int | str, ideal: bool = False) -> RunInputs:
    """Scenario, gains, plant FMU and plant parameters of a run (``ideal``: all ``tau`` = 0 first).

    Shared by every way of running a scenario (this module, the systems master, the supply loop).
    """
    from ..controller.gains import gains_from_overrides

    sc = _load_scenario(scenario)
    gain_over, plant = parse_params(params)
    gains = gains_from_overrides(gain_over)
    f = _fmu_file(fmu, fmi)
    plant_params: dict[str, Any] = {"tau": 0.0} if ideal else {}
    plant_params.update(plant)
    return RunInputs(sc, gain_over, plant, gains, f, plant_params)


def execute(
    scenario: Any,
    controller: str = "mfi",
    fmi: int | str = 2,
    params: Sequence[str] | Mapping[str, Any] | None = None,
    ideal: bool = False,
    fmu: str | Path | FMUFile | None = None,
    *,
    progress: bool = False,
    make_controller: Callable[[PlantInfo], Any] | None = None,
    stop_when_done: bool = True,
    avoidance: str | None = "tip",
    loop: Callable[..., None] | None = None,
) -> RunOutcome:
    """Co-simulate one scenario and compute its metrics (no files).

    A run that ends early raises :class:`~softarm_fmu.errors.RunIncomplete` whose
    ``partial`` is the :class:`RunOutcome` of the recorded part.

    ``avoidance``: ``"tip"`` (the paper's, default) or ``"body"`` (whole-body avoidance,
    docs/body_avoidance.md; needs the plant's ``phi``, ``length`` and ``J_body``); ``None``: body where the plant
    allows it, else tip (:func:`resolve_avoidance`; its note is in ``metrics["note"]``).
    Ignored with ``make_controller``.  ``loop``: the master's step loop (see
    :func:`~softarm_fmu.sim.cosim.simulate`; :func:`softarm_fmu.sim.pair.compiled_loop` for the
    controller FMU of ``make_controller``).

    Raises
    ------
    ParameterError
        For an unknown gain or plant parameter or a bad value (before any run), or
        ``avoidance="body"`` on a plant without the body outputs.
    FMUError
        If the FMU cannot be used.
    RunIncomplete
        If the run ends early (``partial``: the recorded part).
    """
    if controller not in ("mfi", "efp") and make_controller is None:
        raise ParameterError(f"controller {controller!r} is not one of 'mfi', 'efp'")
    ri = resolve_inputs(scenario, params, fmu, fmi, ideal)
    sc, gain_over, plant, gains, f, plant_params = (ri.scenario, ri.gain_overrides, ri.plant_overrides,
                                                    ri.gains, ri.fmu, ri.plant_params)
    check_plant_parameters(f, plant_params)  # fail on a bad name/value before running anything
    note = None
    if make_controller is None:
        avoidance, note = resolve_avoidance(f, avoidance)
        factory = _default_controller_factory(controller, gains, sc, avoidance)
    else:
        factory = make_controller
    extra = {
        "avoidance": avoidance,
        **({"note": note} if note else {}),
        "fmi_version": f.fmi_version,
        "fmu": str(f.path),
        "ideal": bool(ideal),
        "params": {**{k: v for k, v in gain_over.items()}, **{PLANT_PREFIX + k: v for k, v in plant.items()}},
        "error": None,
        "complete": True,
    }
    try:
        res = simulate(f, sc.q_start, float(sc.duration), float(gains.dt), factory, plant_params,
                       stop_when_done=stop_when_done, progress=progress,
                       instance_name=f"{sc.name}-{controller}", loop=loop)
    except RunIncomplete as exc:
        cause = exc.__cause__
        msg = str(exc)
        if getattr(cause, "nonfinite_setpoint", False) and extra["params"]:
            # name what was set: one of these made the controller's arithmetic overflow
            msg += "; values set: " + ", ".join(f"{k}={v}" for k, v in extra["params"].items())
            exc.partial.error = (exc.partial.error or "") + msg[len(str(exc)):]
        extra["error"] = exc.partial.error
        extra["complete"] = False
        outcome = _outcome(exc.partial, sc, gains, controller, extra)
        raise type(exc)(msg, outcome) from cause
    return _outcome(res, sc, gains, controller, extra)


def _outcome(res: CosimResult, sc: Any, gains: Any, controller: str, extra: dict[str, Any]) -> RunOutcome:
    goals, tol = goals_arrays(sc)
    plant = res.plant
    rec = res.rec
    if plant is None or rec.n == 0:
        m = {"scenario": sc.name, "controller": controller, "steps": res.steps,
             "wall_time_s": res.wall_time_s, **extra}
        return RunOutcome(m, res, sc, gains, controller)
    extra = {**extra, "plant_values": dict(res.plant_values)}  # as the FMU holds them
    # the distances and their minima in one compiled call where it applies (the same numbers)
    fused = distance_kernel.recording_distances(sc.obstacles, rec.x_tip, rec.body, plant.r) if sc.obstacles else None
    if fused is not None:
        per = (fused.d_tip, fused.d_body)
        # the backbone's clearance per sample: its smallest value and first sample are those of the
        # (n, K) minima over the obstacles, all compute_metrics reads of them
        dist = (fused.tip, fused.body[:, None])
    else:
        per = obstacle_clearances(rec, sc.obstacles, plant.r) if sc.obstacles else None
        dist = (np.min(per[0], axis=0), np.min(per[1], axis=0)) if per is not None else None
    m = compute_metrics(
        rec, res.dt, goals, tol, scenario=sc.name, controller=controller, r=plant.r, l0=plant.l0,
        q_min=plant.q_min, q_max=plant.q_max, r_gl=float(gains.r_gl), r_l=float(gains.r_l),
        distances=dist, goals_reached_at=res.goals_reached_at, obstacles=list(sc.obstacles), steps=res.steps,
        wall_time_s=res.wall_time_s, extra=extra,
    )
    d_tip = d_body = None
    if fused is not None:
        d_tip, d_body = fused.tip, fused.body
    elif dist is not None:
        d_tip, d_body = dist[0], distance_kernel.row_min(dist[1])  # np.min(dist[1], axis=1), compiled
    return RunOutcome(m, res, sc, gains, controller, d_tip=d_tip, d_body=d_body, obstacle_distances=per,
                      obstacle_body_min=None if fused is None else fused.body_per_obstacle)


def run_scenario(
    scenario: Any,
    controller: str = "mfi",
    fmi: int | str = 2,
    params: Sequence[str] | Mapping[str, Any] | None = None,
    ideal: bool = False,
    fmu: str | Path | FMUFile | None = None,
    out: str | Path | None = None,
    *,
    plots: bool = True,
    progress: bool = False,
    avoidance: str | None = "tip",
) -> dict[str, Any]:
    """Co-simulate ``scenario`` (a built-in name, a TOML path or a Scenario) and return its metrics.

    Parameters
    ----------
    scenario : str, Path or Scenario
    controller : {"mfi", "efp"}
    fmi : {2, 3}
        FMI version of the built SoftArm FMU (ignored when ``fmu`` is given).
    params : sequence of "NAME=VALUE" or mapping
        Gain overrides and ``plant.`` FMU parameters (see the module docstring).
    ideal : bool
        All actuator time constants 0.
    fmu : path, optional
        Any FMU with the SoftArm interface instead of the built one.
    out : path, optional
        Folder for ``metrics.json``, ``trajectory.csv`` and pictures (nothing written if ``None``).
    avoidance : {"tip", "body"} or None
        See :func:`execute` (``softarm run`` passes ``None`` unless ``--avoidance`` is given).

    ``out`` is checked before the run (:func:`softarm_fmu.outdir.check_out_dir`) and replaced
    as a whole when the files are written (:func:`write_outputs`): the old complete result
    or the new one, never a mix.  A run that ends early (an error, Ctrl-C) replaces it by
    its recorded part (``metrics.json`` with ``"complete": false`` and ``error``,
    ``trajectory.csv``; no pictures).

    Raises
    ------
    ParameterError, ScenarioError, FMUError, OutputError
        On bad inputs or an FMU failure (then the recorded part is written to ``out`` first).
    RunIncomplete
        The run ended early (:class:`~softarm_fmu.errors.RunInterrupted` for Ctrl-C).
    """
    if out is not None:
        check_out_dir(out, allowed=RUN_FILES)
    try:
        o = execute(scenario, controller, fmi, params, ideal, fmu, progress=progress, avoidance=avoidance)
    except RunIncomplete as exc:
        if out is not None and exc.partial.result.rec.n > 0:  # nothing recorded: out stays as it was
            write_outputs(exc.partial, out, plots=False)
        raise
    if out is not None:
        write_outputs(o, out, plots=plots)
    return o.metrics
