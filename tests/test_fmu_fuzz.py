"""A bounded slice of the FMI call-sequence fuzzer (``benchmarks/fuzz_fmi.py``).

Random legal and illegal call orders with random values (NaN, +-inf,
extremes), FMU states saved, restored, serialised (also corrupted) and freed,
resets and frees, over FMI 2.0 and 3.0, Co-Simulation and Model Exchange.
Every batch runs in its own interpreter: a crash or a hang fails the test
with the seed, and so does any call that returned OK with a non-finite value.

* 2,000 sequences per FMI version on the built FMUs;
* 300 per version on the same sources built with
  ``-fsanitize=address,undefined`` (the flags of ``tests/test_c_sanitizers.py``),
  loaded into Python with libasan preloaded: no sanitizer report;
* a soak of 100,000 Co-Simulation steps (outputs read, an FMU state saved and
  freed every step) per version: the resident set does not grow.

The seeds are fixed, so a failure reproduces with
``python benchmarks/fuzz_fmi.py`` or ``fuzz_fmi.run_batch(fmu, seed, n)``.
"""
from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "fmu_src" / "SoftArm"

_spec = importlib.util.spec_from_file_location("fuzz_fmi", ROOT / "benchmarks" / "fuzz_fmi.py")
fuzz_fmi = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fuzz_fmi)

SEQUENCES = 2000
BATCH = 500
SANITIZER_SEQUENCES = 300
SOAK_STEPS = 100_000
#: RSS growth allowed between 10 % and 100 % of the soak (allocator noise).
SOAK_RSS_GROWTH_KIB = 1024


def _run_batches(fmu: Path, seeds: list[int], n: int, env: dict | None = None) -> list[dict]:
    with ThreadPoolExecutor(len(seeds)) as pool:
        return list(pool.map(lambda s: fuzz_fmi.run_subprocess(str(fmu), s, n, timeout=240, env=env), seeds))


def _assert_clean(results: list[dict], expected: int) -> None:
    bad = [r for r in results if "error" in r]
    assert not bad, "\n".join(f"seed {r['seed']}: {r['error']}\n{r.get('stderr', '')}" for r in bad)
    assert sum(r["sequences"] for r in results) == expected
    statuses = [sum(r["statuses"][i] for r in results) for i in range(5)]
    # the fuzzer reaches both sides: accepted calls and refused ones, never Fatal
    assert statuses[0] > 0 and statuses[3] > 0 and statuses[4] == 0, statuses


@pytest.mark.parametrize("fmi_version", [2, 3])
def test_fuzz_no_crash_no_hang_no_non_finite_ok(fmu_paths, fmi_version):
    seeds = [1000 * fmi_version + i for i in range(SEQUENCES // BATCH)]
    _assert_clean(_run_batches(fmu_paths[fmi_version], seeds, BATCH), SEQUENCES)


def _sanitized_fmu(fmu: Path, fmi_version: int, out: Path) -> Path:
    """A copy of fmu whose binary is built from the same sources with ASan + UBSan."""
    import fmpy

    other = "fmi3Functions.c" if fmi_version == 2 else "fmi2Functions.c"
    with zipfile.ZipFile(fmu) as zf:
        names = zf.namelist()
    lib = next(n for n in names if n.startswith("binaries/") and n.endswith(".so"))
    so = out / lib
    so.parent.mkdir(parents=True, exist_ok=True)
    cflags = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-g", "-fsanitize=address,undefined",
              "-fno-omit-frame-pointer", "-fPIC", "-shared"]
    cmd = (["gcc"] + cflags + [f"-I{SRC}", f"-I{SRC.parent / 'common'}",
                               f"-I{Path(fmpy.__file__).parent / 'c-code'}"]
           + [str(p) for p in sorted(SRC.glob("*.c")) if p.name != other] + ["-o", str(so), "-lm"])
    build = subprocess.run(cmd, capture_output=True, text=True, errors="replace", timeout=300)
    assert build.returncode == 0, f"sanitizer build failed:\n{' '.join(cmd)}\n{build.stderr}"
    target = out / fmu.name
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as dst:
        for name in names:
            if name == lib:
                dst.write(so, lib)
            else:
                dst.writestr(name, src.read(name))
    return target


@pytest.mark.parametrize("fmi_version", [2, 3])
def test_fuzz_under_asan_ubsan(fmu_paths, fmi_version, tmp_path):
    gcc = shutil.which("gcc")
    assert gcc is not None, "gcc is required for the sanitizer build"
    libasan = subprocess.run([gcc, "-print-file-name=libasan.so"], capture_output=True, text=True).stdout.strip()
    assert os.path.isfile(libasan), f"libasan not found ({libasan!r})"
    fmu = _sanitized_fmu(fmu_paths[fmi_version], fmi_version, tmp_path)
    env = dict(os.environ)
    env["LD_PRELOAD"] = libasan
    # Python itself is not leak-clean; instance and state leaks are the soak's business
    env["ASAN_OPTIONS"] = "detect_leaks=0:abort_on_error=0:exitcode=23"
    env["UBSAN_OPTIONS"] = "print_stacktrace=1:halt_on_error=1:exitcode=24"
    seeds = [7000 * fmi_version + i for i in range(3)]
    results = _run_batches(fmu, seeds, SANITIZER_SEQUENCES // 3, env=env)
    _assert_clean(results, 3 * (SANITIZER_SEQUENCES // 3))


@pytest.mark.parametrize("fmi_version", [2, 3])
def test_soak_rss_does_not_grow(fmu_paths, fmi_version):
    res = fuzz_fmi.soak(str(fmu_paths[fmi_version]), SOAK_STEPS)
    assert res["steps"] == SOAK_STEPS
    assert res["rss_growth_kib"] <= SOAK_RSS_GROWTH_KIB, res
