"""Closed-loop co-simulation speed: steps per second for a scenario (default fig7, MFI) on one core.

Run on demand (not a test)::

    python benchmarks/bench_closed_loop.py [--scenario fig7] [--fmi 2] [--repeat 5] [--avoidance tip|body]
                                           [--fmu PATH]

What it measures, each repeated ``--repeat`` times in this one process pinned to
one CPU (``os.sched_setaffinity``, where available):

1. **closed loop** — :func:`softarm_fmu.sim.run.execute`: FMU instantiation,
   initialisation, the loop (``Controller.step`` on the outputs read; write ``q_cmd``,
   ``doStep`` and read ``q``, ``x_tip``, ``J``, ``kappa``, ``length``, ``body`` in one
   call, :mod:`softarm_fmu.fmi.exchange`, whose kernel status is printed; record) and
   termination.  ``steps / wall_time_s``, where ``wall_time_s`` runs
   from instantiation to termination (metrics and pictures are not included).
2. **FMU and master only** — the same loop with a controller that returns a
   constant set-point: the cost of the FMI calls, the numpy views and the recording.
3. **controller only** — ``Controller.step`` replayed on the inputs recorded in (1),
   without the FMU.
4. **engine c** — (1) with the controller FMU SoftArmNav in place of the Python
   controller (``softarm bench --engine c``: :func:`softarm_fmu.studies.bench.nav_factory`
   under the same master), and whether its recording equals (1)'s; ``--no-engine-c`` skips it
   and 5.
5. **engine c, compiled loop** — (4) with both FMUs stepped from C
   (:func:`softarm_fmu.sim.pair.compiled_loop`: ``softarm bench --engine c``), the same
   recording as (4) bit for bit.

``--avoidance body`` measures whole-body avoidance (docs/body_avoidance.md): the loop
then also reads ``phi``, ``length`` and ``J_body`` from the plant.  The load average
before and after is printed: the machine may be shared; and so is the machine's speed
before and after (the best of 3 pure Python loops of 10 million additions), because a
shared virtual machine's speed drifts without any load of its own.

Targets: at least 5,000 closed-loop steps/s (100 x real time at dt = 0.02 s) in either mode, and
at least 20,000 in tip mode on fig7, on one core of a quiet machine (the studies' target: a
bench of thousands of scenes at the speed of its loop).
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import time

import numpy as np

from softarm_fmu.sim.cosim import ControllerBase


def _python_speed() -> float:
    """Seconds a pure Python loop of 10 million additions takes now (the best of 3): the
    machine's speed at the moment, to compare runs on a machine whose speed drifts."""
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        s = 0
        for i in range(10_000_000):
            s += i
        best = min(best, time.perf_counter() - t0)
    return best


def _pin_one_core() -> str:
    if hasattr(os, "sched_setaffinity"):
        cpu = sorted(os.sched_getaffinity(0))[0]
        os.sched_setaffinity(0, {cpu})
        return f"pinned to CPU {cpu}"
    return "not pinned (no sched_setaffinity)"


class _Constant(ControllerBase):
    """Controller stand-in returning the start configuration every step."""

    def __init__(self) -> None:
        self.goals_reached_at = [None]
        self.done = False

    def reset(self, q0: np.ndarray, x_tip0: np.ndarray) -> None:
        self.u = np.array(q0, dtype=float)

    def step(self, q: np.ndarray, x_tip: np.ndarray, J: np.ndarray, kappa: float) -> np.ndarray:
        return self.u


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="fig7")
    ap.add_argument("--controller", default="mfi", choices=["mfi", "efp"])
    ap.add_argument("--fmi", type=int, default=2, choices=[2, 3])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--avoidance", default="tip", choices=["tip", "body"])
    ap.add_argument("--fmu", default=None, help="this plant FMU instead of the built one")
    ap.add_argument("--nav-fmu", default=None, help="this SoftArmNav FMU instead of the built one")
    ap.add_argument("--no-engine-c", action="store_true", help="skip 4. (the controller FMU in the loop)")
    args = ap.parse_args(argv)

    from softarm_fmu.fmu.build import build_fmu
    from softarm_fmu.sim.cosim import simulate
    from softarm_fmu.fmi import load_fmu
    from softarm_fmu.controller.gains import Gains
    from softarm_fmu.sim.run import _default_controller_factory, execute
    from softarm_fmu.world.scenario import load_scenario

    pin = _pin_one_core()
    load0 = os.getloadavg() if hasattr(os, "getloadavg") else None
    fmu = load_fmu(args.fmu or build_fmu(args.fmi))
    av = args.avoidance
    sc = load_scenario(args.scenario)
    print(f"closed-loop benchmark: scenario {sc.name}, controller {args.controller}, {av} avoidance, "
          f"FMI {fmu.fmi_version}.0 "
          f"({fmu.path.name}), {args.repeat} repeats, {pin}")
    if load0 is not None:
        print(f"load average before: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} on {os.cpu_count()} CPUs")
    print(f"python {platform.python_version()} on {platform.machine()}, {platform.processor() or platform.system()}")
    print(f"machine speed: 10 million Python additions in {_python_speed():.2f} s (before)")
    from softarm_fmu.fmi import exchange

    print(f"set/doStep/get per step: {'one call, compiled kernel' if exchange.library() else 'three Python calls'} "
          f"({exchange.status()})")

    rates, outcome = [], None
    for _ in range(args.repeat):
        outcome = execute(sc, args.controller, fmu=fmu, avoidance=av)
        rates.append(outcome.result.steps / outcome.result.wall_time_s)
    m = outcome.metrics
    print(f"1. closed loop: {outcome.result.steps} steps ({outcome.result.sim_time_s:.2f} s simulated, "
          f"goals {m['goals_reached']}/{m['goals_total']}) -> median {statistics.median(rates):,.0f} steps/s, "
          f"best {max(rates):,.0f} steps/s ({statistics.median(rates) * Gains().dt:.0f} x real time)")

    n = outcome.result.steps
    fr = []
    for _ in range(args.repeat):
        r = simulate(fmu, sc.q_start, n * Gains().dt, Gains().dt, lambda p: _Constant(), stop_when_done=False)
        fr.append(r.steps / r.wall_time_s)
    print(f"2. FMU + master only (constant set-point): median {statistics.median(fr):,.0f} steps/s")

    rec = outcome.result.rec
    make = _default_controller_factory(args.controller, Gains(), sc, av)
    cr = []
    for _ in range(args.repeat):
        ctrl = make(outcome.result.plant)
        ctrl.reset(rec.q[0].copy(), rec.x_tip[0].copy())
        ins = [rec.channels[name] for name in ctrl.inputs]
        t0 = time.perf_counter()
        for k in range(n):
            ctrl.step(*[a[k] for a in ins])
        cr.append(n / (time.perf_counter() - t0))
    print(f"3. controller only (replayed inputs): median {statistics.median(cr):,.0f} steps/s")
    per_step = 1e6 / statistics.median(rates)
    print(f"per closed-loop step: {per_step:.1f} us = FMU + master {1e6 / statistics.median(fr):.1f} us "
          f"+ controller {1e6 / statistics.median(cr):.1f} us (+ interaction)")
    if not args.no_engine_c:
        from softarm_fmu.fmu.nav_build import build_nav_fmu
        from softarm_fmu.studies.bench import check_engine, nav_factory

        check_engine("c", (av,))
        nav = load_fmu(args.nav_fmu or build_nav_fmu(fmu.fmi_version))
        from softarm_fmu.sim.pair import compiled_loop

        for label, loop in (("4. engine c (SoftArmNav in the loop, the master's Python loop)", None),
                            ("5. engine c, both FMUs stepped from C (sim.pair.compiled_loop)", compiled_loop)):
            er, same = [], True
            for _ in range(args.repeat):
                make, made = nav_factory(nav, (), sc, args.controller, av)
                try:
                    oc = execute(sc, args.controller, fmu=fmu, avoidance=av, make_controller=make, loop=loop)
                finally:
                    for c in made:
                        c.close()
                er.append(oc.result.steps / oc.result.wall_time_s)
                same &= bool(np.array_equal(oc.result.rec.x_tip, rec.x_tip, equal_nan=True)
                              and np.array_equal(oc.result.rec.q_cmd, rec.q_cmd, equal_nan=True))
            print(f"{label}: median {statistics.median(er):,.0f} steps/s "
                  f"({statistics.median(er) / statistics.median(rates):.2f} x the Python controller's); "
                  f"recording {'identical to' if same else 'DIFFERENT from'} 1.")
    target = 20_000 if (av == "tip" and args.scenario == "fig7") else 5_000
    ok = statistics.median(rates) >= target
    print(f"target >= {target:,} steps/s ({'tip mode, fig7' if target == 20_000 else 'either mode'}): "
          f"{'met' if ok else 'NOT met'}")
    print(f"machine speed: 10 million Python additions in {_python_speed():.2f} s (after)")
    if load0 is not None:
        l1 = os.getloadavg()
        print(f"load average after: {l1[0]:.2f} {l1[1]:.2f} {l1[2]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
