"""Building and packaging the SoftArm FMU (softarm_fmu.fmu.build).

Both FMUs build and hold exactly the files an importer and a rebuilding tool need; the
build is incremental (no recompilation when nothing changed, a rebuild when a source
changes); compiler failures surface as BuildError with the compiler's message; and the
shipped sources recompile elsewhere (fmutool -compile-sources, and gcc driven by
buildDescription.xml as parsed by fmpy) into a binary that simulates exactly like the
shipped one.
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from softarm_fmu.fmu import build, codegen, model_description as md
from softarm_fmu.errors import BuildError
from softarm_fmu.resources import fmu_src_dir
from softarm_fmu.fmu.validate import fmutool_command

#: A set-point step inside every actuator range (base moves, tendon 1 pulls, pressure rises).
Q_CMD = [0.05, -0.03, 2.0, 0.5, 0.1, 1.5e5]


def _start_values(fmi_version: int) -> dict:
    if fmi_version == 2:
        return {f"q_cmd[{j + 1}]": x for j, x in enumerate(Q_CMD)}
    return {"q_cmd": Q_CMD}


def _x_tip(fmu: Path, fmi_version: int, steps: int = 25, step: float = 0.02) -> np.ndarray:
    names = ["x_tip[1]", "x_tip[2]", "x_tip[3]"] if fmi_version == 2 else ["x_tip"]
    res = simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=steps * step, step_size=step,
                       output_interval=step, start_values=_start_values(fmi_version), output=names)
    if fmi_version == 2:
        return np.column_stack([res[n] for n in names])
    return np.asarray(res["x_tip"], dtype=float).reshape(len(res), 3)


@pytest.fixture()
def src_copy(tmp_path, monkeypatch) -> Path:
    """A private copy of fmu_src/SoftArm, used as the project root by the build."""
    root = tmp_path / "root"
    shutil.copytree(fmu_src_dir(), root / "fmu_src" / "SoftArm")
    shutil.copytree(fmu_src_dir().parent / "common", root / "fmu_src" / "common")  # fmi2_log.h
    monkeypatch.setenv("SOFTARM_ROOT", str(root))
    return root / "fmu_src" / "SoftArm"


@pytest.fixture()
def compile_calls(monkeypatch) -> list:
    """Counts calls of the compiler step of the build."""
    calls: list = []
    real = build._compile

    def counting(*args, **kwargs):
        calls.append(args)
        return real(*args, **kwargs)

    monkeypatch.setattr(build, "_compile", counting)
    return calls


# --------------------------------------------------------------------------- layout
@pytest.mark.parametrize("v", [2, 3])
def test_zip_layout(fmu_paths, v):
    fmu = fmu_paths[v]
    assert fmu.is_file() and fmu.name == f"SoftArm-fmi{v}.fmu"
    src = fmu_src_dir()
    other = "fmi3Functions.c" if v == 2 else "fmi2Functions.c"
    c_files = sorted(p.name for p in src.glob("*.c") if p.name != other)
    headers = sorted(p.name for p in src.glob("*.h"))
    shared = ["fmi2_log.h"]  # from fmu_src/common: the '%'-escaping FMI 2.0 logger call
    expected = {"modelDescription.xml", f"binaries/{build.platform_dir(v)}/SoftArm{build.library_suffix()}"}
    expected |= {f"sources/{n}" for n in c_files + headers + shared}
    if v == 3:
        expected.add("sources/buildDescription.xml")
    with zipfile.ZipFile(fmu) as zf:
        names = set(zf.namelist())
        assert names == expected
        assert f"fmi{v}Functions.c" in c_files and "vr.h" in headers and "model.h" in headers
        for n in c_files + headers:  # the shipped sources are the checkout's
            assert zf.read(f"sources/{n}") == (src / n).read_bytes(), n
        for n in shared:
            assert zf.read(f"sources/{n}") == (src.parent / "common" / n).read_bytes(), n
    mdl = read_model_description(str(fmu))
    if v == 2:  # FMI 2.0 lists its C files in <SourceFiles>
        assert sorted(mdl.buildConfigurations[0].sourceFileSets[0].sourceFiles) == c_files


def test_platform_folder_names():
    import platform
    import sys

    arch = {"x86_64": "x86_64", "amd64": "x86_64", "aarch64": "aarch64", "arm64": "aarch64"}[platform.machine().lower()]
    system = {"linux": "linux", "darwin": "darwin"}[sys.platform]
    assert build.platform_dir(3) == f"{arch}-{system}"  # FMI 3.0 platform tuple
    assert build.platform_dir(2) == f"{system}64"       # FMI 2.0 names (fmpy's choice on ARM)
    assert build.library_suffix() == {"linux": ".so", "darwin": ".dylib"}[system]


def test_fmi3_build_description(fmu_paths):
    mdl = read_model_description(str(fmu_paths[3]), validate=True)  # reads buildDescription.xml too
    (config,) = mdl.buildConfigurations
    assert config.modelIdentifier == "SoftArm"
    (fileset,) = config.sourceFileSets
    assert fileset.language == "C99"
    other = "fmi2Functions.c"
    assert sorted(fileset.sourceFiles) == sorted(p.name for p in fmu_src_dir().glob("*.c") if p.name != other)


def test_stamp_and_token(fmu_paths):
    content = build.content_digest()
    for v, fmu in fmu_paths.items():
        token = build.fmu_token(v, content)
        stamp = json.loads(build.stamp_path(fmu).read_text())
        assert stamp["token"] == token and stamp["fmi_version"] == v
        assert read_model_description(str(fmu)).guid == token
        assert build.is_up_to_date(v, fmu.parent)


# --------------------------------------------------------------------------- incremental
def test_second_build_does_not_recompile(tmp_path, compile_calls):
    first = build.build_fmu(2, tmp_path)
    assert len(compile_calls) == 1
    before = (first.stat().st_mtime_ns, first.stat().st_ino, first.read_bytes())
    again = build.build_fmu("2.0", tmp_path)
    assert again == first and len(compile_calls) == 1
    assert (again.stat().st_mtime_ns, again.stat().st_ino, again.read_bytes()) == before
    forced = build.build_fmu(2, tmp_path, force=True)
    assert forced == first and len(compile_calls) == 2


def test_source_change_rebuilds_with_a_new_token(tmp_path, src_copy, compile_calls):
    out = tmp_path / "out"
    fmu = build.build_fmu(3, out)
    token = read_model_description(str(fmu)).guid
    assert not build.is_up_to_date(2, out)  # FMI 2.0 was never built here
    with open(src_copy / "model.c", "a") as fh:
        fh.write("\n/* an edit */\n")
    assert not build.is_up_to_date(3, out)
    fmu2 = build.build_fmu(3, out)
    assert fmu2 == fmu and len(compile_calls) == 2
    new_token = read_model_description(str(fmu2)).guid
    assert new_token != token and new_token == build.fmu_token(3, build.content_digest(src_copy), src_copy)
    with zipfile.ZipFile(fmu2) as zf:
        assert zf.read("sources/model.c").endswith(b"/* an edit */\n")


def test_shared_header_change_makes_the_build_stale(tmp_path, src_copy):
    out = tmp_path / "out"
    build.build_fmu(2, out)
    assert build.is_up_to_date(2, out)
    with open(src_copy.parent / "common" / "fmi2_log.h", "a") as fh:
        fh.write("\n/* an edit */\n")
    assert not build.is_up_to_date(2, out)
    with zipfile.ZipFile(build.build_fmu(2, out)) as zf:
        assert zf.read("sources/fmi2_log.h").endswith(b"/* an edit */\n")


def test_stale_vr_header_is_regenerated(tmp_path, src_copy):
    (src_copy / "vr.h").write_text("/* stale */\n")
    fmu = build.build_fmu(2, tmp_path)
    assert (src_copy / "vr.h").read_text() == codegen.vr_header()
    with zipfile.ZipFile(fmu) as zf:
        assert zf.read("sources/vr.h").decode() == codegen.vr_header()


def test_compiler_error_is_a_build_error_with_its_output(tmp_path, src_copy):
    with open(src_copy / "model.c", "a") as fh:
        fh.write("\n#error deliberately broken for the test\n")
    with pytest.raises(BuildError) as exc:
        build.build_fmu(2, tmp_path)
    msg = str(exc.value)
    assert "deliberately broken for the test" in msg and "model.c" in msg and "-Werror" in msg
    assert not (tmp_path / "SoftArm-fmi2.fmu").exists()


def test_missing_glue_and_bad_version(tmp_path, src_copy):
    with pytest.raises(BuildError, match="version 4"):
        build.build_fmu(4, tmp_path)
    (src_copy / "fmi3Functions.c").unlink()
    with pytest.raises(BuildError, match="fmi3Functions.c"):
        build.build_fmu(3, tmp_path)


def test_missing_compiler_is_a_build_error(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc-for-the-test")
    with pytest.raises(BuildError, match="cc-for-the-test"):
        build.build_fmu(2, tmp_path)


def test_cli_build_prints_one_path_per_line(tmp_path, capsys):
    rc = build.cli_build(argparse.Namespace(fmi="all", out=str(tmp_path), force=False))
    lines = capsys.readouterr().out.splitlines()
    assert rc == 0 and lines == [str(tmp_path.resolve() / f"SoftArm-fmi{v}.fmu") for v in (2, 3)]
    assert all(Path(p).is_file() for p in lines)


# --------------------------------------------------------------------------- rebuild from sources
def _without_binaries(fmu: Path, dest: Path) -> Path:
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item))
    return dest


@pytest.mark.parametrize("v", [2, 3])
def test_fmutool_compile_sources_gives_the_same_simulation(fmu_paths, tmp_path, v):
    bare = _without_binaries(fmu_paths[v], tmp_path / "bare.fmu")
    rebuilt = tmp_path / "rebuilt.fmu"
    proc = subprocess.run(fmutool_command() + ["-input", str(bare), "-compile-sources", "-output", str(rebuilt)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    with zipfile.ZipFile(rebuilt) as zf:
        assert f"binaries/{build.platform_dir(v)}/SoftArm{build.library_suffix()}" in zf.namelist()
    shipped, again = _x_tip(fmu_paths[v], v), _x_tip(rebuilt, v)
    assert np.all(np.isfinite(shipped)) and np.ptp(shipped[:, 0]) > 1e-3  # the tip really moved
    np.testing.assert_allclose(again, shipped, rtol=1e-12, atol=0)


def test_gcc_per_build_description_gives_the_same_simulation(fmu_paths, tmp_path):
    """Compile FMI 3.0 sources/ as fmpy reads buildDescription.xml, with the FMI headers of fmpy."""
    import xml.etree.ElementTree as ET

    from fmpy.model_description import read_build_description

    unzip = tmp_path / "fmu"
    with zipfile.ZipFile(fmu_paths[3]) as zf:
        zf.extractall(unzip)
    shutil.rmtree(unzip / "binaries")
    (config,) = read_build_description(str(unzip))
    (fileset,) = config.sourceFileSets
    lib = unzip / "binaries" / build.platform_dir(3) / f"{config.modelIdentifier}{build.library_suffix()}"
    lib.parent.mkdir(parents=True)
    # fmpy reads neither compilerOptions nor <Library>: the language gives the standard and the
    # libraries are read from the XML here
    libraries = [e.get("name") for e in ET.parse(unzip / "sources" / "buildDescription.xml")
                 .getroot().findall("BuildConfiguration/Library")]
    assert libraries == ["m"]
    cmd = (["gcc", "-shared", "-fPIC", "-O2", {"C99": "-std=c99"}[fileset.language]]
           + [f"-I{unzip / 'sources' / d}" for d in ["."] + fileset.includeDirectories]
           + [f"-I{build.fmi_headers_dir()}"]
           + [f"-D{d.name}" + (f"={d.value}" if d.value is not None else "") for d in fileset.preprocessorDefinitions]
           + [str(unzip / "sources" / s) for s in fileset.sourceFiles]
           + ["-o", str(lib)] + [f"-l{name}" for name in libraries])
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    repacked = tmp_path / "gcc.fmu"
    shutil.make_archive(str(repacked.with_suffix("")), "zip", unzip)
    repacked.with_suffix(".zip").rename(repacked)
    np.testing.assert_allclose(_x_tip(repacked, 3), _x_tip(fmu_paths[3], 3), rtol=1e-12, atol=0)
