"""Where a build's jobs run: one small interface, with a local process pool and a Ray cluster
behind it.

A build only ``submit``s plain functions of picklable arguments and waits on the returned
futures (``concurrent.futures.Future``: ``result()``). Jobs write their own output files into
the staging folder and return a small summary, so nothing large comes back through the
executor; on a cluster that folder must be on a filesystem every node shares
(``check_nodes`` makes sure before any work; docs/scale-out.md says why shards are not
shipped back through Ray's object store instead).

An executor is registered by name in ``EXECUTORS`` (``--executor``) and made by
``open_executor(config)``; the build never branches on which one it has.
"""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import os
import signal
import socket
import sys
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import TYPE_CHECKING, Protocol

from ..errors import PanoError, first_line

if TYPE_CHECKING:
    from .config import BuildConfig

RAY_INSTALL = "pip install 'pano[ray]'"


class WorkerLost(Exception):
    """A job's process or machine died (killed, out of memory, a node lost) and the executor
    did not redo it; the build's finished shards are kept."""


class Executor(Protocol):
    workers: int
    """Jobs that run at once: the build keeps a few times this many in flight."""

    def submit(self, fn: Callable, /, *args) -> Future:
        """Run ``fn(*args)`` somewhere; the future raises what ``fn`` raised (``WorkerLost`` /
        ``BrokenProcessPool`` where the process running it died)."""

    def check_nodes(self, probe: Callable, /, *args) -> None:
        """Run ``probe(*args)`` on every machine jobs may run on, before any work: it returns
        what that machine lacks (None: nothing); any problem raises ``PanoError`` naming the
        machine."""

    def shutdown(self, cancel: bool = False) -> None:
        """Wait for the running jobs (``cancel``: stop them now, pending ones dropped)."""


_PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """In a pool's worker process: die with the process that started it, however that one
    dies (killed too, on Linux). An orphan would go on writing into a folder the next run is
    cleaning, or sit on its memory waiting for work that never comes. A no-op in a main
    process, so an initializer that also runs in-process can call it."""
    parent = mp.parent_process()
    if parent is None or not sys.platform.startswith("linux"):
        return
    ctypes.CDLL(None).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent.pid:  # the parent died before prctl took effect
        os._exit(1)


def _init_worker() -> None:
    """Workers leave Ctrl-C to the main process (which stops them), die with it however it
    dies, and give way to it: it hands out the work."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent()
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

    def check_nodes(self, probe: Callable, /, *args) -> None:
        """Nothing to check: the workers are forks of this process and see what it sees."""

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


def _reachable(address: str) -> None:
    """Refuse at once a ``HOST:PORT`` nothing answers at (Ray itself would retry for
    minutes); ``auto`` is left to Ray, which says when no cluster runs here."""
    if address == "auto":
        return
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise PanoError(f"--ray-address must be auto or HOST:PORT, got {address!r}")
    try:
        socket.create_connection((host, int(port)), timeout=5).close()
    except OSError as exc:
        raise PanoError(f"no Ray cluster answers at {address} ({exc.strerror or exc}); start "
                        "one with `ray start --head` or leave --ray-address out to run Ray "
                        "here") from None


def pano_job(fn: Callable, *args):
    """A Ray task's body: ``fn(*args)`` (one remote function serves every job)."""
    return fn(*args)


class RayExecutor:
    """Jobs as Ray tasks of ``cpus_per_task`` CPUs each, on the cluster at ``address``
    (``auto``: the one ``ray start`` made on this machine; ``HOST:PORT``: its head) or, with no
    address, on a local Ray started here with every core (and stopped at the end).

    Ray redoes a task whose worker process or node died (``RETRIES`` times); past that the
    future raises ``WorkerLost``. A redone shard rewrites its ``.partial`` files from the
    start, and only a whole shard writes its record, so nothing half-written is ever taken."""

    RETRIES = 3

    def __init__(self, address: str | None = None, cpus_per_task: float = 1.0) -> None:
        try:
            import ray
        except ImportError:
            raise PanoError(f"--executor ray needs Ray: {RAY_INSTALL}") from None
        import logging

        self._ray = ray
        self._started = not ray.is_initialized()
        if self._started:
            if address is None:
                from .config import default_workers

                ray.init(num_cpus=default_workers(), include_dashboard=False,
                         logging_level=logging.WARNING)
            else:
                _reachable(address)
                try:
                    ray.init(address=address, logging_level=logging.WARNING)
                except (ConnectionError, ValueError, RuntimeError) as exc:  # auth, version
                    raise PanoError(f"cannot join the Ray cluster at {address}: "
                                    f"{first_line(exc)}") from None
        cpus = ray.cluster_resources().get("CPU", 0)
        if cpus < cpus_per_task:
            self.shutdown()
            raise PanoError(f"the Ray cluster has {cpus:g} CPU(s), fewer than --cpus-per-task "
                            f"{cpus_per_task:g}")
        self.workers = int(cpus // cpus_per_task)
        self.cpus_per_task = cpus_per_task
        self._task = ray.remote(num_cpus=cpus_per_task, max_retries=self.RETRIES)(pano_job)
        self._inflight: dict = {}  # ObjectRef -> the Future handed out

    def submit(self, fn: Callable, /, *args) -> Future:
        ref = self._task.remote(fn, *args)
        out: Future = Future()
        self._inflight[ref] = out
        ref.future().add_done_callback(lambda f: self._settle(ref, f, out))
        return out

    def _settle(self, ref, done: Future, out: Future) -> None:
        """Hand the task's outcome to ``out``: its result, the job's own exception (a
        ``PanoError`` stays one), or ``WorkerLost`` where Ray gave up on the process."""
        from ray import exceptions as rx

        self._inflight.pop(ref, None)
        if out.done():  # cancelled by shutdown
            return
        try:
            out.set_result(done.result())
        except rx.RayTaskError as exc:
            out.set_exception(exc.cause if isinstance(exc.cause, Exception) else exc)
        except (rx.WorkerCrashedError, rx.NodeDiedError, rx.OutOfMemoryError,
                rx.ObjectLostError, rx.LocalRayletDiedError) as exc:
            out.set_exception(WorkerLost(first_line(exc)))
        except BaseException as exc:  # cancelled, or Ray itself went away
            out.set_exception(WorkerLost(f"{type(exc).__name__}: {exc}"))

    def check_nodes(self, probe: Callable, /, *args) -> None:
        """``probe(*args)`` once on each alive node with CPUs (pinned to it), all at once."""
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        ray = self._ray
        nodes = [n for n in ray.nodes() if n.get("Alive") and n["Resources"].get("CPU", 0)]
        task = ray.remote(num_cpus=0, max_retries=0)(pano_job)
        refs = {n["NodeManagerAddress"]: task.options(
            scheduling_strategy=NodeAffinitySchedulingStrategy(n["NodeID"], soft=False)
        ).remote(probe, *args) for n in nodes}
        problems = []
        for address, ref in refs.items():
            try:
                problem = ray.get(ref)
            except ray.exceptions.RayError as exc:
                problem = first_line(exc)
            if problem:
                problems.append(f"node {address}: {problem}")
        if problems:
            raise PanoError("the Ray cluster cannot run this build: " + "; ".join(problems))

    def shutdown(self, cancel: bool = False) -> None:
        """Wait for the tasks in flight (``cancel``: kill them), then stop Ray if it was
        started here (a cluster reached by address goes on)."""
        ray = self._ray
        refs = list(getattr(self, "_inflight", {}))
        if cancel:
            for ref in refs:
                ray.cancel(ref, force=True)
            for out in list(self._inflight.values()):
                out.cancel()  # still pending (never set running): its waiters see it cancelled
        elif refs:
            ray.wait(refs, num_returns=len(refs))
        if self._started:
            ray.shutdown()

    def __enter__(self) -> RayExecutor:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.shutdown(cancel=exc_type is not None)


# ``--executor`` name -> how a config makes it
EXECUTORS: dict[str, Callable[[BuildConfig], Executor]] = {
    "pool": lambda config: LocalExecutor(config.workers),
    "ray": lambda config: RayExecutor(config.ray_address, config.cpus_per_task),
}


def open_executor(config: BuildConfig) -> Executor:
    """The executor the config names (a context manager: leaving it shuts it down)."""
    return EXECUTORS[config.executor](config)


LOST = (BrokenProcessPool, WorkerLost)  # what a future raises when its worker died
