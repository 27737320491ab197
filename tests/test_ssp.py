"""SSP 1.0 archives of the closed loop (softarm_fmu.sim.ssp) and the container FMU (sim.container).

* ``softarm export-ssp`` writes an archive fmpy.ssp reads and validates against the SSP 1.0
  schemas (SystemStructure.ssd and both .ssv files), with components plant and controller,
  element-wise connections, DefaultExperiment stop time = duration, step = dt (annotation).
* ``softarm run FILE.ssp`` writes metrics.json and trajectory.csv; the run is the Python
  closed loop bit for bit (goals, x_tip).
* libcosim runs the same archive (its fixed-step algorithm passes values after the step:
  Jacobi) and agrees with our master's Jacobi run of it.
* Bad input: a missing resource, a connection to an unknown variable, a component of the
  wrong kind, a scenario with more obstacles than SoftArmNav holds: one line naming the
  thing, exit 2.
"""
from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from softarm_fmu.sim.run import execute
from softarm_fmu.sim.ssp import SSPError, export_ssp, read_ssp, run_libcosim, run_ssp
from softarm_fmu.sim.system import SystemDefinitionError, simulate_system


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "softarm_fmu.cli", *args], capture_output=True, text=True, cwd=cwd)


@pytest.fixture(scope="module")
def fig5_ssp(tmp_path_factory, fmu_paths) -> Path:
    return export_ssp("fig5", tmp_path_factory.mktemp("ssp") / "fig5.ssp", fmu=fmu_paths[2])


def test_fmpy_reads_and_validates_the_archive(fig5_ssp, tmp_path) -> None:
    from fmpy.ssp.ssd import read_ssd, read_ssv

    ssd = read_ssd(str(fig5_ssp), validate=True)
    assert [(c.name, c.source) for c in ssd.system.elements] == [
        ("controller", "resources/SoftArmNav-fmi2.fmu"), ("plant", "resources/SoftArm-fmi2.fmu")]
    conns = {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections}
    assert ("plant", "J[3,6]", "controller", "J[3,6]") in conns and ("controller", "q_cmd[6]", "plant", "q_cmd[6]") in conns
    assert len(conns) == 6 + 6 + 3 + 18 + 1
    with zipfile.ZipFile(fig5_ssp) as z:
        z.extractall(tmp_path)
        text = z.read("SystemStructure.ssd").decode()
    for name in ("controller", "plant"):
        assert read_ssv(str(tmp_path / "resources" / f"{name}.ssv"), validate=True).parameters
    from softarm_fmu.world.scenario import load_scenario

    assert f'<ssd:DefaultExperiment startTime="0.0" stopTime="{float(load_scenario("fig5").duration)!r}"' in text
    assert 'stepSize="0.02"' in text and 'algorithm="gauss-seidel"' in text


def test_our_master_runs_it_as_the_python_closed_loop(fig5_ssp, fmu_paths) -> None:
    ref = execute("fig5", "mfi", fmu=fmu_paths[2]).result
    o = run_ssp(fig5_ssp)
    assert o.result.goals_reached_at == ref.goals_reached_at
    np.testing.assert_array_equal(o.result.rec.x_tip, ref.rec.x_tip)
    np.testing.assert_array_equal(o.result.rec.q_cmd, ref.rec.q_cmd)


def test_softarm_run_ssp_writes_the_results(fig5_ssp, tmp_path) -> None:
    p = _cli("run", str(fig5_ssp), "--out", str(tmp_path / "r"), "--no-plots", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert m["goals_reached"] == 1 and m["success"]
    assert (tmp_path / "r" / "trajectory.csv").is_file()


def test_libcosim_runs_it_as_our_jacobi_master(fig5_ssp) -> None:
    pytest.importorskip("libcosimpy")
    s = read_ssp(fig5_ssp)
    ours = simulate_system(dataclasses.replace(s.system, algorithm="jacobi", stop_when_done=False))
    lc = run_libcosim(fig5_ssp)
    assert lc["goals_reached_at"] == ours.goals_reached_at
    assert np.max(np.abs(lc["x_tip"][1:] - ours.rec.x_tip[1:])) < 1e-9


def _rewrite(src: Path, dst: Path, drop: str | None = None, edit=None) -> Path:  # noqa: ANN001
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            if item.filename == drop:
                continue
            data = zin.read(item.filename)
            if edit is not None and item.filename == "SystemStructure.ssd":
                data = edit(data.decode()).encode()
            zout.writestr(item, data)
    return dst


@pytest.mark.parametrize("case,edit,drop,words", [
    ("missing resource", None, "resources/SoftArm-fmi2.fmu",
     ["component 'plant'", "resource 'resources/SoftArm-fmi2.fmu' is not in the archive"]),
    ("unknown variable", lambda t: t.replace('endConnector="x_tip[2]"', 'endConnector="x_tipp[2]"'), None,
     ["plant.x_tip[2] -> controller.x_tipp[2]", "no variable 'x_tipp'"]),
    ("model exchange", lambda t: t.replace('implementation="CoSimulation"', 'implementation="ModelExchange"', 1), None,
     ["component 'controller'", "implementation 'ModelExchange'"]),
    ("not an FMU", lambda t: t.replace('type="application/x-fmu-sharedlibrary"', 'type="application/x-ssp-package"', 1),
     None, ["component 'controller'", "type 'application/x-ssp-package'"]),
])
def test_bad_archives_are_one_line_naming_the_thing(fig5_ssp, tmp_path, case, edit, drop, words) -> None:
    bad = _rewrite(fig5_ssp, tmp_path / "bad.ssp", drop=drop, edit=edit)
    with pytest.raises(SystemDefinitionError) as ei:
        run_ssp(bad)
    for w in words:
        assert w in str(ei.value), str(ei.value)
    p = _cli("run", str(bad), "--out", str(tmp_path / "r"), "--no-plots", cwd=tmp_path)
    assert p.returncode == 2
    line = p.stderr.strip()
    assert "\n" not in line and all(w in line for w in words), line


def test_more_obstacles_than_the_controller_holds(tmp_path) -> None:
    from softarm_fmu.fmu.nav_variables import MAX_OBSTACLES

    n = MAX_OBSTACLES + 1
    obs = "".join(f'\n[[obstacles]]\ntype = "sphere"\ncenter = [{0.3 + 0.05 * i}, 0.3, 0.1]\nradius = 0.01\n'
                  for i in range(n))
    sc = tmp_path / "many.toml"
    sc.write_text('name = "many"\nduration = 1.0\n[start]\nq = [0.0, 0.0, 0.5, 0.5, 0.5, 1.2e5]\n'
                  '[[goals]]\nposition = [0.05, 0.0, 0.11]\n' + obs)
    p = _cli("export-ssp", str(sc), "--out", str(tmp_path / "many.ssp"), cwd=tmp_path)
    assert p.returncode == 2
    assert f"{n} obstacles; SoftArmNav holds at most {MAX_OBSTACLES}" in p.stderr and p.stderr.count("\n") == 1
    assert not (tmp_path / "many.ssp").exists()


def test_missing_archive_and_not_a_zip(tmp_path) -> None:
    with pytest.raises(SSPError, match="does not exist"):
        read_ssp(tmp_path / "none.ssp")
    (tmp_path / "x.ssp").write_text("not a zip")
    with pytest.raises(SSPError, match="'x.ssp' is not a zip archive"):
        read_ssp(tmp_path / "x.ssp")


@pytest.mark.parametrize("fmi", [3])
def test_fmi3_archive_connects_arrays_and_runs(tmp_path, fmi: int, fmu_paths) -> None:
    p = export_ssp("fig5", tmp_path / "fig5-3.ssp", fmi=fmi, fmu=fmu_paths[3])
    with zipfile.ZipFile(p) as z:
        assert 'startConnector="J" endElement="controller" endConnector="J"' in z.read("SystemStructure.ssd").decode()
    ref = execute("fig5", "mfi", fmu=fmu_paths[3]).result
    o = run_ssp(p)
    np.testing.assert_array_equal(o.result.rec.x_tip, ref.rec.x_tip)


def test_libcosim_starts_from_the_archives_state(tmp_path, fmu_paths) -> None:
    """fig7 starts at 135 kPa (the FMU's default is 120 kPa): libcosim's SSP loader skips the
    start of the output ``q``, run_libcosim sets it through libcosim, and the run is our Jacobi run."""
    pytest.importorskip("libcosimpy")
    ssp = export_ssp("fig7", tmp_path / "fig7.ssp", fmu=fmu_paths[2])
    s = read_ssp(ssp)
    assert s.system.component("plant").starts["q"][5] == 135000.0
    ours = simulate_system(dataclasses.replace(s.system, algorithm="jacobi", stop_when_done=False))
    lc = run_libcosim(ssp, record=("x_tip", "q"))
    assert lc["q"][1][5] == pytest.approx(135000.0, abs=1e-6)  # q_cmd = q0: the pressure holds
    assert lc["goals_reached_at"] == ours.goals_reached_at
    n = ours.rec.n
    assert np.max(np.abs(lc["x_tip"][1:n] - ours.rec.x_tip[1:n])) < 1e-9


@pytest.fixture(scope="module")
def fig7_body_ssp(tmp_path_factory, fmu_paths) -> Path:
    d = tmp_path_factory.mktemp("ssp-body")
    p = _cli("export-ssp", "fig7", "--avoidance", "body", "--out", str(d / "fig7-body.ssp"), cwd=d)
    assert p.returncode == 0, p.stderr
    return d / "fig7-body.ssp"


def test_body_mode_archive_connects_the_body_outputs(fig7_body_ssp) -> None:
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(fig7_body_ssp), validate=True)
    conns = {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections}
    assert len(conns) == 6 + 6 + 3 + 18 + 1 + 1 + 1 + 11 * 18  # tip mode's + phi, length, J_body
    assert ("plant", "J_body[11,3,6]", "controller", "J_body[11,3,6]") in conns
    assert ("plant", "phi", "controller", "phi") in conns
    s = read_ssp(fig7_body_ssp)
    assert int(s.system.component("controller").parameters["avoidance"]) == 1


def test_body_mode_archive_runs_as_the_python_body_controller(fig7_body_ssp, fmu_paths) -> None:
    ref = execute("fig7", "mfi", fmu=fmu_paths[2], avoidance="body").result
    o = run_ssp(fig7_body_ssp).result
    assert o.goals_reached_at == ref.goals_reached_at
    assert o.rec.n == ref.rec.n
    # SoftArmNav solves the body corrections with its own elimination / SVD: rounding, not bits
    np.testing.assert_allclose(o.rec.x_tip[:o.rec.n], ref.rec.x_tip[:ref.rec.n], rtol=0, atol=1e-9)
    assert np.isfinite(o.rec.channels["body_s"][:o.rec.n]).any()  # the body readings acted, recorded


def test_body_mode_archive_in_libcosim_is_our_jacobi_run(fig7_body_ssp) -> None:
    pytest.importorskip("libcosimpy")
    s = read_ssp(fig7_body_ssp)
    ours = simulate_system(dataclasses.replace(s.system, algorithm="jacobi", stop_when_done=False))
    lc = run_libcosim(fig7_body_ssp)
    assert lc["goals_reached_at"] == ours.goals_reached_at
    n = ours.rec.n
    assert np.max(np.abs(lc["x_tip"][1:n] - ours.rec.x_tip[1:n])) < 1e-9


def test_body_mode_container_runs_as_the_python_body_controller(tmp_path, fmu_paths) -> None:
    pytest.importorskip("fmu_manipulation_toolbox")
    from softarm_fmu.sim.container import run_container

    p = _cli("export-container", "fig5", "--avoidance", "body", "--out", str(tmp_path / "fig5-body.fmu"),
             cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    ref = execute("fig5", "mfi", fmu=fmu_paths[2], avoidance="body").result
    from softarm_fmu.world.scenario import load_scenario

    c = run_container(tmp_path / "fig5-body.fmu", float(load_scenario("fig5").duration), ref.dt)
    n = min(len(c["x_tip"]), ref.rec.n)
    assert n == ref.rec.n
    assert round(c["goal_time"][0] / ref.dt) == round(ref.goals_reached_at[0] / ref.dt)
    np.testing.assert_allclose(c["x_tip"][1:n], ref.rec.x_tip[1:n], rtol=0, atol=1e-9)


def test_body_mode_with_the_supply_is_refused(tmp_path) -> None:
    p = _cli("export-ssp", "fig7", "--supply", "--avoidance", "body", "--out", str(tmp_path / "x.ssp"), cwd=tmp_path)
    assert p.returncode == 2 and "--avoidance body" in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_libcosim_runs_the_container_as_the_python_closed_loop(tmp_path, fmu_paths) -> None:
    """One container slave keeps the Gauss-Seidel order in libcosim: the Python loop bit for bit (tip)."""
    pytest.importorskip("libcosimpy")
    pytest.importorskip("fmu_manipulation_toolbox")
    from softarm_fmu.sim.container import export_container, run_container_libcosim

    ref = execute("fig7", "mfi", fmu=fmu_paths[2]).result
    c = export_container("fig7", tmp_path / "fig7.fmu", fmu=fmu_paths[2])
    from softarm_fmu.world.scenario import load_scenario

    lc = run_container_libcosim(c, float(load_scenario("fig7").duration), ref.dt)
    n = ref.rec.n
    np.testing.assert_array_equal(lc["x_tip"][:n - 1], ref.rec.x_tip[1:n])  # row k: after step k + 1
    assert [round(t / ref.dt) for t in lc["goal_time"][:4]] == [round(t / ref.dt) for t in ref.goals_reached_at]
