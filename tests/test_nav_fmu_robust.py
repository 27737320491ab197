"""SoftArmNav never passes on a non-finite output, and its C runs clean under ASan + UBSan.

A bounded slice of ``benchmarks/fuzz_nav.py`` (random plant inputs, finite but up to
1e300, in tip and body mode, FMI 2.0 and 3.0): a step that returns OK has finite outputs;
a step whose outputs would not be finite is an FMI error naming the output, and the error
is sticky.  The same slice and the fig7 closed loop in body mode (the safety layer's SVD and
eliminations included) run on SoftArmNav built from the same sources with
``-fsanitize=address,undefined`` and loaded into Python with libasan preloaded: no report.
"""
from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from softarm_fmu.fmu import build, nav_build

ROOT = Path(__file__).resolve().parents[1]

_spec = importlib.util.spec_from_file_location("fuzz_nav", ROOT / "benchmarks" / "fuzz_nav.py")
fuzz_nav = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fuzz_nav)

TRIALS = 400
SANITIZER_TRIALS = 150


def _assert_clean(res: dict, trials: int) -> None:
    assert "error" not in res, f"{res['error']}\n{res.get('stderr', '')}"
    assert not res["violations"], "\n".join(res["violations"][:20])
    assert res["trials"] == trials
    # both sides reached: steps with finite outputs and steps refused for a non-finite one
    assert res["steps_ok"] > 0 and res["errors"] > 0, res


@pytest.mark.parametrize("mode", ["tip", "body"])
@pytest.mark.parametrize("fmi", [2, 3])
def test_no_non_finite_output_is_passed_on(nav_paths, fmi, mode) -> None:
    _assert_clean(fuzz_nav.run_batch(str(nav_paths[fmi]), 100 * fmi + (mode == "body"), TRIALS, mode), TRIALS)


def _sanitized(fmu: Path, fmi: int, out: Path) -> Path:
    """A copy of ``fmu`` whose binary is built from the same sources with ASan + UBSan."""
    import fmpy

    c_files, _ = nav_build.source_files(fmi)
    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
    lib = next(n for n in names if n.startswith("binaries/") and n.endswith(build.library_suffix()))
    so = out / Path(lib).name
    dirs = sorted({p.parent for p in c_files})
    cmd = (["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-g", "-fsanitize=address,undefined",
            "-fno-omit-frame-pointer", "-fPIC", "-shared"] + [f"-I{d}" for d in dirs]
           + [f"-I{Path(fmpy.__file__).parent / 'c-code'}"] + [str(p) for p in c_files] + ["-o", str(so), "-lm"])
    b = subprocess.run(cmd, capture_output=True, text=True, errors="replace", timeout=300)
    assert b.returncode == 0, f"sanitizer build failed:\n{' '.join(cmd)}\n{b.stderr}"
    target = out / fmu.name
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as dst:
        for name in names:
            dst.write(so, lib) if name == lib else dst.writestr(name, src.read(name))
    return target


def _sanitizer_env() -> dict:
    gcc = shutil.which("gcc")
    assert gcc is not None, "gcc is required for the sanitizer build"
    libasan = subprocess.run([gcc, "-print-file-name=libasan.so"], capture_output=True, text=True).stdout.strip()
    assert os.path.isfile(libasan), f"libasan not found ({libasan!r})"
    env = dict(os.environ)
    env["LD_PRELOAD"] = libasan
    env["ASAN_OPTIONS"] = "detect_leaks=0:abort_on_error=0:exitcode=23"  # Python itself is not leak-clean
    env["UBSAN_OPTIONS"] = "print_stacktrace=1:halt_on_error=1:exitcode=24"
    return env


_FIG7_BODY = """
import sys
import numpy as np
from softarm_fmu.sim.pair import nav_parameters, run_pair
from softarm_fmu.sim.run import resolve_inputs
from softarm_fmu.sim.system import plant_values
ri = resolve_inputs("fig7", None, sys.argv[1], 2, False)
sc = ri.scenario
q0 = np.asarray(sc.q_start, dtype=float).reshape(-1)
p = nav_parameters(ri.gains, plant_values(ri.fmu), sc.goals, sc.obstacles, q0, avoidance="body")
r = run_pair(ri.fmu, sys.argv[2], p, q0, float(sc.duration))
print(sum(t is not None for t in r.goals_reached_at))
"""


@pytest.mark.parametrize("fmi", [2, 3])
def test_clean_under_asan_ubsan(nav_paths, fmu_paths, fmi, tmp_path) -> None:
    env = _sanitizer_env()
    fmu = _sanitized(nav_paths[fmi], fmi, tmp_path)
    for mode in ("tip", "body"):
        _assert_clean(fuzz_nav.run_subprocess(str(fmu), 900 + fmi, SANITIZER_TRIALS, mode, env=env), SANITIZER_TRIALS)
    p = subprocess.run([sys.executable, "-c", _FIG7_BODY, str(fmu_paths[fmi]), str(fmu)], capture_output=True,
                       text=True, env=env, timeout=600)
    assert p.returncode == 0 and "ERROR: AddressSanitizer" not in p.stderr and "runtime error:" not in p.stderr, \
        p.stderr[-4000:]
    assert p.stdout.split()[-1] == "4", p.stdout  # fig7's four goals, reached by the sanitized build
