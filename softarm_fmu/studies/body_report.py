"""The measured section of ``docs/body_avoidance.md``: whole-body vs tip avoidance on 200 seeds.

Run from the repository root::

    python -m softarm_fmu.studies.body_report --workers 2

It runs :data:`BENCHES` (:func:`softarm_fmu.studies.bench.run_bench`, both avoidance modes
on the same seeds and the obstacle-free reference), writes each run's outcome to
:data:`RUNS` (one row a run: :data:`FIELDS`), draws :data:`FIGURE` from them and replaces the text between :data:`BEGIN`
and :data:`END` in the document by :func:`section` of those rows.  The section is a
function of the rows file alone, so a test checks the document against the file in
milliseconds, and reruns a spread of the seeds (:func:`check_seeds`, the failures first)
against the file's rows: a change in behaviour fails it before anyone regenerates.
"""
from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from ..errors import ParameterError, SoftArmError
from ..evaluation.formatting import fmt
from . import bench
from .claims_report.markdown import table

__all__ = ["BENCHES", "SEEDS", "COMMAND", "FIELDS", "RUNS", "BEGIN", "END", "collect", "compact",
           "write_rows", "read_rows", "section", "outcome_bars", "outcome_figure", "update", "check_seeds", "same_run"]

#: (distribution, controllers) of the section, each run in both avoidance modes with the reference.
BENCHES: tuple[tuple[str, tuple[str, ...]], ...] = (("body", ("mfi",)), ("mixed", ("mfi", "efp")),
                                                    ("clutter", ("mfi",)))
#: Seeds 0 .. SEEDS - 1 of each distribution.
SEEDS = 200
MODES = ("body", "tip")
COMMAND = "python -m softarm_fmu.studies.body_report --workers 2"
ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "body_avoidance.md"
#: The rows file, next to the document (one row a run).
RUNS = ROOT / "docs" / "data" / "body_avoidance_runs.csv"
#: The section's picture (:func:`outcome_figure`), drawn from the rows.
FIGURE = ROOT / "docs" / "img" / "body_outcomes.png"
BEGIN, END = "<!-- body-bench:begin -->", "<!-- body-bench:end -->"

#: The columns kept per run: its key, its outcome, and the numbers a rerun must give again.
FIELDS = ("distribution", "seed", "avoidance", "controller", "success", "failure", "collision_part",
          "goals_reached", "goals_total", "steps", "time_to_goal_s", "final_error_m", "min_tube_clearance_m",
          "min_body_clearance_m")
_INT = {"seed", "goals_reached", "goals_total", "steps"}
_FLOAT = {"time_to_goal_s", "final_error_m", "min_tube_clearance_m", "min_body_clearance_m"}
#: Relative and absolute tolerance of a rerun's numbers against the file's (printed with 17 digits).
RTOL, ATOL = 1e-9, 1e-12


def compact(row: Mapping[str, Any]) -> dict[str, Any]:
    """The :data:`FIELDS` of one bench row (``failure`` from :func:`bench.failure_cause` when absent,
    ``time_to_goal_s`` the last goal's reach time)."""
    ttg = row.get("time_to_goals_s") or []
    failure = row["failure"] if "failure" in row else bench.failure_cause(dict(row))
    out = {"distribution": str(row["distribution"]), "seed": int(row["seed"]),
           "avoidance": str(row.get("avoidance") or "tip"), "controller": str(row["controller"]),
           "success": bool(row.get("success")), "failure": failure or None,
           "collision_part": str(row.get("collision_part") or "none"),
           "goals_reached": int(row.get("goals_reached") or 0), "goals_total": int(row.get("goals_total") or 0),
           "steps": int(row.get("steps") or 0), "time_to_goal_s": ttg[-1] if ttg else None}
    for k in ("final_error_m", "min_tube_clearance_m", "min_body_clearance_m"):
        v = row.get(k)
        out[k] = None if v is None or v == "" else float(v)
    if out["time_to_goal_s"] is not None:
        out["time_to_goal_s"] = float(out["time_to_goal_s"])
    return out


def collect(fmu: str | Path, seeds: Iterable[int] | None = None, workers: int = 1, progress: bool = True,
            benches: Sequence[tuple[str, Sequence[str]]] = BENCHES) -> list[dict[str, Any]]:
    """Run ``benches`` on ``seeds`` (default ``0 .. SEEDS - 1``) in both modes with the reference;
    the :func:`compact` rows, in the order of ``benches`` then the bench's."""
    seeds = list(range(SEEDS) if seeds is None else seeds)
    rows: list[dict[str, Any]] = []
    for dist, ctrls in benches:
        got = bench.run_bench(seeds, fmu, workers=workers, progress=progress, controllers=list(ctrls),
                              distribution=dist, reference=True, modes=MODES)
        bad = [r for r in got if r.get("error")]
        if bad:  # a report is not made of error rows
            raise ParameterError(f"{len(bad)} runs of the {dist} bench failed with an error, first: seed "
                                 f"{bad[0]['seed']} {bad[0]['controller']}: {bad[0]['error']}")
        rows += [compact(r) for r in got]
    return rows


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)  # 17 significant digits: read back exactly
    return str(v)


def write_rows(rows: Sequence[Mapping[str, Any]], path: Path = RUNS) -> None:
    """Write the rows (:data:`FIELDS`) as CSV, through a temporary file (an interrupted write
    leaves the old file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(FIELDS)
        for r in rows:
            w.writerow([_cell(r[k]) for k in FIELDS])
    tmp.replace(path)


def read_rows(path: Path = RUNS) -> list[dict[str, Any]]:
    """The rows of :func:`write_rows`, typed as :func:`compact` makes them.

    Raises
    ------
    ParameterError
        A header that is not :data:`FIELDS` (naming the file and what it has).
    """
    with open(path, newline="") as fh:
        rd = csv.DictReader(fh)
        if tuple(rd.fieldnames or ()) != FIELDS:
            raise ParameterError(f"{path}: columns {rd.fieldnames}, expected {list(FIELDS)}")
        out = []
        for r in rd:
            row: dict[str, Any] = {}
            for k, v in r.items():
                if v == "":
                    row[k] = None
                elif k in _INT:
                    row[k] = int(v)
                elif k in _FLOAT:
                    row[k] = float(v)
                elif k == "success":
                    row[k] = v == "True"
                else:
                    row[k] = v
            out.append(row)
    return out


def _summary_rows(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The compact rows as :func:`bench.summarise` reads them."""
    return [{**r, "reached_all": r["goals_reached"] == r["goals_total"],
             "time_to_goals_s": [r["time_to_goal_s"]] if r["time_to_goal_s"] is not None else []} for r in rows]


def _rate(s: Mapping[str, Any]) -> str:
    lo, hi = s["wilson95"]
    return (f"{s['successes']}/{s['runs']} = {100 * s['successes'] / s['runs']:.1f} % "
            f"({100 * lo:.1f}–{100 * hi:.1f})")


def _p(p: float) -> str:
    return fmt(p, digits=2)


_CAUSE_WORDS = {"timeout": "timeout", "tip_collision": "tip contact", "body_collision": "body contact",
                "stall": "stall", "stopped_short": "stopped short", "error": "error"}
_CAUSE_ORDER = ("timeout", "stall", "stopped_short", "tip_collision", "body_collision", "error")


def _causes(s: Mapping[str, Any]) -> str:
    fl, part = s["failures"], s["collision_part"]
    text = ", ".join(f"{_CAUSE_WORDS[c]} {fl[c]}" for c in _CAUSE_ORDER if fl.get(c)) or "none"
    if any(part.values()):
        text += f" (deepest contact: tip {part['tip']}, body {part['body']})"
    return text


def _by_distribution(rows: Sequence[Mapping[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    by_dist: dict[str, list[dict[str, Any]]] = {}
    for r in _summary_rows(rows):
        by_dist.setdefault(r["distribution"], []).append(r)
    return by_dist


def outcome_bars(rows: Sequence[Mapping[str, Any]]) -> list[tuple[str, dict[str, Any]]]:
    """``(label, stats)`` per distribution, controller and mode (body first), as
    :func:`softarm_fmu.evaluation.bench_plots.plot_outcomes` draws them."""
    bars = []
    for d, rs in _by_distribution(rows).items():
        by_mode = bench.summarise(rs)["by_mode"]
        for c in bench.CONTROLLERS:
            for m in MODES:
                if c in by_mode.get(m, {}):
                    bars.append((f"{d}: {c.upper()} ({m})", by_mode[m][c]))
    return bars


def outcome_figure(rows: Sequence[Mapping[str, Any]], path: Path = FIGURE) -> Path:
    """The outcome of every run (:func:`outcome_bars`) as a PNG, through a temporary file."""
    from ..evaluation.bench_plots import plot_outcomes

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".part.png")
    n = max((len({r["seed"] for r in rs}) for rs in _by_distribution(rows).values()), default=0)
    plot_outcomes(outcome_bars(rows), tmp, title=f"whole-body against tip avoidance: {n} unseen scenes of each "
                                                 f"distribution, the outcome of every run")
    tmp.replace(path)
    return path


def section(rows: Sequence[Mapping[str, Any]]) -> str:
    """The measured section's text (between :data:`BEGIN` and :data:`END`) from the rows."""
    by_dist = _by_distribution(rows)
    seeds = {d: sorted({r["seed"] for r in rs}) for d, rs in by_dist.items()}
    span = {f"{s[0]}–{s[-1]}" for s in seeds.values() if s}
    lines = [f"Generated by `{COMMAND}` (seeds {', '.join(sorted(span))} of each distribution; every run's "
             f"outcome in `docs/data/{RUNS.name}`).",
             "Success = every goal reached and no contact of the whole tube (exact clearance,",
             "`world/clearance.py`) at any sample: a run with any contact is never a success.", ""]
    summaries = {d: bench.summarise(rs) for d, rs in by_dist.items()}
    cells = []
    for d, s in summaries.items():
        for c in bench.CONTROLLERS:
            if c not in s["by_mode"].get("body", {}):
                continue
            cmp = next(x for x in s["comparisons"] if x["a"] == f"{c} body" and x["b"] == f"{c} tip")
            cells.append([d, c.upper(), _rate(s["by_mode"]["body"][c]), _rate(s["by_mode"]["tip"][c]),
                          f"{cmp['a_only']} / {cmp['b_only']}, p = {_p(cmp['sign_test_p'])}"])
    lines.append(table(["env", "controller", "body mode", "tip mode",
                        "body vs tip (same seeds): only body / only tip, sign test"], cells))
    lines += ["", "(Wilson 95 % intervals in brackets.)"]
    fig_note = ["", f"![The outcome of every run per distribution, controller and avoidance mode: success and "
                    f"each failure cause](img/{FIGURE.name})"]
    for d, s in summaries.items():
        pair = {m: next((x for x in s["comparisons"] if x["a"] == f"mfi {m}" and x["b"] == f"efp {m}"), None)
                for m in MODES}
        if all(pair.values()):
            lines.append(f"MFI vs EFP on the {d} seeds: " + "; ".join(
                f"{m} mode {pair[m]['a_only']} MFI only / {pair[m]['b_only']} EFP only, p = "
                f"{_p(pair[m]['sign_test_p'])}" for m in MODES) + ".")
    refs = {d: s.get(bench.REFERENCE) for d, s in summaries.items()}
    ref_text = ", ".join(f"{d} {r['successes']}/{r['runs']}" for d, r in refs.items() if r)
    all_ok = all(r and r["successes"] == r["runs"] for r in refs.values())
    lines.append(f"The obstacle-free reference reaches every goal in {ref_text}"
                 + (": every failure is the obstacles'." if all_ok else " (the rest cannot be the obstacles')."))
    lines += ["", "Failures in body mode (MFI), by `softarm bench`'s failure cause (a tip contact: the tip's path "
              "touches an obstacle or the tube's deepest contact is at its tip; a body contact: any other), with the part of the tube in its "
              "deepest contact in brackets: "
              + "; ".join(f"{d}: {_causes(s['by_mode']['body']['mfi'])}" for d, s in summaries.items()) + "."]
    tip = []
    for d, s in summaries.items():
        t = s["by_mode"]["tip"]["mfi"]
        n_fail = t["runs"] - t["successes"]
        tip.append(f"{d}: {t['failures']['body_collision']} of its {n_fail} failures")
    lines.append("In tip mode (MFI), the failures that are body contacts: " + "; ".join(tip) + ".")
    return "\n".join(lines + fig_note)


def update(rows: Sequence[Mapping[str, Any]], doc: Path = DOC) -> None:
    """Replace the document's text between :data:`BEGIN` and :data:`END` by :func:`section`
    (:func:`softarm_fmu.outdir.replace_section`).

    Raises
    ------
    ParameterError
        The document lacks the markers (naming it).
    """
    from ..outdir import replace_section

    replace_section(doc, BEGIN, END, section(rows))


def committed_section(doc: Path = DOC) -> str:
    """The document's text between the markers, stripped."""
    from ..outdir import read_section

    return read_section(doc, BEGIN, END)


def check_seeds(rows: Sequence[Mapping[str, Any]], every: int = 20, failures: int = 2) -> dict[str, list[int]]:
    """The seeds a quick check reruns per distribution: every ``every``-th seed, and the first
    ``failures`` seeds at which each (mode, controller) failed for each cause (where the
    method fails is checked as closely as where it succeeds)."""
    out: dict[str, set[int]] = {}
    for r in rows:
        s = out.setdefault(r["distribution"], set())
        if r["seed"] % every == 0:
            s.add(r["seed"])
    seen: dict[tuple[str, str, str, str], int] = {}
    for r in sorted(rows, key=lambda r: r["seed"]):
        if r["failure"]:
            k = (r["distribution"], r["avoidance"], r["controller"], r["failure"])
            if seen.get(k, 0) < failures:
                seen[k] = seen.get(k, 0) + 1
                out[r["distribution"]].add(r["seed"])
    return {d: sorted(s) for d, s in out.items()}


def same_run(a: Mapping[str, Any], b: Mapping[str, Any]) -> list[str]:
    """The :data:`FIELDS` in which two compact rows differ (numbers within :data:`RTOL`, :data:`ATOL`)."""
    diff = []
    for k in FIELDS:
        x, y = a[k], b[k]
        if k in _FLOAT and x is not None and y is not None:
            if not math.isclose(x, y, rel_tol=RTOL, abs_tol=ATOL):
                diff.append(k)
        elif x != y:
            diff.append(k)
    return diff


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m softarm_fmu.studies.body_report",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--fmi", type=int, default=2, choices=[2, 3])
    ap.add_argument("--from-rows", action="store_true",
                    help=f"regenerate the section from {RUNS.name} without running anything")
    args = ap.parse_args(argv)
    if args.workers < 1:
        ap.error(f"--workers {args.workers}: expected an integer >= 1")
    try:
        if args.from_rows:
            rows = read_rows(RUNS)
        else:
            from ..fmu.build import build_fmu

            rows = collect(build_fmu(args.fmi), workers=args.workers)
            write_rows(rows, RUNS)  # only once every run is in: an interrupted report leaves the old file
        update(rows, DOC)
        outcome_figure(rows, FIGURE)
    except (SoftArmError, OSError) as exc:
        print(f"{ap.prog}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{ap.prog}: interrupted; {RUNS.name} and {DOC.name} are as they were", file=sys.stderr)
        return 130
    print(f"{DOC}: measured section from {len(rows)} runs ({RUNS}); picture {FIGURE}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
