"""Writing one run's results: ``metrics.json``, ``trajectory.csv`` and the pictures.

``trajectory.csv`` has one row per sample (every ``dt``): ``t``; the actuator
states ``q_*`` and the set-points sent ``q_cmd_*`` (base_x, base_y, f1, f2, f3, p;
NaN on the last row, where nothing was sent); ``x_tip_*``; ``length``; ``kappa``;
the controller's ``goal_index``, ``dist_goal`` (to that goal), commanded tip
velocity ``xdot_*`` and sensed obstacle vector ``r_o_*`` (NaN when nothing is in
range); ``tip_clearance`` and ``body_clearance`` (signed distances, the body's
minus ``r``; only with obstacles); the backbone points ``body_I_*`` (I = 0 at the
base to N-1 at the tip).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..outdir import json_safe, staged_dir
from ..variables import ACTUATORS

if TYPE_CHECKING:  # pragma: no cover
    from .run import RunOutcome

__all__ = ["write_outputs", "json_default", "trajectory_table", "RUN_FILES", "write_json"]

#: The files a run writes into its folder.
RUN_FILES = frozenset({"metrics.json", "trajectory.csv", "snapshots.png", "actuators.png", "timeseries.png"})


def _goals_arrays(scenario: Any) -> tuple[np.ndarray, np.ndarray]:
    from .run import goals_arrays

    return goals_arrays(scenario)


#: Recorded channels not written to trajectory.csv (matrices; the metrics use them).
_NOT_IN_TABLE = ("J", "J_body")
_AXES = "xyz"


def _columns(name: str, a: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """``name`` (a scalar channel) or ``name_x``, ``name_y`` ... / ``name_0`` ... for a vector channel."""
    a = np.asarray(a)
    if a.ndim == 1:
        return [(name, a)]
    flat = a.reshape(a.shape[0], -1)
    if flat.shape[1] == 3:
        return [(f"{name}_{c}", flat[:, j]) for j, c in enumerate(_AXES)]
    return [(f"{name}_{j}", flat[:, j]) for j in range(flat.shape[1])]


def trajectory_table(o: "RunOutcome") -> tuple[list[str], np.ndarray]:
    """Column names and data of ``trajectory.csv`` (see the module docstring)."""
    rec = o.result.rec
    goals, _ = _goals_arrays(o.scenario)
    n = rec.n
    ch = rec.channels
    cols: list[tuple[str, np.ndarray]] = [("t", rec.t)]
    cols += [(f"q_{a}", rec.q[:, j]) for j, a in enumerate(ACTUATORS)]
    cols += [(f"q_cmd_{a}", rec.q_cmd[:, j]) for j, a in enumerate(ACTUATORS)]
    cols += [(f"x_tip_{c}", rec.x_tip[:, j]) for j, c in enumerate(_AXES)]
    cols += [("length", rec.length), ("kappa", rec.kappa)]
    written = {"q", "q_cmd", "x_tip", "length", "kappa", "body", *_NOT_IN_TABLE}
    if "goal_index" in ch:
        gi = np.asarray(ch["goal_index"])
        gsafe = np.clip(gi, 0, max(len(goals) - 1, 0))
        d_goal = np.linalg.norm(rec.x_tip - goals[gsafe], axis=1) if len(goals) else np.full(n, np.nan)
        cols += [("goal_index", gi.astype(float)), ("dist_goal", d_goal)]
        written.add("goal_index")
    for name, a in ch.items():  # the telemetry and any further plant output, in recorded order
        if name not in written:
            cols += _columns(name, a)
    if o.d_tip is not None:
        cols += [("tip_clearance", o.d_tip), ("body_clearance", o.d_body)]
    for i in range(rec.body.shape[1]):
        cols += [(f"body_{i}_{c}", rec.body[:, i, j]) for j, c in enumerate(_AXES)]
    names = [c[0] for c in cols]
    data = np.column_stack([np.asarray(c[1], dtype=float) for c in cols]) if n else np.zeros((0, len(cols)))
    return names, data


def write_outputs(o: "RunOutcome", out: str | Path, plots: bool = True) -> list[Path]:
    """Write ``metrics.json``, ``trajectory.csv`` and (optionally) the pictures; replace ``out`` by them.

    The files are written into a temporary folder beside ``out`` that then takes the place
    of ``out`` as a whole (:func:`softarm_fmu.outdir.staged_dir`), so no file of an earlier
    result (a picture after ``--no-plots``) remains beside the new ones, and an interrupt
    while writing leaves the old folder as it was.  ``metrics.json`` has ``"complete"``
    (``false`` for the recorded part of a run that ended early) and non-finite numbers as
    ``null`` (strict JSON) and ``outputs``, the names of the files in its folder.  Returns the paths as they are after the replacement.
    """
    out = Path(out)
    files: list[str] = []
    with staged_dir(out) as stage:
        names, data = trajectory_table(o)
        np.savetxt(stage / "trajectory.csv", data, delimiter=",", header=",".join(names), comments="",
                   fmt="%.10g")
        files.append("trajectory.csv")
        rec = o.result.rec
        if plots and rec.n and o.result.plant is not None:
            from ..evaluation import plots as pl

            goals, _ = _goals_arrays(o.scenario)
            title = f"{o.scenario.name}: {o.controller.upper()} (FMI {o.metrics.get('fmi_version')})"
            reach = [int(round(t / o.result.dt)) for t in (o.metrics.get("time_to_goals_s") or []) if t is not None]
            pl.plot_snapshots(rec, o.scenario.obstacles, goals, o.result.plant.r, stage / "snapshots.png",
                              title=title, extra_indices=reach)
            pl.plot_actuators(rec, o.result.plant.q_min, o.result.plant.q_max, stage / "actuators.png",
                              title=title + ": actuators against their limits")
            gi = rec.channels.get("goal_index")
            pl.plot_timeseries(rec, goals, gi if gi is not None and np.all(gi[:-1] >= 0)
                               else np.zeros(rec.n, dtype=int), o.d_tip, o.d_body, o.result.dt,
                               float(o.gains.r_gl), stage / "timeseries.png", title=title)
            files += ["snapshots.png", "actuators.png", "timeseries.png"]
        files.append("metrics.json")
        m = dict(o.metrics)
        m.setdefault("complete", o.result.error is None)
        m["outputs"] = list(files)  # names in the folder of metrics.json (it may be moved)
        write_json(stage / "metrics.json", m)
    return [out / f for f in files]


def write_json(path: str | Path, obj: Any, indent: int = 2) -> None:
    """Strict JSON: numpy values as Python ones, NaN and infinities as ``null``."""
    Path(path).write_text(json.dumps(json_safe(obj), indent=indent, allow_nan=False,
                                     default=json_default) + "\n")


def json_default(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")
