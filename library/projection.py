"""The stance-foot projection of a blend (issue 16): the robot's geometry it needs, from the URDF.

For this planar chain the floating base (x, z, pitch) follows from the stance foot's pose and
the stance leg's joint angles: ``StanceModel.project`` puts the stance foot flat, the centre of
its two contact points on a given foothold, at rest (``J v = 0``, ``J vdot + Jdot v = 0``);
``StanceModel.land`` is the leg IK that puts a landing foot flat on its foothold.
``library.interpolate`` projects its mode-aligned blends with it.  Imports only numpy and the
standard library.
"""

from __future__ import annotations

import functools

import numpy as np
from gaitlib.library.kinematics import ModelError, PlanarChain, parse_urdf, segment_kinematics
from gaitlib.library.trajectory import SIDES

__all__ = ["StanceModel", "stance_model"]


class StanceModel:
    """The robot's geometry the projection needs, from the library's URDF: the floating base
    (prismatic x and z at the root, then one revolute pitch), and per side the centre of the
    foot's two contact points (as chain segments) and the foot angle at which they are level."""

    def __init__(self, urdf: str, q_names: tuple[str, ...], u_names: tuple[str, ...],
                 contact_names: tuple[str, ...]) -> None:
        c = PlanarChain(urdf, list(q_names))
        base = [n for n in q_names if n not in u_names]
        by_name = {j.name: j for j in c.joints}
        kinds = {n: by_name[n].axis for n in base}
        if sorted(kinds.values()) != ["x", "y", "z"]:
            raise ModelError(f"the floating base {kinds} is not prismatic x and z then one revolute")
        self.ix, self.iz, self.ipitch = (q_names.index(next(n for n in base if kinds[n] == a)) for a in "xzy")
        segs, rows, flat = [], [], []
        for side in SIDES:
            pts = [n for n in contact_names if n.startswith(side + "_")]
            if len(pts) != 2:
                raise ModelError(f"the {side} foot has contact points {pts}: the projection needs two")
            (la, a), (lb, b) = (c.attached(p) for p in pts)
            row = c.angle_row(la)
            if la != lb or row[self.ipitch] != 1.0:
                raise ModelError(f"contact points {pts} are not on one link below the base pitch")
            seg = c.segments(la, (0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])))
            if sorted(seg.slides) != sorted([(self.ix, 0), (self.iz, 1)]):
                raise ModelError(f"the {side} foot does not hang from the base's x and z at the root")
            segs.append(seg)
            rows.append(np.where(np.arange(len(q_names)) == self.ipitch, 0.0, row))
            flat.append(c.flat_angle(la, a, b))
        k = max(len(sg.rows) for sg in segs)  # pad the shorter leg with empty segments
        self.seg_rows = np.stack([np.pad(sg.rows, ((0, k - len(sg.rows)), (0, 0))) for sg in segs])
        self.seg_offsets = np.stack([np.pad(sg.offsets, ((0, k - len(sg.rows)), (0, 0))) for sg in segs])
        self.rest_row, self.flat = np.stack(rows), np.array(flat)  # per side, in SIDES order
        legs = [np.flatnonzero(r) for r in self.rest_row]
        if any(len(leg) != 3 for leg in legs):
            raise ModelError(f"the legs have {[len(leg) for leg in legs]} joints below the base: "
                             "the landing IK needs 3 each")
        self.legs = np.stack(legs)  # (2, 3) each side's leg joints
        self.rest = [i for i in range(len(q_names)) if i not in (self.ix, self.iz)]

    def place(self, q: np.ndarray, side: np.ndarray, foothold: np.ndarray, v: np.ndarray | None = None,
              jacobian: bool = False, row: np.ndarray | None = None) -> tuple[np.ndarray | None, np.ndarray | None]:
        """In place: the base pose of every configuration (``side``: index in ``SIDES`` of its stance
        foot) so that its stance foot lies flat with the centre of its points at ``foothold`` (N, 2);
        returns the centre's Jacobian (with ``jacobian``) and ``Jdot v`` (with ``v``) there
        (``row``: ``rest_row[side]`` when the caller has it)."""
        ix, iz, ip = self.ix, self.iz, self.ipitch
        q[:, ip] = self.flat[side] - (q * self.rest_row[side] if row is None else q * row).sum(axis=1)
        q[:, ix] = q[:, iz] = 0.0
        centre, J, bias = segment_kinematics(self.seg_rows[side], self.seg_offsets[side], q, v, jacobian)
        q[:, ix], q[:, iz] = foothold[:, 0] - centre[:, 0], foothold[:, 1] - centre[:, 1]
        return J, bias

    def project(self, q: np.ndarray, v: np.ndarray, vdot: np.ndarray, side: np.ndarray, foothold: np.ndarray) -> None:
        """In place: the base of every sample (``side``: index in ``SIDES`` of its stance foot) so
        that its stance foot lies flat with the centre of its points at ``foothold`` (N, 2), at
        rest (J v = 0, J vdot + Jdot v = 0)."""
        ix, iz, ip, rest = self.ix, self.iz, self.ipitch, self.rest
        row = self.rest_row[side]
        v[:, ip] = -(v * row).sum(axis=1)
        vdot[:, ip] = -(vdot * row).sum(axis=1)
        J, bias = self.place(q, side, foothold, v, jacobian=True, row=row)
        J = J[:, :, rest]
        vel = -np.einsum("nij,nj->ni", J, v[:, rest])
        v[:, ix], v[:, iz] = vel[:, 0], vel[:, 1]
        acc = -np.einsum("nij,nj->ni", J, vdot[:, rest]) - bias
        vdot[:, ix], vdot[:, iz] = acc[:, 0], acc[:, 1]


    def land(self, q: np.ndarray, side: np.ndarray, target: np.ndarray) -> np.ndarray:
        """(B, nq) the change of each configuration's ``side`` leg joints (B configurations ``q``,
        base fixed) that puts its foot flat on ``target`` (B, 2): Newton steps on the leg's three
        joints (the first error is millimetres: two steps leave ~1e-12 m)."""
        q = q.copy()
        rows, offsets, row = self.seg_rows[side], self.seg_offsets[side], self.rest_row[side]
        legs = self.legs[side]  # (B, 3) the leg's joints
        b = np.arange(len(q))[:, None]
        delta = np.zeros_like(q)
        for _ in range(2):
            p, J, _ = segment_kinematics(rows, offsets, q, None)
            p = p + q[:, [self.ix, self.iz]]
            err = np.concatenate([p - target, ((q * row).sum(axis=1) + q[:, self.ipitch] - self.flat[side])[:, None]],
                                 axis=1)
            A = np.concatenate([J[b, :, legs].transpose(0, 2, 1), row[b, legs][:, None, :]], axis=1)
            step = -np.linalg.solve(A, err[:, :, None])[:, :, 0]
            q[b, legs] += step
            delta[b, legs] += step
        return delta


@functools.lru_cache(maxsize=8)
def stance_model(urdf: str, q_names: tuple[str, ...], u_names: tuple[str, ...],
                  contact_names: tuple[str, ...]) -> StanceModel | None:
    """The projection's model of a library's robot (cached); None when its URDF models no joints
    at all (a synthetic test file: such a library is blended without the projection,
    ``interpolate.Blend``); ModelError when the URDF does not fit the names."""
    try:
        _, joints = parse_urdf(urdf)
    except ModelError:
        joints = []
    if not any(j.kind != "fixed" for j in joints):
        return None
    return StanceModel(urdf, q_names, u_names, contact_names)
