"""``guid`` (FMI 2.0) and ``instantiationToken`` (FMI 3.0): one per FMI version.

Each token is derived from the content digest (sources, variable table,
generator code) and that version's model description rendered without the
token (``model_description.fmu_token``).  The C code does not check the token
(``fmu_src/SoftArm/README.md``, Limitations), so nothing is compiled in.

The rebuilds here reuse the binary of the session's FMU instead of running the
compiler (the token does not depend on the binary), so they take milliseconds.
"""
from __future__ import annotations

import json
import re
import shutil
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from softarm_fmu.fmu import build, model_description as md
from softarm_fmu.resources import fmu_src_dir

UUID_RE = r"\{[0-9a-f]{8}-[0-9a-f]{4}-5[0-9a-f]{3}-[89ab][0-9a-f]{3}-[0-9a-f]{12}\}"


def _token(fmu: Path) -> str:
    return read_model_description(str(fmu)).guid


def _xml(fmu: Path) -> str:
    with zipfile.ZipFile(fmu) as zf:
        return zf.read("modelDescription.xml").decode()


@pytest.fixture()
def no_compile(monkeypatch, fmu_paths) -> list:
    """Replace the compiler step by a copy of the session FMU's binary; records the calls."""
    calls: list = []

    def fake_compile(stage: Path, fmi_version: int, c_names, cc) -> Path:
        calls.append(fmi_version)
        rel = f"binaries/{build.platform_dir(fmi_version)}/{md.MODEL_IDENTIFIER}{build.library_suffix()}"
        out = stage / rel
        out.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(fmu_paths[fmi_version]) as zf:
            out.write_bytes(zf.read(rel))
        return out

    monkeypatch.setattr(build, "_compile", fake_compile)
    return calls


@pytest.fixture()
def src_copy(tmp_path, monkeypatch) -> Path:
    """A private copy of fmu_src/SoftArm, used as the project root by the build."""
    root = tmp_path / "root"
    shutil.copytree(fmu_src_dir(), root / "fmu_src" / "SoftArm")
    shutil.copytree(fmu_src_dir().parent / "common", root / "fmu_src" / "common")  # fmi2_log.h
    monkeypatch.setenv("SOFTARM_ROOT", str(root))
    return root / "fmu_src" / "SoftArm"


def test_the_two_versions_have_different_tokens(fmu_paths):
    t2, t3 = _token(fmu_paths[2]), _token(fmu_paths[3])
    assert re.fullmatch(UUID_RE, t2) and re.fullmatch(UUID_RE, t3)
    assert t2 != t3
    for v, fmu in fmu_paths.items():
        stamp = json.loads(build.stamp_path(fmu).read_text())
        assert stamp["token"] == _token(fmu) == build.fmu_token(v)
        # the other version's token appears nowhere in this version's description
        assert (t3 if v == 2 else t2) not in _xml(fmu)


def test_token_is_the_hash_of_the_description_without_it(fmu_paths):
    for v, fmu in fmu_paths.items():
        token = _token(fmu)
        xml = _xml(fmu)
        assert xml.count(token) == 1
        stamp = json.loads(build.stamp_path(fmu).read_text())
        sources = [n for n in stamp["sources"] if n.endswith(".c")] if v == 2 else ()
        assert xml.replace(token, md.TOKEN_PLACEHOLDER) == md.model_description(v, md.TOKEN_PLACEHOLDER, sources)
        assert md.fmu_token(v, stamp["content_digest"], sources) == token


def test_tokens_are_stable_across_rebuilds_of_unchanged_sources(tmp_path, fmu_paths, no_compile):
    first = {v: _token(build.build_fmu(v, tmp_path / "a")) for v in (2, 3)}
    again = {v: _token(build.build_fmu(v, tmp_path / "a", force=True)) for v in (2, 3)}
    elsewhere = {v: _token(build.build_fmu(v, tmp_path / "b")) for v in (2, 3)}
    assert no_compile == [2, 3, 2, 3, 2, 3]
    assert first == again == elsewhere == {v: _token(f) for v, f in fmu_paths.items()}


def test_token_changes_when_the_model_description_changes(tmp_path, fmu_paths, no_compile, monkeypatch):
    before = {v: _token(f) for v, f in fmu_paths.items()}
    content = build.content_digest()
    # an FMI 3.0-only part of the description: only the FMI 3.0 token moves
    monkeypatch.setattr(md, "_fmi3_interfaces", _with_extra_flag(md._fmi3_interfaces))
    assert build.content_digest() == content  # same sources and generator files
    flagged = {v: _token(build.build_fmu(v, tmp_path)) for v in (2, 3)}
    assert flagged[3] != before[3] and flagged[2] == before[2]
    assert 'canReturnEarlyAfterIntermediateUpdate="false"' in _xml(tmp_path / build.fmu_filename(3))
    # a part both descriptions share: both tokens move, and still differ
    monkeypatch.setattr(md, "DEFAULT_EXPERIMENT", dict(md.DEFAULT_EXPERIMENT, stopTime=20.0))
    moved = {v: _token(build.build_fmu(v, tmp_path)) for v in (2, 3)}
    assert moved[2] != before[2] and moved[3] not in (before[3], flagged[3]) and moved[2] != moved[3]
    assert no_compile == [2, 3, 2, 3]  # the token change alone makes the FMU out of date


def test_token_changes_when_a_source_changes(tmp_path, src_copy, fmu_paths, no_compile):
    before = {v: _token(build.build_fmu(v, tmp_path)) for v in (2, 3)}
    assert before == {v: _token(f) for v, f in fmu_paths.items()}
    with open(src_copy / "model.c", "a") as fh:
        fh.write("\n/* an edit */\n")
    after = {v: _token(build.build_fmu(v, tmp_path)) for v in (2, 3)}
    assert after[2] != before[2] and after[3] != before[3] and after[2] != after[3]
    assert after == {v: build.fmu_token(v) for v in (2, 3)}


def _with_extra_flag(real):
    def patched(root):
        real(root)
        for iface in root.findall("CoSimulation"):
            iface.set("canReturnEarlyAfterIntermediateUpdate", "false")
    return patched
