"""What plays: a :class:`Clip` (one period of a gait) and the playback math on it.

A clip is copied out of the library (a stored gait's samples, or an interpolated
``Blend``), so it stays valid whatever happens to the file.  ``frame_at`` gives the
pose at a play time on a timeline of several strides: a gait is periodic up to its
stride ``(dx, dz)``, so period ``k`` adds ``k * stride`` to ``base_x``/``base_z``.
``advance_time`` moves the play time (looping or stopping at the end).

``Clip`` is the viewer's only trajectory type and lives only here (``clip_from_gait``,
``clip_from_blend`` make it); the sessions use just its fields, so it can be replaced by
the library's trajectory type in this module alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Clip", "advance_time", "clip_from_blend", "clip_from_gait", "frame_at"]


@dataclass
class Clip:
    """One period of a gait, ready to play: samples, names, stride and terrain.

    ``t`` (N,) s ascending, ``q`` (N, nq), ``u`` (N, nu), ``forces`` (N, nc, 2) as
    (tangential x, normal z) per contact, ``stride`` (2,) the (dx, dz) shift per period,
    ``terrain`` the terrain dict (as in a gait spec).  Duck-compatible with
    ``library.interpolate.Blend`` for :func:`frame_at`.
    """

    label: str
    t: np.ndarray
    q: np.ndarray
    u: np.ndarray
    forces: np.ndarray
    stride: np.ndarray
    q_names: list[str]
    u_names: list[str]
    contact_names: list[str]
    terrain: dict[str, Any]
    info: str = ""

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])


def clip_from_gait(gait: Any) -> Clip:
    """A :class:`Clip` of a stored gait (its uniform samples); ValueError if it has none."""
    s = gait.samples
    if s is None or len(s.t) < 2:
        raise ValueError(f"gait {gait.gait_id!r} has no samples to play (status {gait.status})")
    speed = gait.speed
    info = f"stored gait, {gait.duration:.3f} s per stride" + (f", {speed:.3f} m/s" if speed else "")
    return Clip(label=gait.gait_id, t=np.asarray(s.t, float), q=np.asarray(s.q, float), u=np.asarray(s.u, float),
                forces=np.asarray(s.forces, float), stride=np.asarray(gait.stride, float).reshape(2),
                q_names=list(gait.q_names), u_names=list(gait.u_names), contact_names=list(gait.contact_names),
                terrain=dict(gait.spec.get("terrain") or {"kind": "flat"}), info=info)



def clip_from_blend(blend: Any, terrain: dict[str, Any]) -> Clip:
    """A :class:`Clip` of an interpolated gait (a ``library.interpolate.Blend``)."""
    point = ", ".join(f"{k}={v:g}" for k, v in blend.point.items())
    src = ", ".join(f"{g} ({w:.2f})" for g, w in blend.sources)
    info = f"interpolated from {src}; {blend.duration:.3f} s per stride, {blend.speed:.3f} m/s"
    return Clip(label=f"{blend.family} [{point}]", t=np.asarray(blend.t, float), q=np.asarray(blend.q, float),
                u=np.asarray(blend.u, float), forces=np.asarray(blend.forces, float),
                stride=np.asarray(blend.stride, float).reshape(2), q_names=list(blend.q_names),
                u_names=list(blend.u_names), contact_names=list(blend.contact_names), terrain=dict(terrain),
                info=info)


# ============================================================================ playback math
def advance_time(t_play: float, dt: float, total: float, loop: bool) -> tuple[float, bool]:
    """Play time after ``dt`` more seconds on a timeline of length ``total``.

    Returns ``(t, playing)``: with ``loop`` the time wraps modulo ``total`` (and keeps
    playing); without, it stops at ``total`` (``playing`` False once it gets there).
    """
    if total <= 0.0:
        return 0.0, False
    t = t_play + dt
    if loop:
        return float(t % total), True
    if t >= total:
        return float(total), False
    return float(max(t, 0.0)), True


def _interp_rows(t: np.ndarray, x: np.ndarray, at: float) -> np.ndarray:
    """Linear interpolation of the rows of ``x`` (sampled at ascending ``t``) at time ``at``."""
    n = len(t)
    if at <= t[0]:
        return np.array(x[0], dtype=float)
    if at >= t[-1]:
        return np.array(x[-1], dtype=float)
    j = int(np.clip(np.searchsorted(t, at, side="right") - 1, 0, n - 2))
    a = (at - t[j]) / (t[j + 1] - t[j])
    return x[j] * (1.0 - a) + x[j + 1] * a


def frame_at(clip: Any, t_play: float, strides: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The pose of ``clip`` at play time ``t_play`` on a timeline of ``strides`` periods.

    ``clip`` has ``t, q, u, forces, stride, q_names`` (a :class:`Clip` or a ``Blend``).
    The timeline runs from 0 to ``strides * T`` (T the clip's duration; ``t_play`` is
    clamped to it).  In period ``k = floor(t_play / T)`` (the end time belongs to the last
    period) the samples are interpolated linearly at ``t0 + t_play - k T`` and ``base_x``
    and ``base_z`` are shifted by ``k * stride``.  Returns ``(q, u, forces, k)``.
    """
    t = np.asarray(clip.t, float)
    T = float(t[-1] - t[0])
    strides = max(1, int(strides))
    total = strides * T
    tp = min(max(float(t_play), 0.0), total)
    k = min(int(math.floor(tp / T)) if T > 0 else 0, strides - 1)
    local = t[0] + (tp - k * T)
    q = _interp_rows(t, np.asarray(clip.q, float), local)
    u = _interp_rows(t, np.asarray(clip.u, float), local)
    f = _interp_rows(t, np.asarray(clip.forces, float), local)
    if k:
        names = list(clip.q_names)
        dx, dz = (float(v) for v in np.asarray(clip.stride, float).reshape(2))
        q[names.index("base_x")] += k * dx
        q[names.index("base_z")] += k * dz
    return q, u, f, k


