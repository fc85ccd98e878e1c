"""Library reads off the event loop: a bounded thread pool with a deadline per request.

HDF5 calls (h5py serializes them behind one lock) and the CPU work built on them (blends,
encoding) run in :class:`Reads`' threads, never on the event loop, so a slow disk or a read
stuck on a damaged file costs the requests that need it a 503 after ``deadline_s`` and
never stalls the routes that need no read (``/api/health``, cached answers).  At most
``max_pending`` reads wait or run at once; beyond that a request is refused at once (503)
rather than queued behind a stuck read.  Every read goes through
``LibraryHolder.guarded``, so a file changed in place under a read is refused too.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
from collections.abc import Callable, Hashable
from typing import TypeVar

from gaitlib.server.errors import ApiError
from gaitlib.server.holder import LibraryHolder, LoadedLibrary

__all__ = ["Reads"]

T = TypeVar("T")


class Reads:
    """The thread pool that runs a request's library reads, with its deadline (see the module docstring)."""

    def __init__(self, holder: LibraryHolder, threads: int = 2, max_pending: int = 64,
                 deadline_s: float = 5.0) -> None:
        self.holder = holder
        self.deadline_s = deadline_s
        self.max_pending = max_pending
        self.pending = 0  # touched on the event loop only
        self._inflight: dict[tuple[int, Hashable], asyncio.Future] = {}  # cache misses being computed
        self._pool = concurrent.futures.ThreadPoolExecutor(threads, thread_name_prefix="library-read")

    def _done(self, fut: asyncio.Future) -> None:
        self.pending -= 1
        if not fut.cancelled():
            fut.exception()  # retrieved, so an abandoned read that failed is not logged as unhandled

    async def run(self, v: LoadedLibrary, read: Callable[[], T]) -> T:
        """``read()`` on version ``v`` in the pool; 503 with Retry-After past the deadline or when full."""
        if self.pending >= self.max_pending:
            raise ApiError(503, f"the server is busy: {self.pending} library reads are waiting or running "
                                "(a slow or damaged file?); retry shortly", retry_after=2)
        loop = asyncio.get_running_loop()
        fut = loop.run_in_executor(self._pool, self.holder.guarded, v, read)
        self.pending += 1
        fut.add_done_callback(self._done)
        try:
            return await asyncio.wait_for(asyncio.shield(fut), self.deadline_s)
        except TimeoutError:
            raise ApiError(503, f"the library file did not answer within {self.deadline_s:g} s (slow storage, or "
                                "a read stuck on a damaged file); retry later", retry_after=5) from None

    async def cached(self, v: LoadedLibrary, key: Hashable, make: Callable[[LoadedLibrary], bytes]) -> bytes:
        """The encoded answer under ``key`` in ``v``'s cache, ``make(v)`` in the pool on a miss (kept only
        when the read was not refused, so no answer of a changing file is cached).  Concurrent misses
        of one key wait for one computation.  ``make`` is kept as the key's recipe: the checker replays
        it on the next version before the swap (``LibraryHolder._open_validated``), so it must read
        only the version it is given and be picklable (a module-level function, or a
        ``functools.partial`` of one; anything else is computed on request after a swap)."""
        body = v.cache.get(key)
        if body is not None:
            return body
        flight = (id(v), key)
        running = self._inflight.get(flight)
        if running is not None:
            return await asyncio.shield(running)
        task = asyncio.ensure_future(self.run(v, lambda: make(v)))
        self._inflight[flight] = task
        try:
            body = await asyncio.shield(task)
        finally:
            if self._inflight.get(flight) is task:
                del self._inflight[flight]
        v.cache.put(key, body)
        v.recipes.put(key, make)
        return body

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
