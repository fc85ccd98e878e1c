"""Transitions (issue 18): one program from the state of library gait A to the state of gait B.

A transition of ``steps`` touchdowns (2-4) is a ``ModeSequence`` of ``steps + 1`` modes with
fixed boundary states (``modes.FixedStates``): it starts in A's state at its stride boundary
(mid-stance of the left foot) and ends in B's state at mid-stance of the stance foot of its last
mode (B's start for an even number of steps, B's mid-stride for an odd one), moved to where the
transition ends (B's base relative to its foothold).  Between the two half steps at the ends, the
full steps walk on the terrain that joins A's to B's (``terrain.Joined``, or A's own terrain when
only the speed changes).  The initial guess is A's first half step, full steps blended from A's
to B's (mirrored for a left stance), and B's last half step, each moved onto its foothold.

``solve_transition`` solves it and runs the independent check against the joined terrain.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gaitlib.generator.families import FAMILIES
from gaitlib.generator.modes import FixedStates, Mode, ModeSequence
from gaitlib.generator.rows import IMPULSE_SCALE, N_ROWS
from gaitlib.generator.spec import GaitSpec
from gaitlib.generator.terrain import Flat, Joined, Piles, Stairs, Terrain, nearest_tread, terrain_from_dict
from gaitlib.library import points
from gaitlib.library.piecewise import PiecewiseTrajectory

STEPS_RANGE = (2, 4)
DURATION_SLACK = (0.7, 1.4)  # a mode's duration bounds: these factors of the shorter / longer of A's and B's
BOUNDARY_TOL = {"q": 1e-3, "v": 1e-2}  # m or rad, m/s or rad/s: how far the ends may be from A's and B's states
ENTRY_STEP = 0.5  # flat -> stairs or piles: the first tread starts this fraction of A's step ahead of foothold 0


class TransitionError(ValueError):
    """Bad transition input (unknown family or axis, a value off the grid, steps out of range, a
    pair that cannot join); the message names the option and the valid values."""


@dataclass(frozen=True)
class Point:
    """A grid point of a family: ``family`` and its values by axis name (every axis given)."""

    family: str
    grid: dict[str, float]

    def gait_id(self) -> str:
        return FAMILIES[self.family].gait_id(self.grid)

    def label(self) -> str:
        return f"{self.family}:" + ",".join(f"{k}={v:g}" for k, v in self.grid.items())


def parse_point(text: str, option: str) -> Point:
    """``FAMILY:AXIS=V[,AXIS=V...]`` -> a ``Point`` (every axis of the family, in range): the
    syntax of ``library.points``, against the family registry."""
    ranges = {f.name: [(a.name, *a.range) for a in f.axes] for f in FAMILIES.values()}
    try:
        name, grid = points.parse_point(text, ranges)
    except points.PointError as e:
        raise TransitionError(f"{option} {text!r}: {e}") from None
    return Point(name, grid)


def point_spec(p: Point) -> GaitSpec:
    """The gait spec of a grid point, as a sweep states it (terrain, speed mode, duration rule)."""
    fam = FAMILIES[p.family]
    duration = fam.duration(p.grid)
    return GaitSpec(terrain=fam.terrain_at(p.grid), speed=p.grid["speed"], speed_mode=fam.speed_mode,
                    **({} if duration is None else {"duration": duration}))


def library_gait(lib, p: Point, option: str):
    """The solved gait of ``p`` in library ``lib``; TransitionError naming the grid when ``p`` is not on it."""
    if p.family not in lib.families():
        raise TransitionError(f"{option} {p.label()}: the library has no family {p.family!r}; valid: {lib.families()}")
    axes = {a.name: a for a in lib.axes(p.family)}
    for k, v in p.grid.items():
        a = axes.get(k)
        if a is None or a.index_of(v) is None:
            values = [] if a is None else [float(x) for x in a.values]
            raise TransitionError(f"{option} {p.label()}: {k} = {v:g} is not on the library's grid; valid: {values}")
    index = tuple(axes[k].index_of(v) for k, v in p.grid.items())
    info = lib.at(p.family, index)
    if info is None or info.status != "solved":
        why = "no gait" if info is None else f"{info.gait_id} is {info.status} ({info.reason})"
        raise TransitionError(f"{option} {p.label()}: the library has no solved gait there: {why}")
    return lib.get(info.gait_id)


# --------------------------------------------------------------------------- the joined terrain
def join_terrain(ta: Terrain, tb: Terrain, steps: int, step_a: float) -> Terrain:
    """The terrain a transition of ``steps`` walks on, its mode ``i`` on tread ``i``: A's own
    when A and B walk the same terrain; flat, then B's stairs or piles from the second tread
    (mode 1 on the first stair or pile); A's stairs or piles, then flat from the last tread.
    ``step_a``: A's step length, which sets where the stairs or piles start."""
    if ta == tb:
        return ta
    if isinstance(ta, Flat) and isinstance(tb, (Stairs, Piles)):
        # tread 1 of the transition is B's tread 1 - steps; its centre one entry step ahead of foothold 0
        k = 1 - steps
        t1 = tb.tread(k)
        z0 = t1.z - (tb.rise if isinstance(tb, Stairs) else 0.0)
        return Joined(ta, tb, join=1, offset=steps, dx=float(ENTRY_STEP * step_a - t1.x0), dz=float(-z0))
    if isinstance(ta, (Stairs, Piles)) and isinstance(tb, Flat):
        t_last = ta.tread(steps - 1)
        z = t_last.z + (ta.rise if isinstance(ta, Stairs) else 0.0)
        return Joined(ta, tb, join=steps, offset=steps, dx=0.0, dz=float(z))
    raise TransitionError(f"a {ta.kind} gait and a {tb.kind} gait cannot be joined: transitions join two gaits "
                          "of one terrain (a speed change), flat and stairs, or flat and piles "
                          f"(got {ta.to_dict()} -> {tb.to_dict()})")


# --------------------------------------------------------------------------- states and guesses
def _mode_knots(g, m: int) -> np.ndarray:
    return np.flatnonzero(np.asarray(g.mode) == m)


def _mirror_points(a: np.ndarray) -> np.ndarray:
    """Per-point arrays (..., 4, 2): left (toe, heel) <-> right (toe, heel)."""
    return np.asarray(a)[..., [2, 3, 0, 1], :]


@dataclass
class Piece:
    """A stretch of a source gait on n knots: the guess of one transition mode before it is moved."""

    q: np.ndarray
    v: np.ndarray
    vd: np.ndarray
    u: np.ndarray
    forces: np.ndarray
    duration: float
    foothold: np.ndarray  # (x, z) of the stance foot
    step: float  # m: from the foothold before (the other foot's) to this one
    impulse: np.ndarray | None  # (4, 2) of the touchdown that opens it

    def blend(self, other: Piece, w: float) -> Piece:
        mix = lambda a, b: (1 - w) * a + w * b  # noqa: E731
        imp = None if self.impulse is None or other.impulse is None else mix(self.impulse, other.impulse)
        return Piece(mix(self.q, other.q), mix(self.v, other.v), mix(self.vd, other.vd), mix(self.u, other.u),
                     mix(self.forces, other.forces), mix(self.duration, other.duration),
                     mix(self.foothold, other.foothold), mix(self.step, other.step), imp)


def piece(g, m: int, n: int, robot, span: tuple[float, float] | None = None, mirror: bool = False) -> Piece:
    """Mode ``m`` of gait ``g`` (or the part ``span`` of it, s) at ``n`` evenly spaced times,
    linearly between its knots; ``mirror`` swaps the legs (a right stance step as a left one)."""
    idx = _mode_knots(g, m)
    t = np.asarray(g.t)[idx]
    t0, t1 = span if span is not None else (t[0], t[-1])
    ts = np.linspace(t0, t1, n)

    def at(a):
        a = np.asarray(a)[idx]
        flat = a.reshape(len(idx), -1)
        return np.column_stack([np.interp(ts, t, flat[:, j]) for j in range(flat.shape[1])]).reshape((n,) + a.shape[1:])

    q, v, vd, u, f = (at(a) for a in (g.q, g.v, g.vdot, g.u, g.forces))
    i_imp = list(np.asarray(g.impact_knot)).index(idx[0] - 1) if m > 0 else None
    imp = None if i_imp is None else np.asarray(g.impulses)[i_imp]
    fhs = np.asarray(g.footholds, dtype=float)
    fh, step = fhs[m], float(fhs[m, 0] - fhs[m - 1, 0]) if m > 0 else 0.0
    if mirror:
        q, v, vd = robot.mirror_q(q), robot.mirror_q(v), robot.mirror_q(vd)
        mirror_u = [robot.u_names.index(robot.cfg["mirror"].get(n_, _inverse(robot, n_))) for n_ in robot.u_names]
        u, f = u[:, mirror_u], _mirror_points(f)
        imp = None if imp is None else _mirror_points(imp)
    return Piece(q, v, vd, u, f, float(t1 - t0), fh, step, imp)


def _inverse(robot, name: str) -> str:
    for a, b in robot.cfg["mirror"].items():
        if b == name:
            return a
    return name


def end_state(b, odd: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """B's state where a transition hands over (q, v, u, foothold (x, z), B's time there): its start
    (mid-stance of its mode 0), or for an odd number of steps the middle of its mode 1."""
    if not odd:
        return (np.asarray(b.q)[0], np.asarray(b.v)[0], np.asarray(b.u)[0], np.asarray(b.footholds)[0], 0.0)
    idx = _mode_knots(b, 1)
    t = np.asarray(b.t)[idx]
    tm = 0.5 * (t[0] + t[-1])
    s = PiecewiseTrajectory.from_record(b).sample(np.array([tm]))
    return s.q[0], s.v[0], s.u[0], np.asarray(b.footholds)[1], float(tm)


def end_foothold(tb: Terrain, x_b: float, terrain: Terrain, steps: int) -> float | None:
    """Where the transition's last foothold must stand (x on its tread ``steps`` of ``terrain``) for
    B to walk on from it: as far from its tread's centre as B's foothold ``x_b`` is from its own
    on B's terrain ``tb`` (B's later treads lie where B's own do).  None on flat ground, where B
    may start anywhere."""
    if tb.period() is None:
        return None
    own = tb.tread(nearest_tread(tb, x_b))
    last = terrain.tread(steps)
    return 0.5 * (last.x0 + last.x1) + (x_b - 0.5 * (own.x0 + own.x1))


def _rows(points: np.ndarray, side: str, scale: float) -> np.ndarray:
    """Per-point (tangential, normal) of one foot -> the stance rows (t, n_toe, n_heel) / scale."""
    i = 0 if side == "left" else 2
    return np.array([points[i, 0] + points[i + 1, 0], points[i, 1], points[i + 1, 1]]) / scale


def _speeds(a, b) -> tuple[float, float]:
    """The mean speed of a transition lies between A's and B's (it does not dawdle to save effort)."""
    va, vb = (float(g.stride[0]) / float(np.asarray(g.t)[-1] - np.asarray(g.t)[0]) for g in (a, b))
    return (min(va, vb), max(va, vb))


def _knots(g, m: int) -> int:
    return len(_mode_knots(g, m))


@dataclass
class Plan:
    """A transition's mode sequence and the pieces its guess is made of."""

    sequence: ModeSequence
    pieces: list[Piece]
    end_time_b: float  # B's time at the end state (0 or its mid-stride)


def plan_transition(a, b, steps: int, terrain: Terrain, robot) -> Plan:
    """Modes (half step, full steps, half step), their duration bounds and the boundary states."""
    odd = steps % 2 == 1
    n_half_a, n_full = _knots(a, 0), _knots(a, 1)
    first = piece(a, 0, n_half_a, robot)
    full_a, full_b = piece(a, 1, n_full, robot), piece(b, 1, n_full, robot)
    fulls = []
    for i in range(1, steps):
        mirror = i % 2 == 0  # modes alternate right, left, right...: a left stance is A's (B's) right step mirrored
        pa = piece(a, 1, n_full, robot, mirror=mirror) if mirror else full_a
        pb = piece(b, 1, n_full, robot, mirror=mirror) if mirror else full_b
        fulls.append(pa.blend(pb, i / steps))
    q_end, v_end, u_end, fh_end, t_end_b = end_state(b, odd)
    if odd:  # the last half step: B's mode 1 from its touchdown to its middle
        idx = _mode_knots(b, 1)
        last = piece(b, 1, max(3, (n_full + 1) // 2), robot, span=(float(np.asarray(b.t)[idx[0]]), t_end_b))
    else:
        last = piece(b, 2, _knots(b, 2), robot)
    pieces = [first, *fulls, last]
    lo, hi = DURATION_SLACK
    half_a, half_b = first.duration, last.duration
    modes = []
    for i, p in enumerate(pieces):
        ref = (half_a, half_b) if i in (0, steps) else (full_a.duration, full_b.duration)
        side = "left" if i % 2 == 0 else "right"
        modes.append(Mode(side, i, len(p.q), (lo * min(ref), hi * max(ref))))
    q_rel = np.array(q_end, dtype=float)
    q_rel[0] -= fh_end[0]
    q_rel[1] -= fh_end[1]
    boundary = FixedStates(np.asarray(a.q)[0], np.asarray(a.v)[0], q_rel, np.array(v_end, dtype=float),
                           tol_q=BOUNDARY_TOL["q"], tol_v=BOUNDARY_TOL["v"], speed=_speeds(a, b),
                           foothold_end=end_foothold(terrain_of(b), float(fh_end[0]), terrain, steps))
    return Plan(ModeSequence(tuple(modes), terrain, boundary), pieces, t_end_b)


def transition_guess(d, plan: Plan) -> dict[str, np.ndarray]:
    """Every variable group of the transition's program ``d`` from the plan's pieces, each piece
    moved so its stance foot stands on the footholds of the guess (steps blended from A's to B's,
    kept in their safe treads)."""
    r = d.robot
    xf = [float(plan.pieces[0].foothold[0])]
    for p, mode_plan in zip(plan.pieces[1:], d.plans[1:]):
        xf.append(float(np.clip(xf[-1] + p.step, *mode_plan.safe)))
    if plan.sequence.boundary.foothold_end is not None:
        xf[-1] = plan.sequence.boundary.foothold_end
    q, v, vd, u, lam, h, Lam = [], [], [], [], [], [], []
    for i, (p, plan_i) in enumerate(zip(plan.pieces, d.plans)):
        qi = p.q.copy()
        qi[:, 0] += xf[i] - p.foothold[0]
        qi[:, 1] += plan_i.tread_z - p.foothold[1]
        q.append(qi)
        v.append(p.v)
        vd.append(p.vd)
        u.append(p.u)
        lam.extend(_rows(f, plan_i.stance, r.mg) for f in p.forces)
        h.append(p.duration / (len(p.q) - 1))
        if i > 0:
            imp = p.impulse if p.impulse is not None else np.zeros((4, 2))
            Lam.append(_rows(imp, plan_i.stance, r.mg * IMPULSE_SCALE))
    q, v, vd, u = (np.concatenate(x) for x in (q, v, vd, u))
    q[0] = d.sequence.boundary.q_start  # exactly A's state (the pieces interpolate between knots)
    v[0] = d.sequence.boundary.v_start
    lam = np.asarray(lam)
    lam_c = np.array([(lam[k0] + lam[k1]) / 2 for k0, k1 in d.intervals])
    slack = [np.array([row.s_target if row.s_target is not None else 0.5 * (row.s_lo + row.s_hi) for row in p.rows])
             for p in d.plans]
    return dict(q=q, v=v, vd=vd, u=u, lam=lam, lam_c=lam_c, gam=np.zeros((len(d.intervals), N_ROWS)),
                h=np.array(h), xf=np.array(xf), Lam=np.array(Lam).reshape(-1, N_ROWS),
                stride=np.array([q[-1, 0] - q[0, 0]]), slack=slack)


# --------------------------------------------------------------------------- the transition's spec
@dataclass(frozen=True)
class TransitionSpec:
    """What a transition solves (stored as its gait's spec: re-solvable from itself)."""

    source: Point
    target: Point
    steps: int
    terrain: Terrain
    spec_a: dict = field(compare=False)
    spec_b: dict = field(compare=False)
    modes: tuple[Mode, ...] = ()
    time_b: float = 0.0  # s: B's time at the transition's end state (0, or B's mid-stride)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "transition", "steps": self.steps, "terrain": self.terrain.to_dict(),
                "from": {"family": self.source.family, "grid": self.source.grid, "spec": self.spec_a},
                "to": {"family": self.target.family, "grid": self.target.grid, "spec": self.spec_b,
                       "time_s": self.time_b},
                "modes": [{"stance": m.stance, "tread": m.tread, "knots": m.knots, "duration": list(m.duration or ())}
                          for m in self.modes],
                "boundary_tolerance": dict(BOUNDARY_TOL)}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    def key(self) -> str:
        return hashlib.sha256(self.to_json().encode()).hexdigest()[:16]

    def gait_id(self) -> str:
        return transition_id(self.source.gait_id(), self.target.gait_id(), self.steps)


def transition_id(source_id: str, target_id: str, steps: int) -> str:
    """The gait id of the transition from gait ``source_id`` to ``target_id`` in ``steps`` touchdowns."""
    return f"transition-{source_id}-to-{target_id}-steps{steps}"


def terrain_of(g) -> Terrain:
    spec = g.spec
    return spec.terrain if isinstance(spec, GaitSpec) else terrain_from_dict(spec["terrain"])


def spec_dict(g) -> dict:
    return g.spec.to_dict() if isinstance(g.spec, GaitSpec) else dict(g.spec)


def solve_transition(a, b, source: Point, target: Point, steps: int, time_limit_s: float | None = 600.0):
    """Solve the transition from gait ``a`` (at ``source``) to ``b`` (at ``target``) over ``steps``
    touchdowns and check it against the joined terrain: (GaitResult with a ``TransitionSpec``, Plan)."""
    from gaitlib.generator.check import apply_check
    from gaitlib.generator.robot import default_robot
    from gaitlib.generator.solve import solve
    from gaitlib.generator.transcription import Dircon

    if not STEPS_RANGE[0] <= steps <= STEPS_RANGE[1]:
        raise TransitionError(f"--steps {steps} is outside the valid range [{STEPS_RANGE[0]}, {STEPS_RANGE[1]}]")
    robot = default_robot()
    step_a = float(np.asarray(a.footholds)[1, 0] - np.asarray(a.footholds)[0, 0])
    terrain = join_terrain(terrain_of(a), terrain_of(b), steps, step_a)
    plan = plan_transition(a, b, steps, terrain, robot)
    base = GaitSpec.from_dict(spec_dict(b))
    d = Dircon(base, robot, plan.sequence)
    g = transition_guess(d, plan)
    t0 = time.perf_counter()
    result = solve(base, guess=g, warm_start="transition: A, blended steps, B", program=d, time_limit_s=time_limit_s)
    result.solver["wall_s"] = time.perf_counter() - t0
    if result.status == "solved":
        apply_check(result, terrain)
    tspec = TransitionSpec(source, target, steps, terrain, spec_dict(a), spec_dict(b), plan.sequence.modes,
                           plan.end_time_b)
    result.spec = tspec
    return result, plan

