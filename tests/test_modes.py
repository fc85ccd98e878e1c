"""The mode sequence as data (issue 18, item 1): the periodic LSP-RSP-LSP gait built from a
``ModeSequence`` is the program the fixed transcription built before it, row for row.

The reference figures were computed at de38365 (main before the mode sequence existed), with
``fingerprint`` below run on the unchanged ``generator.transcription.Dircon`` (the script is this
file's ``fingerprint``; the optimum by ``generator.solve.solve`` from the default guess, IPOPT).
Rows added to the planner since (``limits.landing_slope``) are switched off for the comparison
(``_before``) and counted on their own.
"""

import hashlib
from dataclasses import replace

import numpy as np
import pytest
from gaitlib.generator import rows
from gaitlib.generator.clearance import LANDING_FRACTIONS
from gaitlib.generator.guess import default_guess, set_guess
from gaitlib.generator.modes import FixedStates, Mode, ModeError, ModeSequence, Periodic, periodic_sequence
from gaitlib.generator.solve import robot, solve
from gaitlib.generator.spec import EXPERIMENTS
from gaitlib.generator.terrain import Flat
from gaitlib.generator.transcription import Dircon

# At de38365, knots (4, 6, 4): variables, constraint bindings, rows, costs, a digest of every
# binding's bounds and variable indices (in order), sum |g(x0)| and the cost at the default guess.
SMALL = {
    "flat": (565, 174, 1293, 55, "e68144418c0fe548", 1216.3571177415392, 0.4973787718724461),
    "stairs": (571, 181, 1524, 58, "00c03e7323efa3a4", 1647.2839406760447, 0.7820437481176541),
    "stairs_down": (571, 181, 1468, 55, "bd9650b8c7004460", 1586.9919628443483, 0.7695559175035613),
    "piles": (565, 175, 1294, 55, "6c010acd2a4ce1f1", 1313.0535217285856, 0.5896247620954121),
}
# The paper's knots (10, 20, 10), and the optimum: cost, IPOPT iterations, peak |u| (N m).
FULL = {
    "flat": ((1657, 486, 3841, 159, "b048790af7c214b0", 4098.474246155169, 0.4714866058312066),
             (0.051524171725881945, 46, 9.645429724809654)),
    "stairs": ((1663, 493, 4696, 162, "694968b36db0f865", 5736.703124323914, 0.8853678590147742),
               (0.12284300418263136, 92, 21.246164855171735)),
}


def fingerprint(d: Dircon) -> tuple:
    """(variables, bindings, rows, costs, digest of bounds and indices, sum |g(x0)|, cost(x0))."""
    prog = d.prog
    x0 = set_guess(d, default_guess(d))
    h = hashlib.sha256()
    rows, gsum = 0, 0.0
    for b in prog.GetAllConstraints():
        e = b.evaluator()
        lb, ub = e.lower_bound(), e.upper_bound()
        rows += lb.size
        big = dict(posinf=1e30, neginf=-1e30)
        h.update(np.round(np.r_[np.nan_to_num(lb, **big), np.nan_to_num(ub, **big)], 9).tobytes())
        h.update(np.asarray(prog.FindDecisionVariableIndices(b.variables()), dtype=np.int64).tobytes())
        gsum += float(np.sum(np.abs(prog.EvalBinding(b, x0))))
    cost = sum(float(prog.EvalBinding(b, x0)[0]) for b in prog.GetAllCosts())
    return (prog.num_vars(), len(prog.GetAllConstraints()), rows, len(prog.GetAllCosts()), h.hexdigest()[:16],
            gsum, cost)


def _before(spec):
    """``spec`` without the rows added since de38365: the landing slope (2 rows per touchdown on a
    tread or pile)."""
    return spec.with_(limits=replace(spec.limits, landing_slope=0.0))


@pytest.mark.parametrize("name, touchdowns", [("piles", 2), ("stairs", 2), ("flat", 0)])
def test_the_landing_slope_adds_two_rows_per_touchdown_on_a_bounded_foothold(name, touchdowns):
    spec = EXPERIMENTS[name].with_(knots=(4, 6, 4))
    with_rows, without = fingerprint(Dircon(spec, robot())), fingerprint(Dircon(_before(spec), robot()))
    assert spec.limits.landing_slope > 0
    assert with_rows[:2] == without[:2] and with_rows[3] == without[3]  # same variables, bindings, costs
    assert with_rows[2] == without[2] + 2 * touchdowns  # none on flat ground


def _same(got: tuple, want: tuple) -> None:
    assert got[:5] == want[:5]
    assert got[5:] == pytest.approx(want[5:], rel=1e-9)


@pytest.mark.parametrize("name", sorted(SMALL))
def test_the_periodic_sequence_builds_the_program_of_before(name, monkeypatch):
    spec = _before(EXPERIMENTS[name].with_(knots=(4, 6, 4)))
    if name == "stairs_down":  # de38365's program plus the corner rows added since (clearance.corner_down_rows)
        extra = 2 * 2 * len(LANDING_FRACTIONS) * 2  # 2 modes land beyond a corner: 2 intervals, 7 fractions, toe and heel
        got = fingerprint(Dircon(spec, robot()))
        assert got[:2] == SMALL[name][:2] and got[2] == SMALL[name][2] + extra and got[3] == SMALL[name][3]
        monkeypatch.setattr(rows, "corner_down_rows", lambda *a, **k: [])  # without them: row for row the same
        monkeypatch.setattr(rows, "_FUNCTIONS", {})
    _same(fingerprint(Dircon(spec, robot())), SMALL[name])
    explicit = Dircon(spec, robot(), periodic_sequence(spec))  # the sequence given as data
    _same(fingerprint(explicit), SMALL[name])


@pytest.mark.parametrize("name", sorted(FULL))
def test_the_paper_knots_build_the_program_of_before(name):
    _same(fingerprint(Dircon(_before(EXPERIMENTS[name]), robot())), FULL[name][0])


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(FULL))
def test_the_periodic_sequence_reaches_the_optimum_of_before(name):
    r = solve(_before(EXPERIMENTS[name]))
    cost, iterations, peak = FULL[name][1]
    assert r.status == "solved", r.reason
    assert r.solver["cost"] == pytest.approx(cost, rel=1e-6)
    assert r.solver["iterations"] == iterations
    assert float(np.max(np.abs(r.u))) == pytest.approx(peak, rel=1e-5)


def test_a_sequence_of_five_modes_with_fixed_states():
    """Five alternating modes on five treads: one impact per touchdown, the boundary in boxes."""
    spec = EXPERIMENTS["flat"]
    modes = tuple(Mode(s, i, 4, (0.1, 0.6)) for i, s in enumerate(["left", "right", "left", "right", "left"]))
    q0 = np.zeros(robot().nq)
    seq = ModeSequence(modes, Flat(), FixedStates(q0, q0, q0, q0, tol_q=1e-3, tol_v=1e-2))
    d = Dircon(spec, robot(), seq)
    assert len(d.impacts) == 4 and d.K == 20 and len(d.intervals) == 15
    assert [p.stance for p in d.plans] == ["left", "right", "left", "right", "left"]
    assert not seq.periodic and periodic_sequence(spec).periodic


@pytest.mark.parametrize("modes, words", [
    ((Mode("left", 0, 4),), ["at least 2 modes"]),
    ((Mode("left", 0, 4), Mode("left", 1, 4)), ["modes[1].stance", "alternate"]),
    ((Mode("left", 0, 4), Mode("right", 2, 4)), ["modes[1].tread", "one tread"]),
    ((Mode("left", 0, 2), Mode("right", 1, 4)), ["modes[0].knots", "[3, 100]"]),
    ((Mode("up", 0, 4), Mode("right", 1, 4)), ["modes[0].stance"]),
])
def test_bad_sequences_are_named(modes, words):
    with pytest.raises(ModeError) as e:
        ModeSequence(modes, Flat(), Periodic((1.0, 1.0)))
    assert all(w in str(e.value) for w in words)
