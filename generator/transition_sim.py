"""Walk a transition in the Drake simulation: gait A for a stride or two, then the transition T,
then gait B for several strides, as one reference (``generator.simulate.simulate``, one pass).

A's strides are placed before T's start (T starts in A's state at its stride boundary, in A's
frame); B's strides follow T from B's state where T handed over (its start, or its mid-stride
after an odd number of steps), moved so B's stance foot stands on T's last foothold.  The
stitching is ``library.stitch`` (the one a route uses too): modes numbered along the whole walk,
the stance side and the planned foothold of every mode with them.
"""

from __future__ import annotations

import numpy as np
from gaitlib.generator.terrain import Chain
from gaitlib.library.piecewise import PiecewiseTrajectory
from gaitlib.library.stitch import Piece, Walk, stitch

RATE_HZ = 100.0


def _period(g) -> float:
    return float(np.asarray(g.t)[-1] - np.asarray(g.t)[0])


def transition_walk(a, t, b, strides_a: int = 2, strides_b: int = 4, t_b: float = 0.0) -> Walk:
    """A (``strides_a`` strides), T, B (``strides_b`` strides from B's time ``t_b``) as one ``Walk``
    (``library.stitch``): T where it was solved, A's strides behind it, B's placed after it."""
    stride_a = np.asarray(a.stride, dtype=float)
    pieces = [Piece(PiecewiseTrajectory.from_record(a), a.footholds, 0.0, strides_a * _period(a), stride=stride_a,
                    shift=-strides_a * stride_a, label="A"),
              Piece(PiecewiseTrajectory.from_record(t), t.footholds, 0.0, _period(t), shift=np.zeros(2), label="T"),
              Piece(PiecewiseTrajectory.from_record(b), b.footholds, t_b, t_b + strides_b * _period(b),
                    stride=b.stride, label="B")]
    return stitch(pieces, RATE_HZ)


def simulate_transition(a, t, b, terrain, strides_a: int = 2, strides_b: int = 4, t_b: float = 0.0, **options):
    """Walk A, T, B on ``terrain`` (the transition's) in the Drake simulation: a ``SimReport``."""
    return simulate_walk(transition_walk(a, t, b, strides_a, strides_b, t_b), terrain, **options)


def walk_solved_transition(a, t, b, strides_b: int) -> None:
    """Walk A (2 strides), the solved transition ``t`` (a ``GaitResult`` with its ``TransitionSpec``)
    and B (``strides_b`` strides) on ``t``'s joined terrain, and store the figures as ``t.simulation``
    (as a build's transitions and ``gaitlib plan --solve``'s are stored)."""
    rep = simulate_transition(a, t, b, t.spec.terrain, strides_a=2, strides_b=strides_b, t_b=t.spec.time_b)
    t.simulation = rep.to_dict()


def simulate_walk(w: Walk, terrain, **options):
    """Walk a stitched ``Walk`` (a transition's, a route's) once on ``terrain`` in the Drake simulation."""
    from gaitlib.generator.simulate import simulate

    stride = (float(w.q[-1, 0] - w.q[0, 0]), float(w.q[-1, 1] - w.q[0, 1]))
    samples = {"t": w.t, "q": w.q, "v": w.v, "u": w.u, "forces": w.forces, "mode": w.mode}
    # not a gait: walked once to its end (its ends may look alike: a periodic reference would be walked again)
    return simulate(samples, terrain, stride, strides=1, footholds=w.footholds, stance=w.stance, periodic=False,
                    **options)


def route_terrain(route) -> Chain:
    """A route's terrain (``library.route.Route.terrain``: each piece's, moved, from the foothold where it
    starts) as one ``terrain.Chain`` over the walk (2 m beyond both ends)."""
    segs = route.terrain
    x = np.asarray(route.q)[:, 0]
    bounds = [float(x.min()) - 2.0] + [float(s["x0"]) for s in segs[1:]] + [float(x.max()) + 2.0]
    return Chain(tuple(s["terrain"] for s in segs), tuple((s["dx"], s["dz"]) for s in segs), tuple(bounds))


def simulate_route(route, **options):
    """Walk a route (a ``library.route.Route``, e.g. read from PLAN.h5) once, end to end, on its terrain."""
    return simulate_walk(route, route_terrain(route), **options)
