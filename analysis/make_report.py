#!/usr/bin/env python3
"""Regenerate the stability analysis of the PD-stop and null-space loops.

Usage::

    python analysis/make_report.py [--out DIR] [--quick] [--param NAME=VALUE ...] [--fmu PATH]

Same as ``softarm analyze`` (it calls :func:`softarm_fmu.analysis.cli.analyze`): builds the
FMI 2.0 SoftArm FMU if it is missing or stale, linearises it at the default start
configuration, analyses the loops with the controller's default gains
(:mod:`softarm_fmu.controller.gains`, overridable with ``--param``), co-simulates the validation runs
and writes ``report.json``, ``report.md`` and the figures (default ``out/analysis``).
"""
from __future__ import annotations

import argparse
import sys
import time


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="output folder (default: out/analysis)")
    ap.add_argument("--quick", action="store_true", help="coarser maps, sweeps and bisection")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="controller gain or plant.NAME=VALUE (repeatable)")
    ap.add_argument("--fmu", default=None, help="analyse this FMU (same interface) instead of the built one")
    args = ap.parse_args(argv)

    from softarm_fmu.analysis.cli import analyze
    from softarm_fmu.errors import SoftArmError

    t0 = time.perf_counter()
    try:
        paths = analyze(args.param, args.out, args.quick, fmu=args.fmu)
    except SoftArmError as exc:
        print(f"make_report: error: {exc}", file=sys.stderr)
        return 2
    for p in paths:
        print(p)
    print(f"({time.perf_counter() - t0:.1f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
