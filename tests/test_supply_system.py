"""controller -> SoftArmSupply -> plant: fig7 still reaches its goals; the system file, the SSP archive.

* fig7 (MFI) through the supply reaches all four goals, FMI 2.0 and 3.0, from the system file
  ``models/systems/fig7-supply.toml`` and from :func:`softarm_fmu.sim.supply.supply_loop`;
* the wiring: the arm's pressure is the supply's delivered pressure (plant ``tau[6] = 0``), the
  supply's set-point is the controller's ``q_cmd[6]``;
* ``softarm export-ssp --supply``: three FMUs in the archive, our master runs it bit for bit as
  the system, libcosim agrees with our Jacobi run of the archive (fig5);
* a bad system file or supply parameter is one error naming the file and the key.
"""
from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from softarm_fmu.errors import ParameterError
from softarm_fmu.fmu.nav_build import build_nav_fmu
from softarm_fmu.fmu.supply_build import build_supply_fmu
from softarm_fmu.sim.supply import load_system_file, supply_loop
from softarm_fmu.sim.system import SystemDefinitionError, simulate_system

ROOT = Path(__file__).resolve().parents[1]
SYSTEM_FILE = ROOT / "models" / "systems" / "fig7-supply.toml"


@pytest.fixture(scope="session")
def three(fmu_paths):
    out = os.environ.get("SOFTARM_TEST_FMU_DIR") or None
    return {v: {"fmu": fmu_paths[v], "nav_fmu": build_nav_fmu(v, out), "supply_fmu": build_supply_fmu(v, out)}
            for v in (2, 3)}


@pytest.mark.slow
@pytest.mark.parametrize("fmi", [2, 3])
def test_fig7_reaches_its_goals_through_the_supply(fmi, three):
    system, sc, _ = load_system_file(SYSTEM_FILE, fmi=fmi, **three[fmi])
    assert [c.name for c in system.components] == ["controller", "supply", "plant"]
    r = simulate_system(system)
    assert r.done and len(r.goals_reached_at) == len(sc.goals) == 4
    assert all(t is not None and t < sc.duration for t in r.goals_reached_at)
    ch = r.rec.channels
    # the arm's pressure is the supply's, which tracks the controller's pressure set-point
    assert np.array_equal(ch["q"][:, 5], ch["supply_p"])
    assert np.array_equal(ch["q_cmd"][:-1, 5], ch["supply_p"][1:])
    assert np.array_equal(ch["q_cmd"][:-1, :5], ch["nav_q_cmd"][:-1, :5])
    assert np.max(np.abs(ch["supply_p"][1:] - ch["nav_q_cmd"][:-1, 5])) < 5e3
    plant = next(c for c in system.components if c.name == "plant")
    assert plant.parameters["tau"][5] == 0.0 and plant.parameters["tau"][:5] == [0.1, 0.1, 0.05, 0.05, 0.05]


@pytest.mark.slow
def test_fmi2_and_fmi3_loops_agree(three):
    res = [simulate_system(supply_loop("fig5", fmi=v, **three[v])[0]) for v in (2, 3)]
    assert res[0].goals_reached_at == res[1].goals_reached_at
    assert np.array_equal(res[0].rec.x_tip, res[1].rec.x_tip)


@pytest.mark.slow
def test_ssp_archive_of_the_supply_loop(tmp_path, three):
    from softarm_fmu.sim.ssp import read_ssp, run_libcosim, write_ssp

    system, sc, _ = supply_loop("fig5", **three[2])
    ssp = write_ssp(system, sc, tmp_path / "fig5-supply.ssp")
    with zipfile.ZipFile(ssp) as z:
        names = set(z.namelist())
    assert {"resources/SoftArmSupply-fmi2.fmu", "resources/supply.ssv", "resources/controller.ssv"} <= names
    direct = simulate_system(system)
    s = read_ssp(ssp)
    via = simulate_system(s.system)
    assert via.goals_reached_at == direct.goals_reached_at and np.array_equal(via.rec.x_tip, direct.rec.x_tip)
    lc = run_libcosim(ssp)
    rj = simulate_system(dataclasses.replace(read_ssp(ssp).system, algorithm="jacobi", stop_when_done=False))
    n = min(len(lc["x_tip"]), len(rj.rec.x_tip))
    assert np.max(np.abs(lc["x_tip"][1:n] - rj.rec.x_tip[1:n])) < 1e-12
    assert lc["goals_reached_at"][0] is not None


def test_export_ssp_cli_with_the_supply(tmp_path, three):
    env = {**os.environ, "SOFTARM_BUILD_DIR": str(Path(three[2]["supply_fmu"]).parent)}
    out = tmp_path / "f7.ssp"
    p = subprocess.run([sys.executable, "-m", "softarm_fmu.cli", "export-ssp", "x", "--system", str(SYSTEM_FILE),
                        "--out", str(out)], capture_output=True, text=True, env=env)
    assert p.returncode == 0, p.stderr
    with zipfile.ZipFile(out) as z:
        ssd = z.read("SystemStructure.ssd").decode()
    assert 'name="supply"' in ssd and 'endElement="supply" endConnector="p_set"' in ssd
    assert 'startElement="supply" startConnector="p"' in ssd and 'endConnector="q_cmd[6]"' in ssd


def test_bad_system_file_and_supply_parameter(tmp_path, three):
    bad = tmp_path / "bad.toml"
    bad.write_text('scenario = "fig7"\nsuply = {}\n')
    with pytest.raises(SystemDefinitionError, match=r"bad.toml.*unknown key\(s\) \['suply'\]"):
        load_system_file(bad, **three[2])
    bad.write_text('scenario = "fig7"\n[supply]\nV_bladder = -1.0\n')
    with pytest.raises(SystemDefinitionError, match=r"bad.toml.*V_bladder = -1 is outside its physical range"):
        load_system_file(bad, **three[2])
    with pytest.raises(ParameterError, match=r"supply parameter 'tau' is not one of"):
        supply_loop("fig7", supply_params={"tau": 0.1}, **three[2])
