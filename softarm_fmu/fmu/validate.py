"""``softarm validate``: check FMUs with the tools a user would run before shipping them.

For every FMU three independent tools give one verdict each:

* **fmpy validate** (:func:`fmpy.validation.validate_fmu`): XML schema, variable
  names, model structure, start values, units.  Passes on "No problems found".
* **fmutool -check** (fmu-manipulation-toolbox): XSD and semantic checks of
  FMI 2.0 section 2.2.7/2.2.8 and FMI 3.0 section 2.4.  Passes on exit status 0.
* **libcosimpy** (OSP libcosim, FMI 1.0/2.0 only): load the FMU as a slave,
  give it a set-point step (:data:`COSIM_Q_CMD`), run 100 co-simulation steps
  of 0.02 s, read ``x_tip`` and compare it with fmpy's co-simulation of the
  same step at the same step size (1e-12 relative).  A slave that
  libcosim fails to create (a NULL pointer from ``cosim_local_slave_create``)
  is reported with libcosim's last error, never passed on.  The run happens in
  a child process, so an FMU that crashes fails its verdict instead of the
  validator.  For FMI 3.0 the verdict is "n/a": libcosim 0.0.6 refuses the
  version, which is reported as such and does not fail the validation.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence

from ..errors import FMUError, SoftArmError
from ..fmi.names import fmi_major_version
from ..variables import by_name

#: libcosim run: number of steps and step size [s] (libcosim counts time in ns).
COSIM_STEPS = 100
COSIM_STEP = 0.02
#: Set-point step of the libcosim run (inside every actuator range: the base moves at its
#: rate limit, tendon 1 pulls, the pressure rises), so that x_tip really changes.
COSIM_Q_CMD = (0.05, -0.03, 2.0, 0.5, 0.1, 1.5e5)
#: Relative tolerance of libcosim's x_tip against fmpy's.
COSIM_RTOL = 1e-12
#: Seconds a child tool may take before it counts as hung.
TOOL_TIMEOUT = 300


@dataclass(frozen=True)
class Verdict:
    """One tool's verdict on one FMU.

    Attributes
    ----------
    tool : str
        ``"fmpy validate"``, ``"fmutool -check"`` or ``"libcosimpy"``.
    fmu : Path
        The FMU checked.
    status : str
        ``"PASS"``, ``"FAIL"`` or ``"N/A"`` (the tool does not apply; not a failure).
    detail : str
        The tool's own words (first lines of its output) or the measured values.
    """

    tool: str
    fmu: Path
    status: str
    detail: str

    @property
    def failed(self) -> bool:
        """``True`` for a failure (``N/A`` is not one)."""
        return self.status == "FAIL"

    def line(self) -> str:
        """One-line report: ``FMU: tool: STATUS: detail``."""
        detail = " | ".join(s.strip() for s in self.detail.strip().splitlines() if s.strip())
        return f"{self.fmu.name}: {self.tool}: {self.status}: {detail}"


def fmi_version_of(fmu: Path) -> int:
    """FMI major version (2 or 3) of an FMU file, read from its modelDescription.xml (no extraction).

    Raises
    ------
    SoftArmError
        If the file is not a zip with a readable modelDescription.xml.
    """
    import xml.etree.ElementTree as ET

    try:
        with zipfile.ZipFile(fmu) as zf:
            root = ET.fromstring(zf.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError) as exc:
        raise SoftArmError(f"{fmu} is not an FMU with a readable modelDescription.xml: {exc}") from None
    version = root.get("fmiVersion")
    if not version:
        raise SoftArmError(f"{fmu}: modelDescription.xml has no fmiVersion attribute")
    try:
        return fmi_major_version(version, str(fmu))
    except FMUError as exc:
        raise SoftArmError(str(exc)) from None


# --------------------------------------------------------------------------- fmpy
def check_fmpy(fmu: Path) -> Verdict:
    """``fmpy validate``: PASS when fmpy finds no problem (it then prints "No problems found")."""
    from fmpy.validation import validate_fmu

    try:
        problems = validate_fmu(str(fmu))
    except Exception as exc:  # fmpy raises plain exceptions for unreadable files
        return Verdict("fmpy validate", fmu, "FAIL", f"fmpy raised {type(exc).__name__}: {exc}")
    if problems:
        return Verdict("fmpy validate", fmu, "FAIL",
                       f"{len(problems)} problem(s) found:\n" + "\n".join(problems))
    return Verdict("fmpy validate", fmu, "PASS", "No problems found.")


# --------------------------------------------------------------------------- fmutool
def fmutool_command() -> list[str]:
    """Command that runs ``fmutool`` of the current environment."""
    script = Path(sys.executable).parent / "fmutool"
    if script.is_file():
        return [str(script)]
    found = shutil.which("fmutool")
    if found:
        return [found]
    return [sys.executable, "-c", "from fmu_manipulation_toolbox.cli.fmutool import fmutool; fmutool()"]


def check_fmutool(fmu: Path) -> Verdict:
    """``fmutool -input FMU -check``: PASS on exit status 0."""
    cmd = fmutool_command() + ["-input", str(fmu), "-check"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, errors="replace", timeout=TOOL_TIMEOUT)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return Verdict("fmutool -check", fmu, "FAIL", f"cannot run {shlex.join(cmd)}: {exc}")
    lines = [ln.split("|", 1)[-1].strip() for ln in (proc.stdout + proc.stderr).splitlines()
             if "compliant" in ln or "semantic error" in ln or "ERROR" in ln]
    text = "\n".join(lines) or (proc.stdout + proc.stderr)
    if proc.returncode != 0:
        return Verdict("fmutool -check", fmu, "FAIL", f"exit {proc.returncode}:\n{text}")
    return Verdict("fmutool -check", fmu, "PASS", f"exit 0:\n{text}")


# --------------------------------------------------------------------------- libcosimpy
def _x_tip_names(fmi_version: int) -> list[str]:
    return by_name("x_tip").element_names() if fmi_version == 2 else ["x_tip"]


#: SoftArmNav's libcosim run: a constant plant reading as its inputs (straight arm at the start
#: configuration; a Jacobian that moves the tip with the base and the pressure), default parameters;
#: the set-points ``q_cmd`` are compared with fmpy's.
NAV_COSIM_INPUTS: dict[str, tuple[float, ...]] = {
    "q": (0.0, 0.0, 0.5, 0.5, 0.5, 1.2e5), "x_tip": (0.0, 0.0, 0.1168),
    "J": (1.0, 0, 0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1.5e-6),
}


def _model_identifier(fmu: str | Path) -> str:
    """Co-Simulation modelIdentifier of an FMU file (``""`` if unreadable)."""
    import xml.etree.ElementTree as ET

    try:
        with zipfile.ZipFile(fmu) as zf:
            cs = ET.fromstring(zf.read("modelDescription.xml")).find("CoSimulation")
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):
        return ""
    return "" if cs is None else str(cs.get("modelIdentifier", ""))


#: SoftArmSupply's libcosim run: a pressure set-point step (through the valve's flow limit);
#: the delivered pressure ``p`` is compared with fmpy's.
SUPPLY_COSIM_INPUTS: dict[str, float] = {"p_set": 2.0e5}


def _run_profile(fmu: str | Path, fmi_version: int) -> tuple[str, list[str], dict[str, float]]:
    """(compared output, its FMI names, FMI 2.0 start values) of the libcosim / fmpy runs of ``fmu``."""
    if _model_identifier(fmu) == "SoftArmSupply":
        return "p", ["p"], dict(SUPPLY_COSIM_INPUTS)
    if _model_identifier(fmu) == "SoftArmNav":
        from .nav_variables import by_name as nav_var

        start = {n: float(x) for k, vals in NAV_COSIM_INPUTS.items()
                 for n, x in zip(nav_var(k).element_names(), vals, strict=True)}
        return "q_cmd", nav_var("q_cmd").element_names() if fmi_version == 2 else ["q_cmd"], start
    return "x_tip", _x_tip_names(fmi_version), cosim_start_values()


def cosim_start_values() -> dict[str, float]:
    """FMI 2.0 start values of the libcosim run: ``q_cmd[j]`` = :data:`COSIM_Q_CMD`."""
    return dict(zip(by_name("q_cmd").element_names(), COSIM_Q_CMD, strict=True))


def libcosim_run(fmu: str | Path, steps: int = COSIM_STEPS, step: float = COSIM_STEP,
                 start: dict[str, float] | None = None) -> dict:
    """Co-simulate ``fmu`` in libcosim for ``steps`` steps; return what happened.

    Runs in the calling process (see :func:`check_libcosim` for the isolated
    version).  libcosim counts time in integer nanoseconds: the step is
    ``round(step * 1e9)`` ns.  ``start`` (default :func:`cosim_start_values`)
    sets initial values of real variables by name before initialisation.

    Returns
    -------
    dict
        ``{"ok": bool, "error": str, "x_tip": [float, float, float], "time_ns": int}``.
    """
    from libcosimpy.CosimEnums import CosimErrorCode
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    from libcosimpy._internal import get_last_error_message

    log_output_level(CosimLogLevel.ERROR)
    step_ns = int(round(step * 1e9))
    execution = CosimExecution.from_step_size(step_ns)
    slave = CosimLocalSlave(str(Path(fmu).resolve()), "softarm")
    if not slave.ptr():  # NULL: libcosim could not load the FMU
        return {"ok": False, "error": f"libcosim could not create the slave: {get_last_error_message()}"}
    index = execution.add_local_slave(slave)
    if index is None or index < 0:
        return {"ok": False, "error": f"libcosim could not add the slave: {get_last_error_message()}"}
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    names = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
    _, compared, default_start = _run_profile(fmu, 2)
    start = default_start if start is None else start
    missing = [n for n in compared + list(start) if n not in names]
    if missing:
        return {"ok": False, "error": f"the slave has no variables {missing}"}
    for n, x in start.items():
        if not execution.real_initial_value(index, names[n], float(x)):
            return {"ok": False, "error": f"setting {n} = {x}: {get_last_error_message()}"}
    vrs = [names[n] for n in compared]
    if not execution.step(steps):
        return {"ok": False, "error": f"stepping failed: {get_last_error_message()}"}
    status = execution.status()
    if CosimErrorCode(status.error_code) != CosimErrorCode.SUCCESS:
        return {"ok": False, "error": f"execution status {status}: {get_last_error_message()}"}
    x_tip = [float(x) for x in observer.last_real_values(index, vrs)]
    return {"ok": True, "error": "", "x_tip": x_tip, "time_ns": int(status.current_time)}


def fmpy_cosim_x_tip(fmu: str | Path, steps: int = COSIM_STEPS, step: float = COSIM_STEP,
                     start: dict[str, float] | None = None) -> list[float]:
    """``x_tip`` after ``steps`` co-simulation steps of ``step`` in fmpy (the reference run)."""
    import fmpy

    version = fmi_version_of(Path(fmu))
    label, names, default_start = _run_profile(fmu, version)
    start = default_start if start is None else start
    res = fmpy.simulate_fmu(str(fmu), fmi_type="CoSimulation", start_time=0.0, stop_time=steps * step,
                            step_size=step, output_interval=step, output=names, start_values=start)
    last = res[-1]
    if version == 2:
        return [float(last[n]) for n in names]
    val = last[label]
    return [float(x) for x in (val if getattr(val, "ndim", 0) else [val])]


def _child_main(fmu: str, out: str) -> None:  # pragma: no cover - runs in the child process
    result = libcosim_run(fmu)
    if result.get("ok"):
        result["fmpy_x_tip"] = fmpy_cosim_x_tip(fmu)
    Path(out).write_text(json.dumps(result))


def check_libcosim(fmu: Path) -> Verdict:
    """libcosimpy co-simulation of an FMI 2.0 FMU (``N/A`` for other versions), in a child process."""
    tool = "libcosimpy"
    version = fmi_version_of(fmu)
    with tempfile.TemporaryDirectory(prefix="softarm-validate-") as tmp:
        out = Path(tmp) / "result.json"
        code = ("import sys; from softarm_fmu.fmu.validate import _child_main; "
                "_child_main(sys.argv[1], sys.argv[2])")
        try:
            proc = subprocess.run([sys.executable, "-c", code, str(fmu.resolve()), str(out)],
                                  capture_output=True, text=True, errors="replace", timeout=TOOL_TIMEOUT,
                                  cwd=tmp, env={**os.environ, "PYTHONPATH": _pythonpath()})
        except subprocess.TimeoutExpired:
            return Verdict(tool, fmu, "FAIL", f"no result after {TOOL_TIMEOUT} s (hung)")
        if proc.returncode != 0 or not out.is_file():
            why = f"signal {-proc.returncode}" if proc.returncode < 0 else f"exit {proc.returncode}"
            tail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[-5:])
            return Verdict(tool, fmu, "FAIL", f"the co-simulation process died ({why}):\n{tail}")
        result = json.loads(out.read_text())
    if not result["ok"]:
        if version != 2 and "Unsupported FMI version" in result["error"]:
            return Verdict(tool, fmu, "N/A", f"FMI {version}.0: {result['error']} "
                                             "(libcosim 0.0.6 loads FMI 1.0 and 2.0 only)")
        return Verdict(tool, fmu, "FAIL", result["error"])
    x, ref = result["x_tip"], result["fmpy_x_tip"]
    dev = max(abs(a - b) / max(abs(b), 1e-300) if b else abs(a) for a, b in zip(x, ref))
    finite = all(math.isfinite(a) for a in x)
    t = result["time_ns"] * 1e-9
    label = _run_profile(fmu, version)[0]
    detail = (f"{COSIM_STEPS} steps of {COSIM_STEP} s to t = {t:.6g} s; {label} = "
              f"[{', '.join(f'{a:.15g}' for a in x)}]; max relative deviation from fmpy {dev:.3g}")
    if not finite or dev > COSIM_RTOL:
        return Verdict(tool, fmu, "FAIL", detail + f" (limit {COSIM_RTOL:g}, finite: {finite})")
    return Verdict(tool, fmu, "PASS", detail)


def _pythonpath() -> str:
    """PYTHONPATH that lets the child import this package even without an install."""
    root = str(Path(__file__).resolve().parents[1])
    old = os.environ.get("PYTHONPATH")
    return root + (os.pathsep + old if old else "")


# --------------------------------------------------------------------------- CLI
CHECKS = (check_fmpy, check_fmutool, check_libcosim)


def iter_verdicts(fmus: Sequence[str | Path]) -> Iterator[Verdict]:
    """Run every tool on every FMU (building the six FMUs -- SoftArm, SoftArmNav, SoftArmSupply,
    FMI 2.0 and 3.0 -- when ``fmus`` is empty).

    Raises
    ------
    SoftArmError
        If a given path does not exist.
    """
    paths = [Path(p) for p in fmus]
    if not paths:
        from .build import build_fmu
        from .nav_build import build_nav_fmu
        from .supply_build import build_supply_fmu

        paths = [build_fmu(2), build_fmu(3), build_nav_fmu(2), build_nav_fmu(3), build_supply_fmu(2),
                 build_supply_fmu(3)]
    for p in paths:
        if not p.is_file():
            raise SoftArmError(f"FMU {str(p)!r} does not exist; expected a .fmu file")
    for p in paths:
        for check in CHECKS:
            yield check(p)


def validate(fmus: Sequence[str | Path]) -> list[Verdict]:
    """All verdicts of :func:`iter_verdicts` as a list."""
    return list(iter_verdicts(fmus))


def cli_validate(args: argparse.Namespace) -> int:
    """``softarm validate [FMU ...]``: print one verdict per tool per FMU; 1 if any failed."""
    verdicts = []
    for v in iter_verdicts(getattr(args, "fmus", None) or []):
        print(v.line(), flush=True)
        verdicts.append(v)
    failed = [v for v in verdicts if v.failed]
    print(f"{len(verdicts) - len(failed)} of {len(verdicts)} verdicts without failure"
          + (f"; FAILED: {', '.join(f'{v.fmu.name} ({v.tool})' for v in failed)}" if failed else ""))
    return 1 if failed else 0
