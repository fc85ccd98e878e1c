"""Dense riser clearance: the swing foot's step-up rows (eq. 10) between collocation points too.

The transcription asks (x - e + s0)(z - d*) >= 0 of the swing toe and heel at every knot and
collocation midpoint; between them the restored cubic is free, and in the simulation a toe that
cleared a riser's corner at those points by 3 mm cut it between them and struck it (issue 17,
stairs +6 cm).  :func:`dense_riser_rows` adds the same rows, on the same slack and with the same
safe height d* (riser top + ``limits.edge_margin``, the margin the tracking error has to stay
within), at ``DENSE_FRACTIONS`` of every interior interval, on the Hermite-Simpson cubic the
solver enforces (the restored trajectory is exactly that cubic).  Only risers stepped up get
them.

:func:`corner_down_rows` guards the corner of a riser stepped *down* in the two intervals before
the touchdown beyond it, where the knots' complementarity rows leave the foot free between knots
(and the touchdown knot cannot hold them: the heel lands closer to the edge than the slack).  A
flat -> stairs-down transition swung its heel through that corner there, 4-7 cm deep, and with a
line through the corner 3 mm past it (the simulation's heel struck it).
"""

from __future__ import annotations

DENSE_FRACTIONS = (0.25, 0.75)  # of each interval, besides its knots (0, 1) and midpoint (0.5)
LANDING_FRACTIONS = tuple(i / 8 for i in range(1, 8))  # of the two intervals before a touchdown
# m: below d*, the swing toe and heel stay this much further past the corner stepped down than the
# slack (the simulation's contact spheres are 5 mm; the tracking error a few mm)
CORNER_LEAD = 0.015


def hermite_q(q0, v0, q1, v1, h, s: float):
    """q at fraction ``s`` of an interval on the cubic Hermite through (q0, v0) and (q1, v1)."""
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * q0 + (s3 - 2 * s2 + s) * h * v0
            + (-2 * s3 + 3 * s2) * q1 + (s3 - s2) * h * v1)


def dense_riser_rows(builder, shape: tuple, p, q0, v0, q1, v1, h, slacks, interior: bool, scale: float) -> list:
    """Rows >= 0: for every riser stepped up, (x - e + s)(z - d*) * ``scale`` of the swing toe and
    heel at each of ``DENSE_FRACTIONS`` of the interval (none unless ``interior``)."""
    ups = shape[2]
    if not interior or not any(ups):
        return []
    rows = builder._unpack(p, shape)[4]
    out = []
    for frac in DENSE_FRACTIONS:
        pts = builder.swing_fun[shape[1]](hermite_q(q0, v0, q1, v1, h, frac))
        for i in range(2):
            x, z = pts[2 * i], pts[2 * i + 1]
            out += [scale * (x - e + slacks[j]) * (z - dstar) for j, ((e, dstar), up) in enumerate(zip(rows, ups)) if up]
    return out


def corners_down(shape: tuple) -> list[int]:
    """The rows of a mode's shape (``rows._plan_shape``) that guard a riser stepped down before the
    touchdown: down, and not the one crossed right after lift-off."""
    return [j for j, (up, liftoff) in enumerate(zip(shape[2], shape[4])) if not up and not liftoff]


def corner_down_rows(builder, shape: tuple, p, q0, v0, q1, v1, h, slacks, scale: float) -> list:
    """Rows >= 0: for the riser stepped down before touchdown (a down row that is not the lift-off
    one), -(x - (e + s + ``CORNER_LEAD``))(z - d*) * ``scale`` of the swing toe and heel at each of
    ``LANDING_FRACTIONS`` of the interval: below d*, a point is ``CORNER_LEAD`` past the slacked edge."""
    rows = builder._unpack(p, shape)[4]
    corners = corners_down(shape)
    out = []
    for frac in LANDING_FRACTIONS if corners else ():
        pts = builder.swing_fun[shape[1]](hermite_q(q0, v0, q1, v1, h, frac))
        for i in range(2):
            x, z = pts[2 * i], pts[2 * i + 1]
            for j in corners:
                e, dstar = rows[j]
                out.append(-scale * (x - (e + slacks[j] + CORNER_LEAD)) * (z - dstar))
    return out
