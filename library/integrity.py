"""Digests of a gait library (schema v2): what a group holds, hashed in a canonical order.

A gait's digest is a SHA-256 over every attribute (name, canonical bytes of its value)
and every dataset (path, dtype, shape, raw bytes, and the dataset's own attributes)
under the gait's group, recursively, in sorted order, excluding only the gait's
``digest`` attribute.  So whatever a gait group holds now or later (certificates, walk
figures, transitions, units) is covered without a list to keep in step.

The index digest (root attribute ``index_digest``) covers the root attributes (all but
itself), the ``/families`` tree (every family and its attributes), and, per gait in id
order, its id and the attributes the reader's index uses (``INDEX_ATTRS``), its digest
included: the index digest therefore pins every gait's digest, and so the whole file.

``SCHEMA.md`` (section "Integrity") is the written form; imports numpy, h5py, hashlib.
"""

from __future__ import annotations

import hashlib
import mmap
import os
from collections.abc import Iterable
from typing import Any

import h5py
import numpy as np
from gaitlib.library.schema import DIGEST_ATTR, FAMILIES, GAITS, INDEX_DIGEST_ATTR

PREFIX = "sha256:"  # a digest is "sha256:" + 64 lowercase hex digits
INDEX_ATTRS = ("family", "grid", "status", "reason", DIGEST_ATTR)  # per gait, in the index digest
_DOMAIN_GROUP = b"gaitlib group digest 1\0"
_DOMAIN_INDEX = b"gaitlib index digest 1\0"

__all__ = ["INDEX_ATTRS", "UnreadableObject", "gait_digest", "global_heap_damage", "index_digest", "read_all", "seal"]


class UnreadableObject(Exception):
    """An object of the file could not be read (a failed checksum, a broken string, ...).

    ``name`` is its path inside the group being hashed (``samples/q``, ``@grid``)."""

    def __init__(self, name: str, error: BaseException) -> None:
        super().__init__(f"{name}: {type(error).__name__}: {error}")
        self.name = name
        self.error = error


def _feed(h: Any, *parts: bytes) -> None:
    """Length-prefixed parts, so no two different sequences hash alike."""
    for p in parts:
        h.update(len(p).to_bytes(8, "little"))
        h.update(p)


def value_bytes(v: Any) -> bytes:
    """Canonical bytes of an attribute value or a dataset's contents (tagged by kind)."""
    if isinstance(v, str):
        return b"s" + v.encode("utf-8", "surrogateescape")
    if isinstance(v, bytes):
        return b"b" + v
    a = np.asarray(v)
    if a.dtype.kind == "O":  # variable-length strings (bytes or str per element)
        h = hashlib.sha256()
        _feed(h, repr(a.shape).encode(), *(value_bytes(x) for x in a.ravel()))
        return b"o" + h.digest()
    le = a.dtype.newbyteorder("<") if a.dtype.byteorder in (">", "=") else a.dtype
    return b"n" + le.str.encode() + b"|" + repr(a.shape).encode() + b"|" + np.ascontiguousarray(a, dtype=le).tobytes()


def _attr(obj: h5py.HLObject, name: str, where: str) -> bytes:
    try:
        return value_bytes(obj.attrs[name])
    except Exception as e:
        raise UnreadableObject(where, e) from None


def _dataset(ds: h5py.Dataset, where: str) -> tuple[bytes, bytes, bytes]:
    """(dtype, shape, contents) of a dataset; UnreadableObject when it does not read."""
    try:
        if ds.shape is None:  # null dataspace
            return b"null", b"None", b""
        if h5py.check_string_dtype(ds.dtype) is not None:
            return b"vlen-str", repr(ds.shape).encode(), value_bytes(np.asarray(ds[()], dtype=object))
        return ds.dtype.str.encode(), repr(ds.shape).encode(), value_bytes(ds[()])
    except UnreadableObject:
        raise
    except Exception as e:
        raise UnreadableObject(where, e) from None


def _feed_group(h: Any, g: h5py.Group, rel: str, exclude: Iterable[str] = ()) -> None:
    ex = set(exclude)
    for name in sorted(g.attrs):
        if name not in ex:
            _feed(h, b"A", f"{rel}@{name}".encode(), _attr(g, name, f"{rel}@{name}"))
    for name in sorted(g):
        path = f"{rel}{name}"
        link = g.get(name, getlink=True)
        if not isinstance(link, h5py.HardLink):  # soft or external links: their target text only
            _feed(h, b"L", path.encode(), repr(link.path if hasattr(link, "path") else link).encode())
            continue
        try:
            obj = g[name]
        except Exception as e:
            raise UnreadableObject(path, e) from None
        if isinstance(obj, h5py.Group):
            _feed(h, b"G", path.encode())
            _feed_group(h, obj, path + "/")
        else:
            _feed(h, b"D", path.encode(), *_dataset(obj, path))
            for a in sorted(obj.attrs):
                _feed(h, b"A", f"{path}@{a}".encode(), _attr(obj, a, f"{path}@{a}"))


def gait_digest(g: h5py.Group) -> str:
    """The digest of everything under a gait group but its ``digest`` attribute (reads every dataset)."""
    h = hashlib.sha256(_DOMAIN_GROUP)
    _feed_group(h, g, "", exclude=(DIGEST_ATTR,))
    return PREFIX + h.hexdigest()


def read_all(g: h5py.Group) -> None:
    """Read every attribute and dataset under ``g`` (UnreadableObject naming the first that fails)."""
    _feed_group(hashlib.sha256(), g, "")


def index_digest(f: h5py.File, families: str = FAMILIES, gaits: str = GAITS) -> str:
    """The digest of the root attributes (but ``index_digest``), ``/families`` and the gait index."""
    h = hashlib.sha256(_DOMAIN_INDEX)
    for name in sorted(f.attrs):
        if name != INDEX_DIGEST_ATTR:
            _feed(h, b"A", f"@{name}".encode(), _attr(f, name, f"/@{name}"))
    _feed(h, b"G", families.encode())
    _feed_group(h, f[families], f"{families}/")
    _feed(h, b"G", gaits.encode())
    for gid in sorted(f[gaits]):
        g = f[gaits][gid]
        _feed(h, b"I", gid.encode())
        for name in INDEX_ATTRS:
            where = f"{gaits}/{gid}@{name}"
            _feed(h, name.encode(), _attr(g, name, where) if name in g.attrs else b"-")
    return PREFIX + h.hexdigest()


def seal(f: h5py.File, families: str = FAMILIES, gaits: str = GAITS) -> None:
    """Write every gait's digest, then the index digest (the writer's last step before closing)."""
    for gid in sorted(f[gaits]):
        g = f[gaits][gid]
        g.attrs[DIGEST_ATTR] = gait_digest(g)
    f.attrs[INDEX_DIGEST_ATTR] = index_digest(f, families, gaits)


def global_heap_damage(path: str | os.PathLike) -> str | None:
    """Why a global heap collection of the file at ``path`` is inconsistent, or None.

    HDF5 keeps variable-length strings (the gaits' JSON attributes, names) in global heap
    collections, which carry no checksum, and walks a collection's objects when it first
    reads one of them.  A damaged object size can make that walk never end (it does not
    advance when a free-space object's size reads 0), holding the process's GIL for good.
    So every collection (``GCOL``, version 1, at least 4 KiB, inside the file) is walked
    here first, as HDF5 walks it: each object must advance the walk and end inside it.
    """
    with open(path, "rb") as fh:
        if os.fstat(fh.fileno()).st_size == 0:
            return None
        with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as data:
            at = data.find(b"GCOL")
            while at >= 0:
                size = int.from_bytes(data[at + 8:at + 16], "little") if at + 16 <= len(data) else 0
                if data[at + 4:at + 8] == b"\x01\0\0\0" and size >= 4096 and at + size <= len(data):
                    p, end = at + 16, at + size
                    while p + 16 <= end:  # a shorter tail is free space
                        idx, n = int.from_bytes(data[p:p + 2], "little"), int.from_bytes(data[p + 8:p + 16], "little")
                        need = 16 + (n + 7) // 8 * 8 if idx else n
                        if need == 0 or p + need > end:
                            return f"global heap collection at byte {at}: object at byte {p} has size {n}"
                        p += need
                at = data.find(b"GCOL", at + 4)
    return None
