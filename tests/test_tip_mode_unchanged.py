"""``avoidance = "tip"`` is the paper's behaviour, unchanged bit for bit.

``tests/data/tip_mode_trajectories.npz`` holds the tip path and every set-point
sent of fig5, fig6 and fig7 (MFI and EFP, default and ideal actuators, FMI 2.0)
recorded at the commit before body avoidance existed (its short hash is stored
in the file as ``commit``).  The same runs in tip mode must reproduce them to
1e-12 m / 1e-12 of a set-point: the controller's arithmetic in tip mode is the
same operation for operation, but the plant's last bits may move with the C
model (d174a58 replaced hypot in the curvature norm: differences of 3e-18 m in
the tip path, the same for the controller of the recording's commit), and any
change of the controller's tip-mode behaviour shows as millimetres within a step
or two near an obstacle.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softarm_fmu.controller.core import Controller, PlantInfo
from softarm_fmu.controller.sensor import Sensor
from softarm_fmu.sim.run import execute
from softarm_fmu.world.scenario import load_scenario

DATA = Path(__file__).parent / "data" / "tip_mode_trajectories.npz"
CASES = [(sc, c, a) for sc in ("fig5", "fig6", "fig7") for c in ("mfi", "efp") for a in ("default", "ideal")]


@pytest.fixture(scope="module")
def golden() -> dict[str, np.ndarray]:
    with np.load(DATA) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.parametrize("scenario,kind,act", CASES)
def test_tip_mode_reproduces_the_recorded_trajectories(fmu_paths, golden, scenario: str, kind: str,
                                                      act: str) -> None:
    sc = load_scenario(scenario)

    def make(p):  # noqa: ANN001, ANN202
        from softarm_fmu.controller.gains import Gains

        g = Gains()
        return Controller(g, PlantInfo.from_values(p), sc.goals, Sensor(sc.obstacles, g.r_l), kind=kind,
                          avoidance="tip")

    o = execute(sc, kind, fmu=fmu_paths[2], ideal=(act == "ideal"), make_controller=make)
    key = f"{scenario}_{kind}_{act}"
    assert o.result.rec.x_tip.shape == golden[key + "_x_tip"].shape
    np.testing.assert_allclose(o.result.rec.x_tip, golden[key + "_x_tip"], rtol=0, atol=1e-12)
    ref = golden[key + "_q_cmd"]
    np.testing.assert_allclose(o.result.rec.q_cmd, ref, rtol=1e-12, atol=1e-12)


def test_the_recording_is_from_before_body_mode(golden) -> None:
    assert str(golden["commit"]) == "2b8fc09"
