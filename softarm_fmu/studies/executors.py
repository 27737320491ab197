"""Where a study's runs execute: in this process, a pool of spawned processes, or Dask.

Every executor calls the same worker-side code, :func:`call_task`: a study hands it a
*task function* ``fn(task) -> row`` (one run, e.g. one ``(seed, controller)`` pair of
``softarm bench``, one scene of one ``softarm sweep`` cell), an *initialiser*
``init(fmu_path, params)`` that loads the FMU once per worker process, and an
*error row* ``error_row(task, exc) -> row``: a run that raises anything becomes a row
with its error, never a lost study.

``run_tasks(..., workers=1)`` runs serially, ``workers=K`` in a pool of K spawned processes
(:mod:`softarm_fmu.studies.procpool`: a worker that dies costs its chunk a re-run, and a run a
worker dies on twice is a row with its error, :class:`~softarm_fmu.errors.WorkerDied`),
``dask=DaskOptions(...)`` through ``dask.distributed``:

* ``DaskOptions(workers=K)`` starts a ``LocalCluster`` on this machine (K worker
  processes with one thread each, listening on the loopback interface only, no dashboard);
* ``DaskOptions(scheduler="tcp://HOST:PORT")`` submits to an existing cluster (its workers
  need the same ``softarm_fmu`` installed; nothing is assumed built there);
* ``DaskOptions(client=c)`` uses an existing :class:`distributed.Client` (tests).

The FMU travels as bytes: a worker plugin (:class:`~softarm_fmu.studies.dask_runner.FMUPlugin`) carries the ``.fmu``
file's bytes and writes them to a worker-local temporary file once per worker process
(also on a worker that joins or restarts later); the initialiser then loads that file.
Results are collected as they finish (``as_completed``) with a tqdm bar and returned
in task order.  A worker that dies has its running tasks rescheduled by the
scheduler; a task that raises on the worker side outside the task function (e.g. its
FMU is missing there) is retried ``retries`` times; a task the cluster gives up on
(``KilledWorker``) becomes an error row.

Dask is optional (``pip install 'softarm-fmu[dask]'``); without it only the serial and
the multiprocessing executors exist and asking for Dask is a :class:`ParameterError`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from ..errors import ParameterError, RunInterrupted

__all__ = [
    "DaskOptions",
    "call_task",
    "chunk_bounds",
    "chunk_size",
    "dask_available",
    "error_message",
    "require_dask",
    "run_tasks",
]

TaskFn = Callable[[Any], dict]
InitFn = Callable[..., None]  # init(fmu_path, params, *file_paths)
ErrorRowFn = Callable[[Any, BaseException], dict]


def error_message(exc: BaseException) -> str:
    """``"TypeName: message"`` of an exception (the ``error`` column of a row)."""
    return f"{type(exc).__name__}: {exc}"


def dask_available() -> bool:
    """Whether ``dask.distributed`` can be imported."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def require_dask() -> None:
    """Raise :class:`ParameterError` unless ``dask.distributed`` is installed."""
    if not dask_available():
        raise ParameterError("--dask/--scheduler need dask.distributed: pip install 'softarm-fmu[dask]'")


@dataclass
class DaskOptions:
    """How to reach a Dask cluster (see the module docstring).

    ``workers`` is the number of LocalCluster worker processes (ignored with
    ``scheduler`` or ``client``); ``retries`` is passed to ``Client.submit``;
    ``allowed_failures`` is how often a task may be running on a worker that dies
    before the cluster gives up on it (the LocalCluster's scheduler only);
    ``connect_timeout`` [s] bounds the wait for ``scheduler`` (then a :class:`ParameterError`).
    """

    scheduler: str | None = None
    workers: int = 2
    retries: int = 3
    allowed_failures: int = 5
    connect_timeout: float = 30.0
    client: Any = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.workers, int) or self.workers < 1:
            raise ParameterError(f"workers = {self.workers!r}: expected an integer >= 1")
        if not isinstance(self.retries, int) or self.retries < 0:
            raise ParameterError(f"retries = {self.retries!r}: expected an integer >= 0")
        if self.scheduler is not None and "://" not in str(self.scheduler):
            raise ParameterError(f"--scheduler {self.scheduler!r}: expected an address like tcp://HOST:PORT")


#: Most runs handed out at a time (one Dask task, one pool chunk).
MAX_CHUNK = 25


def chunk_size(n_runs: int, n_workers: int, granule: int = 1) -> int:
    """Runs handed out at a time, by a pool to one process and by Dask as one task: at least
    8 chunks per worker, at most :data:`MAX_CHUNK` runs, and a multiple of ``granule`` (at
    least one granule: e.g. a seed's runs, which share one generated environment in the
    process that runs them).

    Each chunk costs the executor a message each way.  Measured on 2 CPUs, 1000 paper seeds,
    C engine: in ``multiprocessing.Pool``, whose processes wait for the parent (which shares
    the CPUs with them) between chunks, a process's gaps between runs summed to 0.4-0.6 s of an
    8 s bench with a seed's 3 runs a chunk, and to 0.03-0.08 s with 24; in the pool of
    :mod:`~softarm_fmu.studies.procpool`, which hands a process its next chunk before it asks,
    0.02-0.05 s with 24.  On Dask, where the scheduler and each worker's communication thread
    take their share: 44 % of the serial steps/s per worker with one run a task.  At most 25
    runs keeps a worker's death cheap to run again; :func:`chunk_bounds` shortens the last chunks.
    """
    g = max(1, int(granule))
    return max(g, min(MAX_CHUNK, n_runs // (8 * max(1, n_workers))) // g * g)


def chunk_bounds(n_runs: int, n_workers: int, granule: int = 1) -> list[tuple[int, int]]:
    """The chunks of ``n_runs`` runs in order, as ``(start, stop)``: :func:`chunk_size` runs each,
    then shorter towards the end, so that the workers finish together.

    Once the runs left are fewer than 4 chunks a worker, a chunk is a quarter of a worker's share
    of them (a multiple of ``granule``, at least one): their sizes fall geometrically to a single
    granule, in about 4 ln(size / granule) + 4 chunks a worker.  With chunks of :func:`chunk_size` to the end,
    a worker that took the last one ran up to 25 runs while the others had nothing left: measured
    on 2 CPUs, 1000 paper seeds, C engine, a pool's first worker to finish waited 0.07-0.12 s for the
    other at the end of an 8-10 s bench, and 0.01-0.03 s with these chunks.
    """
    size = chunk_size(n_runs, n_workers, granule)
    g = max(1, int(granule))
    w = max(1, int(n_workers))
    out, a = [], 0
    while a < n_runs:
        left = n_runs - a
        k = min(size, max(g, left // (4 * w) // g * g))
        out.append((a, min(n_runs, a + k)))
        a += k
    return out


# --------------------------------------------------------------------------- worker side

def _ensure_init(init: InitFn | None, path: str, params: Sequence[str], files: Sequence[str] = ()) -> None:
    # called before every task: cheap (load_fmu caches the extracted FMU per process), and
    # right even when several studies share one process (Dask workers as threads, tests)
    if init is not None:
        init(path, list(params), *files)


def call_task(fn: TaskFn, task: Any, error_row: ErrorRowFn) -> dict:
    """Run one task in this (worker) process; a run that raises is its error row.

    Except a run interrupted by Ctrl-C (:class:`~softarm_fmu.errors.RunInterrupted`, and
    ``KeyboardInterrupt``): that stops the study, it is not a failed run.
    """
    try:
        return fn(task)
    except RunInterrupted:
        raise
    except Exception as exc:  # noqa: BLE001 - a run that raises is a row with its error
        return error_row(task, exc)


def _pool_init(init: InitFn | None, path: str, params: list, files: list) -> None:
    """Initializer of a pool process: Ctrl-C is the parent's to handle (it stops the pool),
    and the FMUs this process extracts are removed when it ends, whichever way."""
    import atexit
    import signal
    from multiprocessing import util

    from ..fmi.extract import remove_extracted

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # a pool process ends by os._exit() (no atexit) or by SIGTERM from terminate();
    # multiprocessing's finalizers run on the first way, the extract module's handler on the second
    util.Finalize(None, remove_extracted, exitpriority=100)
    atexit.register(remove_extracted)
    _ensure_init(init, path, params, files)


# --------------------------------------------------------------------------- client side


def _bar(progress: bool, total: int, desc: str) -> Any:
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="run", desc=desc)


def run_tasks(fn: TaskFn, tasks: Iterable[Any], fmu: str | Path, params: Sequence[str] = (), *,
              init: InitFn | None, error_row: ErrorRowFn, workers: int = 1,
              dask: DaskOptions | None = None, progress: bool = True, desc: str = "runs",
              on_row: Callable[[int, dict], None] | None = None,
              files: Sequence[str | Path] = (), granule: int = 1) -> list[dict]:
    """Run ``fn`` on every task and return the rows in task order.

    Parameters
    ----------
    fn, init, error_row
        Module-level functions (they are pickled by reference): the task function, the
        per-process initialiser ``init(fmu_path, params, *file_paths)`` and the error row of a task.
    fmu : path
        The ``.fmu`` file (shipped as bytes to Dask workers).
    params : sequence of str
        Passed to ``init``.
    files : sequence of paths
        Further files the tasks need (the controller FMU of ``--engine c``), shipped to Dask
        workers as ``fmu`` is; ``init`` receives their paths in this process (serial, pool)
        or on the worker (Dask) after ``params``.
    workers : int
        Without ``dask``: 1 serial, K > 1 a pool of K spawned processes
        (:func:`softarm_fmu.studies.procpool.run_chunks`).  The pool's processes ignore SIGINT:
        Ctrl-C in this process terminates them and propagates (as ``KeyboardInterrupt``, or
        :class:`~softarm_fmu.errors.RunInterrupted` from a serial run); each removes the FMUs
        it extracted when it ends.  A process that dies (killed, a crash) is replaced and its
        chunk's runs are run again, one at a time; a run a process dies on twice is its error row.
    granule : int
        The tasks go out in chunks of :func:`chunk_size` tasks (shorter at the end:
        :func:`chunk_bounds`), a multiple of ``granule``
        (e.g. a seed's runs, which share one generated environment in the process that runs
        them), to a pool process at a time or as one Dask task.
    dask : DaskOptions, optional
        Run through ``dask.distributed`` instead.
    on_row : callable, optional
        Called as ``on_row(index, row)`` in this process as each row arrives.
    """
    tasks = list(tasks)
    if not isinstance(workers, int) or workers < 1:
        raise ParameterError(f"workers = {workers!r}: expected an integer >= 1")
    if dask is not None:
        require_dask()
        from .dask_runner import run_dask

        return run_dask(fn, tasks, fmu, params, init, error_row, dask, progress, desc, on_row, files=files,
                        granule=granule)
    rows: list[dict | None] = [None] * len(tasks)
    bar = _bar(progress, len(tasks), desc)
    try:
        if workers == 1 or len(tasks) <= 1:
            _ensure_init(init, str(fmu), params, [str(f) for f in files])
            for i, t in enumerate(tasks):
                rows[i] = call_task(fn, t, error_row)
                if on_row is not None:
                    on_row(i, rows[i])
                if bar is not None:
                    bar.update(1)
        else:
            from .procpool import run_chunks

            def deliver(i: int, row: dict) -> None:
                rows[i] = row
                if on_row is not None:
                    on_row(i, row)
                if bar is not None:
                    bar.update(1)

            indexed = list(enumerate(tasks))
            run_chunks([indexed[a:b] for a, b in chunk_bounds(len(tasks), workers, granule)], fn, error_row,
                       (init, str(fmu), list(params), [str(f) for f in files]), workers, deliver)
    finally:
        if bar is not None:
            bar.close()
    return rows  # type: ignore[return-value]


# --------------------------------------------------------------------------- bench glue


def bench_error_row(task: Sequence[Any], exc: BaseException) -> dict:
    """The row of a ``softarm bench`` task ``(seed, controller[, duration[, distribution, ...]])`` that raised."""
    t = list(task) + [None] * 2
    try:
        seed: Any = int(t[0])
    except (TypeError, ValueError):
        seed = t[0]
    row = {"seed": seed, "distribution": str(t[3]) if t[3] is not None else "paper", "controller": str(t[1])}
    if len(task) > 4:
        row["avoidance"] = str(task[4])
    row.update(error=error_message(exc), success=False, reached_all=False, failure="error")
    return row


def describe_executor(dask: DaskOptions | None, workers: int) -> str:
    """How a study ran, for its summary and its last line: ``"serial"``, ``"K processes"``,
    ``"dask LocalCluster(K)"`` or ``"dask tcp://HOST:PORT"`` (the cluster's own workers)."""
    if dask is not None:
        return "dask " + (dask.scheduler or f"LocalCluster({dask.workers})")
    return "serial" if workers <= 1 else f"{workers} processes"


def dask_options(args: Any) -> DaskOptions | None:
    """The :class:`DaskOptions` of a command line's ``--dask``/``--scheduler``/``--workers``, else ``None``."""
    scheduler = getattr(args, "scheduler", None)
    if not getattr(args, "dask", False) and not scheduler:
        return None
    require_dask()
    return DaskOptions(scheduler=scheduler or None, workers=int(getattr(args, "workers", 2) or 2))
