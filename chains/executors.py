"""Where runs execute: in this process, a local process pool (spawn), or a Dask cluster.

All three are concurrent.futures-style executors (``submit(fn, *args).result()``);
experiments split their runs into chunks and submit one job per chunk, so the
numbers do not depend on where the chunks ran (every run is independent and
bit-identical alone or in a batch).
"""
from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager

PARENT_POLL_S = 0.5


def _watch_parent(parent: int) -> None:
    """In a worker: exit as soon as the process that started it is gone (a SIGKILLed run must not leave
    workers computing for nobody; once they exit, multiprocessing's resource tracker sees its pipe close
    and exits too). Polling getppid is portable; the parent's SIGKILL cannot be caught to tell them."""
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


def _init_worker(parent: int) -> None:
    # Ctrl-C reaches the whole process group: the parent alone handles it (one message, no worker tracebacks).
    # The worker was started with SIGINT blocked (``_started``), so no Ctrl-C can land before this line.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True, name="parent-watch").start()


def _ready() -> None:
    """A no-op job: its result means one worker has run ``_init_worker``."""


def _started(pool: ProcessPoolExecutor, workers: int) -> None:
    """Start every worker now, with SIGINT blocked in this thread: a child inherits the blocked signal
    mask through spawn's fork and exec, so a Ctrl-C during a worker's start-up waits for its initializer
    (which ignores it) instead of raising a KeyboardInterrupt traceback in the worker. A Ctrl-C here
    reaches this process when the mask is restored."""
    if not hasattr(signal, "pthread_sigmask"):
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        for job in [pool.submit(_ready) for _ in range(workers)]:      # ProcessPoolExecutor spawns one per submit
            job.result()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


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
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_init_worker, initargs=(os.getpid(),))
        try:
            _started(pool, workers)
            yield pool, workers
        except BaseException:
            # interrupted or failed: stop the workers now rather than wait for their running chunks
            for process in list(getattr(pool, "_processes", {}).values()):
                process.terminate()
            pool.shutdown(wait=True, cancel_futures=True)
            raise
        pool.shutdown(cancel_futures=True)
    else:
        yield None, 1
