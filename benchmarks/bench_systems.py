"""Speed of the closed loop: the Python controller against the SoftArmNav controller FMU.

Run on demand (not a test)::

    python benchmarks/bench_systems.py [--scenario fig7] [--kind mfi] [--fmi 2] [--repeat 5]

Each configuration co-simulates the scenario (default fig7, MFI, FMI 2.0) ``--repeat``
times in this process, pinned to one CPU where possible, and reports the median
steps per second (steps / wall time from instantiation to termination):

1. **Python master + Python controller** -- :func:`softarm_fmu.sim.run.execute`
   (``cosim.simulate`` with :class:`~softarm_fmu.controller.core.Controller`);
2. **Python master + SoftArmNav** -- the same master with
   :class:`~softarm_fmu.sim.pair.NavFMUController` (per step: one SetReal of the plant
   outputs, ``doStep``, one GetReal, one GetInteger, one GetBoolean);
3. **two-FMU loop** -- :func:`softarm_fmu.sim.pair.run_pair` (plant and SoftArmNav, no
   telemetry of the master, recording of q, x_tip, q_cmd, xdot only).

It also checks that the three give the same ``x_tip`` trajectory (bit for bit).
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np

from softarm_fmu.controller.gains import Gains
from softarm_fmu.fmu.build import build_fmu
from softarm_fmu.fmu.nav_build import build_nav_fmu
from softarm_fmu.sim.pair import NavFMUController, nav_parameters, run_pair
from softarm_fmu.sim.run import execute
from softarm_fmu.world.scenario import load_scenario


def _pin_one_core() -> str:
    if hasattr(os, "sched_setaffinity"):
        cpu = sorted(os.sched_getaffinity(0))[0]
        os.sched_setaffinity(0, {cpu})
        return f"pinned to CPU {cpu}"
    return "not pinned"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="fig7")
    ap.add_argument("--kind", default="mfi", choices=("mfi", "efp"))
    ap.add_argument("--fmi", type=int, default=2, choices=(2, 3))
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    pin = _pin_one_core()
    plant, nav = build_fmu(a.fmi), build_nav_fmu(a.fmi)
    sc = load_scenario(a.scenario)

    def python_ctrl():
        o = execute(sc, a.kind, fmu=plant)
        return o.result.steps, o.result.wall_time_s, o.result.rec.x_tip

    def master_nav():
        made = []

        def factory(p):
            made.append(NavFMUController(nav, nav_parameters(Gains(), p, sc.goals, sc.obstacles, sc.q_start,
                                                             a.kind)))
            return made[-1]
        try:
            o = execute(sc, a.kind, fmu=plant, make_controller=factory)
        finally:
            for c in made:
                c.close()
        return o.result.steps, o.result.wall_time_s, o.result.rec.x_tip

    params = nav_parameters(Gains(), execute(sc, a.kind, fmu=plant).result.plant, sc.goals, sc.obstacles,
                            sc.q_start, a.kind)

    def pair():
        t0 = time.perf_counter()
        r = run_pair(plant, nav, params, sc.q_start, float(sc.duration))
        return r.steps, time.perf_counter() - t0, r.x_tip

    print(f"{a.scenario} {a.kind.upper()}, FMI {a.fmi}.0, {a.repeat} repeats, {pin}; "
          f"{platform.python_implementation()} {platform.python_version()} on {platform.machine()}")
    ref = None
    for label, fn in (("Python master + Python controller", python_ctrl),
                      ("Python master + SoftArmNav FMU", master_nav),
                      ("two-FMU loop (sim.pair.run_pair)", pair)):
        fn()  # warm-up (extraction, library load)
        rates, steps, x = [], 0, None
        for _ in range(a.repeat):
            steps, wall, x = fn()
            rates.append(steps / wall)
        same = "reference" if ref is None else ("identical x_tip" if np.array_equal(ref, x) else "x_tip DIFFERS")
        ref = x if ref is None else ref
        print(f"  {label:36s} {statistics.median(rates):9.0f} steps/s (min {min(rates):.0f}, "
              f"max {max(rates):.0f}; {steps} steps; {same})")


if __name__ == "__main__":
    main()
