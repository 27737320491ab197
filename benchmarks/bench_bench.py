"""``softarm bench`` throughput: serial vs a spawned pool vs Dask, per engine, against the closed loop run alone.

Run on demand (not a test)::

    python benchmarks/bench_bench.py [--seeds 1000] [--workers 2] [--alone 20] [--env paper]
                                     [--avoidance tip] [--engines python,c] [--json out.json]

Measured in one run, side by side, for each engine (``python``: the Python controller;
``c``: the controller FMU SoftArmNav in its place, ``softarm bench --engine c``):

1. **closed loop alone** -- ``--alone`` of the bench's seeds, spread evenly over them (both
   controllers and the obstacle-free reference, as ``softarm bench`` runs them), each run in
   this process by :func:`softarm_fmu.studies.bench.run_one` after its environment was
   generated: the closed-loop steps/s of the co-simulation itself (``steps / wall_time_s``,
   instantiation to termination) and the whole run's time (co-simulation, metrics, collision
   details); the median of 3 passes over them at the start, and 2 passes again after each
   executor.  An executor's ``alone`` column is the mean of the measurements right before and
   right after it, so that the ratio compares the two in the same state of a shared machine
   whose speed drifts over minutes;
2. **bench** -- :func:`softarm_fmu.studies.bench.run_bench` over ``--seeds`` seeds (3 runs each,
   environment cache emptied first, so generation is counted) serially, in a pool of
   ``--workers`` spawned processes, and on a Dask LocalCluster of ``--workers`` processes
   (python engine only; cluster start-up included in the wall time, and reported apart):
   wall time, runs/s, steps/s *per worker* (all steps / wall / workers) next to the alone
   figure of the same engine, the speed of the bench's own loops against it ("its loop":
   ``sum(steps) / sum(wall_time_s of the rows)`` over the alone figure -- below 100 % where
   the workers slow each other down on a shared machine), and the **fraction of the time
   outside the co-simulation loop**, ``1 - sum(wall_time_s of the rows) / (wall x workers)``
   (environment generation, metrics, collision details, result handling, pool start-up).
   "vs alone" is close to "its loop" times one minus "outside loop".

The rows of every executor and engine are compared with the first's (all columns but the
timings; tip mode: the C controller repeats the Python arithmetic, so they are equal).
The machine may be shared: the 1-minute load average is printed before and after each
measurement (``os.getloadavg``), and the CPUs this process may use.  With
``--extrapolate-to N`` the wall times are also scaled linearly to N seeds (stated as such).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time


def _load() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def _cpus() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=1000, help="bench seeds per executor (default 1000)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--alone", type=int, default=60, help="seeds whose runs are timed alone (default 60)")
    ap.add_argument("--fmi", type=int, default=2, choices=[2, 3])
    ap.add_argument("--executors", default="serial,pool,dask", help="comma list of serial, pool, dask")
    ap.add_argument("--engines", default="python,c", help="comma list of python, c (default both)")
    ap.add_argument("--env", default="paper", help="environment distribution (default paper)")
    ap.add_argument("--avoidance", default="tip", choices=["tip", "body"], help="avoidance mode (default tip)")
    ap.add_argument("--first-seed", type=int, default=0, help="seeds first-seed .. first-seed + seeds - 1")
    ap.add_argument("--extrapolate-to", type=int, default=None, metavar="N",
                    help="also print the wall times scaled linearly to N seeds")
    ap.add_argument("--fmu", default=None, help="this plant FMU instead of the built one")
    ap.add_argument("--nav-fmu", default=None, help="this SoftArmNav FMU instead of the built one")
    ap.add_argument("--json", default=None, help="write the numbers to this file")
    args = ap.parse_args(argv)

    from softarm_fmu.fmu.build import build_fmu
    from softarm_fmu.studies import bench

    fmu = args.fmu or build_fmu(args.fmi)
    engines = [e.strip() for e in args.engines.split(",") if e.strip()]
    nav = None
    if "c" in engines:
        from softarm_fmu.fmu.nav_build import build_nav_fmu

        bench.check_engine("c", (args.avoidance,))
        nav = args.nav_fmu or build_nav_fmu(args.fmi)
    ctrls = [*bench.CONTROLLERS, bench.REFERENCE]
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    print(f"bench throughput: {args.seeds} seeds ({seeds.start}-{seeds.stop - 1}, {args.env}, {args.avoidance} "
          f"avoidance) x {len(ctrls)} runs, workers {args.workers}, FMI {args.fmi}.0, engines {', '.join(engines)}; "
          f"python {platform.python_version()}, {os.cpu_count()} CPUs ({_cpus()} usable)")
    out: dict = {"seeds": args.seeds, "first_seed": args.first_seed, "env": args.env, "avoidance": args.avoidance,
                 "workers": args.workers, "cpus": os.cpu_count(), "fmi": args.fmi, "alone": {}, "bench": {}}
    volatile = {"wall_time_s", "steps_per_s"}
    ref_rows = None

    def _compare(label: str, rows: list) -> bool:
        nonlocal ref_rows
        stable = [{k: v for k, v in r.items() if k not in volatile} for r in rows]
        if ref_rows is None:
            ref_rows = stable
        same = stable == ref_rows
        if not same:
            n_diff = sum(a != b for a, b in zip(stable, ref_rows)) + abs(len(stable) - len(ref_rows))
            print(f"  !! {label}: {n_diff} rows differ from the first measurement's")
        return same

    def measure_alone(engine: str, alone_seeds: list[int], passes: int = 3) -> dict:
        """The same scenes' runs one after the other in this process, ``passes`` times: the
        median pass's closed-loop steps/s (a first, cold pass runs up to 15 % slower)."""
        l0 = _load()
        t0 = time.perf_counter()
        results = []
        for _ in range(passes):
            alone = []
            for s in alone_seeds:
                for c in ctrls:
                    t1 = time.perf_counter()
                    mode = "tip" if c == bench.REFERENCE else args.avoidance
                    r = bench.run_one((s, c, None, args.env, mode, engine))
                    alone.append((int(r.get("steps") or 0), float(r.get("wall_time_s") or 0.0),
                                  time.perf_counter() - t1))
            steps = sum(a[0] for a in alone)
            loop = sum(a[1] for a in alone)
            per_run = sum(a[2] for a in alone)
            results.append({"runs": len(alone), "steps": steps, "closed_loop_steps_per_s": steps / loop,
                            "run_steps_per_s": steps / per_run,
                            "median_run_s": statistics.median(x[2] for x in alone)})
        a = dict(results[0])
        for k in ("closed_loop_steps_per_s", "run_steps_per_s", "median_run_s"):
            a[k] = statistics.median(d[k] for d in results)
        a.update(passes=[d["closed_loop_steps_per_s"] for d in results], wall_s=time.perf_counter() - t0,
                 load_before=l0, load_after=_load())
        return a

    def alone_now(engine: str, alone_seeds: list[int], passes: int) -> dict:
        bench._init_worker(str(fmu), [], *([] if nav is None else [str(nav)]))
        for s in alone_seeds:
            bench._environment(s, args.env)
        return measure_alone(engine, alone_seeds, passes)

    def bracket(before: dict, after: dict) -> dict:
        """The alone figure of an executor: the mean of the measurements right before and right after it."""
        a = dict(before)
        for k in ("closed_loop_steps_per_s", "run_steps_per_s"):
            a[k] = 0.5 * (before[k] + after[k])
        a["before"], a["after"] = before["closed_loop_steps_per_s"], after["closed_loop_steps_per_s"]
        return a

    for engine in engines:
        # 1. the same scenes alone, in this process (environments generated before the timing):
        # spread over the bench's seeds, and measured again right before each executor
        alone_seeds = list(seeds)[:: max(1, len(seeds) // max(1, args.alone))][: args.alone]
        bench._init_worker(str(fmu), [], *([] if nav is None else [str(nav)]))
        for s in alone_seeds:
            bench._environment(s, args.env)
        bench.run_one((alone_seeds[0], ctrls[0], 2.0, args.env, args.avoidance, engine))  # warm-up: first loads
        a = measure_alone(engine, alone_seeds)
        out["alone"][engine] = a
        print(f"\n[{engine} engine] alone ({a['runs']} runs of {len(alone_seeds)} seeds spread over "
              f"{alone_seeds[0]}-{alone_seeds[-1]}, median of 3 passes, this process; "
              f"load {a['load_before']:.2f} -> {a['load_after']:.2f}):\n"
              f"  closed loop {a['closed_loop_steps_per_s']:,.0f} steps/s; whole run (loop, metrics, "
              f"collisions) {a['run_steps_per_s']:,.0f} steps/s; median run {a['median_run_s']:.3f} s\n"
              f"  (measured again after each executor, 2 passes; an executor's 'alone' column is the mean of the "
              f"measurements right before and right after it)")

        # 2. the bench through each executor
        print(f"{'executor':<22} {'wall [s]':>9} {'start-up [s]':>12} {'runs/s':>8} {'steps/s/worker':>15} "
              f"{'alone':>8} {'vs alone loop':>13} {'its loop':>9} {'outside loop':>12} {'load before/after':>18}")
        for ex in [e.strip() for e in args.executors.split(",") if e.strip()]:
            kw: dict = {"modes": (args.avoidance,), "distribution": args.env}
            if engine != "python":
                kw.update(engine=engine, nav_fmu=nav)
            startup = 0.0
            workers = 1
            client = cluster = None
            if ex == "pool":
                kw["workers"] = workers = args.workers
            elif ex == "dask":
                import distributed

                from softarm_fmu.studies.dask_runner import _local_cluster
                from softarm_fmu.studies.executors import DaskOptions

                workers = args.workers
            elif ex != "serial":
                raise SystemExit(f"unknown executor {ex!r}")
            before = a  # measured right before: at the start, or after the executor before this one
            bench._environment_cached.cache_clear()  # the bench generates its environments
            lb = _load()
            t0 = time.perf_counter()
            if ex == "dask":
                opts = DaskOptions(workers=args.workers)
                cluster = _local_cluster(opts)
                client = distributed.Client(cluster)
                startup = time.perf_counter() - t0
                kw["dask"] = DaskOptions(workers=args.workers, client=client)
            rows = bench.run_bench(seeds, fmu, progress=False, reference=True, **kw)
            wall = time.perf_counter() - t0
            if client is not None:
                client.close()
                cluster.close()
            la = _load()
            a = alone_now(engine, alone_seeds, 2)  # right after this executor (and before the next)
            al = bracket(before, a)
            st = sum(int(r.get("steps") or 0) for r in rows)
            loop_s = sum(float(r.get("wall_time_s") or 0.0) for r in rows)
            errors = sum(bool(r.get("error")) for r in rows)
            d = {"engine": engine, "executor": ex, "wall_s": wall, "startup_s": startup, "runs": len(rows),
                 "steps": st, "runs_per_s": len(rows) / wall, "steps_per_s_per_worker": st / wall / workers,
                 "alone_steps_per_s": al["closed_loop_steps_per_s"],
                 "vs_alone_loop": st / wall / workers / al["closed_loop_steps_per_s"],
                 "loop_s": loop_s, "outside_loop_fraction": 1.0 - loop_s / (wall * workers),
                 "loop_vs_alone": (st / loop_s / al["closed_loop_steps_per_s"]) if loop_s > 0 else float("nan"),
                 "alone_before": al["before"], "alone_after": al["after"],
                 "workers": workers, "errors": errors, "load_before": lb, "load_after": la}
            if args.extrapolate_to:
                d["extrapolated_wall_s"] = (wall - startup) * args.extrapolate_to / args.seeds + startup
            out["bench"][f"{engine}/{ex}"] = d
            label = {"serial": "serial", "pool": f"pool, {workers} processes",
                     "dask": f"dask LocalCluster({workers})"}[ex]
            print(f"{label:<22} {wall:9.2f} {startup:12.1f} {d['runs_per_s']:8.2f} "
                  f"{d['steps_per_s_per_worker']:15,.0f} {al['closed_loop_steps_per_s']:8,.0f} "
                  f"{d['vs_alone_loop']:12.0%} {d['loop_vs_alone']:9.0%} "
                  f"{d['outside_loop_fraction']:12.1%} {lb:8.2f} / {la:<8.2f}"
                  + (f"  ({errors} errors)" if errors else ""))
            d["rows_equal_first"] = _compare(f"{engine}/{label}", rows)
    if args.extrapolate_to:
        print(f"\nextrapolated linearly to {args.extrapolate_to} seeds (measured {args.seeds}; start-up counted once):")
        for ex, d in out["bench"].items():
            print(f"  {ex:<14} {d['extrapolated_wall_s']:8.0f} s")
    print(f"\nrows equal across every executor and engine: "
          f"{all(d['rows_equal_first'] for d in out['bench'].values())}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
