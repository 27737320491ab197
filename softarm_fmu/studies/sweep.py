"""``softarm sweep``: a grid of parameter values, each cell run on every scene; success and time maps.

::

    softarm sweep fig5 --param K_P=2:12:6 --param c=0.5,1.5,3
    softarm sweep --env paper --seeds 20 --param K_P=2:12:6 --param c=0.5,1.5,3 \\
        --param plant.tau[6]=0.05,0.1,0.2 --workers 2          # or --dask / --scheduler tcp://HOST:PORT

Each ``--param NAME=VALUES`` names a controller gain or a ``plant.`` FMU parameter, as
for ``softarm run`` (:mod:`softarm_fmu.sim.params`), with VALUES

* ``start:stop:count`` -- ``count`` evenly spaced numbers from ``start`` to ``stop``
  inclusive (``numpy.linspace``; ``count`` a positive integer);
* ``v1,v2,...`` -- these values;
* ``v`` -- one value: a constant applied to every cell (a vector constant of a
  ``plant.`` parameter is written with ``;``: ``plant.q_max=1;1;5;5;5;2.5e5``).

The cells are the cartesian product of the swept (more than one value) parameters, in
the order given (the first parameter varies slowest).  Each cell runs on every scene: a
named scenario (``fig5``, a TOML file) is one scene, ``--env NAME --seeds N`` the N
seeded environments ``0..N-1`` of a bench distribution
(:mod:`softarm_fmu.evaluation.environments`).  A run's parameters are the ``--param``
items in the order given, each with its value in the cell, so a cell is reproduced
by ``softarm run SCENARIO --param NAME=VALUE ...`` with those values.

A run is a success when it reaches every goal and :func:`softarm_fmu.studies.bench.failure_cause`
finds no failure (no tip or body collision, including a plate crossed between samples);
its time to goal is when the last goal was reached.  Written into ``--out`` (default
``out/sweep``):

* ``cells.csv`` (and ``cells.parquet`` when pyarrow is importable): one row per cell --
  the parameter values, ``runs``, ``successes``, ``success_rate``, its Wilson 95 %
  interval ``wilson_lo``/``wilson_hi``, ``median_time_to_goal_s`` (over the successful
  runs), ``errors`` and the count of every failure cause;
* ``runs.csv`` (and ``runs.parquet``): one row per run;
* ``success_rate.png`` and ``median_time_to_goal.png``: heat maps over the first two
  swept parameters (one panel per combination of any further swept ones), every cell
  annotated (success: ``k/n`` and the Wilson interval); ``heatmaps.json``: the values drawn;
* ``sweep.json``: the parameters, scenes, controller, executor and wall time.

Runs execute through :func:`softarm_fmu.studies.executors.run_tasks` (serial, ``--workers K``
processes, or Dask); a run that raises is a row with its ``error``.
"""
from __future__ import annotations

import argparse
import csv
import itertools
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from ..errors import ParameterError, RunInterrupted, SoftArmError
from ..evaluation.metrics import wilson_interval
from .executors import DaskOptions, describe_executor, error_message, run_tasks

__all__ = [
    "Axis",
    "SweepTask",
    "parse_axis",
    "parse_axes",
    "grid",
    "run_sweep",
    "summarise_cells",
    "heatmap_grids",
    "heatmap_figures",
    "write_sweep",
    "cli_sweep",
    "FAILURES",
]

#: Failure causes counted per cell (those of ``softarm bench``).
FAILURES: tuple[str, ...] = ("error", "tip_collision", "body_collision", "stall", "stopped_short", "timeout")

#: Columns of ``runs.csv`` after the parameter columns.
RUN_COLUMNS: tuple[str, ...] = (
    "scene", "seed", "controller", "avoidance", "success", "failure", "time_to_goal_s", "goals_reached", "goals_total",
    "final_error_m", "min_tip_clearance_m", "min_body_clearance_m", "tip_path_min_clearance_m",
    "collided_with", "stalled", "sim_time_s", "steps", "wall_time_s", "error",
)


# --------------------------------------------------------------------------- parameter grid


@dataclass(frozen=True)
class Axis:
    """One ``--param NAME=VALUES``: the value strings passed on, and their numbers (``None`` if not one)."""

    name: str
    values: tuple[str, ...]
    item: str = ""

    @property
    def swept(self) -> bool:
        return len(self.values) > 1

    @property
    def numbers(self) -> tuple[float | None, ...]:
        return tuple(_number(v) for v in self.values)

    def column(self, value: str) -> float | str:
        """The table value of ``value``: its number where it is one, else the text."""
        x = _number(value)
        return value if x is None else x


def _number(text: str) -> float | None:
    try:
        x = float(text)
    except ValueError:
        return None
    return x if math.isfinite(x) else None


def _num(item: str, what: str, text: str) -> float:
    x = _number(text.strip())
    if x is None:
        raise ParameterError(f"--param {item!r}: {what} {text.strip()!r} is not a finite number")
    return x


def parse_axis(item: str) -> Axis:
    """Parse one ``NAME=VALUES`` item (see the module docstring).

    Raises
    ------
    ParameterError
        Naming the item: no ``=``, an empty name or value, a range that is not
        ``start:stop:count`` with numbers and a positive integer count, an empty list element.
    """
    text = str(item)
    if "=" not in text:
        raise ParameterError(f"--param {text!r}: expected NAME=VALUES (start:stop:count, a comma list or one value)")
    name, spec = (p.strip() for p in text.split("=", 1))
    if not name:
        raise ParameterError(f"--param {text!r}: empty parameter name")
    if not spec:
        raise ParameterError(f"--param {text!r}: no value")
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise ParameterError(f"--param {text!r}: a range is start:stop:count, got {len(parts)} fields")
        a = _num(text, "range start", parts[0])
        b = _num(text, "range stop", parts[1])
        try:
            n = int(parts[2].strip())
        except ValueError:
            raise ParameterError(f"--param {text!r}: range count {parts[2].strip()!r} is not an integer") from None
        if n < 1:
            raise ParameterError(f"--param {text!r}: range count must be at least 1, got {n}")
        import numpy as np

        vals = [a] if n == 1 else [float(v) for v in np.linspace(a, b, n)]
        return Axis(name, tuple(repr(float(v)) for v in vals), text)
    vals = [v.strip() for v in spec.split(",")]
    if any(not v for v in vals):
        raise ParameterError(f"--param {text!r}: empty element in the list {spec!r}")
    if len(set(vals)) != len(vals):
        raise ParameterError(f"--param {text!r}: a value is listed twice")
    return Axis(name, tuple(vals), text)


def parse_axes(items: Sequence[str]) -> list[Axis]:
    """Parse every ``--param`` item; a name given twice is a :class:`ParameterError`."""
    axes = [parse_axis(it) for it in items]
    seen: dict[str, str] = {}
    for ax in axes:
        if ax.name in seen:
            raise ParameterError(f"--param {ax.item!r}: {ax.name!r} is already given by {seen[ax.name]!r}")
        seen[ax.name] = ax.item
    return axes


def grid(axes: Sequence[Axis]) -> list[dict[str, str]]:
    """The cells: every combination of the values, the first parameter varying slowest."""
    return [dict(zip([a.name for a in axes], combo)) for combo in itertools.product(*[a.values for a in axes])]


def check_axes(axes: Sequence[Axis], fmu: Any) -> None:
    """Every value of every parameter is a valid gain or plant parameter, in range
    (:func:`~softarm_fmu.sim.params.check_plant_parameters`, as ``softarm run`` and ``softarm
    bench`` check them), and so is every cell's combination (``q_min <= q_max``): a
    :class:`ParameterError` naming the item or the cell, before any run.
    """
    from ..controller.gains import gains_from_overrides
    from ..sim.params import check_plant_parameters, parse_params

    def check(items: list[str]) -> None:
        g, plant = parse_params(items)
        gains_from_overrides(g)
        if plant:
            check_plant_parameters(fmu, plant)

    for ax in axes:
        for v in ax.values:
            try:
                check([f"{ax.name}={v}"])
            except SoftArmError as exc:
                raise ParameterError(f"--param {ax.item!r}: {exc}") from None
    for cell in grid(axes):
        items = [f"{k}={v}" for k, v in cell.items()]
        try:
            check(items)
        except SoftArmError as exc:
            raise ParameterError(f"the cell {' '.join(items)}: {exc}") from None


# --------------------------------------------------------------------------- one run (worker side)


@dataclass(frozen=True)
class SweepTask:
    """One run: a cell's parameters on one scene."""

    cell: int
    columns: tuple[tuple[str, Any], ...]
    params: tuple[str, ...]
    controller: str
    scenario: Any = None  # a Scenario (a named scene), or None with ``env``
    env: str | None = None
    seed: int | None = None
    duration: float | None = None
    kinds: tuple[str, ...] = field(default=())
    engine: str = "python"
    avoidance: str = "tip"


def _scene(task: SweepTask) -> tuple[Any, tuple[str, ...]]:
    if task.env is not None:
        from .bench import _environment  # once per (seed, distribution, duration) per process, not per cell

        e = _environment(int(task.seed or 0), task.env, task.duration)
        return e.scenario, tuple(e.kinds)
    sc = task.scenario
    if task.duration is not None:
        from dataclasses import replace

        sc = replace(sc, duration=float(task.duration))
    return sc, tuple(task.kinds)


def _head(task: SweepTask, scene: str) -> dict[str, Any]:
    return {"cell": task.cell, **dict(task.columns), "scene": scene, "seed": task.seed, "controller": task.controller,
            "avoidance": task.avoidance}


def run_sweep_one(task: SweepTask) -> dict[str, Any]:
    """Run one cell on one scene in this (worker) process; one row of ``runs.csv``."""
    from .bench import collision_details, failure_cause, final_speed, run_guarded

    sc, kinds = _scene(task)
    row = _head(task, sc.name)
    # the FMUs the bench's initialiser loaded into this process (the cell's parameters are the task's)
    outcome, m = run_guarded(task.engine, sc, task.controller, task.params, task.avoidance)
    row.update({k: m.get(k) for k in RUN_COLUMNS if k in m and k not in row})
    row["error"] = m.get("error")
    row["collision"] = m.get("collision")
    if outcome is not None:
        row.update({k: v for k, v in collision_details(outcome, kinds).items()
                    if k in ("tip_collision", "body_collision", "tip_path_min_clearance_m", "collided_with")})
        row["final_speed_m_s"] = final_speed(outcome.result)
    row["failure"] = failure_cause(row)
    row["success"] = bool(m.get("success")) and row["failure"] is None
    t = m.get("time_to_goals_s") or []
    row["time_to_goal_s"] = float(t[-1]) if row["success"] and t and t[-1] is not None else None
    return row


def sweep_error_row(task: SweepTask, exc: BaseException) -> dict[str, Any]:
    """The row of a run that raised (or that the cluster gave up on)."""
    from ..evaluation.environments import scene_name

    name = task.scenario.name if task.scenario is not None else scene_name(str(task.env), int(task.seed or 0))
    return {**_head(task, name), "success": False, "failure": "error", "time_to_goal_s": None,
            "error": error_message(exc)}


# --------------------------------------------------------------------------- the study


def make_tasks(axes: Sequence[Axis], controller: str, scenario: Any = None, env: str | None = None,
               seeds: int = 1, duration: float | None = None, engine: str = "python",
               avoidance: str = "tip") -> list[SweepTask]:
    """Every cell on every scene (cell-major)."""
    tasks = []
    for i, cell in enumerate(grid(axes)):
        cols = tuple((a.name, a.column(cell[a.name])) for a in axes)
        params = tuple(f"{a.name}={cell[a.name]}" for a in axes)
        if env is not None:
            tasks += [SweepTask(i, cols, params, controller, env=env, seed=s, duration=duration, engine=engine,
                                avoidance=avoidance) for s in range(int(seeds))]
        else:
            tasks.append(SweepTask(i, cols, params, controller, scenario=scenario, duration=duration,
                                   engine=engine, avoidance=avoidance))
    return tasks


def run_sweep(axes: Sequence[Axis], fmu: str | Path, *, controller: str = "mfi", scenario: Any = None,
              env: str | None = None, seeds: int = 1, duration: float | None = None, workers: int = 1,
              dask: DaskOptions | None = None, progress: bool = True, engine: str = "python",
              nav_fmu: str | Path | None = None, avoidance: str = "tip") -> list[dict[str, Any]]:
    """Run the sweep; one row per (cell, scene), in cell then scene order.

    ``scenario`` (a name, TOML path or Scenario) or ``env`` (a distribution, with ``seeds``).
    ``engine`` ``"c"``: the controller FMU SoftArmNav (``nav_fmu``, default the built one of the
    plant's FMI version) in place of the Python controller, as ``softarm bench --engine c``
    (:func:`softarm_fmu.studies.bench.run_bench`), also through Dask.  ``avoidance``: ``"tip"``
    (the paper's, the default) or ``"body"`` (docs/body_avoidance.md) for every run; a cell is
    recomputed by ``softarm run SCENE --param ... --avoidance`` of the same mode.
    """
    from ..controller.core import AVOIDANCE_MODES
    from .bench import _init_worker, check_engine, default_nav_fmu

    if avoidance not in AVOIDANCE_MODES:
        raise ParameterError(f"--avoidance {avoidance!r}: expected one of {list(AVOIDANCE_MODES)}")
    check_engine(engine, (avoidance,))
    if (scenario is None) == (env is None):
        raise ParameterError("a sweep needs a scenario or --env NAME, not both")
    from ..evaluation.environments import check_duration

    duration = check_duration(duration)  # before any run: not one error row per run
    if env is not None:
        from ..evaluation.environments import resolve_spec

        resolve_spec(env)
        if int(seeds) < 1:
            raise ParameterError(f"--seeds {seeds}: expected at least 1 scene")
    elif isinstance(scenario, (str, Path)):
        from ..world.scenario import load_scenario

        scenario = load_scenario(scenario)
    if controller not in ("mfi", "efp"):
        raise ParameterError(f"controller {controller!r} is not one of 'mfi', 'efp'")
    files: tuple[str, ...] = ()
    if engine == "c":  # the controller FMU too (shipped to Dask workers with the plant's)
        files = (str(nav_fmu) if nav_fmu is not None else str(default_nav_fmu(fmu)),)
    tasks = make_tasks(axes, controller, scenario, env, seeds, duration, engine, avoidance)
    from ..world import tube_kernel

    tube_kernel.library()  # compiled here once, not by every pool process at the same time
    return run_tasks(run_sweep_one, tasks, fmu, (), init=_init_worker, error_row=sweep_error_row,
                     workers=workers, dask=dask, progress=progress, desc="sweep", files=files)


def summarise_cells(rows: Sequence[dict[str, Any]], axes: Sequence[Axis]) -> list[dict[str, Any]]:
    """One row per cell: values, runs, successes, success rate with its Wilson 95 % interval, median time."""
    import numpy as np

    cells: dict[int, list[dict[str, Any]]] = {}
    for r in rows:
        cells.setdefault(int(r["cell"]), []).append(r)
    out = []
    for c in sorted(cells):
        rs = cells[c]
        n = len(rs)
        k = sum(bool(r.get("success")) for r in rs)
        lo, hi = wilson_interval(k, n)
        times = [float(r["time_to_goal_s"]) for r in rs if r.get("success") and r.get("time_to_goal_s") is not None]
        fails = [r.get("failure") for r in rs]
        out.append({
            "cell": c, **{a.name: rs[0].get(a.name) for a in axes},
            "runs": n, "successes": k, "success_rate": k / n if n else None, "wilson_lo": lo, "wilson_hi": hi,
            "median_time_to_goal_s": float(np.median(times)) if times else None,
            "errors": sum(bool(r.get("error")) for r in rs),
            **{f"n_{f}": fails.count(f) for f in FAILURES},
        })
    return out


def heatmap_grids(cells: Sequence[dict[str, Any]], axes: Sequence[Axis]) -> dict[str, Any]:
    """The values the heat maps draw: x = first swept parameter, y = second (or one row), one panel per
    combination of the further swept ones; arrays indexed ``[y][x]``, ``None`` where undefined."""
    swept = [a for a in axes if a.swept]
    if not swept:
        return {"x": None, "y": None, "panels": []}
    ax_x = swept[0]
    ax_y = swept[1] if len(swept) > 1 else None
    rest = swept[2:]
    xs = [ax_x.column(v) for v in ax_x.values]
    ys = [ax_y.column(v) for v in ax_y.values] if ax_y is not None else [None]
    panels = []
    for combo in itertools.product(*[[a.column(v) for v in a.values] for a in rest]):
        fixed = dict(zip([a.name for a in rest], combo))
        sel = [c for c in cells if all(c[k] == v for k, v in fixed.items())]
        pan: dict[str, Any] = {"fixed": fixed}
        for key in ("success_rate", "wilson_lo", "wilson_hi", "median_time_to_goal_s", "successes", "runs"):
            g = [[None] * len(xs) for _ in ys]
            for c in sel:
                j = xs.index(c[ax_x.name])
                i = ys.index(c[ax_y.name]) if ax_y is not None else 0
                g[i][j] = c[key]
            pan[key] = g
        panels.append(pan)
    return {"x": {"name": ax_x.name, "values": xs}, "y": {"name": ax_y.name, "values": ys} if ax_y else None,
            "panels": panels}


def heatmap_figures(grids: dict[str, Any]) -> dict[str, Any]:
    """Matplotlib figures ``{"success_rate": fig, "median_time_to_goal": fig}`` of :func:`heatmap_grids`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    if not grids["panels"]:
        return {}
    xs = grids["x"]["values"]
    ys = grids["y"]["values"] if grids["y"] else [None]
    npan = len(grids["panels"])
    ncol = min(3, npan)
    nrow = math.ceil(npan / ncol)
    figs = {}
    for metric, key, cmap in (("success_rate", "success_rate", "viridis"),
                              ("median_time_to_goal", "median_time_to_goal_s", "magma_r")):
        fig, axs = plt.subplots(nrow, ncol, figsize=(1.2 + 1.15 * len(xs) * ncol, 0.9 + 0.85 * len(ys) * nrow),
                                squeeze=False, constrained_layout=True)
        vals = [v for p in grids["panels"] for row in p[key] for v in row if v is not None]
        vmin, vmax = ((0.0, 1.0) if key == "success_rate" else
                      ((min(vals), max(vals)) if vals else (0.0, 1.0)))
        im = None
        for pi, pan in enumerate(grids["panels"]):
            ax = axs[pi // ncol][pi % ncol]
            a = np.array([[np.nan if v is None else float(v) for v in row] for row in pan[key]], dtype=float)
            im = ax.imshow(np.ma.masked_invalid(a), origin="lower", aspect="auto", cmap=cmap, vmin=vmin, vmax=vmax)
            for i in range(len(ys)):
                for j in range(len(xs)):
                    if key == "success_rate":
                        txt = (f"{pan['successes'][i][j]}/{pan['runs'][i][j]}\n"
                               f"[{pan['wilson_lo'][i][j]:.2f}, {pan['wilson_hi'][i][j]:.2f}]"
                               if pan["runs"][i][j] is not None else "")
                    else:
                        v = pan[key][i][j]
                        txt = "-" if v is None else f"{v:.2f} s"
                    ax.text(j, i, txt, ha="center", va="center", fontsize=7, color="w",
                            path_effects=_outline())
            ax.set_xticks(range(len(xs)), [_fmt(v) for v in xs])
            ax.set_xlabel(grids["x"]["name"])
            if grids["y"]:
                ax.set_yticks(range(len(ys)), [_fmt(v) for v in ys])
                ax.set_ylabel(grids["y"]["name"])
            else:
                ax.set_yticks([])
            if pan["fixed"]:
                ax.set_title(", ".join(f"{k} = {_fmt(v)}" for k, v in pan["fixed"].items()), fontsize=9)
        for pi in range(npan, nrow * ncol):
            axs[pi // ncol][pi % ncol].set_visible(False)
        if im is not None:
            fig.colorbar(im, ax=axs, label="success rate" if key == "success_rate" else "median time to goal [s]")
        fig.suptitle("success rate (k/n, Wilson 95 %)" if key == "success_rate"
                     else "median time to goal of the successful runs")
        figs[metric] = fig
    return figs


def _outline() -> list:
    from matplotlib import patheffects

    return [patheffects.withStroke(linewidth=1.5, foreground="k")]


def _fmt(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _csv_value(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v)
    return v


def _write_table(rows: Sequence[dict[str, Any]], keys: Sequence[str], path: Path) -> list[Path]:
    """``path`` (CSV) and, if pyarrow is importable, the same table as ``path.with_suffix('.parquet')``."""
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(keys), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: _csv_value(r.get(k)) for k in keys})
    os.replace(tmp, path)
    written = [path]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return written
    cols = {}
    for k in keys:
        vals = [r.get(k) for r in rows]
        if any(isinstance(v, (list, tuple, dict)) for v in vals):
            vals = [None if v is None else json.dumps(v) for v in vals]
        kinds = {type(v) for v in vals if v is not None}
        if kinds and kinds <= {int, float} and float in kinds:
            vals = [None if v is None else float(v) for v in vals]
        elif len(kinds) > 1:
            vals = [None if v is None else str(v) for v in vals]
        cols[k] = vals
    pq_path = path.with_suffix(".parquet")
    pq.write_table(pa.table(cols), str(pq_path) + ".part")
    os.replace(str(pq_path) + ".part", pq_path)
    return written + [pq_path]


def write_sweep(rows: Sequence[dict[str, Any]], axes: Sequence[Axis], out: str | Path, *,
                plots: bool = True, meta: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write the tables, heat maps and ``sweep.json`` into ``out``; returns ``{"cells": ..., "files": ...}``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = [a.name for a in axes]
    cells = summarise_cells(rows, axes)
    files: list[Path] = []
    files += _write_table(cells, ["cell", *names, "runs", "successes", "success_rate", "wilson_lo", "wilson_hi",
                                  "median_time_to_goal_s", "errors", *[f"n_{f}" for f in FAILURES]],
                          out / "cells.csv")
    files += _write_table(rows, ["cell", *names, *RUN_COLUMNS], out / "runs.csv")
    grids = heatmap_grids(cells, axes)
    (out / "heatmaps.json").write_text(json.dumps(grids, indent=1) + "\n")
    files.append(out / "heatmaps.json")
    if plots:
        import matplotlib.pyplot as plt

        for name, fig in heatmap_figures(grids).items():
            fig.savefig(out / f"{name}.png", dpi=120)
            plt.close(fig)
            files.append(out / f"{name}.png")
    doc = {"parameters": [{"name": a.name, "values": [a.column(v) for v in a.values], "item": a.item}
                          for a in axes], "cells": len(cells), "runs": len(rows), **(meta or {})}
    (out / "sweep.json").write_text(json.dumps(doc, indent=2) + "\n")
    files.append(out / "sweep.json")
    return {"cells": cells, "grids": grids, "files": files}


def format_cells(cells: Sequence[dict[str, Any]], axes: Sequence[Axis]) -> str:
    """The cells as aligned text lines (values, k/n, Wilson interval, median time)."""
    names = [a.name for a in axes if a.swept] or ["cell"]
    lines = ["  ".join(f"{n:>10}" for n in names) + "   success   Wilson 95 %     median t [s]"]
    for c in cells:
        vals = "  ".join(f"{_fmt(c.get(n)):>10}" for n in names)
        t = c["median_time_to_goal_s"]
        lines.append(f"{vals}   {c['successes']:>3}/{c['runs']:<3}  [{c['wilson_lo']:.2f}, {c['wilson_hi']:.2f}]"
                     f"    {'-' if t is None else format(t, '.2f')}")
    return "\n".join(lines)


#: What a sweep's output folder holds (an existing ``--out`` with anything else is refused).
SWEEP_FILES: tuple[str, ...] = ("cells.csv", "cells.parquet", "runs.csv", "runs.parquet", "heatmaps.json",
                                "sweep.json", "success_rate.png", "median_time_to_goal.png")


def cli_sweep(args: argparse.Namespace) -> int:
    """``softarm sweep SCENARIO|--env NAME [--seeds N] --param NAME=VALUES ...``."""
    from ..fmi import load_fmu
    from ..fmu.build import build_fmu
    from .executors import dask_options

    scenario = getattr(args, "scenario", None)
    env = getattr(args, "env", None)
    if (scenario is None) == (env is None):
        raise ParameterError("give a scenario (one scene) or --env NAME (--seeds scenes), not both")
    seeds = getattr(args, "seeds", None)
    if scenario is not None and seeds is not None:
        raise ParameterError("--seeds applies to --env only (a named scenario is one scene)")
    seeds = 10 if seeds is None else int(seeds)
    workers = int(getattr(args, "workers", 1) or 1)
    if workers < 1:
        raise ParameterError(f"--workers {workers}: expected at least 1")
    duration = getattr(args, "duration", None)
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ParameterError(f"--duration {duration}: expected a positive number of seconds")
    axes = parse_axes(list(getattr(args, "param", []) or []))
    dask = dask_options(args)
    fmi = int(getattr(args, "fmi", 2) or 2)
    fmu = build_fmu(fmi)
    check_axes(axes, load_fmu(fmu))
    from ..outdir import check_out_dir, staged_dir

    out = check_out_dir(Path(args.out) if getattr(args, "out", None) else Path("out") / "sweep",
                        allowed=SWEEP_FILES)  # before any run: a bad --out costs nothing
    t0 = time.perf_counter()
    engine = str(getattr(args, "engine", None) or "python")
    avoidance = str(getattr(args, "avoidance", None) or "tip")
    nav = None
    if engine == "c":
        from ..fmu.nav_build import build_nav_fmu
        from .bench import check_engine

        check_engine(engine, (avoidance,))
        nav = build_nav_fmu(fmi)
    try:
        rows = run_sweep(axes, fmu, controller=str(args.controller), scenario=scenario, env=env, seeds=seeds,
                         duration=duration, workers=workers, dask=dask, engine=engine,
                         progress=sys.stderr.isatty(),  # a bar only for a person watching
                         nav_fmu=nav, avoidance=avoidance)
    except (KeyboardInterrupt, RunInterrupted):  # Ctrl-C stops the sweep; nothing is written
        raise RunInterrupted(f"the runs were stopped; {out} is as it was", None) from None
    wall = time.perf_counter() - t0
    executor = describe_executor(dask, workers)
    meta = {"scene": scenario, "env": env, "seeds": seeds if env else None, "controller": str(args.controller),
            "fmi": fmi, "duration": duration, "executor": executor, "engine": engine, "avoidance": avoidance,
            "wall_time_s": wall}
    with staged_dir(out) as stage:  # the old complete result or the new one, never a mix
        res = write_sweep(rows, axes, stage, plots=not getattr(args, "no_plots", False), meta=meta)
    res["files"] = [out / Path(f).name for f in res["files"]]
    n_cells = len(res["cells"])
    print(f"sweep: {n_cells} cell(s) x {len(rows) // max(n_cells, 1)} scene(s) = {len(rows)} runs "
          f"({args.controller}, {avoidance} avoidance, {executor}) in {wall:.1f} s")
    print(format_cells(res["cells"], axes))
    print("files: " + ", ".join(str(p) for p in res["files"]))
    return 0
