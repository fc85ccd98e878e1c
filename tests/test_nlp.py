"""The CasADi NLP that IPOPT solves (generator.nlp) is the Drake program: same rows, same
bounds, same cost; its exact Hessian against finite differences; its time limit."""

import time

import casadi as ca
import numpy as np
import pytest
from gaitlib.generator.guess import default_guess, set_guess
from gaitlib.generator.nlp import Layout, solve_exact
from gaitlib.generator.solve import robot, solve
from gaitlib.generator.spec import EXPERIMENTS
from gaitlib.generator.transcription import Dircon, SolveTimeLimit

SMALL = {name: EXPERIMENTS[name].with_(knots=(4, 6, 4)) for name in ("flat", "stairs", "stairs_down", "piles")}


@pytest.fixture(scope="module", params=sorted(SMALL))
def program(request):
    d = Dircon(SMALL[request.param], robot())
    x0 = set_guess(d, default_guess(d))
    x = x0 + 1e-2 * np.random.default_rng(1).standard_normal(x0.size)
    return request.param, d, x, Layout(d.prog, d.casadi_rows)


def test_rows_bounds_and_cost_are_the_drake_programs(program):
    name, d, x, lay = program
    y, p, f, g = lay.expressions()
    F = ca.Function("fg", [y, p], [f, g])
    fv, gv = (np.asarray(v).ravel() for v in F(x / lay.scale, lay.p))
    prog = d.prog
    want = [prog.EvalBinding(b, x) for b in prog.generic_constraints()]
    want += [prog.EvalBinding(b, x) for b in list(prog.linear_constraints()) + list(prog.linear_equality_constraints())]
    np.testing.assert_allclose(gv, np.concatenate(want), rtol=1e-10, atol=1e-10, err_msg=name)
    cost = sum(float(prog.EvalBinding(b, x)[0]) for b in prog.GetAllCosts())
    assert float(fv[0]) == pytest.approx(cost, rel=1e-10, abs=1e-12)
    lo = np.concatenate([b.evaluator().lower_bound() for b in prog.generic_constraints()])
    assert np.array_equal(lay.lbg[:lo.size], lo)
    # every variable bound of the program, intersected per variable
    for b in prog.bounding_box_constraints():
        idx = prog.FindDecisionVariableIndices(b.variables())
        assert np.all(lay.lbx[idx] >= b.evaluator().lower_bound())
        assert np.all(lay.ubx[idx] <= b.evaluator().upper_bound())


def test_exact_hessian_matches_finite_differences(program):
    name, d, x, lay = program
    y, p, f, g = lay.expressions()
    lam = ca.SX.sym("lam", g.shape[0])
    L = f + ca.dot(lam, g)
    grad = ca.Function("gradient_l", [y, p, lam], [ca.gradient(L, y)])
    hess = ca.Function("hessian_l", [y, p, lam], [ca.hessian(L, y)[0]])
    rng = np.random.default_rng(2)
    y0, lv = x / lay.scale, rng.standard_normal(g.shape[0])
    H = np.asarray(hess(y0, lay.p, lv))
    eps = 1e-6
    for _ in range(3):
        dy = rng.standard_normal(y0.size)
        fd = (np.asarray(grad(y0 + eps * dy, lay.p, lv)) - np.asarray(grad(y0 - eps * dy, lay.p, lv))).ravel() / (2 * eps)
        scale = max(1.0, np.max(np.abs(fd)))
        np.testing.assert_allclose(H @ dy, fd, atol=1e-5 * scale, err_msg=name)


def test_programs_of_one_structure_share_a_solver_and_keep_their_numbers():
    """Two stairs of other rises and speeds: one structure (one cache key), different
    parameters; each solves to its own gait."""
    a = SMALL["stairs"]
    from gaitlib.generator.terrain import Stairs

    b = a.with_(terrain=Stairs(rise=0.05, run=0.22), speed=0.45, duration=(0.6, 1.2))
    da, db = Dircon(a, robot()), Dircon(b, robot())
    la, lb = Layout(da.prog, da.casadi_rows), Layout(db.prog, db.casadi_rows)
    assert la.key == lb.key and not np.array_equal(la.p, lb.p)
    ra, rb = solve(a), solve(b)
    assert ra.status == rb.status == "solved", (ra.reason, rb.reason)
    assert rb.solver["build_s"] < 1.0  # the solver built for a
    assert rb.stride[1] == pytest.approx(2 * 0.05) and ra.stride[1] == pytest.approx(2 * 0.03)
    assert rb.stride[0] / rb.t[-1] == pytest.approx(0.45, rel=1e-6)


def test_a_deadline_stops_ipopt_inside_the_solve():
    spec = SMALL["stairs"]
    d = Dircon(spec, robot())
    x0 = set_guess(d, default_guess(d))
    solve_exact(d.prog, d.casadi_rows, x0, spec.tolerance, spec.max_iterations)  # built and cached
    t0 = time.perf_counter()
    out = solve_exact(d.prog, d.casadi_rows, x0, spec.tolerance, spec.max_iterations, deadline=t0)
    assert out.timed_out and not out.success and out.iterations <= 1
    assert out.status == "User_Requested_Stop" and time.perf_counter() - t0 < 2.0
    with pytest.raises(SolveTimeLimit, match="time limit of 0.001 s"):
        solve(spec, time_limit_s=1e-3)


def test_a_warm_start_takes_the_neighbours_multipliers_when_the_structure_matches():
    """A speed step on piles from a solved neighbour: with its multipliers IPOPT starts at
    the neighbour's primal-dual point (fewer iterations, the same optimum); a neighbour of
    another structure (flat ground) offers multipliers that do not fit and are ignored."""
    from gaitlib.generator.guess import guess_from_result

    a = SMALL["piles"]
    b = a.with_(speed=0.55)
    ra = solve(a)
    assert ra.status == "solved" and ra.duals is not None and not ra.solver["warm_duals"]
    runs = {}
    for label, duals in (("primal", None), ("duals", ra.duals)):
        d = Dircon(b, robot())
        ra.duals = duals
        runs[label] = solve(b, guess=guess_from_result(d, ra), warm_start="a", program=d)
    assert runs["duals"].solver["warm_duals"] and not runs["primal"].solver["warm_duals"]
    assert runs["duals"].status == runs["primal"].status == "solved"
    assert runs["duals"].solver["iterations"] < runs["primal"].solver["iterations"]
    assert runs["duals"].solver["cost"] == pytest.approx(runs["primal"].solver["cost"], rel=1e-3)
    flat = solve(SMALL["flat"])
    d = Dircon(b, robot())
    g = guess_from_result(d, ra)
    g["duals"] = flat.duals  # another program's multipliers
    assert not solve(b, guess=g, warm_start="flat", program=d).solver["warm_duals"]
