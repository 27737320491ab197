"""Windows and macOS binaries cross-compiled beside the Linux one (``--platforms``, ziglang).

One build per FMI version with every platform (module fixture, into a temporary folder);
then, per FMU: the binaries sit in the FMI folders of that version, each has the file
format and CPU its folder names (PE32+ x86-64 DLL, Mach-O 64 x86_64 / arm64 dylib, read
from the headers), each exports exactly the FMI functions the Linux ``.so`` exports (PE:
``objdump -p``'s export table and our reader agree; Mach-O: export trie and symbol table
agree), ``fmpy validate`` finds no problem, and the Linux binary still loads and steps.
Without the ``ziglang`` package asking for a cross platform is one line naming it.
"""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from softarm_fmu.fmu import binformat, build

pytest.importorskip("ziglang", reason="the [cross] extra (ziglang) is not installed")

#: FMI version -> binaries/ folder -> (format, architecture, suffix).
EXPECTED = {
    2: {"linux64": ("ELF 64", "x86_64", ".so"), "win64": ("PE32+", "x86_64", ".dll"),
        "darwin64": ("Mach-O 64", "x86_64", ".dylib")},
    3: {"x86_64-linux": ("ELF 64", "x86_64", ".so"), "x86_64-windows": ("PE32+", "x86_64", ".dll"),
        "x86_64-darwin": ("Mach-O 64", "x86_64", ".dylib"), "aarch64-darwin": ("Mach-O 64", "aarch64", ".dylib")},
}

pytestmark = pytest.mark.skipif(build.platform_dir(2) != "linux64" or build.platform_dir(3) != "x86_64-linux",
                                reason="the expected folders are those of an x86_64 Linux build machine")


@pytest.fixture(scope="module")
def cross(tmp_path_factory) -> dict[int, tuple[Path, Path]]:
    """FMI version -> (FMU built for every platform, folder it is extracted to)."""
    out = tmp_path_factory.mktemp("cross")
    result = {}
    for v in (2, 3):
        fmu = build.build_fmu(v, out, platforms="linux64,win64,darwin64")
        unzip = out / f"unzipped-{v}"
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(unzip)
        result[v] = (fmu, unzip)
    return result


def _linux_fmi_symbols(so: Path) -> set[str]:
    """FMI functions the ELF ``.so`` defines in its dynamic symbol table (``objdump -T``)."""
    objdump = shutil.which("objdump")
    assert objdump, "objdump (binutils) is required"
    run = subprocess.run([objdump, "-T", str(so)], capture_output=True, text=True, check=True)
    names = {line.split()[-1] for line in run.stdout.splitlines()
             if "*UND*" not in line and re.search(r"\bDF\b.*\.text", line)}
    return {n for n in names if n.startswith("fmi")}


def _objdump_pe_exports(dll: Path) -> set[str]:
    """Names of the ``[Ordinal/Name Pointer] Table`` of ``objdump -p`` (binutils reads PE here)."""
    run = subprocess.run(["objdump", "-p", str(dll)], capture_output=True, text=True, check=True)
    table = run.stdout.split("[Ordinal/Name Pointer] Table", 1)
    assert len(table) == 2, run.stdout[:2000]
    return set(re.findall(r"^\s*\[\s*\d+\]\s+(\S+)\s*$", table[1].split("\n\n", 1)[0], re.M))


@pytest.mark.parametrize("v", [2, 3])
def test_layout_and_stamp(cross, v):
    fmu, _ = cross[v]
    with zipfile.ZipFile(fmu) as zf:
        libs = sorted(n for n in zf.namelist() if n.startswith("binaries/"))
    assert libs == sorted(f"binaries/{d}/SoftArm{sfx}" for d, (_, _, sfx) in EXPECTED[v].items())
    stamp = build.read_stamp(fmu)
    assert stamp["platforms"] == ["linux64", "win64", "darwin64"] and stamp["binaries"] == libs
    # the platform set is part of the up-to-date check: the same set is up to date, another is not
    assert build.is_up_to_date(v, fmu.parent, "win64,darwin64,linux64")
    assert build.is_up_to_date(v, fmu.parent)  # None: whatever set the stamp has
    assert not build.is_up_to_date(v, fmu.parent, "linux64")
    assert not build.is_up_to_date(v, fmu.parent, "linux64,win64")


@pytest.mark.parametrize("v", [2, 3])
def test_binary_formats(cross, v):
    _, unzip = cross[v]
    for folder, (fmt, arch, sfx) in EXPECTED[v].items():
        lib = unzip / "binaries" / folder / f"SoftArm{sfx}"
        info = binformat.binary_info(lib)
        assert (info.format, info.arch, info.shared_library) == (fmt, arch, True), (folder, info)
        data = lib.read_bytes()
        assert b"softarm-cross-" not in data, f"{folder}: the build's scratch path is in the binary (not reproducible)"
        head = data[:4096]
        if fmt == "PE32+":  # independent of the reader: MZ, PE, machine AMD64, PE32+ magic
            pe = int.from_bytes(head[0x3C:0x40], "little")
            assert head[:2] == b"MZ" and head[pe:pe + 4] == b"PE\0\0"
            assert int.from_bytes(head[pe + 4:pe + 6], "little") == 0x8664
            assert int.from_bytes(head[pe + 24:pe + 26], "little") == 0x20B
            assert int.from_bytes(head[pe + 22:pe + 24], "little") & 0x2000  # IMAGE_FILE_DLL
        elif fmt == "Mach-O 64":
            cpu = {"x86_64": 0x01000007, "aarch64": 0x0100000C}[arch]
            assert head[:4] == b"\xcf\xfa\xed\xfe" and int.from_bytes(head[4:8], "little") == cpu
            assert int.from_bytes(head[12:16], "little") == 6  # MH_DYLIB
            assert info.min_os == "11.0"
            if arch == "aarch64":
                assert info.signed, "arm64 macOS loads only signed code (the linker's ad-hoc signature)"
        else:
            assert head[:4] == b"\x7fELF" and head[4] == 2


@pytest.mark.parametrize("v", [2, 3])
def test_exports_equal_the_linux_fmi_symbols(cross, v):
    _, unzip = cross[v]
    linux = _linux_fmi_symbols(unzip / "binaries" / build.platform_dir(v) / "SoftArm.so")
    assert linux == set(build.required_functions(v))
    for folder, (fmt, _, sfx) in EXPECTED[v].items():
        lib = unzip / "binaries" / folder / f"SoftArm{sfx}"
        if fmt == "PE32+":
            assert binformat.exported_symbols(lib) == linux, folder
            assert _objdump_pe_exports(lib) == linux, folder
        elif fmt == "Mach-O 64":
            trie = binformat.exported_symbols(lib)
            assert trie - binformat.MACHO_LINKER_SYMBOLS == linux, folder
            assert binformat.macho_symtab_exports(lib) == trie, folder


@pytest.mark.parametrize("v", [2, 3])
def test_fmpy_validate(cross, v):
    fmu, _ = cross[v]
    fmpy = Path(sys.executable).with_name("fmpy")  # the console script of this environment
    run = subprocess.run([str(fmpy) if fmpy.is_file() else "fmpy", "validate", str(fmu)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and "No problems found" in run.stdout, run.stdout + run.stderr


@pytest.mark.parametrize("v", [2, 3])
def test_linux_binary_still_loads_and_steps(cross, v):
    from fmpy import simulate_fmu

    fmu, _ = cross[v]
    res = simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=0.02, step_size=0.02, output_interval=0.02,
                       start_values={"q_cmd[5]": 4.0} if v == 2 else {"q_cmd": [0, 0, 0.5, 0.5, 4.0, 1.2e5]},
                       output=["q[5]"] if v == 2 else ["q"])
    last = res[-1]["q[5]"] if v == 2 else res[-1]["q"][4]
    assert len(res) == 2 and 0.5 < last < 4.0  # one step of the tendon-3 lag towards its set-point


def test_cross_platform_without_ziglang_is_one_line(tmp_path, monkeypatch, capsys):
    import importlib.util

    from softarm_fmu import cli

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ziglang" else real(name, *a))
    rc = cli.main(["build", "--platforms", "linux64,win64", "--model", "SoftArm", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "'ziglang'" in err and "[cross]" in err, err
    assert not (tmp_path / "o" / "SoftArm-fmi2.fmu").exists()
    # the default platform set needs no ziglang
    assert build.build_fmu(2, tmp_path / "native", platforms=None).is_file()


def test_platform_names():
    assert build.parse_platforms(None) == ("linux64",)
    assert build.parse_platforms("darwin64, win64") == ("linux64", "win64", "darwin64")
    assert build.parse_platforms("all") == build.PLATFORM_NAMES
    with pytest.raises(build.BuildError, match="win32"):
        build.parse_platforms("win32")
