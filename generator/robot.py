"""The planner's fast model of the planar biped, built from the URDF with CasADi.

The URDF in ``models/`` is the only source of the robot's numbers.  This module reads
it (plain XML: every joint axis is x, z or y, the model is sagittal) and writes the
planar kinematics and Lagrangian dynamics as CasADi expressions, so that every
constraint gets exact derivatives at C speed.  The independent checker does not use
this code: it uses Drake's MultibodyPlant on the same URDF, and a test compares the two.

Conventions: q = (base_x, base_z, base_pitch, left_hip, left_knee, left_ankle,
right_hip, right_knee, right_ankle) as in the URDF; v = qdot; rotations are about +y,
so a positive angle tilts a link's -z axis backwards (hip flexion is negative, knee
flexion positive).  Contact rows of a stance foot are (toe x, toe z, heel z): the
heel's tangential row is implied by the rigid flat foot and is left out (redundant
rows slow SNOPT), so the tangential force of a foot is carried on the toe row.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np
from gaitlib.library.kinematics import PlanarChain, parse_urdf
from gaitlib.models import robot_config

GRAVITY = 9.81
SIDES = ("left", "right")


def _rot(theta, x, z, cos=ca.cos, sin=ca.sin):
    """Rotate the sagittal vector (x, z) by theta about +y."""
    c, s = cos(theta), sin(theta)
    return c * x + s * z, -s * x + c * z


@dataclass
class Robot:
    """The planar biped: names, limits, and CasADi functions of its kinematics and dynamics."""

    name: str = "planar_biped"
    cfg: dict = field(init=False)

    def __post_init__(self) -> None:
        self.cfg = robot_config(self.name)
        self.links, self.joints = parse_urdf(self.cfg["urdf_text"])
        movable = [j for j in self.joints if j.kind != "fixed"]
        self.q_names: list[str] = [j.name for j in movable]
        self.u_names: list[str] = list(self.cfg["actuated"])
        self.nq = len(self.q_names)
        self.nu = len(self.u_names)
        self.mass = sum(link.mass for link in self.links.values())
        self.mg = self.mass * GRAVITY
        self.friction = float(self.cfg["friction"])
        lo, hi, vmax, umax = (np.full(self.nq, v) for v in (-np.inf, np.inf, np.inf, 0.0))
        for j in self.joints:
            if j.name in self.q_names and j.kind == "revolute" and j.lower is not None:
                i = self.q_names.index(j.name)
                lo[i], hi[i], vmax[i], umax[i] = j.lower, j.upper, j.velocity, j.effort
        self.q_lower, self.q_upper, self.v_max = lo, hi, vmax
        self.u_max = np.array([umax[self.q_names.index(n)] for n in self.u_names])
        self.B = np.zeros((self.nq, self.nu))
        for k, n in enumerate(self.u_names):
            self.B[self.q_names.index(n), k] = 1.0
        self.contact_frames = {s: list(self.cfg["contacts"][s]) for s in SIDES}
        self.chain = PlanarChain(self.cfg["urdf_text"], self.q_names)
        self._build()

    # ----------------------------------------------------------------- symbolic model
    def _poses(self, q, numeric: bool = False):
        """World pose (x, z, theta) of every link: CasADi expressions of q, or (``numeric``)
        numpy arrays for a batch of configurations q of shape (N, nq)."""
        if numeric:
            return self.chain.poses(q)
        pose = {"world": (0.0, 0.0, 0.0)}
        col = lambda i: q[i]
        rot = _rot
        pending = list(self.joints)
        while pending:
            for j in list(pending):
                if j.parent not in pose:
                    continue
                px, pz, pt = pose[j.parent]
                ox, oz = rot(pt, *j.origin)
                x, z, t = px + ox, pz + oz, pt
                if j.kind != "fixed":
                    qi = col(self.q_names.index(j.name))
                    if j.axis == "x":
                        dx, dz = rot(pt, qi, 0.0)
                        x, z = x + dx, z + dz
                    elif j.axis == "z":
                        dx, dz = rot(pt, 0.0, qi)
                        x, z = x + dx, z + dz
                    else:
                        t = t + qi
                pose[j.child] = (x, z, t)
                pending.remove(j)
        return pose

    def _point(self, pose, link: str, local=(0.0, 0.0)):
        x, z, t = pose[link]
        dx, dz = _rot(t, *local)
        return ca.vertcat(x + dx, z + dz)

    def _build(self) -> None:
        nq = self.nq
        q, v, vd = ca.SX.sym("q", nq), ca.SX.sym("v", nq), ca.SX.sym("vd", nq)
        pose = self._poses(q)
        kin, pot = 0, 0
        for link in self.links.values():
            if link.mass <= 0:
                continue
            p = self._point(pose, link.name, link.com)
            pd = ca.jtimes(p, q, v)
            thd = ca.jtimes(pose[link.name][2], q, v)
            kin += 0.5 * link.mass * ca.dot(pd, pd) + 0.5 * link.iyy * thd**2
            pot += link.mass * GRAVITY * p[1]
        M = ca.hessian(kin, v)[0]
        # Lagrange: d/dt(dT/dv) - dT/dq + dV/dq = M vd + (dM/dt) v - dT/dq + dV/dq.
        mv = ca.mtimes(M, v)
        bias = ca.jtimes(mv, q, v) - ca.gradient(kin, q) + ca.gradient(pot, q)
        self._q, self._v, self._vd = q, v, vd
        self.sx_mass_matrix = M
        self.sx_inverse_dynamics = ca.mtimes(M, vd) + bias
        self.f_mass_matrix = ca.Function("M", [q], [M])
        self.f_inverse_dynamics = ca.Function("id", [q, v, vd], [self.sx_inverse_dynamics])
        # Contact points: toe and heel of each foot, (x, z) in the world.
        pts = {}
        for s in SIDES:
            for frame in self.contact_frames[s]:
                pts[frame] = self._point(pose, frame)
        self.sx_points = pts
        self.f_points = ca.Function("points", [q], [ca.vertcat(*pts.values())])
        com = sum(lk.mass * self._point(pose, lk.name, lk.com) for lk in self.links.values() if lk.mass > 0)
        self.f_com = ca.Function("com", [q], [com / self.mass])

    # ----------------------------------------------------------------- helpers
    def stance_rows(self, side: str, q):
        """Contact rows of a flat stance foot, (toe x, toe z, heel z), as an expression of q."""
        toe, heel = (self.point_expr(f, q) for f in self.contact_frames[side])
        return ca.vertcat(toe[0], toe[1], heel[1])

    def point_expr(self, frame: str, q):
        f = ca.Function("p", [self._q], [self.sx_points[frame]])
        return f(q)

    @cached_property
    def foot_geometry(self) -> dict:
        """Toe and heel x relative to the ankle, and the foot length, read off the model."""
        q0 = np.zeros(self.nq)
        pts = np.array(self.f_points(q0)).reshape(-1, 2)
        names = list(self.sx_points)
        toe, heel = pts[names.index("left_toe")], pts[names.index("left_heel")]
        return {"length": float(toe[0] - heel[0]), "sole_z_standing": float(toe[1])}

    @cached_property
    def leg_lengths(self) -> tuple[float, float, float]:
        """(thigh, shank, ankle height) read from the joint origins."""
        by_child = {j.child: j for j in self.joints}
        thigh = -by_child["left_shank"].origin[1]
        shank = -by_child["left_foot"].origin[1]
        ankle = -by_child["left_toe"].origin[1]
        return thigh, shank, ankle

    def frame_positions(self, q: np.ndarray, frames: Sequence[str]) -> np.ndarray:
        """World (x, y, z) of link frames at configurations q (N, nq): (N, len(frames), 3), numpy.

        x and z from the planar kinematics; y is the sum of the joint-origin y offsets above
        the frame (a sagittal robot's links keep their lateral place)."""
        pose = self._poses(np.atleast_2d(np.asarray(q, float)), numeric=True)
        by_child = {j.child: j for j in self.joints}

        def lateral(link: str) -> float:
            j = by_child.get(link)
            return 0.0 if j is None else lateral(j.parent) + j.lateral

        return np.stack([np.stack([pose[f][0], np.full_like(pose[f][0], lateral(f)), pose[f][1]], axis=-1)
                         for f in frames], axis=1)

    def q_index(self, name: str) -> int:
        try:
            return self.q_names.index(name)
        except ValueError:
            raise KeyError(f"unknown joint {name!r}; valid: {self.q_names}") from None

    def mirror_q(self, q: np.ndarray) -> np.ndarray:
        """Swap the legs (the mirror map is data in models/biped.toml)."""
        out = np.array(q, dtype=float, copy=True)
        for a, b in self.cfg["mirror"].items():
            ia, ib = self.q_index(a), self.q_index(b)
            out[..., ia], out[..., ib] = q[..., ib], q[..., ia]
        return out


_DEFAULT: Robot | None = None


def default_robot() -> Robot:
    """The planar biped of ``models/`` (built once per process)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = Robot()
    return _DEFAULT
