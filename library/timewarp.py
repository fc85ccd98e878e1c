"""The per-mode time warp of a mode-aligned blend (issue 16): one rule for every blend of gaits.

Corner ``i`` of a blend (weight ``w_i``) spends ``L_m^i`` seconds in mode ``m``; the blend
spends ``T_m = sum_i w_i L_m^i``.  At local phase ``p`` of mode ``m`` corner ``i`` is at its own
time ``s_m^i + p L_m^i`` (``s_m^i``: its mode start), moving ``r_i = L_m^i / T_m`` times as fast
as the blend, so blended positions weigh the corners by ``w_i``, blended velocities by ``w_i r_i``
and blended accelerations by ``w_i r_i^2``.  Torques and contact forces are weighed like the
accelerations they balance, by ``w_i r_i^2 / S`` (``S = sum_i w_i r_i^2``, so the weights sum to
one): corner ``i`` re-timed by ``r_i`` balances ``M a + c = r_i^2 (B u_i + J^T f_i - g)``, and these
weights make the blend's dynamics residual second order in the corners' differences; blended by
``w_i`` instead it keeps a first-order term ``sum_i w_i (r_i^2 - 1) (M a_i + c_i)``, which on stairs
corners whose first mode lasts 10 % longer or shorter was 6e-3 m g in base z.

**A periodic gait's split stance** (``wrap``).  A periodic stride starts and ends in one stance
(LSP-RSP-LSP: modes 0 and M-1 are the two parts of one left stance, cut where the solver put the
stride boundary), and that cut is the optimizer's choice: on the s15 nightly's stairs it falls
anywhere from 24 % to 78 % into the stance (``sigma_i = L_0^i / (L_0^i + L_{M-1}^i)``), jumping by
up to 0.24 between neighbouring gaits (stairs down, level and up cut differently).  Blending mode 0
with mode 0 then mixes poses from different parts of the stance.  With ``wrap`` the two parts are
one stance of length ``L_st^i = L_0^i + L_{M-1}^i``, and every corner is taken at the same fraction
``s`` of it: the blend's mode 0 covers ``s`` in ``[1 - sigma, 1]`` and its mode M-1 ``[0, 1 - sigma]``
(``sigma = T_0 / (T_0 + T_{M-1})``: the blend's own durations are unchanged), and a corner whose own
cut falls on the other side of ``s`` is taken in its other part, one stride earlier or later
(``corner_times``' ``shift``: its base moved by its stride).  In that stance ``r_i = L_st^i / T_st``.

``library.interpolate`` applies it at sample times (``BlendTrajectory``, with ``wrap`` for
periodic corners), ``generator.polish.knot_blend`` at the corners' knots (per mode: a warm start).
Imports only numpy.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SCALED", "ModeWarp"]

SCALED = {"v": 1, "vdot": 2, "u": 3, "forces": 3}  # weights w r^k: k = 1 velocities, 2 accelerations, 3 the
# torques and forces (w r^2 normalized to sum to one); k = 0 (positions) w


class ModeWarp:
    """The warp of corners with weights ``w`` (C,), mode starts ``starts`` and durations
    ``lengths`` (C, M); the blend starts at ``t0`` (default: the blended start ``w @ starts[:, 0]``)."""

    def __init__(self, w: np.ndarray, starts: np.ndarray, lengths: np.ndarray, t0: float | None = None,
                 wrap: bool = False) -> None:
        self.w, self.starts, self.lengths = w, starts, lengths
        self.T = w @ lengths  # (M,) the blended mode durations
        self.t0 = float(w @ starts[:, 0]) if t0 is None else float(t0)
        self.mode_start = self.t0 + np.concatenate([[0.0], np.cumsum(self.T)[:-1]])  # (M,) in blend time
        self.last = lengths.shape[1] - 1
        self.wrap = bool(wrap) and self.last > 0
        if self.wrap:  # modes 0 and M-1: one stance (module docstring)
            self.L_st = lengths[:, 0] + lengths[:, -1]  # (C,)
            self.cut = lengths[:, -1] / self.L_st  # (C,) each corner's 1 - sigma_i: where its mode 0 starts
            self.T_st = float(self.T[0] + self.T[-1])
            self.blend_cut = float(self.T[-1]) / self.T_st

    def phase(self, t: np.ndarray, mode: np.ndarray) -> np.ndarray:
        """(N,) the local phase in [0, 1] of blend times ``t`` in ``mode``."""
        return np.minimum(np.maximum((t - self.mode_start[mode]) / self.T[mode], 0.0), 1.0)  # np.clip, cheaper

    def corner_times(self, mode: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each corner's own time (C, N) at local phase ``p`` of ``mode``, the corner's mode there
        (C, N), and its stride shift (C, N: -1, 0 or +1 strides; nonzero only with ``wrap``)."""
        tau = self.starts[:, mode] + p * self.lengths[:, mode]
        cmode = np.broadcast_to(mode, tau.shape).copy()
        shift = np.zeros(tau.shape, dtype=np.int8)
        if not self.wrap:
            return tau, cmode, shift
        sel = np.flatnonzero((mode == 0) | (mode == self.last))
        if len(sel) == 0:
            return tau, cmode, shift
        first = mode[sel] == 0
        s = np.where(first, self.blend_cut + p[sel] * (1.0 - self.blend_cut), p[sel] * self.blend_cut)  # in the stance
        in0 = s[None, :] >= self.cut[:, None]  # (C, n): the corner is in its own mode 0 there
        rel = (s[None, :] - np.where(in0, self.cut[:, None], 0.0)) * self.L_st[:, None]
        tau[:, sel] = np.where(in0, self.starts[:, [0]], self.starts[:, [self.last]]) + rel
        tau[:, sel] = np.minimum(tau[:, sel], np.where(in0, self.starts[:, [0]] + self.lengths[:, [0]],
                                                       self.starts[:, [self.last]] + self.lengths[:, [self.last]]))
        cmode[:, sel] = np.where(in0, 0, self.last)
        shift[:, sel] = np.where(in0, np.where(first, 0, 1), np.where(first, -1, 0))
        return tau, cmode, shift

    def blend_time(self, c: int, m: int, tau: np.ndarray) -> np.ndarray:
        """The blend times at which corner ``c`` is at its own times ``tau`` of its mode ``m``
        (within one stride: with ``wrap`` a time of its split stance maps to the blend's part of
        the stance that holds its fraction ``s``)."""
        p = (tau - self.starts[c, m]) / self.lengths[c, m]
        if not self.wrap or m not in (0, self.last):
            return self.mode_start[m] + p * self.T[m]
        s = self.cut[c] + p * (1.0 - self.cut[c]) if m == 0 else p * self.cut[c]
        first = s >= self.blend_cut
        return np.where(first, self.mode_start[0] + (s - self.blend_cut) * self.T_st,
                        self.mode_start[self.last] + s * self.T_st)

    def time(self, m: int, p: np.ndarray) -> np.ndarray:
        """Blend times at local phases ``p`` of mode ``m``."""
        return self.mode_start[m] + p * self.T[m]

    def rates(self, mode: np.ndarray) -> np.ndarray:
        """(C, N) ``r_i``: how fast each corner moves against the blend at samples in ``mode`` (N,)."""
        r = self.lengths[:, mode] / self.T[mode]
        if self.wrap:
            st = (mode == 0) | (mode == self.last)
            r[:, st] = (self.L_st / self.T_st)[:, None]
        return r

    def blend(self, x: dict[str, np.ndarray], mode: np.ndarray) -> dict[str, np.ndarray]:
        """The corners' values ``x`` ({name: (C, N, ...)}) at samples in ``mode`` blended (``SCALED``):
        weighed by ``w`` (positions), ``w r`` (velocities), ``w r^2`` (accelerations), ``w r^2 / S``
        (torques, forces)."""
        r = self.rates(mode)
        wr = self.w[:, None] * r
        wr2 = wr * r
        f = {1: wr, 2: wr2, 3: wr2 / wr2.sum(axis=0)}
        out = {}
        for k, a in x.items():
            p = SCALED.get(k, 0)
            out[k] = np.einsum("c,cn...->n...", self.w, a) if p == 0 else np.einsum("cn,cn...->n...", f[p], a)
        return out
