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

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np
from gaitlib.models import robot_config

GRAVITY = 9.81
SIDES = ("left", "right")


class ModelError(ValueError):
    """The URDF is not a planar (sagittal) robot this module can model."""


@dataclass
class _Joint:
    name: str
    kind: str  # prismatic | revolute | continuous | fixed
    parent: str
    child: str
    origin: tuple[float, float]  # (x, z) in the parent frame
    axis: str  # "x", "z" (prismatic) or "y" (revolute)
    lateral: float = 0.0  # y of the origin in the parent frame (constant: the model is sagittal)


@dataclass
class _Link:
    name: str
    mass: float = 0.0
    com: tuple[float, float] = (0.0, 0.0)
    iyy: float = 0.0


def _vec(text: str | None) -> list[float]:
    return [float(t) for t in (text or "0 0 0").split()]


def _parse(urdf_text: str) -> tuple[dict[str, _Link], list[_Joint]]:
    root = ET.fromstring(urdf_text)
    links: dict[str, _Link] = {}
    for el in root.findall("link"):
        link = _Link(el.get("name"))
        inertial = el.find("inertial")
        if inertial is not None:
            o = inertial.find("origin")
            if o is not None and any(abs(a) > 1e-12 for a in _vec(o.get("rpy"))):
                raise ModelError(f"link {link.name}: rotated inertial frames are not supported")
            xyz = _vec(o.get("xyz") if o is not None else None)
            link.mass = float(inertial.find("mass").get("value"))
            link.com = (xyz[0], xyz[2])
            link.iyy = float(inertial.find("inertia").get("iyy"))
        links[link.name] = link
    joints = []
    for el in root.findall("joint"):
        o = el.find("origin")
        if o is not None and any(abs(a) > 1e-12 for a in _vec(o.get("rpy"))):
            raise ModelError(f"joint {el.get('name')}: rotated joint origins are not supported")
        xyz = _vec(o.get("xyz") if o is not None else None)
        kind = el.get("type")
        axis_v = _vec(el.find("axis").get("xyz")) if el.find("axis") is not None else [1, 0, 0]
        if kind == "prismatic":
            axis = {(1, 0, 0): "x", (0, 0, 1): "z"}.get(tuple(int(a) for a in axis_v))
        elif kind in ("revolute", "continuous"):
            axis = "y" if tuple(int(a) for a in axis_v) == (0, 1, 0) else None
        elif kind == "fixed":
            axis = "-"
        else:
            axis = None
        if axis is None:
            raise ModelError(f"joint {el.get('name')}: type {kind} with axis {axis_v} is not sagittal")
        joints.append(
            _Joint(el.get("name"), kind, el.find("parent").get("link"), el.find("child").get("link"), (xyz[0], xyz[2]), axis,
                   xyz[1])
        )
    return links, joints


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
        self.links, self.joints = _parse(self.cfg["urdf_text"])
        movable = [j for j in self.joints if j.kind != "fixed"]
        self.q_names: list[str] = [j.name for j in movable]
        self.u_names: list[str] = list(self.cfg["actuated"])
        self.nq = len(self.q_names)
        self.nu = len(self.u_names)
        self.mass = sum(link.mass for link in self.links.values())
        self.mg = self.mass * GRAVITY
        self.friction = float(self.cfg["friction"])
        root = ET.fromstring(self.cfg["urdf_text"])
        lo, hi, vmax, umax = (np.full(self.nq, v) for v in (-np.inf, np.inf, np.inf, 0.0))
        for el in root.findall("joint"):
            lim = el.find("limit")
            if el.get("name") in self.q_names and lim is not None and el.get("type") == "revolute":
                i = self.q_names.index(el.get("name"))
                lo[i], hi[i] = float(lim.get("lower")), float(lim.get("upper"))
                vmax[i], umax[i] = float(lim.get("velocity")), float(lim.get("effort"))
        self.q_lower, self.q_upper, self.v_max = lo, hi, vmax
        self.u_max = np.array([umax[self.q_names.index(n)] for n in self.u_names])
        self.B = np.zeros((self.nq, self.nu))
        for k, n in enumerate(self.u_names):
            self.B[self.q_names.index(n), k] = 1.0
        self.contact_frames = {s: list(self.cfg["contacts"][s]) for s in SIDES}
        self._build()

    # ----------------------------------------------------------------- symbolic model
    def _poses(self, q, numeric: bool = False):
        """World pose (x, z, theta) of every link: CasADi expressions of q, or (``numeric``)
        numpy arrays for a batch of configurations q of shape (N, nq)."""
        if numeric:
            q = np.atleast_2d(q)
            zero = np.zeros(q.shape[0])
            pose = {"world": (zero, zero, zero)}
            col = lambda i: q[:, i]
            rot = lambda th, x, z: _rot(th, x, z, np.cos, np.sin)
        else:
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
