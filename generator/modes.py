"""The mode sequence of a program and what each mode needs to know about its terrain.

A mode (dairlib's ``DirconMode``): which foot stands, on which tread, with how many knots.
``plan_modes`` turns the modes into ``ModePlan``s: the stance foot's safe foothold
interval (eq. 8) and the swing foot's rows over the risers its step crosses (eqs. 10-13).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from gaitlib.generator.robot import Robot
from gaitlib.generator.spec import GaitSpec
from gaitlib.generator.terrain import Riser


def stance_sequence() -> list[str]:
    return ["left", "right", "left"]


@dataclass
class SwingRow:
    """One riser's slacked complementarity constraint for the swing foot of a mode."""

    riser: Riser
    up: bool
    s_lo: float
    s_hi: float
    s_target: float | None  # slack induction target (K_high term), or None
    liftoff: bool = False  # the riser stepped down right after lift-off
    landing: bool = False  # the riser stepped up right before touchdown


@dataclass
class ModePlan:
    """What a mode needs to know about its terrain."""

    index: int
    stance: str
    swing: str
    knots: int
    tread_z: float
    safe: tuple[float, float]  # foothold interval of the stance foot centre
    z_low: float  # lowest terrain the swing foot can meet (simple lower bound)
    z_apex: float  # higher of the tread under mid-swing (stance) and the landing tread
    x_span: tuple[float, float] | None = None  # the swing foot stays over [lift-off tread start, landing tread end]
    rows: list[SwingRow] = field(default_factory=list)


def plan_modes(spec: GaitSpec, robot: Robot) -> list[ModePlan]:
    """Tread, foothold interval and swing-foot constraint parameters for every mode."""
    foot = robot.foot_geometry["length"]
    terrain = spec.terrain
    terrain.validate_foot(foot)
    lim = spec.limits
    plans = []
    for m, (stance, n) in enumerate(zip(stance_sequence(), spec.knots)):
        swing = "right" if stance == "left" else "left"
        tread = terrain.tread(m)
        before, after = terrain.tread(m - 1), terrain.tread(m + 1)
        lo, hi = tread.safe_interval(foot)
        if hi - lo > 2 * lim.foothold_margin:
            lo, hi = lo + lim.foothold_margin, hi - lim.foothold_margin
        plan = ModePlan(
            index=m,
            stance=stance,
            swing=swing,
            knots=n,
            tread_z=tread.z,
            safe=(lo, hi),
            z_low=min(before.z, tread.z, after.z),
            z_apex=max(tread.z, after.z),  # mid-swing is over the stance tread, heading for the next
        )
        if terrain.risers_around(m):  # stairs: do not overshoot past the treads it moves between
            plan.x_span = (before.x0, after.x1)
        for r in terrain.risers_around(m):
            w = r.width_low
            if r.up:  # eq. 10: rise above d* once past e1 - s0, s0 in [c w, w)
                target = r.x == tread.x1
                if target:
                    plan.rows.append(SwingRow(r, True, lim.slack_c * w, spec.bounds.landing_slack_max * w, lim.slack_c * w,
                                              landing=True))
                else:  # the riser the foot crosses right after lift-off: above d* from edge_lead
                    # before its edge on.  With a lead of 0 the product vanishes at the riser's x
                    # whatever the height, and the toe rode up the riser's face (BENCHMARKS.md).
                    # Rows hold at knots and midpoints from the second knot after lift-off, so
                    # a path between them may still cut the corner: the check then fails the gait.
                    s_hi = lim.slack_c * w
                    plan.rows.append(SwingRow(r, True, min(lim.edge_lead, s_hi), s_hi, None))
            else:  # eqs. 11-13: stay above d* until past b0 + s, then go below
                plan.rows.append(SwingRow(r, False, lim.slack_c * foot / 2, w - foot / 2, None,
                                          liftoff=r.x == tread.x0))
        plans.append(plan)
    return plans
