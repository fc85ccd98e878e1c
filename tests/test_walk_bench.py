"""The walking benchmark's sample and conditions (the robustness benchmark of issue 17)."""

from __future__ import annotations

import pytest
from gaitlib.generator.walk_bench import condition, phase_overrides, sample


def test_sample_is_seeded_and_even_over_regimes():
    gaits = [("lib.h5", f"{r}-{i}", r) for r, n in (("flat", 3), ("piles", 40), ("stairs up", 20)) for i in range(n)]
    a = sample(gaits, 20, seed=1)
    assert a == sample(gaits, 20, seed=1) and a != sample(gaits, 20, seed=2)
    per = {r: sum(g[2] == r for g in a) for r in ("flat", "piles", "stairs up")}
    assert per == {"flat": 3, "piles": 9, "stairs up": 8}  # flat gives all it has, the rest evenly
    assert len(set(a)) == 20
    assert sorted(sample(gaits, 100, seed=1)) == sorted(gaits)  # more than there are: every gait once


def test_conditions_parse_into_perturbations():
    assert condition("nominal", 3) == {"push_n": 0.0, "mass_error": 0.0, "terrain_error_m": 0.0, "seed": 3}
    assert condition("push=-20+mass=0.05", 1) == {"push_n": -20.0, "mass_error": 0.05, "terrain_error_m": 0.0,
                                                  "seed": 1}
    for bad in ("shove=20", "push", "push="):
        with pytest.raises(ValueError, match="must be nominal or one of"):
            condition(bad, 0)


def test_phase_overrides_parse_and_name_what_is_wrong():
    assert phase_overrides(None) == {}
    assert phase_overrides("min_rate=0,max_rate=1.5") == {"min_rate": 0.0, "max_rate": 1.5}
    assert phase_overrides("variable=clock") == {"variable": "clock"}
    with pytest.raises(ValueError, match=r"'speed=1' must be KEY=VALUE with KEY one of \[.*'min_rate'"):
        phase_overrides("speed=1")
    with pytest.raises(ValueError, match=r"'min_rate=fast'.*not a number"):
        phase_overrides("min_rate=fast")
    with pytest.raises(ValueError, match=r"phase.min_rate = -1.0 must be a finite number >= 0"):
        phase_overrides("min_rate=-1")
