"""``softarm bench`` throughput: serial vs a spawned pool vs Dask, against the closed loop run alone.

Run on demand (not a test)::

    python benchmarks/bench_bench.py [--seeds 1000] [--workers 2] [--alone 20] [--json out.json]

Measured in one run, side by side:

1. **closed loop alone** -- the first ``--alone`` seeds' scenes (both controllers and the
   obstacle-free reference, as ``softarm bench`` runs them), each run in this process by
   :func:`softarm_fmu.studies.bench.run_one`: the closed-loop steps/s of the co-simulation itself
   (``steps / wall_time_s``, instantiation to termination) and the whole run's time (scene
   generation, co-simulation, metrics, collision details);
2. **bench** -- :func:`softarm_fmu.studies.bench.run_bench` over ``--seeds`` seeds (3 runs each)
   serially, in a pool of ``--workers`` spawned processes, and on a Dask LocalCluster of
   ``--workers`` processes (cluster start-up included in the wall time, and reported apart):
   wall time, runs/s, and steps/s *per worker* (all steps / wall / workers) next to the
   alone figure.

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
    ap.add_argument("--alone", type=int, default=20, help="seeds whose runs are timed alone (default 20)")
    ap.add_argument("--fmi", type=int, default=2, choices=[2, 3])
    ap.add_argument("--executors", default="serial,pool,dask", help="comma list of serial, pool, dask")
    ap.add_argument("--extrapolate-to", type=int, default=None, metavar="N",
                    help="also print the wall times scaled linearly to N seeds")
    ap.add_argument("--json", default=None, help="write the numbers to this file")
    args = ap.parse_args(argv)

    from softarm_fmu.fmu.build import build_fmu
    from softarm_fmu.studies import bench

    fmu = build_fmu(args.fmi)
    ctrls = [*bench.CONTROLLERS, bench.REFERENCE]
    print(f"bench throughput: {args.seeds} seeds x {len(ctrls)} runs, workers {args.workers}, FMI {args.fmi}.0; "
          f"python {platform.python_version()}, {os.cpu_count()} CPUs ({_cpus()} usable)")
    out: dict = {"seeds": args.seeds, "workers": args.workers, "cpus": os.cpu_count(), "fmi": args.fmi}

    # 1. the same scenes alone, in this process
    l0 = _load()
    bench._init_worker(str(fmu), [])
    t0 = time.perf_counter()
    alone = []
    for s in range(args.alone):
        for c in ctrls:
            t1 = time.perf_counter()
            r = bench.run_one((s, c, None, "paper"))
            alone.append((int(r.get("steps") or 0), float(r.get("wall_time_s") or 0.0), time.perf_counter() - t1))
    wall_alone = time.perf_counter() - t0
    steps = sum(a[0] for a in alone)
    loop = sum(a[1] for a in alone)
    per_run = sum(a[2] for a in alone)
    a = {"runs": len(alone), "steps": steps, "closed_loop_steps_per_s": steps / loop,
         "run_steps_per_s": steps / per_run, "median_run_s": statistics.median(a[2] for a in alone),
         "wall_s": wall_alone, "load_before": l0, "load_after": _load()}
    out["alone"] = a
    print(f"\nalone ({a['runs']} runs of seeds 0-{args.alone - 1}, this process; load {a['load_before']:.2f} -> "
          f"{a['load_after']:.2f}):\n"
          f"  closed loop {a['closed_loop_steps_per_s']:,.0f} steps/s; whole run (scene, loop, metrics, "
          f"collisions) {a['run_steps_per_s']:,.0f} steps/s; median run {a['median_run_s']:.3f} s")

    # 2. the bench through each executor
    print(f"\n{'executor':<22} {'wall [s]':>9} {'start-up [s]':>12} {'runs/s':>8} {'steps/s/worker':>15} "
          f"{'vs alone loop':>13} {'load before/after':>18}")
    out["bench"] = {}
    ref_rows = None
    for ex in [e.strip() for e in args.executors.split(",") if e.strip()]:
        kw: dict = {}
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
        lb = _load()
        t0 = time.perf_counter()
        if ex == "dask":
            opts = DaskOptions(workers=args.workers)
            cluster = _local_cluster(opts)
            client = distributed.Client(cluster)
            startup = time.perf_counter() - t0
            kw["dask"] = DaskOptions(workers=args.workers, client=client)
        rows = bench.run_bench(range(args.seeds), fmu, progress=False, reference=True, **kw)
        wall = time.perf_counter() - t0
        if client is not None:
            client.close()
            cluster.close()
        la = _load()
        st = sum(int(r.get("steps") or 0) for r in rows)
        errors = sum(bool(r.get("error")) for r in rows)
        d = {"wall_s": wall, "startup_s": startup, "runs": len(rows), "steps": st, "runs_per_s": len(rows) / wall,
             "steps_per_s_per_worker": st / wall / workers, "workers": workers, "errors": errors,
             "load_before": lb, "load_after": la}
        if args.extrapolate_to:
            d["extrapolated_wall_s"] = (wall - startup) * args.extrapolate_to / args.seeds + startup
        out["bench"][ex] = d
        label = {"serial": "serial", "pool": f"pool, {workers} processes", "dask": f"dask LocalCluster({workers})"}[ex]
        print(f"{label:<22} {wall:9.1f} {startup:12.1f} {d['runs_per_s']:8.2f} {d['steps_per_s_per_worker']:15,.0f} "
              f"{d['steps_per_s_per_worker'] / a['closed_loop_steps_per_s']:12.0%} {lb:8.2f} / {la:<8.2f}"
              + (f"  ({errors} errors)" if errors else ""))
        volatile = {"wall_time_s", "steps_per_s"}
        stable = [{k: v for k, v in r.items() if k not in volatile} for r in rows]
        if ref_rows is None:
            ref_rows = stable
        elif stable != ref_rows:
            print(f"  !! {label}: rows differ from the first executor's")
        d["rows_equal_first"] = stable == ref_rows
    if args.extrapolate_to:
        print(f"\nextrapolated linearly to {args.extrapolate_to} seeds (measured {args.seeds}; start-up counted once):")
        for ex, d in out["bench"].items():
            print(f"  {ex:<8} {d['extrapolated_wall_s']:8.0f} s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
