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
inertias, a sum of cosines and sines of a few angle differences built once per robot
(``_trig_mass``; tests/test_interpolate_modes.py compares it with Drake's).  A lookup projects all
its samples at once, so every step is one batched array operation over them.  ``library.interpolate``
projects its mode-aligned blends with these.  Imports only numpy and the standard library.
"""

from __future__ import annotations

import functools
import itertools

import numpy as np
from gaitlib.library.kinematics import ModelError, PlanarChain, parse_urdf
from gaitlib.library.trajectory import SIDES

__all__ = ["StanceModel", "stance_model"]

NEWTON = 8  # at most this many Newton steps put q on the constraint (millimetres: two or three leave < 1e-12 m)


def _trig_mass(bodies: list[tuple[float, np.ndarray, np.ndarray]], slides: list[tuple[int, int]],
               nq: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The planar chain's mass matrix as a trigonometric sum: ``M(q) = M0 + sum_p cos(D_p q) C_p +
    sin(D_p q) S_p``; returns ``D`` (P, nq), ``[C; S]`` (2P, nq * nq) and ``M0`` (nq, nq), from each
    body's (mass, segment rows (K, nq), segment offsets (K, 2)) and the root's ``slides``.

    A body's centre of mass moves with ``dc/dq = sum_t a_t b_t^T`` over its terms ``t``: a segment
    (angle row ``r``, offset ``o``) has ``a = R(r q) perp(o)`` and ``b = r`` (``Segments``), a root
    slide a constant unit ``a`` and ``b`` its coordinate's unit row (angle row 0).  Then
    ``m dc^T dc = m sum_{t, t'} (a_t . a_t') b_t b_t'^T`` and ``a_t . a_t' = cos(d q) (p . p') +
    sin(d q) (p x p')`` with ``p = perp(o)`` and ``d = r' - r``: the distinct ``d`` (up to sign)
    are the P frequencies, and the whole matrix is two small matrix products per batch."""
    coef: dict[tuple[float, ...], list[np.ndarray]] = {}
    M0 = np.zeros((nq, nq))
    for mass, rows, offsets in bodies:
        terms = [(r, np.array([o[1], -o[0]]), r) for r, o in zip(rows, offsets) if np.any(o != 0.0)]
        terms += [(np.zeros(nq), np.eye(2)[axis], np.eye(nq)[i]) for i, axis in slides]
        for (r, p, b), (r2, p2, b2) in itertools.product(terms, terms):
            d = r2 - r
            outer = mass * np.outer(b, b2)
            dot, cross = p @ p2, p[0] * p2[1] - p[1] * p2[0]
            if not d.any():
                M0 += dot * outer
                continue
            sign = 1.0 if d[np.flatnonzero(d)[0]] > 0 else -1.0  # sin(-x) = -sin(x): one frequency per +-d
            cs = coef.setdefault(tuple(sign * d), [np.zeros((nq, nq)), np.zeros((nq, nq))])
            cs[0] += dot * outer
            cs[1] += sign * cross * outer
    D = np.array(list(coef)).reshape(-1, nq)
    CS = np.concatenate([np.array([c for c, _ in coef.values()]).reshape(-1, nq * nq),
                         np.array([s for _, s in coef.values()]).reshape(-1, nq * nq)])
    return D, CS, M0


class StanceModel:
    """The robot's geometry and inertia the projection needs, from the library's URDF: the
    floating base (prismatic x and z at the root, then one revolute pitch), per side the centre
    of the foot's two contact points (as chain segments) and the foot angle at which they are
    level, and the mass matrix as a trigonometric sum over the links' masses, centres of mass
    and pitch inertias (``_trig_mass``).

    Both feet's segments (``kinematics.Segments``, the ones of zero length left out) sit side by
    side in one table, and each sample reads its own foot's through its offsets (zero in the other
    foot's columns): a batch's foot positions, Jacobians and ``Jdot v`` are a few array operations
    whatever its samples' stance sides."""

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
        self.nq = nq
        self.foot_row, self.flat = np.stack(rows), np.array(flat)  # per side (SIDES order): angle = foot_row @ q
        # both feet's segments side by side: their angles q @ _foot_angle (N, K); a sample's own foot
        # through its offsets _foot_offset[side] (2, K, 2: zero in the other foot's columns)
        keep = [sg.offsets.any(axis=1) for sg in segs]  # a segment of zero length moves nothing
        seg_rows = np.concatenate([sg.rows[k] for sg, k in zip(segs, keep)])  # (K, nq)
        self._foot_angle = np.ascontiguousarray(seg_rows.T)
        self._foot_rows = seg_rows
        self._foot_offset = np.zeros((2, len(seg_rows), 2))
        k0 = int(keep[0].sum())
        for s, (sg, k, cols) in enumerate(zip(segs, keep, (slice(0, k0), slice(k0, None)))):
            self._foot_offset[s, cols] = sg.offsets[k]
        self._slides = np.zeros((2, nq))  # the root's x and z rows of a foot's Jacobian
        self._slides[0, self.ix] = self._slides[1, self.iz] = 1.0
        links, _ = parse_urdf(urdf)
        bodies = [(lk, c.segments(lk.name, lk.com), c.angle_row(lk.name)) for lk in links.values() if lk.mass > 0.0]
        if not bodies:
            raise ModelError("the URDF's links carry no mass: the projection needs the robot's inertia")
        for lk, sg, _ in bodies:
            if sorted(sg.slides) != root:
                raise ModelError(f"link {lk.name} does not hang from the base's x and z at the root")
        self._mass_freq, self._mass_coef, M0 = _trig_mass([(lk.mass, sg.rows, sg.offsets) for lk, sg, _ in bodies],
                                                          root, nq)
        self._mass_const = M0 + sum(lk.iyy * np.outer(r, r) for lk, _, r in bodies)  # + the pitch inertias
        self._mass_freq_t = np.ascontiguousarray(self._mass_freq.T)

    # ------------------------------------------------------------------ the pieces
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """(N, nq, nq) the mass matrix at a batch ``q`` (N, nq): ``sum_l m_l Jc_l^T Jc_l + I_l r_l r_l^T``
        over the links (``Jc``: the Jacobian of the centre of mass, ``r``: the angle row), summed as
        ``_trig_mass`` says."""
        ang = q @ self._mass_freq_t
        M = np.concatenate([np.cos(ang), np.sin(ang)], axis=1) @ self._mass_coef
        return M.reshape(len(q), self.nq, self.nq) + self._mass_const

    def constraint(self, q: np.ndarray, side: np.ndarray, foothold: np.ndarray,
                   v: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """The stance foot's constraint at a batch ``q`` (``side``: index in ``SIDES`` of each
        sample's stance foot): (N, 3) its error (centre of its points minus ``foothold`` (N, 2), m;
        its angle minus flat, rad), (N, 3, nq) the Jacobian, and with ``v`` (N, 3) ``Jdot v``."""
        feet = self._of_side(side)
        err, J, r = self._constraint(q, feet, foothold)
        return err, J, None if v is None else self._bias(r, v)

    def _of_side(self, side: np.ndarray) -> tuple[np.ndarray, ...]:
        """Each sample's foot offsets x and z (N, K: ``_foot_offset``), angle row and flat angle
        (what ``_constraint`` reads)."""
        o = self._foot_offset[side]
        return o[..., 0], o[..., 1], self.foot_row[side], self.flat[side]

    def _constraint(self, q, feet, foothold):
        """(N, 3) error, (N, 3, nq) Jacobian, and the (N, K) x and z of the rotated segments
        (``_bias`` reads them): ``r = R(phi) o`` with ``phi = rows q``, ``p = sum r``, ``dp/dq =
        perp(r) rows`` (``kinematics.Segments``)."""
        ox, oz, row, flat = feet
        n = len(q)
        rx, rz = self._rotated(q, ox, oz)
        err = np.empty((n, 3))
        err[:, 0] = rx.sum(axis=1) + q[:, self.ix] - foothold[:, 0]
        err[:, 1] = rz.sum(axis=1) + q[:, self.iz] - foothold[:, 1]
        err[:, 2] = np.einsum("nj,nj->n", q, row) - flat
        J = np.empty((n, 3, self.nq))
        J[:, 0] = rz @ self._foot_rows
        J[:, 1] = -rx @ self._foot_rows
        J[:, :2] += self._slides
        J[:, 2] = row
        return err, J, (rx, rz)

    def _rotated(self, q: np.ndarray, ox: np.ndarray, oz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, K) x and z of each sample's foot segments turned by their angles ``rows q``
        (``kinematics.rotate``)."""
        phi = q @ self._foot_angle
        c, s = np.cos(phi), np.sin(phi)
        return c * ox + s * oz, c * oz - s * ox

    def _bias(self, r: tuple[np.ndarray, np.ndarray], v: np.ndarray) -> np.ndarray:
        """(N, 3) ``Jdot v`` of the foot whose rotated segments are ``r`` (``_constraint``): its
        centre's ``-sum_k r_k (rows_k v)^2``, then zero (the foot angle is linear in q)."""
        w = v @ self._foot_angle
        w *= w
        out = np.zeros((len(v), 3))
        out[:, 0] = -np.einsum("nk,nk->n", r[0], w)
        out[:, 1] = -np.einsum("nk,nk->n", r[1], w)
        return out

    @staticmethod
    def _step(Minv: np.ndarray, J: np.ndarray, e: np.ndarray) -> np.ndarray:
        """(N, nq) ``M^-1 J^T (J M^-1 J^T)^-1 e``: the least change (kinetic-energy metric) that
        moves the constraint by ``e`` (N, k)."""
        MJ = Minv @ J.transpose(0, 2, 1)
        return (MJ @ np.linalg.solve(J @ MJ, e[:, :, None]))[:, :, 0]

    def _onto(self, q: np.ndarray, Minv: np.ndarray, errors) -> np.ndarray:
        """In place: Newton steps along the metric until ``errors(q) -> (err, J)`` is ~0; returns
        the constraint Jacobian at the final q."""
        for _ in range(NEWTON):
            err, J = errors(q)
            if np.max(np.abs(err), initial=0.0) < 1e-12:
                break
            q -= self._step(Minv, J, err)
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
        last = []

        def errors(x):
            err, J, r = self._constraint(x, feet, foothold)
            last[:] = [r]
            return err, J

        J = self._onto(q, Minv, errors)
        MJ = Minv @ J.transpose(0, 2, 1)  # the least change per unit of constraint error is MJ S^-1
        S = J @ MJ
        v -= (MJ @ np.linalg.solve(S, J @ v[:, :, None]))[:, :, 0]
        e = (J @ vdot[:, :, None])[:, :, 0] + self._bias(last[0], v)  # r at the final q (J's)
        if accel is not None:
            e -= accel
        vdot -= (MJ @ np.linalg.solve(S, e[:, :, None]))[:, :, 0]

    def stance_accel(self, q: np.ndarray, v: np.ndarray, vdot: np.ndarray, side: np.ndarray) -> np.ndarray:
        """(N, 3) ``J vdot + Jdot v`` of the stance foot (its centre's acceleration, and its angular
        one) of a batch of states: zero on a solved gait at its knots, not quite between them."""
        ox, oz, row, _ = self._of_side(side)
        rx, rz = self._rotated(q, ox, oz)
        w, wd = v @ self._foot_angle, vdot @ self._foot_angle  # the segments' angular rates and accelerations
        w *= w
        out = np.empty((len(q), 3))  # J vdot + Jdot v without J: J's rows are perp(r) rows, the slides, row
        out[:, 0] = np.einsum("nk,nk->n", rz, wd) - np.einsum("nk,nk->n", rx, w) + vdot[:, self.ix]
        out[:, 1] = -np.einsum("nk,nk->n", rx, wd) - np.einsum("nk,nk->n", rz, w) + vdot[:, self.iz]
        out[:, 2] = np.einsum("nj,nj->n", vdot, row)
        return out

    def touchdown_change(self, q: np.ndarray, stance: np.ndarray, hold: np.ndarray, landing: np.ndarray,
                         target: np.ndarray) -> np.ndarray:
        """(B, nq) the least change (mass metric) of each touchdown configuration (B of ``q``) that
        puts its stance foot (``stance``: index in ``SIDES``) flat on ``hold`` (B, 2) and its
        landing foot flat on ``target`` (B, 2)."""
        Minv = np.linalg.inv(self.mass_matrix(q))
        n = len(q)
        feet, at = self._of_side(np.concatenate([stance, landing])), np.concatenate([hold, target])

        def errors(x):  # both feet in one evaluation: six constraint rows per sample
            e, J, _ = self._constraint(np.concatenate([x, x]), feet, at)
            return (e.reshape(2, n, 3).transpose(1, 0, 2).reshape(n, 6),
                    J.reshape(2, n, 3, self.nq).transpose(1, 0, 2, 3).reshape(n, 6, self.nq))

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
