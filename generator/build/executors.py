"""Where a build's tasks run: a local process pool or Dask distributed, behind one protocol.

Both take ``submit(fn, *args)`` and return futures; the build waits with ``wait_any``,
reads each finished future with ``outcome`` (``"ok"``, ``"lost"``: requeue, ``"error"``),
stops a task past its wall limit with ``kill`` and, where a kill breaks the other tasks
too (``kill_breaks_others``: the pool), requeues them and calls ``recover``.  Local worker
processes (the pool's, a ``local`` Dask cluster's) die with the driver (``generator/lifeline.py``).
"""

from __future__ import annotations

import concurrent.futures as cf
import os
import signal
from pathlib import Path
from typing import Any, Protocol

from gaitlib.generator import lifeline

CONNECT_TIMEOUT_S = 5.0  # how long a build waits for its Dask scheduler before it gives up


class SchedulerUnreachable(OSError):
    """The Dask scheduler at the address given does not answer; the message names the address."""


def _check_reachable(address: str) -> None:
    """Refuse at once a TCP address where nothing listens (Dask itself would retry for 30 s)."""
    import socket

    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        proto, loc = parse_address(address)
        host, port = parse_host_port(loc)
    except (ValueError, TypeError) as e:
        raise SchedulerUnreachable(f"--scheduler {address!r} is not a scheduler address such as "
                                   f"tcp://HOST:8786 ({e})") from None
    if proto not in ("tcp", "tls"):
        return
    try:
        socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as e:
        raise SchedulerUnreachable(f"--scheduler {address!r}: nothing answers at {host}:{port} "
                                   f"({e.strerror or e}); is the Dask scheduler running?") from None


class Executor(Protocol):
    kind: str  # "pool" | "dask"
    workers: int  # tasks that run at once
    kill_breaks_others: bool  # killing one task's worker loses every task in flight (requeue, then recover)

    def submit(self, fn, *args) -> Any: ...

    def wait_any(self, futures, timeout: float) -> set: ...

    def outcome(self, fut) -> tuple[str, Any]: ...

    def kill(self, fut, pid: int | None) -> None: ...

    def recover(self) -> None: ...

    def close(self, wait: bool = True) -> None: ...


class PoolExecutor:
    """A local process pool (spawn); a worker over its time limit is killed and the pool rebuilt."""

    kind = "pool"
    kill_breaks_others = True

    def __init__(self, workers: int):
        import multiprocessing as mp

        self.workers = workers
        self._ctx = mp.get_context("spawn")
        self._pool = self._new_pool()

    def _new_pool(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=self._ctx,
                                      initializer=lifeline.die_with_parent)

    def submit(self, fn, *args):
        return self._pool.submit(fn, *args)

    def wait_any(self, futures, timeout: float):
        done, _ = cf.wait(list(futures), timeout=timeout, return_when=cf.FIRST_COMPLETED)
        return done

    @staticmethod
    def outcome(fut):
        """("ok", value) | ("lost", message): the worker died (requeue) | ("error", message)."""
        try:
            return "ok", fut.result()
        except cf.process.BrokenProcessPool as e:
            return "lost", f"worker process died: {e}"
        except Exception as e:
            return "error", f"{type(e).__name__}: {e}"

    def kill(self, fut, pid: int | None) -> None:
        if pid:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        fut.cancel()

    def recover(self) -> None:
        """After a kill the pool is broken: make a fresh one."""
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._pool = self._new_pool()

    def close(self, wait: bool = True) -> None:
        self._pool.shutdown(wait=wait, cancel_futures=True)


class DaskExecutor:
    """Dask distributed: an existing scheduler (address) or a LocalCluster ("local")."""

    kind = "dask"
    kill_breaks_others = False

    def __init__(self, scheduler: str, workers: int):
        from dask.distributed import Client, LocalCluster

        self._cluster = None
        root = str(Path(__file__).resolve().parents[2])  # the checkout, as before the build package
        os.environ["PYTHONPATH"] = root + (os.pathsep + os.environ["PYTHONPATH"] if os.environ.get("PYTHONPATH") else "")
        if scheduler == "local":
            # its worker processes die with this driver (the nannies run in this process: not them)
            self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                         dashboard_address=None, preload=[lifeline.__name__])
            self.client = Client(self._cluster)
        else:
            _check_reachable(scheduler)
            try:
                self.client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError) as e:
                raise SchedulerUnreachable(f"--scheduler {scheduler!r}: no Dask scheduler answered within "
                                           f"{CONNECT_TIMEOUT_S:g} s ({e})") from None
        self.workers = max(1, sum(w.get("nthreads", 1) for w in self.client.scheduler_info()["workers"].values()))

    def submit(self, fn, *args):
        return self.client.submit(fn, *args, pure=False)

    def wait_any(self, futures, timeout: float):
        from dask.distributed import wait
        from distributed.utils import TimeoutError as DTimeout

        futures = list(futures)
        try:
            done, _ = wait(futures, timeout=timeout, return_when="FIRST_COMPLETED")
        except (DTimeout, TimeoutError):
            return set()
        return set(done)

    @staticmethod
    def outcome(fut):
        try:
            return "ok", fut.result()
        except Exception as e:
            name = type(e).__name__
            return ("lost" if name == "KilledWorker" else "error"), f"{name}: {e}"

    def kill(self, fut, pid: int | None) -> None:
        fut.cancel()  # a running task cannot be stopped: its worker finishes it and the result is dropped

    def recover(self) -> None:
        pass

    def close(self, wait: bool = True) -> None:
        # ``wait`` has no meaning here: a task running on a worker finishes there, unused
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(workers: int = 1, scheduler: str | None = None) -> Executor:
    return DaskExecutor(scheduler, workers) if scheduler else PoolExecutor(workers)
