"""The library being served, re-opened when its file is replaced (hot reload).

The nightly build replaces the library with ``os.replace`` (an atomic rename), so the
path names a new inode while the server's open handle still reads the old one.
``LibraryHolder.lease()`` stats the path (a few microseconds); when the file's
signature (device, inode, size, mtime) changed, it waits for the file to settle
(the same signature for ``settle_s``), then has it validated and warmed by the checker
(``server/checker.py``: a process of its own, so the work never holds this process's GIL)
and keeps serving the current version meanwhile.  The validation is complete
(``Library.verify``: the index digest, every gait's digest, every dataset read); the
warm-up computes the table rows, the summary and the answers the current version had
cached (each cached answer keeps its *recipe*), so the clients do not all miss an empty
cache after the swap.  Only a file that passes, and is still the file that was
validated, is swapped in.  If it is not a valid library
(missing, truncated, another schema, damaged), the previous one keeps serving and
``reload_error`` says why, until the file changes again.

A file overwritten in place (``cp other.h5 lib.h5``, a chunked ``dd``) keeps its inode,
so the open handle would read a mix of both files.  Each version holds its own
descriptor of the inode it validated and compares ``fstat`` with its signature around
every read (:meth:`LibraryHolder.guarded`): once its file changed, the version is
*tainted* for good and a read from it raises :class:`FileChanged` (the server answers
503 with Retry-After), while answers it had already computed stay valid (they were
computed before the first write: a write updates mtime before the data).
Before the changed inode is re-opened, the tainted handle is closed, because HDF5 shares
one open file (and its metadata cache) between opens of the same inode.

A request takes a lease on the version it started with and keeps it to the end, so a
swap never pulls a file from under a request in flight; a retired version is closed
when its last lease has ended and a grace period (``RETIRE_GRACE_S``) has passed, so a
caller that took ``current()`` without a lease (the viewer) has time to finish with it.  Each version carries its own caches (table rows, encoded
responses), so nothing of the old file is served after a swap.

No FastAPI or viser here: this module is plain threading + ``library`` (and the checker).
"""

from __future__ import annotations

import os
import pickle
import threading
import time
from collections.abc import Callable, Hashable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, TypeVar

from gaitlib.library.cache import ByteLRU
from gaitlib.library.reader import Library, LibraryError
from gaitlib.server.checker import Checker, CheckFailed, check_and_warm, shared_checker

__all__ = ["FileChanged", "LibraryHolder", "LoadedLibrary", "Signature", "answer_cache", "public_text"]

Signature = tuple[int, int, int, int]  # device, inode, size, mtime_ns
T = TypeVar("T")


class FileChanged(Exception):
    """The file a version reads was changed in place (or closed for that) since it was loaded:
    what it would read now may mix two files, so the read is refused."""


def public_text(text: str, path: Path) -> str:
    """``text`` with the file-system path ``path`` shown as its file name (answers name no paths)."""
    for p in sorted({str(path.resolve()), str(path)}, key=len, reverse=True):
        text = text.replace(p, path.name)
    return text


def _now() -> str:
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def _of_stat(st: os.stat_result) -> Signature:
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


def _signature(path: Path) -> Signature | None:
    try:
        return _of_stat(path.stat())
    except OSError:
        return None


def _fd_stat(fd: int) -> os.stat_result | None:
    try:
        return os.fstat(fd)
    except OSError:
        return None


ANSWERS_KEPT = 512  # per library version: encoded answers (and their recipes), least recently used go first
ANSWER_BYTES = 64 * 2**20  # ... and at most this many bytes of them


def answer_cache() -> ByteLRU[bytes]:
    """A version's encoded answers: at most ``ANSWERS_KEPT`` of them and ``ANSWER_BYTES`` bytes."""
    return ByteLRU(ANSWER_BYTES, len, max_items=ANSWERS_KEPT)


def recipe_cache() -> ByteLRU[Callable[[Any], bytes]]:
    """The recipe (``make(version)``) of each cached answer, as many as answers are kept."""
    return ByteLRU(ANSWER_BYTES, lambda _make: 0, max_items=ANSWERS_KEPT)


@dataclass
class LoadedLibrary:
    """One opened version of the library file and its caches."""

    library: Library
    generation: int
    signature: Signature | None
    fd: int | None = None  # a descriptor of the inode validated: fstat tells whether it changed
    n_gaits: int = 0
    loaded_at: str = field(default_factory=_now)
    leases: int = 0
    retired_at: float | None = None  # time.monotonic() when a newer version replaced it
    closed: bool = False
    tainted: bool = False  # its file changed in place: never read from it again
    cache: ByteLRU[bytes] = field(default_factory=answer_cache)
    recipes: ByteLRU[Callable[[Any], bytes]] = field(default_factory=recipe_cache)  # key -> make(version) of each answer
    memo: dict[str, Any] = field(default_factory=dict)  # whole-library values (rows, summary)


class LibraryHolder:
    """Serves the library at ``path``; see the module docstring."""

    RETIRE_GRACE_S = 30.0
    SETTLE_S = 1.0  # a changed file is validated once its signature has not changed for this long
    WARM_BUDGET_S = 5.0  # at most this long replaying the old version's answers on a new one before the swap
    CHECK_TIMEOUT_S = 600.0  # a check of a replacement taking longer is killed (a read stuck on a damaged file)

    def __init__(self, path: str | os.PathLike, on_load: Callable[[LoadedLibrary], None] | None = None,
                 settle_s: float | None = None, checker: Checker | None = None) -> None:
        self.path = Path(path)
        self.checker = checker or shared_checker()  # validates and warms a replacement in its own process
        self.checker.start()  # now, so the first reload does not wait for its imports
        self.on_load = on_load  # the warm-up of each version: the first here in a thread, the next in the checker
        self.settle_s = self.SETTLE_S if settle_s is None else settle_s
        self._lock = threading.Lock()
        self._reload_lock = threading.Lock()
        sig = _signature(self.path)
        lib = Library(self.path)  # LibraryError if not a valid library
        self._current = self._loaded(lib, 1, sig)
        self._bad_signature: Signature | None = None
        self._pending: tuple[Signature, float] | None = None  # a changed signature and since when it holds
        self._checking: Signature | None = None  # the signature being validated by the worker
        self._worker: threading.Thread | None = None
        self.reload_error: str | None = None
        self._warm(self._current)

    def _loaded(self, lib: Library, generation: int, sig: Signature | None) -> LoadedLibrary:
        """A version of ``lib`` (validated at signature ``sig``) with its own descriptor of that inode."""
        try:
            fd = os.open(self.path, os.O_RDONLY)
        except OSError:
            fd = None
        st = _fd_stat(fd) if fd is not None else None
        if fd is not None and (st is None or _of_stat(st) != sig):  # replaced meanwhile: stale at once
            os.close(fd)
            fd = None
        return LoadedLibrary(lib, generation, sig, fd=fd, n_gaits=len(lib), tainted=fd is None)

    def public(self, text: str) -> str:
        """``text`` with the library's file-system path shown as its file name (answers name no paths)."""
        return public_text(text, self.path)

    def _warm(self, v: LoadedLibrary) -> None:
        if self.on_load is None:
            return

        def run() -> None:
            try:
                with self.lease_of(v):
                    self.guarded(v, lambda: self.on_load(v))
            except Exception:  # a warm-up is an optimization: requests compute what they need
                pass

        threading.Thread(target=run, name="library-warm-up", daemon=True).start()

    # ------------------------------------------------------------------ in-place changes
    def changed(self, v: LoadedLibrary) -> bool:
        """Whether ``v`` may no longer be read: its inode's size or mtime changed since it was
        validated (sticky; a rename or a link changes neither)."""
        if not v.tainted and not v.closed:
            st = _fd_stat(v.fd)
            v.tainted = st is None or _of_stat(st) != v.signature
        return v.tainted or v.closed

    def guarded(self, v: LoadedLibrary, read: Callable[[], T]) -> T:
        """``read()`` of version ``v``, refused (:class:`FileChanged`) if its file changed in place
        before or during the read (the answer may then mix two files)."""
        why = (f"{self.path.name} is being changed in place (its size or mtime differs from the "
               f"file loaded at {v.loaded_at}); it is read again once it has settled and passed validation")
        if self.changed(v):
            raise FileChanged(why)
        try:
            out = read()
        except Exception:
            if self.changed(v):
                raise FileChanged(why) from None
            raise
        if self.changed(v):
            raise FileChanged(why)
        return out

    # ------------------------------------------------------------------ reload
    def _maybe_reload(self) -> None:
        sig = _signature(self.path)
        cur = self._current
        if sig == cur.signature:
            self.reload_error = None  # e.g. the file is back after a moment of absence
            self._pending = None
            return
        if sig is not None and sig == self._bad_signature:
            return
        if sig is None:
            self.reload_error = f"{self.path.name} is missing; still serving the file loaded at {cur.loaded_at}"
            return
        now = time.monotonic()
        pending = self._pending
        if pending is None or pending[0] != sig:
            self._pending = (sig, now)
            self.checker.start()
            in_place = cur.signature is not None and sig[:2] == cur.signature[:2]
            self.reload_error = (f"{self.path.name} is being changed in place" if in_place else
                                 f"{self.path.name} was replaced") + (
                f"; it is validated once unchanged for {self.settle_s:g} s (still serving the file loaded at "
                f"{cur.loaded_at}{', answers not already computed are refused' if in_place else ''})")
            return
        if now - pending[1] < self.settle_s:
            return
        with self._reload_lock:  # one worker validates; every request keeps the current version meanwhile
            if self._current is not cur or self._checking is not None:
                return
            self._checking = sig
            self._worker = threading.Thread(target=self._validate_and_swap, args=(sig, cur),
                                            name="library-validate", daemon=True)
            self._worker.start()

    def _recipes(self, old: LoadedLibrary) -> list[tuple[Hashable, Callable[[Any], bytes]]]:
        """The recipes of ``old``'s cached answers that can go to the checker (picklable), most recent first."""
        out = []
        for key, make in old.recipes.items():
            try:
                pickle.dumps((key, make))
            except Exception:  # a closure: computed on request instead
                continue
            out.append((key, make))
        return out

    def _open_validated(self, sig: Signature, cur: LoadedLibrary) -> LoadedLibrary | None:
        """The file at ``path`` checked completely and warmed by the checker (its own process), then
        opened here as the next version; None if it changed meanwhile (the next lease retries)."""
        recipes = self._recipes(cur)
        prepared = self.checker.run(check_and_warm, str(self.path), sig, self.on_load, recipes,
                                    self.WARM_BUDGET_S, timeout_s=self.CHECK_TIMEOUT_S)
        if prepared is None or _signature(self.path) != sig:
            return None
        if cur.signature is not None and sig[:2] == cur.signature[:2]:
            self._close_now(cur)  # the same inode: HDF5 would hand us the old handle and its cached metadata
        lib = Library(self.path)  # the index digest and consistency again, on this process's handle
        new = self._loaded(lib, cur.generation + 1, sig)
        new.memo.update(prepared.memo)
        made = dict(recipes)
        for key, body in reversed(prepared.bodies):  # computed most recent first; kept in LRU order
            new.cache.put(key, body)
            new.recipes.put(key, made[key])
        if self.changed(new):  # written to since the checker's last look: nothing of it may be served
            self._close_now(new)
            return None
        return new

    def _validate_and_swap(self, sig: Signature, cur: LoadedLibrary) -> None:
        """The worker: validate the file of signature ``sig``; swap it in, or record why not."""
        try:
            try:
                new = self._open_validated(sig, cur)
            except Exception as e:  # LibraryError, CheckFailed, or an OS error reading it
                msg = self.public(str(e) if isinstance(e, (LibraryError, CheckFailed)) else f"{type(e).__name__}: {e}")
                self._bad_signature = sig
                self.reload_error = (f"{msg}; still serving the file loaded at {cur.loaded_at}" if not cur.tainted else
                                     f"{msg}; the file loaded at {cur.loaded_at} was overwritten in place, so only "
                                     f"answers already computed from it are served until a valid file is in place")
                return
            if new is None:
                return
            with self._lock:
                old, self._current = self._current, new
                old.retired_at = time.monotonic()
            self._bad_signature = None
            self._pending = None
            self.reload_error = None
        finally:
            with self._reload_lock:
                self._checking = None
        timer = threading.Timer(self.RETIRE_GRACE_S, self._close_if_done, args=(old,))
        timer.daemon = True
        timer.start()

    def _close_now(self, v: LoadedLibrary) -> None:
        """Close ``v`` even while leased (its file changed in place: reads of it are refused anyway)."""
        with self._lock:
            if v.closed:
                return
            v.tainted = v.closed = True
        v.library.close()
        if v.fd is not None:
            os.close(v.fd)

    def _close_if_done(self, v: LoadedLibrary) -> None:
        with self._lock:
            done = (not v.closed and v.retired_at is not None and v.leases == 0
                    and time.monotonic() - v.retired_at >= self.RETIRE_GRACE_S)
            if done:
                v.closed = True
        if done:
            v.library.close()
            if v.fd is not None:
                os.close(v.fd)

    def wait_reload(self, timeout: float | None = 30.0) -> None:
        """Wait until the file on disk is the version served or was refused (settling and validation
        included), or ``timeout`` s have passed."""
        deadline = time.monotonic() + (float("inf") if timeout is None else timeout)
        while time.monotonic() < deadline:
            self._maybe_reload()
            w = self._worker
            if w is not None and w.is_alive():
                w.join(min(1.0, max(0.0, deadline - time.monotonic())))
                continue
            sig = _signature(self.path)
            if sig is None or sig == self._current.signature or sig == self._bad_signature:
                return
            time.sleep(0.02)

    # ------------------------------------------------------------------ use
    @contextmanager
    def lease_of(self, v: LoadedLibrary) -> Iterator[LoadedLibrary]:
        """Keep version ``v`` open until the block ends."""
        with self._lock:
            v.leases += 1
        try:
            yield v
        finally:
            with self._lock:
                v.leases -= 1
            if v.retired_at is not None:
                self._close_if_done(v)

    @contextmanager
    def lease(self) -> Iterator[LoadedLibrary]:
        """The current version (re-opened first if the file changed), kept open until the block ends."""
        self._maybe_reload()
        with self.lease_of(self._current) as v:
            yield v

    def current(self) -> Library:
        """The current library (for callers that hold no lease, e.g. the viewer between user actions).

        Use the returned object right away: after a reload it is closed ``RETIRE_GRACE_S`` later.
        """
        self._maybe_reload()
        return self._current.library

    def close(self) -> None:
        """Close the current version (at shutdown, once no request runs)."""
        self._close_now(self._current)
