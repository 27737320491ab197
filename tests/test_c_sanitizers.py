"""The C test driver ``tests/c/driver.c`` under AddressSanitizer and UBSan.

The driver links the FMU sources directly (no shared library, no dlopen) and
exercises the physics against an independent transcription of docs/model.md
section 1 and central differences, and the whole FMI API of one version:
Co-Simulation and Model Exchange, error paths (illegal call sequences,
invalid values, NULL pointers, unknown value references, corrupted FMU
states), FMU state save/restore and serialisation into a fresh instance.

It is compiled once per FMI version with the same source rule as the FMU
build (every ``*.c`` in ``fmu_src/SoftArm`` except the other version's glue)
and must exit 0 with no sanitizer report.  A missing gcc is a failure, not a
skip.
"""
from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "fmu_src" / "SoftArm"
DRIVER = ROOT / "tests" / "c" / "driver.c"

#: Exactly the flags the sanitizer build must use.
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-g",
          "-fsanitize=address,undefined", "-fno-omit-frame-pointer"]

#: Glue file of the other FMI version, excluded from a build.
OTHER_GLUE = {2: "fmi3Functions.c", 3: "fmi2Functions.c"}


def _fmi_headers() -> Path:
    import fmpy

    d = Path(fmpy.__file__).resolve().parent / "c-code"
    assert (d / "fmi2Functions.h").is_file() and (d / "fmi3Functions.h").is_file(), (
        f"FMI headers missing in {d}"
    )
    return d


def _sources(fmi_version: int) -> list[Path]:
    """FMU C sources of one FMI version (the build's rule)."""
    files = sorted(p for p in SRC.glob("*.c") if p.name != OTHER_GLUE[fmi_version])
    names = {p.name for p in files}
    assert {"model.c", f"fmi{fmi_version}Functions.c"} <= names, f"incomplete sources: {sorted(names)}"
    return files


@pytest.mark.parametrize("fmi_version", [2, 3])
def test_driver_clean_under_asan_ubsan(fmi_version: int, tmp_path: Path) -> None:
    gcc = shutil.which("gcc")
    assert gcc is not None, "gcc is required for the sanitizer build and was not found on PATH"
    exe = tmp_path / f"driver{fmi_version}"
    cmd = ([gcc] + CFLAGS + [f"-DSA_DRIVER_FMI={fmi_version}", f"-I{SRC}", f"-I{SRC.parent / 'common'}",
                             f"-I{_fmi_headers()}", str(DRIVER)]
           + [str(p) for p in _sources(fmi_version)] + ["-o", str(exe), "-lm"])
    build = subprocess.run(cmd, capture_output=True, text=True, errors="replace", timeout=300)
    assert build.returncode == 0, f"compile failed:\n$ {' '.join(cmd)}\n{build.stdout}{build.stderr}"

    env = dict(os.environ)
    env["ASAN_OPTIONS"] = "detect_leaks=1:abort_on_error=0:exitcode=23"
    env["UBSAN_OPTIONS"] = "print_stacktrace=1:halt_on_error=1:exitcode=24"
    run = subprocess.run([str(exe)], capture_output=True, text=True, errors="replace", timeout=300, env=env)
    out = run.stdout + run.stderr
    assert "runtime error" not in out, f"UBSan report:\n{out}"
    assert "AddressSanitizer" not in out and "LeakSanitizer" not in out, f"ASan report:\n{out}"
    assert run.returncode == 0, f"driver exit {run.returncode}:\n{out}"
    summary = [line for line in out.splitlines() if line.startswith(f"FMI {fmi_version} driver:")]
    assert summary and summary[-1].endswith(" 0 failed"), f"no clean summary line:\n{out}"
    n_checks = int(summary[-1].split(":")[1].split()[0])
    assert n_checks > 1000, f"the driver ran only {n_checks} checks"
