"""Polish and check on demand for the REST lookup (issue 16 items 3 and 5).

``polish=true`` solves DIRCON at the exact query point (``generator.polish``) and answers with
that gait once the independent check passed; ``check=true`` runs the independent dense check
(``generator.blend_check``, not the simulation) on the answer at its exact point.  Both need
the solve extra (Drake, CasADi).  :class:`Solvers` is the app's access to them:

* at start it imports the solver stack in the server's thread (``load``: Drake's extension
  modules must not be imported from two threads at once), then builds each family's IPOPT
  solver in a background thread at low priority (``warm_up``, ``generator.polish.prebuild``),
  so the first polish does not pay for it; a server installed without the solve extra answers
  such requests with a 409 that says which extra to install;
* polishes are CPU-bound and take seconds: one runs at a time (``POLISH_SLOTS``), at most
  ``POLISH_QUEUE`` wait behind it, beyond that a 503 with Retry-After;
* answers are cached per library version (in the version's bounded LRU cache, so a reload
  drops them); failures are not cached.
The library is read up front in the read pool (``generator.polish.prepare``, with its
deadline and the in-place-change guard); the solve itself touches no file.
"""

from __future__ import annotations

import asyncio
import os
import threading
from collections.abc import Callable
from typing import Any, TypeVar

from gaitlib.server.errors import ApiError
from starlette.concurrency import run_in_threadpool

__all__ = ["POLISH_QUEUE", "POLISH_SLOTS", "Solvers", "terrain_at"]

POLISH_SLOTS = 1  # polishes at a time (each keeps a core busy for seconds)
POLISH_QUEUE = 4  # polishes waiting behind them, at most
T = TypeVar("T")


class Solvers:
    """The solver stack for polish and check (see the module docstring)."""

    def __init__(self) -> None:
        self.ready = threading.Event()
        self.unavailable: str | None = None  # why polish and check cannot run ("" unknown yet)
        self._slots = asyncio.Semaphore(POLISH_SLOTS)
        self._checks = asyncio.Semaphore(2)
        self.waiting = 0
        self.built: dict[str, float | str] = {}  # family -> seconds its solver took to build, or why not
        self._stop = threading.Event()  # set by ``close``: the warm-up builds no further family
        self._warm: threading.Thread | None = None

    def load(self) -> None:
        """Import the solver stack, in the calling thread (the server's, at start, before anything
        else imports it: Drake's extension modules must not be imported from two threads at
        once), and build the robot model; or record why it is unavailable."""
        try:
            from gaitlib.generator import blend_check, guess, nlp, pipeline, polish, transcription  # noqa: F401
            from gaitlib.generator.robot import default_robot

            default_robot()
        except ModuleNotFoundError as e:
            self.unavailable = (f"this server is installed without the solve extra ({e.name} is missing): "
                                "pip install 'gaitlib[solve]'")
        except Exception as e:  # a broken install must not take the server down: say why instead
            self.unavailable = f"the solver stack failed to load: {type(e).__name__}: {e}"
        finally:
            self.ready.set()

    def warm_up(self, library: Callable[[], Any]) -> threading.Thread:
        """After ``load``: in a background thread at low priority, build the IPOPT solver of each
        family's structure of the current library (``library()``; ``generator.polish.prebuild``,
        ~10 s each on an idle core)."""
        def run() -> None:
            try:
                os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 10)  # this thread (and its builds)
            except (AttributeError, OSError):  # not Linux: the warm-up runs at the server's priority
                pass
            if self.unavailable:
                return
            from gaitlib.generator.polish import prebuild  # loaded already (``load``)

            lib = library()
            for family in lib.families():
                if self._stop.is_set():
                    return
                try:
                    self.built[family] = prebuild(lib, family)
                except Exception as e:  # e.g. a library without a sweep: polish will say why
                    self.built[family] = f"{type(e).__name__}: {e}"

        t = threading.Thread(target=run, name="solvers-warm-up", daemon=True)
        t.start()
        self._warm = t
        return t

    def close(self, timeout_s: float = 120.0) -> None:
        """At shutdown: no further family is built, and the build under way is waited for (up to
        ``timeout_s``).  A daemon thread still inside CasADi's C++ when the interpreter finalizes
        aborts the process ("pure virtual method called"), so the server's exit waits for it."""
        self._stop.set()
        if self._warm is not None:
            self._warm.join(timeout_s)

    async def ensure(self, what: str) -> None:
        """Wait for the warm-up; 409 naming ``what`` when the solver stack is unavailable."""
        if not self.ready.is_set():
            await run_in_threadpool(self.ready.wait)
        if self.unavailable:
            raise ApiError(409, f"{what} is unavailable: {self.unavailable}", what)

    async def polish(self, work: Callable[[], T]) -> T:
        """Run ``work`` (the solve) in a thread, one at a time; 409 without the solve extra, 503 when
        too many wait."""
        await self.ensure("polish")
        if self.waiting >= POLISH_QUEUE:
            raise ApiError(503, f"{self.waiting} polishes are waiting already (each takes seconds); retry later",
                           "polish", retry_after=10)
        self.waiting += 1
        try:
            async with self._slots:
                return await run_in_threadpool(work)
        finally:
            self.waiting -= 1

    async def check(self, blend: Any, terrain: Any) -> dict[str, Any]:
        """The independent dense check of ``blend`` on ``terrain`` (``generator.blend_check.check_answer``)
        in a thread, two at a time; 409 without the solve extra."""
        await self.ensure("check")
        from gaitlib.generator.blend_check import check_answer  # loaded already (``load``)

        async with self._checks:
            return await run_in_threadpool(check_answer, blend, terrain)


def terrain_at(library: Any, blend: Any) -> Any:
    """The real terrain of an answer (a library read: run it in the read pool)."""
    from gaitlib.generator.blend_check import terrain_of

    return terrain_of(library, blend)
