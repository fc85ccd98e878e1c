"""Shared fixtures: one small real solve reused by the check and impact tests."""

import pytest

from generator.pipeline import solve_gait
from generator.spec import EXPERIMENTS


@pytest.fixture(scope="session")
def small_flat():
    """The flat experiment with coarse knots (5+9+5): a real solve of ~10 s."""
    result, samples = solve_gait(EXPERIMENTS["flat"].with_(knots=(5, 9, 5)))
    assert result.status == "solved", result.reason
    return result, samples
