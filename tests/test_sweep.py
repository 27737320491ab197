"""``softarm sweep``: the parameter grid syntax, one command for a 2 x 3 grid on several scenes, a cell
recomputed by ``softarm run``/``execute`` gives the same outcome, the heat maps draw the table."""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from softarm_fmu.cli import main
from softarm_fmu.errors import ParameterError
from softarm_fmu.evaluation.environments import generate
from softarm_fmu.evaluation.metrics import wilson_interval
from softarm_fmu.sim.run import execute
from softarm_fmu.studies import sweep


# --------------------------------------------------------------------------- syntax


def test_range_list_and_constant() -> None:
    a, b, c, d = sweep.parse_axes(["K_P=2:12:6", "c=0.5,1.5,3", "plant.tau[6]=0.1", "K_v=1:1:1"])
    assert a.name == "K_P" and a.numbers == (2.0, 4.0, 6.0, 8.0, 10.0, 12.0) and a.swept
    assert b.values == ("0.5", "1.5", "3") and b.numbers == (0.5, 1.5, 3.0)
    assert c.name == "plant.tau[6]" and c.values == ("0.1",) and not c.swept
    assert d.values == ("1.0",) and not d.swept
    cells = sweep.grid([a, b, c])
    assert len(cells) == 18 and cells[0] == {"K_P": "2.0", "c": "0.5", "plant.tau[6]": "0.1"}
    assert cells[1]["c"] == "1.5" and cells[3]["K_P"] == "4.0"  # the first parameter varies slowest
    # a range value passed on round-trips exactly (softarm run --param K_P=<value> is the same float)
    assert [float(v) for v in a.values] == list(np.linspace(2, 12, 6))


@pytest.mark.parametrize("item, match", [
    ("K_P", "expected NAME=VALUES"),
    ("=1,2", "empty parameter name"),
    ("K_P=", "no value"),
    ("K_P=1:2", "start:stop:count, got 2 fields"),
    ("K_P=1:2:3:4", "got 4 fields"),
    ("K_P=a:2:3", "range start 'a'"),
    ("K_P=1:inf:3", "range stop 'inf'"),
    ("K_P=1:2:x", "range count 'x'"),
    ("K_P=1:2:2.5", "range count '2.5'"),
    ("K_P=1:2:0", "at least 1"),
    ("K_P=1,,2", "empty element"),
    ("K_P=1,2,1", "listed twice"),
])
def test_bad_syntax_names_the_item(item: str, match: str) -> None:
    with pytest.raises(ParameterError, match=match) as ei:
        sweep.parse_axis(item)
    assert repr(item) in str(ei.value)


def test_a_name_given_twice_is_refused() -> None:
    with pytest.raises(ParameterError, match="'c=3'.*already given by 'c=1,2'"):
        sweep.parse_axes(["c=1,2", "c=3"])


@pytest.mark.parametrize("argv, match", [
    (["sweep", "fig5", "--param", "K_P=1:2"], "'K_P=1:2'"),
    (["sweep", "fig5", "--param", "K_nope=1,2"], "'K_nope=1,2'.*unknown controller gain"),
    (["sweep", "fig5", "--param", "plant.tau[9]=0.1,0.2"], r"'plant.tau\[9\]=0.1,0.2'"),
    (["sweep", "fig5", "--param", "c=1,x"], "'c=1,x'.*must be a number"),
    (["sweep", "fig5", "--param", "plant.tau[6]=0.05,-1"],
     r"'plant.tau\[6\]=0.05,-1'.*plant.tau\[6\] = -1 is outside its allowed range \[0, 1000\]"),
    (["sweep", "fig5", "--param", "plant.q_min[6]=0,2e5", "--param", "plant.q_max[6]=1.5e5,3e5"],
     r"the cell plant.q_min\[6\]=2e5 plant.q_max\[6\]=1.5e5: plant.q_min\[6\] = 200000 exceeds "
     r"plant.q_max\[6\] = 150000"),
    (["sweep", "--param", "c=1,2"], "a scenario .* or --env"),
    (["sweep", "fig5", "--env", "paper", "--param", "c=1,2"], "not both"),
    (["sweep", "fig5", "--seeds", "3", "--param", "c=1,2"], "--seeds applies to --env only"),
    (["sweep", "--env", "forest", "--param", "c=1,2"], "'forest'"),
])
def test_cli_errors_exit_2_naming_the_item(argv: list[str], match: str, capsys, fmu_paths, tmp_path) -> None:
    assert main([*argv, "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("softarm sweep: error: ")
    import re

    assert re.search(match, err), err
    assert not (tmp_path / "s").exists()  # refused before anything ran


# --------------------------------------------------------------------------- one command


def _read(path: Path) -> list[dict]:
    with open(path) as fh:
        return list(csv.DictReader(fh))


def _f(x: str) -> float | None:
    return None if x == "" else float(x)


@pytest.fixture(scope="module")
def env_sweep(tmp_path_factory, fmu_paths) -> Path:
    out = tmp_path_factory.mktemp("sweep") / "env"
    rc = main(["sweep", "--env", "paper", "--seeds", "3", "--param", "K_P=4:12:3", "--param", "c=0.5,1.5,3",
               "--workers", "2", "--out", str(out)])
    assert rc == 0
    return out


def test_one_command_runs_every_cell_on_every_scene(env_sweep: Path) -> None:
    cells = _read(env_sweep / "cells.csv")
    runs = _read(env_sweep / "runs.csv")
    assert len(cells) == 9 and len(runs) == 27
    assert [(float(c["K_P"]), float(c["c"])) for c in cells] == [(k, c) for k in (4, 8, 12) for c in (0.5, 1.5, 3)]
    for c in cells:
        mine = [r for r in runs if r["cell"] == c["cell"]]
        assert sorted(int(r["seed"]) for r in mine) == [0, 1, 2]
        k = sum(r["success"] == "True" for r in mine)
        assert int(c["runs"]) == 3 and int(c["successes"]) == k
        lo, hi = wilson_interval(k, 3)
        assert float(c["wilson_lo"]) == pytest.approx(lo, abs=1e-15) and float(c["wilson_hi"]) == pytest.approx(hi, abs=1e-15)
        t = [float(r["time_to_goal_s"]) for r in mine if r["success"] == "True"]
        assert _f(c["median_time_to_goal_s"]) == (pytest.approx(float(np.median(t))) if t else None)
        assert sum(int(c[f"n_{f}"]) for f in sweep.FAILURES) == 3 - k
    assert all(r["error"] == "" for r in runs)
    meta = json.loads((env_sweep / "sweep.json").read_text())
    assert meta["env"] == "paper" and meta["seeds"] == 3 and meta["executor"] == "2 processes"
    for name in ("success_rate.png", "median_time_to_goal.png"):
        assert (env_sweep / name).stat().st_size > 5000


def test_parquet_holds_the_same_table(env_sweep: Path) -> None:
    pq = pytest.importorskip("pyarrow.parquet")
    for name in ("cells", "runs"):
        table = pq.read_table(env_sweep / f"{name}.parquet").to_pylist()
        rows = _read(env_sweep / f"{name}.csv")
        assert len(table) == len(rows)
        for t, r in zip(table, rows):
            assert set(t) == set(r)
            for k, v in t.items():
                assert ("" if v is None else str(v)) == r[k] or (isinstance(v, float) and float(r[k]) == v), (k, v, r[k])


@pytest.mark.parametrize("cell_seed", [(0, 0), (4, 1), (8, 2)])
def test_a_cell_recomputed_with_execute_gives_the_same_outcome(env_sweep: Path, fmu_paths, cell_seed) -> None:
    cell, seed = cell_seed
    row = next(r for r in _read(env_sweep / "runs.csv") if int(r["cell"]) == cell and int(r["seed"]) == seed)
    sc = generate(seed, "paper").scenario
    m = execute(sc, "mfi", fmu=fmu_paths[2], params=[f"K_P={row['K_P']}", f"c={row['c']}"]).metrics
    assert (row["success"] == "True") == bool(m["success"])
    t = m["time_to_goals_s"][-1] if m["success"] else None
    assert _f(row["time_to_goal_s"]) == t
    assert int(row["steps"]) == m["steps"] and float(row["final_error_m"]) == m["final_error_m"]


@pytest.mark.parametrize("cell_seed", [(5, 1), (7, 2)])
def test_a_cell_recomputed_with_softarm_run_of_the_scene_name(env_sweep: Path, fmu_paths, tmp_path,
                                                              cell_seed) -> None:
    """What a user types: ``softarm run bench-paper-SEED`` with the cell's values and mode."""
    cell, seed = cell_seed
    row = next(r for r in _read(env_sweep / "runs.csv") if int(r["cell"]) == cell and int(r["seed"]) == seed)
    assert row["scene"] == f"bench-paper-{seed}"
    out = tmp_path / "run"
    assert main(["run", row["scene"], "--param", f"K_P={row['K_P']}", "--param", f"c={row['c']}", "--avoidance",
                 row["avoidance"], "--no-plots", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["scenario"] == row["scene"] and (row["success"] == "True") == bool(m["success"])
    assert int(row["steps"]) == m["steps"] and float(row["final_error_m"]) == m["final_error_m"]


def test_softarm_run_of_an_unknown_bench_distribution_names_it(capsys, fmu_paths) -> None:
    assert main(["run", "bench-forest-3"]) == 2
    assert "distribution 'forest'" in capsys.readouterr().err


def test_the_heat_maps_draw_the_table(env_sweep: Path) -> None:
    cells = _read(env_sweep / "cells.csv")
    grids = json.loads((env_sweep / "heatmaps.json").read_text())
    assert grids["x"] == {"name": "K_P", "values": [4.0, 8.0, 12.0]}
    assert grids["y"] == {"name": "c", "values": [0.5, 1.5, 3.0]}
    (pan,) = grids["panels"]
    figs = sweep.heatmap_figures(grids)
    drawn = {name: np.ma.filled(fig.axes[0].images[0].get_array().astype(float), np.nan)
             for name, fig in figs.items()}
    for c in cells:
        j = grids["x"]["values"].index(float(c["K_P"]))
        i = grids["y"]["values"].index(float(c["c"]))
        assert pan["success_rate"][i][j] == float(c["success_rate"])
        assert pan["successes"][i][j] == int(c["successes"]) and pan["runs"][i][j] == int(c["runs"])
        assert pan["wilson_lo"][i][j] == float(c["wilson_lo"]) and pan["wilson_hi"][i][j] == float(c["wilson_hi"])
        assert drawn["success_rate"][i, j] == float(c["success_rate"])
        t = _f(c["median_time_to_goal_s"])
        assert pan["median_time_to_goal_s"][i][j] == t
        assert (math.isnan(drawn["median_time_to_goal"][i, j]) if t is None
                else drawn["median_time_to_goal"][i, j] == t)
        # each cell is annotated with k/n and its Wilson interval
        texts = [tx.get_text() for tx in figs["success_rate"].axes[0].texts]
        assert f"{c['successes']}/{c['runs']}\n[{float(c['wilson_lo']):.2f}, {float(c['wilson_hi']):.2f}]" in texts


def test_named_scenario_cell_equals_softarm_run(tmp_path: Path, fmu_paths) -> None:
    out = tmp_path / "fig5"
    assert main(["sweep", "fig5", "--controller", "efp", "--param", "c_e=1e-5,3e-5", "--param", "K_v=20,40",
                 "--param", "plant.tau[6]=0.05", "--out", str(out), "--no-plots"]) == 0
    runs = _read(out / "runs.csv")
    assert len(runs) == 4 and {r["scene"] for r in runs} == {"fig5"} and {r["plant.tau[6]"] for r in runs} == {"0.05"}
    assert not (out / "success_rate.png").exists()
    r = runs[3]
    assert (r["c_e"], r["K_v"]) == ("3e-05", "40.0")
    assert {x["avoidance"] for x in runs} == {"tip"}  # the sweep's default; softarm run's is body where it can
    run_out = tmp_path / "run"
    assert main(["run", "fig5", "--controller", "efp", "--param", "c_e=3e-5", "--param", "K_v=40",
                 "--param", "plant.tau[6]=0.05", "--avoidance", "tip", "--no-plots", "--out", str(run_out)]) == 0
    m = json.loads((run_out / "metrics.json").read_text())
    assert (r["success"] == "True") == bool(m["success"])
    assert _f(r["time_to_goal_s"]) == (m["time_to_goals_s"][-1] if m["success"] else None)
    assert int(r["steps"]) == m["steps"]
    assert float(r["final_error_m"]) == m["final_error_m"]  # the same run, to the last bit


def test_a_body_mode_sweep_cell_equals_softarm_run_in_body_mode(tmp_path: Path, fmu_paths) -> None:
    out = tmp_path / "fig5"
    assert main(["sweep", "fig5", "--param", "K_P=7", "--param", "c=1.5", "--avoidance", "body", "--out", str(out),
                 "--no-plots"]) == 0
    (r,) = _read(out / "runs.csv")
    assert r["avoidance"] == "body"
    assert json.loads((out / "sweep.json").read_text())["avoidance"] == "body"
    for mode in ("body", "tip"):
        run_out = tmp_path / mode
        assert main(["run", "fig5", "--param", "K_P=7", "--param", "c=1.5", "--avoidance", mode, "--no-plots",
                     "--out", str(run_out)]) == 0
        m = json.loads((run_out / "metrics.json").read_text())
        same = int(r["steps"]) == m["steps"] and float(r["final_error_m"]) == m["final_error_m"]
        assert same == (mode == "body"), mode  # body mode is another run: fig5 reaches its goal a step later


def test_one_swept_parameter_is_a_one_row_map_and_more_are_panels() -> None:
    axes = sweep.parse_axes(["a=1,2", "b=3", "c=5,6,7", "d=8,9"])
    cells = []
    for i, cell in enumerate(sweep.grid(axes)):
        cells.append({"cell": i, **{a.name: a.column(cell[a.name]) for a in axes}, "runs": 2, "successes": i % 3,
                      "success_rate": (i % 3) / 2, "wilson_lo": 0.0, "wilson_hi": 1.0,
                      "median_time_to_goal_s": None if i % 3 == 0 else float(i)})
    g = sweep.heatmap_grids(cells, axes)
    assert g["x"]["name"] == "a" and g["y"]["name"] == "c" and [p["fixed"] for p in g["panels"]] == [{"d": 8.0}, {"d": 9.0}]
    for c in cells:
        p = g["panels"][[8.0, 9.0].index(c["d"])]
        assert p["success_rate"][[5.0, 6.0, 7.0].index(c["c"])][[1.0, 2.0].index(c["a"])] == c["success_rate"]
    figs = sweep.heatmap_figures(g)
    assert len([a for a in figs["success_rate"].axes if a.images]) == 2
    one = [{"cell": i, "a": a, "runs": 1, "successes": i, "success_rate": float(i), "wilson_lo": 0.0,
            "wilson_hi": 1.0, "median_time_to_goal_s": None} for i, a in enumerate((1.0, 2.0))]
    g1 = sweep.heatmap_grids(one, sweep.parse_axes(["a=1,2"]))
    assert g1["y"] is None and g1["panels"][0]["success_rate"] == [[0.0, 1.0]]
    assert sweep.heatmap_grids(one[:1], sweep.parse_axes(["a=1"])) == {"x": None, "y": None, "panels": []}


def test_a_bad_out_is_refused_before_any_run(tmp_path, monkeypatch, capsys) -> None:
    """``--out`` naming a file: exit 2 and one line, and not a single run is started."""
    from softarm_fmu.studies import sweep

    started = []
    monkeypatch.setattr(sweep, "run_sweep", lambda *a, **k: started.append(1) or [])
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert main(["sweep", "fig5", "--param", "K_v=40", "--out", str(afile)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert started == [] and len(err) == 1 and "is a file" in err[0]


def test_a_rerun_replaces_the_folder_as_a_whole(tmp_path) -> None:
    """A second sweep into the same --out leaves no file of the first (no stale heat maps)."""
    out = tmp_path / "sw"
    assert main(["sweep", "fig5", "--param", "K_v=40,45", "--out", str(out)]) == 0
    assert (out / "success_rate.png").exists()
    assert main(["sweep", "fig5", "--param", "K_v=40", "--out", str(out)]) == 0  # one cell: no heat map
    assert not (out / "success_rate.png").exists() and (out / "cells.csv").exists()


def test_engine_c_gives_the_python_rows(fmu_paths) -> None:
    """``--engine c`` (SoftArmNav in place of the Python controller): the same rows, the swept
    gains reaching the controller FMU (a 2-cell grid that changes the outcome's timing)."""
    import os

    from softarm_fmu.fmu.nav_build import build_nav_fmu

    nav = build_nav_fmu(2, os.environ.get("SOFTARM_TEST_FMU_DIR") or None)
    axes = sweep.parse_axes(["v_d=0.02,0.04", "K_P=6"])
    kw = dict(env="mixed", seeds=2, duration=6.0, progress=False)
    py = sweep.run_sweep(axes, fmu_paths[2], **kw)
    c = sweep.run_sweep(axes, fmu_paths[2], engine="c", nav_fmu=nav, **kw)
    # the controller FMU reaches the pool's initialiser too
    pool = sweep.run_sweep(axes, fmu_paths[2], engine="c", nav_fmu=nav, workers=2, **kw)
    strip = [[{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows] for rows in (py, c, pool)]
    assert len(py) == 4 and strip[0] == strip[1] == strip[2]
    assert py[0]["final_error_m"] != py[2]["final_error_m"]  # the cells differ


@pytest.mark.parametrize("duration", [-1.0, 0.0, float("nan"), float("inf")])
def test_run_sweep_refuses_a_bad_duration_before_any_run(fmu_paths, duration) -> None:
    with pytest.raises(ParameterError, match=r"duration .*: expected a positive number of seconds"):
        sweep.run_sweep(sweep.parse_axes(["K_P=4"]), fmu_paths[2], env="paper", seeds=1, duration=duration,
                        progress=False)
