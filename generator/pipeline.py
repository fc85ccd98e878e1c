"""One gait, end to end: solve, restore and sample, check independently, simulate.

A gait counts as solved only when the independent check passes; the closed-loop
simulation, when asked for, adds its figures to the result (``result.simulation``).
"""

from __future__ import annotations

from gaitlib.generator.check import apply_check
from gaitlib.generator.restore import DEFAULT_RATE_HZ, sample
from gaitlib.generator.result import GaitResult
from gaitlib.generator.solve import solve
from gaitlib.generator.spec import GaitSpec
from gaitlib.library.trajectory import Trajectory


def solve_gait(
    spec: GaitSpec, guess: dict | None = None, warm_start: str = "default", rate_hz: float = DEFAULT_RATE_HZ,
    simulate: bool = False, program=None, time_limit_s: float | None = None,
) -> tuple[GaitResult, Trajectory | None]:
    """Solve, sample (a ``Trajectory``, None unless solved), check (and simulate). ``time_limit_s`` bounds the solve
    (``generator.solve.solve``), which raises ``SolveTimeLimit`` past it."""
    result = solve(spec, guess=guess, warm_start=warm_start, program=program, time_limit_s=time_limit_s)
    samples = None
    if result.status == "solved":
        samples = sample(result, rate_hz)
        apply_check(result)
        if simulate and result.status == "solved":
            from gaitlib.generator.simulate import simulate_result

            result.simulation = simulate_result(result, samples).to_dict()
    return result, samples


def gait_provenance(sweep_text: str = "") -> dict:
    """Root attributes for a file this generator writes: versions, git, robot URDF."""
    from gaitlib.library.provenance import provenance
    from gaitlib.models import robot_config

    from gaitlib import __version__

    return provenance(robot_config()["urdf_text"], sweep_text, generator_version=__version__)
