"""The paper's claims (stall, clearance, goals, smoothness, length band) as measured checks.

Each claim is evaluated on co-simulated runs of the built-in scenarios and
returns a :class:`ClaimResult`: the claim's id and description, the runs
involved with their key metrics, and a list of :class:`Check` (what was
measured, the value, what was expected, pass/fail).

1. ``fig5``: EFP stalls short of the goal (``stalled``, goal not reached, its
   final distance from the goal above ``r_gl``); MFI reaches it (final error
   within the goal tolerance) with no collision (tip point, tip path between
   samples, body).
2. ``fig6``: both controllers reach the goal; MFI's ``jerk_integral`` is below EFP's.
3. ``fig7``: MFI reaches every goal, in order (the controller's reach times
   increase, and the tip passes within each goal's tolerance in that order),
   with no collision of tip, tip path or body.
4. 1-3 with the default actuator dynamics and with ideal actuators (all tau = 0),
   through the FMI 2.0 and the FMI 3.0 FMU: the full cross product, and the two
   FMI versions give the same runs.
5. Null-space targets: with them (the default ``lambda = 1``) the MFI runs of
   fig5-fig7 send no set-point outside its range (``actuator_saturation_s = 0``)
   and their arm length stays in the band reported (``length_min_m`` ..
   ``length_max_m``); with ``lambda = 0`` the same runs are reported side by side
   (saturation time, goals missed, length band), and at least one of them shows
   saturation or a missed goal.

A run is identified by a :class:`RunKey` ``(scenario, controller, fmi, ideal,
lam, mode)``; :class:`RunCache` co-simulates each key once (the FMUs loaded once per
FMI version) and keeps the outcome (metrics and recording).  The 32 runs of
:func:`matrix_keys` are about 43,000 closed-loop steps, a few seconds of wall
time, so :func:`evaluate_claims` simply runs them all.

A :class:`Mode` says how the controller avoids: the avoidance mode (``"tip"``, the
paper's, or ``"body"``) and two sensitivity variants of the MFI field
(``mfi_current``, ``head_on``: :func:`softarm_fmu.controller.avoidance.mfi_turn`).
Every claim can be evaluated in any mode (``mode=``); the default :data:`TIP` is the
paper's tip avoidance with the project's decisions.  EFP runs do not depend on the MFI
variants, so a key normalises them away (:meth:`Mode.for_controller`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from ..errors import ParameterError

__all__ = [
    "SCENARIOS",
    "VARIANTS",
    "Mode",
    "TIP",
    "BODY",
    "RunKey",
    "Check",
    "ClaimResult",
    "RunCache",
    "controller_factory",
    "matrix_keys",
    "claim_fig5",
    "claim_fig6",
    "claim_fig7",
    "claim_cross_product",
    "claim_null_space",
    "evaluate_claims",
    "variant_label",
]

#: The built-in scenarios of the claims.
SCENARIOS: tuple[str, ...] = ("fig5", "fig6", "fig7")
#: (FMI version, ideal actuators) of claim 4's cross product.
VARIANTS: tuple[tuple[int, bool], ...] = ((2, False), (2, True), (3, False), (3, True))

#: Metrics copied into a claim's run summaries.
RUN_METRICS: tuple[str, ...] = (
    "goals_reached", "goals_total", "success", "collision", "stalled", "time_to_goals_s", "final_error_m",
    "min_goal_distance_m", "min_tip_clearance_m", "min_body_clearance_m", "path_length_m", "jerk_integral",
    "length_min_m", "length_max_m", "actuator_saturation_s", "actuator_saturation_per_actuator_s",
    "stall_start_s", "steps", "sim_time_s",
)


def variant_label(fmi: int, ideal: bool) -> str:
    """``"FMI 2.0, default actuators"`` etc."""
    return f"FMI {fmi}.0, {'ideal' if ideal else 'default'} actuators"


@dataclass(frozen=True)
class Mode:
    """How the controller avoids: avoidance mode and the MFI field's sensitivity variants.

    ``avoidance``: ``"tip"`` (the paper's) or ``"body"`` (docs/body_avoidance.md);
    ``mfi_current``: ``"eq12"`` (the project's) or ``"unit"``; ``head_on``: ``"project"``
    or ``"author"`` (:class:`~softarm_fmu.controller.core.Controller`).
    """

    avoidance: str = "tip"
    mfi_current: str = "eq12"
    head_on: str = "project"

    def for_controller(self, controller: str) -> "Mode":
        """The mode as it matters to ``controller``: EFP has no MFI field, so no variant."""
        return self if controller == "mfi" else Mode(self.avoidance)

    def controller_options(self) -> dict[str, str]:
        """The :class:`~softarm_fmu.controller.core.Controller` keywords of the variants."""
        return {"mfi_current": self.mfi_current, "head_on": self.head_on}

    @property
    def variants_default(self) -> bool:
        """The project's MFI field (no sensitivity variant)."""
        return self.mfi_current == "eq12" and self.head_on == "project"

    def label(self) -> str:
        """``"tip mode"``, ``"body mode, unit current, author's head-on rule"`` etc."""
        parts = [f"{self.avoidance} mode"]
        if self.mfi_current != "eq12":
            parts.append(f"{self.mfi_current} current")
        if self.head_on != "project":
            parts.append(f"{self.head_on}'s head-on rule")
        return ", ".join(parts)


#: The paper's tip avoidance with the project's decisions, and whole-body avoidance.
TIP = Mode()
BODY = Mode("body")


@dataclass(frozen=True)
class RunKey:
    """One co-simulated run: scenario, controller, FMI version, ideal actuators, lambda override, mode."""

    scenario: str
    controller: str
    fmi: int = 2
    ideal: bool = False
    lam: float | None = None
    mode: Mode = TIP

    def __post_init__(self) -> None:
        object.__setattr__(self, "mode", self.mode.for_controller(self.controller))

    def params(self) -> dict[str, Any]:
        """The gain overrides of the run."""
        return {} if self.lam is None else {"lambda": float(self.lam)}

    def label(self) -> str:
        """Human-readable name of the run (scenario, controller, variant, lambda, mode)."""
        lam = "" if self.lam is None else f", lambda = {self.lam:g}"
        mode = "" if self.mode == TIP else f", {self.mode.label()}"
        return f"{self.scenario} {self.controller.upper()} ({variant_label(self.fmi, self.ideal)}{lam}{mode})"


@dataclass(frozen=True)
class Check:
    """One measured check of a claim."""

    what: str
    measured: Any
    expected: str
    passed: bool


@dataclass
class ClaimResult:
    """A claim evaluated on some runs."""

    claim: str
    variant: str
    description: str
    runs: list[dict[str, Any]] = field(default_factory=list)
    checks: list[Check] = field(default_factory=list)
    mode: Mode = TIP

    @property
    def passed(self) -> bool:
        """All checks passed (and there is at least one)."""
        return bool(self.checks) and all(c.passed for c in self.checks)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"claim": self.claim, "variant": self.variant, "mode": self.mode.label(),
                "description": self.description, "passed": self.passed, "runs": self.runs,
                "checks": [{"what": c.what, "measured": _jsonable(c.measured), "expected": c.expected,
                            "passed": bool(c.passed)} for c in self.checks]}


def _jsonable(x: Any) -> Any:
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


# --------------------------------------------------------------------------- runs


class RunCache:
    """Co-simulate each :class:`RunKey` once and keep its outcome.

    Parameters
    ----------
    fmu_paths : mapping {2: path, 3: path}, optional
        The FMUs (default: :func:`softarm_fmu.fmu.build.build_fmu` of each version).
    runner : callable, optional
        ``runner(key) -> RunOutcome``-like object with ``metrics``, ``result`` and
        ``scenario`` (for tests of the checks themselves); default co-simulates.
    """

    def __init__(self, fmu_paths: Mapping[int, str | Path] | None = None,
                 runner: Callable[[RunKey], Any] | None = None) -> None:
        self._paths = dict(fmu_paths) if fmu_paths is not None else None
        self._fmus: dict[int, Any] = {}
        self._runner = runner
        self._out: dict[RunKey, Any] = {}

    def _fmu(self, fmi: int) -> Any:
        from ..fmi import load_fmu

        if fmi not in (2, 3):
            raise ParameterError(f"FMI version {fmi!r}: expected 2 or 3")
        if fmi not in self._fmus:
            if self._paths is not None and fmi in self._paths:
                path = self._paths[fmi]
            else:
                from ..fmu.build import build_fmu

                path = build_fmu(fmi)
            self._fmus[fmi] = load_fmu(path)
        return self._fmus[fmi]

    def outcome(self, key: RunKey) -> Any:
        """The :class:`~softarm_fmu.sim.run.RunOutcome` of ``key`` (co-simulated on first use)."""
        if key not in self._out:
            if self._runner is not None:
                self._out[key] = self._runner(key)
            else:
                from ..sim.run import execute

                self._out[key] = execute(key.scenario, key.controller, key.fmi, key.params(), key.ideal,
                                         self._fmu(key.fmi), **_mode_arguments(key))
        return self._out[key]

    def metrics(self, key: RunKey) -> dict[str, Any]:
        """The metrics of ``key``."""
        return self.outcome(key).metrics

    def run_all(self, keys: Iterable[RunKey], progress: bool = True) -> None:
        """Co-simulate every key not yet run, with a progress bar."""
        todo = [k for k in dict.fromkeys(keys) if k not in self._out]
        bar = None
        if progress and todo:
            from tqdm import tqdm

            bar = tqdm(total=len(todo), unit="run", desc="claims")
        try:
            for k in todo:
                if bar is not None:
                    bar.set_postfix_str(k.label(), refresh=False)
                self.outcome(k)
                if bar is not None:
                    bar.update(1)
        finally:
            if bar is not None:
                bar.close()


def controller_factory(scenario: Any, controller: str, gains: Any, mode: Mode = TIP) -> Callable[[Any], Any]:
    """``make_controller`` of :func:`~softarm_fmu.sim.run.execute` for ``mode``.

    The claims name their controller explicitly (avoidance mode and MFI variants), whatever
    the default of ``execute``; with :data:`TIP` it is the controller ``execute`` builds by
    default for tip avoidance.
    """
    from ..controller.core import Controller, PlantInfo
    from ..controller.sensor import Sensor

    opts = mode.for_controller(controller).controller_options()

    def make(p: Any) -> Controller:
        return Controller(gains, PlantInfo.from_values(p), scenario.goals, Sensor(scenario.obstacles, gains.r_l),
                          kind=controller, avoidance=mode.avoidance, **opts)  # type: ignore[arg-type]

    return make


def _mode_arguments(key: RunKey) -> dict[str, Any]:
    """The ``make_controller`` keyword of :func:`~softarm_fmu.sim.run.execute` for ``key``."""
    from ..controller.gains import gains_from_overrides
    from ..world.scenario import load_scenario

    return {"make_controller": controller_factory(load_scenario(key.scenario), key.controller,
                                                  gains_from_overrides(key.params()), key.mode)}


def matrix_keys(mode: Mode = TIP) -> list[RunKey]:
    """Every run the claims need: fig5/fig6 with both controllers, fig7 with MFI, and MFI with
    ``lambda = 0`` in all three, for each of :data:`VARIANTS`."""
    keys: list[RunKey] = []
    for fmi, ideal in VARIANTS:
        for sc in SCENARIOS:
            for c in (("mfi", "efp") if sc != "fig7" else ("mfi",)):
                keys.append(RunKey(sc, c, fmi, ideal, mode=mode))
        for sc in SCENARIOS:
            keys.append(RunKey(sc, "mfi", fmi, ideal, 0.0, mode))
    return keys


def _tip_path_clearance(outcome: Any) -> float | None:
    """Exact minimum distance of the tip path (segments between samples) to the obstacles."""
    from .bench import collision_details

    d = collision_details(outcome, ())
    return d["tip_path_min_clearance_m"]


def run_summary(key: RunKey, outcome: Any) -> dict[str, Any]:
    """Key and the :data:`RUN_METRICS` of a run (plus the exact tip-path clearance)."""
    m = outcome.metrics
    out = {"scenario": key.scenario, "controller": key.controller, "fmi": key.fmi, "ideal": key.ideal,
           "lambda": 1.0 if key.lam is None else key.lam, "mode": key.mode.label()}
    out.update({k: _jsonable(m.get(k)) for k in RUN_METRICS})
    out["tip_path_min_clearance_m"] = _tip_path_clearance(outcome)
    return out


def _check(what: str, measured: Any, expected: str, ok: bool) -> Check:
    return Check(what, _jsonable(measured), expected, bool(ok))


def _no_collision_checks(name: str, m: Mapping[str, Any], tip_path: float | None) -> list[Check]:
    tip, body = m.get("min_tip_clearance_m"), m.get("min_body_clearance_m")
    return [
        _check(f"{name}: min tip clearance [m]", tip, "> 0", tip is not None and tip > 0),
        _check(f"{name}: min tip-path clearance between samples [m]", tip_path, "> 0",
               tip_path is not None and tip_path > 0),
        _check(f"{name}: min body clearance (backbone minus r) [m]", body, "> 0", body is not None and body > 0),
        _check(f"{name}: collision", m.get("collision"), "False", m.get("collision") is False),
    ]


def _reached_checks(name: str, m: Mapping[str, Any], tol: float) -> list[Check]:
    return [
        _check(f"{name}: goals reached", f"{m.get('goals_reached')}/{m.get('goals_total')}", "all",
               m.get("goals_total", 0) > 0 and m.get("goals_reached") == m.get("goals_total")),
        _check(f"{name}: final error [m]", m.get("final_error_m"), f"<= {tol:g} (goal tolerance)",
               m.get("final_error_m") is not None and m["final_error_m"] <= tol),
    ]


def _tolerances(outcome: Any) -> list[float]:
    return [float(g.tolerance) for g in outcome.scenario.goals]


def _gains_r_gl(outcome: Any) -> float:
    return float(outcome.gains.r_gl)


# --------------------------------------------------------------------------- claims 1-3


def claim_fig5(cache: RunCache, fmi: int = 2, ideal: bool = False, mode: Mode = TIP) -> ClaimResult:
    """Claim 1: in fig5 EFP stalls short of the goal, MFI reaches it without collision."""
    ke, km = RunKey("fig5", "efp", fmi, ideal, mode=mode), RunKey("fig5", "mfi", fmi, ideal, mode=mode)
    oe, om = cache.outcome(ke), cache.outcome(km)
    me, mm = oe.metrics, om.metrics
    r_gl = _gains_r_gl(oe)
    tol = _tolerances(om)[0]
    checks = [
        _check("EFP: stalled", me.get("stalled"), "True", me.get("stalled") is True),
        _check("EFP: goals reached", f"{me.get('goals_reached')}/{me.get('goals_total')}", "0/1",
               me.get("goals_reached") == 0),
        _check("EFP: final distance from the goal [m]", me.get("final_error_m"), f"> r_gl = {r_gl:g}",
               me.get("final_error_m") is not None and me["final_error_m"] > r_gl),
        *_reached_checks("MFI", mm, tol),
        _check("MFI: stalled", mm.get("stalled"), "False", mm.get("stalled") is False),
        *_no_collision_checks("MFI", mm, _tip_path_clearance(om)),
    ]
    return ClaimResult("1", variant_label(fmi, ideal),
                       "fig5: EFP stalls short of the goal; MFI reaches it with no collision",
                       [run_summary(ke, oe), run_summary(km, om)], checks, mode)


def claim_fig6(cache: RunCache, fmi: int = 2, ideal: bool = False, mode: Mode = TIP) -> ClaimResult:
    """Claim 2: in fig6 both reach the goal; MFI's jerk integral is below EFP's."""
    ke, km = RunKey("fig6", "efp", fmi, ideal, mode=mode), RunKey("fig6", "mfi", fmi, ideal, mode=mode)
    oe, om = cache.outcome(ke), cache.outcome(km)
    me, mm = oe.metrics, om.metrics
    tol = _tolerances(om)[0]
    je, jm = me.get("jerk_integral"), mm.get("jerk_integral")
    ratio = (jm / je) if (je and jm is not None) else None
    checks = [
        *_reached_checks("EFP", me, tol),
        *_reached_checks("MFI", mm, tol),
        _check("MFI / EFP jerk integral", ratio, "< 1", ratio is not None and ratio < 1.0),
        *_no_collision_checks("MFI", mm, _tip_path_clearance(om)),
    ]
    return ClaimResult("2", variant_label(fmi, ideal),
                       "fig6: both reach the goal; MFI's jerk integral is lower than EFP's",
                       [run_summary(ke, oe), run_summary(km, om)], checks, mode)


def claim_fig7(cache: RunCache, fmi: int = 2, ideal: bool = False, mode: Mode = TIP) -> ClaimResult:
    """Claim 3: in fig7 MFI reaches every goal in order, no collision of tip or body."""
    from ..evaluation.metrics import geometric_goals_reached

    km = RunKey("fig7", "mfi", fmi, ideal, mode=mode)
    om = cache.outcome(km)
    mm = om.metrics
    tols = _tolerances(om)
    times = list(mm.get("time_to_goals_s") or [])
    in_order = bool(times) and all(t is not None for t in times) and all(a < b for a, b in zip(times, times[1:]))
    goals = np.array([g.position for g in om.scenario.goals])
    geo = geometric_goals_reached(np.asarray(om.result.rec.x_tip), om.result.dt, goals, np.array(tols))
    checks = [
        *_reached_checks("MFI", mm, tols[-1]),
        _check("MFI: controller's reach times [s]", times, "all reached, strictly increasing", in_order),
        _check("MFI: first time within each goal's tolerance, in order [s]", geo, "none missing",
               bool(geo) and all(t is not None for t in geo)),
        *_no_collision_checks("MFI", mm, _tip_path_clearance(om)),
    ]
    return ClaimResult("3", variant_label(fmi, ideal),
                       "fig7: MFI reaches every goal in order with no collision of tip or body",
                       [run_summary(km, om)], checks, mode)


# --------------------------------------------------------------------------- claims 4 and 5


def claim_cross_product(cache: RunCache, per_variant: Sequence[ClaimResult], mode: Mode = TIP) -> ClaimResult:
    """Claim 4: claims 1-3 hold in every variant, and FMI 2.0 and 3.0 give the same runs."""
    checks = [_check(f"claim {r.claim} ({r.variant})", "pass" if r.passed else "FAIL", "pass", r.passed)
              for r in per_variant]
    for ideal in (False, True):
        for sc in SCENARIOS:
            for c in (("mfi", "efp") if sc != "fig7" else ("mfi",)):
                a = cache.outcome(RunKey(sc, c, 2, ideal, mode=mode)).result.rec
                b = cache.outcome(RunKey(sc, c, 3, ideal, mode=mode)).result.rec
                same_n = a.n == b.n
                dev = float(np.max(np.abs(a.x_tip - b.x_tip))) if same_n and a.n else None
                checks.append(_check(f"{sc} {c.upper()} {'ideal' if ideal else 'default'}: "
                                     "max |x_tip(FMI 2.0) - x_tip(FMI 3.0)| [m]", dev,
                                     "same samples, <= 1e-12", same_n and dev is not None and dev <= 1e-12))
    return ClaimResult("4", "all", "claims 1-3 with default and ideal actuators, through FMI 2.0 and FMI 3.0",
                       [], checks, mode)


def _what_goes_wrong(with_t: Mapping[str, Any], without: Mapping[str, Any]) -> str:
    parts = []
    sat = without.get("actuator_saturation_s") or 0.0
    if sat > 0:
        per = without.get("actuator_saturation_per_actuator_s") or []
        names = ("base x", "base y", "f1", "f2", "f3", "pressure")
        which = [f"{names[i]} {v:.2f} s" for i, v in enumerate(per) if v > 0]
        parts.append(f"set-points outside their range for {sat:.2f} s ({', '.join(which)})")
    if without.get("goals_reached") != with_t.get("goals_reached"):
        parts.append(f"goals reached {without.get('goals_reached')}/{without.get('goals_total')} "
                     f"instead of {with_t.get('goals_reached')}/{with_t.get('goals_total')}")
    if without.get("collision") and not with_t.get("collision"):
        parts.append("a collision")
    return "; ".join(parts) if parts else "nothing: same goals, no saturation"


def claim_null_space(cache: RunCache, fmi: int = 2, ideal: bool = False, mode: Mode = TIP) -> ClaimResult:
    """Claim 5: the null-space targets keep every set-point in range; lambda = 0 shows what goes wrong."""
    runs, checks = [], []
    bad_without = []
    for sc in SCENARIOS:
        kw, k0 = RunKey(sc, "mfi", fmi, ideal, mode=mode), RunKey(sc, "mfi", fmi, ideal, 0.0, mode)
        ow, o0 = cache.outcome(kw), cache.outcome(k0)
        mw, m0 = ow.metrics, o0.metrics
        runs += [run_summary(kw, ow), run_summary(k0, o0)]
        sat = mw.get("actuator_saturation_s")
        checks.append(_check(f"{sc} MFI: actuator saturation with the targets [s]", sat, "0", sat == 0))
        checks.append(_check(f"{sc} MFI: length band with the targets [m]",
                             [mw.get("length_min_m"), mw.get("length_max_m")], "reported", True))
        wrong = _what_goes_wrong(mw, m0)
        checks.append(_check(f"{sc} MFI, lambda = 0: what goes wrong", wrong, "reported", True))
        if (m0.get("actuator_saturation_s") or 0) > 0 or m0.get("goals_reached") != m0.get("goals_total"):
            bad_without.append(sc)
    checks.append(_check("scenarios where lambda = 0 saturates or misses a goal", bad_without, "at least one",
                         bool(bad_without)))
    return ClaimResult("5", variant_label(fmi, ideal),
                       "null-space targets: no set-point outside its range, length within a band; "
                       "lambda = 0 shows what goes wrong", runs, checks, mode)


def evaluate_claims(cache: RunCache | None = None, progress: bool = True,
                    fmu_paths: Mapping[int, str | Path] | None = None, mode: Mode = TIP) -> list[ClaimResult]:
    """Run the matrix and evaluate every claim: 1-3 and 5 per variant, then 4 (all in ``mode``).

    Returns
    -------
    list of ClaimResult
        Claims 1, 2, 3 for each of :data:`VARIANTS`, then claim 4, then claim 5
        for each variant.
    """
    cache = cache or RunCache(fmu_paths)
    cache.run_all(matrix_keys(mode), progress=progress)
    per: list[ClaimResult] = []
    for fmi, ideal in VARIANTS:
        per += [claim_fig5(cache, fmi, ideal, mode), claim_fig6(cache, fmi, ideal, mode),
                claim_fig7(cache, fmi, ideal, mode)]
    per.sort(key=lambda r: r.claim)
    c4 = claim_cross_product(cache, per, mode)
    c5 = [claim_null_space(cache, fmi, ideal, mode) for fmi, ideal in VARIANTS]
    return [*per, c4, *c5]
