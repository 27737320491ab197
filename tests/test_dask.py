"""``softarm bench``/``sweep`` through dask.distributed: the same rows as the serial run, no row lost
when a worker dies, a run that raises is a row with its error.  Clusters listen on loopback only."""
from __future__ import annotations

import csv
import json
import logging
import os
import signal
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed")

from softarm_fmu.studies import bench, executors, sweep  # noqa: E402
from softarm_fmu.studies.dask_runner import LOOPBACK_HTTP  # noqa: E402
from softarm_fmu.studies.executors import DaskOptions  # noqa: E402

#: Row entries that depend on the machine's speed, not on the run.
VOLATILE = {"wall_time_s", "steps_per_s"}


def _stable(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in VOLATILE} for r in rows]


@pytest.fixture(scope="module")
def thread_client():
    """Two workers as threads of this process, on 127.0.0.1 (inproc would open HTTP servers on all interfaces)."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp://",
                                  host="127.0.0.1", dashboard_address=None, scheduler_kwargs=LOOPBACK_HTTP,
                                  silence_logs=logging.ERROR) as cluster, distributed.Client(cluster) as client:
        yield client


@pytest.fixture(scope="module")
def process_cluster():
    """Two worker processes (with nannies) on 127.0.0.1."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, scheduler_kwargs=LOOPBACK_HTTP,
                                  silence_logs=logging.ERROR) as cluster:
        yield cluster


@pytest.fixture(scope="module")
def serial_rows(fmu_paths) -> list[dict]:
    return bench.run_bench(range(10), fmu_paths[2], workers=1, progress=False)


def test_ten_seeds_on_dask_give_exactly_the_serial_rows(fmu_paths, thread_client, serial_rows) -> None:
    rows = bench.run_bench(range(10), fmu_paths[2], progress=False, dask=DaskOptions(client=thread_client))
    assert [(r["seed"], r["controller"]) for r in rows] == [(s, c) for s in range(10) for c in bench.CONTROLLERS]
    assert all(r.get("error") is None for r in rows)
    assert _stable(rows) == _stable(serial_rows)
    assert any(r["success"] for r in rows) and any(not r["success"] for r in rows)  # a real mix
    assert {r["fmu"] for r in rows} == {str(Path(fmu_paths[2]).resolve())}  # not the workers' copies


def test_clusters_listen_on_loopback_only(thread_client, process_cluster) -> None:
    import psutil

    def listening() -> set[str]:
        return {c.laddr.ip for c in psutil.Process().net_connections(kind="inet") if c.status == psutil.CONN_LISTEN}

    assert listening() <= {"127.0.0.1"}
    with distributed.Client(process_cluster) as client:
        assert all(ips <= {"127.0.0.1"} for ips in client.run(listening).values())


def _worker_settings() -> dict:
    import dask

    return {"MALLOC_TRIM_THRESHOLD_": os.environ.get("MALLOC_TRIM_THRESHOLD_"),
            "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS"),
            "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
            "profile": dask.config.get("distributed.worker.profile.enabled")}


def test_the_local_cluster_of_dask_option_spawns_quiet_workers(monkeypatch) -> None:
    """``--dask``'s LocalCluster: no statistical profiler, no eager heap trimming, one BLAS thread;
    and this process's environment as it was (Dask's nannies write their variables into it)."""
    from softarm_fmu.studies.dask_runner import _local_cluster

    # (an earlier cluster with Dask's defaults in this test session left its value here)
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    before = dict(os.environ)
    with _local_cluster(DaskOptions(workers=1)) as cluster, distributed.Client(cluster) as client:
        (got,) = client.run(_worker_settings).values()
        assert dict(os.environ) == before
    assert got == {"MALLOC_TRIM_THRESHOLD_": None, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                   "profile": False}


def test_fmu_is_shipped_as_bytes_once_per_worker(fmu_paths, process_cluster) -> None:
    from softarm_fmu.studies.dask_runner import worker_fmu_files

    with distributed.Client(process_cluster) as client:
        client.wait_for_workers(2)
        bench.run_bench([0, 1], fmu_paths[2], progress=False, duration=1.0, dask=DaskOptions(client=client))
        files = client.run(worker_fmu_files)
        here = str(Path(fmu_paths[2]).resolve())
        assert len(files) == 2
        for per_worker in files.values():
            plant = [p for p in per_worker.values() if Path(p).name == Path(here).name]
            assert len(plant) <= 1 and here not in plant  # one copy per worker process, not the client's file


@pytest.fixture(scope="module")
def nav_fmu() -> Path:
    from softarm_fmu.fmu.nav_build import build_nav_fmu

    return build_nav_fmu(2, os.environ.get("SOFTARM_TEST_FMU_DIR") or None)


def test_engine_c_on_dask_ships_both_fmus_and_gives_the_serial_rows(fmu_paths, process_cluster, serial_rows,
                                                                    nav_fmu) -> None:
    """``--engine c --dask``: the worker processes receive the controller FMU with the plant's, as
    bytes (their copies, not the client's files), and the rows are the serial Python engine's
    (tip mode: the C controller repeats its arithmetic)."""
    from softarm_fmu.studies.dask_runner import worker_fmu_files

    with distributed.Client(process_cluster) as client:
        client.wait_for_workers(2)
        rows = bench.run_bench(range(10), fmu_paths[2], progress=False, engine="c", nav_fmu=nav_fmu,
                               dask=DaskOptions(client=client))
        files = client.run(worker_fmu_files)
    assert all(r.get("error") is None for r in rows), [r["error"] for r in rows if r.get("error")]
    assert _stable(rows) == _stable(serial_rows)
    names = {Path(fmu_paths[2]).name, Path(nav_fmu).name}
    mine = {str(Path(fmu_paths[2]).resolve()), str(Path(nav_fmu).resolve())}
    assert any({Path(p).name for p in per.values()} == names for per in files.values()), files
    assert all(p not in mine for per in files.values() for p in per.values())


def test_sweep_engine_c_on_dask_equals_serial(fmu_paths, thread_client, nav_fmu) -> None:
    axes = sweep.parse_axes(["K_P=4,10"])
    kw = dict(controller="mfi", env="paper", seeds=2, duration=8.0, progress=False, engine="c", nav_fmu=nav_fmu)
    one = sweep.run_sweep(axes, fmu_paths[2], **kw)
    two = sweep.run_sweep(axes, fmu_paths[2], dask=DaskOptions(client=thread_client), **kw)
    assert len(one) == 4 and _stable(one) == _stable(two)
    assert all(r.get("error") is None for r in two)


def test_killing_a_worker_mid_study_loses_no_row(fmu_paths, process_cluster) -> None:
    seeds = range(8)
    serial = bench.run_bench(seeds, fmu_paths[2], workers=1, progress=False, duration=6.0)
    with distributed.Client(process_cluster) as client:
        client.wait_for_workers(2)
        pids = client.run(os.getpid)
        victim = sorted(pids.values())[0]
        killed: list[int] = []

        def kill_one(i: int, row: dict) -> None:
            if not killed:  # tasks are running on both workers now
                os.kill(victim, signal.SIGKILL)
                killed.append(victim)

        tasks = [(int(s), c, 6.0, "paper") for s in seeds for c in bench.CONTROLLERS]
        rows = executors.run_tasks(bench.run_one, tasks, fmu_paths[2], (), init=bench._init_worker,
                                   error_row=executors.bench_error_row, dask=DaskOptions(client=client),
                                   progress=False, on_row=kill_one)
        assert killed == [victim]
        client.wait_for_workers(2, timeout=60)  # the nanny restarted it
        assert victim not in client.run(os.getpid).values()
    assert len(rows) == len(tasks) and all(r is not None for r in rows)
    assert all(r.get("error") is None for r in rows), [r["error"] for r in rows if r.get("error")]
    assert _stable(rows) == _stable(serial)


def _raise_on_seed_3(task):
    if int(task[0]) == 3:
        raise ZeroDivisionError("seed 3 is cursed")
    return bench.run_one(task)


def test_a_run_that_raises_is_a_row_with_its_error(fmu_paths, thread_client) -> None:
    tasks = [(s, "mfi", 1.0, "paper") for s in range(5)]
    for opts in (None, DaskOptions(client=thread_client)):
        rows = executors.run_tasks(_raise_on_seed_3, tasks, fmu_paths[2], (), init=bench._init_worker,
                                   error_row=executors.bench_error_row, dask=opts, progress=False)
        assert [r["seed"] for r in rows] == list(range(5))
        assert rows[3]["error"] == "ZeroDivisionError: seed 3 is cursed"
        assert rows[3]["failure"] == "error" and rows[3]["success"] is False
        assert all(r.get("error") is None for i, r in enumerate(rows) if i != 3)


def test_sweep_on_dask_equals_serial(fmu_paths, thread_client) -> None:
    axes = sweep.parse_axes(["K_P=4,10", "c=0.5,3"])
    kw = dict(controller="mfi", env="paper", seeds=2, duration=8.0, progress=False)
    one = sweep.run_sweep(axes, fmu_paths[2], **kw)
    two = sweep.run_sweep(axes, fmu_paths[2], dask=DaskOptions(client=thread_client), **kw)
    assert len(one) == 8 and _stable(one) == _stable(two)


def test_cli_bench_scheduler_address(tmp_path: Path, fmu_paths, process_cluster, capsys) -> None:
    """``softarm bench --scheduler tcp://127.0.0.1:PORT`` writes the serial bench's rows, and says
    (summary, last lines) that it ran on that cluster, not "with 1 worker"."""
    from softarm_fmu.cli import main

    addr = process_cluster.scheduler_address
    assert addr.startswith("tcp://127.0.0.1:")
    assert main(["bench", "--seeds", "2", "--out", str(tmp_path / "serial")]) == 0
    capsys.readouterr()
    assert main(["bench", "--seeds", "2", "--scheduler", addr, "--out", str(tmp_path / "dask")]) == 0
    assert f"(dask {addr})" in capsys.readouterr().out
    summary = json.loads((tmp_path / "dask" / "summary.json").read_text())
    assert summary["executor"] == f"dask {addr}" and summary["workers_used"] is None
    assert json.loads((tmp_path / "serial" / "summary.json").read_text())["executor"] == "serial"

    def read(p: Path) -> list[dict]:
        with open(p / "runs.csv") as fh:
            return _stable(list(csv.DictReader(fh)))

    a, b = read(tmp_path / "serial"), read(tmp_path / "dask")
    assert len(a) == 6 and a == b


def test_dask_options_are_checked() -> None:
    with pytest.raises(executors.ParameterError, match="tcp://HOST:PORT"):
        DaskOptions(scheduler="localhost")
    with pytest.raises(executors.ParameterError, match="workers"):
        DaskOptions(workers=0)


def test_an_unreachable_scheduler_is_a_parameter_error(fmu_paths) -> None:
    with pytest.raises(executors.ParameterError, match=r"--scheduler tcp://127.0.0.1:1: cannot connect"):
        bench.run_bench([0], fmu_paths[2], progress=False, duration=1.0,
                        dask=DaskOptions(scheduler="tcp://127.0.0.1:1", connect_timeout=2.0))


def test_without_dask_asking_for_it_is_a_parameter_error(monkeypatch) -> None:
    import builtins

    real = builtins.__import__

    def no_distributed(name, *a, **k):
        if name == "distributed" or name.startswith("distributed."):
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_distributed)
    assert not executors.dask_available()
    with pytest.raises(executors.ParameterError, match=r"softarm-fmu\[dask\]"):
        executors.require_dask()


