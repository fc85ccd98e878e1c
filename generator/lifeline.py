"""Worker processes die with their driver: a parent-death signal and a watchdog.

A build's workers (the process pool's, a ``local`` Dask cluster's nannies and workers) are
children of the driver.  If the driver is killed (``kill -9``, OOM), nothing would stop
them: each would finish its solve at full CPU and then idle forever.  ``die_with_parent()``
runs first in each worker: on Linux it asks the kernel for SIGKILL when the parent dies
(``prctl(PR_SET_PDEATHSIG)``, through ctypes), and on every OS it starts a watchdog thread
that kills the process once ``os.getppid()`` changes (the parent died and the process was
re-parented).  ``dask_setup`` is the Dask preload hook that does the same in a ``local``
cluster's workers (their nannies run inside the driver, so the workers are its children).
Remote Dask workers belong to their cluster and are not touched.  The server's checker
process (``server/checker.py``) arms it too.  Standard library only, so a process can arm it
without importing the build.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
from typing import Any

__all__ = ["WATCH_INTERVAL_S", "dask_setup", "die_with_parent"]

PR_SET_PDEATHSIG = 1  # linux/prctl.h
WATCH_INTERVAL_S = 1.0
_armed = False  # die_with_parent() ran in this process


def _parent_death_signal() -> bool:
    """Linux: SIGKILL to this process when the thread that forked it exits; False elsewhere or on failure."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch(parent: int) -> None:
    while True:
        time.sleep(WATCH_INTERVAL_S)
        if os.getppid() != parent:
            os.kill(os.getpid(), signal.SIGKILL)


def die_with_parent() -> None:
    """Make this process die when its parent does (see the module docstring); idempotent per process."""
    global _armed
    if _armed:
        return
    _armed = True
    parent = os.getppid()
    _parent_death_signal()
    if os.getppid() != parent:  # the parent died before the signal was armed
        os.kill(os.getpid(), signal.SIGKILL)
    threading.Thread(target=_watch, args=(parent,), name="gaitlib-lifeline", daemon=True).start()


def dask_setup(server: Any) -> None:
    """The Dask preload hook (``preload`` of a LocalCluster: its workers, never the driver)."""
    die_with_parent()
