"""What plays: a :class:`Clip` (one period of a gait) and the playback math on it.

A clip is copied out of the library (a stored gait's samples, or an interpolated
``Blend``), so it stays valid whatever happens to the file.  ``frame_at`` gives the
pose at a play time on a timeline of several strides: a gait is periodic up to its
stride ``(dx, dz)``, so period ``k`` adds ``k * stride`` to ``base_x``/``base_z``.
``advance_time`` moves the play time (looping or stopping at the end).

A ``Clip`` holds the library's one trajectory type (``library.trajectory.Trajectory``:
a stored gait's samples, or the ``Blend`` itself) with what playback adds: the stride
per period, the terrain to draw, and its labels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from gaitlib.generator.terrain import Flat
from gaitlib.library.interpolate import Blend
from gaitlib.library.trajectory import Trajectory

__all__ = ["INTERP_RATE_HZ", "Clip", "advance_time", "blend_clip", "blend_warning", "clip_from_blend", "clip_from_gait",
           "contact_events", "frame_at", "gait_terrain"]

INTERP_RATE_HZ = 100.0  # sample rate of the interpolated gaits the viewer plays


def gait_terrain(spec: dict[str, Any]) -> dict[str, Any]:
    """The terrain dict of a stored gait's spec (a spec without one was solved on flat ground)."""
    return dict(spec.get("terrain") or Flat().to_dict())


@dataclass
class Clip:
    """What plays: one period of a gait as a library :class:`Trajectory`, with the
    ``stride`` (2,) (dx, dz) shift per period, the ``terrain`` dict (as in a gait spec)
    to draw under it, and the labels shown in the panel."""

    label: str
    trajectory: Trajectory
    stride: np.ndarray
    terrain: dict[str, Any]
    info: str = ""
    warning: str = ""  # why it is not usable / not certified ("" when it is)
    source: dict[str, Any] | None = None  # what plays: {"gait_id"}, {"family", "point"} or {"route"} (the page matches it)
    once: bool = False  # a route: played once over its whole terrain, never repeated by its stride

    def __post_init__(self) -> None:
        if self.trajectory.n < 2:
            raise ValueError(f"{self.label}: a clip needs at least two samples, got {self.trajectory.n}")
        self.stride = np.asarray(self.stride, float).reshape(2)

    @property
    def duration(self) -> float:
        return self.trajectory.duration


def clip_from_gait(gait: Any) -> Clip:
    """A :class:`Clip` of a stored gait (its uniform samples); ValueError if it has none."""
    s = gait.samples
    if s is None or len(s.t) < 2:
        raise ValueError(f"gait {gait.gait_id!r} has no samples to play (status {gait.status})")
    speed = gait.speed
    info = f"stored gait, {gait.duration:.3f} s per stride" + (f", {speed:.3f} m/s" if speed else "")
    why = gait.info().why_unusable
    info += "; usable (its check passed and it walked)" if not why else ""
    return Clip(label=gait.gait_id, trajectory=s, stride=gait.stride, terrain=gait_terrain(gait.spec), info=info,
                warning=f"not usable: {why}" if why else "", source={"gait_id": gait.gait_id})


def clip_from_blend(blend: Blend, terrain: dict[str, Any]) -> Clip:
    """A :class:`Clip` of an interpolated gait (a ``library.interpolate.Blend``, itself a Trajectory)."""
    point = ", ".join(f"{k}={v:g}" for k, v in blend.point.items())
    src = ", ".join(f"{g} ({w:.2f})" for g, w in blend.sources)
    info = f"interpolated from {src}; {blend.duration:.3f} s per stride, {blend.speed:.3f} m/s"
    return Clip(label=f"{blend.family} [{point}]", trajectory=blend, stride=blend.stride, terrain=dict(terrain),
                info=info, warning=blend_warning(blend), source={"family": blend.family, "point": dict(blend.point)})


def route_clip(lib: Any, route: str, rate_hz: float = INTERP_RATE_HZ) -> Clip:
    """A :class:`Clip` of a route (``library.route.plan_route``; transitions and corners that did not walk
    or are uncertified allowed, named in its warning), once over its chained terrain; the route's
    QueryError (the leg and what is wrong or missing) otherwise."""
    from gaitlib.generator.transition_sim import route_terrain
    from gaitlib.library.route import plan_route

    r = plan_route(lib, route, rate_hz, allow_uncertified=True)
    legs = [row for row in r.legs if row["kind"] == "leg"]
    info = (f"route of {len(legs)} legs and {len(r.legs) - len(legs)} transitions, {r.duration:.2f} s, "
            f"{float(r.q[-1, 0] - r.q[0, 0]):.2f} m; largest junction jumps |dq| {r.max_jump[0]:.1e}, "
            f"|dv| {r.max_jump[1]:.1e}")
    why = "; ".join(f"{g}: {w}" for g, w in r.uncertified) or "a leg's cell certificate failed"
    warning = "" if r.certified else f"uncertified route: {why}"
    return Clip(label=f"route {r.route}", trajectory=r, stride=np.zeros(2), terrain=route_terrain(r).to_dict(),
                info=info, warning=warning, source={"route": r.route}, once=True)


def blend_clip(lib: Any, family: str, point: dict[str, float], rate_hz: float = INTERP_RATE_HZ) -> Clip:
    """A :class:`Clip` of the interpolated gait at ``point`` of ``family`` (uncertified corners allowed, named in
    its warning), on its terrain; the lookup's QueryError (the field and its valid range) otherwise."""
    from gaitlib.library.interpolate import query
    from gaitlib.server.viewer.terrain import blend_terrain

    blend = query(lib, family, point, rate_hz=rate_hz, allow_uncertified=True)
    terrain = blend_terrain(gait_terrain(lib.get_shared(blend.sources[0][0]).spec), blend.point)
    return clip_from_blend(blend, terrain)


def blend_warning(blend: Blend) -> str:
    """Why an interpolated gait is not certified ("" when its certificate passed and every corner walked)."""
    parts = [f"corner {g} is uncertified ({why})" for g, why in blend.uncertified]
    cert = blend.certificate
    if cert is not None and not cert.passed:
        parts += list(cert.failures) or ["its certificate failed"]
    return ("uncertified blend: " + "; ".join(parts)) if parts else ""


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


def frame_at(clip: Clip, t_play: float, strides: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The pose of ``clip`` at play time ``t_play`` on a timeline of ``strides`` periods.

    ``clip`` is a :class:`Clip` (its trajectory's ``t, q, u, forces, q_names`` and its stride).
    The timeline runs from 0 to ``strides * T`` (T the clip's duration; ``t_play`` is
    clamped to it).  In period ``k = floor(t_play / T)`` (the end time belongs to the last
    period) the samples are interpolated linearly at ``t0 + t_play - k T`` and ``base_x``
    and ``base_z`` are shifted by ``k * stride``.  Returns ``(q, u, forces, k)``.
    """
    tr = clip.trajectory
    t = np.asarray(tr.t, float)
    T = float(t[-1] - t[0])
    strides = max(1, int(strides))
    total = strides * T
    tp = min(max(float(t_play), 0.0), total)
    k = min(int(math.floor(tp / T)) if T > 0 else 0, strides - 1)
    local = t[0] + (tp - k * T)
    q = _interp_rows(t, np.asarray(tr.q, float), local)
    u = _interp_rows(t, np.asarray(tr.u, float), local)
    f = _interp_rows(t, np.asarray(tr.forces, float), local)
    if k:
        names = list(tr.q_names)
        dx, dz = (float(v) for v in np.asarray(clip.stride, float).reshape(2))
        q[names.index("base_x")] += k * dx
        q[names.index("base_z")] += k * dz
    return q, u, f, k




def contact_events(tr: Trajectory, min_force: float = 1.0) -> list[tuple[float, str]]:
    """Touchdowns and lift-offs over one period of ``tr``: ``(t - t0, "TD L")``, ``(t - t0, "LO R")``...

    A side is loaded when the normal forces of its contacts sum to ``min_force`` N or more; an
    event is a sample where that changes (a loaded first sample is a touchdown only if it
    follows an unloaded last sample, the gait being periodic)."""
    t = np.asarray(tr.t, float) - float(tr.t[0])
    fz = np.asarray(tr.forces, float)[:, :, 1]
    out = []
    for side, tag in (("left", "L"), ("right", "R")):
        cols = [i for i, n in enumerate(tr.contact_names) if n.startswith(side)]
        if not cols:
            continue
        loaded = fz[:, cols].sum(axis=1) >= min_force
        if loaded[0] != loaded[-1]:  # the change falls on the period's boundary
            out.append((0.0, f"{'TD' if loaded[0] else 'LO'} {tag}"))
        for j in range(1, len(t)):
            if loaded[j] != loaded[j - 1]:
                out.append((float(t[j]), f"{'TD' if loaded[j] else 'LO'} {tag}"))
    return sorted(out)
