"""Every constraint and cost of the program against central finite differences."""

import numpy as np
import pytest
from gaitlib.generator.guess import default_guess, set_guess
from gaitlib.generator.solve import robot
from gaitlib.generator.spec import EXPERIMENTS
from gaitlib.generator.transcription import Dircon
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

SPECS = {name: spec.with_(knots=(4, 6, 4)) for name, spec in EXPERIMENTS.items()}


def _bindings(d: Dircon):
    """One binding per distinct evaluator shape/description kind, plus all costs."""
    seen = {}
    for b in d.prog.GetAllConstraints() + d.prog.GetAllCosts():
        e = b.evaluator()
        kind = (type(e).__name__, e.get_description().rstrip("0123456789"), e.num_outputs(), b.variables().size)
        seen.setdefault(kind, b)
    return seen


CASES = []
for _name, _spec in SPECS.items():
    CASES.append(_name)


@pytest.fixture(scope="module", params=CASES)
def program(request):
    d = Dircon(SPECS[request.param], robot())
    x0 = set_guess(d, default_guess(d))
    rng = np.random.default_rng(0)
    return request.param, d, x0 + 1e-2 * rng.standard_normal(x0.size)


def test_every_binding_matches_finite_differences(program):
    name, d, x = program
    checked = 0
    for kind, b in _bindings(d).items():
        e = b.evaluator()
        idx = d.prog.FindDecisionVariableIndices(b.variables())
        z = x[idx]
        J = ExtractGradient(e.Eval(InitializeAutoDiff(z)))
        eps = 1e-6
        Jfd = np.zeros_like(J)
        for i in range(z.size):
            zp, zm = z.copy(), z.copy()
            zp[i] += eps
            zm[i] -= eps
            Jfd[:, i] = (e.Eval(zp) - e.Eval(zm)) / (2 * eps)
        scale = max(1.0, np.max(np.abs(Jfd)))
        np.testing.assert_allclose(J, Jfd, atol=1e-5 * scale, err_msg=f"{name}: {kind}")
        checked += 1
    assert checked >= 8


def test_cached_row_functions_take_each_programs_terrain():
    """Row functions are shared between programs of the same shape; each binding carries its
    own mode's numbers, so a program built from the cache evaluates as one built afresh."""
    import gaitlib.generator.rows as tr
    from gaitlib.generator.terrain import Stairs

    a = EXPERIMENTS["stairs"].with_(knots=(4, 6, 4))
    b = a.with_(terrain=Stairs(rise=0.05, run=0.25))
    Dircon(a, robot())  # fills the cache with the shapes b needs
    n_cached = len(tr._FUNCTIONS)
    from_cache = Dircon(b, robot())
    assert len(tr._FUNCTIONS) == n_cached  # nothing new was built
    saved = dict(tr._FUNCTIONS)
    tr._FUNCTIONS.clear()
    try:
        fresh = Dircon(b, robot())
    finally:
        tr._FUNCTIONS.update(saved)
    x = set_guess(fresh, default_guess(fresh))
    for b1, b2 in zip(from_cache.prog.GetAllConstraints(), fresh.prog.GetAllConstraints()):
        assert b1.evaluator().get_description() == b2.evaluator().get_description()
        np.testing.assert_allclose(from_cache.prog.EvalBinding(b1, x), fresh.prog.EvalBinding(b2, x), rtol=0, atol=1e-12)
