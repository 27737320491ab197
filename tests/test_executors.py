"""Where a study's runs execute (no Dask needed): the chunks a pool and Dask hand out."""
from __future__ import annotations

import math
import os
import signal
from pathlib import Path

import pytest

from softarm_fmu.errors import ParameterError
from softarm_fmu.studies import executors
from softarm_fmu.studies.executors import MAX_CHUNK, chunk_bounds, chunk_size


@pytest.mark.parametrize("n_runs, threads, granule, expected", [
    (3000, 2, 1, 25),   # at most MAX_CHUNK runs a chunk
    (3000, 2, 3, 24),   # a multiple of a seed's 3 runs
    (3000, 2, 4, 24),
    (160, 2, 1, 10),    # at least 8 tasks per thread
    (160, 2, 3, 9),
    (10, 2, 3, 3),      # never less than one seed's runs
    (1, 4, 1, 1),
])
def test_a_chunk_holds_whole_seeds(n_runs: int, threads: int, granule: int, expected: int) -> None:
    size = chunk_size(n_runs, threads, granule)
    assert size == expected
    assert size % granule == 0 and (size <= MAX_CHUNK or size == granule)


@pytest.mark.parametrize("n_runs, workers, granule", [(3000, 2, 3), (3000, 4, 1), (600, 2, 3), (160, 2, 2),
                                                     (10, 2, 3), (7, 3, 1), (1, 2, 1), (0, 2, 3)])
def test_the_chunks_cover_the_runs_and_shorten_towards_the_end(n_runs: int, workers: int, granule: int) -> None:
    """In order and without a gap, whole granules of at most chunk_size runs, never longer than the
    one before, the last ones a single granule; few more chunks than chunks of chunk_size would be."""
    bounds = chunk_bounds(n_runs, workers, granule)
    size = chunk_size(n_runs, workers, granule)
    assert [a for a, _ in bounds] == [0, *(b for _, b in bounds[:-1])][:len(bounds)]
    assert (bounds[-1][1] if bounds else 0) == n_runs
    lengths = [b - a for a, b in bounds]
    assert all(k <= size and k % granule == 0 for k in lengths[:-1]) and all(k > 0 for k in lengths)
    assert all(x >= y for x, y in zip(lengths, lengths[1:]))
    if n_runs >= 4 * workers * granule:
        assert lengths[-workers:] == [granule] * workers
        uniform = math.ceil(n_runs / size)
        assert len(bounds) <= uniform + workers * (4 * math.log(size / granule) + 5)


def _pid_row(task: int) -> dict:
    """A row saying which process ran the task (module level: the workers import it)."""
    return {"i": task, "pid": os.getpid()}


def _error_row(task, exc: BaseException) -> dict:  # noqa: ANN001 - any task
    i = task[0] if isinstance(task, tuple) else task
    return {"i": i, "error": executors.error_message(exc)}


def _die_on(task: tuple) -> dict:
    """Kill this worker when running task ``doomed``: every time, or only the first time if
    ``marker`` is a path (the file records that it happened)."""
    i, doomed, marker = task
    if i == doomed and (marker is None or not os.path.exists(marker)):
        if marker is not None:
            open(marker, "w").close()
        os.kill(os.getpid(), signal.SIGKILL)
    return {"i": i}


def _always_die(task: int) -> dict:
    os.kill(os.getpid(), signal.SIGKILL)
    return {"i": task}


def _unloadable(path: str, params: list, *files: str) -> None:
    raise ParameterError(f"cannot load {path!r} in this worker")


def test_the_pool_runs_a_chunk_in_one_process_and_returns_the_rows_in_order(tmp_path: Path) -> None:
    rows = executors.run_tasks(_pid_row, list(range(200)), tmp_path / "unused.fmu", init=None,
                               error_row=_error_row, workers=2, progress=False, granule=2)
    assert [r["i"] for r in rows] == list(range(200))
    assert chunk_size(200, 2, 2) == 12  # 200 runs // (8 chunks x 2 workers), a multiple of 2
    for a, b in chunk_bounds(200, 2, 2):
        assert len({r["pid"] for r in rows[a:b]}) == 1, f"chunk at {a} ran in several processes"
    assert len({r["pid"] for r in rows}) == 2 and os.getpid() not in {r["pid"] for r in rows}


def test_a_worker_killed_once_costs_a_rerun_and_no_row(tmp_path: Path) -> None:
    marker = tmp_path / "killed"
    tasks = [(i, 7, str(marker)) for i in range(60)]
    arrived: list[int] = []
    rows = executors.run_tasks(_die_on, tasks, tmp_path / "unused.fmu", init=None, error_row=_error_row,
                               workers=2, progress=False, on_row=lambda i, row: arrived.append(i))
    assert marker.exists()  # the worker running task 7 was killed
    assert rows == [{"i": i} for i in range(60)]
    assert sorted(arrived) == list(range(60))  # each row delivered once


def test_a_run_that_kills_its_worker_every_time_is_its_error_row(tmp_path: Path) -> None:
    tasks = [(i, 7, None) for i in range(200)]  # chunks of 12: the others of task 7's are run again alone
    rows = executors.run_tasks(_die_on, tasks, tmp_path / "unused.fmu", init=None, error_row=_error_row,
                               workers=2, progress=False)
    assert rows[7] == {"i": 7, "error": "WorkerDied: the worker process running it died (killed by SIGKILL), "
                                         "2 times"}
    assert rows[:7] + rows[8:] == [{"i": i} for i in range(200) if i != 7]


def test_runs_that_kill_every_worker_end_as_error_rows_without_retrying_each(tmp_path: Path,
                                                                             monkeypatch: pytest.MonkeyPatch) -> None:
    """An FMU that crashes every run: after GIVE_UP deaths in a row the rest are error rows at once."""
    import multiprocessing.context

    from softarm_fmu.studies import procpool

    started: list[int] = []
    real_start = multiprocessing.context.SpawnProcess.start

    def counting_start(self) -> None:  # noqa: ANN001 - the Process method's signature
        started.append(1)
        real_start(self)

    monkeypatch.setattr(multiprocessing.context.SpawnProcess, "start", counting_start)
    rows = executors.run_tasks(_always_die, list(range(100)), tmp_path / "unused.fmu", init=None,
                               error_row=_error_row, workers=2, progress=False)
    assert [r["i"] for r in rows] == list(range(100))
    assert all(r["error"].startswith("WorkerDied: ") for r in rows)
    gave_up = [r for r in rows if "3 worker processes in a row died running their runs (killed by SIGKILL)" in r["error"]]
    assert len(gave_up) >= 90
    assert len(started) <= 2 + procpool.GIVE_UP  # not two starts for each of the 100 runs


def test_an_initialiser_failing_in_a_worker_raises_here(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="cannot load .* in this worker"):
        executors.run_tasks(_pid_row, list(range(10)), tmp_path / "x.fmu", init=_unloadable, error_row=_error_row,
                            workers=2, progress=False)


def test_killing_a_pool_worker_mid_bench_loses_no_row(fmu_paths) -> None:
    """As the Dask test does it: a worker killed while the study runs, the rows those of the serial run."""
    import multiprocessing

    from softarm_fmu.studies import bench

    seeds = range(8)
    serial = bench.run_bench(seeds, fmu_paths[2], workers=1, progress=False, duration=6.0)
    killed: list[int] = []

    def kill_one(i: int, row: dict) -> None:
        if not killed:  # the first chunk is back: both workers are running
            victim = multiprocessing.active_children()[0]
            os.kill(victim.pid, signal.SIGKILL)
            killed.append(victim.pid)

    tasks = [(int(s), c, 6.0, "paper") for s in seeds for c in bench.CONTROLLERS]
    rows = executors.run_tasks(bench.run_one, tasks, fmu_paths[2], (), init=bench._init_worker,
                               error_row=executors.bench_error_row, workers=2, progress=False, on_row=kill_one)
    assert len(killed) == 1
    assert all(r.get("error") is None for r in rows), [r["error"] for r in rows if r.get("error")]
    volatile = {"wall_time_s", "steps_per_s"}
    assert [{k: v for k, v in r.items() if k not in volatile} for r in rows] == \
        [{k: v for k, v in r.items() if k not in volatile} for r in serial]
