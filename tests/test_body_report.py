"""docs/body_avoidance.md's measured section is what its rows file gives, and the rows are what the code gives now."""
from __future__ import annotations

import csv
import re
from pathlib import Path

import pytest

from softarm_fmu.errors import ParameterError
from softarm_fmu.evaluation.metrics import sign_test, wilson_interval
from softarm_fmu.studies import body_report as br

DOC = Path(__file__).resolve().parents[1] / "docs" / "body_avoidance.md"
RUNS = Path(__file__).resolve().parents[1] / "docs" / "data" / "body_avoidance_runs.csv"


@pytest.fixture(scope="module")
def rows() -> list[dict]:
    return br.read_rows(RUNS)


def test_the_document_is_what_its_rows_file_gives(rows) -> None:
    assert br.COMMAND in DOC.read_text()
    assert br.committed_section(DOC) == br.section(rows).strip(), (
        f"docs/body_avoidance.md is stale against {RUNS.name}: regenerate it with `{br.COMMAND}` "
        f"(or `--from-rows` after editing the section's code)")


def test_the_rows_file_covers_every_bench_seed_mode_and_controller(rows) -> None:
    keys = {(r["distribution"], r["seed"], r["avoidance"], r["controller"]) for r in rows}
    assert len(keys) == len(rows)
    for dist, ctrls in br.BENCHES:
        for s in range(br.SEEDS):
            for m in br.MODES:
                for c in ctrls:
                    assert (dist, s, m, c) in keys
            assert (dist, s, "tip", "mfi_free") in keys


def _counted(rows, dist, mode, ctrl) -> tuple[int, int]:
    sub = [r for r in rows if (r["distribution"], r["avoidance"], r["controller"]) == (dist, mode, ctrl)]
    return sum(r["success"] for r in sub), len(sub)


@pytest.mark.parametrize("dist,ctrl", [(d, c) for d, cs in br.BENCHES for c in cs])
def test_each_table_row_counts_the_file_directly(rows, dist: str, ctrl: str) -> None:
    """The table's numbers against a count of the CSV's rows written out here: successes,
    Wilson interval, and the sign test of the seeds only one mode got right."""
    line = next(ln for ln in br.committed_section(DOC).splitlines() if ln.startswith(f"| {dist} | {ctrl.upper()} |"))
    for mode, cell in zip(br.MODES, line.split("|")[3:5]):
        k, n = _counted(rows, dist, mode, ctrl)
        lo, hi = wilson_interval(k, n)
        assert cell.strip() == f"{k}/{n} = {100 * k / n:.1f} % ({100 * lo:.1f}–{100 * hi:.1f})"
    ok = {m: {r["seed"]: r["success"] for r in rows
              if (r["distribution"], r["avoidance"], r["controller"]) == (dist, m, ctrl)} for m in br.MODES}
    only_body = sum(ok["body"][s] and not ok["tip"][s] for s in ok["body"])
    only_tip = sum(ok["tip"][s] and not ok["body"][s] for s in ok["body"])
    m = re.search(r"\| (\d+) / (\d+), p = (\S+) \|$", line)
    assert (int(m.group(1)), int(m.group(2))) == (only_body, only_tip)
    assert float(m.group(3)) == pytest.approx(sign_test(only_body, only_tip), rel=0.05)


def test_a_changed_row_makes_the_document_stale(rows) -> None:
    i = next(i for i, r in enumerate(rows) if r["distribution"] == "body" and r["avoidance"] == "body"
             and r["controller"] == "mfi" and r["success"])
    changed = [dict(r) for r in rows]
    changed[i].update(success=False, failure="timeout")
    assert br.section(changed).strip() != br.committed_section(DOC)
    # and a rerun row that differs in one number is named
    other = dict(rows[i], min_tube_clearance_m=rows[i]["min_tube_clearance_m"] + 1e-6)
    assert br.same_run(rows[i], other) == ["min_tube_clearance_m"]
    assert br.same_run(rows[i], dict(rows[i])) == []


def test_rows_round_trip_exactly_and_a_wrong_file_is_named(tmp_path: Path, rows) -> None:
    p = tmp_path / "runs.csv"
    br.write_rows(rows[:50], p)
    assert br.read_rows(p) == rows[:50]
    assert not list(tmp_path.glob("*.part"))
    with open(p, newline="") as fh:
        lines = fh.read().splitlines()
    (tmp_path / "bad.csv").write_text("seed,success\n" + "\n".join(lines[1:3]) + "\n")
    with pytest.raises(ParameterError, match=r"bad\.csv: columns \['seed', 'success'\], expected"):
        br.read_rows(tmp_path / "bad.csv")


def test_update_replaces_only_the_section_and_refuses_a_document_without_it(tmp_path: Path, rows) -> None:
    doc = tmp_path / "doc.md"
    doc.write_text(f"# title\n\nbefore\n{br.BEGIN}\nold numbers\n{br.END}\nafter\n")
    br.update(rows, doc)
    text = doc.read_text()
    assert text.startswith("# title\n\nbefore\n" + br.BEGIN + "\n") and text.endswith(br.END + "\nafter\n")
    assert "old numbers" not in text and br.committed_section(doc) == br.section(rows).strip()
    doc.write_text("no markers\n")
    with pytest.raises(ParameterError, match="doc.md: no <!-- body-bench:begin -->"):
        br.update(rows, doc)
    assert doc.read_text() == "no markers\n"


def test_the_check_reruns_failures_of_every_cause(rows) -> None:
    chosen = br.check_seeds(rows)
    for dist, _ in br.BENCHES:
        picked = set(chosen[dist])
        assert set(range(0, br.SEEDS, 20)) <= picked
        causes = {(r["avoidance"], r["controller"], r["failure"]) for r in rows
                  if r["distribution"] == dist and r["failure"]}
        for key in causes:
            assert any((r["avoidance"], r["controller"], r["failure"]) == key and r["seed"] in picked
                       for r in rows if r["distribution"] == dist), (dist, key)


@pytest.mark.slow
def test_a_spread_of_seeds_rerun_now_gives_the_rows_file(rows, fmu_paths) -> None:
    """Every 20th seed and the first two failures of each (mode, controller, cause), rerun with
    today's code, give the file's rows: a change in behaviour makes the document stale here."""
    chosen = br.check_seeds(rows)
    have = {(r["distribution"], r["seed"], r["avoidance"], r["controller"]): r for r in rows}
    stale = []
    for dist, ctrls in br.BENCHES:
        for r in br.collect(fmu_paths[2], seeds=chosen[dist], workers=2, progress=False, benches=[(dist, ctrls)]):
            diff = br.same_run(r, have[(r["distribution"], r["seed"], r["avoidance"], r["controller"])])
            if diff:
                stale.append((dist, r["seed"], r["avoidance"], r["controller"], diff))
    assert not stale, (f"{len(stale)} runs differ from {RUNS.name}, regenerate docs/body_avoidance.md with "
                       f"`{br.COMMAND}`; first: {stale[0]}")


def test_the_csv_header_is_the_fields() -> None:
    with open(RUNS, newline="") as fh:
        assert tuple(next(csv.reader(fh))) == br.FIELDS


def test_the_command_refuses_bad_input_in_one_line_and_keeps_the_files(tmp_path: Path, monkeypatch, capsys,
                                                                        rows) -> None:
    with pytest.raises(SystemExit) as e:
        br.main(["--workers", "0"])
    assert e.value.code == 2 and "--workers 0: expected an integer >= 1" in capsys.readouterr().err
    doc, runs = tmp_path / "doc.md", tmp_path / "runs.csv"
    doc.write_text(f"x\n{br.BEGIN}\nold\n{br.END}\n")
    monkeypatch.setattr(br, "DOC", doc)
    monkeypatch.setattr(br, "RUNS", runs)
    assert br.main(["--from-rows"]) == 1  # no rows file
    assert "runs.csv" in capsys.readouterr().err and doc.read_text() == f"x\n{br.BEGIN}\nold\n{br.END}\n"
    br.write_rows(rows, runs)
    assert br.main(["--from-rows"]) == 0
    assert br.committed_section(doc) == br.section(rows).strip() and "runs.csv`" in br.committed_section(doc)


def test_the_picture_draws_every_arm_from_the_file(tmp_path: Path, rows) -> None:
    bars = br.outcome_bars(rows)
    assert [label for label, _ in bars] == [f"{d}: {c.upper()} ({m})" for d, cs in br.BENCHES for c in cs
                                            for m in br.MODES]
    for label, stats in bars:
        dist, rest = label.split(": ")
        ctrl, mode = rest.rstrip(")").split(" (")
        k, n = _counted(rows, dist, mode, ctrl.lower())
        assert (stats["successes"], stats["runs"]) == (k, n)
        sub = [r for r in rows if (r["distribution"], r["avoidance"], r["controller"]) == (dist, mode, ctrl.lower())]
        assert stats["failures"]["timeout"] == sum(r["failure"] == "timeout" for r in sub)
        assert sum(stats["failures"].values()) == n - k
    out = br.outcome_figure(rows, tmp_path / "img" / "o.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and not list(out.parent.glob("*.part*"))
    assert (DOC.parent / "img" / br.FIGURE.name).is_file()
    assert f"](img/{br.FIGURE.name})" in br.committed_section(DOC)


def test_a_generated_section_of_a_document_that_does_not_exist_yet_is_the_section_alone(tmp_path: Path) -> None:
    """:func:`softarm_fmu.outdir.replace_section`, which docs/systems.md and docs/supply.md are written by too."""
    from softarm_fmu.outdir import read_section, replace_section

    doc = tmp_path / "new.md"
    replace_section(doc, "<!-- a -->", "<!-- b -->", "| x |\n")
    assert doc.read_text() == "<!-- a -->\n| x |\n<!-- b -->\n"
    replace_section(doc, "<!-- a -->", "<!-- b -->", "| y |")
    assert doc.read_text() == "<!-- a -->\n| y |\n<!-- b -->\n" and read_section(doc, "<!-- a -->", "<!-- b -->") == "| y |"
    assert not list(tmp_path.glob("*.part"))
