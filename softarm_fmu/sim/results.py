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

from ..variables import ACTUATORS

if TYPE_CHECKING:  # pragma: no cover
    from .run import RunOutcome

__all__ = ["write_outputs", "json_default", "trajectory_table"]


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
    """Write ``metrics.json``, ``trajectory.csv`` and (optionally) the pictures into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    names, data = trajectory_table(o)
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
        gi = rec.channels.get("goal_index")
        files.append(pl.plot_timeseries(rec, goals, gi if gi is not None and np.all(gi[:-1] >= 0)
                                        else np.zeros(rec.n, dtype=int), o.d_tip, o.d_body, o.result.dt,
                                        float(o.gains.r_gl), out / "timeseries.png", title=title))
    m = dict(o.metrics)
    m["outputs"] = [str(f) for f in files] + [str(out / "metrics.json")]
    p = out / "metrics.json"
    p.write_text(json.dumps(m, indent=2, default=json_default) + "\n")
    files.append(p)
    return files


def json_default(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")
