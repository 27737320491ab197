"""The text of ``docs/claims.md``: tables and paragraphs made from the runs.

Every table is one function of the claim results (or bench summaries), so a test can
regenerate any subset of its lines and require them verbatim in the document.  Numbers
are formatted by :func:`softarm_fmu.evaluation.formatting.fmt`.
"""
from __future__ import annotations

import dataclasses
import math
import re
from typing import Any, Iterable, Mapping, Sequence

from ...evaluation.formatting import fmt
from ..claims import SCENARIOS, TIP, ClaimResult, Mode

__all__ = ["table", "document", "header", "claims_markdown", "summary_table", "fig5_table", "fig6_table",
           "fig7_table", "cross_table", "null_space_table", "sensitivity_markdown", "sensitivity_table",
           "sensitivity_detail_table", "bench_markdown", "bench_arms", "trace_markdown", "missing_lines"]


# --------------------------------------------------------------------------- formatting


def table(head: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """A markdown table."""
    out = ["| " + " | ".join(head) + " |", "| " + " | ".join("---" for _ in head) + " |"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def _mm(x: Any, digits: int = 3) -> str:
    return fmt(x, scale=1e3, digits=digits)


def _pct(k: int, n: int, ci: Sequence[float]) -> str:
    return f"{k}/{n} = {100 * k / n:.0f} % ({100 * ci[0]:.1f}–{100 * ci[1]:.1f} %)" if n else "-"


def _times(ts: Sequence[Any] | None) -> str:
    return ", ".join(fmt(t, digits=4) for t in (ts or [])) or "-"


def _ok(b: bool) -> str:
    return "**pass**" if b else "**FAIL**"


def _goals(m: Mapping[str, Any]) -> str:
    return f"{m['goals_reached']}/{m['goals_total']}"


def missing_lines(document: str, generated: str) -> list[str]:
    """The lines of ``generated`` that are not lines of ``document`` (the staleness check)."""
    have = set(document.splitlines())
    return [line for line in generated.splitlines() if line.strip() and line not in have]


# --------------------------------------------------------------------------- claims


def _run(r: ClaimResult, controller: str, scenario: str | None = None, lam: float = 1.0) -> dict[str, Any]:
    return next(x for x in r.runs if x["controller"] == controller and x["lambda"] == lam
                and (scenario is None or x["scenario"] == scenario))


def _by_claim(results: Mapping[Mode, Sequence[ClaimResult]], claim: str) -> list[tuple[Mode, ClaimResult]]:
    """Rows of ``claim``: variant by variant, each in every mode (tip beside body)."""
    per = {m: [r for r in rs if r.claim == claim] for m, rs in results.items()}
    n = max((len(v) for v in per.values()), default=0)
    return [(m, per[m][i]) for i in range(n) for m in per if i < len(per[m])]


def _mode(m: Mode) -> str:
    return m.avoidance if m.variants_default else m.label()


CLAIMS: tuple[tuple[str, str], ...] = (
    ("1", "1. fig5: EFP stalls short of the goal; MFI reaches it with no collision"),
    ("2", "2. fig6: both reach the goal; MFI's jerk integral < EFP's"),
    ("3", "3. fig7: MFI reaches every goal in order, no collision (tip or body)"),
    ("4", "4. 1–3 with default and ideal actuators, FMI 2.0 and FMI 3.0"),
    ("5", "5. null-space targets: no set-point out of range, length in a band; λ = 0 shows what goes wrong"),
)


def _measured_on(rs: Sequence[ClaimResult]) -> tuple[str, bool]:
    if len(rs) == 1 and rs[0].claim == "4":
        c = rs[0].checks
        return f"{sum(x.passed for x in c)}/{len(c)} checks", rs[0].passed
    return f"{sum(r.passed for r in rs)}/{len(rs)} variants", all(r.passed for r in rs)


def summary_table(results: Mapping[Mode, Sequence[ClaimResult]]) -> str:
    """Claim, mode, what it was measured on, verdict: one line per claim and mode."""
    rows = []
    for cid, text in CLAIMS:
        for m, rs in results.items():
            on, ok = _measured_on([r for r in rs if r.claim == cid])
            rows.append([text, _mode(m), on, _ok(ok)])
    return table(["claim", "avoidance", "measured on", "verdict"], rows)


def fig5_table(results: Mapping[Mode, Sequence[ClaimResult]]) -> str:
    rows = []
    for m, r in _by_claim(results, "1"):
        e, f = _run(r, "efp"), _run(r, "mfi")
        rows.append([r.variant, _mode(m), fmt(e["stalled"]), _goals(e), fmt(e["stall_start_s"]),
                     _mm(e["final_error_m"]), _goals(f), _times(f["time_to_goals_s"]), _mm(f["final_error_m"], 2),
                     _mm(f["min_tip_clearance_m"]), _mm(f["tip_path_min_clearance_m"]),
                     _mm(f["min_body_clearance_m"]), _ok(r.passed)])
    return table(["variant", "avoidance", "EFP stalled", "EFP goals", "EFP stall from [s]", "EFP final dist. [mm]",
                  "MFI goals", "MFI at [s]", "MFI final err. [mm]", "MFI tip clr. [mm]", "MFI tip-path clr. [mm]",
                  "MFI body clr. [mm]", "claim"], rows)


def fig6_table(results: Mapping[Mode, Sequence[ClaimResult]]) -> str:
    rows = []
    for m, r in _by_claim(results, "2"):
        e, f = _run(r, "efp"), _run(r, "mfi")
        rows.append([r.variant, _mode(m), _goals(e), _times(e["time_to_goals_s"]), fmt(e["jerk_integral"], digits=4),
                     fmt(e["actuator_saturation_s"]), _goals(f), _times(f["time_to_goals_s"]),
                     fmt(f["jerk_integral"], digits=4), fmt(f["jerk_integral"] / e["jerk_integral"]),
                     _mm(f["min_body_clearance_m"]), _ok(r.passed)])
    return table(["variant", "avoidance", "EFP goals", "EFP at [s]", "EFP jerk [m²/s⁵]", "EFP saturation [s]",
                  "MFI goals", "MFI at [s]", "MFI jerk [m²/s⁵]", "MFI/EFP jerk", "MFI body clr. [mm]", "claim"], rows)


def fig7_table(results: Mapping[Mode, Sequence[ClaimResult]]) -> str:
    rows = []
    for m, r in _by_claim(results, "3"):
        f = _run(r, "mfi")
        rows.append([r.variant, _mode(m), _goals(f), _times(f["time_to_goals_s"]),
                     ", ".join(_mm(d, 2) for d in f["min_goal_distance_m"]), _mm(f["min_tip_clearance_m"]),
                     _mm(f["tip_path_min_clearance_m"]), _mm(f["min_body_clearance_m"]), _ok(r.passed)])
    return table(["variant", "avoidance", "goals", "reached at [s]", "closest approach to each goal [mm]",
                  "tip clr. [mm]", "tip-path clr. [mm]", "body clr. [mm]", "claim"], rows)


def cross_table(results: Mapping[Mode, Sequence[ClaimResult]]) -> str:
    rows = [[_mode(m), c.what, c.measured if isinstance(c.measured, str) else fmt(c.measured), c.expected,
             _ok(c.passed)] for m, r in _by_claim(results, "4") for c in r.checks]
    return table(["avoidance", "check", "measured", "expected", "verdict"], rows)


def null_space_table(results: Mapping[Mode, Sequence[ClaimResult]]) -> str:
    rows = []
    for m, r in _by_claim(results, "5"):
        for sc in SCENARIOS:
            w, z = _run(r, "mfi", sc, 1.0), _run(r, "mfi", sc, 0.0)
            wrong = next(c.measured for c in r.checks if c.what == f"{sc} MFI, lambda = 0: what goes wrong")
            rows.append([r.variant, _mode(m), sc, fmt(w["actuator_saturation_s"]), _goals(w),
                         f"{_mm(w['length_min_m'], 4)}–{_mm(w['length_max_m'], 4)}",
                         fmt(z["actuator_saturation_s"], digits=4), _goals(z),
                         f"{_mm(z['length_min_m'], 4)}–{_mm(z['length_max_m'], 4)}", wrong])
    return table(["variant", "avoidance", "scenario", "saturation [s]", "goals", "length band [mm]",
                  "λ = 0: saturation [s]", "λ = 0: goals", "λ = 0: length band [mm]", "λ = 0: what goes wrong"], rows)


def _changes(results: Mapping[Mode, Sequence[ClaimResult]]) -> str:
    """Which claims change between tip mode and the other modes, check by check."""
    if len(results) < 2 or TIP not in results:
        return ""
    tip = {(r.claim, r.variant): r for r in results[TIP]}
    L = []
    for m, rs in results.items():
        if m == TIP:
            continue
        diff = [(tip[(r.claim, r.variant)], r) for r in rs if (r.claim, r.variant) in tip
                and tip[(r.claim, r.variant)].passed != r.passed]
        if not diff:
            L.append(f"In {m.label()} every claim has the verdict it has in tip mode.")
            continue
        L.append(f"Verdicts that differ in {m.label()} from tip mode (the checks that decide them):\n")
        for t, r in diff:
            if r.claim == "4":
                continue  # claim 4 is claims 1-3 per variant, listed here themselves
            bad = [c for c in (r.checks if not r.passed else t.checks) if not c.passed]
            which = m.label() if not r.passed else "tip mode"
            L.append(f"* claim {r.claim} ({r.variant}): {'fails' if not r.passed else 'holds'} in {m.label()}; "
                     f"in {which}: " + "; ".join(
                         f"{c.what} = {c.measured if isinstance(c.measured, str) else fmt(c.measured)} "
                         f"(expected {c.expected})" for c in bad))
    return "\n".join(L) + "\n"


def claims_markdown(results: Mapping[Mode, Sequence[ClaimResult]]) -> str:
    """Sections Summary and 1-6 of the document."""
    L = ["## Summary\n", summary_table(results)]
    L.append("\nA *variant* is one of FMI 2.0 / FMI 3.0 × default actuator dynamics / ideal actuators "
             "(`--ideal`, all τ = 0). *Avoidance* `tip` is the paper's (the fields act on the tip only), `body` "
             "whole-body avoidance (docs/body_avoidance.md); both run the same scenarios, gains and plant. Every "
             "check of every claim is listed in `out/claims/claims.json`; the tables below show the values they "
             "test.\n")
    L.append("## 1. fig5: one planar obstacle between tip and goal\n")
    L.append(fig5_table(results))
    L.append("\nClearances are signed distances to the nearest obstacle: the tip point at the samples, the "
             "straight tip path between samples (exact minimum, so a plate crossed between two samples shows as "
             "0), and the backbone samples minus the arm radius r = 15 mm. EFP's final distance must exceed "
             "r_gl = 50 mm (it never enters the goal region).\n")
    L.append("![fig5 (tip mode): EFP (left) stalls in front of the plate, MFI (right) goes round its edge]"
             "(img/fig5.png)\n")
    L.append("## 2. fig6: several planar and spherical obstacles\n")
    L.append(fig6_table(results))
    L.append("\nThe jerk integral is ∫|d³x_tip/dt³|² dt from third differences of the sampled tip path, over each "
             "run until its goal is reached (plus 0.5 s). Ideal actuators pass every set-point step straight to "
             "the tip, hence the larger values.\n")
    L.append("## 3. fig7: four goals in succession in clutter (MFI)\n")
    L.append(fig7_table(results))
    L.append("\nIn order means the controller's reach times increase and, independently, the tip first comes "
             "within each goal's tolerance (2 mm) in that order.\n")
    L.append("![fig7 (tip mode): MFI reaches the four goals in order](img/fig7.png)\n")
    L.append("## 4. Cross product and FMI 2.0 = FMI 3.0\n")
    L.append(cross_table(results))
    L.append("")
    L.append("## 5. Null-space targets, and λ = 0\n")
    L.append(null_space_table(results))
    c5 = next(r for r in results[TIP] if r.claim == "5")
    w7, z7 = _run(c5, "mfi", "fig7", 1.0), _run(c5, "mfi", "fig7", 0.0)
    w6, z6 = _run(c5, "mfi", "fig6", 1.0), _run(c5, "mfi", "fig6", 0.0)
    L.append(
        "\n*Saturation* is the time any set-point the controller sent was outside its range "
        "(`actuator_saturation_s`). The length band is what the arm's length spanned; it follows the heights "
        "the goals and the detours need (tip mode, fig7: goals from 80 to 170 mm high, band "
        f"{_mm(w7['length_min_m'], 4)}–{_mm(w7['length_max_m'], 4)} mm). The targets do **not** narrow the band: "
        "they pull the tendons to their mid-range (2.5 N), which lets the arm shorten further at the lowest "
        f"pressure, so fig6's tip-mode MFI run dips to {_mm(w6['length_min_m'])} mm with the targets against "
        f"{_mm(z6['length_min_m'])} mm without them. What they buy is the range: with λ = 0 the pressure "
        f"set-point runs below its lower limit (fig6 for {fmt(z6['actuator_saturation_s'])} s, fig7 for "
        f"{fmt(z7['actuator_saturation_s'])} s) and in fig7 the tip stays short of goal 2 ({_goals(z7)} goals). "
        "In fig5 λ = 0 changes nothing that matters.\n")
    L.append("![fig7 actuators (tip mode): pressure and tendons with the targets (left) and with λ = 0 (right); "
             "red lines are the ranges](img/actuators.png)\n")
    ch = _changes(results)
    if ch:
        L.append("## 6. Body mode beside tip mode\n")
        L.append(ch)
    return "\n".join(L)


# --------------------------------------------------------------------------- sensitivity


def _decision(m: Mode) -> str:
    return "project's (eq. 12, head-on cone)" if m.variants_default else ", ".join(
        ([f"{m.mfi_current} current"] if m.mfi_current != "eq12" else [])
        + (["author's head-on rule"] if m.head_on != "project" else []))


def sensitivity_table(sens: Mapping[Mode, Sequence[ClaimResult]]) -> str:
    """Per decision: claims 1-5 measured on (variants / checks) and verdict."""
    rows = []
    for m, rs in sens.items():
        cells = []
        for cid, _ in CLAIMS:
            on, ok = _measured_on([r for r in rs if r.claim == cid])
            cells.append(f"{on.split()[0]} {_ok(ok)}")
        rows.append([_decision(m), *cells])
    return table(["MFI field", *(f"claim {c}" for c, _ in CLAIMS)], rows)


def sensitivity_detail_table(sens: Mapping[Mode, Sequence[ClaimResult]]) -> str:
    """Per decision and variant: the fig5/6/7 values the claims test."""
    rows = []
    for m, rs in sens.items():
        by = {(r.claim, r.variant): r for r in rs}
        for c1 in [r for r in rs if r.claim == "1"]:
            v = c1.variant
            c2, c3, c5 = by[("2", v)], by[("3", v)], by[("5", v)]
            f5, f6, e6, f7 = _run(c1, "mfi"), _run(c2, "mfi"), _run(c2, "efp"), _run(c3, "mfi")
            rows.append([_decision(m), v, _goals(f5), fmt(f5["stalled"]), _mm(f5["min_body_clearance_m"]),
                         fmt(f6["jerk_integral"] / e6["jerk_integral"]), _mm(f6["min_body_clearance_m"]),
                         _goals(f7), _times(f7["time_to_goals_s"]), _mm(f7["min_body_clearance_m"]),
                         " ".join(_ok(r.passed) for r in (c1, c2, c3, c5))])
    return table(["MFI field", "variant", "fig5 MFI goals", "fig5 MFI stalled", "fig5 MFI body clr. [mm]",
                  "fig6 MFI/EFP jerk", "fig6 MFI body clr. [mm]", "fig7 MFI goals", "fig7 reached at [s]",
                  "fig7 MFI body clr. [mm]", "claims 1, 2, 3, 5"], rows)


def sensitivity_markdown(sens: Mapping[Mode, Sequence[ClaimResult]]) -> str:
    """The section "Sensitivity to decisions"."""
    from ...controller.avoidance import AUTHOR_EPS_CURRENT, LO_MIN

    L = ["## Sensitivity to decisions\n",
         "Two decisions of the project's MFI field differ from the first author's public MFI code "
         "(`magnetic-field-inspired-navigation`, `mfinav/utils/math2d.py`): "
         "**(a)** the artificial current l_o follows eq. 12 as printed, unnormalised (|l_o| = cos δ, δ the angle "
         "between the motion and the obstacle's tangent plane), while the author's code uses the unit current "
         "l_o/|l_o|, which turns the motion at c sin δ/|r_o| instead of c sin δ cos δ/|r_o| "
         "(`Controller(mfi_current=\"unit\")`); **(b)** the head-on rule: the project replaces a current "
         f"shorter than {LO_MIN:g} while approaching by one towards the goal's projection (docs/model.md, "
         "head-on rule), while the author's code reuses the last current when |l_o| < "
         f"{AUTHOR_EPS_CURRENT:g} and applies no field before one exists (`Controller(head_on=\"author\")`). "
         "Both are options of the controller (`softarm_fmu.controller.avoidance.mfi_turn`), the project's "
         "behaviour the default. The claims, measured with each (tip mode, all four variants):\n",
         sensitivity_table(sens), "", sensitivity_detail_table(sens), ""]
    base = sens.get(TIP)
    if base:
        def first(rs: Sequence[ClaimResult], cid: str) -> ClaimResult:
            return next(r for r in rs if r.claim == cid)

        e = _run(first(base, "2"), "efp")
        parts = []
        for m, rs in sens.items():
            if m == TIP:
                continue
            f5, f6 = _run(first(rs, "1"), "mfi"), _run(first(rs, "2"), "mfi")
            parts.append(f"with the {_decision(m)} ({first(rs, '1').variant}) fig5's MFI reaches {_goals(f5)} "
                         f"goals (stalled: {fmt(f5['stalled'])}) and fig6's MFI/EFP jerk ratio is "
                         f"{fmt(f6['jerk_integral'] / e['jerk_integral'])}")
        b5, b6 = _run(first(base, "1"), "mfi"), _run(first(base, "2"), "mfi")
        L.append(f"With the project's field fig5's MFI reaches {_goals(b5)} goals and fig6's MFI/EFP jerk ratio "
                 f"is {fmt(b6['jerk_integral'] / e['jerk_integral'])}; " + "; ".join(parts) + ".\n")
    return "\n".join(L)


# --------------------------------------------------------------------------- bench


def bench_arms(summary: Mapping[str, Any]) -> list[tuple[str, str, dict[str, Any]]]:
    """(avoidance mode, controller, statistics) of a bench summary: every mode's controllers, then
    the reference runs (tip mode).  A summary without modes is tip mode."""
    from ..bench import CONTROLLERS, REFERENCE

    by_mode = summary.get("by_mode") or {"tip": {c: summary[c] for c in CONTROLLERS if c in summary}}
    out = [(mode, c, per[c]) for mode, per in by_mode.items() for c in CONTROLLERS if c in per]
    if REFERENCE in summary:
        out.append(("tip", REFERENCE, summary[REFERENCE]))
    return out


def _rst(text: str) -> str:
    """Docstring text as markdown: Sphinx roles to code, one indentation level removed."""
    text = re.sub(r":(?:data|func|meth|class|mod):`~?(?:[\w.]*\.)?(\w+)`", r"`\1`", text)
    return "\n".join(ln[4:] if ln.startswith("    ") else ln for ln in text.splitlines()).strip()


def _arm_rows(benches: Mapping[str, Any], row: Any, reference: bool = True) -> list[list[Any]]:
    """``row(distribution, mode, controller, statistics)`` of every arm of every bench."""
    from ..bench import REFERENCE

    return [row(d, mode, c, s) for d, b in benches.items() for mode, c, s in bench_arms(b.summary)
            if reference or c != REFERENCE]


def _doc_sections(doc: str, names: Sequence[str]) -> str:
    """The parts of a docstring that start with a line ````name``...`` (one per name), in order."""
    lines = doc.splitlines()
    starts = [i for i, ln in enumerate(lines) if re.match(r"^``\w+``", ln)]
    out = []
    for i, a in enumerate(starts):
        if re.match(r"^``(\w+)``", lines[a]).group(1) in names:  # type: ignore[union-attr]
            out.append(_rst("\n".join(lines[a:starts[i + 1] if i + 1 < len(starts) else len(lines)])))
    return "\n\n".join(out)


def _spec_table(spec: Any) -> str:
    rows = []
    for f in dataclasses.fields(spec):
        v = getattr(spec, f.name)
        if f.name in ("yaw", "rect_yaw"):
            v = f"{math.degrees(v):.0f} deg"
        rows.append([f"`{f.name}`", v if not isinstance(v, tuple) else " – ".join(str(x) for x in v)])
    return table(["field", "value"], rows)


def _label(c: str) -> str:
    from ..bench import REFERENCE

    return "MFI, obstacles removed" if c == REFERENCE else c.upper()


def _sign_test(a: int, b: int) -> float:
    from ...evaluation.metrics import sign_test

    return float(sign_test(a, b))


def bench_results_table(benches: Mapping[str, Any]) -> str:
    """The results table of section 7: per distribution, mode and controller the success rate
    and the failure causes."""
    from .. import bench

    def result(d: str, mode: str, c: str, s: Mapping[str, Any]) -> list[Any]:
        fl = s["failures"]
        return [d, mode if c != bench.REFERENCE else "-", _label(c), _pct(s["successes"], s["runs"], s["wilson95"]),
                fl["tip_collision"],
                f"{fl['body_collision']} ({s['body_collision_tip_end']} / {s['body_collision_shaft']})",
                fl["stall"], fl["stopped_short"], fl["timeout"], fl["error"], s["reached_but_collided"],
                fmt(s["median_time_to_goal_s"])]

    return table(["distribution", "avoidance", "controller", "success (Wilson 95 %)", "tip collision",
                  "body collision (tip end / shaft)", "stall", "stopped short", "timeout", "error",
                  "reached the goal but collided", "median time to goal [s]"], _arm_rows(benches, result))


def bench_markdown(benches: Mapping[str, Any], traces: Sequence[dict[str, Any]], n: int) -> str:
    """Section 7: the randomised environments."""
    from .. import bench
    from ...evaluation import environments

    dists = list(benches)
    L = [f"## 7. Randomised environments ({n} seeds per distribution)\n",
         "Every distribution's seeds 0–%d run through `softarm_fmu.studies.bench.run_bench` (what `softarm bench` "
         "runs), in every avoidance mode, with the reference runs; the rows are used as they come. The "
         "environment generator (`softarm_fmu/evaluation/environments.py`, from its docstring):\n" % (n - 1),
         _doc_sections(environments.__doc__ or "", dists), ""]
    doc = bench.__doc__ or ""
    if "Both controllers run" in doc:
        L += [_rst(doc[doc.index("Both controllers run"):]), ""]
    L.append("Parameters of the distributions:\n")
    for d in dists:
        L.append(f"<details><summary>{d}</summary>\n\n" + _spec_table(environments.resolve_spec(d))
                 + "\n\n</details>\n")

    kinds = [k for k in environments.ALL_KINDS if any(k in ks for b in benches.values() for ks in b.kinds)]
    L.append("### Composition of the environments drawn\n")
    crow = []
    for d, b in benches.items():
        flat = [k for ks in b.kinds for k in ks]
        nob = [len(ks) for ks in b.kinds]
        crow.append([d, len(b.kinds), *(flat.count(k) for k in kinds), *(nob.count(i) for i in (1, 2, 3))])
    L.append(table(["distribution", "environments", *(k.replace("_", " ") + "s" for k in kinds), "with 1 obstacle",
                    "with 2", "with 3"], crow))
    L.append("")

    L.append("### Results\n")

    def by_kind(d: str, mode: str, c: str, s: Mapping[str, Any]) -> list[Any]:
        bk = s["by_kind"]
        return [d, mode, _label(c), *(_pct(bk[k]["successes"], bk[k]["runs"], bk[k]["wilson95"]) if k in bk else "-"
                                      for k in kinds)]

    L.append(bench_results_table(benches))
    L.append("\n![bench outcomes by cause](img/bench.png)\n")
    L.append("Success by obstacle class (environments containing at least one obstacle of the class):\n")
    L.append(table(["distribution", "avoidance", "controller", *(f"with a {k.replace('_', ' ')}" for k in kinds)],
                   _arm_rows(benches, by_kind, reference=False)))
    L.append("\nPaired by environment (exact two-sided sign test on the environments where exactly one of the "
             "two succeeds):\n")
    prow, notes = [], []
    for d, b in benches.items():
        comps = b.summary.get("comparisons")
        if comps is None and "paired" in b.summary:  # a summary without modes
            p = b.summary["paired"]
            comps = [{"a": "mfi tip", "b": "efp tip", "seeds": sum(p.values()), "both": p["both"],
                      "a_only": p["mfi_only"], "b_only": p["efp_only"], "neither": p["neither"],
                      "sign_test_p": _sign_test(p["mfi_only"], p["efp_only"])}]
        for pc in comps or []:
            prow.append([d, pc["a"], pc["b"], pc["seeds"], pc["both"], pc["a_only"], pc["b_only"], pc["neither"],
                         f"{pc['sign_test_p']:.2g}"])
            verdict = (f"{pc['a'] if pc['a_only'] > pc['b_only'] else pc['b']} does better"
                       if pc["sign_test_p"] < 0.05 else "no significant difference at the 5 % level")
            notes.append(f"*{d}*, {pc['a']} vs {pc['b']}: {verdict}.")
    L.append(table(["distribution", "A", "B", "seeds", "both succeed", "A only", "B only", "neither",
                    "sign test p"], prow))
    L.append("\n" + " ".join(notes) + "\n")
    for d, b in benches.items():
        for mode, c, s in bench_arms(b.summary):
            if c != "mfi":
                continue
            rs = [r for r in b.rows if r["controller"] == "mfi" and (r.get("avoidance") or "tip") == mode
                  and r["failure"] == "body_collision"]
            if rs:
                tc = [r["min_tip_clearance_m"] for r in rs]
                L.append(f"*{d}*, {mode} mode: in the {len(rs)} MFI body collisions the tip point kept "
                         f"{_mm(min(tc))}–{_mm(max(tc))} mm from every obstacle, less than the arm radius "
                         f"r = 15 mm in {sum(t < 0.015 for t in tc)} of them.")
        walls = [r for r in b.rows if r["controller"] == "efp" and int(r.get("n_wall") or 0) > 0]
        if walls:
            for mode in dict.fromkeys((r.get("avoidance") or "tip") for r in walls):
                w = [r for r in walls if (r.get("avoidance") or "tip") == mode]
                L.append(f"*{d}*, {mode} mode: EFP stalled (the fig5 trap) in {sum(r['failure'] == 'stall' for r in w)} "
                         f"and stopped short or timed out in "
                         f"{sum(r['failure'] in ('stopped_short', 'timeout') for r in w)} of the {len(w)} "
                         "environments with a wall.")
    L.append("")
    if "paper" in benches:
        L.append(_point7(benches["paper"]))
        L.append(_failures(benches["paper"]))
    L.append("### Defects traced (re-runs of bench environments, tip mode)\n")
    for tr in traces:
        L.append(trace_markdown(tr))
    return "\n".join(L)


def _point7(b: Any) -> str:
    L = ["### Point 7: \"MFI never collides where it reports success\"\n"]
    for mode, c, s in bench_arms(b.summary):
        if c != "mfi":
            continue
        mf = [r for r in b.rows if r["controller"] == "mfi" and (r.get("avoidance") or "tip") == mode]
        rbc = [r for r in mf if r["reached_all"] and r["failure"] in ("tip_collision", "body_collision")]
        holds = "holds" if not rbc else "does **not** hold"
        L.append(
            f"*{mode} mode*: `success` is all goals reached *and* no collision, so no run counts as a success with "
            f"a collision ({s['success_with_collision']} in the paper distribution). The stronger reading — MFI "
            f"reaches the goal only without touching anything — {holds}: {len(rbc)} of the "
            f"{sum(bool(r['reached_all']) for r in mf)} paper-distribution MFI runs that reached the goal collided "
            f"on the way (seeds {', '.join(str(r['seed']) for r in rbc) or '-'}; "
            f"{sum(r['failure'] == 'body_collision' for r in rbc)} body and "
            f"{sum(r['failure'] == 'tip_collision' for r in rbc)} tip collisions; "
            f"{sum(r.get('body_collision_at') == 'tip_end' for r in rbc)} at the tip end, "
            f"{sum(r.get('body_collision_at') == 'shaft' for r in rbc)} on the shaft).\n")
    L.append("In tip mode both fields act on the clearance of the tip's cross-section (the sensed distance minus "
             "the arm radius, `softarm_fmu.controller.avoidance`), so they keep the tip's tube off the obstacles "
             "and nothing steers the rest of the body; body mode also steers the body "
             "(`softarm_fmu.controller.body`).\n")
    return "\n".join(L)


def _failures(b: Any) -> str:
    L = ["### MFI failures in the paper distribution\n"]
    frow, fails = [], []
    for r in b.rows:
        if r["controller"] == "mfi" and r["failure"]:
            at = r.get("body_collision_at")
            frow.append([r["seed"], r.get("avoidance") or "tip", r["kinds"], r["failure"].replace("_", " "),
                         f"{at.replace('_', ' ')} ({r.get('body_collision_sample')})" if at else "-",
                         r.get("collided_with") or "-", fmt(r.get("first_collision_s")), fmt(r.get("worst_time_s")),
                         _mm(r.get("worst_tip_speed_m_s")), _mm(r["min_tip_clearance_m"]),
                         _mm(r["min_body_clearance_m"]), f"{r['goals_reached']}/{r['goals_total']}",
                         fmt(r["actuator_saturation_s"]), _mm(r["length_min_m"])])
            fails.append(r)
    L.append(table(["seed", "avoidance", "obstacles", "cause", "where (backbone sample, 0 = base)", "hit",
                    "first contact [s]", "deepest at [s]", "tip speed there [mm/s]", "tip clr. [mm]",
                    "body clr. [mm]", "goals", "p set-point out of range [s]", "shortest length [mm]"], frow))
    n_sat = sum((r["actuator_saturation_s"] or 0) > 0 for r in fails)
    L.append(f"\n{n_sat} of these {len(frow)} runs also sent pressure set-points out of range: the shortest length "
             "there is the length at the lowest pressure with the tendons at their null-space target.\n")
    return "\n".join(L)


def _obstacle_desc(tr: Mapping[str, Any]) -> str:
    c = ", ".join(f"{v:.3f}" for v in tr["obstacle_center_m"])
    if tr["obstacle_type"] == "Sphere":
        return f"centre ({c}) m, radius {tr['obstacle_radius_m'] * 1e3:.1f} mm"
    if tr["obstacle_type"] == "Rectangle":
        z, (w, h), nv = tr["obstacle_center_m"][2], tr["obstacle_size_m"], tr["obstacle_normal"]
        return (f"centre ({c}) m, {w * 1e3:.0f} mm wide, z from {(z - h / 2) * 1e3:.0f} to {(z + h / 2) * 1e3:.0f} "
                f"mm, normal ({nv[0]:.2f}, {nv[1]:.2f}, {nv[2]:.2f})")
    return f"centre ({c}) m"


def trace_markdown(tr: Mapping[str, Any]) -> str:
    """One paragraph of measured facts about a traced run."""
    b = tr["backbone_index"]
    where = ("the tip end (backbone sample N-1)" if b == tr["n_backbone"] - 1
             else "the base (backbone sample 0, z = 0)" if b == 0
             else f"the shaft (backbone sample {b} of 0..{tr['n_backbone'] - 1})")
    s = (f"**{tr['distribution']} seed {tr['seed']}** ({', '.join(tr['kinds'])}; goals "
         f"{tr['goals_reached']}/{tr['goals_total']}). "
         f"{'Deepest contact with' if tr['body_clearance_m'] < 0 else 'Closest approach to'} obstacle {tr['obstacle']} "
         f"({_obstacle_desc(tr)}) at t = {tr['t_s']:.2f} s, at {where}: body clearance "
         f"{_mm(tr['body_clearance_m'])} mm, tip-point clearance then {_mm(tr['tip_clearance_m'])} mm "
         f"(smallest in the run {_mm(tr['min_tip_clearance_m'])} mm"
         + (f"; the tip point is inside from {tr['tip_inside_s'][0]:.2f} to {tr['tip_inside_s'][1]:.2f} s"
            if tr["tip_inside_s"] else "")
         + f"). Tip speed {_mm(tr['tip_speed_m_s'])} mm/s, commanded {_mm(tr['commanded_speed_m_s'])} mm/s; "
         f"base at ({tr['base_xy_m'][0]:.3f}, {tr['base_xy_m'][1]:.3f}) m, tip at z = {_mm(tr['tip_z_m'], 4)} mm. "
         f"Arm length {_mm(tr['length_m'], 4)} mm; the shortest arm at p_min with the tendons of that moment "
         f"({', '.join(f'{v:.2f}' for v in tr['tendons_N'])} N) is {_mm(tr['l_floor_m'], 4)} mm (with all tendons "
         f"at 5 N: {_mm(tr['l_shortest_m'])} mm). Pressure set-point sent {tr['p_cmd_Pa']:.0f} Pa (p_min "
         f"{tr['p_min_Pa']:.0f} Pa); in the whole run it was below its range for {tr['p_cmd_below_range_s']:.2f} s"
         + (f" from t = {tr['first_p_cmd_below_s']:.2f} s" if tr["first_p_cmd_below_s"] is not None else "")
         + f". Commanded vertical tip velocity one second earlier {_mm(tr['commanded_vz_1s_before_m_s'])} mm/s, "
         f"actual vertical velocity at the contact {_mm(tr['actual_vz_m_s'], 2)} mm/s.")
    e = tr.get("end")
    if e:
        s += (f" Over the last 10 s of its {e['duration_s']:.0f} s the tip stays "
              f"{_mm(e['goal_distance_m'])} mm from the goal (it started {_mm(e['start_goal_distance_m'])} mm away, "
              f"came within {_mm(e['min_goal_distance_m'])} mm), moves at {_mm(e['mean_speed_m_s'])} mm/s on "
              f"average over {_mm(e['path_length_m'])} mm of path for a net {_mm(e['net_displacement_m'])} mm, "
              f"between z = {_mm(e['z_range_m'][0])} and {_mm(e['z_range_m'][1])} mm, its clearance going from "
              f"{_mm(e['tip_clearance_first_last_m'][0])} to {_mm(e['tip_clearance_first_last_m'][1])} mm.")
    return s + "\n"


# --------------------------------------------------------------------------- the document


def header(command: str, commit: str, runs: int, steps: Mapping[Mode, int]) -> str:
    """Title and stamp: the command that made the document and the commit."""
    st = ", ".join(f"{fmt(v)} closed-loop steps in {m.label()}" for m, v in steps.items())
    return "\n".join([
        "# The paper's claims, measured",
        "",
        f"Generated by `{command}` (do not edit by hand) at commit {commit}.",
        "",
        "The paper's claims on its scenarios (1–5 below: fig5–fig7, both actuator models, both FMI versions, "
        "the null-space targets) and on randomised environments (point 7) are evaluated by "
        "`softarm_fmu/studies/claims.py` on co-simulated runs of the plant FMU (fmpy) and asserted by "
        f"`tests/test_claims.py`; the claims matrix is {runs} runs per avoidance mode ({st}). "
        "`tests/test_claims.py` also regenerates the tables of a deterministic subset with this code and fails "
        "when this document no longer holds them. The bench is `softarm_fmu/studies/bench.py` (asserted by "
        "`tests/test_bench.py`).",
        "",
    ])


def document(data: Any, command: str, commit: str) -> str:
    """The whole of ``docs/claims.md``."""
    from ..claims import matrix_keys

    skipped = "".join(f"Not measured in {m}: {why}.\n\n" for m, why in data.skipped.items())
    text = "\n".join([header(command, commit, len(matrix_keys()), data.steps) + skipped,
                      claims_markdown(data.claims), sensitivity_markdown(data.sensitivity),
                      bench_markdown(data.benches, data.traces, data.seeds)])
    return text.rstrip() + "\n"

