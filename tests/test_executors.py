"""Where a study's runs execute (no Dask needed): the chunks a pool and Dask hand out."""
from __future__ import annotations

import multiprocessing.pool

import pytest

from softarm_fmu.studies import executors
from softarm_fmu.studies.executors import MAX_CHUNK, chunk_size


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


def test_the_pool_hands_out_chunks_of_chunk_size(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    """A pool process gets chunk_size(...) tasks at a time (one round trip each), and the rows
    come back in task order whatever the chunks."""
    seen: list[int] = []
    real = multiprocessing.pool.Pool.imap_unordered

    def spy(self, func, iterable, chunksize=1):  # noqa: ANN001 - the Pool method's signature
        seen.append(chunksize)
        return real(self, func, iterable, chunksize)

    monkeypatch.setattr(multiprocessing.pool.Pool, "imap_unordered", spy)
    tasks = [[("i", i)] for i in range(200)]  # dict(task) is the row
    rows = executors.run_tasks(dict, tasks, tmp_path / "unused.fmu", init=None, error_row=executors.bench_error_row,
                               workers=2, progress=False, granule=2)
    assert rows == [{"i": i} for i in range(200)]
    assert seen == [12]  # 200 runs // (8 chunks x 2 workers) = 12, a multiple of 2
