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
corners whose first mode lasts 10 % longer or shorter was 6e-3 m g in base z.  ``library.interpolate``
applies it at sample times (``BlendTrajectory``), ``generator.polish.knot_blend`` at the
corners' knots; both through ``ModeWarp``.  Imports only numpy.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SCALED", "ModeWarp"]

SCALED = {"v": 1, "vdot": 2, "u": 3, "forces": 3}  # weights w r^k: k = 1 velocities, 2 accelerations, 3 the
# torques and forces (w r^2 normalized to sum to one); k = 0 (positions) w


class ModeWarp:
    """The warp of corners with weights ``w`` (C,), mode starts ``starts`` and durations
    ``lengths`` (C, M); the blend starts at ``t0`` (default: the blended start ``w @ starts[:, 0]``)."""

    def __init__(self, w: np.ndarray, starts: np.ndarray, lengths: np.ndarray, t0: float | None = None) -> None:
        self.w, self.starts, self.lengths = w, starts, lengths
        self.T = w @ lengths  # (M,) the blended mode durations
        self.t0 = float(w @ starts[:, 0]) if t0 is None else float(t0)
        self.mode_start = self.t0 + np.concatenate([[0.0], np.cumsum(self.T)[:-1]])  # (M,) in blend time

    def phase(self, t: np.ndarray, mode: np.ndarray) -> np.ndarray:
        """(N,) the local phase in [0, 1] of blend times ``t`` in ``mode``."""
        return np.minimum(np.maximum((t - self.mode_start[mode]) / self.T[mode], 0.0), 1.0)  # np.clip, cheaper

    def corner_times(self, mode: np.ndarray, p: np.ndarray) -> np.ndarray:
        """(C, N) each corner's own time at local phase ``p`` of ``mode``."""
        return self.starts[:, mode] + p * self.lengths[:, mode]

    def time(self, m: int, p: np.ndarray) -> np.ndarray:
        """Blend times at local phases ``p`` of mode ``m``."""
        return self.mode_start[m] + p * self.T[m]

    def rates(self, mode: np.ndarray) -> np.ndarray:
        """(C, N) ``r_i``: how fast each corner moves against the blend at samples in ``mode`` (N,)."""
        return self.lengths[:, mode] / self.T[mode]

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
