"""Terrain descriptions: safe footholds, risers, validation with named errors."""

import math
from dataclasses import replace

import numpy as np
import pytest
from gaitlib.generator.modes import plan_modes
from gaitlib.generator.robot import default_robot
from gaitlib.generator.spec import EXPERIMENTS, GaitSpec, SpecError
from gaitlib.generator.terrain import Piles, Stairs, TerrainError, terrain_from_dict


def test_stairs_treads_and_risers():
    s = Stairs(rise=0.03, run=0.22)
    t = s.tread(1)
    assert (t.x0, t.x1, t.z) == pytest.approx((0.11, 0.33, 0.03))
    assert t.safe_interval(0.14) == pytest.approx((0.18, 0.26))
    r0, r1 = s.risers_around(1)
    assert r0.up and r1.up and r0.x == pytest.approx(0.11) and r1.z_top == pytest.approx(0.06)
    down = Stairs(rise=-0.03, run=0.22)
    assert not any(r.up for r in down.risers_around(1))
    assert s.height_at(0.12) == pytest.approx(0.03) and s.height_at(0.1) == pytest.approx(0.0)


def test_level_stairs_have_no_edges():
    """Rise 0: the treads join into level ground; no riser rows, no edges, one support."""
    s = Stairs(rise=0.0, run=0.22)
    assert s.level and s.risers_around(1) == [] and s.edges(-1.0, 1.0) == []
    assert s.support(0) == s.support(3) and s.support(0)[1] - s.support(0)[0] > 100
    plans = plan_modes(GaitSpec(terrain=s), default_robot())
    assert all(not p.rows and p.x_span is None for p in plans)
    assert plans[1].safe == pytest.approx((0.19, 0.25))  # the treads' safe intervals (eq. 8), as on any stairs
    up = Stairs(rise=0.02, run=0.22)
    assert up.support(1) == pytest.approx((0.11, 0.33)) and len(up.edges(-0.2, 0.2)) == 2


def test_piles():
    p = Piles(length=0.25, gap=0.11)
    assert p.pitch == pytest.approx(0.36)
    assert p.height_at(0.0) == 0.0 and p.height_at(0.18) == -p.height
    assert p.tread(2).safe_interval(0.14) == pytest.approx((0.72 - 0.055, 0.72 + 0.055))


@pytest.mark.parametrize(
    "make, words",
    [
        (lambda: Stairs(rise=math.nan, run=0.22), ["stairs.rise", "finite"]),
        (lambda: Stairs(rise=0.3, run=0.22), ["stairs.rise", "[-0.15, 0.15]"]),
        (lambda: Piles(length=0.25, gap=-0.01), ["piles.gap", "[0, 0.5]"]),
        (lambda: Piles(length=0.25, gap=0.1, height=0.0), ["piles.height"]),
        (lambda: terrain_from_dict({"kind": "ramp"}), ["terrain.kind", "flat"]),
        (lambda: terrain_from_dict({"kind": "stairs", "rise": 0.1, "run": 0.2, "width": 1}), ["width", "valid"]),
    ],
)
def test_bad_terrain_named(make, words):
    with pytest.raises(TerrainError) as e:
        make()
    for w in words:
        assert w in str(e.value)


def test_foot_longer_than_pile_rejected():
    with pytest.raises(SpecError, match="piles.length"):
        GaitSpec(terrain=Piles(length=0.12, gap=0.1))


def test_plans_of_the_paper_cases():
    r = default_robot()
    flat = plan_modes(EXPERIMENTS["flat"], r)
    assert [p.stance for p in flat] == ["left", "right", "left"] and all(not p.rows for p in flat)
    stairs = plan_modes(EXPERIMENTS["stairs"], r)
    assert [p.tread_z for p in stairs] == pytest.approx([0.0, 0.03, 0.06])
    assert all(len(p.rows) == 2 for p in stairs)
    target = [row for row in stairs[1].rows if row.s_target is not None]
    assert len(target) == 1 and target[0].s_lo == pytest.approx(0.5 * 0.22)
    # The riser crossed right after lift-off: the toe may not ride up its face (slack >= the lead).
    (liftoff,) = [row for row in stairs[1].rows if row.s_target is None]
    lead = EXPERIMENTS["stairs"].limits.edge_lead
    assert liftoff.s_lo == pytest.approx(lead) and lead > 0
    # a lead longer than the slack's room is cut to it (the bounds never cross)
    tiny = EXPERIMENTS["stairs"].with_(limits=replace(EXPERIMENTS["stairs"].limits, slack_c=0.01))
    (liftoff,) = [row for row in plan_modes(tiny, r)[1].rows if row.s_target is None]
    assert liftoff.s_lo == liftoff.s_hi == pytest.approx(0.01 * 0.22)
    piles = plan_modes(EXPERIMENTS["piles"], r)
    assert all(p.safe[1] - p.safe[0] > 0 for p in piles)


def test_spec_roundtrip_and_errors():
    for s in EXPERIMENTS.values():
        assert GaitSpec.from_dict(s.to_dict()) == s
    with pytest.raises(SpecError, match="unknown spec field"):
        GaitSpec.from_dict({"sped": 1})
    with pytest.raises(SpecError, match=r"limits.knee_min"):
        GaitSpec.from_dict({"limits": {"knee_min": 3}})


def test_level_stairs_are_stated_as_flat_ground():
    """Rise 0: first foothold pinned on tread 0's centre, equal steps, the duration fixed to
    two treads / speed, and no swing-row slacks: the flat program with the treads' stride."""
    from gaitlib.generator.transcription import Dircon

    d = Dircon(GaitSpec(terrain=Stairs(rise=0.0, run=0.22), speed=0.55, duration=(0.6, 1.0)), default_robot())
    assert all(s.size == 0 for s in d.slack)
    pinned = equal = duration = False
    for b in d.prog.GetAllConstraints():
        e, names = b.evaluator(), [v.get_name() for v in b.variables()]
        if names == ["xf(0)"] and e.lower_bound()[0] == e.upper_bound()[0] == 0.0:
            pinned = True
        if len(names) == 3 and all(nm.startswith("xf") for nm in names) and e.num_constraints() == 1:
            equal = equal or np.allclose(np.asarray(e.GetDenseA()).ravel(), [1.0, -2.0, 1.0])
        if all(nm.startswith("h(") for nm in names) and e.num_constraints() == 1 and e.lower_bound()[0] > 0:
            duration = e.lower_bound()[0] == pytest.approx(0.44 / 0.55) == e.upper_bound()[0]
    assert pinned and equal and duration
    assert _stride_bounds(d) == (0.05, 2.0)  # the stride follows from the duration and the speed
    # A speed lower bound, or a duration that cannot hold two treads at this speed: the stride is fixed.
    for spec in (GaitSpec(terrain=Stairs(rise=0.0, run=0.22), speed=0.5, speed_mode="min", duration=(0.6, 1.0)),
                 GaitSpec(terrain=Stairs(rise=0.0, run=0.22), speed=0.5, duration=(1.0, 1.0))):
        assert _stride_bounds(Dircon(spec, default_robot())) == pytest.approx((0.44, 0.44))


def _stride_bounds(d) -> tuple[float, float]:
    for b in d.prog.GetAllConstraints():
        if [v.get_name() for v in b.variables()] == ["stride(0)"] and b.evaluator().num_constraints() == 1:
            e = b.evaluator()
            return (float(e.lower_bound()[0]), float(e.upper_bound()[0]))
    raise AssertionError("no bound on the stride")


def test_joint_bounds_are_shrunk_by_the_position_margin():
    """Knots and midpoints hold the joints position_margin inside the model's limits (the
    restored cubic overshoots a bound held only there); knees stay above knee_min."""
    from gaitlib.generator.transcription import Dircon

    r = default_robot()
    spec = EXPERIMENTS["flat"].with_(knots=(4, 6, 4))
    lim = spec.limits
    d = Dircon(spec, r)
    joints = [n for n in r.q_names[3:]]
    boxes = [b for b in d.prog.bounding_box_constraints() if [v.get_name() for v in b.variables()][1:] ==
             [f"q0({i})" for i in range(3, r.nq)]]
    assert len(boxes) == 1
    lo, hi = boxes[0].evaluator().lower_bound()[1:], boxes[0].evaluator().upper_bound()[1:]
    for j, name in enumerate(joints):
        i = r.q_index(name)
        want_lo = max(r.q_lower[i] + lim.position_margin, lim.knee_min if name.endswith("knee") else -np.inf)
        assert lo[j] == pytest.approx(want_lo) and hi[j] == pytest.approx(r.q_upper[i] - lim.position_margin)
    for name, bad in (("position_margin", -0.01), ("position_margin", 0.2), ("edge_lead", 0.06)):
        with pytest.raises(SpecError, match=rf"limits.{name} = .* outside the valid range"):
            GaitSpec.from_dict({"limits": {name: bad}})
    # the midpoints' box rows carry the same bounds (RowBuilder._interval: v, q joints, pitch)
    interval = next(b for b in d.prog.GetAllConstraints() if b.evaluator().get_description() == "interval0")
    lb, ub = interval.evaluator().lower_bound(), interval.evaluator().upper_bound()
    nj = r.nq - 3
    n_eq = 2 * r.nq
    np.testing.assert_allclose(lb[n_eq + nj: n_eq + 2 * nj], lo)
    np.testing.assert_allclose(ub[n_eq + nj: n_eq + 2 * nj], hi)


def test_the_first_knot_after_lift_off_asks_only_for_the_tread_just_left():
    """Stairs down: the row of the riser crossed right after lift-off asks for d* (tread + edge
    margin) from the second knot after lift-off on; at the first knot and the interval after
    it, for the top of the tread the foot has just left (it leaves at rest: d* one knot later
    meant accelerations of up to 10 g)."""
    from gaitlib.generator.guess import default_guess
    from gaitlib.generator.rows import COMPLEMENTARITY_SCALE
    from gaitlib.generator.transcription import Dircon

    r = default_robot()
    spec = EXPERIMENTS["stairs_down"].with_(knots=(4, 6, 4))
    d = Dircon(spec, r)
    flags = d._swing_interior()
    assert [k for k, f in enumerate(flags) if f[3]] == [d.first[1] + 1, d.first[2] + 1]
    plan = d.plans[1]
    assert [row.liftoff for row in plan.rows] == [True, False]  # the riser at the stance tread's start
    g = default_guess(d)
    k = d.first[1] + 1
    s = np.array([0.05, 0.06])
    z = np.r_[g["q"][k], g["v"][k], g["vd"][k], g["u"][k], g["lam"][k], g["xf"][1], s]
    out = {}
    for lifting in (False, True):
        f, lb, ub, p = d.rows.knot(plan, False, True, False, False, lifting)
        out[lifting] = np.asarray(f(z, p)[0]).ravel()
    diff = out[True] - out[False]
    toe_heel = np.asarray(d.rows.swing_fun["left"](g["q"][k])).ravel()
    e = plan.rows[0].riser.x
    margin = spec.limits.edge_margin_down
    want = sorted(-COMPLEMENTARITY_SCALE * (x - (e + s[0])) * margin for x in toe_heel[[0, 2]])
    changed = np.flatnonzero(np.abs(diff) > 1e-12)
    assert len(changed) == 2 and sorted(diff[changed]) == pytest.approx(want)
    assert all(x < e + s[0] for x in toe_heel[[0, 2]]) and (diff[changed] > 0).all()  # looser, not tighter
    # the program binds the lifting rows there, at the knot and at the interval that starts there
    from gaitlib.generator.guess import set_guess

    x0 = set_guess(d, g)
    c = [k0 for k0, _ in d.intervals].index(k)
    for desc, make in ((f"knot{k}", lambda lift: d.rows.knot(plan, False, True, False, False, lift)),
                       (f"interval{c}", lambda lift: d.rows.interval(plan, True, False, lift))):
        b = next(b for b in d.prog.GetAllConstraints() if b.evaluator().get_description() == desc)
        zb = x0[d.prog.FindDecisionVariableIndices(b.variables())]
        got = d.prog.EvalBinding(b, x0)
        want = {lift: np.asarray(f(zb, p)[0]).ravel() for lift in (False, True) for f, _, _, p in [make(lift)]}
        assert np.allclose(got, want[True]) and not np.allclose(got, want[False]), desc
    # Stairs up: the lift-off riser's row (eq. 10) asks for nothing there; nothing changes.
    up = Dircon(EXPERIMENTS["stairs"].with_(knots=(4, 6, 4)), r)
    assert not any(row.liftoff for p in up.plans for row in p.rows)
    with pytest.raises(SpecError, match=r"limits.edge_margin_down = .* outside the valid range"):
        GaitSpec.from_dict({"limits": {"edge_margin_down": 0.2}})


def test_the_last_knot_before_touchdown_asks_for_the_landing_margin():
    """Stairs up: the row of the riser stepped up onto (eq. 10) asks for d* (tread + edge
    margin) once past e - s; at the last knot before touchdown, for the landing tread +
    ``limits.landing_margin`` (by default the edge margin: the same row; 0: the tread's top,
    no drop of the margin in the last interval)."""
    from gaitlib.generator.guess import default_guess, set_guess
    from gaitlib.generator.rows import COMPLEMENTARITY_SCALE
    from gaitlib.generator.transcription import Dircon

    r = default_robot()
    base = EXPERIMENTS["stairs"].with_(knots=(4, 6, 4))
    lim = base.limits
    assert lim.landing_margin == lim.edge_margin
    spec = base.with_(limits=replace(lim, landing_margin=0.0))
    d = Dircon(spec, r)
    flags = d._swing_interior()
    assert [k for k, f in enumerate(flags) if f[4]] == [d.first[1] - 2, d.first[2] - 2]
    plan = d.plans[1]
    assert [row.landing for row in plan.rows] == [False, True]  # the riser at the stance tread's end
    g = default_guess(d)
    k = d.first[2] - 2
    s = np.array([0.05, 0.12])
    z = np.r_[g["q"][k], g["v"][k], g["vd"][k], g["u"][k], g["lam"][k], g["xf"][1], s]

    def rows(dd, landing):
        f, lb, ub, p = dd.rows.knot(dd.plans[1], False, True, False, False, landing=landing)
        return np.asarray(f(z, p)[0]).ravel()

    diff = rows(d, True) - rows(d, False)
    toe_heel = np.asarray(d.rows.swing_fun["left"](g["q"][k])).ravel()
    e = plan.rows[1].riser.x
    want = sorted(COMPLEMENTARITY_SCALE * (x - e + s[1]) * lim.edge_margin for x in toe_heel[[0, 2]])
    changed = np.flatnonzero(np.abs(diff) > 1e-12)
    assert len(changed) == 2 and sorted(diff[changed]) == pytest.approx(want)
    assert all(x > e - s[1] for x in toe_heel[[0, 2]]) and (diff[changed] > 0).all()  # looser, not tighter
    default = Dircon(base, r)
    assert np.array_equal(rows(default, True), rows(default, False))  # by default the paper's row
    # the program binds the landing rows there
    x0 = set_guess(d, g)
    b = next(b for b in d.prog.GetAllConstraints() if b.evaluator().get_description() == f"knot{k}")
    zb = x0[d.prog.FindDecisionVariableIndices(b.variables())]
    f, _, _, p = d.rows.knot(plan, False, True, False, False, landing=True)
    assert np.allclose(d.prog.EvalBinding(b, x0), np.asarray(f(zb, p)[0]).ravel())
    # Stairs down: no row changes there (their landing rows ask the foot to go below d*).
    down = Dircon(EXPERIMENTS["stairs_down"].with_(knots=(4, 6, 4)), r)
    assert not any(row.landing for p in down.plans for row in p.rows)
    with pytest.raises(SpecError, match=r"limits.landing_margin = .* outside the valid range"):
        GaitSpec.from_dict({"limits": {"landing_margin": -0.01}})
