"""Where a ``softarm bench`` run's time goes, per engine: the co-simulation loop and each cost outside it.

Run on demand (not a test)::

    python benchmarks/bench_run_costs.py [--seeds 300] [--env paper] [--avoidance tip]
                                         [--engines python,c] [--json out.json]

For each engine (``python``: the Python controller; ``c``: the controller FMU SoftArmNav,
``softarm bench --engine c``) the bench's runs of ``--seeds`` seeds (both controllers and the
obstacle-free reference) run one after the other in this process, as a serial bench runs them
(:func:`softarm_fmu.studies.bench.run_one`, environment cache emptied first), after a warm-up
of two seeds.  Each part is timed by a wrapper around the function that does it, so the parts
are the functions' own wall times:

* **co-simulation** -- the run's ``wall_time_s`` (instantiation to termination, what
  ``bench_bench.py`` calls the loop and its "alone" figure counts); for the C engine split
  into the compiled stepping (``PairLoop.run``, both FMUs stepped from C) and the set-up
  around it in Python (instantiating both FMUs, parameters, readers and writers, recording);
* outside it: **environment generation** (``bench._environment``; once per seed, shared by
  its runs), the **tube kernel** (``metrics.tube_contact``), the **other metrics**
  (``compute_metrics`` without the tube kernel), the **per-obstacle distances**
  (``obstacle_clearances``, or ``distance_kernel.recording_distances`` where the compiled kernel
  computes them with their minima in one call), the **collision details** and the **final speed**; the
  **rest** is the run's time not in any of them (row building, scenario and result objects).

Printed first: whether each compiled kernel of the metrics and the environments is loaded (or why
not: then numpy or Python computes the same values, slower).  Printed per engine: milliseconds per run for each part, and the fraction of the run outside
the co-simulation, ``1 - wall_time_s / run time`` (``bench_bench.py``'s "outside loop" of a
serial bench).  The wrappers add about a microsecond per call.
"""
from __future__ import annotations

import argparse
import collections
import json
import os
import time
from typing import Any, Callable


def _wrap(owner: Any, name: str, label: str, acc: collections.Counter) -> Callable[[], None]:
    """Time every call of ``owner.name`` into ``acc[label]``; returns the undo."""
    f = getattr(owner, name)

    def timed(*a: Any, **k: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            acc[label] += time.perf_counter() - t0

    setattr(owner, name, timed)
    return lambda: setattr(owner, name, f)


def measure(engine: str, seeds: range, env: str, avoidance: str, fmu: str, nav: str | None) -> dict:
    from softarm_fmu.evaluation import metrics
    from softarm_fmu.fmi import exchange
    from softarm_fmu.sim import run as simrun
    from softarm_fmu.studies import bench
    from softarm_fmu.world import distance_kernel

    bench._init_worker(fmu, [], nav)
    ctrls = [*bench.CONTROLLERS, bench.REFERENCE]

    def tasks(ss: range) -> list[tuple]:
        return [(s, c, None, env, "tip" if c == bench.REFERENCE else avoidance, engine) for s in ss for c in ctrls]

    for t in tasks(range(seeds.start, seeds.start + 2)):  # warm-up: caches, first calls
        bench.run_one(t)
    bench._environment_cached.cache_clear()
    acc: collections.Counter = collections.Counter()
    undo = [_wrap(bench, "_environment", "environment generation", acc),
            _wrap(bench, "collision_details", "collision details", acc),
            _wrap(bench, "final_speed", "final speed", acc),
            _wrap(metrics, "tube_contact", "tube kernel", acc),
            _wrap(simrun, "compute_metrics", "metrics (all)", acc),
            _wrap(simrun, "obstacle_clearances", "per-obstacle distances", acc),
            _wrap(distance_kernel, "recording_distances", "per-obstacle distances", acc),
            _wrap(exchange.PairLoop, "run", "compiled stepping", acc)]
    try:
        t0 = time.perf_counter()
        rows = [bench.run_one(t) for t in tasks(seeds)]
        wall = time.perf_counter() - t0
    finally:
        for u in reversed(undo):
            u()
    n = len(rows)
    loop = sum(float(r.get("wall_time_s") or 0.0) for r in rows)
    ms = {k: v / n * 1e3 for k, v in acc.items()}
    parts = {"co-simulation (wall_time_s)": loop / n * 1e3}
    if engine == "c":
        parts["  compiled stepping"] = ms.get("compiled stepping", 0.0)
        parts["  set-up around it"] = parts["co-simulation (wall_time_s)"] - parts["  compiled stepping"]
    outside = {"environment generation": ms.get("environment generation", 0.0),
               "tube kernel": ms.get("tube kernel", 0.0),
               "other metrics": ms.get("metrics (all)", 0.0) - ms.get("tube kernel", 0.0),
               "per-obstacle distances": ms.get("per-obstacle distances", 0.0),
               "collision details": ms.get("collision details", 0.0),
               "final speed": ms.get("final speed", 0.0)}
    outside["rest"] = (wall - loop) / n * 1e3 - sum(outside.values())
    return {"engine": engine, "runs": n, "steps": int(sum(int(r.get("steps") or 0) for r in rows)),
            "run_ms": wall / n * 1e3, "loop": parts, "outside": outside,
            "outside_ms": (wall - loop) / n * 1e3, "outside_fraction": 1.0 - loop / wall,
            "load": os.getloadavg()[0] if hasattr(os, "getloadavg") else None}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=300)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--env", default="paper")
    ap.add_argument("--avoidance", default="tip", choices=["tip", "body"])
    ap.add_argument("--engines", default="python,c")
    ap.add_argument("--fmi", type=int, default=2, choices=[2, 3])
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    from softarm_fmu.fmu.build import build_fmu
    from softarm_fmu.fmu.nav_build import build_nav_fmu

    fmu = str(build_fmu(args.fmi))
    engines = [e.strip() for e in args.engines.split(",") if e.strip()]
    nav = str(build_nav_fmu(args.fmi)) if "c" in engines else None
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    print(f"run costs: {args.seeds} seeds of {args.env} ({args.avoidance} avoidance) x 3 runs, serial, FMI {args.fmi}.0")
    from softarm_fmu.evaluation import env_kernel, metrics_kernel
    from softarm_fmu.world import distance_kernel, tube_kernel

    kernels = {"environments": env_kernel, "tube": tube_kernel, "distances": distance_kernel,
               "trajectory metrics": metrics_kernel}
    for label, mod in kernels.items():  # compiled or numpy: what the numbers below measured
        print(f"  kernel {label}: {mod.status()}")
    out = []
    for e in engines:
        m = measure(e, seeds, args.env, args.avoidance, fmu, nav)
        out.append(m)
        print(f"\nengine {e}: {m['runs']} runs, {m['steps'] / m['runs']:.0f} steps a run, {m['run_ms']:.3f} ms a run "
              f"(load {m['load']:.2f})")
        for k, v in m["loop"].items():
            print(f"  {k:34s} {v:7.3f} ms")
        print(f"  outside the co-simulation          {m['outside_ms']:7.3f} ms = {m['outside_fraction']:.1%} of the run")
        for k, v in m["outside"].items():
            print(f"    {k:32s} {v:7.3f} ms")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
