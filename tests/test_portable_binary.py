"""The built SoftArm binaries load on older Linux systems: no versioned glibc symbol newer than 2.17.

Both FMUs are built (the session fixture ``fmu_paths``), their shared
libraries extracted, and ``objdump -T`` lists the dynamic symbols with their
version tags.  Any ``GLIBC_x.y`` above 2.17 fails the test with the symbols
that need it (glibc 2.35, for instance, gave ``hypot`` a new version, so one
call to ``hypot`` makes the binary unloadable on every older glibc).
``objdump`` (binutils) is required: its absence is a failure, not a skip.
"""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

#: The newest glibc symbol version a binary may need (CentOS 7 / manylinux2014).
MAX_GLIBC = (2, 17)

_VERSIONED = re.compile(r"\bGLIBC_(\d+)\.(\d+)(?:\.(\d+))?\b")


def glibc_requirements(objdump_output: str) -> dict[tuple[int, ...], list[str]]:
    """GLIBC version -> names of the dynamic symbols tagged with it."""
    needs: dict[tuple[int, ...], list[str]] = {}
    for line in objdump_output.splitlines():
        m = _VERSIONED.search(line)
        if not m:
            continue
        version = tuple(int(g) for g in m.groups() if g is not None)
        needs.setdefault(version, []).append(line.split()[-1])
    return needs


def test_parser_finds_versions() -> None:
    sample = ("0000000000000000      DF *UND*  0000000000000000 (GLIBC_2.35) hypot\n"
              "0000000000000000      DF *UND*  0000000000000000  GLIBC_2.2.5 sqrt\n")
    assert glibc_requirements(sample) == {(2, 35): ["hypot"], (2, 2, 5): ["sqrt"]}


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc symbol versions are a Linux matter")
@pytest.mark.parametrize("fmi_version", [2, 3])
def test_binary_needs_no_glibc_newer_than_2_17(fmu_paths: dict[int, Path], fmi_version: int,
                                               tmp_path: Path) -> None:
    objdump = shutil.which("objdump")
    assert objdump is not None, "objdump (binutils) is required for this test and was not found on PATH"
    with zipfile.ZipFile(fmu_paths[fmi_version]) as zf:
        libs = [n for n in zf.namelist() if n.startswith("binaries/") and "linux" in n and n.endswith(".so")]
        assert libs, f"no Linux binary in {fmu_paths[fmi_version].name}: {zf.namelist()}"
        zf.extractall(tmp_path, members=libs)
    for name in libs:
        run = subprocess.run([objdump, "-T", str(tmp_path / name)], capture_output=True, text=True,
                             errors="replace", timeout=60)
        assert run.returncode == 0, run.stderr
        needs = glibc_requirements(run.stdout)
        assert needs, f"objdump -T of {name} lists no GLIBC symbol at all:\n{run.stdout}"
        too_new = {".".join(map(str, v)): sorted(s) for v, s in needs.items() if v[:2] > MAX_GLIBC}
        assert not too_new, (f"{fmu_paths[fmi_version].name}:{name} needs glibc symbols newer than "
                             f"{'.'.join(map(str, MAX_GLIBC))}: {too_new}")
