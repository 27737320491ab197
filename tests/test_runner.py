"""``softarm run`` and :func:`softarm_fmu.sim.run.run_scenario`: parameters, outputs, --fmu, errors."""
from __future__ import annotations

import csv
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from softarm_fmu.sim import commands
from softarm_fmu.sim import run as runner
from softarm_fmu.cli import main
from softarm_fmu.errors import FMUError, ParameterError, RunIncomplete
from softarm_fmu.sim.cosim import ControllerBase
from softarm_fmu.evaluation.metrics import METRIC_KEYS

TINY = """
name = "tiny"
duration = 2.0
[start]
q = [0.0, 0.0, 0.5, 0.5, 0.5, 1.2e5]
[[goals]]
position = [0.03, 0.01, 0.115]
[[obstacles]]
type = "sphere"
center = [0.10, 0.10, 0.10]
radius = 0.02
"""


@pytest.fixture()
def tiny(tmp_path: Path) -> Path:
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    return p


# ----------------------------------------------------------------------------- parameters


def test_parse_params_splits_gains_and_plant_parameters() -> None:
    g, p = runner.parse_params(["K_v=40", "lambda=0", "plant.tau[3]=0", "plant.q_max=1,1,5,5,5,2.5e5"])
    assert g == {"K_v": "40", "lambda": "0"}
    assert p == {"tau[3]": 0.0, "q_max": [1.0, 1.0, 5.0, 5.0, 5.0, 2.5e5]}
    assert runner.parse_params({"plant.r": 0.02, "c": 1.0}) == ({"c": 1.0}, {"r": 0.02})


@pytest.mark.parametrize("item,match", [
    ("K_v", r"'K_v'.*NAME=VALUE"),
    ("plant.tau[3]=fast", r"'plant.tau\[3\]'.*'fast'"),
    ("plant.=1", r"'plant.'"),
    ("plant.r=nan", r"'plant.r'.*not finite"),
])
def test_parse_params_rejects_malformed_items(item: str, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        runner.parse_params([item])


@pytest.mark.parametrize("param,needle", [
    ("K_x=1", "K_x"),
    ("K_v=abc", "K_v"),
    ("v_d=-1", "v_d"),
    ("plant.nope=1", "nope"),
    ("plant.tau[9]=0", "tau"),
    ("plant.q=0", "'q'"),
])
def test_bad_param_on_the_command_line_is_a_parameter_error_naming_it(
        fmu_paths, tiny: Path, tmp_path: Path, capsys, param: str, needle: str) -> None:
    out = tmp_path / "out"
    rc = main(["run", str(tiny), "--fmu", str(fmu_paths[2]), "--param", param, "--out", str(out), "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 2 and needle in err and "error" in err
    assert not (out / "metrics.json").exists()  # rejected before any co-simulation
    with pytest.raises(ParameterError, match=needle.replace("[", r"\[")):
        runner.run_scenario(tiny, params=[param], fmu=fmu_paths[2])


# ----------------------------------------------------------------------------- outputs


def test_run_writes_metrics_trajectory_and_pictures(fmu_paths, tiny: Path, tmp_path: Path) -> None:
    import matplotlib.image as mpimg

    out = tmp_path / "run"
    m = runner.run_scenario(tiny, "mfi", fmu=fmu_paths[2], out=out)
    on_disk = json.loads((out / "metrics.json").read_text())
    assert set(METRIC_KEYS) <= set(on_disk)
    assert on_disk["scenario"] == "tiny" and on_disk["controller"] == "mfi" and on_disk["fmi_version"] == 2
    assert on_disk["steps"] == m["steps"] and on_disk["error"] is None
    with open(out / "trajectory.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == m["steps"] + 1
    assert {"t", "q_base_x", "q_cmd_p", "x_tip_z", "length", "tip_clearance", "body_clearance"} <= set(rows[0])
    t = np.array([float(r["t"]) for r in rows])
    np.testing.assert_allclose(np.diff(t), 0.02, rtol=0, atol=1e-9)
    # the CSV's clearance column reproduces the metric
    assert min(float(r["tip_clearance"]) for r in rows) == pytest.approx(m["min_tip_clearance_m"], rel=1e-8)
    for png in ("snapshots.png", "actuators.png", "timeseries.png"):
        img = mpimg.imread(out / png)
        assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200


def test_fmu_option_runs_a_copy_of_the_fmu(fmu_paths, tiny: Path, tmp_path: Path, capsys) -> None:
    copy = tmp_path / "elsewhere" / "AnotherPlant.fmu"
    copy.parent.mkdir()
    shutil.copy(fmu_paths[2], copy)
    out = tmp_path / "copy"
    rc = main(["run", str(tiny), "--fmu", str(copy), "--out", str(out), "--no-plots"])
    assert rc == 0, capsys.readouterr().err
    assert "results in" in capsys.readouterr().out
    m = json.loads((out / "metrics.json").read_text())
    assert m["fmu"] == str(copy.resolve())
    ref = runner.execute(tiny, "mfi", fmu=fmu_paths[2])
    traj = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    assert m["steps"] == ref.metrics["steps"]
    np.testing.assert_allclose(traj[:, 13:16], ref.result.rec.x_tip, rtol=1e-9, atol=1e-12)


def test_run_through_fmi3(fmu_paths, tiny: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "fmi3"
    assert main(["run", str(tiny), "--fmi", "3", "--controller", "efp", "--out", str(out), "--no-plots"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["fmi_version"] == 3 and m["controller"] == "efp" and m["fmu"].endswith("fmi3.fmu")
    ref = runner.execute(tiny, "efp", fmu=fmu_paths[2])
    assert m["steps"] == ref.metrics["steps"]
    assert m["final_error_m"] == pytest.approx(ref.metrics["final_error_m"], rel=1e-9, abs=1e-12)


def test_missing_fmu_path_is_reported(tiny: Path, tmp_path: Path, capsys) -> None:
    rc = main(["run", str(tiny), "--fmu", str(tmp_path / "none.fmu"), "--no-plots", "--out", str(tmp_path)])
    assert rc == 2 and "none.fmu" in capsys.readouterr().err


def test_ideal_sets_tau_to_zero_before_explicit_plant_parameters(fmu_paths, tiny: Path) -> None:
    # --ideal and no rate limit: every state is the clamped previous set-point
    o = runner.execute(tiny, "mfi", fmu=fmu_paths[2], ideal=True, params=["plant.rate_max=0"])
    rec, p = o.result.rec, o.result.plant
    np.testing.assert_allclose(rec.q[1:], np.clip(rec.q_cmd[:-1], p.q_min, p.q_max), rtol=1e-15, atol=0)
    assert o.metrics["ideal"] is True and o.metrics["params"] == {"plant.rate_max": 0.0}
    # an explicit element after --ideal wins: base x lags again
    o2 = runner.execute(tiny, "mfi", fmu=fmu_paths[2], ideal=True, params=["plant.rate_max=0", "plant.tau[1]=0.1"])
    d = o2.result.rec.q[1:, 0] - o2.result.rec.q_cmd[:-1, 0]
    assert np.max(np.abs(d)) > 1e-6


class _NaNController(ControllerBase):
    """Sends a NaN tendon set-point from its 20th call on."""

    def __init__(self, q0_hint=None):
        self.calls = 0
        self.goals_reached_at = [None]
        self.done = False

    def reset(self, q0, x0):
        self.u = np.array(q0, dtype=float)

    def step(self, q, x, J, kappa):
        self.calls += 1
        u = self.u.copy()
        if self.calls >= 20:
            u[3] = math.nan
        return u


def test_fmu_error_mid_run_writes_the_recorded_part(fmu_paths, tiny: Path, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(runner, "_default_controller_factory", lambda kind, gains, sc, *rest: lambda p: _NaNController())
    out = tmp_path / "partial"
    with pytest.raises(RunIncomplete, match=r"q_cmd\[4\]") as ei:
        runner.run_scenario(tiny, "mfi", fmu=fmu_paths[2], out=out)
    # the master stops the NaN before the FMU sees it and blames the controller
    assert isinstance(ei.value.__cause__, ParameterError) and ei.value.partial.result.steps == 19
    m = json.loads((out / "metrics.json").read_text())
    assert m["error"].startswith("ParameterError") and m["steps"] == 19 and m["complete"] is False
    traj = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    assert traj.shape[0] == 20 and np.all(np.isfinite(traj[:, 13:16]))


def test_demo_runs_the_three_claims_and_prints_the_table(fmu_paths, tmp_path: Path, capsys, monkeypatch) -> None:
    seen = []
    # validation has its own tests (test_validate.py); here only that the demo asks for it
    monkeypatch.setattr(commands, "_demo_validate", lambda paths: seen.extend(paths) or [])
    out = tmp_path / "demo"
    rc = main(["demo", "--out", str(out)])
    text = capsys.readouterr().out
    assert sorted(Path(p).name for p in seen) == sorted(p.name for p in fmu_paths.values())
    for scen, ctrl, _ in commands.DEMO_RUNS:
        d = out / f"{scen}-{ctrl}"
        assert (d / "metrics.json").is_file() and (d / "snapshots.png").is_file()
        assert f"{scen} {ctrl.upper()}: paper:" in text
    summary = json.loads((out / "summary.json").read_text())
    assert [(r["scenario"], r["controller"]) for r in summary["runs"]] == [(s, c) for s, c, _ in commands.DEMO_RUNS]
    assert "NOT as claimed" not in text and rc == 0
    header = next(line for line in text.splitlines() if line.startswith("scenario"))
    assert "success" in header and "jerk" in header
