"""Trajectories as CSV for controllers: one header row, then one row per sample.

Columns: ``t``, ``q_<name>`` for each coordinate, ``v_<name>`` for each velocity,
``u_<name>`` for each actuated joint, then ``f_<contact>_x`` and ``f_<contact>_z`` for
each contact point (tangential and normal force).  SI units (s, m, rad, m/s, rad/s,
N m, N); 9 significant digits.  ``to_csv(trajectory)`` is the CSV of a ``Trajectory``
(a blend or a gait's samples): ``gaitlib query --csv`` and the server.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np
from gaitlib.library.trajectory import Trajectory

__all__ = ["csv_columns", "to_csv"]


def csv_columns(q_names: Sequence[str], u_names: Sequence[str], contact_names: Sequence[str]) -> list[str]:
    return (["t"] + [f"q_{n}" for n in q_names] + [f"v_{n}" for n in q_names] + [f"u_{n}" for n in u_names]
            + [f"f_{c}_{k}" for c in contact_names for k in ("x", "z")])


def to_csv(traj: Trajectory) -> str:
    """The CSV text of a ``Trajectory`` (see the module docstring)."""
    n = traj.n
    data = np.column_stack([np.asarray(traj.t, float), traj.q, traj.v, traj.u,
                            np.asarray(traj.forces, float).reshape(n, -1)])
    cols = csv_columns(traj.q_names, traj.u_names, traj.contact_names)
    if data.shape[1] != len(cols):
        raise ValueError(f"{data.shape[1]} data columns but {len(cols)} names")
    buf = io.StringIO()
    np.savetxt(buf, data, delimiter=",", header=",".join(cols), comments="", fmt="%.9g")
    return buf.getvalue()
