"""The ``softarm`` command line: ``softarm VERB ...``, one verb per task.

Each verb's work lives in its own module; this file only parses arguments and
turns :class:`~softarm_fmu.errors.SoftArmError` (and an OS error about a path the
user gave) into a one-line message and exit status 2, Ctrl-C into one line and 130.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys
from typing import Callable, Sequence

from .errors import BuildError, RunInterrupted, SoftArmError


def _lazy(target: str) -> Callable[[argparse.Namespace], int | None]:
    mod, func = target.split(":")

    def call(args: argparse.Namespace) -> int | None:
        return getattr(importlib.import_module(mod), func)(args)

    return call


def _add_params(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--param", action="append", default=[], metavar="NAME=VALUE",
        help="controller gain (K_omega, K_v, c, v_d, r_gl, r_l, K_P, K_D, K_Pz, K_Dz, "
             "lambda, c_e, dt) or FMU parameter as plant.NAME=VALUE (e.g. plant.tau[3]=0); repeatable",
    )


def _add_avoidance(p: argparse.ArgumentParser, both: bool = False) -> None:
    p.add_argument("--avoidance", choices=["tip", "body", *(["both"] if both else [])], default=None,
                   help="tip: the paper's (the tip only); body: the whole arm (docs/body_avoidance.md)"
                        + ("; both: body and tip mode on the same seeds" if both else "")
                        + ". Default body; a plant without the body outputs (J_body) runs tip mode with a note")


def _add_dask(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dask", action="store_true",
                   help="run through dask.distributed on a LocalCluster of --workers processes "
                        "(needs the [dask] extra)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run through an existing Dask cluster (the FMU is shipped to its workers)")


def parser() -> argparse.ArgumentParser:
    """The argument parser of ``softarm``."""
    ap = argparse.ArgumentParser(prog="softarm", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="verb", required=True, metavar="VERB")

    p = sub.add_parser("build", help="compile and package the SoftArm FMU (incremental)")
    p.add_argument("--fmi", choices=["2", "3", "all"], default="all", help="FMI version (default: all)")
    p.add_argument("--out", default=None, help="output folder (default: build/fmu)")
    p.add_argument("--force", action="store_true", help="rebuild even if up to date")
    p.add_argument("--model", choices=("all", "SoftArm", "SoftArmNav", "SoftArmSupply"), default="all",
                   help="the plant SoftArm, the controller FMU SoftArmNav, the pneumatic supply SoftArmSupply, "
                        "or all three (default)")
    p.add_argument("--platforms", default=None, metavar="LIST",
                   help="binaries to include, comma list of linux64, win64, darwin64 or all (default: linux64; "
                        "win64/darwin64 are cross-compiled with the ziglang package, extra [cross])")
    p.set_defaults(func=_lazy("softarm_fmu.fmu.build:cli_build"))

    p = sub.add_parser("validate", help="check FMUs with fmpy validate, fmutool -check and libcosimpy")
    p.add_argument("fmus", nargs="*", help="FMU files (default: build both SoftArm FMUs)")
    p.set_defaults(func=_lazy("softarm_fmu.fmu.validate:cli_validate"))

    p = sub.add_parser("run", help="co-simulate a navigation scenario with the plant FMU")
    p.add_argument("scenario", help="built-in scenario name (fig5, fig6, fig7), a TOML path, an SSP archive "
                                    "(FILE.ssp: run as the archive says) or a bench scene by the name softarm "
                                    "bench and softarm sweep give it (bench-DIST-SEED, e.g. bench-paper-7)")
    p.add_argument("--controller", choices=["mfi", "efp"], default="mfi")
    p.add_argument("--fmi", choices=["2", "3"], default="2")
    _add_params(p)
    p.add_argument("--ideal", action="store_true", help="ideal actuators (all tau = 0), as the paper assumes")
    p.add_argument("--fmu", default=None, help="use this FMU (same interface) instead of the built one")
    p.add_argument("--out", default=None, help="output folder (default: out/run/SCENARIO-CONTROLLER)")
    p.add_argument("--no-plots", action="store_true", help="skip the pictures")
    _add_avoidance(p)
    p.set_defaults(func=_lazy("softarm_fmu.sim.commands:cli_run"))

    p = sub.add_parser("demo", help="the main job: build, validate and co-simulate the demo scenarios")
    p.add_argument("--out", default=None, help="output folder (default: out/demo)")
    p.set_defaults(func=_lazy("softarm_fmu.sim.commands:cli_demo"))

    p = sub.add_parser("bench", help="randomised environments, both controllers, success rates")
    p.add_argument("--seeds", type=int, default=100, help="number of environments (default 100)")
    p.add_argument("--workers", type=int, default=1, help="parallel processes (default 1)")
    p.add_argument("--fmi", choices=["2", "3"], default="2")
    p.add_argument("--env", choices=["mixed", "paper", "clutter", "body"], default="mixed",
                   help="environment distribution (default mixed: every obstacle kind; paper: the paper's "
                        "kinds; clutter: the first generator; body: obstacles where the body sweeps)")
    p.add_argument("--controller", choices=["mfi", "efp", "both"], default="both",
                   help="controllers to run (default both)")
    _add_avoidance(p, both=True)
    _add_params(p)
    p.add_argument("--out", default=None, help="output folder (default: out/bench)")
    p.add_argument("--engine", choices=["python", "c"], default="python",
                   help="closed loop: the Python controller (default) or the controller FMU SoftArmNav (c) "
                        "in its place, same rows")
    p.add_argument("--no-plots", action="store_true",
                   help="skip the pictures (outcomes.png, failures.png and failures.json)")
    _add_dask(p)
    p.set_defaults(func=_lazy("softarm_fmu.studies.bench:cli_bench"))

    p = sub.add_parser("sweep", help="grid of parameter values, each cell on every scene: success and time maps")
    p.add_argument("scenario", nargs="?", default=None,
                   help="built-in scenario name or TOML path (one scene); or use --env")
    p.add_argument("--env", default=None, metavar="NAME", help="bench environment distribution (--seeds scenes)")
    p.add_argument("--seeds", type=int, default=None, help="number of --env scenes, seeds 0..N-1 (default 10)")
    p.add_argument("--controller", choices=["mfi", "efp"], default="mfi")
    p.add_argument("--fmi", choices=["2", "3"], default="2")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUES",
                   help="swept or constant parameter (names as for run): start:stop:count, a comma "
                        "list, or one value; repeatable")
    p.add_argument("--duration", type=float, default=None, help="simulated time per run [s] (default: the scene's)")
    p.add_argument("--workers", type=int, default=1, help="parallel processes (default 1)")
    p.add_argument("--engine", choices=["python", "c"], default="python",
                   help="closed loop: the Python controller (default) or the controller FMU SoftArmNav (c)")
    p.add_argument("--avoidance", choices=["tip", "body"], default="tip",
                   help="tip (the paper's, default) or body (whole-body avoidance) for every run; recompute a "
                        "cell with softarm run ... --avoidance of the same mode")
    _add_dask(p)
    p.add_argument("--out", default=None, help="output folder (default: out/sweep)")
    p.add_argument("--no-plots", action="store_true", help="skip the heat maps")
    p.set_defaults(func=_lazy("softarm_fmu.studies.sweep:cli_sweep"))

    p = sub.add_parser("analyze", help="stability and margins of the PD-stop and null-space loops")
    _add_params(p)
    p.add_argument("--out", default=None, help="output folder (default: out/analysis)")
    p.add_argument("--quick", action="store_true", help="coarser maps and bisection (for tests)")
    p.set_defaults(func=_lazy("softarm_fmu.analysis.cli:cli_analyze"))

    for verb, what, ext, func in (("export-ssp", "an SSP 1.0 archive", ".ssp", "ssp:cli_export_ssp"),
                                  ("export-container", "one container FMU (fmu-manipulation-toolbox)", ".fmu",
                                   "container:cli_export_container")):
        p = sub.add_parser(verb, help=f"the scenario's closed loop (SoftArmNav + SoftArm) as {what}")
        p.add_argument("scenario", help="built-in scenario name (fig5, fig6, fig7) or a TOML path")
        p.add_argument("--fmi", choices=["2", "3"], default="2")
        p.add_argument("--controller", choices=["mfi", "efp"], default="mfi")
        p.add_argument("--avoidance", choices=["tip", "body"], default="tip",
                       help="SoftArmNav's avoidance mode: the tip (the paper's, default) or the whole body "
                            "(docs/body_avoidance.md; the plant's phi, length, J_body connected too)")
        _add_params(p)
        p.add_argument("--ideal", action="store_true", help="ideal actuators (all tau = 0)")
        p.add_argument("--out", required=True, help=f"the {ext} file to write")
        if verb == "export-ssp":
            p.add_argument("--supply", action="store_true",
                           help="controller -> SoftArmSupply -> plant (the pneumatic supply feeds q_cmd[6], "
                                "plant tau[6] = 0; docs/supply.md)")
            p.add_argument("--system", default=None, metavar="FILE.toml",
                           help="a system file (models/systems/fig7-supply.toml); SCENARIO is then ignored")
        p.set_defaults(func=_lazy(f"softarm_fmu.sim.{func}"))
    return ap


#: OS errors that come from what a user typed (a path): one line, exit 2.  Other OS errors
#: (and every other exception) are internal and keep their traceback.
USER_OS_ERRORS: tuple[type[OSError], ...] = (
    FileExistsError, FileNotFoundError, NotADirectoryError, IsADirectoryError, PermissionError,
)


def _one_line(text: str) -> str:
    lines = [ln.strip() for ln in str(text).splitlines() if ln.strip()]
    return lines[0] + (f" (+{len(lines) - 1} more lines)" if len(lines) > 1 else "") if lines else ""


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``softarm`` console script.

    Exit status: 0 success, 1 a command's own failure verdict (e.g. ``demo`` runs not as
    claimed), 2 a user error (bad parameter, scenario, path: one line ``softarm VERB: error:
    ...`` on stderr, no traceback), 130 interrupted (Ctrl-C; one line saying what was kept).
    ``SOFTARM_DEBUG=1`` shows the traceback of a user error too.
    """
    args = parser().parse_args(argv)
    verb = args.verb
    debug = bool(os.environ.get("SOFTARM_DEBUG"))
    try:
        rc = args.func(args)
    except RunInterrupted as exc:
        print(f"softarm {verb}: interrupted: {_one_line(str(exc))}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print(f"softarm {verb}: interrupted; nothing was written", file=sys.stderr)
        return 130
    except SoftArmError as exc:
        if debug:
            raise
        msg = str(exc) if isinstance(exc, BuildError) else _one_line(str(exc))
        print(f"softarm {verb}: error: {msg}", file=sys.stderr)
        return 2
    except USER_OS_ERRORS as exc:
        if exc.filename is None or debug:
            raise
        print(f"softarm {verb}: error: {exc.filename}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
