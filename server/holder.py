"""The library being served, re-opened when its file is replaced (hot reload).

The nightly build replaces the library with ``os.replace`` (an atomic rename), so the
path names a new inode while the server's open handle still reads the old one.
``LibraryHolder.lease()`` stats the path (a few microseconds), and when the file's
identity (device, inode, size, mtime) changed it starts a validation of the new file in
a worker thread and keeps serving the current version meanwhile.  The validation is
complete (``Library.verify``: the index digest, every gait's digest, every dataset
read); only a file that passes, and is still the file that was validated, is swapped
in.  If it is not a valid library (missing, truncated, another schema, damaged), the
previous one keeps serving and ``reload_error`` says why, until the file changes again.

A request takes a lease on the version it started with and keeps it to the end, so a
swap never pulls a file from under a request in flight; a retired version is closed
when its last lease has ended and a grace period (``RETIRE_GRACE_S``) has passed, so a
caller that took ``current()`` without a lease (the viewer) has time to finish with it.  Each version carries its own caches (table rows, encoded
responses), so nothing of the old file is served after a swap.

No FastAPI or viser here: this module is plain threading + ``library``.
"""

from __future__ import annotations

import os
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from gaitlib.library.reader import Library, LibraryError

__all__ = ["LibraryHolder", "LoadedLibrary", "LruCache"]


def _now() -> str:
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def _signature(path: Path) -> tuple[int, int, int, int] | None:
    try:
        st = path.stat()
    except OSError:
        return None
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


class LruCache:
    """A small thread-safe LRU map (``get_or_make(key, make)``), bounded in entries and in bytes
    (values of type ``bytes`` count their length; others count 0)."""

    def __init__(self, size: int, max_bytes: int = 64 * 2**20) -> None:
        self.size = size
        self.max_bytes = max_bytes
        self.nbytes = 0
        self._d: OrderedDict[Hashable, Any] = OrderedDict()
        self._lock = threading.Lock()

    def get_or_make(self, key: Hashable, make: Callable[[], Any]) -> Any:
        with self._lock:
            if key in self._d:
                self._d.move_to_end(key)
                return self._d[key]
        value = make()  # outside the lock: two threads may both make it; the values are equal
        size = len(value) if isinstance(value, bytes) else 0
        if size > self.max_bytes:
            return value
        with self._lock:
            if key in self._d:
                self.nbytes -= self._bytes(self._d[key])
            self._d[key] = value
            self.nbytes += size
            while len(self._d) > self.size or self.nbytes > self.max_bytes:
                _, old = self._d.popitem(last=False)
                self.nbytes -= self._bytes(old)
        return value

    @staticmethod
    def _bytes(value: Any) -> int:
        return len(value) if isinstance(value, bytes) else 0

    def __len__(self) -> int:
        return len(self._d)


@dataclass
class LoadedLibrary:
    """One opened version of the library file and its caches."""

    library: Library
    generation: int
    signature: tuple[int, int, int, int] | None
    loaded_at: str = field(default_factory=_now)
    leases: int = 0
    retired_at: float | None = None  # time.monotonic() when a newer version replaced it
    closed: bool = False
    cache: LruCache = field(default_factory=lambda: LruCache(512))
    memo: dict[str, Any] = field(default_factory=dict)  # whole-library values (rows, summary)


class LibraryHolder:
    """Serves the library at ``path``; see the module docstring."""

    RETIRE_GRACE_S = 30.0

    def __init__(self, path: str | os.PathLike, on_load: Callable[[LoadedLibrary], None] | None = None) -> None:
        self.path = Path(path)
        self.on_load = on_load  # run in a background thread for each version loaded (cache warm-up)
        self._lock = threading.Lock()
        self._reload_lock = threading.Lock()
        sig = _signature(self.path)
        self._current = LoadedLibrary(Library(self.path), 1, sig)  # LibraryError if not a valid library
        self._bad_signature: tuple | None = None
        self._checking: tuple | None = None  # the signature being validated by the worker
        self._worker: threading.Thread | None = None
        self.reload_error: str | None = None
        self._warm(self._current)

    def _warm(self, v: LoadedLibrary) -> None:
        if self.on_load is None:
            return

        def run() -> None:
            try:
                with self._lock:
                    if v.closed:
                        return
                    v.leases += 1
                try:
                    self.on_load(v)
                finally:
                    with self._lock:
                        v.leases -= 1
                    if v.retired_at is not None:
                        self._close_if_done(v)
            except Exception:  # a warm-up is an optimization: requests compute what they need
                pass

        threading.Thread(target=run, name="library-warm-up", daemon=True).start()

    # ------------------------------------------------------------------ reload
    def _maybe_reload(self) -> None:
        sig = _signature(self.path)
        cur = self._current
        if sig == cur.signature:
            self.reload_error = None  # e.g. the file is back after a moment of absence
            return
        if sig is not None and sig == self._bad_signature:
            return
        if sig is None:
            self.reload_error = f"{self.path} is missing; still serving the file loaded at {cur.loaded_at}"
            return
        with self._reload_lock:  # one worker validates; every request keeps the current version meanwhile
            if self._current is not cur or self._checking is not None:
                return
            self._checking = sig
            self._worker = threading.Thread(target=self._validate_and_swap, args=(sig, cur),
                                            name="library-validate", daemon=True)
            self._worker.start()

    def _open_validated(self, sig: tuple) -> Library | None:
        """The file at ``path`` opened and checked completely; None if it changed meanwhile."""
        if _signature(self.path) != sig:
            return None
        lib = Library(self.path)
        try:
            lib.validate()  # the index of every gait and the grid
            rep = lib.verify()  # every gait's digest, every dataset read
            if not rep["intact"]:
                raise LibraryError("; ".join(d["error"] for d in rep["damaged"][:3])
                                   + (f" (and {len(rep['damaged']) - 3} more)" if len(rep["damaged"]) > 3 else ""))
            if _signature(self.path) != sig:  # replaced again while we checked: the next lease retries
                lib.close()
                return None
        except BaseException:
            lib.close()
            raise
        return lib

    def _validate_and_swap(self, sig: tuple, cur: LoadedLibrary) -> None:
        """The worker: validate the file of signature ``sig``; swap it in, or record why not."""
        try:
            try:
                lib = self._open_validated(sig)
            except Exception as e:  # LibraryError, or an OS error reading it
                msg = str(e) if isinstance(e, LibraryError) else f"{type(e).__name__}: {e}"
                self._bad_signature = sig
                self.reload_error = f"{msg}; still serving the file loaded at {cur.loaded_at}"
                return
            if lib is None:
                return
            new = LoadedLibrary(lib, cur.generation + 1, sig)
            with self._lock:
                old, self._current = self._current, new
                old.retired_at = time.monotonic()
            self._bad_signature = None
            self.reload_error = None
        finally:
            with self._reload_lock:
                self._checking = None
        self._warm(new)
        timer = threading.Timer(self.RETIRE_GRACE_S, self._close_if_done, args=(old,))
        timer.daemon = True
        timer.start()

    def _close_if_done(self, v: LoadedLibrary) -> None:
        with self._lock:
            done = (not v.closed and v.retired_at is not None and v.leases == 0
                    and time.monotonic() - v.retired_at >= self.RETIRE_GRACE_S)
            if done:
                v.closed = True
        if done:
            v.library.close()

    def wait_reload(self, timeout: float | None = 30.0) -> None:
        """Wait for a validation in progress (if any) to finish: swapped in, or refused."""
        w = self._worker
        if w is not None:
            w.join(timeout)

    # ------------------------------------------------------------------ use
    @contextmanager
    def lease(self) -> Iterator[LoadedLibrary]:
        """The current version (re-opened first if the file changed), kept open until the block ends."""
        self._maybe_reload()
        with self._lock:
            cur = self._current
            cur.leases += 1
        try:
            yield cur
        finally:
            with self._lock:
                cur.leases -= 1
            if cur.retired_at is not None:
                self._close_if_done(cur)

    def current(self) -> Library:
        """The current library (for callers that hold no lease, e.g. the viewer between user actions).

        Use the returned object right away: after a reload it is closed ``RETIRE_GRACE_S`` later.
        """
        self._maybe_reload()
        return self._current.library

    def close(self) -> None:
        """Close the current version (at shutdown, once no request runs)."""
        with self._lock:
            v = self._current
            if v.closed:
                return
            v.closed = True
        v.library.close()
