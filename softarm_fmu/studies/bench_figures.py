"""The pictures ``softarm bench`` writes next to its tables: every run's outcome, and a gallery of
the method's failures.

``outcomes.png`` (:func:`~softarm_fmu.evaluation.bench_plots.plot_outcomes`) shows, per controller
and avoidance mode, the share of runs that succeeded and of each failure cause.
``failures.png`` shows up to :data:`GALLERY_SIZE` failed runs of MFI (the paper's method), taken
in turn from each avoidance mode of the bench and each failure cause (so that every kind of
failure seen is shown, the lowest seeds first), each re-run in this process to get its recording (the
bench keeps rows, not recordings; a run's row does not depend on where it ran, so the re-run
is that run) and drawn at the moment that decided it: the deepest contact of a collision, the
end of a run that stopped short, stalled or timed out.  ``failures.json`` lists the runs drawn
(seed, mode, cause, whether the re-run reproduced the row's steps and outcome, the ``softarm run``
command that recomputes it), and MFI's runs and failures per cause in each mode.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence

__all__ = ["GALLERY_SIZE", "FIGURE_FILES", "choose_failures", "write_bench_figures"]

#: Most failed runs drawn in ``failures.png``.
GALLERY_SIZE = 8
#: The files :func:`write_bench_figures` writes.
FIGURE_FILES = ("outcomes.png", "failures.png", "failures.json")
#: Failure causes with a decisive contact (the arm is drawn there).
_CONTACT = ("tip_collision", "body_collision")


def choose_failures(rows: Sequence[dict[str, Any]], modes: Sequence[str], controller: str = "mfi",
                    limit: int = GALLERY_SIZE) -> list[dict[str, Any]]:
    """Up to ``limit`` failed runs of ``controller``: in each round one of every (mode, cause)
    pair in turn (``modes`` in their order, the causes in that of
    :data:`~softarm_fmu.studies.bench.FAILURE_CAUSES`, ``error`` left out: it has no
    recording to draw), the lowest seed of each first."""
    from .bench import FAILURE_CAUSES

    per_kind = {(m, c): sorted((r for r in rows if r.get("controller") == controller
                                and _mode(r) == m and r.get("failure") == c), key=lambda r: int(r["seed"]))
                for m in dict.fromkeys(modes) for c in FAILURE_CAUSES if c != "error"}
    chosen: list[dict[str, Any]] = []
    depth = 0
    while len(chosen) < limit and any(len(v) > depth for v in per_kind.values()):
        for runs in per_kind.values():
            if depth < len(runs) and len(chosen) < limit:
                chosen.append(runs[depth])
        depth += 1
    return chosen


def _mode(row: dict[str, Any]) -> str:
    return str(row.get("avoidance") or "tip")


def _decisive_time(row: dict[str, Any]) -> float | None:
    if row.get("failure") in _CONTACT:
        for k in ("worst_time_s", "closest_approach_time_s", "first_collision_s"):
            if row.get(k) is not None:
                return float(row[k])
    return None


def _detail(row: dict[str, Any], t: float | None) -> str:
    if row.get("failure") in _CONTACT:
        what = str(row.get("collided_with") or row.get("closest_obstacle_kind") or "an obstacle").replace(";", ", ")
        who = "the tip" if row["failure"] == "tip_collision" else \
            ("the body's end" if row.get("body_collision_at") == "tip_end" else "the shaft")
        return f"{who} touches {what}" + (f", t = {t:.1f} s" if t is not None else "")
    err = row.get("final_error_m")
    return f"final error {float(err) * 1e3:.0f} mm" if err is not None else ""


def write_bench_figures(rows: Sequence[dict[str, Any]], summary: dict[str, Any], out: Path, *, distribution: str,
                        fmu: str | Path, params: Sequence[str] = (), engine: str = "python",
                        nav_fmu: str | Path | None = None) -> list[Path]:
    """Write :data:`FIGURE_FILES` into ``out`` (see the module docstring); their paths."""
    from ..evaluation.bench_plots import FailureCase, outcome_bars, plot_failure_gallery, plot_outcomes
    from ..sim.run import goals_arrays
    from . import bench

    out = Path(out)
    by_mode = summary.get("by_mode") or {}
    modes = list(by_mode) or [str(summary.get("mode") or "tip")]
    n_seeds = len({r["seed"] for r in rows})
    files = [plot_outcomes(outcome_bars(by_mode, summary.get(bench.REFERENCE)), out / "outcomes.png",
                           title=f"{n_seeds} scenes of the {distribution} distribution: the outcome of every run")]
    chosen = choose_failures(rows, modes)
    cases: list[FailureCase] = []
    listed: list[dict[str, Any]] = []
    r_arm = None
    if chosen:
        bench._init_worker(str(fmu), list(params), None if nav_fmu is None else str(nav_fmu))
    for row in chosen:
        mode = _mode(row)
        env = bench._environment(int(row["seed"]), distribution)
        outcome, m = bench.run_guarded(engine, env.scenario, "mfi", list(params), mode)
        if outcome is None or getattr(outcome, "result", None) is None:
            continue
        res = outcome.result
        rec = res.rec
        r_arm = float(res.plant.r) if res.plant is not None else r_arm
        t = _decisive_time(row)
        k = len(rec.x_tip) - 1 if t is None else int(round(t / res.dt))
        reproduced = (m.get("steps") == row.get("steps") and bool(m.get("success")) == bool(row.get("success")))
        goals, _ = goals_arrays(env.scenario)
        cases.append(FailureCase(title=f"seed {row['seed']}, MFI ({mode}): {str(row['failure']).replace('_', ' ')}\n"
                                       f"{_detail(row, t)}",
                                 rec=rec, obstacles=list(env.scenario.obstacles), goals=goals, sample=k))
        cmd = f"softarm run {env.scenario.name} --controller mfi --avoidance {mode}" + \
            "".join(f" --param {p}" for p in params)
        listed.append({"seed": int(row["seed"]), "controller": "mfi", "avoidance": mode, "failure": row["failure"],
                       "kinds": row.get("kinds"), "steps": row.get("steps"), "reproduced": bool(reproduced),
                       "drawn_at_s": float(k * res.dt), "command": cmd})
    # MFI's runs and failures per cause in each mode: the summary's (bench.summarise)
    mfi = {m: (by_mode.get(m) or {}).get("mfi") or {"runs": 0, "failures": {}} for m in modes}
    runs = {m: int(mfi[m]["runs"]) for m in modes}
    counts = {m: {c: int(n) for c, n in mfi[m]["failures"].items() if n} for m in modes}
    told = "; ".join(f"{m} avoidance {sum(counts[m].values())} of {runs[m]}" for m in modes)
    files.append(plot_failure_gallery(cases, r_arm if r_arm is not None else 0.0, out / "failures.png",
                                      title=f"MFI's failed runs: {told}; {len(cases)} shown, "
                                            "each mode and failure cause in turn"))
    doc = {"controller": "mfi", "modes": modes, "runs": runs, "failures_by_cause": counts, "drawn": listed,
           "engine": engine, "note": "each run drawn was re-run from its seed; reproduced: the same steps and "
                                     "outcome as its row" + ("" if engine == "python" else
                                                              "; the command runs the Python controller")}
    (out / "failures.json").write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n")
    files.append(out / "failures.json")
    return files
