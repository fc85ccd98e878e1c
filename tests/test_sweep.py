"""Sweeps: TOML validation, continuation order, builds end to end, kill -9 and resume, Dask."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest
from gaitlib.generator.build import (
    SweepError,
    continuation_order,
    load_preset,
    parse_sweep,
    parts_dir,
    presets,
)

ROOT = Path(__file__).resolve().parent.parent
TINY = """
knots = [5, 9, 5]
time_limit_s = 60
[families.flat]
speed = [0.5, 0.55]
"""


def _cli(*args, timeout=300, env=None):
    env = dict(os.environ, PYTHONPATH=str(ROOT), **(env or {}))
    return subprocess.run([sys.executable, "-m", "gaitlib", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, env=env)


def _popen(*args):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "gaitlib", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


# ------------------------------------------------------------------ validation
@pytest.mark.parametrize("text, field", [
    ("[families.stairs]\nrise = [0.5]\nspeed = [0.5]", "families.stairs.rise[0]: value 0.5 outside [-0.15, 0.15]"),
    ("[families.flat]\nspeed = [3.0]", "families.flat.speed[0]: value 3 outside [0.05, 2]"),
    ("[families.piles]\ngap = [0.1]\nlength = 5.0\nspeed = [0.5]", "families.piles.length: value 5 outside"),
    ("[families.flat]\nspeed = [0.5, 0.4]", "families.flat.speed: values must be strictly ascending"),
    ("[families.stairs]\nspeed = [0.5]", "families.stairs.rise: missing"),
    ("[families.hills]\nspeed = [0.5]", "families.hills: unknown family; valid: ['flat', 'piles', 'stairs']"),
    ("knots = [6, 2, 6]\n[families.flat]\nspeed = [0.5]", "knots[1]: value 2 outside [3, 100]"),
    ("time_limit_s = 0\n[families.flat]\nspeed = [0.5]", "time_limit_s: value 0 outside [1, 36000]"),
    ("[families.flat]\nspeed = {start = 0.3, stop = 0.8}", "families.flat.speed: a range table needs"),
    ("[families.flat]\nspeed = [0.5]\nbogus = 1", "families.flat: unknown field(s) ['bogus']"),
    ("[families.flat\n", "not valid TOML"),
    ("warm_guess = 'guess'\n[families.flat]\nspeed = [0.5]", "warm_guess: 'guess' must be one of ['predict', 'copy']"),
    ("[families.flat]\nspeed = [0.5]\nwarm_guess = 1", "families.flat.warm_guess: 1 must be one of"),
    ("solver = 'cplex'\n[families.flat]\nspeed = [0.5]", "solver: 'cplex' must be one of ['ipopt', 'snopt', 'ipopt-lbfgs']"),
    ("[families.flat]\nspeed = [0.5]\nsolver = 'knitro'", "families.flat.solver: 'knitro' must be one of"),
    ("weights = {smoth = 0.2}\n[families.flat]\nspeed = [0.5]", "weights: unknown field(s) ['smoth']; valid: ['effort', 'smooth'"),
    ("[families.flat]\nspeed = [0.5]\nlimits = 3", "families.flat.limits: must be a table of ['apex_clearance'"),
    ("[families.flat]\nspeed = [0.5]\n[families.flat.limits]\nknee_min = 2.0",
     "limits.knee_min = 2 is outside the valid range [0, 1.5]"),
    ("[families.flat]\nspeed = [0.5]\n[families.flat.weights]\nsmooth = 'high'", "weights.smooth must be a finite number"),
])
def test_validation_names_field_and_range(text, field):
    with pytest.raises(SweepError) as e:
        parse_sweep(text)
    assert field in str(e.value)


def test_solver_reaches_the_points_and_the_hash():
    base = "[families.flat]\nspeed = [0.5]\n[families.piles]\ngap = [0.1]\nspeed = [0.5]\n"
    default, snopt = parse_sweep(base), parse_sweep("solver = 'snopt'\n" + base)
    assert {p.spec.solver for p in default.points()} == {"ipopt"} and {p.spec.solver for p in snopt.points()} == {"snopt"}
    assert default.hash != snopt.hash
    mixed = parse_sweep(base.replace("[families.piles]\n", "[families.piles]\nsolver = 'snopt'\n"))
    assert {p.family: p.spec.solver for p in mixed.points()} == {"flat": "ipopt", "piles": "snopt"}


def test_warm_guess_reaches_the_points_and_the_hash():
    base = "[families.flat]\nspeed = [0.5, 0.6]\n[families.piles]\ngap = [0.1]\nspeed = [0.5]\n"
    default, explicit = parse_sweep(base), parse_sweep("warm_guess = 'predict'\n" + base)
    assert {p.warm_guess for p in default.points()} == {"predict"} and default.hash == explicit.hash
    mixed = parse_sweep(base.replace("speed = [0.5, 0.6]\n", "speed = [0.5, 0.6]\nwarm_guess = 'copy'\n"))
    assert {p.family: p.warm_guess for p in mixed.points()} == {"flat": "copy", "piles": "predict"}
    assert mixed.hash != default.hash  # checkpoints of one are not resumed as the other


def test_weights_and_limits_reach_the_specs_and_the_hash():
    base = "[families.flat]\nspeed = [0.5]\n[families.stairs]\nrise = [0.03]\nspeed = [0.5]\n"
    default = parse_sweep(base)
    assert all(p.spec.weights.smooth == 0.02 and p.spec.limits.apex_clearance == 0.04 for p in default.points())
    text = ("weights = {smooth = 0.05, effort = 2.0}\nlimits = {apex_clearance = 0.05}\n"
            + base + "[families.stairs.weights]\nsmooth = 0.2\n")
    sw = parse_sweep(text)
    by = {p.family: p.spec for p in sw.points()}
    assert (by["flat"].weights.smooth, by["flat"].weights.effort) == (0.05, 2.0)
    assert (by["stairs"].weights.smooth, by["stairs"].weights.effort) == (0.2, 2.0)  # the family's key wins
    assert by["flat"].limits.apex_clearance == by["stairs"].limits.apex_clearance == 0.05
    assert sw.spec_at("stairs", {"rise": 0.01, "speed": 0.55}).weights.smooth == 0.2  # off-grid specs too
    assert sw.hash != default.hash
    assert parse_sweep("weights = {smooth = 0.02}\n" + base).hash == default.hash  # the defaults, stated


def test_presets_expand():
    assert {"quick", "nightly"} <= set(presets())
    quick, nightly = load_preset("quick"), load_preset("nightly")
    assert 3 <= len(quick.points()) <= 10
    pts = nightly.points()
    assert len(pts) >= 300
    assert len({p.gait_id for p in pts}) == len(pts)
    fams = {f.family: f.axes_dict() for f in nightly.families}
    assert fams["stairs"]["rise"][0] == pytest.approx(-0.10) and fams["stairs"]["rise"][-1] == pytest.approx(0.10)
    assert fams["piles"]["gap"][0] == pytest.approx(0.05) and fams["piles"]["gap"][-1] == pytest.approx(0.20)
    for p in pts:  # stairs durations must hold one step per tread at the grid speed
        if p.family == "stairs":
            T = 2 * p.spec.terrain.run / p.spec.speed
            assert p.spec.duration[0] <= T <= p.spec.duration[1]
    with pytest.raises(SweepError, match=r"unknown preset 'nope'; valid: \[.*'nightly'.*'quick'"):
        load_preset("nope")


def test_continuation_order():
    pts = parse_sweep('solver = "snopt"\n' + load_preset("nightly").text).points()  # with stepping stones
    order = continuation_order(pts)
    assert sorted(p.gait_id for p, _ in order) == sorted(p.gait_id for p in pts)
    seen: set[str] = set()
    first: set[tuple] = set()

    def regime(p):  # stairs up, level and down are continued separately
        rise = p.grid_dict().get("rise", 0.0)
        return p.family, (rise > 0) - (rise < 0)

    follows = {("stairs", 1): ("stairs", 0), ("stairs", -1): ("stairs", 1)}
    for p, nb in order:
        if regime(p) not in first:
            first.add(regime(p))
            if regime(p) in follows:  # seeded from the regime it follows, at the same speed
                assert nb is not None and nb.gait_id in seen and regime(nb) == follows[regime(p)]
                assert nb.grid_dict()["speed"] == p.grid_dict()["speed"]
                assert nb.grid_dict()["rise"] == (0.0 if regime(p)[1] > 0 else -p.grid_dict()["rise"])
            else:
                assert nb is None
        else:
            assert nb is not None and nb.gait_id in seen and regime(nb) == regime(p)
            # a grid neighbour: one step along one axis
            steps = [abs(a - b) for a, b in zip(p.index, nb.index)]
            assert sorted(steps)[-1] == 1 and sum(steps) == 1, (p.gait_id, nb.gait_id)
        seen.add(p.gait_id)


# ------------------------------------------------------------------ CLI input
def test_cli_bad_input_exits_2(tmp_path):
    r = _cli("build", "--preset", "nope", "--out", str(tmp_path / "x.h5"))
    assert r.returncode == 2 and "--preset" in r.stderr and "quick" in r.stderr and "nightly" in r.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text("[families.stairs]\nrise = [0.5]\nspeed = [0.5]\n")
    r = _cli("build", str(bad), "--out", str(tmp_path / "x.h5"))
    assert r.returncode == 2 and "families.stairs.rise[0]: value 0.5 outside [-0.15, 0.15]" in r.stderr
    r = _cli("info", str(tmp_path / "missing.h5"))
    assert r.returncode == 2 and "missing.h5" in r.stderr
    assert not (tmp_path / "x.h5").exists()


# ------------------------------------------------------------------ end to end
def test_tiny_build_end_to_end_old_file_intact(tmp_path):
    from gaitlib.generator.spec import GaitSpec
    from gaitlib.library.reader import Library
    from gaitlib.library.writer import write_single_gait_file

    sweep = tmp_path / "tiny.toml"
    sweep.write_text(TINY)
    out = tmp_path / "lib.h5"
    old = {"spec": GaitSpec(), "status": "failed", "reason": "the old library", "warm_start": "default"}
    write_single_gait_file(out, old, None, {}, gait_id="old", family="flat", grid={"speed": 0.5})
    sha = _sha(out)

    proc = _popen("build", str(sweep), "--out", str(out), "--workers", "1", "--no-progress", "--json")
    checks = 0
    while proc.poll() is None:  # while the build runs, the served file is the old one, whole
        before = _sha(out)
        with Library(out) as lib:
            ids = [g.gait_id for g in lib.list()]
        # judged only when the path held one file throughout (the build's atomic replace may
        # land between the two hashes: then the open handle still read the old inode)
        if _sha(out) == before and ids == ["old"]:
            assert before == sha
            checks += 1
        time.sleep(0.5)
    stdout, stderr = proc.communicate()
    assert proc.returncode == 0, stderr
    assert checks > 0
    rep = json.loads(stdout)
    assert rep["total"] == 2 and rep["solved"] + rep["failed"] == 2
    fam = rep["families"]["flat"]
    assert fam["walked"] + fam["fell"] + fam["not_simulated"] == fam["solved"]  # the build simulates what solves
    assert rep["walked"] == fam["walked"] and rep["fell"] == fam["fell"] == len(fam["falls"])

    with Library(out) as lib:
        ids = sorted(g.gait_id for g in lib.list())
        assert ids == ["flat-speed0.500", "flat-speed0.550"]
        assert [a.values for a in lib.axes("flat")] == [(0.5, 0.55)]
        solved = [g for g in lib.list() if g.status == "solved"]
        assert solved, [g.reason for g in lib.list()]
        warm = [lib.get(g.gait_id).warm_start for g in lib.list()]
        assert "flat-speed0.500" in warm or "flat-speed0.550" in warm or rep["failed"] > 0
    assert not parts_dir(out).exists()

    r = _cli("info", str(out), "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["total"] == 2 and info["solved"] == rep["solved"] and info["failed"] == rep["failed"]
    assert info["families"]["flat"]["total"] == 2 and info["families"]["flat"]["solved"] == rep["solved"]

    r = _cli("query", str(out), "--family", "flat", "--speed", "0.9")
    assert r.returncode == 2 and "0.5" in r.stderr and "0.55" in r.stderr
    if rep["solved"] == 2:
        csv = tmp_path / "q.csv"
        r = _cli("query", str(out), "--family", "flat", "--speed", "0.52", "--json", "--csv", str(csv),
                 "--allow-uncertified")  # the build certified the cell; these coarse knots may fail it
        assert r.returncode == 0, r.stderr
        cert = json.loads(r.stdout)["certificate"]
        assert cert["kind"] == "answer" and cert["cells"] == [[0]] and cert["passed"] == (not cert["failures"])
        with Library(out) as lib:
            assert lib.certificates("flat")[(0,)].passed == cert["passed"]
        q = json.loads(r.stdout)
        assert len(q["sources"]) == 2 and csv.read_text().startswith("t,")


@pytest.mark.slow
def test_kill9_then_resume(tmp_path):
    from gaitlib.library.reader import Library

    sweep = tmp_path / "s.toml"
    sweep.write_text("knots = [5, 9, 5]\ntime_limit_s = 60\n[families.flat]\nspeed = [0.5, 0.55, 0.6]\n")
    out = tmp_path / "lib.h5"
    pdir = parts_dir(out)
    proc = _popen("build", str(sweep), "--out", str(out), "--no-progress")
    t0 = time.time()
    while not list(pdir.glob("*.h5")) and time.time() - t0 < 300:
        time.sleep(0.2)
    assert list(pdir.glob("*.h5")), "no gait finished"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not out.exists()
    before = {}
    for f in pdir.glob("*.h5"):
        with Library(f) as lib:
            g = lib.get(f.stem)
            before[f.stem] = (g.status, json.dumps(g.solver, sort_keys=True))
    r = _cli("build", str(sweep), "--out", str(out), "--resume", "--no-progress", "--json", timeout=600)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["resumed"] == len(before) and rep["total"] == 3
    with Library(out) as lib:
        assert len(lib.list()) == 3
        for gid, (status, solver) in before.items():  # not solved again: the very same record
            g = lib.get(gid)
            assert (g.status, json.dumps(g.solver, sort_keys=True)) == (status, solver)


def test_sigterm_writes_the_finished_gaits_to_a_partial_library_then_resume(tmp_path):
    """A build stopped by SIGTERM (or Ctrl-C) drops the gaits in flight, writes those it
    finished to LIB.partial.h5, leaves LIB.h5 as it was, keeps its checkpoints and exits 130;
    the same command then resumes without solving the finished gaits again."""
    from gaitlib.generator.build import partial_path
    from gaitlib.library.reader import Library

    sweep = tmp_path / "s.toml"
    sweep.write_text("knots = [5, 9, 5]\ntime_limit_s = 60\n[families.flat]\nspeed = [0.5, 0.55, 0.6]\n")
    out = tmp_path / "lib.h5"
    out.write_bytes(b"an older file the user keeps")
    pdir = parts_dir(out)
    proc = _popen("build", str(sweep), "--out", str(out), "--no-progress", "--json")
    t0 = time.time()
    while not list(pdir.glob("*.h5")) and time.time() - t0 < 300:
        time.sleep(0.2)
    assert list(pdir.glob("*.h5")), "no gait finished"
    os.kill(proc.pid, signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    rep = json.loads(stdout)
    finished = sorted(f.stem for f in pdir.glob("*.h5"))
    assert rep["interrupted"] and rep["unfinished"] == 3 - len(finished) and 1 <= len(finished) < 3
    assert "interrupted" in stderr and "resumes" in stderr
    assert out.read_bytes() == b"an older file the user keeps"
    with Library(partial_path(out)) as lib:
        assert sorted(g.gait_id for g in lib.list()) == finished
    r = _cli("build", str(sweep), "--out", str(out), "--no-progress", "--json", timeout=600)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["resumed"] == len(finished) and rep["total"] == 3 and not rep["interrupted"]
    with Library(out) as lib:
        assert len(lib.list()) == 3
    assert not partial_path(out).exists()  # the finished library holds its gaits: the partial one is gone


def test_build_report_counts_walked_and_fell_per_family(tmp_path):
    from gaitlib.generator.build import parse_sweep
    from gaitlib.generator.build.run import BuildReport, _summarize
    from gaitlib.library.record import PlainRecord

    points = parse_sweep(TINY).points()
    a, b = (p.gait_id for p in points)
    recs = {a: PlainRecord(spec=points[0].spec, status="solved", simulation={"success": True}),
            b: PlainRecord(spec=points[1].spec, status="solved",
                           simulation={"success": False, "failure_reason": "swing toe struck the riser"})}
    fams = _summarize(points, recs)
    assert (fams["flat"]["walked"], fams["flat"]["fell"], fams["flat"]["not_simulated"]) == (1, 1, 0)
    assert fams["flat"]["falls"] == [b]
    rep = BuildReport(out=tmp_path / "lib.h5", total=2, solved=2, failed=0, resumed=0, solved_now=2, wall_s=1.0,
                      families=fams)
    assert rep.to_dict()["walked"] == 1 and rep.to_dict()["fell"] == 1
    table = rep.table()
    assert "of the solved 1 walked, 1 fell" in table and f"fell in simulation (1): {b}" in table
    recs[b] = PlainRecord(spec=points[1].spec, status="solved")  # never simulated: not counted as walking
    fams = _summarize(points, recs)
    assert (fams["flat"]["walked"], fams["flat"]["fell"], fams["flat"]["not_simulated"]) == (1, 0, 1)


def test_dask_local_cluster(tmp_path):
    from gaitlib.generator.build import build, parse_sweep
    from gaitlib.library.reader import Library

    sw = parse_sweep(TINY)
    rep = build(sw, tmp_path / "lib.h5", workers=1, scheduler="local", progress=False)
    assert rep.total == 2 and rep.solved + rep.failed == 2
    with Library(tmp_path / "lib.h5") as lib:
        assert len(lib.list()) == 2


def test_time_limit_stops_the_attempt_in_the_worker_and_reuse(tmp_path):
    """A gait over its time limit: the solve is stopped inside the worker (no kill), the gait
    stored as a timeout with why, and the build finishes; ``--reuse`` then keeps the valid
    library of the same sweep."""
    from gaitlib.generator.build import reusable
    from gaitlib.library.reader import Library

    text = "knots = [5, 9, 5]\n[families.stairs]\nrise = [0.03]\nspeed = [0.5]\ntime_limit_s = 1\n"
    sweep = tmp_path / "s.toml"
    sweep.write_text(text)
    out = tmp_path / "lib.h5"
    t0 = time.time()
    r = _cli("build", str(sweep), "--out", str(out), "--no-progress", "--json", timeout=120)
    wall = time.time() - t0
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["total"] == 1 and rep["failed"] == 1 and rep["families"]["stairs"]["by_status"]["timeout"] == 1
    assert wall < 60  # stopped at its limit (1 s, plus one QP), not left to solve (about 45 s)
    with Library(out) as lib:
        (g,) = lib.list()
        assert g.status == "timeout" and "time limit of 1 s" in g.reason, g.reason
        assert [a["status"] for a in lib.get(g.gait_id, arrays=False).solver["attempts"]] == ["timeout"]
    assert not list(parts_dir(out).glob("*")) if parts_dir(out).exists() else True
    sha = _sha(out)
    r = _cli("build", str(sweep), "--out", str(out), "--reuse", "--no-progress", timeout=60)
    assert r.returncode == 0 and "reusing" in r.stderr and _sha(out) == sha
    assert "another sweep" in reusable(parse_sweep(text.replace("0.5]", "0.6]")), out)
    assert "does not exist" in reusable(parse_sweep(text), tmp_path / "none.h5")


def test_solve_stops_at_its_time_limit_and_checks_it():
    from gaitlib.generator.solve import solve
    from gaitlib.generator.spec import EXPERIMENTS
    from gaitlib.generator.transcription import SolveTimeLimit

    spec = EXPERIMENTS["stairs"].with_(knots=(5, 9, 5))
    t0 = time.perf_counter()
    with pytest.raises(SolveTimeLimit, match="time limit of 0.5 s"):
        solve(spec, time_limit_s=0.5)
    assert time.perf_counter() - t0 < 20  # one evaluation late at most (about 45 s to solve)
    # SNOPT solves again in the same process after a stopped solve (a cold retry after a warm timeout)
    again = solve(EXPERIMENTS["flat"].with_(knots=(5, 9, 5)), time_limit_s=300)
    assert again.status == "solved", again.reason
    for bad in (0, -1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="time_limit_s must be a positive number of seconds"):
            solve(spec, time_limit_s=bad)


def test_a_task_past_the_wall_limit_is_killed(tmp_path):
    """The driver's safety net: with no margin over the 1 s limit, the task (its worker still
    starting up) is given up, stored as a timeout with why, and the build finishes; a bad
    margin in the environment is refused before any work."""
    from gaitlib.library.reader import Library

    sweep = tmp_path / "s.toml"
    sweep.write_text("knots = [5, 9, 5]\n[families.flat]\nspeed = [0.5]\ntime_limit_s = 1\n")
    out = tmp_path / "lib.h5"
    r = _cli("build", str(sweep), "--out", str(out), "--no-progress", "--json", timeout=120,
             env={"GAITLIB_WALL_MARGIN_S": "0"})
    assert r.returncode == 0, r.stderr
    with Library(out) as lib:
        (g,) = lib.list()
        assert g.status == "timeout" and "wall-clock limit" in g.reason and "time_limit_s = 1" in g.reason
    r = _cli("build", str(sweep), "--out", str(tmp_path / "b.h5"), "--no-progress", env={"GAITLIB_WALL_MARGIN_S": "-1"})
    assert r.returncode != 0 and "GAITLIB_WALL_MARGIN_S = '-1': expected seconds >= 0" in r.stderr


def test_warm_start_keeps_mode_shares_and_predicts_the_step(small_flat):
    """A speed step on flat ground (duration fixed at 1 s): the guess keeps each mode's share
    of the neighbour's duration, and its base, feet and stride move with the new speed."""
    import numpy as np
    from gaitlib.generator.guess import guess_from_result
    from gaitlib.generator.robot import default_robot
    from gaitlib.generator.transcription import Dircon

    result, _ = small_flat
    d = Dircon(result.spec.with_(speed=0.55), default_robot())
    n = np.array([p.knots - 1 for p in d.plans])
    t, mode = np.asarray(result.t), np.asarray(result.mode)
    src = np.array([t[mode == m][-1] - t[mode == m][0] for m in range(3)])
    for predict in (True, False):
        g = guess_from_result(d, result, predict=predict)
        np.testing.assert_allclose(g["h"] * n, src / src.sum() * 1.0, atol=1e-12)
        np.testing.assert_allclose(g["xf"], [0.0, 0.275, 0.55], atol=1e-9)
        assert g["stride"][0] == pytest.approx(0.55)
    g = guess_from_result(d, result)
    dx_src = result.q[-1, 0] - result.q[0, 0]
    assert g["q"][-1, 0] - g["q"][0, 0] == pytest.approx(dx_src + 0.05, abs=1e-9)  # the base covers the new stride
    plain = guess_from_result(d, result, predict=False)
    assert plain["q"][-1, 0] - plain["q"][0, 0] == pytest.approx(dx_src, abs=1e-9)


def test_planner_prefers_speed_steps_and_waits_for_a_nearer_neighbour():
    from gaitlib.generator.build import Planner

    sw = parse_sweep("[families.piles]\ngap = [0.08, 0.11, 0.14]\nspeed = [0.45, 0.5, 0.55]\n")
    pl = Planner(sw.points())
    seed, nb = pl.next()
    assert seed == "piles-gap0.110-speed0.500" and nb is None  # the paper's case
    pl.start(seed)
    pl.finish(seed, True)
    first = pl.next()
    assert first == ("piles-gap0.110-speed0.450", seed)  # a speed step before any gap step
    pl.start(first[0])
    second = pl.next()
    assert second == ("piles-gap0.110-speed0.550", seed)
    pl.start(second[0])
    third = pl.next()  # gap steps at the paper's speed
    assert third[0] in ("piles-gap0.080-speed0.500", "piles-gap0.140-speed0.500") and third[1] == seed
    pl.start(third[0])
    # everything left but the other gap step waits for a nearer neighbour still being solved
    fourth = pl.next()
    assert fourth is not None and fourth[0].endswith("speed0.500") and fourth[1] == seed
    pl.start(fourth[0])
    assert pl.next() is None


def test_planner_seeds_every_regime_first():
    """Each regime's seed opens an independent chain: all seeds go out before warm steps.
    With SNOPT, stairs up start from the level stairs, stairs down from stairs up (their
    stepping stones); with IPOPT every seed is cold."""
    from gaitlib.generator.build import Planner

    nightly = load_preset("nightly")
    assert all(p.spec.solver == "ipopt" for p in nightly.points())
    pl = Planner(nightly.points())

    def seeds(pl):
        out = []
        while True:
            gid, nb = pl.next()
            if any(pl.regime[s] == pl.regime[gid] for s in pl.solved):
                return out
            out.append((gid, nb))
            pl.start(gid)
            pl.finish(gid, True)

    assert sorted(seeds(pl)) == [("flat-speed0.500", None), ("piles-gap0.110-speed0.500", None),
                                 ("stairs-rise+0.000-speed0.500", None), ("stairs-rise+0.020-speed0.500", None),
                                 ("stairs-rise-0.020-speed0.500", None)]
    pl = Planner(parse_sweep('solver = "snopt"\n' + nightly.text).points())
    assert seeds(pl) == [("flat-speed0.500", None), ("piles-gap0.110-speed0.500", None),
                     ("stairs-rise+0.000-speed0.500", None),
                     ("stairs-rise+0.020-speed0.500", "stairs-rise+0.000-speed0.500"),
                     ("stairs-rise-0.020-speed0.500", "stairs-rise+0.020-speed0.500")]


def test_a_seed_waits_for_the_regime_it_follows_until_that_has_nothing_left():
    from gaitlib.generator.build import Planner

    sweep = parse_sweep('solver = "snopt"\n[families.stairs]\nrise = [-0.02, 0.02]\nrun = 0.22\nspeed = [0.5, 0.6]\n')
    pl = Planner(sweep.points())
    up, up2 = "stairs-rise+0.020-speed0.500", "stairs-rise+0.020-speed0.600"
    down, down2 = "stairs-rise-0.020-speed0.500", "stairs-rise-0.020-speed0.600"
    assert pl.next() == (up, None)  # no level stairs in this grid: stairs up seed cold
    pl.start(up)
    assert pl.next() is None  # the down seed waits for the up seed in flight
    pl.finish(up, False)
    assert pl.next() == (up2, None)  # the up seed failed: stairs up re-seed; stairs down still wait
    pl.start(up2)
    assert pl.next() is None
    pl.finish(up2, True)
    assert pl.next() == (down, up2)  # ... and start from the up gait that solved
    # a regime it follows that solved nothing at all: the seed goes cold
    pl3 = Planner(sweep.points())
    for g in (up, up2):
        pl3.start(g)
        pl3.finish(g, False)
    assert pl3.next() == (down, None)
    pl3.start(down)
    pl3.finish(down, False)
    assert pl3.next() == (down2, None)
    # once stairs up has a solved point, a stairs-down seed warm-starts from its mirror point
    pl2 = Planner(sweep.points())
    pl2.start(up)
    pl2.finish(up, True)
    assert pl2.next() == (down, up)
    assert pl2.neighbours(down, 2) == [up]


def test_planner_neighbours_are_nearest_first_within_the_regime():
    """The warm starts a worker tries in turn: solved points of the same regime, nearest first."""
    from gaitlib.generator.build import Planner

    pl = Planner(parse_sweep('solver = "snopt"\n[families.stairs]\nrise = [-0.02, 0.0, 0.02, 0.04]\nrun = 0.22\n'
                             "speed = [0.5, 0.55, 0.6]\n").points())
    for g in ("stairs-rise+0.020-speed0.500", "stairs-rise+0.040-speed0.600", "stairs-rise+0.000-speed0.550",
              "stairs-rise+0.020-speed0.600"):
        pl.start(g)
        pl.finish(g, True)
    target = "stairs-rise+0.020-speed0.550"
    assert pl.neighbours(target, 2) == ["stairs-rise+0.020-speed0.500", "stairs-rise+0.020-speed0.600"]
    assert pl.neighbours(target, 5)[-1] == "stairs-rise+0.040-speed0.600"  # level stairs are another regime
    assert "stairs-rise+0.000-speed0.550" not in pl.neighbours(target, 5)
    # a regime with nothing solved offers the regime it follows, nearest the mirror point (|rise|)
    assert pl.neighbours("stairs-rise-0.020-speed0.500", 2) == ["stairs-rise+0.020-speed0.500",
                                                                "stairs-rise+0.020-speed0.600"]


class _FakeResult:
    def __init__(self, status: str, warm_start: str):
        self.status, self.warm_start = status, warm_start
        self.reason = "" if status == "solved" else f"{status} from {warm_start}"
        self.solver: dict = {"time_s": 1.0}
        self.simulation = None


class _ScriptedSolver(dict):
    """A ``generator.build.task.Solver`` that follows a script: for each warm start label
    (a neighbour's id, or "default" for the cold solve), a status or an exception.  No solver runs."""

    def _solve(self, warm_start):
        from gaitlib.generator.transcription import SolveTimeLimit

        what = self[warm_start]
        if what == "timeout":
            raise SolveTimeLimit("no solution within the time limit of 1 s")
        if isinstance(what, Exception):
            raise what
        return _FakeResult(what, warm_start), {"t": [0.0]}

    def cold(self, spec, *, rate_hz, time_limit_s):
        return self._solve("default")

    def warm(self, spec, neighbour_id, neighbour, *, predict, rate_hz, time_limit_s):
        return self._solve(neighbour_id)

    def simulate(self, result, samples, *, strides):
        pass


@pytest.fixture
def scripted_solves():
    """The scripted solver given to ``solve_task`` (its script filled in by each test)."""
    return _ScriptedSolver()


def _task(solver, neighbours):
    from gaitlib.generator.build import solve_task
    from gaitlib.generator.spec import EXPERIMENTS

    return solve_task(EXPERIMENTS["flat"].to_dict(), "flat-speed0.500", [(n, object()) for n in neighbours],
                      time_limit_s=1.0, solver=solver)


def _labels(out):
    att = out["result"].solver["attempts"]
    return [(a["warm_start"], a["status"]) for a in att]


def test_worker_tries_each_warm_start_then_cold(scripted_solves):
    s = scripted_solves
    s.update({"a": "failed", "b": "solved", "default": "solved"})
    out = _task(s, ["a", "b"])
    assert out["result"].status == "solved" and out["result"].warm_start == "b"
    assert _labels(out) == [("a", "failed"), ("b", "solved")]  # no cold solve once one solved
    # nothing solves and the cold attempt runs out: the first warm result is kept, with every attempt
    s.update({"a": "failed", "b": "infeasible", "default": "timeout"})
    out = _task(s, ["a", "b"])
    assert out["result"].reason == "failed from a"
    assert _labels(out) == [("a", "failed"), ("b", "infeasible"), ("default", "timeout")]
    # the cold attempt's result replaces an unsolved warm one
    s.update({"default": "infeasible"})
    assert _task(s, ["a", "b"])["result"].warm_start == "default"
    # no attempt leaves a result: a record; timeout only if every attempt timed out
    s.update({"a": "timeout", "b": "timeout", "default": "timeout"})
    out = _task(s, ["a", "b"])
    assert out["result"].status == "timeout" and out["result"].warm_start == "a"
    s.update({"a": ValueError("bad neighbour")})
    out = _task(s, ["a", "b"])
    assert out["result"].status == "failed" and "bad neighbour" in out["result"].reason
    # a seed (no neighbour) is solved cold once
    s.update({"default": "solved"})
    assert _labels(_task(s, [])) == [("default", "solved")]


def test_no_cold_attempt_that_would_repeat_a_warm_start(scripted_solves):
    """A stairs-up seed warm from the level gait at its speed, that gait solved cold: the
    cold solve would solve that level gait again and start from it, so it is not run."""
    from types import SimpleNamespace

    from gaitlib.generator.build import solve_task
    from gaitlib.generator.spec import EXPERIMENTS, stepping_stone

    s = scripted_solves
    spec = EXPERIMENTS["stairs"].with_(solver="snopt")
    stone = stepping_stone(spec)
    s.update({"level": "infeasible", "default": "solved"})

    def run(nb):
        return _labels(solve_task(spec.to_dict(), "stairs-rise+0.030-speed0.500", [("level", nb)], time_limit_s=1.0,
                                  solver=s))

    cold_level = SimpleNamespace(spec=json.loads(stone.to_json()), warm_start="default")  # as a stored Gait
    assert run(cold_level) == [("level", "infeasible")]
    assert run(SimpleNamespace(spec=stone, warm_start="default")) == [("level", "infeasible")]  # an in-memory result
    # the level gait warm-started from another: its solution is not the cold one's, so cold runs
    assert run(SimpleNamespace(spec=stone, warm_start="stairs-rise+0.000-speed0.550")) == [
        ("level", "infeasible"), ("default", "solved")]
    # another gait than the stepping stone: cold runs
    other = SimpleNamespace(spec=stone.with_(speed=0.55), warm_start="default")
    assert run(other) == [("level", "infeasible"), ("default", "solved")]


def test_wall_limit_counts_every_attempt():
    from gaitlib.generator.build.run import _wall_limit

    (p,) = parse_sweep("[families.flat]\nspeed = [0.5]\ntime_limit_s = 100\n").points()
    assert _wall_limit(p, [], 10.0) == 220.0  # the cold solve and the walk retry
    assert _wall_limit(p, ["a", "b"], 10.0) == 440.0


def test_reuse_refuses_gaits_solved_under_another_spec(real_library):
    """Same sweep text and robot, but a stored gait's spec differs from what this version
    states for its point (here: the solver stopped after 3 iterations): not reusable."""
    from gaitlib.generator.build import reusable
    from gaitlib.library.reader import Library

    with Library(real_library) as lib:
        text = lib.provenance["sweep"]
    assert "solved under another spec" in reusable(parse_sweep(text), real_library)


class _FallingSolver(_ScriptedSolver):
    """Scripted solves; a gait walks only if solved with foothold margin >= ``walks_from`` (the walk
    retry's margins walk, the sweep's falls), or never (``walks_from`` None)."""

    walks_from: float | None = 0.03
    retry_status = "solved"

    def warm(self, spec, neighbour_id, neighbour, *, predict, rate_hz, time_limit_s):
        if neighbour_id.startswith("flat-"):  # the walk retry, warm from the gait itself
            res, smp = _FakeResult(self.retry_status, neighbour_id), {"t": [0.0]}
        else:
            res, smp = self._solve(neighbour_id)
        res.spec = spec
        return res, smp

    def cold(self, spec, *, rate_hz, time_limit_s):
        res, smp = self._solve("default")
        res.spec = spec
        return res, smp

    def simulate(self, result, samples, *, strides):
        self.strides = strides
        ok = self.walks_from is not None and result.spec.limits.foothold_margin >= self.walks_from
        result.simulation = {"success": ok, "failure_reason": "" if ok else "a foot overhangs a tread at 1.2 s"}


def test_a_gait_that_falls_is_resolved_with_wider_margins():
    """Issue 17 item 4: solved but fell -> re-solved warm from itself under generator.spec.robust's
    margins and walked again (same strides); kept when it walks, else the first is stored as fell."""
    from gaitlib.generator.build import solve_task
    from gaitlib.generator.spec import EXPERIMENTS, ROBUST_LIMITS, robust
    from gaitlib.library.gait import walk_of

    spec = EXPERIMENTS["flat"]
    s = _FallingSolver({"default": "solved"})

    def run(**kw):
        return solve_task(spec.to_dict(), "flat-speed0.500", [], time_limit_s=1.0, solver=s, walk_strides=7, **kw)

    out = run(retry=dict(ROBUST_LIMITS))
    r = out["result"]
    assert walk_of(r.simulation) == (True, "") and s.strides == 7
    assert r.spec == robust(spec) and r.spec.limits.foothold_margin == ROBUST_LIMITS["foothold_margin"]
    assert r.warm_start == "default"  # the continuation it came from, not itself
    assert r.solver["walk_retry"]["kept"] == "robust" and "overhangs" in r.solver["walk_retry"]["first_fell"]
    assert [a["warm_start"] for a in r.solver["attempts"]] == ["default", "robust:flat-speed0.500"]
    # the re-solve falls too: the first solve is stored, fell, with the retry's story
    s.walks_from = None
    r = run(retry=dict(ROBUST_LIMITS))["result"]
    assert r.spec == spec and walk_of(r.simulation)[0] is False
    assert r.solver["walk_retry"] | {"margins": None} == {
        "first_fell": "a foot overhangs a tread at 1.2 s", "margins": None, "status": "solved", "walked": False,
        "fell": "a foot overhangs a tread at 1.2 s", "kept": "first"}
    # the re-solve does not solve: the first is kept
    s.walks_from, s.retry_status = 0.03, "infeasible"
    r = run(retry=dict(ROBUST_LIMITS))["result"]
    assert r.spec == spec and r.solver["walk_retry"]["status"] == "infeasible" and r.solver["walk_retry"]["walked"] is None
    # no retry asked: no re-solve
    r = run(retry=None)["result"]
    assert "walk_retry" not in r.solver and len(r.solver["attempts"]) == 1


def test_robust_margins_only_widen():
    from gaitlib.generator.spec import EXPERIMENTS, ROBUST_LIMITS, SpecError, robust

    spec = EXPERIMENTS["piles"]
    wide = spec.with_(limits=replace(spec.limits, foothold_margin=0.05))
    assert robust(wide).limits.foothold_margin == 0.05  # a spec's wider margin is kept
    assert robust(spec).limits.edge_margin == ROBUST_LIMITS["edge_margin"] > spec.limits.edge_margin
    assert robust(spec).limits.torque_margin == spec.limits.torque_margin  # not a margin: untouched
    with pytest.raises(SpecError, match="knee_min"):
        robust(spec, {"knee_min": 0.5})


def test_walk_settings_of_a_sweep():
    base = "[families.flat]\nspeed = [0.5]\n"
    sw = parse_sweep(base)
    assert sw.walk_strides == 10 and sw.retry_margins()["foothold_margin"] == 0.03
    assert parse_sweep("walk_retry = false\n" + base).retry is None
    custom = parse_sweep("walk_strides = 4\nwalk_retry = {foothold_margin = 0.05}\n" + base)
    assert custom.walk_strides == 4 and custom.retry_margins()["foothold_margin"] == 0.05
    assert custom.retry_margins()["edge_margin"] == 0.025  # the other margins: the defaults
    assert len({sw.hash, custom.hash, parse_sweep("walk_retry = false\n" + base).hash}) == 3
    for bad, msg in [("walk_strides = 0", r"walk_strides: 0 must be an integer in \[1, 100\]"),
                     ("walk_strides = 2.5", "walk_strides"),
                     ("walk_retry = 3", "walk_retry: must be true, false or a table"),
                     ("walk_retry = {knee_min = 0.4}", r"unknown field\(s\) \['knee_min'\]"),
                     ("walk_retry = {edge_margin = 0.5}", r"walk_retry.edge_margin: value 0.5 outside")]:
        with pytest.raises(SweepError, match=msg):
            parse_sweep(bad + "\n" + base)
