"""Where runs execute: in this process, a local process pool (spawn), or a Dask cluster.

All three are concurrent.futures-style executors (``submit(fn, *args).result()``);
experiments split their runs into chunks and submit one job per chunk, so the
numbers do not depend on where the chunks ran (every run is independent and
bit-identical alone or in a batch).
"""
from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager


@contextmanager
def executor(workers: int = 1, dask: str | None = None):
    """Yield (executor or None, number of chunks to split the work into)."""
    if dask:
        try:
            from distributed import Client
        except ImportError:
            raise SystemExit("error: --dask needs the 'distributed' package (pip install 'dask[distributed]')") from None
        try:
            client = Client(dask, timeout=os.environ.get("EPUCK_DASK_CONNECT_TIMEOUT", "20s"))
        except OSError as exc:
            raise SystemExit(f"error: cannot reach the Dask scheduler at {dask}: {exc}") from None
        try:
            n = max(1, sum(client.nthreads().values()))
            yield client.get_executor(), n
        finally:
            client.close()
    elif workers > 1:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
        try:
            yield pool, workers
        finally:
            pool.shutdown(cancel_futures=True)
    else:
        yield None, 1
