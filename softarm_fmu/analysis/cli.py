"""``softarm analyze [--param NAME=VALUE ...] [--out DIR] [--quick]``."""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..errors import ParameterError

__all__ = ["cli_analyze", "analyze", "check_cost", "REPORT_FILES"]


def analyze(params: list[str] | None = None, out: str | Path | None = None, quick: bool = False,
            fmu: str | Path | None = None, show_progress: bool = False) -> list[Path]:
    """Run the analysis with the controller's defaults (``softarm_fmu.controller.gains``) and overrides.

    Parameters
    ----------
    params : list of "NAME=VALUE"
        Controller gains (``K_P``, ``K_D``, ``K_Pz``, ``K_Dz``, ``lambda``, ``dt``, ...) or FMU
        parameters as ``plant.NAME=VALUE`` (e.g. ``plant.tau[3]=0.08``).
    out : path, optional
        Output folder (default ``out/analysis`` of the checkout).
    quick : bool
        Coarser maps, sweeps and bisection (for tests).
    fmu : path, optional
        FMU to analyse (default: the FMI 2.0 SoftArm FMU, built if missing or stale).
    show_progress : bool
        Show a progress bar over the analysis stages.

    Returns
    -------
    list of Path
        The files written (report.json, the figures, report.md).

    ``out`` is checked before the analysis starts and replaced as a whole when every file
    is written (an interrupted or failed analysis leaves it as it was); a ``dt`` whose
    analysis would exceed :data:`MAX_ANALYSIS_S` or :data:`MAX_ANALYSIS_RECORD_BYTES` is
    refused up front (:func:`check_cost`), as are plant parameters out of their bounds.

    Raises
    ------
    ParameterError, OutputError
        A bad gain, plant parameter, ``dt`` or ``out``; the analysis failing numerically.
    """
    from ..fmu.build import build_fmu
    from ..controller.gains import Gains, gains_from_overrides
    from ..resources import checkout_root
    from ..sim.run import parse_params
    from .report import run_analysis, write_report

    from ..fmi import load_fmu
    from ..outdir import check_out_dir
    from ..sim.params import check_plant_parameters

    gain_over, plant = parse_params(params or [])
    gains = gains_from_overrides(gain_over, Gains())
    dest = Path(out) if out is not None else (checkout_root() or Path.cwd()) / "out" / "analysis"
    check_out_dir(dest, allowed=REPORT_FILES)  # before 30-100 s of analysis, not after
    check_cost(gains.dt, quick)
    path = Path(fmu) if fmu is not None else build_fmu(2)
    check_plant_parameters(load_fmu(path), plant)
    try:
        a = run_analysis(path, gains, plant, quick=quick, show_progress=show_progress)
    except _NUMERICAL_ERRORS as exc:  # extreme gains/parameters: slycot or LAPACK gives up
        set_ = ", ".join(params or []) or "the defaults"
        raise ParameterError(f"the analysis failed numerically with {set_}: "
                             f"{type(exc).__name__}: {str(exc).strip().splitlines()[0] if str(exc).strip() else ''}"
                             ) from exc
    from ..resources import source_commit

    a.data["generated"] = {"command": " ".join(["softarm analyze", *(["--quick"] if quick else []),
                                                *(f"--param {p}" for p in (params or []))]),
                           "commit": source_commit()}
    return write_report(a, dest)


def _numerical_errors() -> tuple[type[BaseException], ...]:
    try:
        from slycot.exceptions import SlycotError
    except ImportError:  # pragma: no cover - slycot is optional for python-control
        return (np.linalg.LinAlgError,)
    return (np.linalg.LinAlgError, SlycotError)


_NUMERICAL_ERRORS = _numerical_errors()

#: The files ``softarm analyze`` writes (its ``--out`` is replaced as a whole).
REPORT_FILES = frozenset({"report.json", "report.md", "bode.png", "nyquist.png", "root_locus.png",
                          "maps.png", "steps.png", "tau_sweep.png"})

#: Wall time of the analysis [s] = fixed part + part proportional to the steps per run,
#: measured at ``dt = 0.02 s`` (2-CPU machine; quick: 22 s at 0.02 s, 37 s at 0.005 s; full: ~330 s).
REFERENCE_COST_S = {True: (17.0, 5.0), False: (250.0, 80.0)}  # quick, full: (fixed, per 1/dt)
REFERENCE_DT = 0.02
#: The longest co-simulated run of the analysis [s] (the target-law study).
LONGEST_RUN_S = 60.0
#: Bounds ``softarm analyze`` refuses to exceed: estimated wall time [s], one run's recording [bytes].
MAX_ANALYSIS_S = 30 * 60.0
MAX_ANALYSIS_RECORD_BYTES = 1 << 30
#: Bytes per recorded sample of a run of the analysis (the master's channels, ~110 floats).
_BYTES_PER_SAMPLE = 1000


def check_cost(dt: float, quick: bool) -> None:
    """Refuse a ``dt`` the analysis cannot finish in bounded time and memory (before it starts).

    The analysis co-simulates and simulates fixed durations (up to :data:`LONGEST_RUN_S`)
    at ``dt``, so its cost has a part that grows as ``1 / dt``: estimated from
    :data:`REFERENCE_COST_S`; the longest run's recording from :data:`LONGEST_RUN_S`.

    Raises
    ------
    ParameterError
        Naming ``dt``, the estimate, the bound and the smallest ``dt`` within it.
    """
    fixed, per = REFERENCE_COST_S[bool(quick)]
    est = fixed + per * REFERENCE_DT / float(dt)
    mem = LONGEST_RUN_S / float(dt) * _BYTES_PER_SAMPLE
    if est > MAX_ANALYSIS_S or mem > MAX_ANALYSIS_RECORD_BYTES:
        dt_min = max(REFERENCE_DT * per / (MAX_ANALYSIS_S - fixed),
                     LONGEST_RUN_S * _BYTES_PER_SAMPLE / MAX_ANALYSIS_RECORD_BYTES)
        raise ParameterError(
            f"dt = {dt:g} s: the analysis{' --quick' if quick else ''} co-simulates runs of up to "
            f"{LONGEST_RUN_S:g} s ({LONGEST_RUN_S / dt:.3g} steps each) and would take about {est / 60:.3g} min "
            f"and {mem / 2**20:.3g} MiB per run, above the bounds of {MAX_ANALYSIS_S / 60:g} min and "
            f"{MAX_ANALYSIS_RECORD_BYTES / 2**20:g} MiB; use dt >= {dt_min:.2g} s")


def cli_analyze(args: argparse.Namespace) -> int:
    """Entry point of ``softarm analyze``: prints the files written, one per line."""
    paths = analyze(list(getattr(args, "param", []) or []), getattr(args, "out", None),
                    bool(getattr(args, "quick", False)), show_progress=True)
    for p in paths:
        print(p)
    return 0
