"""softarm bench's pictures: every run's outcome, and a gallery of MFI's failures re-run from their seeds."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from softarm_fmu.evaluation.bench_plots import outcome_bars, plot_outcomes
from softarm_fmu.studies import bench
from softarm_fmu.studies.bench_figures import FIGURE_FILES, choose_failures

PNG = b"\x89PNG\r\n\x1a\n"


def _row(seed: int, failure: str | None, controller: str = "mfi", mode: str = "body") -> dict:
    return {"seed": seed, "controller": controller, "avoidance": mode, "failure": failure}


def test_the_gallery_takes_each_failure_cause_in_turn_lowest_seed_first() -> None:
    rows = [_row(5, "timeout"), _row(1, "timeout"), _row(9, "body_collision"), _row(2, "body_collision"),
            _row(3, "stall"), _row(4, None), _row(0, "error"), _row(6, "timeout", controller="efp"),
            _row(7, "tip_collision", mode="tip"), _row(8, "timeout")]
    got = [(r["seed"], r["failure"]) for r in choose_failures(rows, ["body"], limit=5)]
    # causes in their order of precedence (tip_collision, body_collision, stall, stopped_short, timeout),
    # one of each per round; errors (no recording), other controllers and modes left out
    assert got == [(2, "body_collision"), (3, "stall"), (1, "timeout"), (9, "body_collision"), (5, "timeout")]
    assert [r["seed"] for r in choose_failures(rows, ["body"], limit=2)] == [2, 3]
    assert choose_failures([_row(4, None)], ["body"]) == []
    # every mode of the bench in turn, in the order given, then its causes
    got = [(r["seed"], r["avoidance"]) for r in choose_failures(rows, ["tip", "body"], limit=4)]
    assert got == [(7, "tip"), (2, "body"), (3, "body"), (1, "body")]


def test_outcome_bars_at_a_rate_of_0_and_1(tmp_path: Path) -> None:
    """The Wilson interval's ends round past the rate at 0 and 1: the picture is drawn anyway."""
    from softarm_fmu.evaluation.metrics import wilson_interval

    def stats(k: int, n: int, fails: dict) -> dict:
        return {"runs": n, "successes": k, "wilson95": list(wilson_interval(k, n)), "failures": fails}

    bars = outcome_bars({"tip": {"mfi": stats(7, 7, {}), "efp": stats(0, 7, {"timeout": 4, "tip_collision": 3})}},
                        reference=stats(7, 7, {}))
    assert [b[0] for b in bars] == ["MFI (tip)", "EFP (tip)", "MFI, obstacles removed (tip)"]
    p = plot_outcomes(bars, tmp_path / "o.png")
    assert p.read_bytes().startswith(PNG)


@pytest.fixture(scope="module")
def bench_out(tmp_path_factory, fmu_paths) -> Path:
    from softarm_fmu.cli import main

    out = tmp_path_factory.mktemp("bench") / "b"
    # 12 mixed scenes: MFI fails on some in body mode (a timeout) and on more in tip mode (body contacts),
    # see docs/body_avoidance.md
    assert main(["bench", "--seeds", "12", "--env", "mixed", "--controller", "mfi", "--avoidance", "both",
                 "--out", str(out)]) == 0
    return out


def test_the_bench_writes_its_pictures_and_lists_the_failures_drawn(bench_out: Path) -> None:
    assert set(FIGURE_FILES) <= {p.name for p in bench_out.iterdir()}
    for name in ("outcomes.png", "failures.png"):
        assert (bench_out / name).read_bytes().startswith(PNG)
    with open(bench_out / "runs.csv") as fh:
        rows = list(csv.DictReader(fh))
    mfi = [r for r in rows if r["controller"] == "mfi"]
    failed = {(int(r["seed"]), r["avoidance"], r["failure"]) for r in mfi if r["failure"]}
    doc = json.loads((bench_out / "failures.json").read_text())
    assert doc["modes"] == ["body", "tip"]
    for mode in doc["modes"]:
        assert doc["runs"][mode] == sum(r["avoidance"] == mode for r in mfi) == 12
        assert sum(doc["failures_by_cause"][mode].values()) == sum(m == mode for _, m, _ in failed) > 0
    drawn = {(d["seed"], d["avoidance"], d["failure"]) for d in doc["drawn"]}
    assert drawn and drawn <= failed and len(doc["drawn"]) == min(len({f for f in failed if f[2] != "error"}), 8)
    assert {d["avoidance"] for d in doc["drawn"]} == {"body", "tip"}  # both modes' failures are shown
    by_run = {(int(r["seed"]), r["avoidance"]): r for r in mfi}
    for d in doc["drawn"]:
        assert d["reproduced"] is True, d  # the re-run from the seed is the bench's run
        assert d["steps"] == int(by_run[d["seed"], d["avoidance"]]["steps"])
        assert d["command"] == f"softarm run bench-mixed-{d['seed']} --controller mfi --avoidance {d['avoidance']}"


def test_a_drawn_failure_is_what_softarm_run_recomputes(bench_out: Path, fmu_paths, tmp_path: Path, capsys) -> None:
    from softarm_fmu.cli import main

    d = json.loads((bench_out / "failures.json").read_text())["drawn"][0]
    args = d["command"].split()[1:] + ["--no-plots", "--out", str(tmp_path / "r")]
    assert main(args) == 0
    m = json.loads(next((tmp_path / "r").rglob("metrics.json")).read_text())
    assert m["steps"] == d["steps"] and m["success"] is False


def test_no_plots_writes_the_tables_only(tmp_path: Path, fmu_paths, monkeypatch) -> None:
    from softarm_fmu.cli import main

    orig = bench.generate
    monkeypatch.setattr(bench, "generate", lambda seed, spec="paper", duration=None: orig(seed, spec, duration=1.0))
    out = tmp_path / "b"
    assert main(["bench", "--seeds", "1", "--env", "paper", "--avoidance", "tip", "--no-plots", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["environments.json", "runs.csv", "summary.json"]
