"""Every constraint and cost of the program against central finite differences."""

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

from generator.guess import default_guess, set_guess
from generator.solve import robot
from generator.spec import EXPERIMENTS
from generator.transcription import Dircon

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
