"""Steps per second of fig7 (MFI, FMI 2.0, default actuators) through every engine, side by side.

    python benchmarks/bench_systems_engines.py [--repeat 3]

Engines: the Python master with the Python controller (sim.cosim via sim.run.execute), the
Python master with SoftArmNav (sim.system.nav_loop), libcosim running the SSP archive, the
container FMU stepped by fmpy (simulate_fmu), and the container FMU as one libcosim slave.  Every engine runs the full scenario
duration (no early stop), so each does the same number of steps; each figure is the best
of ``--repeat`` runs of the stepping alone (wall time from instantiation to termination
for our masters, the stepping loop for libcosim, simulate_fmu for the container).  The
machine's load average is printed with the numbers (a shared machine).
"""
from __future__ import annotations

import argparse
import os
import platform
import tempfile
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="fig7")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    from softarm_fmu.sim.container import build_container, run_container, run_container_libcosim
    from softarm_fmu.sim.run import execute
    from softarm_fmu.sim.ssp import run_libcosim, write_ssp
    from softarm_fmu.sim.system import nav_loop, simulate_system

    tmp = Path(tempfile.mkdtemp(prefix="bench-engines-"))
    system, sc, gains = nav_loop(args.scenario, "mfi", 2, stop_when_done=False)
    ssp = write_ssp(system, sc, tmp / "s.ssp")
    cont = build_container(system, tmp / "c.fmu")
    n = int(round(sc.duration / gains.dt))

    def python_master_python_ctrl() -> float:
        r = execute(args.scenario, "mfi", fmi=2, stop_when_done=False).result
        return r.steps / r.wall_time_s

    def python_master_softarmnav() -> float:
        r = simulate_system(system)
        return r.steps / r.wall_time_s

    def libcosim() -> float:
        r = run_libcosim(ssp)
        return r["steps"] / r["wall_time_s"]

    def container() -> float:
        r = run_container(cont, float(sc.duration), float(gains.dt))
        return r["steps"] / r["wall_time_s"]

    def container_libcosim() -> float:
        r = run_container_libcosim(cont, float(sc.duration), float(gains.dt))
        return r["steps"] / r["wall_time_s"]

    engines = [("Python master + Python controller", python_master_python_ctrl),
               ("Python master + SoftArmNav FMU", python_master_softarmnav),
               ("libcosim, SSP (SoftArmNav + SoftArm)", libcosim),
               ("container FMU stepped by fmpy", container),
               ("container FMU as one libcosim slave", container_libcosim)]
    load0 = os.getloadavg()
    rows = []
    for name, fn in engines:
        best = max(fn() for _ in range(args.repeat))
        rows.append((name, best))
    load1 = os.getloadavg()
    print(f"{args.scenario}: {n} steps of {gains.dt} s, best of {args.repeat}; {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs; load average before {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}, "
          f"after {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    print("| engine | steps/s |")
    print("| --- | --- |")
    for name, v in rows:
        print(f"| {name} | {v:,.0f} |")


if __name__ == "__main__":
    main()
