"""``softarm run`` and ``softarm demo``: the commands around :func:`softarm_fmu.sim.run.run_scenario`."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from ..errors import FMUError, RunIncomplete, RunInterrupted
from ..outdir import check_out_dir, staged_dir
from ..evaluation.formatting import fmt as _fmt
from .results import RUN_FILES, write_json
from .run import _load_scenario, run_scenario

__all__ = ["format_table", "cli_run", "cli_demo", "DEMO_RUNS"]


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


def _default_out(*parts: str) -> Path:
    return Path("out").joinpath(*parts)


def cli_run(args: argparse.Namespace) -> int:
    """``softarm run SCENARIO``: co-simulate, write the results, print the metrics.

    ``--out`` is checked before the run and replaced as a whole when the results are
    written.  A run that ends early (an error, Ctrl-C) leaves its recorded part as the
    result in ``--out`` (``metrics.json`` with ``"complete": false``, ``trajectory.csv``)
    and raises :class:`~softarm_fmu.errors.RunIncomplete` / ``RunInterrupted`` with one line
    saying so (exit 2 / 130).
    """
    if str(args.scenario).endswith(".ssp"):  # an SSP archive: softarm_fmu.sim.ssp
        from .ssp import cli_run_ssp

        return cli_run_ssp(args)
    sc = _load_scenario(args.scenario)
    fmu = getattr(args, "fmu", None)
    if fmu is not None and not Path(fmu).is_file() and not Path(fmu).is_dir():
        raise FMUError(f"--fmu {fmu!r} does not exist; expected an .fmu file with the SoftArm interface")
    out = Path(args.out) if args.out else _default_out("run", f"{sc.name}-{args.controller}")
    check_out_dir(out, allowed=RUN_FILES)
    avoidance = getattr(args, "avoidance", None)
    if avoidance is None:  # not asked: body where the plant has its outputs, else tip with a note
        from .run import _fmu_file, resolve_avoidance

        fmu = _fmu_file(fmu, int(args.fmi))  # loaded once, used for the run too
        avoidance, note = resolve_avoidance(fmu, None)
        if note:
            print(f"softarm run: {note}", file=sys.stderr)
    try:
        m = run_scenario(sc, args.controller, int(args.fmi), args.param, args.ideal, fmu, out,
                         plots=not args.no_plots, progress=sys.stderr.isatty(), avoidance=avoidance)
    except RunIncomplete as exc:
        if exc.partial.result.rec.n == 0:
            kept = f"nothing was recorded; {out} is as it was"
            if isinstance(exc, RunInterrupted):
                raise RunInterrupted(f"before the first step; {kept}", exc.partial) from None
            raise RunIncomplete(f"{exc}; {kept}", exc.partial) from exc.__cause__
        kept = (f"the recorded part ({exc.partial.result.steps} steps, metrics.json with \"complete\": false, "
                f"trajectory.csv) is the result in {out}")
        if isinstance(exc, RunInterrupted):
            raise RunInterrupted(f"after {exc.partial.result.steps} steps; {kept}", exc.partial) from None
        raise RunIncomplete(f"{exc}; {kept}", exc.partial) from exc.__cause__
    except KeyboardInterrupt:
        raise RunInterrupted(f"before the results were complete; {out} is as it was", None) from None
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
    except RunInterrupted:
        raise
    except RunIncomplete as exc:
        m = dict(exc.partial.metrics)
        m["error"] = f"{type(exc.__cause__).__name__}: {exc.__cause__}"
        return m
    except FMUError as exc:
        return {"scenario": scen, "controller": ctrl, "error": f"FMUError: {exc}"}


def cli_demo(args: argparse.Namespace) -> int:
    """``softarm demo``: build and validate the FMUs, run fig5 (EFP, MFI) and fig7 (MFI), print a table.

    ``--out`` is checked first and replaced as a whole at the end (interrupted: left as it was).
    """
    out = Path(args.out) if getattr(args, "out", None) else _default_out("demo")
    allowed = {"summary.json", *(f"{scen}-{ctrl}" for scen, ctrl, _ in DEMO_RUNS)}
    check_out_dir(out, allowed=allowed)
    try:
        with staged_dir(out) as stage:
            return _demo(out, stage)
    except (KeyboardInterrupt, RunInterrupted):
        raise RunInterrupted(f"{out} is as it was", None) from None


def _demo(out: Path, stage: Path) -> int:
    """The demo, writing into ``stage`` (which becomes ``out`` when it returns)."""
    from ..fmu.build import build_fmu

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
        d = stage / f"{scen}-{ctrl}"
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
    write_json(stage / "summary.json", {"runs": rows, "fmi3_fig5_mfi": m3, "validation_failed": failed})
    print(f"summary: {out / 'summary.json'}")
    if failed:
        print(f"validation FAILED: {', '.join(failed)}")
    if not all(ok):
        print("some runs did NOT behave as the paper claims (see above)")
    return 0 if (not failed and all(ok)) else 1
