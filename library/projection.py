"""The stance-foot projection of a blend (issue 16): the robot's geometry and inertia it needs, from the URDF.

A blend of gaits is not exactly on any constraint its corners were: its stance foot is a
little off its blended foothold (millimetres), moves (mm/s) and accelerates (up to ~0.1 m/s^2
right after a touchdown on stairs).  ``StanceModel.project`` puts it back on: the stance foot
flat, the centre of its two points on the foothold, at rest (``J v = 0``) and not accelerating
(``J vdot + Jdot v = 0``, or a given target), each level corrected along ``M^-1 J^T`` (the
least change in the kinetic-energy metric of the robot's mass matrix ``M``: the way a contact
impulse would move it).

Why the mass metric: a change of the accelerations that no force balances is a dynamics
residual ``M dvdot``.  Moving the floating base alone (the projection of the first mode-aligned
blends: the base followed from the stance foot) puts the whole robot's mass behind each
m/s^2 of the correction; along ``M^-1 J^T`` the residual is ``J^T (J M^-1 J^T)^-1 e``, the
apparent mass at the stance foot times the error ``e``.  Measured on stairs blends of the s15
nightly (centre of the +4/+6 cm cell at 0.5 m/s; +4 cm between 0.5 and 0.55 m/s; 500 Hz): dense
residual 9.9e-3 -> 3.9e-3 and 9.3e-3 -> 3.5e-3 m g.

``StanceModel.touchdown_change`` is the least change (same metric) that puts both feet flat on
their footholds at a touchdown; ``mass_matrix`` is the planar chain's ``M(q)`` from the URDF's
inertias (tests/test_interpolate_modes.py compares it with Drake's).  ``library.interpolate``
projects its mode-aligned blends with these.  Imports only numpy and the standard library.
"""

from __future__ import annotations

import functools

import numpy as np
from gaitlib.library.kinematics import ModelError, PlanarChain, parse_urdf, segment_kinematics
from gaitlib.library.trajectory import SIDES

__all__ = ["StanceModel", "stance_model"]

NEWTON = 8  # at most this many Newton steps put q on the constraint (millimetres: two or three leave < 1e-12 m)


def _stack_padded(arrays: list[np.ndarray]) -> np.ndarray:
    k = max(len(a) for a in arrays)
    return np.stack([np.pad(a, ((0, k - len(a)), (0, 0))) for a in arrays])


class StanceModel:
    """The robot's geometry and inertia the projection needs, from the library's URDF: the
    floating base (prismatic x and z at the root, then one revolute pitch), per side the centre
    of the foot's two contact points (as chain segments) and the foot angle at which they are
    level, and every link's mass, centre of mass and pitch inertia."""

    def __init__(self, urdf: str, q_names: tuple[str, ...], u_names: tuple[str, ...],
                 contact_names: tuple[str, ...]) -> None:
        c = PlanarChain(urdf, list(q_names))
        nq = len(q_names)
        base = [n for n in q_names if n not in u_names]
        by_name = {j.name: j for j in c.joints}
        kinds = {n: by_name[n].axis for n in base}
        if sorted(kinds.values()) != ["x", "y", "z"]:
            raise ModelError(f"the floating base {kinds} is not prismatic x and z then one revolute")
        self.ix, self.iz, self.ipitch = (q_names.index(next(n for n in base if kinds[n] == a)) for a in "xzy")
        root = sorted([(self.ix, 0), (self.iz, 1)])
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
            if sorted(seg.slides) != root:
                raise ModelError(f"the {side} foot does not hang from the base's x and z at the root")
            segs.append(seg)
            rows.append(row)
            flat.append(c.flat_angle(la, a, b))
        self.seg_rows = _stack_padded([sg.rows for sg in segs])  # (2, K, nq): pad the shorter leg
        self.seg_offsets = _stack_padded([sg.offsets for sg in segs])
        self.foot_row, self.flat = np.stack(rows), np.array(flat)  # per side (SIDES order): angle = foot_row @ q
        links, _ = parse_urdf(urdf)
        bodies = [(lk, c.segments(lk.name, lk.com), c.angle_row(lk.name)) for lk in links.values() if lk.mass > 0.0]
        if not bodies:
            raise ModelError("the URDF's links carry no mass: the projection needs the robot's inertia")
        for lk, sg, _ in bodies:
            if sorted(sg.slides) != root:
                raise ModelError(f"link {lk.name} does not hang from the base's x and z at the root")
        self.body_rows = _stack_padded([sg.rows for _, sg, _ in bodies])  # (L, K, nq)
        self.body_offsets = _stack_padded([sg.offsets for _, sg, _ in bodies])
        self.body_angle = np.stack([r for _, _, r in bodies])  # (L, nq)
        self.body_mass = np.array([lk.mass for lk, _, _ in bodies])
        self.body_iyy = np.array([lk.iyy for lk, _, _ in bodies])
        self.nq = nq
        self._sqrt_mass = np.sqrt(self.body_mass)
        self._rotational = np.einsum("l,li,lj->ij", self.body_iyy, self.body_angle, self.body_angle)  # constant

    # ------------------------------------------------------------------ the pieces
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """(N, nq, nq) the mass matrix at a batch ``q`` (N, nq): ``sum_l m_l Jc_l^T Jc_l + I_l r_l r_l^T``
        over the links (``Jc``: the Jacobian of the centre of mass, ``r``: the angle row)."""
        n, L = len(q), len(self.body_mass)
        qq = np.repeat(q, L, axis=0)
        rows = np.broadcast_to(self.body_rows, (n, *self.body_rows.shape)).reshape(n * L, *self.body_rows.shape[1:])
        offs = np.broadcast_to(self.body_offsets, (n, *self.body_offsets.shape)).reshape(n * L, -1, 2)
        _, J, _ = segment_kinematics(rows, offs, qq, None)
        J = J.reshape(n, L, 2, self.nq)
        J[:, :, 0, self.ix] += 1.0
        J[:, :, 1, self.iz] += 1.0
        Jm = (J * self._sqrt_mass[None, :, None, None]).reshape(n, 2 * L, self.nq)
        return Jm.transpose(0, 2, 1) @ Jm + self._rotational

    def constraint(self, q: np.ndarray, side: np.ndarray, foothold: np.ndarray,
                   v: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """The stance foot's constraint at a batch ``q`` (``side``: index in ``SIDES`` of each
        sample's stance foot): (N, 3) its error (centre of its points minus ``foothold`` (N, 2), m;
        its angle minus flat, rad), (N, 3, nq) the Jacobian, and with ``v`` (N, 3) ``Jdot v``."""
        return self._constraint(q, self._of_side(side), foothold, v)

    def _of_side(self, side: np.ndarray) -> tuple[np.ndarray, ...]:
        """Each sample's foot segments, foot angle row and flat angle (what ``_constraint`` reads)."""
        return self.seg_rows[side], self.seg_offsets[side], self.foot_row[side], self.flat[side]

    def _constraint(self, q, feet, foothold, v=None):
        rows, offsets, row, flat = feet
        n = len(q)
        p, Jp, bias = segment_kinematics(rows, offsets, q, v)
        err = np.empty((n, 3))
        err[:, 0] = p[:, 0] + q[:, self.ix] - foothold[:, 0]
        err[:, 1] = p[:, 1] + q[:, self.iz] - foothold[:, 1]
        err[:, 2] = (q * row).sum(axis=1) - flat
        J = np.empty((n, 3, self.nq))
        J[:, :2] = Jp
        J[:, 0, self.ix] += 1.0
        J[:, 1, self.iz] += 1.0
        J[:, 2] = row
        if bias is not None:
            bias = np.concatenate([bias, np.zeros((n, 1))], axis=1)
        return err, J, bias

    @staticmethod
    def _along(Minv: np.ndarray, J: np.ndarray) -> np.ndarray:
        """(N, nq, k) ``M^-1 J^T (J M^-1 J^T)^-1``: the least change (kinetic-energy metric) per unit
        of constraint error."""
        MJ = Minv @ J.transpose(0, 2, 1)
        return MJ @ np.linalg.inv(J @ MJ)

    def _onto(self, q: np.ndarray, Minv: np.ndarray, errors) -> np.ndarray:
        """In place: Newton steps along the metric until ``errors(q) -> (err, J)`` is ~0; returns
        the constraint Jacobian at the final q."""
        for _ in range(NEWTON):
            err, J = errors(q)
            if np.max(np.abs(err), initial=0.0) < 1e-12:
                break
            q -= (self._along(Minv, J) @ err[:, :, None])[:, :, 0]
        return J

    # ------------------------------------------------------------------ what the blend uses
    def project(self, q: np.ndarray, v: np.ndarray, vdot: np.ndarray, side: np.ndarray, foothold: np.ndarray,
                accel: np.ndarray | None = None) -> None:
        """In place: every sample (``side``: index in ``SIDES`` of its stance foot) put with its
        stance foot flat, the centre of its points at ``foothold`` (N, 2), at rest (``J v = 0``) and
        ``J vdot + Jdot v = accel`` (N, 3; default 0), each by the least change in the mass metric
        ``M(q)`` of the configuration asked."""
        Minv = np.linalg.inv(self.mass_matrix(q))  # the metric at the configuration asked (it moves millimetres)
        feet = self._of_side(side)
        J = self._onto(q, Minv, lambda x: self._constraint(x, feet, foothold)[:2])
        P = self._along(Minv, J)
        v -= (P @ (J @ v[:, :, None]))[:, :, 0]
        _, _, bias = segment_kinematics(feet[0], feet[1], q, v, False)
        e = (J @ vdot[:, :, None])[:, :, 0]
        e[:, :2] += bias
        if accel is not None:
            e -= accel
        vdot -= (P @ e[:, :, None])[:, :, 0]

    def stance_accel(self, q: np.ndarray, v: np.ndarray, vdot: np.ndarray, side: np.ndarray) -> np.ndarray:
        """(N, 3) ``J vdot + Jdot v`` of the stance foot (its centre's acceleration, and its angular
        one) of a batch of states: zero on a solved gait at its knots, not quite between them."""
        _, J, bias = self.constraint(q, side, np.zeros((len(q), 2)), v)
        return np.einsum("nkj,nj->nk", J, vdot) + bias

    def touchdown_change(self, q: np.ndarray, stance: np.ndarray, hold: np.ndarray, landing: np.ndarray,
                         target: np.ndarray) -> np.ndarray:
        """(B, nq) the least change (mass metric) of each touchdown configuration (B of ``q``) that
        puts its stance foot (``stance``: index in ``SIDES``) flat on ``hold`` (B, 2) and its
        landing foot flat on ``target`` (B, 2)."""
        Minv = np.linalg.inv(self.mass_matrix(q))

        n = len(q)
        feet, at = self._of_side(np.concatenate([stance, landing])), np.concatenate([hold, target])

        def errors(x):  # both feet in one evaluation
            e, J, _ = self._constraint(np.concatenate([x, x]), feet, at)
            return np.concatenate([e[:n], e[n:]], axis=1), np.concatenate([J[:n], J[n:]], axis=1)

        out = q.copy()
        self._onto(out, Minv, errors)
        return out - q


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
