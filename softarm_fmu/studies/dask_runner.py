"""The Dask executor of :func:`softarm_fmu.studies.executors.run_tasks` (needs ``dask[distributed]``).

Client side: :func:`run_dask` connects (a LocalCluster on the loopback interface, an
existing scheduler, or a given client), registers an :class:`FMUPlugin` that carries
the bytes of the ``.fmu`` files (the plant's, and the controller's of ``--engine c``),
submits the runs in chunks (:func:`~softarm_fmu.studies.executors.chunk_bounds`: up to a few dozen runs per Dask task, shorter at the end,
``retries``), and collects the rows with ``as_completed``.  Worker side: the plugin writes
each file's bytes to a temporary file of the worker process once (also on a worker started
later, e.g. after one died); each
task then runs :func:`softarm_fmu.studies.executors.call_task`, the code every executor
runs, on that file, for each run of its chunk.  A run that raises is its error row; a chunk
whose worker died is retried elsewhere, and one that still fails gives each of its runs an
error row.
"""
from __future__ import annotations

import atexit
import hashlib
import os
import shutil
import tempfile
import threading
import uuid
from pathlib import Path
from typing import Any, Callable, Sequence

from distributed import Client, WorkerPlugin, as_completed

from ..errors import ParameterError
from .executors import DaskOptions, ErrorRowFn, InitFn, TaskFn, _bar, _ensure_init, call_task, chunk_bounds

__all__ = ["FMUPlugin", "run_dask", "worker_fmu_files"]

#: Per worker process: FMU digest -> local path of its bytes written once.
_FMU_FILES: dict[str, str] = {}
_LOCK = threading.Lock()


def _materialise(data: bytes, digest: str, name: str) -> str:
    """Write ``data`` to a temporary file of this process once; its path."""
    with _LOCK:
        p = _FMU_FILES.get(digest)
        if p is not None and os.path.exists(p):
            return p
        d = tempfile.mkdtemp(prefix=f"softarm-fmu-{digest[:12]}-")
        atexit.register(shutil.rmtree, d, True)
        path = os.path.join(d, name)
        with open(path + ".part", "wb") as fh:
            fh.write(data)
        os.replace(path + ".part", path)
        _FMU_FILES[digest] = path
        return path


class FMUPlugin(WorkerPlugin):
    """Dask worker plugin carrying the bytes of a study's FMUs (the plant's first); writes each
    to a local file once per worker process."""

    idempotent = True

    def __init__(self, files: Sequence[tuple[bytes, str]]) -> None:
        if not files:
            raise ParameterError("FMUPlugin needs at least one file")
        self.files = [(data, hashlib.sha256(data).hexdigest(), Path(name).name) for data, name in files]
        self.digests = tuple(d for _, d, _ in self.files)
        self.name = "softarm-fmu-" + (self.digests[0] if len(self.digests) == 1 else
                                      hashlib.sha256(" ".join(self.digests).encode()).hexdigest())[:16]

    def setup(self, worker: Any = None) -> None:
        for data, digest, name in self.files:
            _materialise(data, digest, name)

    def teardown(self, worker: Any = None) -> None:
        pass


def _dask_call(fn: TaskFn, init: InitFn | None, error_row: ErrorRowFn, digests: tuple[str, ...],
               params: tuple, fmu_label: str, items: list) -> list[tuple[int, dict]]:
    paths = [_FMU_FILES.get(d) for d in digests]
    missing = [d[:12] for d, p in zip(digests, paths) if p is None or not os.path.exists(p)]
    if missing:  # raise: the task is retried (elsewhere)
        raise RuntimeError(f"FMU {', '.join(missing)} is not on this worker (its plugin did not run)")
    path = str(paths[0])
    _ensure_init(init, path, params, [str(p) for p in paths[1:]])
    out = []
    for i, task in items:
        row = call_task(fn, task, error_row)
        if row.get("fmu") in (path, str(Path(path).resolve())):  # the FMU the study was given, not the worker's copy
            row["fmu"] = fmu_label
        out.append((i, row))
    return out


#: Settings of the LocalCluster ``--dask`` starts (an existing cluster keeps its own): no
#: statistical profiler (it samples every thread's stack every 10 ms, taking the GIL from the
#: runs, which are pure Python between the FMI calls) and a slower event-loop tick and system
#: monitor.  Measured, one worker, fig7 tip: 10.8k closed-loop steps/s with Dask's defaults,
#: 15.7k with these, 17.1k in the client's process.  The worker processes are also spawned without
#: Dask's ``MALLOC_TRIM_THRESHOLD_=65536`` (the thread counts of OpenMP, MKL and OpenBLAS stay at 1):
#: with it glibc hands freed memory back to the system at once and faults it in again on the next
#: array.  Measured: 180 paper/tip runs in a thread took 72,348 minor page faults with it and 2,426
#: without; a 150-seed paper/tip bench on 2 workers 49,000 to 62,000 per worker with it and 19,700
#: without.  That is about 1 % of a worker's time, below this machine's noise, and it costs a
#: worker that lives for one study no memory that matters.  A value already in the environment
#: (the user's) is passed on as it is.
LOCAL_WORKER_CONFIG = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s",
                       "distributed.admin.system-monitor.interval": "5s",
                       "distributed.nanny.pre-spawn-environ": {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1,
                                                               "OPENBLAS_NUM_THREADS": 1}}

#: The scheduler's HTTP server (health, metrics; no dashboard) on a free loopback port.
LOOPBACK_HTTP = {"dashboard": False, "dashboard_address": "127.0.0.1:0"}


def _local_cluster(opts: DaskOptions) -> Any:
    import logging

    import dask
    from distributed import LocalCluster

    # Dask's nannies write their pre-spawn variables into this process's os.environ and leave them
    # there, so every process started from here afterwards (a pool, the next cluster) would inherit
    # them: put back what was there before.
    # (the keys: ours, those of Dask's configuration as it stands, and the hash seed a nanny sets)
    keys = {*LOCAL_WORKER_CONFIG["distributed.nanny.pre-spawn-environ"],
            *(dask.config.get("distributed.nanny.pre-spawn-environ", default=None) or {}), "PYTHONHASHSEED"}
    saved = {k: os.environ.get(k) for k in keys}
    try:
        with dask.config.set({"distributed.scheduler.allowed-failures": int(opts.allowed_failures),
                              **LOCAL_WORKER_CONFIG}):
            return LocalCluster(n_workers=int(opts.workers), threads_per_worker=1, processes=True,
                                host="127.0.0.1", dashboard_address=None, silence_logs=logging.CRITICAL,
                                scheduler_kwargs=LOOPBACK_HTTP)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_dask(fn: TaskFn, tasks: list, fmu: str | Path, params: Sequence[str], init: InitFn | None,
             error_row: ErrorRowFn, opts: DaskOptions, progress: bool = True, desc: str = "runs",
             on_row: Callable[[int, dict], None] | None = None, files: Sequence[str | Path] = (),
             granule: int = 1) -> list[dict]:
    """Run every task on the cluster of ``opts``; the rows in task order (see the module docstring).
    ``files``: further FMUs shipped with ``fmu`` (see :func:`~softarm_fmu.studies.executors.run_tasks`);
    ``granule``: a Dask task's runs are a multiple of it (:func:`~softarm_fmu.studies.executors.chunk_bounds`)."""
    plugin = FMUPlugin([(Path(f).read_bytes(), Path(f).name) for f in (fmu, *files)])
    label = str(Path(fmu).resolve())
    cluster = client = None
    registered = False
    own_client = opts.client is None
    try:
        if opts.client is not None:
            client = opts.client
        elif opts.scheduler is not None:
            try:
                client = Client(opts.scheduler, timeout=f"{float(opts.connect_timeout)}s")
            except (OSError, TimeoutError) as exc:  # the address the user gave: one line, exit 2
                raise ParameterError(f"--scheduler {opts.scheduler}: cannot connect ({exc})") from None
        else:
            cluster = _local_cluster(opts)
            client = Client(cluster)
        client.register_plugin(plugin, name=plugin.name)
        registered = True
        run_id = uuid.uuid4().hex[:10]
        indexed = list(enumerate(tasks))
        chunks = [indexed[a:b] for a, b in chunk_bounds(len(tasks), sum(client.nthreads().values()), granule)]
        futures = [client.submit(_dask_call, fn, init, error_row, plugin.digests, tuple(params), label, items,
                                 key=f"softarm-runs-{run_id}-{c}", retries=int(opts.retries), pure=False)
                   for c, items in enumerate(chunks)]
        index = {f.key: c for c, f in enumerate(futures)}
        rows: list[dict | None] = [None] * len(tasks)
        bar = _bar(progress, len(tasks), desc)
        try:
            for fut in as_completed(futures):
                items = chunks[index[fut.key]]
                try:
                    done = fut.result()
                except Exception as exc:  # noqa: BLE001 - KilledWorker etc.: each run's row says so
                    done = [(i, error_row(task, exc)) for i, task in items]
                fut.release()
                for i, row in done:
                    rows[i] = row
                    if on_row is not None:
                        on_row(i, row)
                if bar is not None:
                    bar.update(len(done))
        except BaseException:
            client.cancel(futures)
            raise
        finally:
            if bar is not None:
                bar.close()
        return rows  # type: ignore[return-value]
    finally:
        if registered and cluster is None:  # leave a shared cluster as it was
            try:
                client.unregister_worker_plugin(plugin.name)
            except Exception:  # noqa: BLE001 - best effort: the files go when the workers end
                pass
        if client is not None and own_client:
            client.close()
        if cluster is not None:
            cluster.close()


def worker_fmu_files() -> dict[str, str]:
    """This process's FMU copies (digest -> path); for tests and diagnostics (``client.run``)."""
    return dict(_FMU_FILES)
