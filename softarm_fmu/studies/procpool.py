"""The pool of spawned processes of :func:`softarm_fmu.studies.executors.run_tasks`: it knows what each
worker runs, so a worker that dies costs one retry, not the study.

``multiprocessing.Pool`` replaces a worker that dies (killed, out of memory, a crash in an FMU)
but never delivers the results of the chunk it was running: ``imap_unordered`` then waits
forever, and a study hangs with nothing written.  Here each worker has its own pipe and holds at
most :data:`PREFETCH` chunks (the one it runs and the next, so that no round trip separates
them, while there are chunks enough for every worker); the parent waits on the pipes and on the
processes' sentinels together
(:func:`multiprocessing.connection.wait`).  When a worker ends without having sent the result of
its first chunk:

* that chunk's runs go back to the front of the queue one run a chunk, each with one death
  counted, and the chunks it held but had not started go back as they were;
* a run that a worker dies on again becomes its error row, with
  :class:`~softarm_fmu.errors.WorkerDied` naming the exit code or signal;
* a new worker is started if there is work left;
* after :data:`GIVE_UP` workers in a row died running a chunk, none finishing one in between
  (an FMU that crashes on every run), every run not yet finished is its error row.

So a worker killed from outside costs one chunk's re-run and changes no row, and a run that kills
its worker every time is found and reported without losing the others.  An initialiser that raises
in a worker (the FMU cannot be loaded there) raises here, as it does in a serial study.  Ctrl-C
(or any error) in the parent terminates the workers (SIGTERM: each removes the FMUs it
extracted) and propagates; at the end each worker is told to stop, removes the FMUs it extracted and
exits at once (:func:`_leave`).
"""
from __future__ import annotations

import multiprocessing as mp
import pickle
import signal
from collections import deque
from dataclasses import dataclass, field
from multiprocessing.connection import wait
from typing import Any, Callable, NoReturn, Sequence

from ..errors import SoftArmError, WorkerDied

__all__ = ["GIVE_UP", "PREFETCH", "RETRIES", "run_chunks"]

#: Chunks a worker holds at a time: the one it runs and the next.
PREFETCH = 2
#: Times a run is run again after a worker died on it (then it is its error row).
RETRIES = 1
#: Workers in a row that die running a chunk, none finishing one in between, after which the
#: rest of the study is error rows (an FMU that crashes every run: not twice every run's start).
GIVE_UP = 3

Chunk = Sequence[tuple[int, Any]]  # (task index, task)


def _worker_main(conn: Any, fn: Callable, error_row: Callable, init_args: tuple) -> None:
    """A worker: initialise (see ``executors._pool_init``), then run each chunk received and send
    its rows back, until told to stop (``None``) or the parent is gone."""
    from .executors import _pool_init, call_task

    try:
        _pool_init(*init_args)
    except BaseException as exc:  # noqa: BLE001 - the parent raises it
        conn.send(("init-error", _portable(exc)))
        return
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):  # the parent ended
            return
        if msg is None:
            _leave()
        cid, items = msg
        conn.send((cid, [(i, call_task(fn, task, error_row)) for i, task in items]))


def _leave() -> NoReturn:
    """End a worker told to stop: remove the FMUs it extracted, flush its output, and exit without
    the interpreter's teardown (freeing every module and the FMUs' libraries), which took the
    parent's join 50-90 ms at the end of every study, as ``multiprocessing`` ends a forked child."""
    import os
    import sys

    from ..fmi.extract import remove_extracted

    remove_extracted()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, OSError, ValueError):  # closed or replaced
            pass
    os._exit(0)


def _portable(exc: BaseException) -> BaseException:
    """``exc`` if it survives pickling, else a :class:`SoftArmError` with its type and message."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:  # noqa: BLE001 - any failure to pickle
        return SoftArmError(f"{type(exc).__name__}: {exc}")


def _exit_text(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


@dataclass(eq=False)
class _Worker:
    process: Any
    conn: Any
    sent: deque = field(default_factory=deque)  # chunk ids sent, in order: the first one runs


def run_chunks(chunks: Sequence[Chunk], fn: Callable, error_row: Callable, init_args: tuple, workers: int,
               deliver: Callable[[int, dict], None], retries: int = RETRIES) -> None:
    """Run every chunk's tasks in ``workers`` spawned processes; ``deliver(index, row)`` each row in
    this process as its chunk comes back (see the module docstring).

    Parameters
    ----------
    chunks : sequence of sequences of (index, task)
    fn, error_row : callables
        Module-level (pickled by reference): ``fn(task) -> row``, ``error_row(task, exc) -> row``.
    init_args : tuple
        The arguments of ``executors._pool_init`` in each worker: ``(init, fmu_path, params, files)``.
    workers : int
        Processes at a time.
    retries : int
        Runs again of a run a worker died on, before it is its error row.
    """
    ctx = mp.get_context("spawn")
    work = [list(c) for c in chunks]  # grows when a chunk is split into single runs
    queue: deque[int] = deque(range(len(work)))
    deaths: dict[int, int] = {}
    pool: list[_Worker] = []
    streak = 0  # workers that died running a chunk since a chunk was last finished

    def start() -> _Worker:
        parent, child = ctx.Pipe()
        p = ctx.Process(target=_worker_main, args=(child, fn, error_row, init_args), daemon=True,
                        name="softarm-worker")
        p.start()
        child.close()
        w = _Worker(p, parent)
        pool.append(w)
        return w

    def feed(w: _Worker) -> None:
        # a next chunk ahead only while there is one for every worker: the last ones go to whichever
        # asks first, so that none waits at the end while another still holds two
        while queue and (not w.sent or (len(w.sent) < PREFETCH and len(queue) >= len(pool))):
            try:
                w.conn.send((queue[0], work[queue[0]]))
            except OSError:  # it died after its last result: wait() finds its end
                return
            w.sent.append(queue.popleft())

    def give_up(code: int | None) -> None:
        exc = WorkerDied(f"{streak} worker processes in a row died running their runs ({_exit_text(code)}), "
                         "none finishing one in between: this run was not run")
        for x in pool:  # what the others hold becomes error rows too
            x.process.terminate()
            x.process.join()
            queue.extend(x.sent)
        pool.clear()
        for cid in queue:
            for i, task in work[cid]:
                deliver(i, error_row(task, exc))
        queue.clear()

    def died(w: _Worker) -> None:
        nonlocal streak
        pool.remove(w)
        w.conn.close()
        w.process.join()
        if w.sent:
            streak += 1
            running = w.sent.popleft()
            queue.extendleft(reversed(w.sent))  # held, not started: as they were
            n = deaths.get(running, 0) + 1
            items = work[running]
            if len(items) > 1:  # which run was it? each alone from now on
                ids = []
                for item in items:
                    work.append([item])
                    deaths[len(work) - 1] = n
                    ids.append(len(work) - 1)
                queue.extendleft(reversed(ids))
            elif n > retries:
                i, task = items[0]
                deliver(i, error_row(task, WorkerDied(
                    f"the worker process running it died ({_exit_text(w.process.exitcode)}), "
                    f"{n} time{'s' if n > 1 else ''}")))
            else:
                deaths[running] = n
                queue.appendleft(running)
            if streak >= GIVE_UP:
                give_up(w.process.exitcode)
                return
        if queue and len(pool) < workers:
            feed(start())

    try:
        for _ in range(min(workers, len(work))):
            feed(start())
        while queue or any(w.sent for w in pool):
            ends = {w.conn: w for w in pool}
            ends.update({w.process.sentinel: w for w in pool})
            ready = wait(list(ends))
            for obj in sorted(ready, key=lambda o: o is not ends[o].conn):  # pipes before sentinels
                w = ends[obj]
                if w not in pool:
                    continue
                if obj is w.conn:
                    try:
                        msg = w.conn.recv()
                    except (EOFError, OSError):
                        died(w)
                        continue
                    if msg[0] == "init-error":
                        raise msg[1]
                    cid, rows = msg
                    w.sent.popleft()
                    streak = 0
                    for i, row in rows:
                        deliver(i, row)
                    feed(w)
                elif not w.conn.poll():  # ended, with nothing more to read
                    died(w)
        for w in pool:
            try:
                w.conn.send(None)  # the workers end normally and remove their extracted FMUs
            except OSError:  # one that died idle
                pass
        for w in pool:
            w.process.join()
    except BaseException:
        for w in pool:  # Ctrl-C or an error: stop them now (SIGTERM cleans up)
            if w.process.is_alive():
                w.process.terminate()
        for w in pool:
            w.process.join()
        raise
