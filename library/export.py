"""Gaits in the shapes controllers read: ROS 2 JointTrajectory JSON, CSV with units, .npz, MATLAB .mat.

Every format is made from a ``Trajectory`` (a gait's exact trajectory sampled at a rate,
``Gait.trajectory().at(rate_hz)``, or an interpolated blend sampled the same way,
``Blend.trajectory().at(rate_hz)``, at any rate of ``piecewise.RATE_RANGE``) and a metadata dict
(``export_meta``: the library, its commit, the source gaits and weights, the rate):

* ``joint_trajectory``: ``{"joint_trajectory": <trajectory_msgs/msg/JointTrajectory>, "sidecar": {...}}``.
  The message part has exactly the message's fields (``header {stamp {sec, nanosec}, frame_id}``,
  ``joint_names``: the URDF's actuated joints, ``points[]`` with ``positions``, ``velocities``,
  ``accelerations``, ``effort`` (N m) and ``time_from_start {sec, nanosec}`` from the first
  sample), so ``rosidl_runtime_py.set_message_fields`` fills a message from it.  The
  message has no place for the floating base or the contacts; the ``sidecar`` holds them:
  ``base`` (``names``, ``units``, ``positions``/``velocities``/``accelerations`` per point),
  ``contact_schedule`` (per mode its ``stance`` side, ``start_s``/``end_s`` from the first
  sample, the stance ``contacts``; ``touchdowns_s``), ``mode`` and ``stance`` per point,
  ``forces`` (``contacts``, ``components`` x, z, ``values`` per point, N) and ``meta``.
* ``csv``: ``#`` metadata lines (``# key: value``, the values JSON), then a header with units
  (``t[s]``, ``mode``, ``stance``, ``q_left_knee[rad]``, ``v_..[rad/s]``, ``vdot_..[rad/s^2]``,
  ``u_..[N m]``, ``f_<contact>_x[N]``/``_z[N]``), then one row per sample, 9 significant digits.
* ``npz``: numpy arrays ``t, q, v, vdot, u, forces, mode, touchdowns`` and the string arrays
  ``stance`` (per mode), ``q_names, u_names, contact_names, force_components``, ``meta`` (JSON);
  ``np.load(path)`` reads it without pickles.
* ``mat``: a MATLAB v7.3 MAT-file (HDF5 with MATLAB's 512-byte header), written with h5py.
  ``load`` gives ``t`` (N x 1), ``q``, ``v``, ``vdot`` (N x nq), ``u`` (N x nu), ``forces``
  (N x 4 x 2), ``mode`` (N x 1, 0-based), ``touchdowns``, ``rate_hz`` and the char rows
  ``q_names``, ``u_names``, ``contact_names``, ``stance`` (comma-separated) and ``meta`` (JSON).
  Each variable is stored transposed (HDF5 shape (nq, N) for q), which is MATLAB's column-major
  order: ``load`` and ``h5read(file, '/q')`` both give N x nq; plain HDF5 readers in C order
  (h5py) see the transpose.

* ``bezier``: JSON, per mode the joint angles as Bezier polynomials (degree 5 by default) over
  the ``phase`` controller's phase variable, with the fit error (``library.bezier``).

``to_csv`` is the older plain CSV (``t, q_*, v_*, u_*, f_*``, no units) of ``gaitlib query --csv``
and the server's ``/csv`` routes.  Imports only numpy, h5py and the standard library.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from gaitlib.library.bezier import DEFAULT_DEGREE, check_degree, fit
from gaitlib.library.piecewise import shared_trajectory
from gaitlib.library.trajectory import Trajectory
from gaitlib.library.units import coordinate_unit

__all__ = ["FORMATS", "MEDIA_TYPES", "SUFFIXES", "ExportError", "csv_columns", "export", "export_meta", "select", "joint_trajectory_json",
           "to_bezier", "to_controller_csv", "to_csv", "to_joint_trajectory", "to_mat", "to_npz", "write"]

FORMATS = ("joint_trajectory", "csv", "npz", "mat", "bezier")
SUFFIXES = {"joint_trajectory": ".json", "csv": ".csv", "npz": ".npz", "mat": ".mat", "bezier": ".bezier.json"}
MEDIA_TYPES = {"joint_trajectory": "application/json", "csv": "text/csv", "npz": "application/octet-stream",
               "mat": "application/x-matlab-data", "bezier": "application/json"}
MAT_HEADER_BYTES = 512
DIGITS = 9  # significant digits of the numbers in the text formats (CSV, JointTrajectory JSON)
NUMBER = f"%.{DIGITS}g"
FLOAT = f"%#.{DIGITS}g"  # the same, always with a point or exponent: JSON readers see a float (float64[] fields)
_HOLE = "\x00gaitlib-array:"  # a placeholder in the JSON skeleton, replaced by the formatted array


class ExportError(ValueError):
    """An export cannot be made; ``field`` names the bad input (``format``, ``gait``, ``rate_hz``)."""

    def __init__(self, message: str, field: str | None = None):
        super().__init__(message)
        self.field = field


def check_format(fmt: Any) -> str:
    if fmt not in FORMATS:
        raise ExportError(f"format {fmt!r} is not one of {list(FORMATS)}", "format")
    return fmt


# ------------------------------------------------------------------ selection and metadata
def _blended_footholds(library: Any, sources: list[tuple[str, float]]) -> list[list[float]] | None:
    """The weighted mean of the source gaits' footholds (as q blends), None when they differ in shape."""
    try:
        arrays = [(np.asarray(library.get_shared(g).footholds, dtype=float), w) for g, w in sources]
    except Exception:  # a source without arrays, or no library to ask
        return None
    if not arrays or any(a.shape != arrays[0][0].shape for a, _ in arrays):
        return None
    return sum(w * a for a, w in arrays).tolist()


def export_meta(library: Any, traj: Trajectory, gait_id: str | None = None,
                footholds: Any = None) -> dict[str, Any]:
    """Where an export came from: the library file and commit, the source gaits and weights
    (a ``Blend``'s ``sources``, else ``gait_id`` alone), family and point, the rate, and the
    planned ``footholds`` (m, (x, z) of the stance foot's centre per mode; a blend's: the
    weighted mean of its sources'; the Bezier phase needs them)."""
    prov = getattr(library, "provenance", {}) or {}
    sources = getattr(traj, "sources", None) or ([(gait_id, 1.0)] if gait_id else [])
    held = np.asarray(footholds, dtype=float).tolist() if footholds is not None else _blended_footholds(library,
                                                                                                        sources)
    return {"library": str(getattr(library, "path", "")), "library_commit": prov.get("git_commit", "unknown"),
            "library_created": prov.get("created", "unknown"), "generator_version": prov.get("generator_version"),
            "sources": [{"gait_id": g, "weight": float(w)} for g, w in sources],
            "family": getattr(traj, "family", None), "point": getattr(traj, "point", None),
            "exact": bool(getattr(traj, "exact", gait_id is not None)), "rate_hz": traj.rate_hz, "footholds": held}


def select(library: Any, *, gait: str | None = None, family: str | None = None,
           params: dict[str, float] | None = None, speed: float | None = None, rate_hz: float = 100.0,
           allow_uncertified: bool = False) -> tuple[Trajectory, dict[str, Any]]:
    """A stored gait's exact trajectory at ``rate_hz`` (``gait``), or the interpolated blend at a
    point of ``family`` sampled at ``rate_hz`` through its trajectory
    (``library.interpolate.blend_trajectory``: its QueryError names the field), with its
    ``export_meta``.  ExportError names ``gait`` or ``rate_hz`` when they are bad."""
    if (gait is None) == (family is None):
        raise ExportError("give a gait id or a family and its point (exactly one)", "gait")
    if gait is None:
        from gaitlib.library.interpolate import blend_trajectory

        tr = blend_trajectory(library, family, params or {}, speed, allow_uncertified=allow_uncertified)
        b = _at(tr, rate_hz)  # a grid point: its gait's exact trajectory at the rate
        return b, export_meta(library, b)
    if gait not in library:
        ids = [i.gait_id for i in library.list()]
        raise ExportError(f"gait {gait!r} is not in {library.path} ({len(ids)} gaits, e.g. {ids[:5]})", "gait")
    g = library.get_shared(gait)
    if g.status != "solved" or not g.has_arrays:
        raise ExportError(f"gait {gait!r} is {g.status} ({g.reason or 'no reason given'}): nothing to export", "gait")
    traj = _at(shared_trajectory(g), rate_hz)
    return traj, export_meta(library, traj, gait, g.footholds)


def _at(traj: Any, rate_hz: float) -> Trajectory:
    """``traj`` (a gait's or a blend's callable trajectory) sampled at ``rate_hz``; ExportError
    naming ``rate_hz`` outside ``piecewise.RATE_RANGE``."""
    try:
        return traj.at(rate_hz)
    except ValueError as e:
        raise ExportError(str(e), "rate_hz") from None


# ------------------------------------------------------------------ the formats
def _base_and_joints(traj: Trajectory) -> tuple[list[int], list[int]]:
    """Columns of q that are the floating base, and of each actuated joint (u's order)."""
    joints = [traj.q_names.index(n) for n in traj.u_names]
    return [i for i in range(len(traj.q_names)) if i not in joints], joints


def _duration(seconds: float) -> dict[str, int]:
    """builtin_interfaces/msg/Duration: int32 sec, uint32 nanosec in [0, 1e9)."""
    ns = int(round(seconds * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _schedule(traj: Trajectory) -> dict[str, Any]:
    t0 = float(traj.t[0])
    starts = [t0, *map(float, traj.touchdowns)]
    ends = starts[1:] + [float(traj.t[-1])]
    return {"touchdowns_s": [s - t0 for s in starts[1:]],
            "modes": [{"mode": m, "stance": side, "start_s": a - t0, "end_s": b - t0,
                       "contacts": [c for c in traj.contact_names if c.startswith(side)]}
                      for m, (side, a, b) in enumerate(zip(traj.stance, starts, ends))]}


def _jt_document(traj: Trajectory, meta: dict[str, Any] | None, points: Any, base: dict[str, Any],
                 forces: Any) -> dict[str, Any]:
    """The JointTrajectory document around the given point list, base rows and force values."""
    names = [traj.q_names[i] for i in _base_and_joints(traj)[0]]
    msg = {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}, "joint_names": list(traj.u_names),
           "points": points}
    sidecar = {
        "base": {"names": names, "units": [coordinate_unit(n) for n in names],
                 "frame": "world: x forward, z up; pitch about y", **base},
        "contact_schedule": _schedule(traj), "mode": traj.mode.tolist(),
        "stance": traj.stance_of_sample.tolist() if traj.stance else [],
        "forces": {"contacts": list(traj.contact_names), "components": ["x", "z"], "units": "N", "values": forces},
        "meta": meta or {},
    }
    return {"joint_trajectory": msg, "sidecar": sidecar}


def to_joint_trajectory(traj: Trajectory, meta: dict[str, Any] | None = None) -> dict[str, Any]:
    """The ROS 2 JointTrajectory-shaped document (see the module docstring), as Python objects."""
    base, joints = _base_and_joints(traj)
    q, v, a = traj.q[:, joints].tolist(), traj.v[:, joints].tolist(), traj.vdot[:, joints].tolist()
    u, t0 = traj.u.tolist(), float(traj.t[0])
    points = [{"positions": q[i], "velocities": v[i], "accelerations": a[i], "effort": u[i],
               "time_from_start": _duration(float(t) - t0)} for i, t in enumerate(traj.t)]
    rows = {"positions": traj.q[:, base].tolist(), "velocities": traj.v[:, base].tolist(),
            "accelerations": traj.vdot[:, base].tolist()}
    return _jt_document(traj, meta, points, rows, traj.forces.tolist())


def _rows_json(a: np.ndarray, inner: int = 0) -> str:
    """A (N, k) array as JSON rows ``[[..],[..]]`` (``inner``: each row split into lists of that
    length), numbers with ``DIGITS`` significant digits: one C-level format per row."""
    a = np.asarray(a, dtype=float)
    cells = [FLOAT] * a.shape[1]
    if inner:
        cells = ["[" + ",".join(cells[i:i + inner]) + "]" for i in range(0, len(cells), inner)]
    row = "[" + ",".join(cells) + "]"
    return "[" + ",".join(row % tuple(r) for r in a.tolist()) + "]"


def joint_trajectory_json(traj: Trajectory, meta: dict[str, Any] | None = None) -> str:
    """``to_joint_trajectory`` as JSON text, its numbers with ``DIGITS`` significant digits (as the CSV):
    the arrays are formatted row by row, the 30 ms of ``json.dumps`` on a 1 kHz second avoided."""
    if not all(np.all(np.isfinite(x)) for x in (traj.t, traj.q, traj.v, traj.vdot, traj.u, traj.forces)):
        raise ExportError("the trajectory holds NaN or inf: it cannot be exported", "gait")
    base, joints = _base_and_joints(traj)
    nums = lambda n: ",".join([FLOAT] * n)
    point = ('{"positions":[%s],"velocities":[%s],"accelerations":[%s],"effort":[%s],'
             '"time_from_start":{"sec":%%d,"nanosec":%%d}}') % (nums(len(joints)), nums(len(joints)),
                                                                nums(len(joints)), nums(len(traj.u_names)))
    data = np.column_stack([traj.q[:, joints], traj.v[:, joints], traj.vdot[:, joints], traj.u]).tolist()
    t0 = float(traj.t[0])
    raw = {"points": "[" + ",".join(point % (*r, *_duration(t - t0).values())
                                    for r, t in zip(data, traj.t.tolist())) + "]",
           "positions": _rows_json(traj.q[:, base]), "velocities": _rows_json(traj.v[:, base]),
           "accelerations": _rows_json(traj.vdot[:, base]),
           "forces": _rows_json(traj.forces.reshape(traj.n, -1), traj.forces.shape[2])}
    hole = {k: f"{_HOLE}{k}" for k in raw}
    doc = _jt_document(traj, meta, hole["points"], {k: hole[k] for k in ("positions", "velocities", "accelerations")},
                       hole["forces"])
    text = json.dumps(doc, allow_nan=False)
    for key, value in raw.items():
        text = text.replace(json.dumps(hole[key]), value, 1)
    return text


def _columns(traj: Trajectory) -> list[str]:
    qn = traj.q_names
    return (["t[s]", "mode", "stance"] + [f"q_{n}[{coordinate_unit(n)}]" for n in qn] + [f"v_{n}[{coordinate_unit(n, 1)}]" for n in qn]
            + [f"vdot_{n}[{coordinate_unit(n, 2)}]" for n in qn] + [f"u_{n}[N m]" for n in traj.u_names]
            + [f"f_{c}_{k}[N]" for c in traj.contact_names for k in ("x", "z")])


def to_controller_csv(traj: Trajectory, meta: dict[str, Any] | None = None) -> str:
    """The CSV with units, mode and stance columns and ``#`` metadata lines (module docstring)."""
    n = traj.n
    data = np.column_stack([traj.t, traj.q, traj.v, traj.vdot, traj.u, traj.forces.reshape(n, -1)])
    stance = traj.stance_of_sample if traj.stance else np.full(n, "", dtype=object)
    row = f"{NUMBER},%d,%s," + ",".join([NUMBER] * (data.shape[1] - 1))
    lines = [f"# {k}: {json.dumps(v)}" for k, v in (meta or {}).items()]
    lines.append(",".join(_columns(traj)))
    rows = data.tolist()
    lines.extend(row % (r[0], m, s, *r[1:]) for r, m, s in zip(rows, traj.mode.tolist(), stance.tolist()))
    return "\n".join(lines) + "\n"


def _arrays(traj: Trajectory) -> dict[str, np.ndarray]:
    return {"t": traj.t, "q": traj.q, "v": traj.v, "vdot": traj.vdot, "u": traj.u, "forces": traj.forces,
            "mode": np.asarray(traj.mode, dtype=np.int64), "touchdowns": traj.touchdowns}


def to_npz(traj: Trajectory, meta: dict[str, Any] | None = None) -> bytes:
    """The ``.npz`` bytes (module docstring)."""
    buf = io.BytesIO()
    strings = {"stance": traj.stance, "q_names": traj.q_names, "u_names": traj.u_names,
               "contact_names": traj.contact_names, "force_components": ["x", "z"]}
    np.savez(buf, **_arrays(traj), **{k: np.array(v, dtype=str) for k, v in strings.items()},
             meta=np.array(json.dumps(meta or {})), rate_hz=np.array(np.nan if traj.rate_hz is None else traj.rate_hz))
    return buf.getvalue()


def _mat_header() -> bytes:
    """MATLAB's 128-byte MAT-file header (text, subsystem offset, version 0x0200, endian 'IM'), padded to 512."""
    text = (f"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: {time.strftime('%a %b %d %H:%M:%S %Y')} "
            "HDF5 schema 1.00 .").encode("ascii").ljust(116, b" ")
    return (text + b"\x00" * 8 + b"\x00\x02" + b"IM").ljust(MAT_HEADER_BYTES, b"\x00")


def _mat_var(f: h5py.File, name: str, value: Any) -> None:
    if isinstance(value, str):  # a char row: uint16 codes, MATLAB shape 1 x L
        codes = np.array([ord(c) for c in value] or [0], dtype=np.uint16).reshape(-1, 1)
        d = f.create_dataset(name, data=codes)
        d.attrs["MATLAB_class"] = np.bytes_("char")
        d.attrs["MATLAB_int_decode"] = np.int32(2)
        return
    a = np.asarray(value, dtype=np.float64)
    a = a.reshape(-1, 1) if a.ndim == 1 else (a.reshape(1, 1) if a.ndim == 0 else a)
    d = f.create_dataset(name, data=a.T)  # column-major: MATLAB sees a's own shape
    d.attrs["MATLAB_class"] = np.bytes_("double")


def to_mat(traj: Trajectory, meta: dict[str, Any] | None = None) -> bytes:
    """The MATLAB v7.3 MAT-file bytes (module docstring)."""
    fd, tmp = tempfile.mkstemp(suffix=".mat")
    os.close(fd)
    try:
        with h5py.File(tmp, "w", userblock_size=MAT_HEADER_BYTES, libver="earliest") as f:
            for k, v in _arrays(traj).items():
                _mat_var(f, k, v)
            _mat_var(f, "rate_hz", np.nan if traj.rate_hz is None else traj.rate_hz)
            for k in ("q_names", "u_names", "contact_names", "stance"):
                _mat_var(f, k, ",".join(getattr(traj, k)))
            _mat_var(f, "meta", json.dumps(meta or {}))
        with open(tmp, "r+b") as fh:
            fh.write(_mat_header())
            fh.seek(0)
            return fh.read()
    finally:
        os.unlink(tmp)


def to_bezier(traj: Trajectory, meta: dict[str, Any] | None = None, degree: int = DEFAULT_DEGREE) -> dict[str, Any]:
    """The per-mode Bezier coefficients over phase with their fit error (``library.bezier``), and
    ``meta``; the phase needs ``meta["footholds"]`` (``export_meta`` gives them)."""
    footholds = (meta or {}).get("footholds")
    if footholds is None:
        raise ExportError("format 'bezier' needs the footholds of the gait (meta['footholds']: export_meta gives "
                          "them)", "format")
    try:
        degree = check_degree(degree)
    except ValueError as e:
        raise ExportError(str(e), "degree") from None
    try:
        return {**fit(traj, footholds, degree), "meta": meta}
    except ValueError as e:
        raise ExportError(str(e), "rate_hz") from None


_MAKERS = {"joint_trajectory": lambda tr, m, d: joint_trajectory_json(tr, m).encode(),
           "csv": lambda tr, m, d: to_controller_csv(tr, m).encode(), "npz": lambda tr, m, d: to_npz(tr, m),
           "mat": lambda tr, m, d: to_mat(tr, m),
           "bezier": lambda tr, m, d: json.dumps(to_bezier(tr, m, d), allow_nan=False).encode()}


def export(traj: Trajectory, fmt: str, meta: dict[str, Any] | None = None, degree: int = DEFAULT_DEGREE) -> bytes:
    """The bytes of ``traj`` in format ``fmt`` (one of ``FORMATS``; ExportError naming ``format`` otherwise);
    ``degree``: of the ``bezier`` format's polynomials."""
    return _MAKERS[check_format(fmt)](traj, meta, degree)


def write(path: str | os.PathLike, traj: Trajectory, fmt: str, meta: dict[str, Any] | None = None,
          degree: int = DEFAULT_DEGREE) -> Path:
    """Write the export to ``path``, beside and renamed (an interrupted export leaves no half file)."""
    data, p = export(traj, fmt, meta, degree), Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(f".{p.name}.tmp.{os.getpid()}")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, p)
    finally:
        tmp.unlink(missing_ok=True)
    return p


# ------------------------------------------------------------------ the plain CSV
def csv_columns(q_names: Sequence[str], u_names: Sequence[str], contact_names: Sequence[str]) -> list[str]:
    return (["t"] + [f"q_{n}" for n in q_names] + [f"v_{n}" for n in q_names] + [f"u_{n}" for n in u_names]
            + [f"f_{c}_{k}" for c in contact_names for k in ("x", "z")])


def to_csv(traj: Trajectory) -> str:
    """The plain CSV text of a ``Trajectory``: one header row (``csv_columns``), one row per sample."""
    n = traj.n
    data = np.column_stack([np.asarray(traj.t, float), traj.q, traj.v, traj.u,
                            np.asarray(traj.forces, float).reshape(n, -1)])
    cols = csv_columns(traj.q_names, traj.u_names, traj.contact_names)
    if data.shape[1] != len(cols):
        raise ValueError(f"{data.shape[1]} data columns but {len(cols)} names")
    buf = io.StringIO()
    np.savetxt(buf, data, delimiter=",", header=",".join(cols), comments="", fmt="%.9g")
    return buf.getvalue()
