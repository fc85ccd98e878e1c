"""Read a gait library: validate it on open, list and summarize it, fetch one gait.

``Library(path)`` opens the file read-only and checks it is an HDF5 file of a readable
schema version (1 or 2) with every required root attribute; otherwise it raises
``LibraryError`` saying what is wrong (missing, empty, not HDF5, truncated or corrupt,
not a gait library, wrong schema version).  Opening reads the root and family
attributes and the per-gait index (family, grid, status, reason, and whether it walked in
its stored simulation); in a v2 file it checks the index digest
(``IntegrityError`` when the file is damaged, or a v2 file lacks its digests), and in
every file that each gait's grid agrees with its id and spec and no two gaits share a
grid point (``ConsistencyError``).  A gait's own digest is checked on its first read;
``verify()`` reads and checks everything.  A v1 file has no digests: it reads, but
``verify()`` reports it as not verifiable.
The file handle stays open, so a library replaced on disk (``os.replace``) keeps
serving the old contents until it is re-opened.

Imports only numpy, h5py and the standard library.
"""

from __future__ import annotations

import bisect
import functools
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from gaitlib.library import certificates, integrity
from gaitlib.library import schema as S
from gaitlib.library.cache import ByteLRU
from gaitlib.library.gait import Gait, GaitInfo, TransitionInfo, array_bytes, freeze, walk_of
from gaitlib.library.trajectory import Trajectory, touchdowns_from_knots

__all__ = ["Axis", "ConsistencyError", "GaitNotFound", "IntegrityError", "Library", "LibraryError"]


class LibraryError(Exception):
    """The library file is unusable (or a stored gait is unreadable); the message says why."""


class IntegrityError(LibraryError):
    """The file is damaged: an object does not match its digest or fails its checksum, or a
    schema v2 file lacks its digests.  The message names the object."""


class ConsistencyError(LibraryError):
    """The file disagrees with itself: a gait's grid, id and spec differ, or two gaits claim
    one grid point.  The message names the gaits."""


class GaitNotFound(LibraryError, KeyError):
    """No gait with that id is stored."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


@dataclass(frozen=True)
class Axis:
    """One grid axis of a family: its name and ascending values."""

    name: str
    values: tuple[float, ...]

    @property
    def range(self) -> tuple[float, float]:
        return self.values[0], self.values[-1]

    @functools.cached_property
    def tol(self) -> float:
        """How close a value must be to a grid value to count as on it."""
        return 1e-9 * max(1.0, max(abs(v) for v in self.values))

    def index_of(self, value: float) -> int | None:
        """Index of the grid value equal to ``value`` (within ``tol``), else None."""
        j = bisect.bisect_left(self.values, value)  # the nearest value is at j - 1 or j (the lower on a tie)
        i = j - 1 if j == len(self.values) or (j > 0 and value - self.values[j - 1] <= self.values[j] - value) else j
        return i if abs(value - self.values[i]) <= self.tol else None

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "values": list(self.values)}


# ------------------------------------------------------------------ helpers
_ID_NUMBER = r"([+-]?\d+(?:\.(\d+))?)"


def _disagreement(gait_id: str, family: str, grid: dict[str, float], spec: Any) -> str | None:
    """Why a gait's grid disagrees with its spec (speed, terrain values) or with an id of the
    registry's form ``family-nameVALUE-...`` (axes in ``grid``'s order, values at the id's
    precision); None when they agree.
    Ids of other forms and spec fields that are absent are not judged."""
    def off(a: float, b: float, tol: float) -> bool:
        return not abs(a - b) <= tol

    if isinstance(spec, dict):
        terrain = spec.get("terrain") if isinstance(spec.get("terrain"), dict) else {}
        for k, v in grid.items():
            s = spec.get(k) if k == "speed" else terrain.get(k)
            if isinstance(s, (int, float)) and off(float(s), v, 1e-9 * max(1.0, abs(v))):
                return f"grid {k} = {v!r} but its spec says {s!r}"
    m = re.fullmatch(re.escape(family) + "".join(f"-{re.escape(k)}{_ID_NUMBER}" for k in grid), gait_id)
    if m:
        for i, (k, v) in enumerate(grid.items()):
            text, decimals = m.group(2 * i + 1), m.group(2 * i + 2)
            if off(float(text), v, 0.5 * 10.0 ** -len(decimals or "") + 1e-12):
                return f"grid {k} = {v!r} but its id says {text}"
    return None


def _loads(text: Any, what: str) -> Any:
    try:
        return json.loads(text)
    except (TypeError, ValueError) as e:
        raise LibraryError(f"{what} is not valid JSON: {e}") from None


def _strings(ds: h5py.Dataset) -> list[str]:
    return [str(s) for s in ds.asstr()[()]]


def _samples(gait: Gait, arrays: dict[str, np.ndarray], rate_hz: float) -> Trajectory:
    """The stored samples as a Trajectory, the per-sample mode derived from the knots' mode
    start times (a gait stored without knots has no hybrid structure)."""
    if gait.t is None:
        stance, touchdowns = [], np.zeros(0)
    else:
        stance = list(gait.stance)
        touchdowns = touchdowns_from_knots(gait.t, gait.mode, len(stance))
    return Trajectory(**arrays, q_names=list(gait.q_names), u_names=list(gait.u_names),
                      contact_names=list(gait.contact_names), stance=stance, touchdowns=touchdowns,
                      rate_hz=rate_hz)


def _walk_counts(infos: Any) -> dict[str, int]:
    """Of the solved gaits among ``infos``: how many walked, fell, were never simulated; usable."""
    solved = [i for i in infos if i.status == "solved"]
    out = {"walked": sum(i.walked is True for i in solved), "fell": sum(i.walked is False for i in solved),
           "not_simulated": sum(i.walked is None for i in solved)}
    return {**out, "usable": out["walked"]}


class Library:
    """A gait library file opened read-only (see the module docstring)."""

    CACHE_BYTES = 256 * 2**20  # the default bound of get_shared()'s cache: the bytes of the gaits' arrays it keeps

    def __init__(self, path: str | os.PathLike, cache_bytes: int | None = None) -> None:
        """``cache_bytes``: how many bytes of gait arrays ``get_shared`` keeps (default
        ``CACHE_BYTES``; 0 keeps none); ValueError when negative or not an integer."""
        if cache_bytes is None:
            cache_bytes = self.CACHE_BYTES
        if isinstance(cache_bytes, bool) or not isinstance(cache_bytes, (int, np.integer)) or cache_bytes < 0:
            raise ValueError(f"cache_bytes must be an integer >= 0 (bytes of gait arrays), got {cache_bytes!r}")
        self.cache_bytes = int(cache_bytes)
        self.path = Path(path)
        self._f = self._open(self.path)
        try:
            self.provenance = self._root_attrs()
            self._axes = self._read_families()
        except BaseException:
            self._f.close()
            raise
        self.schema_version = int(self.provenance["schema_version"])
        self._index: dict[str, GaitInfo] | None = None
        self._grid_index: dict[str, dict[tuple[int, ...], list[str]]] | None = None
        self._off_grid: dict[str, list[str]] = {}
        self._cache: ByteLRU[Gait] = ByteLRU(self.cache_bytes, array_bytes)  # get_shared's, by gait id
        self._digests: dict[str, str] = {}  # gait id -> its stored digest (v2; pinned by the index digest)
        self._verified: set[str] = set()  # gaits whose digest matched (checked once, on first read)
        self._certs: dict[str, dict | None] = {}  # family -> its cell certificates (read on first use)
        self._transitions: list[TransitionInfo] | None = None  # transitions(), read once (the file does not change)
        try:
            self._check_index()
            self._check_consistency()
        except BaseException:
            self._f.close()
            raise

    @property
    def verifiable(self) -> bool:
        """Whether the file carries digests (schema v2); a v1 file is read unverified."""
        return self.schema_version >= 2

    # -------------------------------------------------------------- opening
    @staticmethod
    def _open(path: Path) -> h5py.File:
        where = str(path)
        try:
            size = path.stat().st_size
        except OSError as e:
            raise LibraryError(f"{where}: no such file" if isinstance(e, FileNotFoundError) else
                               f"{where}: cannot stat: {e}") from None
        if path.is_dir() or size == 0:
            raise LibraryError(f"{where} is a directory, not a library file" if path.is_dir() else
                               f"{where} is empty (0 bytes): not an HDF5 gait library")
        if not h5py.is_hdf5(where):
            raise LibraryError(f"{where} is not an HDF5 file (no HDF5 signature): not a gait library")
        try:
            if (heap := integrity.global_heap_damage(path)) is None:  # a damaged heap can hang HDF5: first
                return h5py.File(where, "r")
        except OSError as e:
            raise LibraryError(f"{where} is a corrupt or truncated HDF5 file: {e}") from None
        raise IntegrityError(f"{where} is damaged: {heap}")

    def _root_attrs(self) -> dict[str, Any]:
        where = str(self.path)
        try:
            a = self._f.attrs  # the root group's header is read here: damage surfaces here too
            if "schema_version" not in a:
                raise LibraryError(f"{where} is not a gait library: root attribute 'schema_version' is missing")
            sv = a["schema_version"]
            if not isinstance(sv, (int, np.integer)) or int(sv) not in S.READABLE_VERSIONS:
                shown = int(sv) if isinstance(sv, (int, np.integer)) else (sv.tolist() if hasattr(sv, "tolist") else sv)
                readable = " or ".join(str(v) for v in S.READABLE_VERSIONS)
                raise LibraryError(f"{where} has schema_version {shown!r}; this reader reads schema_version {readable}")
            missing = [k for k in S.ROOT_ATTRS if k not in a]
            if missing:
                raise LibraryError(f"{where} lacks required root attribute(s) {missing}")
            for grp in (S.FAMILIES, S.GAITS):
                if not isinstance(self._f.get(grp), h5py.Group):
                    raise LibraryError(f"{where} lacks the /{grp} group")
            out: dict[str, Any] = {k: (int(a[k]) if k == "schema_version" else str(a[k])) for k in S.ROOT_ATTRS}
        except LibraryError:
            raise
        except Exception as e:  # damaged metadata surfaces here, not at open
            raise LibraryError(f"{where}: cannot read the root attributes (corrupt file?): {e}") from None
        out["library_versions"] = _loads(out["library_versions"], f"{where}: root attribute 'library_versions'")
        return out

    def _read_families(self) -> dict[str, list[Axis]]:
        out = {}
        try:
            for name, g in self._f[S.FAMILIES].items():
                if S.AXES not in g.attrs:
                    raise LibraryError(f"{self.path}: family {name!r} has no 'axes' attribute")
                axes = _loads(g.attrs[S.AXES], f"{self.path}: /families/{name} attribute 'axes'")
                try:
                    out[name] = [Axis(str(a["name"]), tuple(float(v) for v in a["values"])) for a in axes]
                except (TypeError, KeyError, ValueError) as e:
                    raise LibraryError(f"{self.path}: /families/{name} 'axes' is malformed: {e}") from None
        except LibraryError:
            raise
        except Exception as e:
            raise LibraryError(f"{self.path}: cannot read /families (corrupt file?): {e}") from None
        return out

    # -------------------------------------------------------------- integrity (SCHEMA.md "Integrity")
    def _check_index(self) -> None:
        """v2: the root's index digest matches the root, families and gait index; every gait has a digest."""
        if not self.verifiable:
            return
        where = str(self.path)
        a = self._f.attrs
        if S.INDEX_DIGEST_ATTR not in a:
            raise IntegrityError(f"{where} is a schema v2 file without its '{S.INDEX_DIGEST_ATTR}': refused "
                                 "(every v2 file carries digests; the file is damaged or was not written by gaitlib)")
        try:
            actual = integrity.index_digest(self._f)
            stored = str(a[S.INDEX_DIGEST_ATTR])
            digests = {gid: g.attrs.get(S.DIGEST_ATTR) for gid, g in self._f[S.GAITS].items()}
        except integrity.UnreadableObject as e:
            raise IntegrityError(f"{where} is damaged: {e.name} does not read ({e.error})") from None
        except Exception as e:
            raise IntegrityError(f"{where} is damaged: its gait index does not read ({type(e).__name__}: {e})") from None
        if actual != stored:
            raise IntegrityError(f"{where} is damaged: its index (root attributes, families and gait index) "
                                 f"does not match its index digest")
        missing = sorted(gid for gid, d in digests.items() if d is None)
        if missing:
            raise IntegrityError(f"{where} is a schema v2 file whose gait(s) {missing[:5]} lack their "
                                 f"'{S.DIGEST_ATTR}': refused")
        self._digests = {gid: str(d) for gid, d in digests.items()}

    def _check_consistency(self) -> None:
        """Each gait's grid agrees with its id and spec, and no grid point holds two gaits."""
        where = str(self.path)
        for info in self._gait_index().values():
            try:
                spec = json.loads(self._f[S.GAITS][info.gait_id].attrs["spec"])
            except Exception as e:
                raise IntegrityError(f"{where}: gait {info.gait_id!r} attribute 'spec' does not read "
                                     f"({type(e).__name__}: {e}): the file is damaged") from None
            order = [a.name for a in self._axes.get(info.family, [])]
            grid = {k: info.grid[k] for k in order} if set(order) == set(info.grid) else info.grid
            why = _disagreement(info.gait_id, info.family, grid, spec)
            if why:
                raise ConsistencyError(f"{where}: gait {info.gait_id!r}: {why}")
        for fam, points in self._grid().items():
            for ids in points.values():
                if len(ids) > 1 and fam != S.TRANSITION_FAMILY:  # transitions are not on a grid
                    raise ConsistencyError(f"{where}: gaits {sorted(ids)} of family {fam!r} claim one grid point "
                                           f"{self._gait_index()[ids[0]].grid}")

    def _verify_gait(self, gait_id: str, g: h5py.Group) -> None:
        """v2, once per gait: its contents match its digest (IntegrityError naming the object otherwise)."""
        if not self.verifiable or gait_id in self._verified:
            return
        try:
            actual = integrity.gait_digest(g)
        except integrity.UnreadableObject as e:
            raise self._unreadable(gait_id, e) from None
        if actual != self._digests.get(gait_id):
            raise IntegrityError(f"gait {gait_id!r} in {self.path} is damaged: its contents do not match its digest")
        self._verified.add(gait_id)

    def _unreadable(self, gait_id: str, e: integrity.UnreadableObject) -> IntegrityError:
        kind = "attribute" if "@" in e.name else "dataset"
        return IntegrityError(f"gait {gait_id!r} in {self.path} is unreadable: {kind} {e.name!r} fails to read "
                              f"({type(e.error).__name__}: {e.error}): the file is damaged")

    def _damaged(self, gait_id: str, g: h5py.Group, error: Exception) -> LibraryError:
        """The named error for a gait whose read raised ``error``: the object that does not read, if found."""
        try:
            integrity.read_all(g)
        except integrity.UnreadableObject as e:
            return self._unreadable(gait_id, e)
        except Exception:
            pass
        return LibraryError(f"gait {gait_id!r} in {self.path} is unreadable: {type(error).__name__}: {error}")

    def verify(self) -> dict[str, Any]:
        """Read every gait's every attribute and dataset and check every digest (v2).

        Returns ``{path, schema_version, verifiable, gaits, damaged: [{object, error}], intact}``;
        the index digest and consistency were checked on open (a failure there raised).
        """
        damaged = []
        try:
            integrity.read_all(self._f[S.FAMILIES])
        except integrity.UnreadableObject as e:
            damaged.append({"object": f"/{S.FAMILIES}/{e.name}", "error": str(e)})
        gaits = self._f[S.GAITS]
        for gid in sorted(gaits):
            g = gaits[gid]
            try:
                if self.verifiable:
                    self._verified.discard(gid)
                    self._verify_gait(gid, g)
                else:
                    integrity.read_all(g)
            except integrity.UnreadableObject as e:
                damaged.append({"object": f"/{S.GAITS}/{gid}", "error": str(self._unreadable(gid, e))})
            except LibraryError as e:
                damaged.append({"object": f"/{S.GAITS}/{gid}", "error": str(e)})
        return {"path": str(self.path), "schema_version": self.schema_version, "verifiable": self.verifiable,
                "gaits": len(gaits), "damaged": damaged, "intact": not damaged}

    # -------------------------------------------------------------- lifetime
    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> Library:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __len__(self) -> int:
        return len(self._f[S.GAITS])

    def __contains__(self, gait_id: object) -> bool:
        return isinstance(gait_id, str) and gait_id in self._gait_index()

    # -------------------------------------------------------------- index
    def _gait_index(self) -> dict[str, GaitInfo]:
        if self._index is None:
            index = {}
            try:
                for gid, g in self._f[S.GAITS].items():
                    a = g.attrs
                    grid = _loads(a["grid"], f"gait {gid!r} attribute 'grid'")
                    sim = _loads(a["simulation"], f"gait {gid!r} attribute 'simulation'") \
                        if "simulation" in a else None
                    index[gid] = GaitInfo(gid, str(a["family"]), {k: float(v) for k, v in grid.items()},
                                          str(a["status"]), str(a["reason"]), *walk_of(sim))
            except LibraryError:
                raise
            except Exception as e:
                raise LibraryError(f"{self.path}: cannot read the gait index (corrupt file?): {e}") from None
            self._index = index
        return self._index

    def _grid(self) -> dict[str, dict[tuple[int, ...], list[str]]]:
        """family -> {grid index tuple: [gait ids]} (gaits off their family's axes are set aside)."""
        if self._grid_index is None:
            gi: dict[str, dict[tuple[int, ...], list[str]]] = {f: {} for f in self._axes}
            off: dict[str, list[str]] = {}
            for info in self._gait_index().values():
                axes = self._axes.get(info.family)
                idx = None
                if axes is not None and set(info.grid) == {a.name for a in axes}:
                    idx = tuple(a.index_of(info.grid[a.name]) for a in axes)
                if idx is None or None in idx:
                    off.setdefault(info.family, []).append(info.gait_id)
                else:
                    gi[info.family].setdefault(idx, []).append(info.gait_id)
            self._grid_index, self._off_grid = gi, off
        return self._grid_index

    # -------------------------------------------------------------- public
    def validate(self) -> None:
        """Read the whole index and place every gait on its family's grid, so a file that
        opens but cannot answer lookups fails here (LibraryError), not at a request."""
        self._grid()

    def families(self) -> list[str]:
        """Names of the declared families."""
        return sorted(self._axes)

    def axes(self, family: str) -> list[Axis]:
        """The grid axes of ``family`` (ValueError naming the valid families if unknown)."""
        try:
            return list(self._axes[family])
        except KeyError:
            raise ValueError(f"unknown family {family!r}; valid: {self.families()}") from None

    def certificates(self, family: str) -> dict[tuple[int, ...], certificates.Certificate] | None:
        """The cell certificates of ``family`` by cell (``library.certificates``), None when the
        library is not certified; read once (the index digest covers them)."""
        self.axes(family)
        if family not in self._certs:
            attrs = self._f[S.FAMILIES][family].attrs
            text = attrs.get(certificates.CERTIFICATES_ATTR)
            try:
                self._certs[family] = None if text is None else certificates.from_json(str(text))
            except ValueError as e:
                raise LibraryError(f"{self.path}: /families/{family} {e}") from None
        return self._certs[family]

    def certified(self, family: str) -> dict[str, Any] | None:
        """How ``family``'s cells were certified (thresholds, strides, controller, when), or None."""
        self.axes(family)
        text = self._f[S.FAMILIES][family].attrs.get(certificates.CERTIFIED_ATTR)
        return None if text is None else _loads(text, f"{self.path}: /families/{family} attribute 'certified'")

    def refinement(self, family: str) -> dict[str, Any] | None:
        """Which of ``family``'s grid values adaptive refinement added, the gaits they hold, the
        rounds and the build's budget (``refined``, SCHEMA.md), or None when none was run."""
        self.axes(family)
        text = self._f[S.FAMILIES][family].attrs.get(S.REFINED)
        return None if text is None else _loads(text, f"{self.path}: /families/{family} attribute 'refined'")

    def list(self, family: str | None = None, status: str | None = None,
             walks: bool | None = None) -> list[GaitInfo]:
        """Index entries, optionally of one family and/or status, sorted by gait id; ``walks=True``
        keeps the gaits that walked, ``walks=False`` every other one (fell, not simulated)."""
        if family is not None and family not in self._axes:
            raise ValueError(f"unknown family {family!r}; valid: {self.families()}")
        if status is not None and status not in S.STATUSES:
            raise ValueError(f"unknown status {status!r}; valid: {list(S.STATUSES)}")
        return [i for _, i in sorted(self._gait_index().items())
                if (family is None or i.family == family) and (status is None or i.status == status)
                and (walks is None or (i.walked is True) == walks)]

    def transitions(self) -> list[TransitionInfo]:
        """The stored transitions, sorted by id, each with the gait ids of its ends (its ``from``
        and ``to`` attributes); ConsistencyError when one lacks them or names a gait the file does
        not hold.  The listing does not check each transition's digest (76 of them took 2.1 s, and a
        first route request on a loaded server past its 5 s deadline): the digest covers those
        attributes and is checked when a transition is read (``get``, ``get_shared``), so a damaged
        end is refused where it would be used."""
        if self._transitions is not None:
            return list(self._transitions)
        out = []
        for info in self.list(S.TRANSITION_FAMILY) if S.TRANSITION_FAMILY in self._axes else []:
            g = self._f[S.GAITS][info.gait_id]
            ends = [str(g.attrs[a]) if a in g.attrs else None for a in S.TRANSITION_ATTRS]
            bad = [f"{a} = {e!r}" for a, e in zip(S.TRANSITION_ATTRS, ends) if e not in self._gait_index()]
            if bad:
                raise ConsistencyError(f"{self.path}: transition {info.gait_id!r}: {', '.join(bad)} is not a gait "
                                       "of the file")
            out.append(TransitionInfo(info, *ends))
        self._transitions = out
        return list(out)

    def at(self, family: str, index: tuple[int, ...]) -> GaitInfo | None:
        """The gait at a grid point (by axis indices): the solved one if several, else the first by id."""
        ids = self._grid().get(family, {}).get(tuple(index), [])
        if not ids:
            return None
        infos = [self._gait_index()[g] for g in sorted(ids)]
        return next((i for i in infos if i.status == "solved"), infos[0])

    def summary(self) -> dict[str, Any]:
        """Provenance (without the URDF text), counts per family and status, and coverage grids.

        ``coverage`` per family: ``axes``, ``shape`` and nested lists ``status``, ``gait_id``
        and ``walked`` indexed by axis indices ("missing" / None where no gait is stored);
        ``walks`` per family: of its solved gaits, how many ``walked``, ``fell`` and were
        ``not_simulated`` (``usable`` = ``walked``); ``off_grid``: gaits whose grid does not lie
        on the family's axes.
        """
        self._grid()  # builds the grid index and the off-grid lists
        index = self._gait_index()
        fams: dict[str, Any] = {}
        for fam in sorted(set(self._axes) | {i.family for i in index.values()}):
            counts = {s: 0 for s in S.STATUSES}
            for i in index.values():
                if i.family == fam:
                    counts[i.status] = counts.get(i.status, 0) + 1
            entry: dict[str, Any] = {"counts": counts, "total": sum(counts.values()),
                                     "walks": _walk_counts(i for i in index.values() if i.family == fam)}
            axes = self._axes.get(fam)
            if axes is not None:
                shape = tuple(len(a.values) for a in axes)
                status = np.full(shape, "missing", dtype=object)
                ids = np.full(shape, None, dtype=object)
                walked = np.full(shape, None, dtype=object)
                for idx in np.ndindex(*shape):
                    info = self.at(fam, idx)
                    if info is not None:
                        status[idx], ids[idx], walked[idx] = info.status, info.gait_id, info.walked
                entry["axes"] = [a.to_dict() for a in axes]
                entry["coverage"] = {"axes": [a.name for a in axes], "shape": list(shape),
                                     "status": status.tolist(), "gait_id": ids.tolist(),
                                     "walked": walked.tolist()}
            entry["off_grid"] = sorted(self._off_grid.get(fam, []))
            fams[fam] = entry
        prov = {k: v for k, v in self.provenance.items() if k not in ("robot_urdf", "sweep")}
        totals = {s: sum(f["counts"].get(s, 0) for f in fams.values()) for s in S.STATUSES}
        return {"path": str(self.path), **prov, "n_gaits": len(index), "counts": totals,
                "walks": _walk_counts(index.values()), "families": fams}

    def get(self, gait_id: str, arrays: bool = True) -> Gait:
        """One gait in full (GaitNotFound if absent; LibraryError if its data are unreadable).

        ``arrays=False`` reads the attributes, names, knot times ``t`` and ``stride`` only (cheap:
        enough for ``duration`` and ``speed``); every other array field stays None.
        """
        return self._verified_read(gait_id, lambda g: self._read_gait(gait_id, g, arrays))

    def duals_key(self, gait_id: str) -> str | None:
        """The program layout key of the multipliers ``gait_id`` stores (``duals``' attribute
        ``layout_key``, SCHEMA.md), None when it stores none: that attribute alone is read (its
        gait verified as by ``get``).  GaitNotFound / LibraryError as ``get``."""
        return self._verified_read(gait_id, lambda g: str(g[S.DUALS].attrs[S.DUALS_KEY]) if S.DUALS in g else None)

    def _verified_read(self, gait_id: str, read: Any) -> Any:
        """``read(group)`` of gait ``gait_id`` once its digest is verified: GaitNotFound if absent, the
        named LibraryError (``_damaged``) when it does not read."""
        g = self._f[S.GAITS].get(gait_id) if isinstance(gait_id, str) and gait_id else None
        if not isinstance(g, h5py.Group):
            raise GaitNotFound(f"no gait {gait_id!r} in {self.path}")
        try:
            self._verify_gait(gait_id, g)
            return read(g)
        except LibraryError:
            raise
        except Exception as e:
            raise self._damaged(gait_id, g, e) from None

    def get_shared(self, gait_id: str) -> Gait:
        """Like ``get`` but cached and with read-only arrays: the least recently used gaits are
        dropped once their arrays (``gait.array_bytes``) pass ``cache_bytes`` (``cache.ByteLRU``;
        a gait larger than that alone is returned uncached).  Thread-safe: concurrent readers of
        one gait may both read it, and the first one stored is the one shared.

        For hot paths that only read (interpolated queries); do not modify the result.
        """
        gait = self._cache.get(gait_id)
        if gait is None:
            gait = self.get(gait_id)
            freeze(gait)
            gait = self._cache.put(gait_id, gait)
        return gait

    def cache_usage(self) -> tuple[int, int]:
        """(gaits, bytes of their arrays) in ``get_shared``'s cache now."""
        return self._cache.usage()

    def _read_gait(self, gait_id: str, g: h5py.Group, arrays: bool = True) -> Gait:
        a = g.attrs
        missing = [k for k in S.GAIT_ATTRS if k not in a]
        if missing:
            raise LibraryError(f"gait {gait_id!r} lacks attribute(s) {missing}")
        js = {k: _loads(a[k], f"gait {gait_id!r} attribute {k!r}") for k in S.JSON_GAIT_ATTRS}
        gait = Gait(
            gait_id=gait_id, family=str(a["family"]), grid={k: float(v) for k, v in js["grid"].items()},
            status=str(a["status"]), reason=str(a["reason"]), spec=js["spec"], warm_start=str(a["warm_start"]),
            solver=js["solver"], check=js["check"], simulation=js["simulation"], slacks=js["slacks"],
        )
        if S.NAMES in g:
            names = g[S.NAMES]
            for ds, attr in S.NAME_DATASETS:
                if ds in names:
                    setattr(gait, attr or "force_components", _strings(names[ds]))
        if not arrays:
            if "knots" in g:
                gait.t, gait.stride = g["knots/t"][()], g["stride"][()]
            return gait
        if "knots" in g:
            for path, attr, _, _ in S.KNOT_DATASETS:
                setattr(gait, attr, g[path][()])
            gait.virtual = gait.virtual.astype(bool)
            gait.stance = _strings(g[S.STANCE])
        if S.DUALS in g:
            d = g[S.DUALS]
            gait.duals = {"key": str(d.attrs[S.DUALS_KEY]), **{name: d[name][()] for name, _ in S.DUAL_DATASETS}}
        if S.SAMPLES in g:
            s = g[S.SAMPLES]
            arrays = {name: s[name][()] for name, *_ in S.SAMPLE_DATASETS}
            gait.samples = _samples(gait, arrays, float(s.attrs[S.RATE_HZ]))
        return gait

    def __repr__(self) -> str:
        return f"Library({str(self.path)!r}, {len(self)} gaits, families={self.families()})"

