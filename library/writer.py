"""Write gaits into a library file, and replace a served library atomically.

* ``write_gait(h5, gait_id, record, samples, family, grid)`` writes one gait group
  (``/gaits/<gait_id>``) into an open h5py file.  ``record`` is a ``GaitRecord``
  (``library.record``: a ``generator.result.GaitResult``, a library ``Gait``, a
  ``PlainRecord``) or a plain dict with the same keys; ``samples`` a ``Trajectory`` (or
  its ``as_dict()``).  A failed gait is written too (attributes always, arrays when it has them).
* ``LibraryWriter`` assembles a whole library in a temporary file next to the target
  and, on ``commit()``, fsyncs it and ``os.replace``-s it over the target, so a reader
  of the old file never sees a half-written one.  On an exception the temporary file
  is removed and the target is left as it was.
* ``write_single_gait_file`` is the CLI's one-gait file: the same layout, one gait.
* ``write_root_attrs`` stores the root attributes that ``library.provenance.provenance()`` fills (time, versions, git commit and dirty flag).
* Schema v2: ``LibraryWriter.commit()`` seals the file (``library.integrity.seal``: every
  gait's digest, then the index digest) as its last step before the rename; a file put
  together by hand with ``write_gait`` must be sealed the same way, or readers refuse it.

Everything is validated before anything is written, and errors name the field.
Imports only numpy, h5py and the standard library (never ``generator/``).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import secrets
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from gaitlib.library import certificates as C
from gaitlib.library import schema as S
from gaitlib.library.integrity import seal
from gaitlib.library.provenance import dirty_str, now
from gaitlib.library.record import GaitRecord, as_record, plain
from gaitlib.library.trajectory import Trajectory
from gaitlib.library.units import dataset_attrs

__all__ = [
    "LibraryWriter",
    "output_problem",
    "write_family",
    "write_gait",
    "write_root_attrs",
    "write_single_gait_file",
]

_STR = h5py.string_dtype("utf-8")


# ------------------------------------------------------------------ small helpers
def _json(x: Any) -> str:
    return json.dumps(plain(x), sort_keys=True, allow_nan=False)


def _spec_json(spec: Any) -> str:
    """The spec as a JSON string: ``spec.to_json()``, a dict, or a JSON string."""
    if spec is None:
        raise ValueError("record.spec is missing: every gait stores its spec")
    if hasattr(spec, "to_json"):
        text = spec.to_json()
    elif isinstance(spec, str):
        text = spec
    elif isinstance(spec, Mapping):
        text = _json(spec)
    else:
        raise ValueError(f"record.spec must have .to_json(), be a dict or a JSON string; got {type(spec).__name__}")
    try:
        json.loads(text)
    except ValueError as e:
        raise ValueError(f"record.spec is not valid JSON: {e}") from None
    return text


def _grid(grid: Mapping[str, Any]) -> dict[str, float]:
    if not isinstance(grid, Mapping):
        raise ValueError(f"grid must be a dict {{axis: value}}, got {type(grid).__name__}")
    out = {}
    for k, v in grid.items():
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
            raise ValueError(f"grid[{k!r}] must be a finite number, got {v!r}")
        out[str(k)] = float(v)
    return out


def _axes(axes: Any) -> list[dict[str, Any]]:
    """Normalize axes: ``[{"name", "values"}]`` or ``{name: values}`` -> validated list."""
    items = list(axes.items()) if isinstance(axes, Mapping) else [(a["name"], a["values"]) for a in axes]
    out, seen = [], set()
    for name, values in items:
        if not isinstance(name, str) or not name:
            raise ValueError(f"axis name must be a non-empty string, got {name!r}")
        if name in seen:
            raise ValueError(f"axis {name!r} is given twice")
        seen.add(name)
        vals = np.asarray(values, dtype=float).ravel()
        if vals.size == 0 or not np.all(np.isfinite(vals)):
            raise ValueError(f"axis {name!r}: values must be a non-empty list of finite numbers, got {values!r}")
        if vals.size > 1 and not np.all(np.diff(vals) > 0):
            raise ValueError(f"axis {name!r}: values must be strictly ascending, got {vals.tolist()}")
        out.append({"name": name, "values": vals.tolist()})
    return out


def _on_axis(value: float, values: list[float]) -> bool:
    scale = max(1.0, max(abs(v) for v in values))
    return any(abs(value - v) <= 1e-9 * scale for v in values)


def _check_grid_against(family: str, axes: list[dict[str, Any]], grid: dict[str, float]) -> None:
    names = [a["name"] for a in axes]
    if set(grid) != set(names):
        raise ValueError(f"grid keys {sorted(grid)} do not match the axes of family {family!r}: {names}")
    for a in axes:
        if not _on_axis(grid[a["name"]], a["values"]):
            raise ValueError(
                f"grid[{a['name']!r}] = {grid[a['name']]:g} is not a value of the {family!r} axis: {a['values']}"
            )


def _array(name: str, x: Any, dtype: Any, shape: tuple[int | None, ...]) -> np.ndarray:
    """``x`` as an array of ``dtype`` with ``shape`` (None: any length); finite floats."""
    try:
        a = np.asarray(x, dtype=dtype)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name}: cannot convert to {np.dtype(dtype).name}: {e}") from None
    if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape)):
        want = "(" + ", ".join("?" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{name} has shape {a.shape}, expected {want}")
    if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf")
    return a


def _names(name: str, x: Any, n: int | None) -> list[str]:
    if x is None:
        raise ValueError(f"{name} is missing")
    out = [str(s) for s in x]
    if n is not None and len(out) != n:
        raise ValueError(f"{name} has {len(out)} names, the arrays have {n} columns")
    return out


def _has_arrays(record: GaitRecord) -> bool:
    t = record.t
    return t is not None and np.size(t) > 0


def _collect_arrays(record: GaitRecord) -> dict[str, Any]:
    """Validate and gather the knot/collocation/impact arrays and names of a record."""
    t = _array("t", record.t, np.float64, (None,))
    K = t.shape[0]
    if K > 1 and not np.all(np.diff(t) >= 0):
        raise ValueError("t (knot times) must be non-decreasing")
    q = _array("q", record.q, np.float64, (K, None))
    nq = q.shape[1]
    u = _array("u", record.u, np.float64, (K, None))
    nu = u.shape[1]
    shapes = {
        "t": (K,), "mode": (K,), "virtual": (K,), "q": (K, nq), "v": (K, nq), "vdot": (K, nq), "u": (K, nu),
        "forces": (K, S.N_CONTACTS, S.N_FORCE),
        "interval_knot": (None,), "forces_c": (None, S.N_CONTACTS, S.N_FORCE), "gamma_c": (None, None),
        "impact_knot": (None,), "impulses": (None, S.N_CONTACTS, S.N_FORCE),
        "footholds": (None, 2), "stride": (2,),
    }
    out: dict[str, Any] = {}
    for path, attr, dtype, _ in S.KNOT_DATASETS:
        x = getattr(record, attr, None)
        if x is None:
            raise ValueError(f"record.{attr} is missing (needed for {path})")
        if attr == "virtual":
            x = np.asarray(x).astype(bool)
        out[path] = _array(attr, x, dtype, shapes[attr])
    C = out["collocation/interval_knot"].shape[0]
    I = out["impacts/knot"].shape[0]
    M = out["footholds"].shape[0]
    for path, n, what in (("collocation/forces", C, "interval_knot"), ("collocation/gamma", C, "interval_knot"),
                          ("impacts/impulses", I, "impact_knot")):
        if out[path].shape[0] != n:
            raise ValueError(f"{path} has {out[path].shape[0]} rows, {what} has {n}")
    stance = _names("stance", getattr(record, "stance", None), M)
    out[S.STANCE] = stance
    out["names/q"] = _names("q_names", getattr(record, "q_names", None), nq)
    out["names/u"] = _names("u_names", getattr(record, "u_names", None), nu)
    out["names/contacts"] = _names("contact_names", getattr(record, "contact_names", None), S.N_CONTACTS)
    out["names/force_components"] = list(S.FORCE_COMPONENTS)
    out["_dims"] = (K, nq, nu, float(t[0]), float(t[-1]))
    return out


def _collect_duals(duals: Any) -> dict[str, Any] | None:
    """IPOPT's multipliers of a record (``{"key", "lam_x", "lam_g"}``), validated; None when it has none."""
    if duals is None:
        return None
    if not isinstance(duals, Mapping) or not all(k in duals for k in ("key", "lam_x", "lam_g")):
        raise ValueError("record.duals must be a mapping with 'key', 'lam_x' and 'lam_g'")
    key = str(duals["key"])
    if not re.fullmatch(r"[0-9a-f]{40}", key):
        raise ValueError(f"record.duals['key'] = {key!r} must be 40 hex digits (a program layout key)")
    out = {"key": key}
    for name, _ in S.DUAL_DATASETS:
        out[name] = _array(f"duals[{name!r}]", duals[name], np.float64, (None,))
    return out


def _collect_samples(samples: Trajectory | Mapping[str, Any], dims: tuple) -> dict[str, Any]:
    """Validate the sampled gait against the knot dimensions (nq, nu, time span)."""
    if isinstance(samples, Trajectory):
        samples = samples.as_dict()
    if not isinstance(samples, Mapping):
        raise ValueError("samples must be a Trajectory or a dict with t, q, v, vdot, u, forces, rate_hz; "
                         f"got {type(samples).__name__}")
    missing = [k for k, *_ in S.SAMPLE_DATASETS if k not in samples] + ([] if S.RATE_HZ in samples else [S.RATE_HZ])
    if missing:
        raise ValueError(f"samples is missing {missing}")
    rate = samples[S.RATE_HZ]
    if isinstance(rate, bool) or not isinstance(rate, (int, float, np.number)) or not 0 < rate <= 1e5:
        raise ValueError(f"samples['rate_hz'] = {rate!r} must be a number in (0, 100000]")
    t = _array("samples['t']", samples["t"], np.float64, (None,))
    N = t.shape[0]
    if N < 2 or not np.all(np.diff(t) > 0):
        raise ValueError("samples['t'] must hold at least 2 strictly increasing times")
    nq, nu, t0, t1 = dims[1:5]
    q = _array("samples['q']", samples["q"], np.float64, (N, nq))
    u = _array("samples['u']", samples["u"], np.float64, (N, nu))
    out = {"t": t, "q": q, "u": u,
           "v": _array("samples['v']", samples["v"], np.float64, (N, q.shape[1])),
           "vdot": _array("samples['vdot']", samples["vdot"], np.float64, (N, q.shape[1])),
           "forces": _array("samples['forces']", samples["forces"], np.float64, (N, S.N_CONTACTS, S.N_FORCE)),
           S.RATE_HZ: float(rate)}
    if abs(t[0] - t0) > S.SAMPLE_SPAN_TOL or abs(t[-1] - t1) > S.SAMPLE_SPAN_TOL:
        raise ValueError(
            f"samples['t'] spans [{t[0]:.9g}, {t[-1]:.9g}] s but the knots span [{t0:.9g}, {t1:.9g}] s: "
            "samples must include both ends of the gait (the last step may be shorter than 1/rate_hz)"
        )
    return out


def _dataset(g: h5py.Group, path: str, data: Any) -> h5py.Dataset:
    """Create a dataset stored as one chunk with a fletcher32 checksum (corruption is
    detected on read); gzip+shuffle as well when it is big enough for that to help."""
    if isinstance(data, list):  # names: variable-length UTF-8 strings
        return g.create_dataset(path, data=np.array(data, dtype=object), dtype=_STR)
    if data.size == 0:  # empty arrays cannot be chunked
        return g.create_dataset(path, data=data)
    if data.nbytes >= S.COMPRESS_MIN_BYTES:
        return g.create_dataset(path, data=data, chunks=data.shape, compression="gzip",
                                compression_opts=S.GZIP_LEVEL, shuffle=True, fletcher32=True)
    return g.create_dataset(path, data=data, chunks=data.shape, fletcher32=True)


def _describe(ds: h5py.Dataset, path: str, names: Mapping[str, list[str]]) -> None:
    """The ``units``, ``dims``, ``columns`` (and ``components``) attributes of a gait dataset
    (``library.units``), so HDFView and MATLAB users read it without SCHEMA.md."""
    for k, v in dataset_attrs(path, names).items():
        ds.attrs[k] = v


# ------------------------------------------------------------------ file-level pieces
def write_root_attrs(f: h5py.File, prov: Mapping[str, Any] | None) -> None:
    """Write the root attributes; fills what ``prov`` lacks ("unknown", "", now, sha256)."""
    prov = dict(prov or {})
    unknown = set(prov) - set(S.ROOT_ATTRS)
    if unknown:
        raise ValueError(f"unknown provenance key(s) {sorted(unknown)}; valid: {list(S.ROOT_ATTRS[1:])}")
    urdf = str(prov.get("robot_urdf", "") or "")
    versions = prov.get("library_versions", {})
    attrs = {
        "created": prov.get("created") or now(),
        "generator_version": str(prov.get("generator_version", "unknown")),
        "git_commit": str(prov.get("git_commit", "unknown")),
        "git_dirty": dirty_str(prov.get("git_dirty", "unknown")),
        "library_versions": versions if isinstance(versions, str) else _json(versions),
        "robot_urdf": urdf,
        "robot_urdf_sha256": prov.get("robot_urdf_sha256") or hashlib.sha256(urdf.encode()).hexdigest(),
        "sweep": str(prov.get("sweep", "") or ""),
    }
    f.attrs["schema_version"] = np.int64(S.SCHEMA_VERSION)
    for k, v in attrs.items():
        f.attrs[k] = str(v)
    f.require_group(S.FAMILIES)
    f.require_group(S.GAITS)


def write_family(f: h5py.File, family: str, axes: Any) -> list[dict[str, Any]]:
    """Declare (or re-declare identically) ``/families/<family>`` with its grid axes."""
    S.check_name("family", family)
    ax = _axes(axes)
    g = f.require_group(S.FAMILIES).require_group(family)
    if S.AXES in g.attrs and json.loads(g.attrs[S.AXES]) != ax:
        raise ValueError(f"family {family!r} is already declared with other axes: {g.attrs[S.AXES]}")
    g.attrs[S.AXES] = _json(ax)
    return ax


def _root(h5: h5py.Group) -> h5py.Group:
    """The group that holds /gaits and /families (the file itself, normally)."""
    if h5.name.rstrip("/").endswith("/" + S.GAITS):
        return h5.parent
    return h5


def write_gait(
    h5: h5py.Group,
    gait_id: str,
    record: GaitRecord | Mapping[str, Any],
    samples: Trajectory | Mapping[str, Any] | None,
    family: str,
    grid: Mapping[str, Any],
    *,
    overwrite: bool = True,
) -> h5py.Group:
    """Write one gait as ``/gaits/<gait_id>`` into an open library (file or its /gaits group).

    Attributes are always written; the arrays when the record has them (``record.t``
    non-empty) and ``samples`` when given (only with the arrays: the samples' names and
    modes are read from the knots).  A ``solved`` gait must have both.  If the
    family is declared in the file, ``grid`` must lie on its axes.  Nothing is written
    when validation fails; a half-written group is removed on any error.
    """
    S.check_name("gait id", gait_id)
    S.check_name("family", family)
    grid_ = _grid(grid)
    rec = as_record(record)
    if rec.status not in S.STATUSES:
        raise ValueError(f"status = {rec.status!r} must be one of {list(S.STATUSES)}")
    attrs = {
        "spec": _spec_json(rec.spec),
        "family": family,
        "grid": _json(grid_),
        "status": rec.status,
        "reason": str(rec.reason or ""),
        "warm_start": str(rec.warm_start or ""),
        "solver": _json(rec.solver or {}),
        "check": _json(rec.check or {}),
        "simulation": _json(rec.simulation),
        "slacks": _json(rec.slacks or {}),
    }
    arrays = _collect_arrays(rec) if _has_arrays(rec) else None
    if samples is not None and arrays is None:  # the reader needs the knots' names and modes
        raise ValueError(f"gait {gait_id!r} has samples but no knot arrays (record.t is empty)")
    samp = _collect_samples(samples, arrays["_dims"]) if samples is not None else None
    # the multipliers of a solution only: a failed solve's are of no use to a warm start
    duals = _collect_duals(getattr(rec, "duals", None)) if arrays is not None and rec.status == "solved" else None
    if rec.status == "solved" and (arrays is None or samp is None):
        raise ValueError(f"gait {gait_id!r} is solved but has no {'arrays' if arrays is None else 'samples'}")

    root = _root(h5)
    fam = root.get(f"{S.FAMILIES}/{family}")
    if fam is not None and S.AXES in fam.attrs:
        _check_grid_against(family, json.loads(fam.attrs[S.AXES]), grid_)
    gaits = root.require_group(S.GAITS)
    if gait_id in gaits:
        if not overwrite:
            raise ValueError(f"gait {gait_id!r} is already in the library")
        del gaits[gait_id]
    g = gaits.create_group(gait_id)
    try:
        for k, v in attrs.items():
            g.attrs[k] = v
        if arrays is not None:
            names = {"q": arrays["names/q"], "u": arrays["names/u"], "contacts": arrays["names/contacts"]}
            for path, data in arrays.items():
                if not path.startswith("_"):
                    _describe(_dataset(g, path, data), path, names)
        if duals is not None:
            dg = g.create_group(S.DUALS)
            dg.attrs[S.DUALS_KEY] = duals["key"]
            for name, _ in S.DUAL_DATASETS:
                _describe(_dataset(dg, name, duals[name]), f"{S.DUALS}/{name}", names)
        if samp is not None:
            sg = g.create_group(S.SAMPLES)
            sg.attrs[S.RATE_HZ] = samp[S.RATE_HZ]
            for name, *_ in S.SAMPLE_DATASETS:
                _describe(_dataset(sg, name, samp[name]), f"{S.SAMPLES}/{name}", names)
    except BaseException:
        del gaits[gait_id]
        raise
    return g


# ------------------------------------------------------------------ atomic files
def output_problem(path: str | os.PathLike, name: str) -> str | None:
    """Why a file cannot be written at ``path`` (a directory; a folder that cannot be made or is not
    writable, proven by creating a file there), as a message naming the option ``name`` and the
    path, or None; the folder is made if missing.  For checking an output before the work that fills it."""
    import tempfile

    p = Path(path)
    if p.is_dir():
        return f"{name} {str(path)!r} is a directory; give a file name"
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        return f"{name} {str(path)!r}: cannot make the folder {str(p.parent)!r}: {e.strerror or e}"
    try:
        with tempfile.NamedTemporaryFile(dir=p.parent, prefix=f".{p.name}.probe."):
            pass
    except OSError as e:
        return f"{name} {str(path)!r}: the folder {str(p.parent)!r} is not writable: {e.strerror or e}"
    return None


def _tmp_path(target: Path) -> Path:
    """A fresh hidden name beside ``target`` (same filesystem, so os.replace is atomic)."""
    return target.parent / f".{target.name}.tmp.{os.getpid()}.{secrets.token_hex(4)}"


def _fsync_replace(tmp: Path, target: Path) -> None:
    """fsync ``tmp``, rename it over ``target`` (atomic on POSIX), fsync the directory."""
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, target)
    try:
        dfd = os.open(target.parent, os.O_RDONLY)
    except OSError:  # e.g. Windows: directories cannot be opened
        return
    try:
        os.fsync(dfd)
    except OSError:
        pass
    finally:
        os.close(dfd)


class LibraryWriter:
    """Assemble a library next to ``path`` and replace ``path`` atomically on commit.

    Use as a context manager: a clean exit commits, an exception aborts (the temporary
    file is removed, the old library at ``path`` is untouched)::

        with LibraryWriter("lib.h5", provenance(urdf, sweep_text)) as w:
            w.add_family("stairs", {"rise": [0.0, 0.03], "speed": [0.3, 0.5]})
            w.add_gait("stairs-r0.03-v0.5", result, samples, "stairs", {"rise": 0.03, "speed": 0.5})

    A process killed mid-build leaves only a hidden ``.<name>.tmp.<pid>.<random>`` file beside the
    target (never a damaged target); it can be deleted.
    """

    def __init__(self, path: str | os.PathLike, provenance: Mapping[str, Any] | None = None) -> None:
        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise ValueError(f"directory {str(self.path.parent)!r} does not exist")
        self.tmp_path = _tmp_path(self.path)
        self._families: dict[str, list[dict[str, Any]]] = {}
        self._points: dict[tuple[str, tuple[int, ...]], str] = {}  # (family, axis indices) -> gait id
        try:
            # "x": a new file, created with the umask's mode; HDF5 1.10 format (see SCHEMA.md)
            self._file: h5py.File | None = h5py.File(self.tmp_path, "x", libver=S.LIBVER)
            write_root_attrs(self._file, provenance)
        except BaseException:
            self.abort()
            raise

    @property
    def file(self) -> h5py.File:
        if self._file is None:
            raise ValueError("the writer is closed (committed or aborted)")
        return self._file

    def add_family(self, family: str, axes: Any) -> None:
        """Declare a family and its grid axes (``{name: values}`` or ``[{name, values}]``)."""
        self._families[family] = write_family(self.file, family, axes)

    def add_families_of(self, points: Any) -> None:
        """Declare the families of some grid points (``(family, grid)`` pairs, ``grid`` a mapping or
        ``(axis, value)`` pairs), each axis holding the points' values: the ends of a transition
        file (``gaitlib transition``'s T.h5, a build's transition checkpoint)."""
        axes: dict[str, dict[str, set[float]]] = {}
        for family, grid in points:
            for k, v in (grid.items() if isinstance(grid, Mapping) else grid):
                axes.setdefault(family, {}).setdefault(k, set()).add(v)
        for family, ax in axes.items():
            self.add_family(family, {k: sorted(v) for k, v in ax.items()})

    def add_gait(self, gait_id: str, record: GaitRecord | Mapping[str, Any],
                 samples: Trajectory | Mapping[str, Any] | None, family: str, grid: Mapping[str, Any]) -> None:
        """Write one gait (see ``write_gait``); its family must be declared first, and each
        grid point of a family holds at most one gait."""
        if family not in self._families:
            raise ValueError(
                f"family {family!r} is not declared; add_family() it first (declared: {sorted(self._families)})"
            )
        key = self._claim(gait_id, family, _grid(grid))
        write_gait(self.file, gait_id, record, samples, family, grid, overwrite=False)
        self._points[key] = gait_id

    def add_transition(self, gait_id: str, record: GaitRecord | Mapping[str, Any],
                       samples: Trajectory | Mapping[str, Any] | None, source: str, target: str) -> None:
        """Write a transition from gait ``source`` to gait ``target`` (both written already) as a
        gait of ``schema.TRANSITION_FAMILY`` with its ``from`` and ``to`` attributes (SCHEMA.md)."""
        missing = [x for x in (source, target) if x not in self.file[S.GAITS]]
        if missing:
            raise ValueError(f"transition {gait_id!r}: its end gait(s) {missing} are not written yet; add_gait() them first")
        if S.TRANSITION_FAMILY not in self._families:
            self.add_family(S.TRANSITION_FAMILY, {})
        g = write_gait(self.file, gait_id, record, samples, S.TRANSITION_FAMILY, {}, overwrite=False)
        for name, value in zip(S.TRANSITION_ATTRS, (source, target)):
            g.attrs[name] = value

    def _claim(self, gait_id: str, family: str, grid: dict[str, float]) -> tuple[str, tuple[int, ...]]:
        """Check the grid point is on the family's axes and not taken by another gait."""
        if family == S.TRANSITION_FAMILY:  # transitions are not on a grid: one per id
            return (family, (gait_id,))
        axes = self._families[family]
        _check_grid_against(family, axes, grid)
        idx = tuple(int(np.argmin([abs(grid[a["name"]] - v) for v in a["values"]])) for a in axes)
        key = (family, idx)
        if key in self._points:
            raise ValueError(f"grid point {grid} of family {family!r} already holds gait {self._points[key]!r}")
        return key

    def set_certificates(self, family: str, certificates_json: str, certified_json: str) -> None:
        """Store a declared family's cell certificates and how they were judged
        (``library.certificates``: JSON texts; the index digest covers them)."""
        if family not in self._families:
            raise ValueError(f"family {family!r} is not declared (declared: {sorted(self._families)})")
        g = self.file[S.FAMILIES][family]
        g.attrs[C.CERTIFICATES_ATTR] = certificates_json
        g.attrs[C.CERTIFIED_ATTR] = certified_json

    def set_refinement(self, family: str, refined_json: str) -> None:
        """Store which of a declared family's grid values adaptive refinement added, and the
        budget it used (``refined``, SCHEMA.md; the index digest covers it)."""
        if family not in self._families:
            raise ValueError(f"family {family!r} is not declared (declared: {sorted(self._families)})")
        self.file[S.FAMILIES][family].attrs[S.REFINED] = refined_json

    def gait_ids(self) -> list[str]:
        """The gaits written so far."""
        return sorted(self.file[S.GAITS].keys())

    def add_from_file(self, path: str | os.PathLike, gait_ids: Iterable[str] | None = None) -> list[str]:
        """Copy gaits (all, or ``gait_ids``) from another library file, e.g. per-gait checkpoints.

        Each copied gait's family must be declared here and its grid must lie on its axes.
        """
        copied = []
        with h5py.File(path, "r") as src:
            ids = list(src[S.GAITS].keys()) if gait_ids is None else list(gait_ids)
            for gid in ids:
                g = src[S.GAITS].get(gid)
                if g is None:
                    raise ValueError(f"gait {gid!r} is not in {str(path)!r}")
                fam = str(g.attrs["family"])
                if fam not in self._families:
                    raise ValueError(f"gait {gid!r} belongs to undeclared family {fam!r}")
                if gid in self.file[S.GAITS]:
                    raise ValueError(f"gait {gid!r} is already in the library")
                key = self._claim(gid, fam, _grid(json.loads(g.attrs["grid"])))
                src.copy(g, self.file[S.GAITS], name=gid)
                self._points[key] = gid
                copied.append(gid)
        return copied

    def commit(self) -> Path:
        """Close, fsync and atomically replace the target; returns the target path."""
        f = self.file
        try:
            seal(f)  # schema v2: every gait's digest, then the index digest (SCHEMA.md "Integrity")
            f.flush()
            f.close()
            self._file = None
            _fsync_replace(self.tmp_path, self.path)
        except BaseException:
            self.abort()
            raise
        return self.path

    def abort(self) -> None:
        """Discard the library being assembled (the target is left as it was)."""
        f, self._file = getattr(self, "_file", None), None
        if f is not None:
            try:
                f.close()
            except Exception:
                pass
        try:
            os.unlink(self.tmp_path)
        except FileNotFoundError:
            pass

    def __enter__(self) -> LibraryWriter:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()


def rewrite_with_certificates(path: str | os.PathLike, certificates: Mapping[str, tuple[str, str]]) -> Path:
    """Replace the library at ``path`` atomically by a copy whose families carry ``certificates``
    ({family: (certificates JSON, certified JSON)}); every gait, family and root attribute is kept
    (``created`` included, and every other family attribute, such as ``refined``), the digests are
    sealed anew.  The old file stays intact on any error."""
    path = Path(path)
    skip = {S.AXES, C.CERTIFICATES_ATTR, C.CERTIFIED_ATTR}
    with h5py.File(path, "r") as src:
        prov = {k: (src.attrs[k] if k == "library_versions" else str(src.attrs[k])) for k in S.ROOT_ATTRS[1:]}
        fams = {name: json.loads(g.attrs[S.AXES]) for name, g in src[S.FAMILIES].items()}
        kept = {name: {k: g.attrs[k] for k in g.attrs if k not in skip} for name, g in src[S.FAMILIES].items()}
    with LibraryWriter(path, prov) as w:
        for name, axes in fams.items():
            w.add_family(name, axes)
            for k, v in kept[name].items():
                w.file[S.FAMILIES][name].attrs[k] = v
        w.add_from_file(path)
        for name, (certs, meta) in certificates.items():
            w.set_certificates(name, certs, meta)
    return path


def _default_family_grid(record: GaitRecord | Mapping[str, Any]) -> tuple[str, dict[str, float]]:
    """For a one-gait file: family = the spec's terrain kind, grid = {"speed": spec speed}."""
    try:
        spec = json.loads(_spec_json(as_record(record).spec))
    except ValueError:
        return "single", {}
    kind = spec.get("terrain", {}).get("kind") if isinstance(spec.get("terrain"), dict) else None
    speed = spec.get("speed")
    grid = {"speed": float(speed)} if isinstance(speed, (int, float)) and math.isfinite(speed) else {}
    return (kind if isinstance(kind, str) else "single"), grid


def write_single_gait_file(
    path: str | os.PathLike,
    record: GaitRecord | Mapping[str, Any],
    samples: Trajectory | Mapping[str, Any] | None,
    provenance: Mapping[str, Any] | None,
    *,
    gait_id: str | None = None,
    family: str | None = None,
    grid: Mapping[str, Any] | None = None,
) -> Path:
    """A library file holding one gait (the CLI's ``solve --out``), written atomically.

    Defaults: ``gait_id`` = ``record.spec.key()`` (or "gait"), ``family`` = the spec's
    terrain kind, ``grid`` = {"speed": spec speed}; the family's axes are the grid's
    single values.  On any error no file is left at ``path`` (an old one is kept).
    """
    fam_d, grid_d = _default_family_grid(record)
    family = family or fam_d
    grid_ = _grid(grid if grid is not None else grid_d)
    if gait_id is None:
        spec = as_record(record).spec
        gait_id = spec.key() if hasattr(spec, "key") else "gait"
    with LibraryWriter(path, provenance) as w:
        w.add_family(family, {k: [v] for k, v in grid_.items()})
        w.add_gait(gait_id, record, samples, family, grid_)
    return Path(path)
