"""A thread-safe least-recently-used map bounded by the bytes of what it holds (and, if asked, its count).

``Library.get_shared`` keeps the gaits that interpolated lookups read in one: a nightly's gaits
differ in size, and random lookups over a whole family touch all of them, so the bound is the
memory they take, not their count.  The server keeps each library version's encoded answers (and
the recipes that remake them) in one too (``server/holder.py``).  Imports only the standard library.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

__all__ = ["ByteLRU"]

V = TypeVar("V")


class ByteLRU(Generic[V]):
    """At most ``limit`` bytes of values (``size(value)`` each, taken once when stored) and, with
    ``max_items``, at most that many values; the least recently used go first.  Every method holds
    one lock, so threads may share it."""

    def __init__(self, limit: int, size: Callable[[V], int], max_items: int | None = None) -> None:
        self.limit, self._size, self.max_items = int(limit), size, max_items
        self._items: OrderedDict[Hashable, tuple[V, int]] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    def get(self, key: Hashable) -> V | None:
        """The value stored under ``key`` (now the most recently used), or None."""
        with self._lock:
            hit = self._items.get(key)
            if hit is None:
                return None
            self._items.move_to_end(key)
            return hit[0]

    def put(self, key: Hashable, value: V) -> V:
        """Store ``value`` under ``key`` and drop the least recently used values until the rest fit;
        returns what ``key`` holds now: ``value``, or the one another thread stored first (kept, so
        that every reader shares one).  A value larger than ``limit`` alone is returned unstored."""
        n = self._size(value)
        with self._lock:
            hit = self._items.get(key)
            if hit is not None:
                self._items.move_to_end(key)
                return hit[0]
            if n > self.limit:
                return value
            self._items[key] = (value, n)
            self._bytes += n
            while self._bytes > self.limit or (self.max_items is not None and len(self._items) > self.max_items):
                _, (_, dropped) = self._items.popitem(last=False)
                self._bytes -= dropped
            return value

    def usage(self) -> tuple[int, int]:
        """(values, bytes) held now."""
        with self._lock:
            return len(self._items), self._bytes

    def values(self) -> list[V]:
        """The values held, least recently used first."""
        with self._lock:
            return [v for v, _ in self._items.values()]

    def items(self) -> list[tuple[Hashable, V]]:
        """The entries, most recently used first."""
        with self._lock:
            return [(k, v) for k, (v, _) in reversed(self._items.items())]

    def __contains__(self, key: Hashable) -> bool:
        with self._lock:
            return key in self._items

    def __len__(self) -> int:
        with self._lock:
            return len(self._items)
