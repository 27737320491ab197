"""The paper's claims on the built-in scenarios, through FMI 2.0 and 3.0,
with default and ideal actuators.

Each (scenario, controller, FMI version, ideal, lambda) is co-simulated once per
module (``runs`` fixture).  The tests assert on values recomputed here from the
recordings (tip path, backbone, set-points, actuator states) with independent
code, not only on the flags of ``metrics.json``, and check that
:mod:`softarm_fmu.studies.claims` reaches the same verdicts and can fail.
"""
from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest

from softarm_fmu.studies import claims
from softarm_fmu.studies.claims import RunKey

VARIANTS = [pytest.param(fmi, ideal, id=f"fmi{fmi}-{'ideal' if ideal else 'default'}")
            for fmi, ideal in claims.VARIANTS]
STALL_SPEED = 1e-3  # m/s (the stall criterion: "speed below 1 mm/s for 2 s")
STALL_TIME = 2.0  # s


@pytest.fixture(scope="module")
def runs(fmu_paths) -> claims.RunCache:
    cache = claims.RunCache(fmu_paths)
    cache.run_all(claims.matrix_keys(), progress=False)
    return cache


# --------------------------------------------------------------------------- independent references


def _speed(o) -> np.ndarray:
    x = np.asarray(o.result.rec.x_tip)
    return np.linalg.norm(np.diff(x, axis=0), axis=1) / o.result.dt


def _longest_stall_far(o, goal: np.ndarray, r_gl: float) -> float:
    """Longest time the tip moved slower than 1 mm/s while farther than r_gl from ``goal``."""
    x = np.asarray(o.result.rec.x_tip)
    flag = (_speed(o) < STALL_SPEED) & (np.linalg.norm(x[:-1] - goal, axis=1) > r_gl)
    best = run = 0
    for f in flag:
        run = run + 1 if f else 0
        best = max(best, run)
    return best * o.result.dt


def _clearances(o) -> tuple[float, float, float]:
    """(tip points, tip path segments, backbone minus r): smallest signed distance to any obstacle."""
    rec, obs = o.result.rec, o.scenario.obstacles
    x = np.asarray(rec.x_tip)
    body = np.asarray(rec.body).reshape(-1, 3)
    r = o.result.plant.r
    tip = min(float(np.min(ob.signed_distance(x))) for ob in obs)
    seg = min(float(np.min(ob.segment_distance(x[:-1], x[1:]))) for ob in obs)
    bod = min(float(np.min(ob.signed_distance(body))) for ob in obs) - r
    return tip, seg, bod


def _jerk(o) -> float:
    x = np.asarray(o.result.rec.x_tip)
    dt = o.result.dt
    d3 = np.diff(x, n=3, axis=0) / dt ** 3
    return float(np.sum(d3 ** 2) * dt)


def _outside_range_s(o) -> float:
    rec, p = o.result.rec, o.result.plant
    u = np.asarray(rec.q_cmd)[:-1]  # the last row was never sent
    assert np.all(np.isfinite(u))
    out = np.any((u < np.asarray(p.q_min)) | (u > np.asarray(p.q_max)), axis=1)
    return float(np.count_nonzero(out) * o.result.dt)


def _length_from_state(o) -> np.ndarray:
    """l = l0 (1 + ((p - p0) A - sum f) / (E A)) from the recorded actuator states (docs/model.md#kinematics and #actuator-dynamics)."""
    p, q = o.result.plant, np.asarray(o.result.rec.q)
    A = np.pi * p.r ** 2
    return p.l0 * (1.0 + ((q[:, 5] - p.p0) * A - q[:, 2:5].sum(axis=1)) / (p.E * A))


def _goal(o, i: int = 0) -> np.ndarray:
    return np.asarray(o.scenario.goals[i].position)


# --------------------------------------------------------------------------- claim 1: fig5


@pytest.mark.parametrize("fmi, ideal", VARIANTS)
def test_fig5_efp_stalls_short_of_the_goal(runs, fmi: int, ideal: bool) -> None:
    o = runs.outcome(RunKey("fig5", "efp", fmi, ideal))
    m = o.metrics
    g, r_gl = _goal(o), float(o.gains.r_gl)
    x = np.asarray(o.result.rec.x_tip)
    assert m["stalled"] is True and m["goals_reached"] == 0 and m["time_to_goals_s"] == [None]
    assert _longest_stall_far(o, g, r_gl) >= STALL_TIME
    # it never comes within r_gl of the goal and ends well short of it
    assert float(np.min(np.linalg.norm(x - g, axis=1))) > r_gl
    assert float(np.linalg.norm(x[-1] - g)) == pytest.approx(m["final_error_m"], abs=1e-12)
    assert m["final_error_m"] > r_gl
    # it stays on the start side of the plate (x < 0.10 m, the plate's plane)
    assert float(np.max(x[:, 0])) < o.scenario.obstacles[0].center[0]


@pytest.mark.parametrize("fmi, ideal", VARIANTS)
def test_fig5_mfi_reaches_the_goal_without_collision(runs, fmi: int, ideal: bool) -> None:
    o = runs.outcome(RunKey("fig5", "mfi", fmi, ideal))
    m = o.metrics
    g, tol = _goal(o), o.scenario.goals[0].tolerance
    x = np.asarray(o.result.rec.x_tip)
    assert m["goals_reached"] == 1 and m["success"] is True and m["stalled"] is False
    assert float(np.linalg.norm(x[-1] - g)) <= tol
    assert _longest_stall_far(o, g, float(o.gains.r_gl)) < STALL_TIME
    tip, seg, body = _clearances(o)
    assert tip > 0.01 and seg > 0.01 and body > 0.0
    assert tip == pytest.approx(m["min_tip_clearance_m"], abs=1e-12)
    assert body == pytest.approx(m["min_body_clearance_m"], abs=1e-12)
    # it went round the plate's edge: behind the plate's plane at the end, beside its edge on the way
    plate = o.scenario.obstacles[0]
    assert x[-1, 0] > plate.center[0]
    k = int(np.argmin(np.abs(x[:, 0] - plate.center[0])))
    assert abs(x[k, 1]) > plate.size[0] / 2


# --------------------------------------------------------------------------- claim 2: fig6


@pytest.mark.parametrize("fmi, ideal", VARIANTS)
def test_fig6_both_reach_the_goal_and_mfi_is_smoother(runs, fmi: int, ideal: bool) -> None:
    oe = runs.outcome(RunKey("fig6", "efp", fmi, ideal))
    om = runs.outcome(RunKey("fig6", "mfi", fmi, ideal))
    for o in (oe, om):
        g, tol = _goal(o), o.scenario.goals[0].tolerance
        assert o.metrics["goals_reached"] == 1
        assert float(np.linalg.norm(o.result.rec.x_tip[-1] - g)) <= tol
    je, jm = _jerk(oe), _jerk(om)
    assert je == pytest.approx(oe.metrics["jerk_integral"], rel=1e-9)
    assert jm == pytest.approx(om.metrics["jerk_integral"], rel=1e-9)
    assert jm < 0.9 * je  # at least 10 % lower (measured: 20 % default, 25 % ideal)
    tip, seg, body = _clearances(om)
    assert tip > 0 and seg > 0 and body > 0 and om.metrics["collision"] is False


# --------------------------------------------------------------------------- claim 3: fig7


@pytest.mark.parametrize("fmi, ideal", VARIANTS)
def test_fig7_mfi_reaches_every_goal_in_order_without_collision(runs, fmi: int, ideal: bool) -> None:
    o = runs.outcome(RunKey("fig7", "mfi", fmi, ideal))
    m = o.metrics
    x = np.asarray(o.result.rec.x_tip)
    dt = o.result.dt
    goals = o.scenario.goals
    assert len(goals) >= 3 and m["goals_reached"] == m["goals_total"] == len(goals)
    # independently: the tip passes within each goal's tolerance, goal i+1 only after goal i
    k0 = 0
    first = []
    for gl in goals:
        hit = np.flatnonzero(np.linalg.norm(x[k0:] - gl.position, axis=1) <= gl.tolerance)
        assert hit.size, f"goal {gl.position} not reached after sample {k0}"
        k0 += int(hit[0])
        first.append(k0 * dt)
    assert all(a < b for a, b in zip(first, first[1:]))
    # the controller switches goals at (or after) those times
    t = m["time_to_goals_s"]
    assert all(ti is not None for ti in t) and all(a < b for a, b in zip(t, t[1:]))
    assert all(ti >= fi - 1e-9 for ti, fi in zip(t, first))
    tip, seg, body = _clearances(o)
    assert tip > 0.01 and seg > 0.01 and body > 0.0 and m["collision"] is False


# --------------------------------------------------------------------------- claim 4: FMI 2.0 = FMI 3.0


@pytest.mark.parametrize("ideal", [False, True], ids=["default", "ideal"])
@pytest.mark.parametrize("scenario, controller", [("fig5", "efp"), ("fig5", "mfi"), ("fig6", "efp"),
                                                  ("fig6", "mfi"), ("fig7", "mfi")])
def test_fmi2_and_fmi3_give_the_same_run(runs, scenario: str, controller: str, ideal: bool) -> None:
    a = runs.outcome(RunKey(scenario, controller, 2, ideal)).result.rec
    b = runs.outcome(RunKey(scenario, controller, 3, ideal)).result.rec
    assert a.n == b.n
    np.testing.assert_allclose(a.x_tip, b.x_tip, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.q_cmd[:-1], b.q_cmd[:-1], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("scenario, controller", [("fig5", "mfi"), ("fig6", "efp"), ("fig7", "mfi")])
def test_ideal_actuators_change_the_run(runs, scenario: str, controller: str) -> None:
    """--ideal is a different plant (tau = 0: the state is the clamped set-point), not a no-op."""
    d = runs.outcome(RunKey(scenario, controller, 2, False))
    i = runs.outcome(RunKey(scenario, controller, 2, True))
    qi, ui = np.asarray(i.result.rec.q)[1:], np.asarray(i.result.rec.q_cmd)[:-1]
    p = i.result.plant
    np.testing.assert_allclose(qi, np.clip(ui, p.q_min, p.q_max), rtol=1e-12, atol=1e-9)
    qd, ud = np.asarray(d.result.rec.q)[1:], np.asarray(d.result.rec.q_cmd)[:-1]
    assert float(np.max(np.abs(qd - np.clip(ud, p.q_min, p.q_max))[:, 5])) > 100.0  # Pa: the lag is visible


# --------------------------------------------------------------------------- claim 5: null-space targets


@pytest.mark.parametrize("fmi, ideal", VARIANTS)
@pytest.mark.parametrize("scenario", claims.SCENARIOS)
def test_targets_keep_every_set_point_in_range(runs, scenario: str, fmi: int, ideal: bool) -> None:
    o = runs.outcome(RunKey(scenario, "mfi", fmi, ideal))
    m = o.metrics
    assert _outside_range_s(o) == 0.0 and m["actuator_saturation_s"] == 0.0
    # the length band reported is the FMU's length output, which is the state's length
    l_fmu = np.asarray(o.result.rec.length)
    np.testing.assert_allclose(l_fmu, _length_from_state(o), rtol=1e-9)
    assert m["length_min_m"] == pytest.approx(float(l_fmu.min()), abs=1e-15)
    assert m["length_max_m"] == pytest.approx(float(l_fmu.max()), abs=1e-15)
    # the band stays within 0.65-1.05 times the range of heights the tip starts at and must reach
    # (measured: fig6 dips to 0.68 of the goal height to pass under the hanging plate)
    z = [o.scenario.goals[i].position[2] for i in range(len(o.scenario.goals))] + [float(l_fmu[0])]
    assert m["length_min_m"] >= 0.65 * min(z) and m["length_max_m"] <= 1.05 * max(z)


@pytest.mark.parametrize("fmi, ideal", VARIANTS)
def test_lambda_zero_shows_what_goes_wrong(runs, fmi: int, ideal: bool) -> None:
    # fig7: without the targets the pressure set-point runs below its range and goal 2 is missed
    o = runs.outcome(RunKey("fig7", "mfi", fmi, ideal, 0.0))
    p = o.result.plant
    u = np.asarray(o.result.rec.q_cmd)[:-1]
    below = u[:, 5] < p.q_min[5]
    assert float(np.count_nonzero(below) * o.result.dt) > 30.0
    assert o.metrics["goals_reached"] == 1 and o.metrics["time_to_goals_s"][1] is None
    g2 = _goal(o, 1)
    assert float(np.min(np.linalg.norm(o.result.rec.x_tip - g2, axis=1))) > o.scenario.goals[1].tolerance
    with_t = runs.outcome(RunKey("fig7", "mfi", fmi, ideal))
    assert with_t.metrics["goals_reached"] == 4
    # the null-space targets pull the tendons towards their mid-value (2.5 N), which shortens the arm;
    # with lambda = 0 only the tip task moves them, and they stay far below it (start: 0.5 N)
    f_with = np.asarray(with_t.result.rec.q)[:, 2:5]
    f_without = np.asarray(o.result.rec.q)[:, 2:5]
    assert float(np.max(f_without)) < 1.5 < 2.0 < float(np.max(f_with))
    # fig6: the pressure set-point leaves its range for seconds
    o6 = runs.outcome(RunKey("fig6", "mfi", fmi, ideal, 0.0))
    assert _outside_range_s(o6) > 5.0
    assert o6.metrics["actuator_saturation_s"] == pytest.approx(_outside_range_s(o6), abs=1e-9)


# --------------------------------------------------------------------------- the claims module


def test_claims_module_agrees(runs) -> None:
    res = claims.evaluate_claims(runs, progress=False)
    assert [r.claim for r in res] == ["1"] * 4 + ["2"] * 4 + ["3"] * 4 + ["4"] + ["5"] * 4
    failed = [(r.claim, r.variant, [c.what for c in r.checks if not c.passed]) for r in res if not r.passed]
    assert not failed
    d = res[0].as_dict()
    assert d["passed"] is True and {"scenario", "controller", "fmi", "ideal", "jerk_integral"} <= set(d["runs"][0])
    c5 = [r for r in res if r.claim == "5"][0]
    wrong = {c.what: c.measured for c in c5.checks}
    assert "goals reached 1/4 instead of 4/4" in wrong["fig7 MFI, lambda = 0: what goes wrong"]


def _patched(runs: claims.RunCache, key: RunKey, **changes) -> claims.RunCache:
    def runner(k: RunKey):
        o = runs.outcome(k)
        return dataclasses.replace(o, metrics={**o.metrics, **changes}) if k == key else o

    return claims.RunCache(runner=runner)


def test_claim_checks_can_fail(runs) -> None:
    assert claims.claim_fig5(runs).passed
    # a body collision of MFI in fig5, or EFP reaching the goal, fails claim 1
    assert not claims.claim_fig5(_patched(runs, RunKey("fig5", "mfi"), min_body_clearance_m=-1e-3)).passed
    assert not claims.claim_fig5(_patched(runs, RunKey("fig5", "efp"), goals_reached=1)).passed
    assert not claims.claim_fig5(_patched(runs, RunKey("fig5", "efp"), final_error_m=0.01)).passed
    # MFI jerkier than EFP fails claim 2
    je = runs.metrics(RunKey("fig6", "efp"))["jerk_integral"]
    assert not claims.claim_fig6(_patched(runs, RunKey("fig6", "mfi"), jerk_integral=1.01 * je)).passed
    # goals out of order fail claim 3
    t = runs.metrics(RunKey("fig7", "mfi"))["time_to_goals_s"]
    assert not claims.claim_fig7(_patched(runs, RunKey("fig7", "mfi"), time_to_goals_s=[t[1], t[0], *t[2:]])).passed
    # a saturated set-point with the targets fails claim 5
    assert not claims.claim_null_space(_patched(runs, RunKey("fig6", "mfi"), actuator_saturation_s=0.02)).passed


# --------------------------------------------------------------------------- docs/claims.md is current

DOC = Path(__file__).resolve().parents[1] / "docs" / "claims.md"


def _subset(runs: claims.RunCache) -> str:
    """The tables of docs/claims.md that a deterministic subset regenerates, with the report's code:
    the summary lines and every per-scenario row of tip mode (the full matrix: this module's runs),
    the body-mode rows of FMI 2.0 with default actuators, and the sensitivity rows of that variant."""
    from softarm_fmu.studies.claims_report import markdown as md
    from softarm_fmu.studies.claims_report.runs import SENSITIVITY

    tip = claims.evaluate_claims(runs, progress=False)

    def one(mode: claims.Mode) -> list[claims.ClaimResult]:
        return [claims.claim_fig5(runs, 2, False, mode), claims.claim_fig6(runs, 2, False, mode),
                claims.claim_fig7(runs, 2, False, mode), claims.claim_null_space(runs, 2, False, mode)]

    both = {claims.TIP: tip}
    if runs._fmu(2).has("J_body"):  # body mode needs the plant's backbone Jacobians
        both[claims.BODY] = one(claims.BODY)
    sens = {m: one(m) for m in SENSITIVITY if m != claims.TIP}
    return "\n".join([md.summary_table({claims.TIP: tip}), md.fig5_table(both), md.fig6_table(both),
                      md.fig7_table(both), md.cross_table({claims.TIP: tip}), md.null_space_table(both),
                      md.sensitivity_detail_table({claims.TIP: tip, **sens})])


@pytest.fixture(scope="module")
def regenerated(runs) -> str:
    return _subset(runs)


def test_docs_claims_md_holds_what_its_command_gives_now(regenerated: str) -> None:
    """docs/claims.md is stale when any regenerated table line is not in it verbatim."""
    from softarm_fmu.studies.claims_report import COMMAND
    from softarm_fmu.studies.claims_report.markdown import missing_lines

    text = DOC.read_text()
    stamp = text.splitlines()[2]
    assert re.fullmatch(rf"Generated by `{re.escape(COMMAND)}( [^`]*)?` \(do not edit by hand\) at commit \S+\.",
                        stamp), stamp
    missing = missing_lines(text, regenerated)
    assert not missing, (f"docs/claims.md is stale ({len(missing)} table lines differ from the code's), "
                         f"regenerate it with `{COMMAND} --workers 2`; first: {missing[0]}")


@pytest.mark.slow
def test_docs_claims_md_holds_the_mixed_bench_results_its_command_gives_now(fmu_paths) -> None:
    """Section 7's results go stale too (a change in how a run's failure is classified moves
    runs between causes): the mixed distribution's rows (both modes, both controllers, the
    reference), rerun here with the report's code, are in docs/claims.md verbatim."""
    from softarm_fmu.studies.claims_report import COMMAND
    from softarm_fmu.studies.claims_report import markdown as md
    from softarm_fmu.studies.claims_report.runs import run_benches

    text = DOC.read_text()
    n = int(re.search(r"## 7\. Randomised environments \((\d+) seeds per distribution\)", text).group(1))
    table = md.bench_results_table(run_benches(n, fmu_paths[2], workers=2, distributions=["mixed"],
                                               progress=False))
    assert len([ln for ln in table.splitlines() if ln.startswith("| mixed |")]) == 5
    missing = md.missing_lines(text, table)
    assert not missing, (f"docs/claims.md is stale (its mixed bench results differ from the code's), "
                         f"regenerate it with `{COMMAND} --workers 2`; first: {missing[0]}")


def test_the_staleness_check_fails_on_a_changed_table(runs, regenerated: str) -> None:
    from softarm_fmu.studies.claims_report import markdown as md

    text = DOC.read_text()
    # a document whose fig5 row differs in one number
    row = next(line for line in md.fig5_table({claims.TIP: [claims.claim_fig5(runs)]}).splitlines()
               if line.startswith("| FMI 2.0, default actuators | tip |"))
    assert row in text
    changed = row.replace("| **pass** |", "| **FAIL** |")
    assert changed != row
    assert md.missing_lines(text.replace(row, changed), regenerated) == [row]
    # a table from modified results (MFI touching the plate in fig5) is not in the document
    patched = _patched(runs, RunKey("fig5", "mfi"), min_body_clearance_m=-1e-3)
    table = md.fig5_table({claims.TIP: [claims.claim_fig5(patched)]})
    assert [line for line in md.missing_lines(text, table)] and "**FAIL**" in table


def test_the_report_is_generated_by_library_code(tmp_path, runs, fmu_paths) -> None:
    """claims_report.generate writes the document and its figures from rows in memory (1 bench seed)."""
    from softarm_fmu.studies.claims_report import generate

    docs, out = tmp_path / "docs", tmp_path / "out"
    text, ok = generate(docs, out, seeds=1, command="python -m softarm_fmu.studies.claims_report --seeds 1",
                        traces=[], cache=runs, distributions=("paper", "body"), progress=False,
                        fmu_paths=fmu_paths)
    assert ok and text == (docs / "claims.md").read_text()
    assert "Generated by `python -m softarm_fmu.studies.claims_report --seeds 1`" in text
    from softarm_fmu.studies.claims_report.runs import bench_modes

    body = runs._fmu(2).has("J_body")
    assert "## Sensitivity to decisions" in text and "| paper | tip | MFI |" in text
    assert ("| paper | body | MFI |" in text) == ("body" in bench_modes(fmu_paths[2]))
    for name in ("fig5", "fig7", "actuators", "bench"):
        assert (docs / "img" / f"{name}.png").stat().st_size > 1000
        assert f"img/{name}.png" in text
    saved = json.loads((out / "claims.json").read_text())
    assert {c["mode"] for c in saved} >= {"tip mode", "tip mode, unit current", *(["body mode"] if body else [])}
    assert all(c["passed"] for c in saved if c["mode"] == "tip mode")
    assert (out / "bench-paper-runs.csv").is_file()
