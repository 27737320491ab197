"""``softarm analyze [--param NAME=VALUE ...] [--out DIR] [--quick]``."""
from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["cli_analyze", "analyze"]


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
    """
    from ..fmu.build import build_fmu
    from ..controller.gains import Gains, gains_from_overrides
    from ..resources import checkout_root
    from ..sim.run import parse_params
    from .report import run_analysis, write_report

    gain_over, plant = parse_params(params or [])
    gains = gains_from_overrides(gain_over, Gains())
    path = Path(fmu) if fmu is not None else build_fmu(2)
    a = run_analysis(path, gains, plant, quick=quick, show_progress=show_progress)
    from ..resources import source_commit

    a.data["generated"] = {"command": " ".join(["softarm analyze", *(["--quick"] if quick else []),
                                                *(f"--param {p}" for p in (params or []))]),
                           "commit": source_commit()}
    dest = Path(out) if out is not None else (checkout_root() or Path.cwd()) / "out" / "analysis"
    return write_report(a, dest)


def cli_analyze(args: argparse.Namespace) -> int:
    """Entry point of ``softarm analyze``: prints the files written, one per line."""
    paths = analyze(list(getattr(args, "param", []) or []), getattr(args, "out", None),
                    bool(getattr(args, "quick", False)), show_progress=True)
    for p in paths:
        print(p)
    return 0
