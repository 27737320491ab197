"""The closed loop through every engine: agreement with the Python closed loop (docs/systems.md).

``python -m softarm_fmu.studies.systems --out docs/systems.md`` runs fig5, fig6 and fig7
(MFI, default actuators, FMI 2.0), in tip and in whole-body avoidance mode, through

* the existing master with the Python controller (the reference, :func:`sim.run.execute`);
* the system master with the Python controller (:func:`sim.system.closed_loop`);
* the system master running the SSP archive (SoftArmNav + SoftArm, ``softarm run FILE.ssp``);
* the container FMU (``softarm export-container``) stepped by fmpy, and by libcosim as one slave;
* libcosim running the SSP archive (``CosimExecution.from_ssp_file``);
* the system master running the same archive with the Jacobi algorithm (libcosim's),

and tabulates the step at which each goal is reached and the largest tip deviation from the
reference over the reference's samples.  ``tests/test_systems_report.py`` fails when the
committed table is no longer what this gives.
"""
from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path
from typing import Any, Sequence

import numpy as np

__all__ = ["engine_rows", "engines_table", "COMMAND"]

COMMAND = "python -m softarm_fmu.studies.systems --out docs/systems.md"
SCENARIOS = ("fig5", "fig6", "fig7")
#: Avoidance modes of the table: the tip (the paper's) and the whole body (docs/body_avoidance.md).
MODES = ("tip", "body")


def _steps(times: Sequence[float | None] | None, dt: float) -> list[int | None]:
    return [None if t is None else int(round(t / dt)) for t in (times or [])]


def _dev(x: np.ndarray, ref: np.ndarray) -> float:
    n = min(len(x), len(ref))
    d = np.abs(np.asarray(x)[1:n] - np.asarray(ref)[1:n])
    return float(np.max(d))


def engine_rows(scenario: str, workdir: Path, avoidance: str = "tip") -> list[dict[str, Any]]:
    """One row per engine for ``scenario`` (MFI, FMI 2.0) in ``avoidance`` mode."""
    from ..sim.container import build_container, run_container, run_container_libcosim
    from ..sim.run import execute
    from ..sim.ssp import read_ssp, run_libcosim, run_ssp, write_ssp
    from ..sim.system import closed_loop, nav_loop, simulate_system

    ref = execute(scenario, "mfi", fmi=2, avoidance=avoidance).result
    dt = ref.dt
    rows = [{"engine": "existing master + Python controller (reference)", "algorithm": "Gauss-Seidel",
             "goals": _steps(ref.goals_reached_at, dt), "dev": 0.0}]
    s, _, _ = closed_loop(scenario, "mfi", 2, avoidance=avoidance)
    r = simulate_system(s)
    rows.append({"engine": "system master + Python controller", "algorithm": "Gauss-Seidel",
                 "goals": _steps(r.goals_reached_at, dt), "dev": _dev(r.rec.x_tip, ref.rec.x_tip)})
    system, sc, _ = nav_loop(scenario, "mfi", 2, avoidance=avoidance)
    ssp = write_ssp(system, sc, workdir / f"{scenario}-{avoidance}.ssp")
    o = run_ssp(ssp)
    rows.append({"engine": "system master + SoftArmNav (`softarm run FILE.ssp`)", "algorithm": "Gauss-Seidel",
                 "goals": _steps(o.result.goals_reached_at, dt), "dev": _dev(o.result.rec.x_tip, ref.rec.x_tip)})
    cont = build_container(system, workdir / f"{scenario}-{avoidance}-container.fmu")
    c = run_container(cont, float(sc.duration), dt)
    ng = len(sc.goals)
    rows.append({"engine": "container FMU in fmpy (`softarm export-container`)", "algorithm": "sequential",
                 "goals": _steps([t if t >= 0 else None for t in c["goal_time"][:ng]], dt),
                 "dev": _dev(c["x_tip"], ref.rec.x_tip)})
    cl = run_container_libcosim(cont, float(sc.duration), dt)
    rows.append({"engine": "container FMU in libcosim (one slave)", "algorithm": "sequential",
                 "goals": _steps([t if t >= 0 else None for t in cl["goal_time"][:ng]], dt),
                 "dev": _dev(np.vstack([np.full((1, 3), np.nan), cl["x_tip"]]), ref.rec.x_tip)})  # row k: after step k
    lc = run_libcosim(ssp)
    rows.append({"engine": "libcosim `from_ssp_file`", "algorithm": "fixed step (Jacobi)",
                 "goals": _steps(lc["goals_reached_at"], dt), "dev": _dev(lc["x_tip"], ref.rec.x_tip)})
    sj = read_ssp(ssp)
    rj = simulate_system(dataclasses.replace(sj.system, algorithm="jacobi", stop_when_done=False))
    rows.append({"engine": "system master, same SSP, Jacobi", "algorithm": "Jacobi",
                 "goals": _steps(rj.goals_reached_at, dt), "dev": _dev(rj.rec.x_tip, ref.rec.x_tip),
                 "vs_libcosim": _dev(lc["x_tip"], rj.rec.x_tip)})
    for row in rows:
        row["scenario"] = scenario
        row["avoidance"] = avoidance
        row["same"] = row["goals"] == rows[0]["goals"]
    return rows


#: Deviations below this are rounding, amplified by the loop [m]; their digits depend on the machine
#: (BLAS kernels and libm code paths chosen by the CPU), so the table prints the bound, not the digits.
ROUNDING_M = 1e-9


def _fmt_dev(x: float) -> str:
    """``0`` (bit for bit), ``< 1e-09`` (rounding, :data:`ROUNDING_M`) or the deviation itself."""
    if x == 0.0:
        return "0"
    return f"< {ROUNDING_M:.0e}" if x < ROUNDING_M else f"{x:.1e}"


def engines_table(scenarios: Sequence[str] = SCENARIOS, modes: Sequence[str] = MODES) -> str:
    """The markdown table of every avoidance mode, scenario and engine."""
    lines = ["| avoidance | scenario | engine | algorithm | goals reached at step | same steps | "
             "max \\|Δx_tip\\| [m] |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    notes = []
    with tempfile.TemporaryDirectory(prefix="softarm-engines-") as tmp:
        for mode in modes:
            for scn in scenarios:
                for r in engine_rows(scn, Path(tmp), mode):
                    g = ", ".join("—" if x is None else str(x) for x in r["goals"])
                    lines.append(f"| {mode} | {scn} | {r['engine']} | {r['algorithm']} | {g} | "
                                 f"{'yes' if r['same'] else 'no'} | {_fmt_dev(r['dev'])} |")
                    if "vs_libcosim" in r:
                        d = _fmt_dev(r["vs_libcosim"])
                        notes.append(f"{mode}, {scn}: libcosim vs the system master's Jacobi run: max |Δx_tip| "
                                     f"{d if d.startswith('<') else '= ' + d} m")
    return "\n".join(lines) + "\n\n" + "\n".join(f"* {n}" for n in notes) + "\n"


BEGIN, END = "<!-- engines:begin -->", "<!-- engines:end -->"


def update(path: Path) -> None:
    from ..outdir import replace_section

    replace_section(path, BEGIN, END, engines_table())


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/systems.md")
    update(Path(ap.parse_args(argv).out))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
