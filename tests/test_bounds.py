"""The program's wide boxes live in ``spec.Bounds``: read by the transcription, and at their
defaults invisible in a spec's JSON and key (gait ids, sweep hashes and stored specs of
existing libraries stay valid)."""

import json

import numpy as np
import pytest
from gaitlib.generator.solve import robot
from gaitlib.generator.spec import EXPERIMENTS, Bounds, GaitSpec, SpecError
from gaitlib.generator.transcription import Dircon

# GaitSpec.key() of the paper's cases: libraries are reused by these.  Bounds at their defaults
# leave them as they were before Bounds existed; a new limit changes them (a new row is a new
# program): they were 72fba285b044ea92, e41824eb902aa536, 381b5552504c216f, 89581349a1116f13
# before ``limits.landing_slope`` (session 21).
KEYS = {"flat": "2bd6ee05ca31d526", "stairs": "079b9f54d988a410", "stairs_down": "153e40e460d640e2",
        "piles": "4cd3ec969d32ec4c"}


def test_keys_and_stored_specs_of_default_bounds_are_unchanged():
    assert {n: EXPERIMENTS[n].key() for n in KEYS} == KEYS
    for spec in EXPERIMENTS.values():
        assert "bounds" not in json.loads(spec.to_json())
        assert GaitSpec.from_dict(json.loads(spec.to_json())) == spec


def test_a_changed_bound_is_stored_hashed_and_read_back():
    spec = EXPERIMENTS["flat"].with_(bounds=Bounds(h_max=0.08))
    assert spec.to_dict()["bounds"] == {"h_max": 0.08}
    assert spec.key() != EXPERIMENTS["flat"].key()
    assert GaitSpec.from_dict(spec.to_dict()) == spec


def _box(d: Dircon, var) -> tuple[np.ndarray, np.ndarray]:
    """The bounds of the bounding-box constraint on ``var`` alone (the first that has it)."""
    for b in d.prog.bounding_box_constraints():
        vs = list(b.variables())
        if any(v.EqualTo(var) for v in vs):
            i = next(i for i, v in enumerate(vs) if v.EqualTo(var))
            return b.evaluator().lower_bound()[i], b.evaluator().upper_bound()[i]
    raise KeyError(var)


def test_the_program_reads_its_boxes_from_the_spec():
    b = Bounds(base_z_min=0.4, base_z_max=1.0, base_speed=4.0, acceleration=150.0, velocity_slack=0.04,
               h_min=0.006, h_max=0.09, stride_min=0.1, stride_max=1.5)
    d = Dircon(EXPERIMENTS["flat"].with_(knots=(4, 6, 4), bounds=b), robot())
    assert _box(d, d.q[1, 1]) == (0.4, 1.0)
    assert _box(d, d.v[0, 0]) == (-4.0, 4.0)
    assert _box(d, d.vd[0, 3]) == (-150.0, 150.0)
    assert _box(d, d.gam[0, 0]) == (-0.04, 0.04)
    assert _box(d, d.h[1]) == (0.006, 0.09)
    assert _box(d, d.stride) == (0.1, 1.5)
    default = Dircon(EXPERIMENTS["flat"].with_(knots=(4, 6, 4)), robot())
    assert _box(default, default.h[1]) == (Bounds.h_min, Bounds.h_max)


@pytest.mark.parametrize("bad, words", [
    ({"h_min": 0.0}, ["bounds.h_min", "valid range"]),
    ({"h_min": 0.2}, ["bounds.h_min", "exceeds bounds.h_max"]),
    ({"landing_slack_max": 1.5}, ["bounds.landing_slack_max"]),
    ({"hip": 1.0}, ["unknown bounds", "h_max"]),
])
def test_bad_bounds_name_the_field(bad, words):
    with pytest.raises(SpecError) as e:
        GaitSpec.from_dict({"bounds": bad})
    assert all(w in str(e.value) for w in words), str(e.value)
