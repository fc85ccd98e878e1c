"""Planar (sagittal) kinematics of a URDF robot, in numpy.

The one reader of the robot's URDF (``parse_urdf``: links with their inertia, joints
with their origins, axes and limits) and the numeric forward kinematics of its chain
(``PlanarChain``: link poses, point positions, point Jacobians and ``Jdot v``) for
batches of configurations.  The planner's CasADi model (``generator.robot``) builds its
expressions on the same parse; the interpolation (``library.interpolate``) uses the
chain to put a blend's stance foot on its foothold.

Conventions (as ``generator.robot``): every joint axis is x or z (prismatic) or y
(revolute), the model is sagittal, angles rotate about +y, so the rotation of the
vector (x, z) by theta is ``(c x + s z, -s x + c z)`` and its derivative in theta is
``(z', -x')`` of the rotated vector.  Imports only numpy and the standard library.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

__all__ = ["Joint", "Link", "ModelError", "PlanarChain", "Segments", "parse_urdf", "rotate", "segment_kinematics"]


class ModelError(ValueError):
    """The URDF is not a planar (sagittal) robot this module can model."""


@dataclass
class Joint:
    """A URDF joint: ``origin`` (x, z) in the parent frame, ``axis`` "x"/"z" (prismatic), "y"
    (revolute) or "-" (fixed), ``lateral`` the origin's y; limits as in the URDF (None when
    the joint has no ``<limit>``)."""

    name: str
    kind: str  # prismatic | revolute | continuous | fixed
    parent: str
    child: str
    origin: tuple[float, float]
    axis: str
    lateral: float = 0.0
    lower: float | None = None
    upper: float | None = None
    velocity: float | None = None
    effort: float | None = None


@dataclass
class Link:
    """A URDF link's inertia in the sagittal plane (com (x, z) in the link frame)."""

    name: str
    mass: float = 0.0
    com: tuple[float, float] = (0.0, 0.0)
    iyy: float = 0.0


def _vec(text: str | None) -> list[float]:
    return [float(t) for t in (text or "0 0 0").split()]


def _link(el: ET.Element) -> Link:
    link = Link(el.get("name"))
    inertial = el.find("inertial")
    if inertial is not None:
        o = inertial.find("origin")
        if o is not None and any(abs(a) > 1e-12 for a in _vec(o.get("rpy"))):
            raise ModelError(f"link {link.name}: rotated inertial frames are not supported")
        xyz = _vec(o.get("xyz") if o is not None else None)
        link.mass = float(inertial.find("mass").get("value"))
        link.com = (xyz[0], xyz[2])
        link.iyy = float(inertial.find("inertia").get("iyy"))
    return link


def _joint(el: ET.Element) -> Joint:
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
    j = Joint(el.get("name"), kind, el.find("parent").get("link"), el.find("child").get("link"), (xyz[0], xyz[2]),
              axis, xyz[1])
    lim = el.find("limit")
    if lim is not None:
        for k in ("lower", "upper", "velocity", "effort"):
            if lim.get(k) is not None:
                setattr(j, k, float(lim.get(k)))
    return j


def parse_urdf(urdf_text: str) -> tuple[dict[str, Link], list[Joint]]:
    """The links (by name) and joints (in file order) of a sagittal URDF; ModelError otherwise."""
    try:
        root = ET.fromstring(urdf_text)
    except ET.ParseError as e:
        raise ModelError(f"the URDF is not valid XML: {e}") from None
    links = {link.name: link for link in map(_link, root.findall("link"))}
    return links, [_joint(el) for el in root.findall("joint")]


def rotate(theta, x, z):
    """The sagittal vector (x, z) rotated by ``theta`` about +y (numpy, broadcasting)."""
    c, s = np.cos(theta), np.sin(theta)
    return c * x + s * z, -s * x + c * z


@dataclass
class Segments:
    """A point of a chain as ``p = sum_k R(phi_k) o_k`` plus the root's prismatic coordinates,
    with ``phi = q @ rows.T`` (each segment turns with the link it hangs from).  Then
    ``dp/dq = rows^T perp(r)`` (perp(x, z) = (z, -x), the derivative of a rotation) and
    ``Jdot v = -sum_k r_k (rows_k v)^2``: a few array operations for a whole batch
    (``segment_kinematics``)."""

    rows: np.ndarray  # (K, nq) angle of each segment's link
    offsets: np.ndarray  # (K, 2) segment in its link's frame
    slides: list[tuple[int, int]]  # (coordinate, 0 for x / 1 for z) of the root's prismatic joints

    def evaluate(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(N, 2) world position, (N, 2, nq) Jacobian and (N, 2) ``Jdot v`` at a batch (q, v)."""
        q, v = np.atleast_2d(q), np.atleast_2d(v)
        n = q.shape[0]
        p, J, bias = segment_kinematics(np.broadcast_to(self.rows, (n, *self.rows.shape)),
                                        np.broadcast_to(self.offsets, (n, *self.offsets.shape)), q, v)
        for i, a in self.slides:
            p[:, a] += q[:, i]
            J[:, a, i] += 1.0
        return p, J, bias


def segment_kinematics(rows: np.ndarray, offsets: np.ndarray, q: np.ndarray, v: np.ndarray | None,
                       jacobian: bool = True) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """``Segments.evaluate`` without the prismatic root, with per-sample segments: ``rows``
    (N, K, nq), ``offsets`` (N, K, 2); returns the point relative to the root translation, the
    Jacobian (zero in the root's prismatic columns; None unless ``jacobian``) and ``Jdot v``
    (None without ``v``)."""
    phi = (rows @ q[:, :, None])[..., 0]  # matmul: cheaper than einsum for these small batches
    c, s = np.cos(phi), np.sin(phi)
    ox, oz = offsets[..., 0], offsets[..., 1]
    rx, rz = c * ox + s * oz, c * oz - s * ox
    p = np.stack([rx.sum(axis=1), rz.sum(axis=1)], axis=-1)
    J = (np.stack([rz, -rx], axis=1) @ rows) if jacobian else None
    if v is None:
        return p, J, None
    w2 = ((rows @ v[:, :, None])[..., 0]) ** 2
    return p, J, -np.stack([(rx * w2).sum(axis=1), (rz * w2).sum(axis=1)], axis=-1)


class PlanarChain:
    """Numeric forward kinematics of a parsed URDF, with coordinates ordered as ``q_names``
    (default: the movable joints in file order).  Every method takes a batch q of shape
    (N, nq) (or (nq,), treated as N = 1)."""

    def __init__(self, urdf_text: str, q_names: list[str] | None = None) -> None:
        self.links, self.joints = parse_urdf(urdf_text)
        movable = [j.name for j in self.joints if j.kind != "fixed"]
        self.q_names = list(movable if q_names is None else q_names)
        missing = sorted(set(movable) ^ set(self.q_names))
        if missing:
            raise ModelError(f"the URDF's movable joints {movable} and the coordinates {self.q_names} differ "
                             f"in {missing}")
        self.nq = len(self.q_names)
        self._index = {n: i for i, n in enumerate(self.q_names)}
        self._by_child = {j.child: j for j in self.joints}
        self._roots = ["world"] + sorted(set(self.links) - set(self._by_child) - {"world"})
        self._order = self._topological()
        self._paths: dict[tuple[str, ...], list[Joint]] = {}

    def _topological(self) -> list[Joint]:
        done, out, pending = set(self._roots), [], list(self.joints)
        while pending:
            ready = [j for j in pending if j.parent in done]
            if not ready:
                raise ModelError(f"joints {[j.name for j in pending]} do not hang from the root link")
            for j in ready:
                out.append(j)
                done.add(j.child)
                pending.remove(j)
        return out

    def path(self, link: str) -> list[Joint]:
        """The joints from the root down to ``link``, root first."""
        if link not in self.links and link not in self._by_child:
            raise ModelError(f"unknown link {link!r}")
        out = []
        while link in self._by_child:
            j = self._by_child[link]
            out.append(j)
            link = j.parent
        return out[::-1]

    def poses(self, q: np.ndarray, links: tuple[str, ...] | None = None) -> dict[str, tuple[np.ndarray, ...]]:
        """World pose (x, z, theta) of every link (or only of ``links`` and the links above
        them), each an (N,) array."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        zero = np.zeros(q.shape[0])
        pose = {root: (zero, zero, zero) for root in self._roots}
        for j in self._order if links is None else self._joints_to(links):
            px, pz, pt = pose[j.parent]
            ox, oz = rotate(pt, *j.origin)
            x, z, t = px + ox, pz + oz, pt
            if j.kind != "fixed":
                qi = q[:, self._index[j.name]]
                if j.axis == "y":
                    t = t + qi
                else:
                    dx, dz = rotate(pt, qi, 0.0) if j.axis == "x" else rotate(pt, 0.0, qi)
                    x, z = x + dx, z + dz
            pose[j.child] = (x, z, t)
        return pose

    def _joints_to(self, links: tuple[str, ...]) -> list[Joint]:
        """The joints above ``links``, in evaluation order (cached per tuple)."""
        hit = self._paths.get(links)
        if hit is None:
            want = {j.name for link in links for j in self.path(link)}
            hit = self._paths[links] = [j for j in self._order if j.name in want]
        return hit

    def point(self, q: np.ndarray, link: str, local: tuple[float, float] = (0.0, 0.0),
              pose: dict | None = None) -> np.ndarray:
        """(N, 2) world (x, z) of the point ``local`` of ``link`` (``pose``: ``poses(q)`` when
        already computed)."""
        x, z, t = (self.poses(q, (link,)) if pose is None else pose)[link]
        dx, dz = rotate(t, *local)
        return np.stack([x + dx, z + dz], axis=-1)

    def angle_row(self, link: str) -> np.ndarray:
        """(nq,) the link's world angle is ``angle_row @ q`` (the revolute joints above it)."""
        row = np.zeros(self.nq)
        for j in self.path(link):
            if j.axis == "y":
                row[self._index[j.name]] = 1.0
        return row

    def segments(self, link: str, local: tuple[float, float] = (0.0, 0.0)) -> Segments:
        """The point ``local`` of ``link`` as a sum of rotated segments (``Segments``), for its fast
        position, Jacobian and ``Jdot v``; ModelError when a prismatic joint hangs below a revolute one."""
        rows, offsets, slides = [], [], []
        row = np.zeros(self.nq)
        for j in self.path(link):
            if j.kind != "fixed" and j.axis != "y":
                if row.any():
                    raise ModelError(f"joint {j.name}: a prismatic joint below a revolute one is not supported")
                slides.append((self._index[j.name], 0 if j.axis == "x" else 1))
            rows.append(row.copy())
            offsets.append(j.origin)
            if j.kind != "fixed" and j.axis == "y":
                row[self._index[j.name]] = 1.0
        rows.append(row.copy())
        offsets.append(local)
        return Segments(np.array(rows), np.array(offsets, dtype=float), slides)

    def attached(self, link: str) -> tuple[str, tuple[float, float]]:
        """The link that ``link`` is welded to (through fixed joints) and its origin in that link."""
        x, z = 0.0, 0.0
        while link in self._by_child and self._by_child[link].kind == "fixed":
            j = self._by_child[link]
            x, z, link = x + j.origin[0], z + j.origin[1], j.parent
        return link, (x, z)

    def flat_angle(self, link: str, a: tuple[float, float], b: tuple[float, float]) -> float:
        """The world angle of ``link`` at which its local points ``a`` and ``b`` are level."""
        dx, dz = b[0] - a[0], b[1] - a[1]
        if abs(dx) < 1e-12:
            raise ModelError(f"link {link!r}: points {a} and {b} are one above the other: no level pose")
        return math.atan2(dz, dx) if dx > 0 else math.atan2(-dz, -dx)
