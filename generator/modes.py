"""The mode sequence of a program, and what each mode needs to know about its terrain.

In the style of dairlib's ``DirconMode`` / ``DirconModeSequence``: a ``Mode`` is which foot
stands, on which tread, with how many knots and within which duration bounds; a
``ModeSequence`` is any number of them on one terrain, alternating stance feet (a touchdown
between each two), with its boundary: ``Periodic`` (the end is the start shifted by the
stride: a steady gait) or ``FixedStates`` (a start state and an end state relative to the
last foothold, with tolerances: a transition between two gaits).  ``periodic_sequence(spec)``
is the paper's LSP-RSP-LSP gait of a spec.

``plan_modes`` turns the modes into ``ModePlan``s: the stance foot's safe foothold interval
(eq. 8) and the swing foot's rows over the risers its step crosses (eqs. 10-13).  The swing
foot of a mode on tread ``i`` moves from tread ``i - 1`` to tread ``i + 1``: every step
advances one tread.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from gaitlib.generator.robot import Robot
from gaitlib.generator.spec import GaitSpec
from gaitlib.generator.terrain import Riser, Terrain

SIDES = ("left", "right")


class ModeError(ValueError):
    """A mode sequence is invalid; the message names the field and the valid range."""


@dataclass(frozen=True)
class Mode:
    """One stance phase: ``stance`` foot on tread ``tread`` of the sequence's terrain, ``knots``
    knots (the virtual knot included), its duration within ``duration`` (s; None: only the
    time step bounds and the sequence's rows bound it)."""

    stance: str
    tread: int
    knots: int
    duration: tuple[float, float] | None = None

    @property
    def swing(self) -> str:
        return SIDES[1 - SIDES.index(self.stance)]


@dataclass(frozen=True)
class Periodic:
    """The end is the start shifted by the stride (x) and its rise (z); v and u repeat.
    ``phase`` are the coefficients of a linear row on the mode durations (T0 - T1 + T2 = 0:
    the two half steps make one step); ``duration`` bounds the whole sequence (s)."""

    duration: tuple[float, float]
    phase: tuple[float, ...] | None = None


@dataclass(frozen=True, eq=False)
class FixedStates:
    """The start state (absolute) and the end state: base x and z relative to the last mode's
    foothold, everything else absolute; each within its tolerance (m, rad, m/s, rad/s).
    ``u_start``/``u_end`` (optional) hold the inputs at the ends within ``tol_u`` (N m);
    ``speed`` (optional) bounds the mean speed; ``foothold_end`` (optional) pins the last foothold."""

    q_start: np.ndarray
    v_start: np.ndarray
    q_end: np.ndarray  # base x, z: relative to the last foothold (x, z)
    v_end: np.ndarray
    tol_q: float = 1e-3
    tol_v: float = 1e-2
    u_start: np.ndarray | None = None
    u_end: np.ndarray | None = None
    tol_u: float = 1.0
    speed: tuple[float, float] | None = None  # m/s: bounds of the mean speed (base advance / duration)
    # m: the last foothold's x (within tol_q), when where the end stands on its tread matters: gait B
    # walks on from there on stairs or piles laid out as its own, so it must stand where B stands
    foothold_end: float | None = None


@dataclass(frozen=True)
class ModeSequence:
    """Modes on one terrain, a touchdown between each two, and the boundary."""

    modes: tuple[Mode, ...]
    terrain: Terrain
    boundary: Periodic | FixedStates

    def __post_init__(self) -> None:
        if len(self.modes) < 2:
            raise ModeError(f"a mode sequence needs at least 2 modes, got {len(self.modes)}")
        for i, m in enumerate(self.modes):
            if m.stance not in SIDES:
                raise ModeError(f"modes[{i}].stance = {m.stance!r} must be one of {list(SIDES)}")
            if not 3 <= m.knots <= 100:
                raise ModeError(f"modes[{i}].knots = {m.knots} is outside the valid range [3, 100]")
            if i and m.stance == self.modes[i - 1].stance:
                raise ModeError(f"modes[{i}].stance = {m.stance!r}: stance feet must alternate")
            if i and m.tread != self.modes[i - 1].tread + 1:
                raise ModeError(f"modes[{i}].tread = {m.tread}: each step advances one tread "
                                f"(expected {self.modes[i - 1].tread + 1})")
            if m.duration is not None and not 0 < m.duration[0] <= m.duration[1]:
                raise ModeError(f"modes[{i}].duration = {m.duration}: need 0 < min <= max")
        b = self.boundary
        if isinstance(b, Periodic) and b.phase is not None and len(b.phase) != len(self.modes):
            raise ModeError(f"boundary.phase has {len(b.phase)} coefficients for {len(self.modes)} modes")

    @property
    def periodic(self) -> bool:
        return isinstance(self.boundary, Periodic)

    @property
    def stance(self) -> list[str]:
        return [m.stance for m in self.modes]


def periodic_sequence(spec: GaitSpec) -> ModeSequence:
    """The paper's gait of ``spec``: LSP-RSP-LSP on treads 0, 1, 2 with ``spec.knots``, the two
    half steps as long as the full one (T0 + T2 = T1), the total in ``spec.duration``."""
    modes = tuple(Mode(side, i, n) for i, (side, n) in enumerate(zip(("left", "right", "left"), spec.knots)))
    return ModeSequence(modes, spec.terrain, Periodic(tuple(spec.duration), phase=(1.0, -1.0, 1.0)))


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


def plan_modes(spec: GaitSpec, robot: Robot, sequence: ModeSequence | None = None) -> list[ModePlan]:
    """Tread, foothold interval and swing-foot constraint parameters for every mode of
    ``sequence`` (default: ``periodic_sequence(spec)``); limits and bounds from ``spec``."""
    foot = robot.foot_geometry["length"]
    sequence = sequence if sequence is not None else periodic_sequence(spec)
    terrain = sequence.terrain
    terrain.validate_foot(foot)
    lim = spec.limits
    plans = []
    for m, mode in enumerate(sequence.modes):
        stance, swing, n, i = mode.stance, mode.swing, mode.knots, mode.tread
        tread = terrain.tread(i)
        before, after = terrain.tread(i - 1), terrain.tread(i + 1)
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
        if terrain.risers_around(i):  # stairs: do not overshoot past the treads it moves between
            plan.x_span = (before.x0, after.x1)
        for r in terrain.risers_around(i):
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
