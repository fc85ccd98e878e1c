"""Where things are in the viewer's world: contact points and force arrows, from the robot model.

viser's world is the URDF's world: x forward, y lateral (left positive), z up; the gait
lives in the x-z plane.  Every robot fact comes from one place, the planner's model
``gaitlib.generator.robot.default_robot()`` through its public API (``q_names``,
``contact_frames``, ``frame_positions``, ``cfg``); nothing here parses the URDF.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from gaitlib.generator.robot import default_robot

__all__ = ["FORCE_SCALE", "MIN_FORCE", "contact_points", "force_segments", "urdf_path"]

FORCE_SCALE = 2.0e-3  # m per N (2 mm/N) by default
MIN_FORCE = 1.0e-3  # N: forces below this draw no arrow


def urdf_path() -> Path:
    """The robot's URDF file (what ``viser.extras.ViserUrdf`` draws)."""
    return Path(default_robot().cfg["urdf_path"])


def contact_points(q: np.ndarray, q_names: Sequence[str] | None = None,
                   contact_names: Sequence[str] | None = None) -> np.ndarray:
    """World positions (viser coordinates x, y, z) of the contact frames at ``q``.

    ``q`` is (nq,) -> (nc, 3), or (N, nq) -> (N, nc, 3).  ``q_names`` gives the order of
    ``q``'s columns (default: the model's), ``contact_names`` which frames and in what
    order (default: left toe, left heel, right toe, right heel).  x and z come from the
    planner's model (``Robot.frame_positions``), y from the URDF's joint origins.
    """
    robot = default_robot()
    q = np.asarray(q, float)
    single = q.ndim == 1
    q2 = np.atleast_2d(q)
    if q_names is not None:
        names = list(q_names)
        q2 = q2[:, [names.index(n) for n in robot.q_names]]
    if contact_names is None:
        contact_names = [f for side in ("left", "right") for f in robot.contact_frames[side]]
    out = robot.frame_positions(q2, contact_names)
    return out[0] if single else out


def force_segments(points: np.ndarray, forces: np.ndarray, scale: float = FORCE_SCALE,
                   min_force: float = MIN_FORCE) -> np.ndarray:
    """Segments (n, 2, 3) from each contact point along its force, ``scale`` m per N.

    ``points`` (nc, 3) in viser coordinates, ``forces`` (nc, 2) as (tangential x,
    normal z).  Contacts whose force magnitude is below ``min_force`` are left out, so n
    is the number of loaded contacts (possibly 0).
    """
    points = np.asarray(points, float).reshape(-1, 3)
    forces = np.asarray(forces, float).reshape(-1, 2)
    keep = np.hypot(forces[:, 0], forces[:, 1]) >= min_force
    p = points[keep]
    f3 = np.zeros((len(p), 3))
    f3[:, 0], f3[:, 2] = forces[keep, 0], forces[keep, 1]
    return np.stack([p, p + scale * f3], axis=1) if len(p) else np.zeros((0, 2, 3))


