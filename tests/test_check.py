"""The independent check passes on a solved gait and fails on corrupted ones."""

import copy

import numpy as np
import pytest
from gaitlib.generator.check import TOLERANCES, check, swing_clearance
from gaitlib.generator.restore import evaluate, sample
from gaitlib.generator.terrain import Flat, Piles, Stairs
from gaitlib.library.record import GaitRecord
from gaitlib.library.trajectory import Trajectory


def test_solved_gait_passes(small_flat):
    result, _ = small_flat
    fig = result.check
    assert fig["passed"], fig["failures"]
    assert fig["max_dynamics_residual"] < TOLERANCES["dynamics_residual"]
    assert fig["max_stance_drift_m"] < 1e-3
    assert fig["min_knee_angle_rad"] >= result.spec.limits.knee_min - 0.01  # bound at knots and midpoints; dense may dip
    assert fig["max_swing_height_m"] >= result.spec.limits.apex_clearance - 1e-6


def test_impact_map(small_flat):
    """After each touchdown the new stance foot is at rest and M dv = J^T Lambda holds."""
    result, _ = small_flat
    assert len(result.impact_knot) == 2
    assert result.check["max_impact_velocity"] < 1e-4
    assert result.check["max_impact_residual"] < 1e-4
    for i, k in enumerate(result.impact_knot):
        assert result.virtual[k + 1] and not result.virtual[k]
        np.testing.assert_array_equal(result.q[k], result.q[k + 1])  # q_post = q_pre
        assert np.all(result.impulses[i, :, 1] >= -1e-9)  # unilateral


@pytest.mark.parametrize(
    "corrupt, failure",
    [
        (lambda r: r.u.__setitem__(slice(None), 0.0), "max_dynamics_residual"),
        (lambda r: r.t.__imul__(1.3), "max_dynamics_residual"),
        (lambda r: r.forces.__imul__(0.5), "max_dynamics_residual"),
        (lambda r: r.footholds.__setitem__((1, 0), r.footholds[1, 0] + 0.02), "max_stance_drift_m"),
        (lambda r: r.impulses.__imul__(2.0), "max_impact_residual"),
    ],
)
def test_corrupted_gait_fails(small_flat, corrupt, failure):
    result = copy.deepcopy(small_flat[0])
    corrupt(result)
    fig = check(result)
    assert not fig["passed"]
    assert failure in fig["failures"]


def test_sampling_includes_end_and_rate(small_flat):
    result, samples = small_flat
    assert samples.t[0] == result.t[0] and abs(samples.t[-1] - result.t[-1]) < 1e-9
    s = sample(result, 250.0)
    assert np.allclose(np.diff(s.t)[:-1], 1 / 250.0) and s.rate_hz == 250.0
    with pytest.raises(ValueError, match="rate_hz"):
        sample(result, 0.0)


def test_samples_carry_the_hybrid_structure(small_flat):
    """restore gives a Trajectory with the result's stance and touchdowns; a sample at a
    touchdown instant is post-impact (the virtual knot's velocity)."""
    result, samples = small_flat
    assert isinstance(samples, Trajectory) and isinstance(result, GaitRecord)
    assert samples.stance == result.stance and samples.rate_hz == 100.0 and samples.q_names == result.q_names
    first = [int(np.flatnonzero(result.mode == m)[0]) for m in range(len(result.stance))]
    np.testing.assert_array_equal(samples.touchdowns, result.t[first[1:]])
    at = evaluate(result, result.t[first[1:]])
    assert at.mode.tolist() == [1, 2] and at.rate_hz is None
    np.testing.assert_allclose(at.v, result.v[first[1:]], atol=1e-9)
    assert np.all(result.virtual[first[1:]])


def test_swing_clearance_geometry():
    stairs = Stairs(rise=0.05, run=0.3)
    # Foot straddling the riser at x = 0.15 (top 0.05): sole at 0.04 cuts the corner.
    assert swing_clearance(stairs, np.array([0.2, 0.04]), np.array([0.06, 0.04])) == pytest.approx(-0.01)
    assert swing_clearance(Flat(), np.array([0.1, 0.02]), np.array([-0.04, 0.03])) == pytest.approx(0.02)
    piles = Piles(length=0.25, gap=0.11)
    # Down in a gap the foot is 29 cm above the gap floor but 4.5 cm from the pile's face (x = 0.125);
    # straddling a pile edge, the sole hits its corner.
    assert swing_clearance(piles, np.array([0.18, -0.01]), np.array([0.17, -0.01])) == pytest.approx(0.045)
    # Just past a corner stepped down (x = 0.1, top 0): 8 cm above the tread, 5 mm from the corner
    # (a flat -> stairs transition's heel passed so; the simulation's heel struck it).
    down = Stairs(rise=-0.08, run=0.22)
    heel = np.array([0.11 + 0.003, 0.004])
    assert swing_clearance(down, heel + [0.14, 0.0], heel) == pytest.approx(0.005)
    assert swing_clearance(piles, np.array([0.19, -0.01]), np.array([0.05, -0.01])) == pytest.approx(-0.01)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["flat", "stairs", "stairs_down", "piles"])
def test_paper_experiment_solves_and_passes_check(name):
    from gaitlib.generator.pipeline import solve_gait
    from gaitlib.generator.spec import EXPERIMENTS

    result, _ = solve_gait(EXPERIMENTS[name])
    assert result.status == "solved", result.reason
    assert result.check["passed"]
    assert np.max(np.abs(result.u)) <= 50.0 + 1e-6
    assert result.speed >= 0.5 - 1e-6


def test_stairs_start_from_a_solved_stepping_stone():
    """The default guess of stairs up is the solved level staircase; of stairs down, the solved
    stairs up of the same |rise| (itself from level).  A stepping stone that does not solve
    leaves the kinematic guess, and the record says which was used.  A SNOPT device:
    IPOPT with the exact Hessian starts stairs from the kinematic guess."""
    from gaitlib.generator.solve import solve, stepping_stone
    from gaitlib.generator.spec import EXPERIMENTS

    assert stepping_stone(EXPERIMENTS["stairs"]) is None and EXPERIMENTS["stairs"].solver == "ipopt"
    up, down = (EXPERIMENTS[n].with_(solver="snopt") for n in ("stairs", "stairs_down"))
    assert stepping_stone(up) == up.with_(terrain=Stairs(rise=0.0, run=0.22))
    assert stepping_stone(down) == up
    for name in ("flat", "piles"):
        assert stepping_stone(EXPERIMENTS[name].with_(solver="snopt")) is None
    assert stepping_stone(up.with_(terrain=Stairs(rise=0.0, run=0.22))) is None
    # SNOPT stopped after 3 iterations: neither solves, and the record says so
    res = solve(down.with_(knots=(5, 9, 5), max_iterations=3))
    dg = res.solver["default_guess"]
    assert res.status != "solved" and not dg["used"] and dg["stepping_stone"]["rise"] == 0.03
    assert dg["status"] != "solved" and dg["time_s"] > 0 and res.solver["time_s"] > dg["time_s"]


def test_the_intervals_before_touchdown_keep_the_heel_off_the_corner_stepped_down():
    """``clearance.corner_down_rows``: in the two intervals before the touchdown beyond a riser
    stepped down, a swing point below d* (the corner's top + the margin) must be ``CORNER_LEAD``
    past the slacked edge; a flat -> stairs-down transition swung its heel 4-7 cm through that
    corner, where no row held, and then 3 mm past it (the simulation's heel struck it)."""
    import casadi as ca
    from gaitlib.generator.clearance import CORNER_LEAD, LANDING_FRACTIONS, corner_down_rows
    from gaitlib.generator.modes import plan_modes
    from gaitlib.generator.rows import RowBuilder, _plan_shape, plan_params
    from gaitlib.generator.solve import robot
    from gaitlib.generator.spec import EXPERIMENTS

    r, spec = robot(), EXPERIMENTS["stairs_down"]
    builder = RowBuilder(r, spec)
    plan = plan_modes(spec, r)[0]
    shape = _plan_shape(plan)
    (j,) = [i for i, row in enumerate(plan.rows) if not row.up and not row.liftoff]  # the corner ahead
    q = np.zeros(r.nq)
    q[1] = 0.8
    x_heel, z_heel = np.array(builder.swing_fun[plan.swing](q)).ravel()[2:4]
    zero = np.zeros(r.nq)
    slacks = np.zeros(len(plan.rows))

    def rows(edge_x, dstar, slack=0.0):
        p = plan_params(plan, spec.limits)
        p[5 + 2 * j], p[6 + 2 * j] = edge_x, dstar
        slacks[j] = slack
        out = corner_down_rows(builder, shape, ca.DM(p), q, zero, q, zero, 0.05, ca.DM(slacks), 1.0)
        return np.array([float(v) for v in out]).reshape(len(LANDING_FRACTIONS), 2)[:, 1]  # the heel's

    assert np.all(rows(x_heel + 0.02, z_heel + 0.005) < 0)  # behind the edge, below d*
    # 1 cm past the edge, 5 mm below d*: too close (the lead is 1.5 cm): -(x - e - lead)(z - d*)
    assert rows(x_heel - 0.01, z_heel + 0.005) == pytest.approx(-(0.01 - CORNER_LEAD) * -0.005)
    assert np.all(rows(x_heel - 0.01, z_heel + 0.005) < 0)
    assert np.all(rows(x_heel - 0.02, z_heel + 0.005) > 0)  # 2 cm past it: it may go down
    assert np.all(rows(x_heel - 0.02, z_heel + 0.005, slack=0.01) < 0)  # the slack moves the edge forward
    assert np.all(rows(x_heel + 0.02, z_heel - 0.01) > 0)  # behind it, above d*
    flat = plan_modes(EXPERIMENTS["flat"], r)[0]
    assert corner_down_rows(builder, _plan_shape(flat), ca.DM(plan_params(flat, spec.limits)),
                            q, zero, q, zero, 0.05, ca.DM(np.zeros(len(flat.rows))), 1.0) == []


def test_the_landing_slope_bounds_the_touchdown_approach_on_bounded_footholds(small_flat):
    """``limits.landing_slope``: on piles and treads the landing foot's centre descends at least
    that steeply before each impact (|vx| <= slope * -vz), measured by the check with Drake's
    Jacobians; without the row the same piles gait lands almost twice as flat, so a pile a few mm
    higher than planned catches the foot several times that short (BENCHMARKS.md, session 21).
    Flat ground, where a foothold a few cm off costs nothing, has no such row."""
    from dataclasses import replace

    from gaitlib.generator.pipeline import solve_gait
    from gaitlib.generator.spec import EXPERIMENTS

    flat, _ = small_flat
    slope = flat.spec.limits.landing_slope
    assert slope > 0  # the default
    assert flat.check["max_landing_slope"] > 1.5 * slope  # no row on flat ground
    piles = EXPERIMENTS["piles"].with_(knots=(5, 9, 5))
    res, _ = solve_gait(piles)
    assert res.status == "solved" and res.check["passed"], res.reason
    assert res.check["max_landing_slope"] <= slope + 1e-3
    free, _ = solve_gait(piles.with_(limits=replace(piles.limits, landing_slope=0.0)))
    assert free.status == "solved", free.reason
    assert free.check["max_landing_slope"] > 1.5 * slope
