"""External tools accept the SoftArm FMUs and ``softarm validate`` reports them.

* ``fmpy validate`` (the command line a user runs) prints "No problems found" for both FMUs;
* ``fmutool -check`` (fmu-manipulation-toolbox) exits 0 for both;
* libcosimpy loads the FMI 2.0 FMU, steps it 100 times after a set-point step and reads
  ``x_tip`` equal to fmpy's co-simulation with the same step size to 1e-12;
* a slave libcosim cannot create (NULL) is reported, not used; an FMI 3.0 FMU is "N/A" there;
* ``softarm validate`` prints one verdict per tool per FMU and fails on a broken FMU.
"""
from __future__ import annotations

import argparse
import math
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from softarm_fmu.fmu import validate as val


def _fmpy_cli() -> list[str]:
    script = Path(sys.executable).parent / "fmpy"
    return [str(script)] if script.is_file() else [sys.executable, "-m", "fmpy.cli"]


@pytest.mark.parametrize("v", [2, 3])
def test_fmpy_validate_finds_no_problems(fmu_paths, v):
    proc = subprocess.run(_fmpy_cli() + ["validate", str(fmu_paths[v])], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "No problems found" in proc.stdout, proc.stdout


@pytest.mark.parametrize("v", [2, 3])
def test_fmutool_check_exits_0(fmu_paths, v):
    proc = subprocess.run(val.fmutool_command() + ["-input", str(fmu_paths[v]), "-check"],
                          capture_output=True, text=True, timeout=300)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert f"compliant with FMI-{v}.0" in out and f"No semantic error against the FMI-{v} standard" in out


def test_libcosim_steps_100_times_and_matches_fmpy(fmu_paths):
    fmu = fmu_paths[2]
    result = val.libcosim_run(fmu)  # in this process: 100 steps of 0.02 s after the set-point step
    assert result["ok"], result["error"]
    assert result["time_ns"] == 100 * 20_000_000  # libcosim counts integer nanoseconds
    x = np.array(result["x_tip"])
    ref = np.array(val.fmpy_cosim_x_tip(fmu))
    assert np.all(np.isfinite(x))
    np.testing.assert_allclose(x, ref, rtol=1e-12, atol=0)
    # the set-point step really moved the tip (the comparison is not between two resting FMUs)
    early = np.array(val.fmpy_cosim_x_tip(fmu, steps=1))
    assert np.linalg.norm(x - early) > 1e-3


def test_libcosim_detects_a_slave_it_cannot_create(fmu_paths, tmp_path):
    # a well-formed description with a binary that is not a shared library
    broken = tmp_path / "broken.fmu"
    with zipfile.ZipFile(fmu_paths[2]) as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            dst.writestr(item, b"not a shared library" if item.filename.startswith("binaries/") else data)
    result = val.libcosim_run(broken)
    assert not result["ok"] and "could not" in result["error"]
    verdict = val.check_libcosim(broken)
    assert verdict.status == "FAIL" and verdict.failed and "libcosim could not" in verdict.detail
    missing = val.libcosim_run(tmp_path / "missing.fmu")
    assert not missing["ok"] and "missing.fmu" in missing["error"]


def test_libcosim_verdict_is_na_for_fmi3(fmu_paths):
    verdict = val.check_libcosim(fmu_paths[3])
    assert verdict.status == "N/A" and not verdict.failed
    assert "Unsupported FMI version" in verdict.detail


def test_check_libcosim_passes_with_the_measured_deviation(fmu_paths):
    verdict = val.check_libcosim(fmu_paths[2])
    assert verdict.status == "PASS", verdict.detail
    dev = float(verdict.detail.rsplit("fmpy ", 1)[1])
    assert math.isfinite(dev) and dev <= 1e-12


def test_cli_validate_prints_one_verdict_per_tool_per_fmu(fmu_paths, capsys):
    rc = val.cli_validate(argparse.Namespace(fmus=[str(fmu_paths[2]), str(fmu_paths[3])]))
    lines = capsys.readouterr().out.splitlines()
    assert rc == 0, "\n".join(lines)
    verdicts = lines[:-1]
    assert len(verdicts) == 6 and lines[-1].startswith("6 of 6 verdicts without failure")
    for v, fmu in fmu_paths.items():
        mine = [ln for ln in verdicts if ln.startswith(fmu.name + ":")]
        assert [ln.split(": ")[1] for ln in mine] == ["fmpy validate", "fmutool -check", "libcosimpy"]
        assert mine[0].endswith("PASS: No problems found.")
        assert ": PASS: exit 0" in mine[1]
        assert (": PASS: " if v == 2 else ": N/A: ") in mine[2]


def test_cli_validate_fails_on_a_broken_fmu(fmu_paths, tmp_path, capsys):
    broken = tmp_path / "SoftArm-broken.fmu"
    with zipfile.ZipFile(fmu_paths[2]) as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":  # an output without its <Outputs> entry
                data = data.replace(b'<Unknown index="47"', b'<Unknown index="41"', 1)
            dst.writestr(item, data)
    rc = val.cli_validate(argparse.Namespace(fmus=[str(broken)]))
    out = capsys.readouterr().out
    assert rc == 1
    assert "SoftArm-broken.fmu: fmpy validate: FAIL" in out
    assert "SoftArm-broken.fmu: fmutool -check: FAIL" in out
    assert "FAILED:" in out.splitlines()[-1]


def test_missing_fmu_is_an_error(tmp_path):
    from softarm_fmu.errors import SoftArmError

    with pytest.raises(SoftArmError, match="does not exist"):
        val.validate([tmp_path / "nothing.fmu"])
