"""Cost outliers (``generator.build.outliers``): a gait stuck in a costlier optimum than its
neighbours is found against the line through them (never across a continuation regime), solved
again warm from them, and replaced only by a cheaper gait that walks; the build records it."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from types import SimpleNamespace

import pytest
from gaitlib.generator.build import SweepError, build, parse_sweep
from gaitlib.generator.build.outliers import OUTLIERS_FILE, better, find


def _rec(cost, status="solved", walked=True):
    return SimpleNamespace(status=status, reason="" if status == "solved" else "scripted", warm_start="default",
                           solver={"cost": cost}, simulation={"success": walked, "failure_reason": "" if walked else
                                                              "a foot overhangs a tread"})


STAIRS = "[families.stairs]\nrise = [-0.02, 0.0, 0.02, 0.04, 0.06]\nrun = 0.22\nspeed = [0.4, 0.5, 0.6]\n"


def test_an_outlier_lies_above_the_line_through_its_neighbours_of_its_regime():
    sw = parse_sweep(STAIRS)
    pts = sw.points()
    cost = {p.gait_id: 1.0 + 2.0 * p.grid_dict()["rise"] + p.grid_dict()["speed"] for p in pts}  # planar: no outlier
    recs = {g: _rec(c) for g, c in cost.items()}
    assert find(sw, pts, recs, 0.1) == []
    # +4 cm at 0.5 m/s in a costlier optimum: 2.0 where its neighbours' lines give 1.58
    recs["stairs-rise+0.040-speed0.500"] = _rec(2.0)
    (o,) = find(sw, pts, recs, 0.1)
    assert o.gait_id == "stairs-rise+0.040-speed0.500" and o.axis == "rise"  # both lines give 1.58: the first axis
    assert o.neighbours == ("stairs-rise+0.020-speed0.500", "stairs-rise+0.060-speed0.500")  # cheaper first
    assert o.excess == pytest.approx(2.0 / 1.58 - 1.0)
    assert "27 % above the line" in o.why()
    assert find(sw, pts, recs, 0.3) == []  # within the tolerance
    assert find(sw, pts, recs, 0.1, tried={o.gait_id}) == []  # tried already
    # the level gait is another regime: +2 cm has no line along rise (level and +4 cm), only along speed
    recs = {g: _rec(c) for g, c in cost.items()}
    recs["stairs-rise+0.000-speed0.500"] = _rec(0.1)  # the level gait far cheaper: not a neighbour of +2 cm
    recs["stairs-rise+0.020-speed0.500"] = _rec(1.8)  # 1.54 on its speed line: 17 % above it
    (o,) = find(sw, pts, recs, 0.1)
    assert o.gait_id == "stairs-rise+0.020-speed0.500" and o.axis == "speed"
    # a gait replaced by a cheaper one: its neighbours (in its regime) are solved again from it, once
    recs["stairs-rise+0.020-speed0.500"] = _rec(1.2)
    spread = find(sw, pts, recs, 0.1, {}, {"stairs-rise+0.020-speed0.500": (1.8, 1.2)})
    assert [(x.gait_id, x.neighbours, x.axis) for x in spread] == [
        ("stairs-rise+0.020-speed0.400", ("stairs-rise+0.020-speed0.500",), "speed"),
        ("stairs-rise+0.020-speed0.600", ("stairs-rise+0.020-speed0.500",), "speed"),
        ("stairs-rise+0.040-speed0.500", ("stairs-rise+0.020-speed0.500",), "rise")]  # not the level gait
    assert "was replaced by a cheaper gait (cost 1.8 -> 1.2)" in spread[0].why()
    tried = {"stairs-rise+0.020-speed0.400": {"from": ["stairs-rise+0.020-speed0.500"]}}
    assert len(find(sw, pts, recs, 0.1, tried, {"stairs-rise+0.020-speed0.500": (1.8, 1.2)})) == 2
    recs["stairs-rise+0.020-speed0.500"] = _rec(1.8)
    # an unsolved neighbour (or one without a cost) gives no line
    recs["stairs-rise+0.020-speed0.600"] = _rec(None, status="failed")
    assert find(sw, pts, recs, 0.1) == []


def test_a_gait_that_fell_is_solved_again_from_its_neighbours_that_walked():
    sw = parse_sweep(STAIRS)
    pts = sw.points()
    recs = {p.gait_id: _rec(1.0 + p.grid_dict()["speed"]) for p in pts}
    recs["stairs-rise+0.040-speed0.500"] = _rec(1.5, walked=False)  # on its lines, but it fell
    recs["stairs-rise+0.040-speed0.400"] = _rec(1.4, walked=False)  # a neighbour that fell is no warm start
    slow, o = find(sw, pts, recs, 0.1)  # both fell: worst first, then by id
    assert o.gait_id == "stairs-rise+0.040-speed0.500" and o.line is None and o.excess == float("inf")
    assert o.neighbours == ("stairs-rise+0.020-speed0.500", "stairs-rise+0.060-speed0.500")  # cheapest that walked
    assert "it fell (a foot overhangs a tread)" in o.why()
    assert slow.gait_id == "stairs-rise+0.040-speed0.400"
    assert slow.neighbours == ("stairs-rise+0.020-speed0.400", "stairs-rise+0.060-speed0.400")  # not 0.5: it fell
    assert [x.gait_id for x in find(sw, pts, recs, 0.1, tried={o.gait_id})] == [slow.gait_id]
    # a fallen gait is replaced by any re-solve that walks, whatever its cost
    assert better(_rec(1.0, walked=False), _rec(3.0)) == (True, "")
    assert not better(_rec(1.0, walked=False), _rec(0.5, walked=False))[0]


def test_a_resolve_replaces_only_a_cheaper_gait_that_walked():
    old = _rec(2.0)
    assert better(old, _rec(1.5)) == (True, "")
    keep, why = better(old, _rec(1.99))
    assert not keep and "not less than" in why
    keep, why = better(old, _rec(1.0, walked=False))
    assert not keep and "did not walk: a foot overhangs a tread" in why
    keep, why = better(old, _rec(None, status="infeasible"))
    assert not keep and why.startswith("the re-solve is infeasible")


def test_outlier_tolerance_is_validated():
    for bad in ("-0.1", "11", "true", "'some'"):
        with pytest.raises(SweepError, match=r"outlier_tolerance: .* must be a number in \[0, 10\]"):
            parse_sweep(f"outlier_tolerance = {bad}\n[families.flat]\nspeed = [0.5]\n")
    assert parse_sweep("[families.flat]\nspeed = [0.5]\n").outlier_tolerance == 0.1
    assert parse_sweep("outlier_tolerance = 0\n[families.flat]\nspeed = [0.5]\n").outlier_tolerance == 0.0


# ------------------------------------------------------------------ a build
FLAT = "certify = false\nwalk_retry = false\n[families.flat]\nspeed = [0.4, 0.45, 0.5, 0.55, 0.6]\n"
# the cost of each solve of a speed, in the order they run: 0.55 lands in a costlier optimum first, and
# 0.45 too, but its re-solve finds nothing cheaper; 0.5 and 0.6, solved again from the new 0.55,
# find nothing cheaper either
SCRIPT = {0.4: [0.8], 0.45: [1.6, 1.6], 0.5: [1.0, 1.05], 0.55: [2.0, 1.1], 0.6: [1.2, 1.3]}


class CostScript:
    """Every solve returns a copy of a real solved gait (so it can be stored) with the point's spec and
    the next cost of ``SCRIPT`` for its speed (solves counted in files under ``marks``); walks."""

    def __init__(self, gait, marks: str) -> None:
        self.gait, self.marks = gait, marks

    def _solve(self, spec, warm_start):
        res, samples = self.gait
        n = len(list(Path(self.marks).glob(f"{spec.speed:.3f}.*")))
        Path(self.marks, f"{spec.speed:.3f}.{n}").touch()
        out = copy.copy(res)
        out.spec, out.warm_start = spec, warm_start
        out.solver = {**res.solver, "cost": SCRIPT[round(spec.speed, 3)][n]}
        return out, samples

    def cold(self, spec, *, rate_hz, time_limit_s):
        return self._solve(spec, "default")

    def warm(self, spec, neighbour_id, neighbour, *, predict, rate_hz, time_limit_s):
        return self._solve(spec, neighbour_id)

    def simulate(self, result, samples, *, strides):
        result.simulation = {"success": True, "failure_reason": ""}


def test_a_build_resolves_its_outliers_and_keeps_the_cheaper_gaits(small_flat, tmp_path):
    from gaitlib.library.reader import Library

    marks = tmp_path / "marks"
    marks.mkdir()
    rep = build(parse_sweep(FLAT), tmp_path / "lib.h5", workers=1, progress=False, log=lambda m: None,
                solver=CostScript(small_flat, str(marks)))
    assert rep.outliers["tried"] == 4 and rep.outliers["replaced"] == 1 and rep.outliers["rounds"] == 2
    assert rep.outliers["replacements"] == {"flat-speed0.550": {"cost": 2.0, "new_cost": 1.1,
                                                                "from": ["flat-speed0.500", "flat-speed0.600"]}}
    assert "cost outliers: 4 re-solved from their neighbours, 1 replaced" in rep.table()
    assert sorted(f.name for f in marks.iterdir()) == ["0.400.0", "0.450.0", "0.450.1", "0.500.0", "0.500.1",
                                                       "0.550.0", "0.550.1", "0.600.0", "0.600.1"]
    with Library(tmp_path / "lib.h5") as lib:
        g = lib.get("flat-speed0.550", arrays=False)
        assert g.solver["cost"] == 1.1 and g.warm_start == "flat-speed0.500"
        assert g.solver["replaced"]["cost"] == 2.0 and "above the line" in g.solver["replaced"]["why"]
        assert lib.get("flat-speed0.450", arrays=False).solver["cost"] == 1.6  # not cheaper: kept
        assert "replaced" not in lib.get("flat-speed0.450", arrays=False).solver
        assert lib.verify()["intact"]
    # off: nothing is solved again
    for f in marks.iterdir():
        f.unlink()
    rep = build(parse_sweep("outlier_tolerance = 0\n" + FLAT), tmp_path / "off.h5", workers=1, progress=False,
                log=lambda m: None, solver=CostScript(small_flat, str(marks)))
    assert rep.outliers is None and len(list(marks.iterdir())) == 5


def test_a_resumed_build_does_not_try_an_outlier_twice(small_flat, tmp_path):
    """The state file says which gaits were tried: a build resumed after the outlier round has
    nothing left to solve."""
    from gaitlib.generator.build.checkpoints import parts_dir

    marks = tmp_path / "marks"
    marks.mkdir()
    out = tmp_path / "lib.h5"
    solver = CostScript(small_flat, str(marks))
    run_kw = dict(workers=1, progress=False, log=lambda m: None, solver=solver)
    # a build interrupted right after its outlier round: keep the checkpoints (as a kill would)
    import gaitlib.generator.build.run as run_mod

    orig = run_mod._Run.clear_parts
    run_mod._Run.clear_parts = lambda self: None
    try:
        build(parse_sweep(FLAT), out, **run_kw)
    finally:
        run_mod._Run.clear_parts = orig
    state = json.loads((parts_dir(out) / OUTLIERS_FILE).read_text())
    assert sorted(state["tried"]) == ["flat-speed0.450", "flat-speed0.500", "flat-speed0.550", "flat-speed0.600"]
    assert state["rounds"] == 2 and state["tried"]["flat-speed0.500"]["from"] == ["flat-speed0.550"]
    n = len(list(marks.iterdir()))
    rep = build(parse_sweep(FLAT), out, resume=True, **run_kw)
    assert len(list(marks.iterdir())) == n and rep.resumed == 5  # nothing solved again
    assert rep.outliers["replaced"] == 1


def test_outlier_bench_names_an_output_it_cannot_write_before_any_work(tmp_path, capsys):
    from gaitlib.generator import outlier_bench

    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(SystemExit) as e:
        outlier_bench.main([str(tmp_path / "no_library.h5"), str(blocker / "out.h5")])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "OUT" in err and "cannot make the folder" in err and "Traceback" not in err
