"""The checker: a replacement library validated and warmed in a process of its own.

Before a hot reload swaps a new version in, the file is checked completely
(``Library.validate`` and ``verify``: the index, every gait's digest, every dataset read),
and the answers the old version had cached are computed from it (``LibraryHolder._prepare``),
so the clients do not all miss an empty cache after the swap.  In the server's process
that work would hold the GIL (h5py holds it during every HDF5 call) for as long as it
takes -- about 14 s for a 300-gait library -- and every request, ``/api/health``
included, would wait for it.  Here it runs in a child process at a lower priority
(``nice`` +5, in a session of its own) and sends back only the answers as bytes (:class:`Prepared`); a check that
does not finish within its timeout (a read stuck on a damaged file) is killed.

The child is spawned on first use by the checker's own long-lived thread (its
parent-death signal is tied to the thread that started it; a daemon, so a stuck check
never holds the server's exit) and dies with the server
(``die_with_parent``: parent-death signal and watchdog).  What it is asked to run must be
picklable: module-level functions and ``functools.partial`` of them (the routes' recipes).
No FastAPI here: plain ``multiprocessing`` + ``library``.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
import threading
from collections.abc import Callable, Hashable
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from gaitlib.library.reader import Library

# No numpy, h5py or library import at the top: the child imports this module before it has lowered
# its priority (``_serve``), so the imports are made in the functions that need them.

__all__ = ["CheckFailed", "Checker", "Prepared", "check_and_warm", "shared_checker"]

Recipe = Callable[[Any], bytes]  # make(version) -> the encoded answer
NICE = 5  # the checker's priority below the server's (niceness added)


class CheckFailed(Exception):
    """The checker could not say whether the file is valid (it died, or timed out)."""


@dataclass
class Prepared:
    """What the checker sends back for a valid file: the version's memo and its warmed answers."""

    signature: tuple[int, int, int, int]
    memo: dict[str, Any] = field(default_factory=dict)
    bodies: list[tuple[Hashable, bytes]] = field(default_factory=list)


@dataclass
class _Version:
    """The little of a ``LoadedLibrary`` that warm-up functions read in the child: the library, its memo."""

    library: Library
    memo: dict[str, Any] = field(default_factory=dict)


def _of_fd(fd: int) -> tuple[int, int, int, int] | None:
    try:
        st = os.fstat(fd)
    except OSError:
        return None
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


def check_and_warm(path: str, signature: tuple[int, int, int, int], on_load: Callable[[Any], None] | None,
                   recipes: list[tuple[Hashable, Recipe]], budget_s: float) -> Prepared | None:
    """In the child: validate the file at ``path`` completely (LibraryError naming the damage
    otherwise), then run ``on_load`` and the recipes on it (for at most ``budget_s``; a recipe
    that raises is skipped).  None if the file is not, or no longer, the one of ``signature``."""
    import time

    from gaitlib.library.reader import Library, LibraryError

    fd = os.open(path, os.O_RDONLY)
    try:
        if _of_fd(fd) != signature:
            return None
        with Library(Path(path)) as lib:
            lib.validate()
            rep = lib.verify()
            if not rep["intact"]:
                errors = [d["error"] for d in rep["damaged"]]
                raise LibraryError("; ".join(errors[:3]) + (f" (and {len(errors) - 3} more)" if len(errors) > 3 else ""))
            v = _Version(lib)
            if on_load is not None:
                on_load(v)
            out = Prepared(signature, v.memo)
            deadline = time.monotonic() + budget_s
            for key, make in recipes:
                if time.monotonic() > deadline:
                    break
                try:
                    out.bodies.append((key, make(v)))
                except Exception:  # e.g. that gait is not in the new file: its request will say so
                    continue
        return out if _of_fd(fd) == signature else None  # a write updates mtime before the data
    finally:
        os.close(fd)


def _serve(conn: Any) -> None:
    """The child's loop: run each job ``(fn, args)`` received, send back ``("ok", result)`` or
    ``("error", is_library_error, message)``; ``None`` ends it."""
    try:
        os.setsid()  # a session of its own: Linux schedules each session as a group (autogroup), so the
        # check does not take its CPU from the server's share; it still dies with the server (below)
        os.nice(NICE)  # the server's requests come first (before any heavy import)
    except OSError:
        pass
    from gaitlib.generator.lifeline import die_with_parent

    die_with_parent()
    import fastapi  # noqa: F401 - the heavy part of what the recipes import, imported before any job
    import gaitlib.generator.families  # noqa: F401
    import gaitlib.library.interpolate  # noqa: F401
    from gaitlib.library.reader import LibraryError
    while True:
        try:
            job = conn.recv()
        except EOFError:
            return
        if job is None:
            return
        fn, args = job
        try:
            conn.send(("ok", fn(*args)))
        except Exception as e:
            conn.send(("error", isinstance(e, LibraryError), str(e) if isinstance(e, LibraryError) else
                       f"{type(e).__name__}: {e}"))


class Checker:
    """One checker process and the daemon thread that talks to it (see the module docstring)."""

    def __init__(self) -> None:
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()  # (fn, args, timeout_s, future) or None
        self._proc: Any = None
        self._conn: Any = None
        self._thread = threading.Thread(target=self._loop, name="library-checker", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        """The checker's thread: it starts the child (whose parent-death signal is tied to it) and runs
        the jobs; a daemon, so a check stuck at shutdown does not hold the server's exit."""
        while True:
            job = self._jobs.get()
            if job is None:
                self._stop()
                return
            fn, args, timeout_s, fut = job
            try:
                fut.set_result(self._ensure_started() if fn is None else self._exchange(fn, args, timeout_s))
            except BaseException as e:
                fut.set_exception(e)

    def _start(self) -> None:
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child,), name="gaitlib-checker", daemon=True)
        self._proc.start()
        child.close()

    def _stop(self) -> None:
        if self._proc is not None:
            self._proc.kill()
            self._proc.join(5)
            self._conn.close()
        self._proc = self._conn = None

    def _ensure_started(self) -> None:
        if self._proc is None or not self._proc.is_alive():
            self._stop()
            self._start()

    def _submit(self, fn: Callable[..., Any] | None, args: tuple = (), timeout_s: float = 0.0) -> Future:
        fut: Future = Future()
        self._jobs.put((fn, args, timeout_s, fut))
        return fut

    def start(self) -> None:
        """Start the child now, without waiting (the holder does when it first sees a change, so the
        child's imports overlap the settling)."""
        self._submit(None)

    def _exchange(self, fn: Callable[..., Any], args: tuple, timeout_s: float) -> Any:
        """On the checker's thread: one job through the child (started if needed)."""
        self._ensure_started()
        try:
            self._conn.send((fn, args))
            if not self._conn.poll(timeout_s):
                self._stop()
                raise CheckFailed(f"the check did not finish within {timeout_s:g} s (a read stuck on a damaged file?)")
            reply = self._conn.recv()
        except (EOFError, OSError) as e:
            self._stop()
            raise CheckFailed(f"the checker process died ({type(e).__name__})") from None
        if reply[0] == "ok":
            return reply[1]
        from gaitlib.library.reader import LibraryError

        _, named, message = reply
        raise LibraryError(message) if named else CheckFailed(message)

    def run(self, fn: Callable[..., Any], *args: Any, timeout_s: float = 600.0) -> Any:
        """``fn(*args)`` in the child; its LibraryError re-raised as one, any other failure as CheckFailed."""
        return self._submit(fn, args, timeout_s).result()

    def close(self) -> None:
        """Stop the child and the thread (after the jobs already queued)."""
        self._jobs.put(None)
        self._thread.join(30)


_SHARED: Checker | None = None
_SHARED_LOCK = threading.Lock()


def shared_checker() -> Checker:
    """The process's checker (one child for every holder of this process), made on first use."""
    global _SHARED
    with _SHARED_LOCK:
        if _SHARED is None:
            _SHARED = Checker()
        return _SHARED
