"""Another exporter's plant: a SoftArm stand-in made by pythonfmu, closed-loop with the system master.

``tests/pythonfmu_plant/SoftArmPy.py`` (the reference equations of tests/reference_model.py
with first-order lags) is exported by ``pythonfmu build`` into an FMI 2.0 Co-Simulation FMU
whose state output ``q`` has no start value (initial = calculated).  The existing master
sets ``q`` before initialisation and fails; the system master sees from the model
description that ``q``'s start cannot be set, sets the declared set-point ``q_cmd``
instead, initialises, checks that ``q`` is the start, and the loop reaches fig5's goal.
"""
from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pythonfmu")

from softarm_fmu.sim.run import execute  # noqa: E402
from softarm_fmu.sim.system import StartValueError, closed_loop, simulate_system  # noqa: E402

HERE = Path(__file__).parent


@pytest.fixture(scope="module")
def py_plant(tmp_path_factory) -> Path:
    from pythonfmu.builder import FmuBuilder

    out = tmp_path_factory.mktemp("pythonfmu")
    return Path(FmuBuilder.build_FMU(HERE / "pythonfmu_plant" / "SoftArmPy.py", dest=out,
                                     project_files=[HERE / "reference_model.py"]))


def test_the_exported_state_has_no_start(py_plant) -> None:
    with zipfile.ZipFile(py_plant) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    q1 = next(v for v in root.iter("ScalarVariable") if v.get("name") == "q[1]")
    assert q1.get("causality") == "output" and q1.get("initial") in (None, "calculated")
    assert q1.find("Real").get("start") is None


def test_the_existing_master_cannot_start_it(py_plant, tmp_path) -> None:
    """``softarm run --fmu`` (the existing master) sets q and fails (in a subprocess: the FMU, freed after
    its Fatal status, may crash the interpreter that loaded it)."""
    proc = subprocess.run([sys.executable, "-m", "softarm_fmu.cli", "run", "fig5", "--fmu", str(py_plant),
                           "--out", str(tmp_path / "run"), "--no-plots"], capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    assert "fmi2SetReal(['q']) of 'SoftArmPy.fmu' returned Fatal" in proc.stderr


def test_the_system_master_starts_it_through_q_cmd_and_reaches_the_goal(py_plant, fmu_paths) -> None:
    system, sc, _ = closed_loop("fig5", "mfi", fmu=py_plant)
    res = simulate_system(system)
    np.testing.assert_allclose(res.rec.q[0], sc.q_start, rtol=0, atol=1e-12)  # the checked start state
    assert res.goals_reached_at[0] is not None and res.done
    # the stand-in follows the C plant closely (same equations, independent code)
    ref = execute("fig5", "mfi", fmu=fmu_paths[2]).result
    n = min(res.rec.n, ref.rec.n)
    assert np.max(np.abs(res.rec.x_tip[:n] - ref.rec.x_tip[:n])) < 1e-9


def test_a_start_the_set_point_cannot_reach_is_a_clear_error(py_plant) -> None:
    """Pressure start below q_min: the set-point is clamped at initialisation, so q is not the start."""
    from softarm_fmu.world.scenario import load_scenario

    sc = load_scenario("fig5")
    sc.q_start = np.array([0.0, 0.0, 0.5, 0.5, 0.5, 0.9e5])
    system, _, _ = closed_loop(sc, "mfi", fmu=py_plant)
    with pytest.raises(StartValueError, match=r"start plant\.q: 'SoftArmPy.fmu' declares 'q' without an exact/approx "
                                              r"start.*q\[6\] = 100000\.0, wanted 90000\.0.*cannot be imposed"):
        simulate_system(system)
