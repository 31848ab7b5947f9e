"""Where a build's jobs run: one small interface, a local process pool behind it.

A build only ``submit``s plain functions of picklable arguments and waits on the returned
futures (``concurrent.futures.Future``: ``result()``); an executor for a cluster (Ray, say)
needs only these two methods and ``shutdown``. Jobs write their own output files, so nothing
large comes back through the executor.
"""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import os
import signal
import sys
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Protocol


class Executor(Protocol):
    def submit(self, fn: Callable, /, *args) -> Future: ...

    def shutdown(self, cancel: bool = False) -> None: ...


_PR_SET_PDEATHSIG = 1


def _init_worker() -> None:
    """Workers leave Ctrl-C to the main process (which stops them), die with it however it
    dies (an orphan would go on writing into a folder the next run is cleaning), and give way
    to it: it hands out the work."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        if os.getppid() == 1:  # the parent died before prctl took effect
            os._exit(1)
    os.nice(5)


class LocalExecutor:
    """``workers`` forked processes on this machine. A worker that dies (killed, out of
    memory) breaks the pool: every pending future then raises ``BrokenProcessPool``."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self._pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("fork"),
                                         initializer=_init_worker)

    def submit(self, fn: Callable, /, *args) -> Future:
        return self._pool.submit(fn, *args)

    def shutdown(self, cancel: bool = False) -> None:
        """Wait for the workers to finish; ``cancel``: stop them now (pending jobs dropped,
        running ones killed, leaving only files their shards' records do not list)."""
        if cancel:
            processes = list((self._pool._processes or {}).values())  # no public handle in 3.11
            self._pool.shutdown(wait=False, cancel_futures=True)
            for p in processes:
                p.terminate()
            for p in processes:
                p.join()
        else:
            self._pool.shutdown(wait=True)

    def __enter__(self) -> LocalExecutor:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.shutdown(cancel=exc_type is not None)
