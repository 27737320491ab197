"""``softarm run`` and ``softarm demo``: co-simulate scenarios and write their results.

Library use::

    from softarm_fmu.sim.run import run_scenario
    m = run_scenario("fig5", controller="efp", fmi=2, params={"c_e": 3e-5, "plant.tau[3]": 0})
    m["stalled"], m["goals_reached"]

``run_scenario`` returns the metrics dict (:mod:`softarm_fmu.evaluation.metrics`); with ``out``
it also writes ``metrics.json``, ``trajectory.csv`` and the pictures
(``snapshots.png``, ``actuators.png``, ``timeseries.png``) into that folder.

``trajectory.csv`` has one row per sample (every ``dt``): ``t``; the actuator
states ``q_*`` and the set-points sent ``q_cmd_*`` (base_x, base_y, f1, f2, f3, p;
NaN on the last row, where nothing was sent); ``x_tip_*``; ``length``; ``kappa``;
the controller's ``goal_index``, ``dist_goal`` (to that goal), commanded tip
velocity ``xdot_*`` and sensed obstacle vector ``r_o_*`` (NaN when nothing is in
range); ``tip_clearance`` and ``body_clearance`` (signed distances, the body's
minus ``r``; only with obstacles); the backbone points ``body_I_*`` (I = 0 at the
base to N-1 at the tip).

Parameters (``--param NAME=VALUE``) are controller gains by their names
(``K_omega``, ``K_v``, ``c``, ``v_d``, ``r_gl``, ``r_l``, ``K_P``, ``K_D``, ``K_Pz``,
``K_Dz``, ``lambda``, ``c_e``, ``dt``) or FMU parameters as ``plant.NAME=VALUE``
(``plant.tau[3]=0``: element 3, 1-based; ``plant.tau=0``: all elements;
``plant.q_max=1,1,5,5,5,2.5e5``: all elements given).  ``--ideal`` sets all ``tau``
to 0 before the explicit ``plant.`` parameters are applied.

If the FMU fails mid-run, what was recorded is still written (``metrics.json``
then has an ``error`` entry) before the :class:`~softarm_fmu.errors.FMUError`
propagates.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .cosim import CosimResult, PlantValues, simulate
from ..errors import FMUError, ParameterError, SoftArmError
from ..fmi import FMUFile, load_fmu
from ..evaluation.metrics import clearances, compute_metrics
from ..world.scenario import DEFAULT_TOLERANCE
from ..variables import ACTUATORS

__all__ = [
    "RunOutcome",
    "parse_params",
    "run_scenario",
    "execute",
    "write_outputs",
    "format_table",
    "cli_run",
    "cli_demo",
]

PLANT_PREFIX = "plant."


# --------------------------------------------------------------------------- parameters


def _parse_value(name: str, text: str) -> float | list[float]:
    parts = [p for p in str(text).replace(";", ",").split(",")]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise ParameterError(f"parameter {name!r}: value {text!r} is not a number "
                             "(expected a float or a comma-separated list of floats)") from None
    if not all(math.isfinite(v) for v in vals):
        raise ParameterError(f"parameter {name!r}: value {text!r} is not finite")
    return vals[0] if len(vals) == 1 else vals


def parse_params(items: Sequence[str] | Mapping[str, Any] | None) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split ``NAME=VALUE`` items into controller-gain overrides and plant parameters.

    Parameters
    ----------
    items : sequence of "NAME=VALUE" strings, or a mapping NAME -> value
        ``plant.``-prefixed names are FMU parameters, the others controller gains.

    Returns
    -------
    (gains, plant) : tuple of dict
        Gain overrides (for :func:`softarm_fmu.controller.gains.gains_from_overrides`) and plant
        parameters without the prefix (for :meth:`softarm_fmu.fmi.FMUFile.resolve_parameters`).

    Raises
    ------
    ParameterError
        For an item without ``=``, an empty name, or a plant value that is not a number.
    """
    gains: dict[str, Any] = {}
    plant: dict[str, Any] = {}
    if items is None:
        return gains, plant
    pairs: list[tuple[str, Any]]
    if isinstance(items, Mapping):
        pairs = [(str(k), v) for k, v in items.items()]
    else:
        pairs = []
        for it in items:
            if "=" not in str(it):
                raise ParameterError(f"--param {it!r}: expected NAME=VALUE, e.g. K_v=40 or plant.tau[3]=0")
            k, v = str(it).split("=", 1)
            pairs.append((k.strip(), v.strip()))
    for k, v in pairs:
        if not k:
            raise ParameterError(f"parameter with empty name (value {v!r})")
        if k.startswith(PLANT_PREFIX):
            name = k[len(PLANT_PREFIX):]
            if not name:
                raise ParameterError(f"parameter {k!r}: missing FMU parameter name after 'plant.'")
            plant[name] = _parse_value(k, v) if isinstance(v, str) else v
        else:
            gains[k] = v
    return gains, plant


# --------------------------------------------------------------------------- one run


@dataclass
class RunOutcome:
    """Everything about one run: metrics, the recording, the inputs, the files written."""

    metrics: dict[str, Any]
    result: CosimResult
    scenario: Any
    gains: Any
    controller: str
    files: list[Path] = field(default_factory=list)
    d_tip: np.ndarray | None = None
    d_body: np.ndarray | None = None


def _load_scenario(scenario: Any) -> Any:
    if isinstance(scenario, (str, Path)):
        from ..world.scenario import load_scenario

        return load_scenario(scenario)
    return scenario


def _goals_arrays(scenario: Any) -> tuple[np.ndarray, np.ndarray]:
    pos = np.array([np.asarray(g.position, dtype=float) for g in scenario.goals]).reshape(-1, 3)
    tol = np.array([float(getattr(g, "tolerance", DEFAULT_TOLERANCE)) for g in scenario.goals])
    return pos, tol


def _default_controller_factory(kind: str, gains: Any, scenario: Any) -> Callable[[PlantValues], Any]:
    from ..controller.core import Controller, PlantInfo
    from ..controller.sensor import Sensor

    def make(p: PlantValues) -> Any:
        return Controller(gains, PlantInfo.from_values(p), scenario.goals, Sensor(scenario.obstacles, gains.r_l), kind=kind)

    return make


def _fmu_file(fmu: str | Path | FMUFile | None, fmi: int | str) -> FMUFile:
    if isinstance(fmu, FMUFile):
        return fmu
    if fmu is None:
        from ..fmu.build import build_fmu

        fmu = build_fmu(int(fmi))
    return load_fmu(fmu)


def _signed_distance(obstacles: Sequence[Any]) -> Callable[[np.ndarray], np.ndarray] | None:
    if not obstacles:
        return None
    from ..world.obstacles import min_signed_distance

    obs = list(obstacles)
    return lambda pts: min_signed_distance(obs, pts)


def execute(
    scenario: Any,
    controller: str = "mfi",
    fmi: int | str = 2,
    params: Sequence[str] | Mapping[str, Any] | None = None,
    ideal: bool = False,
    fmu: str | Path | FMUFile | None = None,
    *,
    progress: bool = False,
    make_controller: Callable[[PlantValues], Any] | None = None,
    stop_when_done: bool = True,
) -> RunOutcome:
    """Co-simulate one scenario and compute its metrics (no files).

    On an FMU (or controller) error the exception propagates with
    ``exc.outcome`` holding a :class:`RunOutcome` of the recorded part.

    Raises
    ------
    ParameterError
        For an unknown gain or plant parameter or a bad value (before any run).
    FMUError
        If the FMU fails.
    """
    from ..controller.gains import gains_from_overrides

    if controller not in ("mfi", "efp") and make_controller is None:
        raise ParameterError(f"controller {controller!r} is not one of 'mfi', 'efp'")
    sc = _load_scenario(scenario)
    gain_over, plant = parse_params(params)
    gains = gains_from_overrides(gain_over)
    f = _fmu_file(fmu, fmi)
    plant_params: dict[str, Any] = {}
    if ideal:
        plant_params["tau"] = 0.0
    plant_params.update(plant)
    f.resolve_parameters(plant_params)  # fail on a bad name/value before running anything
    factory = make_controller or _default_controller_factory(controller, gains, sc)
    extra = {
        "fmi_version": f.fmi_version,
        "fmu": str(f.path),
        "ideal": bool(ideal),
        "params": {**{k: v for k, v in gain_over.items()}, **{PLANT_PREFIX + k: v for k, v in plant.items()}},
        "error": None,
    }
    try:
        res = simulate(f, sc.q_start, float(sc.duration), float(gains.dt), factory, plant_params,
                       stop_when_done=stop_when_done, progress=progress,
                       instance_name=f"{sc.name}-{controller}")
    except Exception as exc:
        partial = getattr(exc, "result", None)
        if partial is not None:
            extra["error"] = partial.error
            exc.outcome = _outcome(partial, sc, gains, controller, extra)  # type: ignore[attr-defined]
        raise
    return _outcome(res, sc, gains, controller, extra)


def _outcome(res: CosimResult, sc: Any, gains: Any, controller: str, extra: dict[str, Any]) -> RunOutcome:
    goals, tol = _goals_arrays(sc)
    sd = _signed_distance(sc.obstacles)
    plant = res.plant
    rec = res.rec
    if plant is None or rec.n == 0:
        m = {"scenario": sc.name, "controller": controller, "steps": res.steps,
             "wall_time_s": res.wall_time_s, **extra}
        return RunOutcome(m, res, sc, gains, controller)
    dist = clearances(rec, sd, plant.r) if sd is not None else None
    m = compute_metrics(
        rec, res.dt, goals, tol, scenario=sc.name, controller=controller, r=plant.r, l0=plant.l0,
        q_min=plant.q_min, q_max=plant.q_max, r_gl=float(gains.r_gl), r_l=float(gains.r_l),
        distances=dist, goals_reached_at=res.goals_reached_at, steps=res.steps,
        wall_time_s=res.wall_time_s, extra=extra,
    )
    d_tip = d_body = None
    if dist is not None:
        d_tip, d_body = dist[0], np.min(dist[1], axis=1)
    return RunOutcome(m, res, sc, gains, controller, d_tip=d_tip, d_body=d_body)


# --------------------------------------------------------------------------- files

def _trajectory_table(o: RunOutcome) -> tuple[list[str], np.ndarray]:
    rec = o.result.rec
    goals, _ = _goals_arrays(o.scenario)
    n = rec.n
    gi = np.asarray(rec.goal_index)
    gsafe = np.clip(gi, 0, max(len(goals) - 1, 0))
    d_goal = np.linalg.norm(rec.x_tip - goals[gsafe], axis=1) if len(goals) else np.full(n, np.nan)
    cols: list[tuple[str, np.ndarray]] = [("t", rec.t)]
    cols += [(f"q_{a}", rec.q[:, j]) for j, a in enumerate(ACTUATORS)]
    cols += [(f"q_cmd_{a}", rec.q_cmd[:, j]) for j, a in enumerate(ACTUATORS)]
    cols += [(f"x_tip_{c}", rec.x_tip[:, j]) for j, c in enumerate("xyz")]
    cols += [("length", rec.length), ("kappa", rec.kappa), ("goal_index", gi.astype(float)),
             ("dist_goal", d_goal)]
    cols += [(f"xdot_{c}", rec.xdot[:, j]) for j, c in enumerate("xyz")]
    cols += [(f"r_o_{c}", rec.r_o[:, j]) for j, c in enumerate("xyz")]
    if o.d_tip is not None:
        cols += [("tip_clearance", o.d_tip), ("body_clearance", o.d_body)]
    for i in range(rec.body.shape[1]):
        cols += [(f"body_{i}_{c}", rec.body[:, i, j]) for j, c in enumerate("xyz")]
    names = [c[0] for c in cols]
    data = np.column_stack([np.asarray(c[1], dtype=float) for c in cols]) if n else np.zeros((0, len(cols)))
    return names, data


def write_outputs(o: RunOutcome, out: str | Path, plots: bool = True) -> list[Path]:
    """Write ``metrics.json``, ``trajectory.csv`` and (optionally) the pictures into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    names, data = _trajectory_table(o)
    p = out / "trajectory.csv"
    np.savetxt(p, data, delimiter=",", header=",".join(names), comments="", fmt="%.10g")
    files.append(p)
    rec = o.result.rec
    if plots and rec.n and o.result.plant is not None:
        from ..evaluation import plots as pl

        goals, _ = _goals_arrays(o.scenario)
        title = f"{o.scenario.name}: {o.controller.upper()} (FMI {o.metrics.get('fmi_version')})"
        reach = [int(round(t / o.result.dt)) for t in (o.metrics.get("time_to_goals_s") or []) if t is not None]
        files.append(pl.plot_snapshots(rec, o.scenario.obstacles, goals, o.result.plant.r, out / "snapshots.png",
                                       title=title, extra_indices=reach))
        files.append(pl.plot_actuators(rec, o.result.plant.q_min, o.result.plant.q_max, out / "actuators.png",
                                       title=title + ": actuators against their limits"))
        files.append(pl.plot_timeseries(rec, goals, rec.goal_index if np.all(rec.goal_index[:-1] >= 0)
                                        else np.zeros(rec.n, dtype=int), o.d_tip, o.d_body, o.result.dt,
                                        float(o.gains.r_gl), out / "timeseries.png", title=title))
    m = dict(o.metrics)
    m["outputs"] = [str(f) for f in files] + [str(out / "metrics.json")]
    p = out / "metrics.json"
    p.write_text(json.dumps(m, indent=2, default=_json_default) + "\n")
    files.append(p)
    o.files = files
    return files


def _json_default(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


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

    Raises
    ------
    ParameterError, ScenarioError, FMUError
        On bad inputs or an FMU failure (then the recorded part is written to ``out`` first).
    """
    try:
        o = execute(scenario, controller, fmi, params, ideal, fmu, progress=progress)
    except Exception as exc:
        partial = getattr(exc, "outcome", None)
        if partial is not None and out is not None:
            write_outputs(partial, out, plots=False)
        raise
    if out is not None:
        write_outputs(o, out, plots=plots)
    return o.metrics


# --------------------------------------------------------------------------- printing


def _fmt(v: Any, unit: str = "", scale: float = 1.0, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)) and scale == 1.0:
        return str(v)
    try:
        return f"{float(v) * scale:.{digits}g}{unit}"
    except (TypeError, ValueError):
        return str(v)


_TABLE_COLUMNS: tuple[tuple[str, str, Callable[[dict[str, Any]], str]], ...] = (
    ("scenario", "scenario", lambda m: str(m.get("scenario"))),
    ("ctrl", "controller", lambda m: str(m.get("controller"))),
    ("goals", "goals reached", lambda m: f"{m.get('goals_reached')}/{m.get('goals_total')}"),
    ("success", "success", lambda m: _fmt(m.get("success"))),
    ("collision", "collision", lambda m: _fmt(m.get("collision"))),
    ("stalled", "stalled", lambda m: _fmt(m.get("stalled"))),
    ("t_goals [s]", "time to goals", lambda m: ",".join(_fmt(t, digits=3) for t in (m.get("time_to_goals_s") or []))),
    ("err [mm]", "final error", lambda m: _fmt(m.get("final_error_m"), scale=1e3)),
    ("tip clr [mm]", "min tip clearance", lambda m: _fmt(m.get("min_tip_clearance_m"), scale=1e3)),
    ("body clr [mm]", "min body clearance", lambda m: _fmt(m.get("min_body_clearance_m"), scale=1e3)),
    ("path [m]", "path length", lambda m: _fmt(m.get("path_length_m"))),
    ("jerk", "jerk integral", lambda m: _fmt(m.get("jerk_integral"))),
    ("length [mm]", "length band", lambda m: f"{_fmt(m.get('length_min_m'), scale=1e3)}-{_fmt(m.get('length_max_m'), scale=1e3)}"),
    ("sat [s]", "actuator saturation", lambda m: _fmt(m.get("actuator_saturation_s"))),
    ("steps", "steps", lambda m: str(m.get("steps"))),
    ("wall [s]", "wall time", lambda m: _fmt(m.get("wall_time_s"))),
    ("steps/s", "steps per second", lambda m: "-" if m.get("steps_per_s") is None else f"{m['steps_per_s']:.0f}"),
)


def format_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """A plain-text table of the main metrics, one row per run."""
    head = [c[0] for c in _TABLE_COLUMNS]
    body = [[c[2](dict(m)) for c in _TABLE_COLUMNS] for m in rows]
    w = [max(len(h), *(len(r[i]) for r in body)) if body else len(h) for i, h in enumerate(head)]
    line = lambda cells: "  ".join(c.ljust(w[i]) for i, c in enumerate(cells)).rstrip()  # noqa: E731
    return "\n".join([line(head), line(["-" * x for x in w])] + [line(r) for r in body])


def _summary(m: Mapping[str, Any]) -> str:
    lines = [format_table([m])]
    if m.get("error"):
        lines.append(f"run ended early: {m['error']}")
    lines.append(f"length band {_fmt(m.get('length_band_m'), ' m')} ({_fmt(m.get('length_band_rel'), scale=100)} % of l0); "
                 f"state at a limit {_fmt(m.get('state_at_limit_s'), ' s')}; "
                 f"longest stall {_fmt(m.get('longest_stall_s'), ' s')}")
    return "\n".join(lines)


# --------------------------------------------------------------------------- CLI


def _default_out(*parts: str) -> Path:
    return Path("out").joinpath(*parts)


def cli_run(args: argparse.Namespace) -> int:
    """``softarm run SCENARIO``: co-simulate, write the results, print the metrics."""
    sc = _load_scenario(args.scenario)
    fmu = getattr(args, "fmu", None)
    if fmu is not None and not Path(fmu).is_file() and not Path(fmu).is_dir():
        raise FMUError(f"--fmu {fmu!r} does not exist; expected an .fmu file with the SoftArm interface")
    out = Path(args.out) if args.out else _default_out("run", f"{sc.name}-{args.controller}")
    try:
        m = run_scenario(sc, args.controller, int(args.fmi), args.param, args.ideal, fmu, out,
                         plots=not args.no_plots, progress=sys.stderr.isatty())
    except SoftArmError as exc:
        if getattr(exc, "outcome", None) is not None:
            print(f"softarm run: the recorded part ({exc.outcome.result.steps} steps) is in {out}",  # type: ignore[attr-defined]
                  file=sys.stderr)
        raise
    print(_summary(m))
    print(f"results in {out}/ (metrics.json, trajectory.csv"
          + ("" if args.no_plots else ", snapshots.png, actuators.png, timeseries.png") + ")")
    return 0


def _available(module: str) -> bool:
    import importlib.util

    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def _demo_validate(paths: Sequence[Path]) -> list[str]:
    """Brief validation of the FMUs; returns the names of failed checks (missing tools are skipped)."""
    try:
        from ..fmu import validate as val
    except ImportError:
        print("validation: softarm_fmu.fmu.validate is not available; skipped")
        return []
    checks = [("fmpy validate", val.check_fmpy, "fmpy")]
    if _available("fmu_manipulation_toolbox"):
        checks.append(("fmutool -check", val.check_fmutool, "fmu_manipulation_toolbox"))
    else:
        print("validation: fmutool (fmu-manipulation-toolbox) is not installed; its check is skipped "
              "(pip install -e '.[validate]')")
    if _available("libcosimpy"):
        checks.append(("libcosimpy", val.check_libcosim, "libcosimpy"))
    else:
        print("validation: libcosimpy is not installed; its check is skipped (pip install -e '.[validate]')")
    failed = []
    for p in paths:
        for name, fn, _ in checks:
            v = fn(Path(p))
            print("  " + v.line()[:160])
            if v.failed:
                failed.append(f"{Path(p).name}: {name}")
    return failed


#: The demo's runs: (scenario, controller, what the paper claims).
DEMO_RUNS: tuple[tuple[str, str, str], ...] = (
    ("fig5", "efp", "stalls short of the goal"),
    ("fig5", "mfi", "reaches the goal without collision"),
    ("fig7", "mfi", "reaches every goal in order without collision"),
)


def _expectation_met(scenario: str, controller: str, m: Mapping[str, Any]) -> bool:
    if controller == "efp" and scenario == "fig5":
        return bool(m.get("stalled")) and m.get("goals_reached", 0) < m.get("goals_total", 1)
    return bool(m.get("success"))


def _demo_run(scen: str, ctrl: str, fmu: Path, out: Path | None, plots: bool) -> dict[str, Any]:
    """One demo run; an FMU failure becomes a row with ``error`` (its recorded part is kept)."""
    try:
        return run_scenario(scen, ctrl, 2, None, False, fmu, out, plots=plots)
    except FMUError as exc:
        partial = getattr(exc, "outcome", None)
        m = dict(partial.metrics) if partial is not None else {"scenario": scen, "controller": ctrl}
        m["error"] = f"FMUError: {exc}"
        return m


def cli_demo(args: argparse.Namespace) -> int:
    """``softarm demo``: build and validate the FMUs, run fig5 (EFP, MFI) and fig7 (MFI), print a table."""
    from ..fmu.build import build_fmu

    out = Path(args.out) if getattr(args, "out", None) else _default_out("demo")
    print("1. building the SoftArm FMUs (incremental)")
    paths = {v: build_fmu(v) for v in (2, 3)}
    for v, p in paths.items():
        print(f"  FMI {v}.0: {p}")
    print("2. validating them")
    failed = _demo_validate(list(paths.values()))
    print("3. co-simulating (FMI 2.0, default actuator dynamics)")
    rows = []
    ok = []
    for scen, ctrl, claim in DEMO_RUNS:
        d = out / f"{scen}-{ctrl}"
        m = _demo_run(scen, ctrl, paths[2], d, plots=True)
        rows.append(m)
        met = not m.get("error") and _expectation_met(scen, ctrl, m)
        ok.append(met)
        print(f"  {scen} {ctrl.upper()}: paper: {claim} -> {'as claimed' if met else 'NOT as claimed'} "
              f"({m.get('goals_reached')}/{m.get('goals_total')} goals, stalled {_fmt(m.get('stalled'))}, "
              f"collision {_fmt(m.get('collision'))}, {m.get('steps')} steps in {_fmt(m.get('wall_time_s'))} s)"
              + (f"; run failed: {m['error'].splitlines()[0]}" if m.get("error") else ""))
    # FMI 3.0 cross-check: the same closed loop through the other FMU
    m2 = rows[1]
    m3 = _demo_run("fig5", "mfi", paths[3], None, plots=False)
    same = (m3.get("steps") == m2.get("steps") and m3.get("path_length_m") is not None
            and m2.get("path_length_m") is not None)
    dev = abs(m3["path_length_m"] - m2["path_length_m"]) if same else float("nan")
    print(f"  fig5 MFI through FMI 3.0: {m3.get('goals_reached')}/{m3.get('goals_total')} goals, "
          f"{m3.get('steps')} steps (FMI 2.0: {m2.get('steps')}), path length differs from FMI 2.0 by {dev:.3g} m")
    print()
    print(format_table(rows))
    print()
    print(f"pictures and data: {out}/<scenario>-<controller>/ "
          "(snapshots.png, actuators.png, timeseries.png, metrics.json, trajectory.csv)")
    summary = out / "summary.json"
    summary.write_text(json.dumps({"runs": rows, "fmi3_fig5_mfi": m3, "validation_failed": failed},
                                  indent=2, default=_json_default) + "\n")
    print(f"summary: {summary}")
    if failed:
        print(f"validation FAILED: {', '.join(failed)}")
    if not all(ok):
        print("some runs did NOT behave as the paper claims (see above)")
    return 0 if (not failed and all(ok)) else 1
