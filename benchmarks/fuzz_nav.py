"""Seeded random-input fuzzer of the controller FMU SoftArmNav (FMI 2.0 and 3.0, tip and body mode).

Each trial instantiates SoftArmNav for a small scene (one goal, one sphere near the arm),
initialises it and makes 1..8 control steps whose plant inputs (``q``, ``x_tip``, ``J``,
``kappa``; body mode also ``phi``, ``length``, ``J_body``) are drawn at random: ordinary
values, and with probability 0.3 per input values scaled by up to 1e300 (finite: the glue
refuses NaN / Inf at set time).  The properties checked:

* no crash and no hang (a batch runs in a subprocess with a timeout when asked to);
* a step that returns OK has finite outputs (``q_cmd``, ``xdot``, ``r_o``; body mode
  ``body_point`` / ``body_s`` finite or NaN together, NaN meaning "no body reading acted");
* a step that fails names the output that was not finite, and the error is sticky: the
  next ``doStep`` is refused ("Illegal call sequence").

Run on demand::

    python benchmarks/fuzz_nav.py --fmu build/fmu/SoftArmNav-fmi2.fmu --trials 20000 [--seed 1]

``tests/test_nav_fmu_robust.py`` runs a bounded slice, also on a build with
``-fsanitize=address,undefined``.  ``run_batch`` is what one subprocess runs.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

OUTPUTS = ("q_cmd", "xdot", "r_o")


def _draw(rng: np.random.Generator, n: int, typical: float) -> np.ndarray:
    x = rng.normal(size=n) * typical
    if rng.random() < 0.3:
        x = x * 10.0 ** rng.uniform(-3.0, 300.0) / typical
    return x


def run_batch(fmu: str, seed: int, trials: int, mode: str = "tip") -> dict[str, Any]:
    """``trials`` random trials on ``fmu`` in ``mode``; counts, and the first violation if any."""
    from softarm_fmu.controller.core import PlantInfo
    from softarm_fmu.controller.gains import Gains
    from softarm_fmu.errors import FMUError
    from softarm_fmu.fmi import load_fmu
    from softarm_fmu.sim.pair import _open_nav, nav_parameters
    from softarm_fmu.world.obstacles import Sphere
    from softarm_fmu.world.scenario import Goal

    f = load_fmu(fmu)
    params = nav_parameters(Gains(), PlantInfo(), [Goal([0.1, 0.0, 0.1])], [Sphere([0.05, 0.0, 0.1], 0.02)],
                            (0.0, 0.0, 0.5, 0.5, 0.5, 1.2e5), avoidance=mode)
    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {"seed": seed, "mode": mode, "trials": 0, "steps_ok": 0, "errors": 0, "violations": []}
    for trial in range(trials):
        inst, _ = _open_nav(f, params, f"fuzz{trial}", 0.0)
        try:
            for k in range(int(rng.integers(1, 9))):
                inst.set_float64("q", _draw(rng, 6, 1.0))
                inst.set_float64("x_tip", _draw(rng, 3, 0.1))
                inst.set_float64("J", _draw(rng, 18, 0.1))
                inst.set_float64("kappa", _draw(rng, 1, 5.0))
                if mode == "body":
                    inst.set_float64("phi", _draw(rng, 1, 2.0))
                    inst.set_float64("length", np.abs(_draw(rng, 1, 0.2)))
                    inst.set_float64("J_body", _draw(rng, 11 * 18, 0.1))
                try:
                    inst.do_step(k * 0.02, 0.02)
                except FMUError as exc:
                    out["errors"] += 1
                    if "is not finite" not in str(exc):
                        out["violations"].append(f"trial {trial} step {k}: unexpected error: {exc}")
                    try:
                        inst.do_step((k + 1) * 0.02, 0.02)
                        out["violations"].append(f"trial {trial} step {k}: the error was not sticky")
                    except FMUError as again:
                        if "Illegal call sequence" not in str(again):
                            out["violations"].append(f"trial {trial}: after an error: {again}")
                    break
                out["steps_ok"] += 1
                for name in OUTPUTS:
                    v = inst.get_float64(name)
                    if not np.all(np.isfinite(v)):
                        out["violations"].append(f"trial {trial} step {k}: OK with {name} = {v.tolist()}")
                if mode == "body":
                    bp, bs = inst.get_float64("body_point").reshape(-1), inst.get_float64("body_s").reshape(-1)
                    if np.isnan(bs[0]) != bool(np.all(np.isnan(bp))) or np.isinf(np.r_[bp, bs]).any():
                        out["violations"].append(f"trial {trial} step {k}: body_point {bp} / body_s {bs}")
        finally:
            inst.free()
        out["trials"] += 1
    return out


def run_subprocess(fmu: str, seed: int, trials: int, mode: str, timeout: float = 300.0,
                   env: dict | None = None) -> dict[str, Any]:
    """:func:`run_batch` in its own interpreter: a crash or a hang is a result with ``error``."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--fmu", fmu, "--seed", str(seed),
           "--trials", str(trials), "--mode", mode, "--json"]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        return {"seed": seed, "mode": mode, "error": f"hang: no result within {timeout} s"}
    if p.returncode != 0:
        return {"seed": seed, "mode": mode, "error": f"exit {p.returncode}", "stderr": p.stderr[-4000:]}
    res = json.loads(p.stdout.strip().splitlines()[-1])
    if "ERROR: AddressSanitizer" in p.stderr or "runtime error:" in p.stderr:
        res["error"] = "sanitizer report"
        res["stderr"] = p.stderr[-4000:]
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmu", required=True)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--trials", type=int, default=2000)
    ap.add_argument("--mode", choices=["tip", "body", "both"], default="both")
    ap.add_argument("--json", action="store_true", help="one JSON line (what run_subprocess reads)")
    a = ap.parse_args(argv)
    modes = ["tip", "body"] if a.mode == "both" else [a.mode]
    results = [run_batch(a.fmu, a.seed, a.trials, m) for m in modes]
    if a.json:
        print(json.dumps(results[0] if len(results) == 1 else results))
    else:
        for r in results:
            print(f"{r['mode']}: {r['trials']} trials, {r['steps_ok']} steps OK, {r['errors']} errors, "
                  f"{len(r['violations'])} violations")
            for v in r["violations"][:20]:
                print("  ", v)
    return 1 if any(r["violations"] for r in results) else 0


if __name__ == "__main__":
    raise SystemExit(main())
